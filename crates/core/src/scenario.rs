//! A scenario: every number of the game (contract §1), with the contract's defaults, and its checks.
//!
//! Parsing from TOML and reading density files live in `gsg-scenario`; this module only holds
//! the data and validates it, so the core stays free of I/O.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The smallest grid the patrolling network's two 3x3 convolutions accept.
pub const MIN_GRID: usize = 5;
/// A generous upper bound; cells are indexed with `u16` in hot paths.
pub const MAX_GRID: usize = 128;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// A short name, e.g. `ss-15`.
    pub name: String,
    pub park: ParkConfig,
    pub agents: AgentsConfig,
    pub patrol: PatrolConfig,
    pub rewards: RewardConfig,
    pub attacker: AttackerConfig,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DensityKind {
    /// i.i.d. uniform, max-normalised.
    Random,
    /// River, road and boundary ranks (supplementary "Animal Densities").
    Spatial,
    /// Read from `park.density_file` (CSV or PNG grey levels).
    File,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ParkConfig {
    /// `N` of the `N x N` grid.
    pub grid: usize,
    pub density: DensityKind,
    /// For `density = "file"`: a CSV or PNG path, relative to the scenario file.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub density_file: Option<String>,
    /// Seeds the random density and the spatial river/road (not the episodes).
    pub seed: u64,
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentsConfig {
    pub drones: usize,
    pub rangers: usize,
    pub attackers: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PatrolConfig {
    /// `T`, the number of patrolling steps; absent means `3 * grid`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub steps: Option<usize>,
    /// Probability that a drone misses an attacker in its cell (false negatives only).
    pub beta: f64,
    /// Probability that an attacker misses a drone's signal.
    pub kappa: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardConfig {
    /// `r_capture`, per captured attacker.
    pub capture: f64,
    /// `r_attack`: an attack on cell `c` costs `r_attack * d(c)`.
    pub attack: f64,
    /// `r_comm_hit`: a drone's signal/notify with a detection.
    pub comm_hit: f64,
    /// `r_comm_miss`: a drone's signal/notify without a detection (a penalty, so negative).
    pub comm_miss: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AttackerConfig {
    /// The score map's learning rate across episodes (`score += rate * (s_av - score)`).
    pub score_rate: f64,
    /// Weight of the density in `s_av = w * d + (1 - w) * dr`.
    pub density_weight: f64,
}

impl Default for Scenario {
    fn default() -> Self {
        Scenario {
            name: "custom".into(),
            park: ParkConfig::default(),
            agents: AgentsConfig::default(),
            patrol: PatrolConfig::default(),
            rewards: RewardConfig::default(),
            attacker: AttackerConfig::default(),
        }
    }
}

impl Default for ParkConfig {
    fn default() -> Self {
        ParkConfig { grid: 15, density: DensityKind::Spatial, density_file: None, seed: 0 }
    }
}

impl Default for AgentsConfig {
    fn default() -> Self {
        AgentsConfig { drones: 3, rangers: 2, attackers: 1 }
    }
}

impl Default for PatrolConfig {
    fn default() -> Self {
        PatrolConfig { steps: None, beta: 0.0, kappa: 0.0 }
    }
}

impl Default for RewardConfig {
    fn default() -> Self {
        RewardConfig { capture: 5.0, attack: 1.0, comm_hit: 0.1, comm_miss: -0.1 }
    }
}

impl Default for AttackerConfig {
    fn default() -> Self {
        AttackerConfig { score_rate: 0.1, density_weight: 0.5 }
    }
}

/// A scenario field that breaks a rule. `field` is the TOML path, e.g. `patrol.beta`.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("field `{field}`: {message}")]
pub struct ScenarioError {
    pub field: &'static str,
    pub message: String,
}

fn bad(field: &'static str, message: impl Into<String>) -> ScenarioError {
    ScenarioError { field, message: message.into() }
}

fn probability(field: &'static str, x: f64) -> Result<(), ScenarioError> {
    if !(0.0..=1.0).contains(&x) {
        return Err(bad(field, format!("{x} is outside [0, 1]")));
    }
    Ok(())
}

fn finite(field: &'static str, x: f64) -> Result<(), ScenarioError> {
    if !x.is_finite() {
        return Err(bad(field, format!("{x} is not a finite number")));
    }
    Ok(())
}

impl Scenario {
    /// `T`: the scenario's number of patrolling steps.
    pub fn horizon(&self) -> usize {
        self.patrol.steps.unwrap_or(3 * self.park.grid)
    }

    pub fn n_defenders(&self) -> usize {
        self.agents.drones + self.agents.rangers
    }

    /// Checks every rule a scenario must keep; the first broken one is returned.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let n = self.park.grid;
        if n < MIN_GRID {
            return Err(bad(
                "park.grid",
                format!("{n} is too small: the patrolling network's convolutions need N >= {MIN_GRID}"),
            ));
        }
        if n > MAX_GRID {
            return Err(bad("park.grid", format!("{n} is larger than the supported {MAX_GRID}")));
        }
        match (self.park.density, &self.park.density_file) {
            (DensityKind::File, None) => {
                return Err(bad("park.density_file", "density = \"file\" needs a density_file (CSV or PNG)"));
            }
            (DensityKind::Random | DensityKind::Spatial, Some(_)) => {
                return Err(bad("park.density_file", "is only read when density = \"file\""));
            }
            _ => {}
        }
        let cells = n * n;
        let a = &self.agents;
        if a.drones + a.rangers == 0 {
            return Err(bad("agents", "the defender needs at least one drone or ranger"));
        }
        if a.drones + a.rangers > cells {
            return Err(bad(
                "agents",
                format!(
                    "{} drones + {} rangers need distinct cells but the {n}x{n} park has {cells}",
                    a.drones, a.rangers
                ),
            ));
        }
        if a.attackers == 0 {
            return Err(bad("agents.attackers", "at least one attacker is needed"));
        }
        if a.attackers > cells {
            return Err(bad(
                "agents.attackers",
                format!("{} attackers need distinct cells but the park has {cells}", a.attackers),
            ));
        }
        if a.drones.max(a.rangers).max(a.attackers) > u16::MAX as usize {
            return Err(bad("agents", "too many agents"));
        }
        if let Some(t) = self.patrol.steps {
            if t == 0 {
                return Err(bad("patrol.steps", "must be at least 1"));
            }
            if t > 100_000 {
                return Err(bad("patrol.steps", format!("{t} is larger than the supported 100000")));
            }
        }
        probability("patrol.beta", self.patrol.beta)?;
        probability("patrol.kappa", self.patrol.kappa)?;
        let r = &self.rewards;
        finite("rewards.capture", r.capture)?;
        finite("rewards.attack", r.attack)?;
        finite("rewards.comm_hit", r.comm_hit)?;
        finite("rewards.comm_miss", r.comm_miss)?;
        probability("attacker.score_rate", self.attacker.score_rate)?;
        probability("attacker.density_weight", self.attacker.density_weight)?;
        Ok(())
    }

    /// Why a policy trained on `self` cannot play `playing` (another park or other agents), in
    /// words; `None` when it can (beta, kappa, rewards may differ: the loaders note those).
    pub fn trained_mismatch(&self, playing: &Scenario) -> Option<String> {
        (self.park != playing.park || self.agents != playing.agents).then(|| {
            format!(
                "trained on {} ({}x{} park {:?}, {:?}), the scenario is {} ({}x{} park {:?}, {:?})",
                self.name,
                self.park.grid,
                self.park.grid,
                self.park.density,
                self.agents,
                playing.name,
                playing.park.grid,
                playing.park.grid,
                playing.park.density,
                playing.agents
            )
        })
    }

    /// The named presets: `{ss,sr,ms,mr}-{10,15}` (S/M: one or two attackers; S/R: spatial or
    /// random density), and the large parks `big-25` and `big-50` (8 drones, 5 rangers, 4
    /// attackers, spatial density).
    pub fn preset(name: &str) -> Option<Scenario> {
        let (setting, grid) = name.split_once('-')?;
        if setting == "big" {
            // The large parks of issue 12 (beyond the paper): 8 drones, 5 rangers, 4 attackers
            // on a spatial density.
            let grid: usize = match grid {
                "25" => 25,
                "50" => 50,
                _ => return None,
            };
            return Some(Scenario {
                name: name.to_string(),
                park: ParkConfig { grid, density: DensityKind::Spatial, density_file: None, seed: 0 },
                agents: AgentsConfig { drones: 8, rangers: 5, attackers: 4 },
                ..Scenario::default()
            });
        }
        let grid: usize = match grid {
            "10" => 10,
            "15" => 15,
            _ => return None,
        };
        let (attackers, density) = match setting {
            "ss" => (1, DensityKind::Spatial),
            "sr" => (1, DensityKind::Random),
            "ms" => (2, DensityKind::Spatial),
            "mr" => (2, DensityKind::Random),
            _ => return None,
        };
        Some(Scenario {
            name: name.to_string(),
            park: ParkConfig { grid, density, density_file: None, seed: 0 },
            agents: AgentsConfig { drones: 3, rangers: 2, attackers },
            ..Scenario::default()
        })
    }

    pub const PRESETS: [&'static str; 10] =
        ["ss-10", "sr-10", "ms-10", "mr-10", "ss-15", "sr-15", "ms-15", "mr-15", "big-25", "big-50"];
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_follow_the_spec() {
        for name in Scenario::PRESETS {
            let s = Scenario::preset(name).unwrap();
            s.validate().unwrap();
            assert_eq!(s.horizon(), 3 * s.park.grid);
            let agents = (s.agents.drones, s.agents.rangers);
            assert_eq!(agents, if name.starts_with("big") { (8, 5) } else { (3, 2) }, "{name}");
        }
        assert_eq!(Scenario::preset("big-50").unwrap().agents.attackers, 4);
        assert!(Scenario::preset("big-15").is_none());
        assert_eq!(Scenario::preset("ms-15").unwrap().agents.attackers, 2);
        assert_eq!(Scenario::preset("sr-10").unwrap().park.density, DensityKind::Random);
        assert!(Scenario::preset("xx-15").is_none());
        assert!(Scenario::preset("ss-12").is_none());
    }

    #[test]
    fn each_rule_names_its_field() {
        let base = Scenario::preset("ss-10").unwrap();
        type Edit = Box<dyn Fn(&mut Scenario)>;
        let cases: Vec<(Edit, &str)> = vec![
            (Box::new(|s| s.patrol.beta = 1.5), "patrol.beta"),
            (Box::new(|s| s.patrol.kappa = -0.1), "patrol.kappa"),
            (Box::new(|s| s.park.grid = 4), "park.grid"),
            (Box::new(|s| s.agents.drones = 100), "agents"),
            (Box::new(|s| s.agents.attackers = 0), "agents.attackers"),
            (Box::new(|s| s.patrol.steps = Some(0)), "patrol.steps"),
            (Box::new(|s| s.rewards.capture = f64::NAN), "rewards.capture"),
            (Box::new(|s| s.park.density = DensityKind::File), "park.density_file"),
            (Box::new(|s| s.attacker.score_rate = 2.0), "attacker.score_rate"),
        ];
        for (edit, field) in cases {
            let mut s = base.clone();
            edit(&mut s);
            let e = s.validate().unwrap_err();
            assert_eq!(e.field, field, "{e}");
            assert!(e.to_string().contains(field));
        }
    }
}
