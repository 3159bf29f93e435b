//! Playing whole episodes with a patrol policy: the loop that simulation, evaluation and tests
//! share.

use crate::agent::DroneAction;
use crate::env::Env;
use crate::game::{Allocation, AllocationError};
use crate::grid::Move;
use crate::policy::{PatrolPolicy, PolicyContext};
use crate::trace::{self, TraceLine};
use crate::world::{EpisodeTotals, StepError};

#[derive(Debug, thiserror::Error)]
pub enum RolloutError {
    #[error(transparent)]
    Allocation(#[from] AllocationError),
    #[error(transparent)]
    Step(#[from] StepError),
}

/// Plays episode `episode` from `allocation` to its end with `policy`; every trace line goes
/// to `on_line` (pass `|_| {}` to skip tracing). Returns the episode's totals.
pub fn play_episode(
    env: &mut Env,
    policy: &mut dyn PatrolPolicy,
    seed: u64,
    episode: u64,
    allocation: &Allocation,
    mut on_line: impl FnMut(TraceLine),
) -> Result<EpisodeTotals, RolloutError> {
    env.reset_with(episode, allocation)?;
    let (nd, nr) = (env.game().n_drones(), env.game().n_rangers());
    let mut drones = vec![DroneAction::STAY; nd];
    let mut rangers = vec![Move::Stay; nr];
    on_line(trace::episode_record(env.world()));
    loop {
        let ctx = PolicyContext { seed, episode, t: env.world().t() };
        policy.act(&ctx, env.drone_observations(), env.ranger_observations(), &mut drones, &mut rangers);
        let done = {
            let r = env.step(&drones, &rangers)?;
            r.terminated || r.truncated
        };
        on_line(trace::step_record(env.world()));
        if done {
            break;
        }
    }
    on_line(trace::summary_record(env.world()));
    Ok(env.world().totals().clone())
}

/// Mean and standard deviation.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MeanSd {
    pub mean: f64,
    pub sd: f64,
}

impl MeanSd {
    pub fn of(xs: &[f64]) -> MeanSd {
        if xs.is_empty() {
            return MeanSd::default();
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        MeanSd { mean, sd }
    }
}

/// One seed's evaluation: `episodes` episodes with uniform random allocations of both sides.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SeedEval {
    pub seed: u64,
    pub episodes: u64,
    pub utility: MeanSd,
    pub captures: f64,
    pub fled: f64,
    pub damage: f64,
}

/// Evaluation over several seeds: per-seed means, and their mean and standard deviation.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Evaluation {
    pub policy: String,
    pub seeds: Vec<SeedEval>,
    /// Mean and standard deviation over seeds of the per-seed mean utility.
    pub utility: MeanSd,
    pub captures: MeanSd,
    pub fled: MeanSd,
    pub damage: MeanSd,
}

/// Plays `episodes` episodes per seed (a fresh environment per seed, so each seed's attacker
/// starts with a fresh score map) and summarises them.
pub fn evaluate(
    game: &std::sync::Arc<crate::game::Game>,
    policy: &mut dyn PatrolPolicy,
    seeds: &[u64],
    episodes: u64,
) -> Result<Evaluation, RolloutError> {
    let mut per_seed = Vec::with_capacity(seeds.len());
    for &seed in seeds {
        let mut env = Env::new(std::sync::Arc::clone(game), seed);
        let (mut u, mut c, mut f, mut d) = (Vec::new(), 0.0, 0.0, 0.0);
        for ep in 0..episodes {
            let alloc = Allocation::uniform(game, seed, ep);
            let t = play_episode(&mut env, policy, seed, ep, &alloc, |_| {})?;
            u.push(t.defender_utility);
            c += t.captures as f64;
            f += t.fled as f64;
            d += t.damage;
        }
        let e = episodes.max(1) as f64;
        per_seed.push(SeedEval {
            seed,
            episodes,
            utility: MeanSd::of(&u),
            captures: c / e,
            fled: f / e,
            damage: d / e,
        });
    }
    let col = |g: fn(&SeedEval) -> f64| MeanSd::of(&per_seed.iter().map(g).collect::<Vec<_>>());
    Ok(Evaluation {
        policy: policy.name().to_string(),
        utility: col(|s| s.utility.mean),
        captures: col(|s| s.captures),
        fled: col(|s| s.fled),
        damage: col(|s| s.damage),
        seeds: per_seed,
    })
}
