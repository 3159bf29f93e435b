//! The LP baseline, in the spirit of GUARDSS (Bondi et al. 2020) but not GUARDSS itself: a
//! zero-sum matrix game between sampled defender allocations and sampled attacker allocations,
//! payoffs estimated by simulating the patrolling stage, solved by linear programming
//! (`max v s.t. sum_i x_i M[i][j] >= v for all j, sum x = 1, x >= 0`), and grown by double
//! oracle (McMahan, Gordon & Blum 2003): each round adds each side's best response, among
//! sampled candidate allocations, to the other's current mixed strategy, until neither side
//! improves.

use good_lp::{Expression, Solution, SolverModel, Variable, constraint, variable, variables};
use serde::{Deserialize, Serialize};

use crate::embed::SideCells;

/// Plays allocation pairs (defender cells, attacker cells), one episode each, returning the
/// defender's payoffs.
pub type Estimator<'a> = dyn FnMut(&[(SideCells, SideCells)]) -> Vec<f64> + 'a;

/// A matrix game's solution: the row player's (maximiser's) and column player's mixed
/// strategies and the value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MatrixSolution {
    pub row: Vec<f64>,
    pub col: Vec<f64>,
    pub value: f64,
}

#[derive(Debug, thiserror::Error)]
#[error("linear program: {0}")]
pub struct LpError(String);

fn maximin(m: &[Vec<f64>]) -> Result<(Vec<f64>, f64), LpError> {
    let rows = m.len();
    let cols = m.first().map_or(0, Vec::len);
    if rows == 0 || cols == 0 {
        return Err(LpError("empty payoff matrix".into()));
    }
    let mut vars = variables!();
    let v = vars.add(variable());
    let xs: Vec<Variable> = (0..rows).map(|_| vars.add(variable().min(0.0))).collect();
    let mut model = vars.maximise(v).using(good_lp::microlp);
    for j in 0..cols {
        let e: Expression = xs.iter().zip(m).map(|(x, row)| row[j] * *x).sum();
        model = model.with(constraint!(e >= v));
    }
    let total: Expression = xs.iter().copied().sum();
    model = model.with(constraint!(total == 1.0));
    let sol = model.solve().map_err(|e| LpError(e.to_string()))?;
    let x: Vec<f64> = xs.iter().map(|x| sol.value(*x).max(0.0)).collect();
    let s: f64 = x.iter().sum();
    Ok((x.iter().map(|p| p / s).collect(), sol.value(v)))
}

/// Solves the zero-sum game with payoff `m[i][j]` to the row player (the defender).
pub fn solve_matrix_game(m: &[Vec<f64>]) -> Result<MatrixSolution, LpError> {
    let (row, value) = maximin(m)?;
    // The column player's strategy: the maximin of the negated transpose.
    let cols = m.first().map_or(0, Vec::len);
    let t: Vec<Vec<f64>> = (0..cols).map(|j| m.iter().map(|r| -r[j]).collect()).collect();
    let (col, _) = maximin(&t)?;
    Ok(MatrixSolution { row, col, value })
}

/// The double-oracle state: support allocations and the estimated payoff matrix.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct DoubleOracle {
    pub defenders: Vec<SideCells>,
    pub attackers: Vec<SideCells>,
    /// `payoff[i][j]`: mean defender payoff of defender allocation i vs attacker allocation j.
    pub payoff: Vec<Vec<f64>>,
    pub solution: Option<MatrixSolution>,
    pub rounds: usize,
}

impl DoubleOracle {
    /// Adds rows/columns and fills the missing entries with `estimate(defender, attacker)`.
    pub fn grow(&mut self, new_defenders: Vec<SideCells>, new_attackers: Vec<SideCells>, estimate: &mut Estimator<'_>) {
        let (r0, c0) = (self.defenders.len(), self.attackers.len());
        self.defenders.extend(new_defenders);
        self.attackers.extend(new_attackers);
        let (r1, c1) = (self.defenders.len(), self.attackers.len());
        let mut todo = Vec::new();
        for i in 0..r1 {
            for j in 0..c1 {
                if i >= r0 || j >= c0 {
                    todo.push((i, j));
                }
            }
        }
        let pairs: Vec<(SideCells, SideCells)> =
            todo.iter().map(|&(i, j)| (self.defenders[i].clone(), self.attackers[j].clone())).collect();
        let vals = if pairs.is_empty() { vec![] } else { estimate(&pairs) };
        self.payoff.resize(r1, vec![]);
        for row in &mut self.payoff {
            row.resize(c1, 0.0);
        }
        for ((i, j), v) in todo.into_iter().zip(vals) {
            self.payoff[i][j] = v;
        }
    }

