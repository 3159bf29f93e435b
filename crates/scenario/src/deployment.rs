//! A planned deployment: fixed start cells for one side or both, read from a small TOML (or, by
//! extension `.json`, JSON) file naming every agent of a side and its `[row, col]`:
//!
//! ```toml
//! [defender]
//! drone_0 = [3, 4]
//! drone_1 = [7, 7]
//! drone_2 = [11, 2]
//! ranger_0 = [5, 5]
//! ranger_1 = [9, 12]
//!
//! [attacker]
//! attacker_0 = [14, 0]
//! ```
//!
//! A side that is present names every agent of that side exactly once, on the grid; defender
//! cells are distinct, attacker cells are distinct (contract §1). Every error names the file and the
//! section and agent it is about.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use gsg_core::{AgentId, Cell, Game, Role};
use thiserror::Error;

#[derive(Debug, Error)]
#[error("{}: {message}", path.display())]
pub struct DeploymentError {
    pub path: PathBuf,
    pub message: String,
}

/// Fixed cells per side: defender drones then rangers, attackers in index order.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct PlannedDeployment {
    pub defender: Option<Vec<Cell>>,
    pub attacker: Option<Vec<Cell>>,
}

/// Reads and checks a deployment file against `game`.
pub fn load(path: &Path, game: &Game) -> Result<PlannedDeployment, DeploymentError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| DeploymentError { path: path.to_path_buf(), message: format!("cannot read: {e}") })?;
    parse(&text, path, game)
}

/// Parses deployment text (`path` decides the syntax and is named in errors).
pub fn parse(text: &str, path: &Path, game: &Game) -> Result<PlannedDeployment, DeploymentError> {
    let err = |message: String| DeploymentError { path: path.to_path_buf(), message };
    let json = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"));
    let value: serde_json::Value = if json {
        serde_json::from_str(text).map_err(|e| err(format!("not valid JSON: {e}")))?
    } else {
        toml::from_str(text).map_err(|e| err(format!("not valid TOML: {}", e.to_string().trim_end())))?
    };
    let top = value.as_object().ok_or_else(|| err("expected sections [defender] and/or [attacker]".into()))?;
    let mut out = PlannedDeployment::default();
    for (section, body) in top {
        let (roles, slot): (&[Role], &mut Option<Vec<Cell>>) = match section.as_str() {
            "defender" => (&[Role::Drone, Role::Ranger], &mut out.defender),
            "attacker" => (&[Role::Attacker], &mut out.attacker),
            other => return Err(err(format!("unknown section [{other}] (expected [defender] and/or [attacker])"))),
        };
        let table =
            body.as_object().ok_or_else(|| err(format!("[{section}] must be a table of agent = [row, col]")))?;
        *slot = Some(side(section, table, roles, game).map_err(err)?);
    }
    if out.defender.is_none() && out.attacker.is_none() {
        return Err(err("no [defender] or [attacker] section: nothing is deployed".into()));
    }
    Ok(out)
}

fn count(game: &Game, role: Role) -> usize {
    match role {
        Role::Drone => game.n_drones(),
        Role::Ranger => game.n_rangers(),
        Role::Attacker => game.n_attackers(),
    }
}

