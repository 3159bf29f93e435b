//! Properties of the step contract over random scenarios, allocations and actions.

use std::sync::Arc;

use gsg_core::rng::{Purpose, RngKey};
use gsg_core::{
    AgentId, Allocation, AttackerStatus, CHANNELS, Comm, DensityKind, DensityMap, DroneAction, Env, Game, Move,
    Scenario, TeamView, write_observation,
};
use proptest::prelude::*;

#[derive(Clone, Debug)]
struct Case {
    n: usize,
    drones: usize,
    rangers: usize,
    attackers: usize,
    beta: f64,
    kappa: f64,
    /// 0: random, 1: spatial, 2: sparse (many zero cells).
    density_kind: u8,
    density_seed: u64,
    steps: Option<usize>,
    rewards: (f64, f64, f64, f64),
    density_weight: f64,
    seed: u64,
    action_seed: u64,
    episodes: u64,
    /// Put attacker 0 on drone 0's cell (allowed: attackers may share a defender's cell).
    attacker_on_drone: bool,
}

fn probability() -> impl Strategy<Value = f64> {
    prop_oneof![Just(0.0), Just(1.0), 0.0..=1.0f64]
}

prop_compose! {
    fn case()(
        n in 5usize..=12,
        drones in 1usize..=3,
        rangers in 1usize..=3,
        attackers in 1usize..=3,
        beta in probability(),
        kappa in probability(),
        density_kind in 0u8..3,
        density_seed in any::<u64>(),
        steps in prop_oneof![Just(None), (1usize..=40).prop_map(Some)],
        rewards in (0.0..10.0f64, 0.0..5.0f64, 0.0..1.0f64, -1.0..=0.0f64),
        density_weight in probability(),
        seed in any::<u64>(),
        action_seed in any::<u64>(),
        episodes in 1u64..=3,
        attacker_on_drone in any::<bool>(),
    ) -> Case {
        Case {
            n, drones, rangers, attackers, beta, kappa, density_kind, density_seed, steps, rewards,
            density_weight, seed, action_seed, episodes, attacker_on_drone,
        }
    }
}

fn density(c: &Case) -> DensityMap {
    match c.density_kind {
        0 => DensityMap::random(c.n, c.density_seed),
        1 => DensityMap::spatial(c.n, c.density_seed).0,
        _ => {
            let mut s = RngKey::new(c.density_seed, 0, 0, None, Purpose::Custom(7)).stream();
            let mut rows: Vec<Vec<f64>> = (0..c.n)
                .map(|_| {
                    (0..c.n)
                        .map(|_| {
                            let u = s.next_f64();
                            if u < 0.6 { 0.0 } else { u }
                        })
                        .collect()
                })
                .collect();
            rows[c.n / 2][c.n / 3] = 1.0;
            DensityMap::from_rows(c.n, &rows).unwrap()
        }
    }
}

fn game(c: &Case) -> Arc<Game> {
    let mut s = Scenario::preset("ss-10").unwrap();
    s.park.grid = c.n;
    s.park.density = DensityKind::File;
    s.park.density_file = Some("generated".into());
    s.agents.drones = c.drones;
    s.agents.rangers = c.rangers;
    s.agents.attackers = c.attackers;
    s.patrol.beta = c.beta;
    s.patrol.kappa = c.kappa;
    s.patrol.steps = c.steps;
    (s.rewards.capture, s.rewards.attack, s.rewards.comm_hit, s.rewards.comm_miss) = c.rewards;
    s.attacker.density_weight = c.density_weight;
    Game::new(s, density(c)).unwrap()
}

fn allocation(g: &Game, c: &Case, ep: u64) -> Allocation {
    let mut a = Allocation::uniform(g, c.seed, ep);
    if c.attacker_on_drone && !a.attackers[1..].contains(&a.drones[0]) {
        a.attackers[0] = a.drones[0];
    }
    a
}

fn action(c: &Case, ep: u64, t: usize, agent: AgentId, n: usize) -> usize {
    gsg_core::rng::below(&RngKey::new(c.action_seed, ep, t as u64, Some(agent), Purpose::Custom(1)), n)
}

/// Every defender's observation from scratch equals Env's incremental buffers, bit for bit.
fn check_observations(env: &Env, ctx: &str) -> Result<(), TestCaseError> {
    let w = env.world();
    let g = w.game();
    let block = CHANNELS * g.cells();
    let view = TeamView::of_world(w);
    let mut buf = vec![0.0f32; block];
    let agents = (0..g.n_drones()).map(AgentId::drone).chain((0..g.n_rangers()).map(AgentId::ranger));
    for (k, me) in agents.enumerate() {
        write_observation(&view, me, w.visited(k), g.density_f32(), &mut buf);
        let got = match me.role {
            gsg_core::Role::Drone => &env.drone_observations()[me.index * block..(me.index + 1) * block],
            _ => &env.ranger_observations()[me.index * block..(me.index + 1) * block],
        };
        for (i, (a, b)) in got.iter().zip(&buf).enumerate() {
            prop_assert!(
                a.to_bits() == b.to_bits(),
                "{}: {} channel {} cell {}: incremental {} vs full {}",
                ctx,
                me,
                i / g.cells(),
                i % g.cells(),
                a,
                b
            );
        }
    }
    Ok(())
}