    pub fn solve(&mut self) -> Result<&MatrixSolution, LpError> {
        self.solution = Some(solve_matrix_game(&self.payoff)?);
        Ok(self.solution.as_ref().expect("just set"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matching_pennies_has_value_zero_and_uniform_strategies() {
        let s = solve_matrix_game(&[vec![1.0, -1.0], vec![-1.0, 1.0]]).unwrap();
        assert!(s.value.abs() < 1e-9, "{s:?}");
        for p in s.row.iter().chain(&s.col) {
            assert!((p - 0.5).abs() < 1e-9, "{s:?}");
        }
    }

    #[test]
    fn a_known_2x3_game() {
        // Row player: [[3, -1, 2], [-2, 4, 1]]. The column player mixes columns 0 and 1:
        // value = (3*4 - (-1)(-2)) / (3 + 4 + 1 + 2) = 10/10 = 1, row = (0.6, 0.4).
        let s = solve_matrix_game(&[vec![3.0, -1.0, 2.0], vec![-2.0, 4.0, 1.0]]).unwrap();
        assert!((s.value - 1.0).abs() < 1e-9, "{s:?}");
        assert!((s.row[0] - 0.6).abs() < 1e-9 && (s.row[1] - 0.4).abs() < 1e-9, "{s:?}");
        assert!((s.col[0] - 0.5).abs() < 1e-9 && (s.col[1] - 0.5).abs() < 1e-9 && s.col[2].abs() < 1e-9, "{s:?}");
    }

    #[test]
    fn rock_paper_scissors_and_a_saddle_point() {
        let rps = solve_matrix_game(&[vec![0.0, -1.0, 1.0], vec![1.0, 0.0, -1.0], vec![-1.0, 1.0, 0.0]]).unwrap();
        assert!(rps.value.abs() < 1e-9);
        assert!(rps.row.iter().all(|p| (p - 1.0 / 3.0).abs() < 1e-9));
        // A pure saddle at (row 1, col 0): value 2.
        let s = solve_matrix_game(&[vec![1.0, 5.0], vec![2.0, 3.0]]).unwrap();
        assert!(
            (s.value - 2.0).abs() < 1e-9 && (s.row[1] - 1.0).abs() < 1e-9 && (s.col[0] - 1.0).abs() < 1e-9,
            "{s:?}"
        );
    }

    #[test]
    fn double_oracle_fills_only_new_entries() {
        let mut d = DoubleOracle::default();
        let mut calls = 0;
        let c = |r: usize| vec![gsg_core::Cell::new(r, 0)];
        let mut est = |pairs: &[(SideCells, SideCells)]| {
            calls += pairs.len();
            pairs.iter().map(|(a, b)| (a[0].row as f64) - (b[0].row as f64)).collect()
        };
        d.grow(vec![c(1), c(2)], vec![c(0)], &mut est);
        d.grow(vec![c(3)], vec![c(1)], &mut est);
        assert_eq!(calls, 2 + 4);
        assert_eq!(d.payoff, vec![vec![1.0, 0.0], vec![2.0, 1.0], vec![3.0, 2.0]]);
        let s = d.solve().unwrap();
        assert!((s.value - 2.0).abs() < 1e-9);
    }
}

/// Settings of the double-oracle run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LpConfig {
    /// Random allocations per side to start from.
    pub initial: usize,
    /// Candidate allocations per side and round for the best-response oracle.
    pub candidates: usize,
    /// Simulated episodes per payoff entry.
    pub episodes_per_entry: usize,
    pub max_rounds: usize,
    /// A best response must beat the current value by this much to be added.
    pub epsilon: f64,
}

impl Default for LpConfig {
    fn default() -> Self {
        LpConfig { initial: 4, candidates: 16, episodes_per_entry: 4, max_rounds: 20, epsilon: 0.05 }
    }
}

/// One double-oracle round's record.
#[derive(Clone, Debug, Serialize)]
pub struct RoundLog {
    pub round: usize,
    pub value: f64,
    pub defenders: usize,
    pub attackers: usize,
    pub added_defender: bool,
    pub added_attacker: bool,
}

/// Runs double oracle. `estimate` plays pairs (one episode each); `draw(side_is_defender, n)`
/// draws candidate allocations. Stops when neither side's best response improves by
/// `epsilon`, or after `max_rounds`.
pub fn double_oracle(
    cfg: &LpConfig,
    estimate: &mut Estimator<'_>,
    draw: &mut dyn FnMut(bool, usize) -> Vec<SideCells>,
    on_round: &mut dyn FnMut(&RoundLog),
) -> Result<DoubleOracle, LpError> {
    let k = cfg.episodes_per_entry.max(1);
    // Mean payoff of each pair over k episodes.
    let mut mean_est = |pairs: &[(SideCells, SideCells)]| -> Vec<f64> {
        let rep: Vec<(SideCells, SideCells)> = pairs.iter().flat_map(|p| std::iter::repeat_n(p.clone(), k)).collect();
        estimate(&rep).chunks(k).map(|c| c.iter().sum::<f64>() / k as f64).collect()
    };
    let mut d = DoubleOracle::default();
    let (d0, a0) = (draw(true, cfg.initial.max(1)), draw(false, cfg.initial.max(1)));
    d.grow(d0, a0, &mut mean_est);
    for round in 0..cfg.max_rounds {
        let s = d.solve()?.clone();
        // Defender's best response among candidates to the attacker's mix.
        let support_a: Vec<usize> = (0..d.attackers.len()).filter(|&j| s.col[j] > 1e-9).collect();
        let support_d: Vec<usize> = (0..d.defenders.len()).filter(|&i| s.row[i] > 1e-9).collect();
        let cand_d = draw(true, cfg.candidates);
        let cand_a = draw(false, cfg.candidates);
        let mut pairs = Vec::new();
        for c in &cand_d {
            for &j in &support_a {
                pairs.push((c.clone(), d.attackers[j].clone()));
            }
        }
        for c in &cand_a {
            for &i in &support_d {
                pairs.push((d.defenders[i].clone(), c.clone()));
            }
        }
        let vals = mean_est(&pairs);
        let (vd, va) = vals.split_at(cand_d.len() * support_a.len());
        let best_d = vd
            .chunks(support_a.len().max(1))
            .map(|ch| ch.iter().zip(&support_a).map(|(v, &j)| v * s.col[j]).sum::<f64>())
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(&b.1));
        let best_a = va
            .chunks(support_d.len().max(1))
            .map(|ch| ch.iter().zip(&support_d).map(|(v, &i)| v * s.row[i]).sum::<f64>())
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let add_d = best_d.filter(|&(_, v)| v > s.value + cfg.epsilon).map(|(i, _)| cand_d[i].clone());
        let add_a = best_a.filter(|&(_, v)| v < s.value - cfg.epsilon).map(|(i, _)| cand_a[i].clone());
        let log = RoundLog {
            round,
            value: s.value,
            defenders: d.defenders.len(),
            attackers: d.attackers.len(),
            added_defender: add_d.is_some(),
            added_attacker: add_a.is_some(),
        };
        on_round(&log);
        d.rounds = round + 1;
        if add_d.is_none() && add_a.is_none() {
            break;
        }
        d.grow(add_d.into_iter().collect(), add_a.into_iter().collect(), &mut mean_est);
    }
    d.solve()?;
    Ok(d)
}

/// A solved LP baseline as a policy: each side's mixed strategy over its support allocations.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LpPolicy {
    pub format: String,
    pub scenario: gsg_core::Scenario,
    pub config: LpConfig,
    pub seed: u64,
    pub oracle: DoubleOracle,
    /// Format 1 only: newer runs keep wall times in `timing.json`, so this file is a function of
    /// the seed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_time_s: Option<f64>,
    pub patrol_policy: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evaluation: Option<serde_json::Value>,
    pub code_version: String,
}