fn side(
    section: &str,
    table: &serde_json::Map<String, serde_json::Value>,
    roles: &[Role],
    game: &Game,
) -> Result<Vec<Cell>, String> {
    let n = game.n();
    let expected: Vec<AgentId> =
        roles.iter().flat_map(|&r| (0..count(game, r)).map(move |index| AgentId { role: r, index })).collect();
    let names = |ids: &[AgentId]| ids.iter().map(ToString::to_string).collect::<Vec<_>>().join(", ");
    let mut cells: BTreeMap<AgentId, Cell> = BTreeMap::new();
    for (key, v) in table {
        let id = AgentId::parse(key).filter(|id| expected.contains(id)).ok_or_else(|| {
            format!("[{section}] {key}: not an agent of this side (the scenario has {})", names(&expected))
        })?;
        let pair = v.as_array().filter(|a| a.len() == 2).and_then(|a| Some((a[0].as_u64()?, a[1].as_u64()?)));
        let (row, col) =
            pair.ok_or_else(|| format!("[{section}] {key} = {v}: expected [row, col], two whole numbers from 0"))?;
        if row as usize >= n || col as usize >= n {
            return Err(format!(
                "[{section}] {key} = [{row}, {col}]: outside the {n}x{n} park (rows and columns 0..{n})"
            ));
        }
        let cell = Cell::new(row as usize, col as usize);
        if let Some((other, _)) = cells.iter().find(|(_, c)| **c == cell) {
            return Err(format!(
                "[{section}] {other} and {key} share cell [{row}, {col}]; {section} cells must be distinct"
            ));
        }
        cells.insert(id, cell);
    }
    let missing: Vec<AgentId> = expected.iter().filter(|id| !cells.contains_key(id)).copied().collect();
    if !missing.is_empty() {
        return Err(format!(
            "[{section}] lacks {} (a side's deployment names every agent of that side)",
            names(&missing)
        ));
    }
    Ok(expected.iter().map(|id| cells[id]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn game() -> std::sync::Arc<Game> {
        Game::new(gsg_core::Scenario::preset("ms-10").unwrap(), gsg_core::DensityMap::random(10, 0)).unwrap()
    }

    fn p(text: &str) -> Result<PlannedDeployment, String> {
        parse(text, Path::new("plan.toml"), &game()).map_err(|e| e.to_string())
    }

    #[test]
    fn a_full_deployment_in_agent_order() {
        let d = p("[attacker]\nattacker_1 = [9, 9]\nattacker_0 = [0, 9]\n[defender]\nranger_1 = [5, 5]\ndrone_0 = [0, 0]\ndrone_1 = [0, 1]\ndrone_2 = [0, 2]\nranger_0 = [4, 4]\n").unwrap();
        assert_eq!(
            d.defender.unwrap(),
            vec![Cell::new(0, 0), Cell::new(0, 1), Cell::new(0, 2), Cell::new(4, 4), Cell::new(5, 5)]
        );
        assert_eq!(d.attacker.unwrap(), vec![Cell::new(0, 9), Cell::new(9, 9)]);
        let j = parse(r#"{"attacker": {"attacker_0": [1, 1], "attacker_1": [2, 2]}}"#, Path::new("plan.json"), &game())
            .unwrap();
        assert_eq!(j.defender, None);
        assert_eq!(j.attacker.unwrap(), vec![Cell::new(1, 1), Cell::new(2, 2)]);
    }

    #[test]
    fn bad_files_are_named_with_the_section_and_agent() {
        let cases = [
            ("", "no [defender] or [attacker]"),
            ("[attackers]\nattacker_0 = [1, 1]", "unknown section [attackers]"),
            ("[attacker]\nattacker_0 = [1, 1]\nattacker_2 = [3, 3]", "attacker_2: not an agent of this side"),
            ("[attacker]\nattacker_0 = [1, 1]\ndrone_0 = [3, 3]", "drone_0: not an agent of this side"),
            ("[attacker]\nattacker_0 = [1, 1]", "lacks attacker_1"),
            ("[attacker]\nattacker_0 = [1, 10]\nattacker_1 = [2, 2]", "outside the 10x10 park"),
            ("[attacker]\nattacker_0 = [1, -1]\nattacker_1 = [2, 2]", "expected [row, col]"),
            ("[attacker]\nattacker_0 = [2, 2]\nattacker_1 = [2, 2]", "share cell [2, 2]"),
            ("[attacker]\nattacker_0 = \"here\"", "expected [row, col]"),
            ("[defender\n", "not valid TOML"),
            ("attacker = 3", "[attacker] must be a table"),
        ];
        for (text, want) in cases {
            let e = p(text).unwrap_err();
            assert!(e.starts_with("plan.toml: ") && e.contains(want), "{text:?}: {e}");
        }
    }
}
