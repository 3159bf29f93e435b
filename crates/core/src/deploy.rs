//! Deployments: where each side's start cells come from when a game is played or served
//! (contract §2, the allocation stage). A side is drawn from a policy, fixed by a plan, or
//! uniform; every draw is keyed by `(seed, episode)`, so any process draws the same cells.
//!
//! The policy is a trait object: learned and LP policies live in gsg-learn (libtorch), and the
//! light node binary, which does not link libtorch, plays planned and uniform sides with this
//! same type.

use serde::{Deserialize, Serialize};

use crate::game::{Allocation, AllocationError, Game};
use crate::grid::Cell;
use crate::rng::{Purpose, RngKey};

/// Which side an allocation belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    Defender,
    Attacker,
}

impl Side {
    pub const BOTH: [Side; 2] = [Side::Defender, Side::Attacker];
    pub const fn name(self) -> &'static str {
        match self {
            Side::Defender => "defender",
            Side::Attacker => "attacker",
        }
    }
    /// The side's number in keyed draws (`Purpose::Custom`).
    pub const fn code(self) -> u32 {
        match self {
            Side::Defender => 101,
            Side::Attacker => 102,
        }
    }
    /// Agents of this side in `game`.
    pub fn agents(self, game: &Game) -> usize {
        match self {
            Side::Defender => game.n_defenders(),
            Side::Attacker => game.n_attackers(),
        }
    }
}

/// One side's cells of an allocation: drones then rangers, or attackers.
pub type SideCells = Vec<Cell>;

/// The cells of `side` in a full allocation.
pub fn side_cells(a: Allocation, side: Side) -> SideCells {
    match side {
        Side::Defender => a.drones.into_iter().chain(a.rangers).collect(),
        Side::Attacker => a.attackers,
    }
}

/// An allocation policy as the game plays it: a keyed draw of one side's cells.
pub trait DeploymentPolicy {
    /// The cells of `side` for `(seed, episode)`: the same in every process.
    fn sample(&self, side: Side, seed: u64, episode: u64) -> SideCells;
    /// The policy in words (the allocator's answer says it).
    fn describe(&self) -> String;
}

/// Where one side's deployments come from.
#[derive(Clone)]
pub enum SideSource {
    /// The same cells every episode (a planned deployment).
    Fixed(SideCells),
    /// Drawn from an allocation policy.
    Policy(std::rc::Rc<dyn DeploymentPolicy>),
    /// `Allocation::uniform(game, seed, episode)`'s cells of that side.
    Uniform,
}

/// Both sides' sources: what `gsg simulate`, the allocator node and the evaluations play.
pub struct Deployments {
    pub game: std::sync::Arc<Game>,
    pub defender: SideSource,
    pub attacker: SideSource,
}

impl Deployments {
    pub fn uniform(game: &std::sync::Arc<Game>) -> Deployments {
        Deployments { game: std::sync::Arc::clone(game), defender: SideSource::Uniform, attacker: SideSource::Uniform }
    }

    pub fn source(&self, side: Side) -> &SideSource {
        match side {
            Side::Defender => &self.defender,
            Side::Attacker => &self.attacker,
        }
    }

    /// The cells of `side` for `(seed, episode)`: the same in every process.
    pub fn sample(&self, side: Side, seed: u64, episode: u64) -> SideCells {
        match self.source(side) {
            SideSource::Fixed(c) => c.clone(),
            SideSource::Policy(p) => p.sample(side, seed, episode),
            SideSource::Uniform => side_cells(Allocation::uniform(&self.game, seed, episode), side),
        }
    }

    /// The full allocation of `(seed, episode)`.
    pub fn allocation(&self, seed: u64, episode: u64) -> Allocation {
        let d = self.sample(Side::Defender, seed, episode);
        let nd = self.game.n_drones().min(d.len());
        Allocation {
            drones: d[..nd].to_vec(),
            rangers: d[nd..].to_vec(),
            attackers: self.sample(Side::Attacker, seed, episode),
        }
    }

