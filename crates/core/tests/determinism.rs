//! contract §1 "Randomness" and §4: a run is a pure function of its seed.

use std::sync::Arc;

use gsg_core::rollout::play_episode;
use gsg_core::trace::TraceLine;
use gsg_core::{
    Allocation, DensityMap, DroneAction, Env, Game, Move, PolicyContext, RandomPatrol, Scenario, StayPatrol, VecEnv,
};

/// Two attackers, random density, noisy detection and signals: every random stream in play.
fn game(grid_preset: &str) -> Arc<Game> {
    let mut s = Scenario::preset(grid_preset).unwrap();
    s.patrol.beta = 0.25;
    s.patrol.kappa = 0.25;
    let d = DensityMap::random(s.park.grid, s.park.seed);
    Game::new(s, d).unwrap()
}

fn trace(game: &Arc<Game>, seed: u64, episodes: u64) -> Vec<TraceLine> {
    let mut env = Env::new(Arc::clone(game), seed);
    let mut lines = Vec::new();
    for ep in 0..episodes {
        let a = Allocation::uniform(game, seed, ep);
        play_episode(&mut env, &mut RandomPatrol, seed, ep, &a, |l| lines.push(l)).unwrap();
    }
    lines
}

fn steps(lines: &[TraceLine]) -> usize {
    lines.iter().filter(|l| matches!(l, TraceLine::Step(_))).count()
}

#[test]
fn the_same_seed_gives_the_same_trace() {
    let g = game("mr-10");
    let a = trace(&g, 7, 6);
    let b = trace(&g, 7, 6);
    assert_eq!(a, b);
    // The trace has one episode line, the steps and one summary line per episode.
    let episodes = a.iter().filter(|l| matches!(l, TraceLine::Episode(_))).count();
    let summaries = a.iter().filter(|l| matches!(l, TraceLine::Summary(_))).count();
    assert_eq!((episodes, summaries), (6, 6));
    assert!(steps(&a) >= 6);
    // Each step line's rewards are the team reward plus the drone's own comm term.
    for l in &a {
        if let TraceLine::Step(s) = l {
            let team = *s.rewards.get("team").unwrap();
            assert_eq!(*s.rewards.get("ranger_0").unwrap(), team);
            assert!(s.t < 30);
        }
    }
    // A fresh game built from the same scenario gives the same trace too.
    assert_eq!(trace(&game("mr-10"), 7, 6), a);
}

#[test]
fn different_seeds_give_different_traces() {
    let g = game("mr-10");
    let a = trace(&g, 1, 3);
    let b = trace(&g, 2, 3);
    assert_ne!(a, b);
    // Not only the allocations: the step lines differ too.
    let step_lines = |v: &[TraceLine]| -> Vec<TraceLine> {
        v.iter()
            .filter_map(|l| match l {
                TraceLine::Step(s) => {
                    let mut s = s.clone();
                    s.positions.0.clear();
                    Some(TraceLine::Step(s))
                }
                _ => None,
            })
            .collect()
    };
    assert_ne!(step_lines(&a), step_lines(&b));
}

#[test]
fn the_same_seed_gives_the_same_episode_with_a_cloned_environment() {
    // Cloning mid-run and continuing both copies with the same actions stays in lock step:
    // nothing hidden (global RNG, clocks) feeds the game.
    let g = game("ms-10");
    let mut env = Env::new(Arc::clone(&g), 11);
    env.reset(0);
    let mut d = vec![DroneAction::STAY; g.n_drones()];
    let mut r = vec![Move::Stay; g.n_rangers()];
    let ctx = |t| PolicyContext { seed: 11, episode: 0, t };
    for t in 0..5 {
        gsg_core::PatrolPolicy::act(&mut RandomPatrol, &ctx(t), &[], &[], &mut d, &mut r);
        if env.step(&d, &r).unwrap().outcome.done() {
            return;
        }
    }
    let mut twin = env.clone();
    loop {
        let t = env.world().t();
        gsg_core::PatrolPolicy::act(&mut RandomPatrol, &ctx(t), &[], &[], &mut d, &mut r);
        let a = env.step(&d, &r).unwrap().outcome.clone();
        let b = twin.step(&d, &r).unwrap().outcome.clone();
        assert_eq!(a, b);
        assert_eq!(env.drone_observations(), twin.drone_observations());
        assert_eq!(env.ranger_observations(), twin.ranger_observations());
        if a.done() {
            break;
        }
    }
}