fn run(c: &Case) -> Result<(), TestCaseError> {
    let g = game(c);
    let grid = g.grid();
    let cells = g.cells();
    let (nd, nr, na) = (g.n_drones(), g.n_rangers(), g.n_attackers());
    let horizon = g.horizon();
    let r = &g.scenario().rewards;
    let (r_capture, r_attack, r_hit, r_miss) = (r.capture, r.attack, r.comm_hit, r.comm_miss);
    let mut env = Env::new(Arc::clone(&g), c.seed);
    for ep in 0..c.episodes {
        let a = allocation(&g, c, ep);
        env.reset_with(ep, &a).unwrap();
        prop_assert_eq!(env.slot().attackers()[0].episodes(), ep + 1);
        check_observations(&env, &format!("episode {ep} reset"))?;
        let mut sum = 0.0f64;
        let mut steps = 0usize;
        loop {
            let t = env.world().t();
            prop_assert!(t < horizon);
            let before = env.world().clone();
            let drones: Vec<DroneAction> =
                (0..nd).map(|i| DroneAction::from_index(action(c, ep, t, AgentId::drone(i), 15)).unwrap()).collect();
            let rangers: Vec<Move> =
                (0..nr).map(|i| Move::from_index(action(c, ep, t, AgentId::ranger(i), 5)).unwrap()).collect();
            let res = env.step(&drones, &rangers).unwrap();
            let o = res.outcome.clone();
            let rewards = res.rewards.to_vec();
            let (terminated, truncated) = (res.terminated, res.truncated);
            steps += 1;
            let w = env.world();
            let ctx = format!("episode {ep} t {t}");

            // Agents stay on the grid; defenders move exactly as told (off the grid: stay).
            for (i, a) in drones.iter().enumerate() {
                prop_assert!(w.drones()[i] < cells);
                prop_assert_eq!(w.drones()[i], grid.apply(before.drones()[i], a.mv), "{}", ctx);
            }
            for (i, &m) in rangers.iter().enumerate() {
                prop_assert!(w.rangers()[i] < cells);
                prop_assert_eq!(w.rangers()[i], grid.apply(before.rangers()[i], m), "{}", ctx);
            }
            for j in 0..na {
                let (c0, c1) = (before.attackers()[j], w.attackers()[j]);
                prop_assert!(c1 < cells);
                prop_assert!(grid.manhattan(c0, c1) <= 1);
                let (s0, s1) = (before.status()[j], w.status()[j]);
                match s0 {
                    AttackerStatus::Captured | AttackerStatus::Fled => {
                        prop_assert_eq!(s1, s0, "{}: gone is final", ctx);
                        prop_assert_eq!(c1, c0, "{}: a gone attacker stays put", ctx);
                    }
                    AttackerStatus::Fleeing => {
                        prop_assert!(s1 != AttackerStatus::Active);
                        prop_assert_eq!(grid.edge_distance(c1) + 1, grid.edge_distance(c0), "{}: flee path", ctx);
                        prop_assert!(!o.signal_seen[j]);
                    }
                    AttackerStatus::Active => {
                        prop_assert!(c1 != c0, "{}: the heuristic never stays", ctx);
                    }
                }
                if s1 == AttackerStatus::Fled {
                    prop_assert!(grid.is_edge(c1));
                }
                if s1 == AttackerStatus::Fleeing {
                    prop_assert!(!grid.is_edge(c1), "{}: a fleeing attacker on an edge has fled", ctx);
                }
                if s1 == AttackerStatus::Captured && s0 != AttackerStatus::Captured {
                    prop_assert!(w.rangers().contains(&c1));
                }
                if s0.is_present() && w.rangers().contains(&c1) {
                    prop_assert_eq!(s1, AttackerStatus::Captured, "{}: capture", ctx);
                }
                // A signal is seen only by an active attacker in a signalling drone's cell; at
                // kappa 0 always.
                let signalled = s0 == AttackerStatus::Active
                    && (0..nd).any(|d| drones[d].comm == Comm::Signal && w.drones()[d] == c1);
                if o.signal_seen[j] {
                    prop_assert!(signalled);
                    prop_assert!(s1 != AttackerStatus::Active);
                }
                if c.kappa == 0.0 {
                    prop_assert_eq!(o.signal_seen[j], signalled, "{}", ctx);
                }
                if c.kappa == 1.0 {
                    prop_assert!(!o.signal_seen[j]);
                }
            }
            let new_captures = (0..na)
                .filter(|&j| before.status()[j].is_present() && w.status()[j] == AttackerStatus::Captured)
                .count();
            let new_fled =
                (0..na).filter(|&j| before.status()[j].is_present() && w.status()[j] == AttackerStatus::Fled).count();
            prop_assert_eq!(o.captures, new_captures);
            prop_assert_eq!(o.fled, new_fled);

            // Detection: false negatives only.
            for (d, act) in drones.iter().enumerate() {
                let present = (0..na).any(|j| before.status()[j].is_present() && w.attackers()[j] == w.drones()[d]);
                if o.detected[d] {
                    prop_assert!(present, "{}: a detection without an attacker", ctx);
                }
                if c.beta == 0.0 {
                    prop_assert_eq!(o.detected[d], present, "{}", ctx);
                }
                if c.beta == 1.0 {
                    prop_assert!(!o.detected[d]);
                }
                // The comm term.
                let want = match act.comm {
                    Comm::None => 0.0,
                    _ if o.detected[d] => r_hit,
                    _ => r_miss,
                };
                prop_assert_eq!(o.comm_rewards[d], want);
                prop_assert!(o.comm_rewards[d] == 0.0 || o.comm_rewards[d] == r_hit || o.comm_rewards[d] == r_miss);
            }

            // Damage by the attackers still active after the step, on their cells.
            let damage: f64 = (0..na)
                .filter(|&j| w.status()[j] == AttackerStatus::Active)
                .map(|j| r_attack * g.density()[w.attackers()[j]])
                .sum();
            prop_assert!((o.damage - damage).abs() < 1e-12, "{}: damage {} vs {}", ctx, o.damage, damage);
            prop_assert!((o.team_reward - (new_captures as f64 * r_capture - damage)).abs() < 1e-9);
            let lo = -(na as f64) * r_attack - 1e-12;
            let hi = na as f64 * r_capture + 1e-12;
            prop_assert!(lo <= o.team_reward && o.team_reward <= hi, "{}: team reward {}", ctx, o.team_reward);

            // Each agent's reward: team + own comm term (drones), team (rangers).
            prop_assert_eq!(rewards.len(), nd + nr);
            for (k, &rw) in rewards.iter().enumerate() {
                let want = if k < nd { o.team_reward + o.comm_rewards[k] } else { o.team_reward };
                prop_assert_eq!(rw, want);
            }
            sum += o.team_reward + o.comm_rewards.iter().sum::<f64>();

            // Termination and the horizon.
            let gone = w.status().iter().all(|s| !s.is_present());
            prop_assert_eq!(terminated, gone);
            prop_assert_eq!(truncated, !gone && t + 1 == horizon);
            prop_assert_eq!(o.t, t);
            prop_assert!(steps <= horizon);

            check_observations(&env, &ctx)?;
            if terminated || truncated {
                break;
            }
        }
        let tot = env.world().totals();
        prop_assert_eq!(tot.steps, steps);
        prop_assert!(steps <= horizon);
        prop_assert!(
            (tot.defender_utility - sum).abs() < 1e-9,
            "sum of steps {} vs defender utility {}",
            sum,
            tot.defender_utility
        );
        let nd_ = vec![DroneAction::STAY; nd];
        let nr_ = vec![Move::Stay; nr];
        prop_assert!(env.step(&nd_, &nr_).is_err(), "stepping after the end");
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn episodes_keep_the_step_contract(c in case()) {
        run(&c)?;
    }
}

/// The same checks on the eight presets' sizes with the defaults of the contract.
#[test]
fn presets_keep_the_step_contract() {
    for (k, name) in Scenario::PRESETS.iter().enumerate() {
        let s = Scenario::preset(name).unwrap();
        let c = Case {
            n: s.park.grid,
            drones: s.agents.drones,
            rangers: s.agents.rangers,
            attackers: s.agents.attackers,
            beta: [0.0, 0.25, 0.75][k % 3],
            kappa: [0.0, 0.25, 0.75][(k + 1) % 3],
            density_kind: if s.park.density == DensityKind::Spatial { 1 } else { 0 },
            density_seed: k as u64,
            steps: None,
            rewards: (s.rewards.capture, s.rewards.attack, s.rewards.comm_hit, s.rewards.comm_miss),
            density_weight: s.attacker.density_weight,
            seed: 100 + k as u64,
            action_seed: 200 + k as u64,
            episodes: 4,
            attacker_on_drone: k % 2 == 0,
        };
        run(&c).unwrap();
    }
}