pub use gsg_scenario::lp_policy::LP_FILE;

impl LpPolicy {
    /// A deployment of one side drawn from its mixed strategy, keyed by `(seed, episode)`.
    pub fn sample(&self, defender: bool, seed: u64, episode: u64) -> Option<SideCells> {
        let sol = self.oracle.solution.as_ref()?;
        let side = if defender { gsg_core::Side::Defender } else { gsg_core::Side::Attacker };
        let (probs, items) =
            if defender { (&sol.row, &self.oracle.defenders) } else { (&sol.col, &self.oracle.attackers) };
        gsg_core::deploy::draw_mixed(probs, items, side, seed, episode)
    }

    pub fn save(&self, dir: &std::path::Path) -> Result<(), crate::policy::PolicyError> {
        let path = dir.join(LP_FILE);
        let text = serde_json::to_string_pretty(self).map_err(|e| crate::policy::file_err(&path, e.to_string()))?;
        std::fs::write(&path, text + "\n").map_err(|e| crate::policy::file_err(&path, e.to_string()))
    }

    /// Reads the whole file (training metadata); serving reads and checks it through
    /// `gsg_scenario::lp_policy::load`, which `AllocationPolicy::load` calls.
    pub fn load(dir: &std::path::Path) -> Result<LpPolicy, crate::policy::PolicyError> {
        let path = dir.join(LP_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| crate::policy::file_err(&path, e.to_string()))?;
        serde_json::from_str(&text).map_err(|e| crate::policy::file_err(&path, format!("not a valid LP policy: {e}")))
    }
}