/// Runs a one-slot `VecEnv` and an `Env` of the same seed side by side for `episodes`
/// episodes with the same (random) actions, and compares everything each step.
fn vec_env_matches_env(g: Arc<Game>, seed: u64, episodes: u64) {
    let (nd, nr) = (g.n_drones(), g.n_rangers());
    let mut v = VecEnv::new(Arc::clone(&g), seed, 1);
    let mut e = Env::new(Arc::clone(&g), seed);
    e.reset(0);
    let mut d = vec![DroneAction::STAY; nd];
    let mut r = vec![Move::Stay; nr];
    let mut total_steps = 0;
    for ep in 0..episodes {
        assert_eq!(v.episode(0), ep);
        assert_eq!(v.slot(0).world().allocation(), e.world().allocation());
        assert_eq!(v.drone_observations(), e.drone_observations(), "episode {ep} start");
        assert_eq!(v.ranger_observations(), e.ranger_observations(), "episode {ep} start");
        loop {
            let t = e.world().t();
            let ctx = PolicyContext { seed, episode: ep, t };
            gsg_core::PatrolPolicy::act(&mut RandomPatrol, &ctx, &[], &[], &mut d, &mut r);
            v.step(&d, &r).unwrap();
            let res = e.step(&d, &r).unwrap();
            let done = res.terminated || res.truncated;
            assert_eq!(v.slot(0).rewards(), res.rewards, "episode {ep} t {t}");
            assert_eq!(v.slot(0).world().last_outcome(), res.outcome, "episode {ep} t {t}");
            assert_eq!(v.drone_observations(), e.drone_observations(), "episode {ep} t {t}");
            assert_eq!(v.ranger_observations(), e.ranger_observations(), "episode {ep} t {t}");
            total_steps += 1;
            if done {
                break;
            }
            assert_eq!(v.reset_done(), 0);
        }
        assert_eq!(v.slot(0).world().totals(), e.world().totals());
        let (vs, es) = (v.slot(0).attackers(), e.slot().attackers());
        assert_eq!(vs.len(), es.len());
        for (a, b) in vs.iter().zip(es) {
            assert_eq!(a.score(), b.score());
        }
        assert_eq!(v.reset_done(), 1);
        e.reset(ep + 1);
    }
    assert!(total_steps > episodes as usize);
}

#[test]
fn a_one_slot_vec_env_matches_env() {
    vec_env_matches_env(game("mr-10"), 5, 8);
}

#[test]
fn a_one_slot_vec_env_matches_env_on_a_spatial_park() {
    let s = Scenario::preset("ss-15").unwrap();
    let (d, _) = DensityMap::spatial(15, s.park.seed);
    vec_env_matches_env(Game::new(s, d).unwrap(), 9, 3);
}

#[test]
fn each_slot_of_a_vec_env_plays_its_own_episode_number() {
    // Slots get episodes 0, 1, 2 in order; slot i's first episode equals Env's episode i.
    let g = game("mr-10");
    let (nd, nr) = (g.n_drones(), g.n_rangers());
    let n = 3;
    let mut v = VecEnv::new(Arc::clone(&g), 4, n);
    let mut envs: Vec<Env> = (0..n)
        .map(|i| {
            let mut e = Env::new(Arc::clone(&g), 4);
            e.reset(i as u64);
            e
        })
        .collect();
    let block_d = nd * gsg_core::CHANNELS * g.cells();
    let block_r = nr * gsg_core::CHANNELS * g.cells();
    let mut live = vec![true; n];
    for t in 0..g.horizon() {
        let mut d = vec![DroneAction::STAY; n * nd];
        let mut r = vec![Move::Stay; n * nr];
        for i in 0..n {
            let ctx = PolicyContext { seed: 4, episode: i as u64, t };
            gsg_core::PatrolPolicy::act(
                &mut RandomPatrol,
                &ctx,
                &[],
                &[],
                &mut d[i * nd..(i + 1) * nd],
                &mut r[i * nr..(i + 1) * nr],
            );
        }
        if !live.iter().all(|&l| l) {
            break; // stop at the first episode end: VecEnv::step needs every slot live
        }
        v.step(&d, &r).unwrap();
        for i in 0..n {
            assert_eq!(v.episode(i), i as u64);
            let res = envs[i].step(&d[i * nd..(i + 1) * nd], &r[i * nr..(i + 1) * nr]).unwrap();
            live[i] = !(res.terminated || res.truncated);
            assert_eq!(v.slot(i).world().last_outcome(), res.outcome);
            assert_eq!(&v.drone_observations()[i * block_d..(i + 1) * block_d], envs[i].drone_observations());
            assert_eq!(&v.ranger_observations()[i * block_r..(i + 1) * block_r], envs[i].ranger_observations());
        }
    }
}

#[test]
fn stay_patrol_traces_are_reproducible_and_record_the_applied_actions() {
    let g = game("ms-10");
    let a = Allocation::uniform(&g, 0, 0);
    let run = |seed| {
        let mut env = Env::new(Arc::clone(&g), seed);
        let mut lines = Vec::new();
        play_episode(&mut env, &mut StayPatrol, seed, 0, &a, |l| lines.push(l)).unwrap();
        lines
    };
    assert_eq!(run(3), run(3));
    for l in run(3) {
        if let TraceLine::Step(s) = l {
            // Drones: action index 14 (stay, no-op); rangers: 4 (stay).
            assert_eq!(*s.actions.get("drone_0").unwrap(), 14);
            assert_eq!(*s.actions.get("ranger_1").unwrap(), 4);
        }
    }
}