    /// [`Deployments::allocation`] with the attacker's cells uniform in a share `uniform_attacker`
    /// of the episodes (a keyed draw per episode): the training starts of a patrol fine-tuned on
    /// an allocation policy, which must still meet attackers anywhere (a best response).
    pub fn allocation_mixed(&self, seed: u64, episode: u64, uniform_attacker: f64) -> Allocation {
        let mut a = self.allocation(seed, episode);
        if RngKey::new(seed, episode, 0, None, Purpose::Custom(320)).uniform() < uniform_attacker {
            a.attackers = side_cells(Allocation::uniform(&self.game, seed, episode), Side::Attacker);
        }
        a
    }

    /// Where `side`'s cells come from, in words.
    pub fn describe(&self, side: Side) -> String {
        match self.source(side) {
            SideSource::Fixed(c) => format!("planned deployment {c:?}"),
            SideSource::Policy(p) => p.describe(),
            SideSource::Uniform => "uniform: Allocation::uniform(game, seed, episode)".into(),
        }
    }
}

/// The deployment of one side drawn from a mixed strategy `probs` over `items`, keyed by
/// `(seed, episode)` and the side (the LP baseline's draw: `Purpose::Custom(400)` defender,
/// `401` attacker); `None` without items.
pub fn draw_mixed(probs: &[f64], items: &[SideCells], side: Side, seed: u64, episode: u64) -> Option<SideCells> {
    let code = if side == Side::Defender { 400 } else { 401 };
    let u = RngKey::new(seed, episode, 0, None, Purpose::Custom(code)).stream().next_f64();
    let mut acc = 0.0;
    for (p, a) in probs.iter().zip(items) {
        acc += p;
        if u < acc {
            return Some(a.clone());
        }
    }
    items.last().cloned()
}

/// A mixed strategy of both sides over pure deployments (the LP baseline's matrix-game
/// solution), checked against a game when made, so serving it cannot fail.
#[derive(Clone, Debug, PartialEq)]
pub struct MixedDeployment {
    pub defenders: Vec<SideCells>,
    pub defender_probs: Vec<f64>,
    pub attackers: Vec<SideCells>,
    pub attacker_probs: Vec<f64>,
    /// The policy in words.
    pub name: String,
}

impl MixedDeployment {
    /// Checks that each side has a deployment per probability, that the probabilities are a
    /// distribution, and that every deployment is valid in `game`; the message says which.
    pub fn new(
        game: &Game,
        (defenders, defender_probs): (Vec<SideCells>, Vec<f64>),
        (attackers, attacker_probs): (Vec<SideCells>, Vec<f64>),
        name: String,
    ) -> Result<MixedDeployment, String> {
        if defenders.is_empty() || defenders.len() != defender_probs.len() || attackers.len() != attacker_probs.len() {
            return Err("the solution does not match the support allocations".into());
        }
        let good =
            |p: &[f64]| p.iter().all(|x| x.is_finite() && *x >= -1e-9) && (p.iter().sum::<f64>() - 1.0).abs() < 1e-6;
        if !good(&defender_probs) || !good(&attacker_probs) {
            return Err("a mixed strategy is not a probability distribution".into());
        }
        // Each side is checked beside some deployment of the other; only its own faults count.
        let fault_of = |e: &AllocationError| match e {
            AllocationError::Count { role, .. } | AllocationError::OffGrid { role, .. } if *role == "attacker" => {
                Side::Attacker
            }
            AllocationError::AttackerOverlap { .. } => Side::Attacker,
            _ => Side::Defender,
        };
        let any_att = attackers.first().cloned().unwrap_or_default();
        for (i, d) in defenders.iter().enumerate() {
            match crate::game::validate_sides(game, d, &any_att) {
                Err(e) if fault_of(&e) == Side::Defender => {
                    return Err(format!("defender support allocation {i}: {e}"));
                }
                _ => {}
            }
        }
        for (j, a) in attackers.iter().enumerate() {
            match crate::game::validate_sides(game, &defenders[0], a) {
                Err(e) if fault_of(&e) == Side::Attacker => {
                    return Err(format!("attacker support allocation {j}: {e}"));
                }
                _ => {}
            }
        }
        Ok(MixedDeployment { defenders, defender_probs, attackers, attacker_probs, name })
    }
}

