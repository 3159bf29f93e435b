//! Serving an LP allocation policy (`lp_policy.json`, written by `gsg train alloc --algo lp`):
//! the two mixed strategies of its matrix-game solution over their support deployments, read
//! without libtorch so the light node binary serves it as `gsg` does. Only the fields serving
//! needs are read; the file's format is gsg-learn's `LpPolicy`.

use std::path::Path;

use gsg_core::{Game, MixedDeployment, Scenario, SideCells};
use serde::Deserialize;

use crate::deployment::DeploymentError;

/// The policy file in an LP policy folder.
pub const LP_FILE: &str = "lp_policy.json";

#[derive(Deserialize)]
struct File {
    scenario: Scenario,
    oracle: Oracle,
}

#[derive(Deserialize)]
struct Oracle {
    defenders: Vec<SideCells>,
    attackers: Vec<SideCells>,
    solution: Option<Solution>,
}

#[derive(Deserialize)]
struct Solution {
    row: Vec<f64>,
    col: Vec<f64>,
}

/// Whether `dir` is an LP policy folder.
pub fn is_lp(dir: &Path) -> bool {
    dir.join(LP_FILE).is_file()
}

/// Reads `dir/lp_policy.json` for `game`: all checked (the park and agents it was trained for,
/// the distributions, every support deployment), or an error naming the file.
pub fn load(dir: &Path, game: &Game) -> Result<MixedDeployment, DeploymentError> {
    load_with_scenario(dir, game).map(|(p, _)| p)
}

/// [`load`], with the scenario the policy was trained on.
pub fn load_with_scenario(dir: &Path, game: &Game) -> Result<(MixedDeployment, Scenario), DeploymentError> {
    let path = dir.join(LP_FILE);
    let err = |message: String| DeploymentError { path: path.clone(), message };
    let text = std::fs::read_to_string(&path).map_err(|e| err(format!("cannot read: {e}")))?;
    let f: File = serde_json::from_str(&text).map_err(|e| err(format!("not a valid LP policy: {e}")))?;
    if let Some(m) = f.scenario.trained_mismatch(game.scenario()) {
        return Err(err(m));
    }
    let sol = f.oracle.solution.ok_or_else(|| err("the solution does not match the support allocations".into()))?;
    let p = MixedDeployment::new(
        game,
        (f.oracle.defenders, sol.row),
        (f.oracle.attackers, sol.col),
        format!("LP allocation policy {}", dir.display()),
    )
    .map_err(err)?;
    Ok((p, f.scenario))
}