impl DeploymentPolicy for MixedDeployment {
    fn sample(&self, side: Side, seed: u64, episode: u64) -> SideCells {
        let (p, items) = match side {
            Side::Defender => (&self.defender_probs, &self.defenders),
            Side::Attacker => (&self.attacker_probs, &self.attackers),
        };
        draw_mixed(p, items, side, seed, episode).unwrap_or_default()
    }
    fn describe(&self) -> String {
        self.name.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mixed_deployment_draws_by_its_probabilities_and_refuses_bad_ones() {
        let s = crate::Scenario::preset("ss-10").unwrap();
        let game = Game::new(s, crate::DensityMap::random(10, 0)).unwrap();
        let def = |k: usize| (0..5).map(|i| Cell::new(i, k)).collect::<SideCells>();
        let att = |k: usize| vec![Cell::new(9, k)];
        let m = MixedDeployment::new(
            &game,
            (vec![def(0), def(1)], vec![0.25, 0.75]),
            (vec![att(0)], vec![1.0]),
            "lp".into(),
        )
        .unwrap();
        let n = 4000;
        let second = (0..n).filter(|&e| m.sample(Side::Defender, 1, e) == def(1)).count() as f64 / n as f64;
        assert!((second - 0.75).abs() < 0.03, "{second}");
        assert!((0..50).all(|e| m.sample(Side::Attacker, 1, e) == att(0)));
        assert_eq!(m.sample(Side::Defender, 2, 9), m.sample(Side::Defender, 2, 9));
        let bad = |d: (Vec<SideCells>, Vec<f64>), a: (Vec<SideCells>, Vec<f64>)| {
            MixedDeployment::new(&game, d, a, "x".into())
        };
        assert!(bad((vec![def(0)], vec![0.5]), (vec![att(0)], vec![1.0])).unwrap_err().contains("probability"));
        assert!(bad((vec![def(0)], vec![1.0, 0.0]), (vec![att(0)], vec![1.0])).unwrap_err().contains("support"));
        let off = vec![Cell::new(10, 0)];
        assert!(
            bad((vec![def(0)], vec![1.0]), (vec![off], vec![1.0]))
                .unwrap_err()
                .contains("attacker support allocation 0")
        );
        let overlap = vec![Cell::new(0, 0); 5];
        assert!(
            bad((vec![overlap], vec![1.0]), (vec![att(0)], vec![1.0]))
                .unwrap_err()
                .contains("defender support allocation 0")
        );
    }

    struct Corner;
    impl DeploymentPolicy for Corner {
        fn sample(&self, side: Side, _: u64, episode: u64) -> SideCells {
            let n = if side == Side::Defender { 5 } else { 2 };
            (0..n).map(|k| Cell::new(k, episode as usize % 10)).collect()
        }
        fn describe(&self) -> String {
            "corner".into()
        }
    }

    #[test]
    fn each_side_comes_from_its_own_source() {
        let s = crate::Scenario::preset("ms-10").unwrap();
        let game = Game::new(s, crate::DensityMap::random(10, 0)).unwrap();
        let mut d = Deployments::uniform(&game);
        assert_eq!(d.allocation(3, 7), Allocation::uniform(&game, 3, 7));
        d.defender = SideSource::Policy(std::rc::Rc::new(Corner));
        d.attacker = SideSource::Fixed(vec![Cell::new(9, 9), Cell::new(0, 0)]);
        let a = d.allocation(3, 7);
        assert_eq!(a.drones, [Cell::new(0, 7), Cell::new(1, 7), Cell::new(2, 7)]);
        assert_eq!(a.rangers, [Cell::new(3, 7), Cell::new(4, 7)]);
        assert_eq!(a.attackers, [Cell::new(9, 9), Cell::new(0, 0)]);
        assert_eq!(d.describe(Side::Defender), "corner");
        assert!(d.describe(Side::Attacker).starts_with("planned deployment"));
    }
}
