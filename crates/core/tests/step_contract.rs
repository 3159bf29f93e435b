//! contract §1 "One patrolling step", rule by rule, on small hand-made scenarios.
//!
//! Each test builds the smallest scenario that isolates one rule and asserts exact values.
//! Attackers are driven by hand through `World::step` (their moves are inputs there), except in
//! the tests of the attacker heuristic, which go through `Env`/`Slot`.

mod common;

use common::*;
use gsg_core::{
    AgentId, AttackerStatus, CHANNELS, Comm, DroneAction, Env, JointAction, Move, StepError, StepOutcome, TeamView,
    World, write_observation,
};

use Move::{Down, Left, Right, Stay, Up};

fn world(setup: &Setup, seed: u64, episode: u64, a: &gsg_core::Allocation) -> World {
    let mut w = World::new(setup.game(), seed);
    w.reset(episode, a).unwrap();
    w
}

fn step(w: &mut World, drones: &[DroneAction], rangers: &[Move], attackers: &[Move]) -> StepOutcome {
    w.step(JointAction { drones, rangers, attackers }).unwrap().clone()
}

fn cells(n: usize, v: &[usize]) -> Vec<(usize, usize)> {
    v.iter().map(|&i| (i / n, i % n)).collect()
}

// ---------------------------------------------------------------------------------------------
// Moves

#[test]
fn moving_off_the_grid_is_a_stay_for_drones_and_rangers() {
    let s = Setup::new(5, 2, 2, 1).beta(1.0);
    let a = alloc(&[(0, 0), (4, 4)], &[(0, 4), (4, 0)], &[(2, 2)]);
    let mut w = world(&s, 0, 0, &a);
    step(&mut w, &[da(Up, Comm::None), da(Down, Comm::None)], &[Up, Left], &[Stay]);
    assert_eq!(cells(5, w.drones()), vec![(0, 0), (4, 4)]);
    assert_eq!(cells(5, w.rangers()), vec![(0, 4), (4, 0)]);
    step(&mut w, &[da(Left, Comm::None), da(Right, Comm::None)], &[Right, Down], &[Stay]);
    assert_eq!(cells(5, w.drones()), vec![(0, 0), (4, 4)]);
    assert_eq!(cells(5, w.rangers()), vec![(0, 4), (4, 0)]);
    // The same agents can move inward.
    step(&mut w, &[da(Right, Comm::None), da(Up, Comm::None)], &[Down, Right], &[Stay]);
    assert_eq!(cells(5, w.drones()), vec![(0, 1), (3, 4)]);
    assert_eq!(cells(5, w.rangers()), vec![(1, 4), (4, 1)]);
    // An off-grid move still counts as a visit of the cell the agent stays on.
    assert_eq!(w.visit_counts()[ix(5, 0, 0)], 3);
}

#[test]
fn moving_off_the_grid_is_a_stay_for_attackers_at_corners() {
    let s = Setup::new(5, 1, 1, 2);
    let a = alloc(&[(2, 2)], &[(2, 3)], &[(0, 0), (4, 4)]);
    let mut w = world(&s, 0, 0, &a);
    let o = step(&mut w, &[STAY], &[Stay], &[Up, Down]);
    assert_eq!(cells(5, w.attackers()), vec![(0, 0), (4, 4)]);
    assert_eq!(o.team_reward, -2.0, "both still attack their corner (flat density 1)");
    step(&mut w, &[STAY], &[Stay], &[Left, Right]);
    assert_eq!(cells(5, w.attackers()), vec![(0, 0), (4, 4)]);
    step(&mut w, &[STAY], &[Stay], &[Down, Left]);
    assert_eq!(cells(5, w.attackers()), vec![(1, 0), (4, 3)]);
    assert_eq!(w.status(), &[AttackerStatus::Active, AttackerStatus::Active]);
}

// ---------------------------------------------------------------------------------------------
// Detection (step 3)

/// Drone at (2,2) stays with `comm`; the attacker steps from (2,3) onto it.
fn detection_step(beta: f64, seed: u64, comm: Comm) -> (StepOutcome, World) {
    let s = Setup::new(5, 1, 1, 1).beta(beta).kappa(1.0);
    let a = alloc(&[(2, 2)], &[(4, 4)], &[(2, 3)]);
    let mut w = world(&s, seed, seed % 7, &a);
    let o = step(&mut w, &[da(Stay, comm)], &[Stay], &[Left]);
    assert_eq!(cells(5, w.attackers()), vec![(2, 2)]);
    (o, w)
}

#[test]
fn detection_is_certain_at_beta_0_and_impossible_at_beta_1() {
    for seed in 0..300 {
        let (o, w) = detection_step(0.0, seed, Comm::Notify);
        assert_eq!(o.detected, vec![true], "seed {seed}");
        assert_eq!(w.drone_detected(), &[true]);
        assert_eq!(o.comm_rewards, vec![0.1]);
        let (o, w) = detection_step(1.0, seed, Comm::Notify);
        assert_eq!(o.detected, vec![false], "seed {seed}");
        assert_eq!(w.drone_detected(), &[false]);
        assert_eq!(o.comm_rewards, vec![-0.1]);
    }
}

#[test]
fn detection_at_beta_half_is_random_and_keyed_by_the_seed() {
    let hits: Vec<bool> = (0..400).map(|seed| detection_step(0.5, seed, Comm::None).0.detected[0]).collect();
    let k = hits.iter().filter(|&&h| h).count();
    assert!((140..=260).contains(&k), "{k} detections out of 400 at beta 0.5");
    // Counter-based: the same (seed, episode, step, drone) gives the same draw.
    let again: Vec<bool> = (0..400).map(|seed| detection_step(0.5, seed, Comm::None).0.detected[0]).collect();
    assert_eq!(hits, again);
}

#[test]
fn a_drone_detects_a_fleeing_attacker() {
    // The drone signals at (2,2): the attacker flees up along column 2; the drone follows it.
    let s = Setup::new(5, 1, 1, 1).beta(0.0).kappa(0.0);
    let a = alloc(&[(2, 2)], &[(4, 0)], &[(2, 2)]);
    let mut w = world(&s, 3, 0, &a);
    let o = step(&mut w, &[da(Stay, Comm::Signal)], &[Stay], &[Stay]);
    assert_eq!(o.detected, vec![true]);
    assert_eq!(w.status(), &[AttackerStatus::Fleeing]);
    let o = step(&mut w, &[da(Up, Comm::Notify)], &[Stay], &[Down]);
    assert_eq!(cells(5, w.attackers()), vec![(1, 2)]);
    assert_eq!(w.status(), &[AttackerStatus::Fleeing]);
    assert_eq!(o.detected, vec![true], "a fleeing attacker is present, so it is detected");
    assert_eq!(o.comm_rewards, vec![0.1]);
    // Last step: it reaches the edge; detection (step 3) precedes leaving (step 7).
    let o = step(&mut w, &[da(Up, Comm::Notify)], &[Stay], &[Down]);
    assert_eq!(cells(5, w.attackers()), vec![(0, 2)]);
    assert_eq!(w.status(), &[AttackerStatus::Fled]);
    assert_eq!(o.detected, vec![true]);
    assert_eq!(o.comm_rewards, vec![0.1]);
}

#[test]
fn no_detection_without_a_present_attacker_in_the_cell() {
    // drone_0 far away, drone_1 next to attacker_0 (not on it).
    let s = Setup::new(5, 2, 1, 2).beta(0.0).kappa(1.0);
    let a = alloc(&[(0, 0), (2, 1)], &[(4, 0)], &[(2, 2), (4, 4)]);
    let mut w = world(&s, 0, 0, &a);
    let o = step(&mut w, &[da(Stay, Comm::Notify), da(Stay, Comm::Signal)], &[Stay], &[Stay, Stay]);
    assert_eq!(o.detected, vec![false, false]);
    assert_eq!(o.comm_rewards, vec![-0.1, -0.1]);
    assert_eq!(w.status(), &[AttackerStatus::Active; 2], "signal with no attacker in the cell");
    // attacker_1 walks onto ranger_0 and is captured: a drone on its cell later detects nothing.
    step(&mut w, &[STAY, STAY], &[Stay], &[Stay, Left]);
    step(&mut w, &[STAY, STAY], &[Stay], &[Stay, Left]);
    step(&mut w, &[STAY, STAY], &[Stay], &[Stay, Left]);
    assert_eq!(cells(5, w.attackers())[1], (4, 1));
    let o = step(&mut w, &[STAY, STAY], &[Right], &[Stay, Stay]);
    assert_eq!(w.status()[1], AttackerStatus::Captured);
    assert_eq!(o.captures, 1);
    assert_eq!(cells(5, w.attackers())[1], (4, 1));
    // drone_0 goes down column 0, then right onto (4,1).
    for _ in 0..4 {
        step(&mut w, &[da(Down, Comm::None), STAY], &[Up], &[Stay, Up]);
    }
    let o = step(&mut w, &[da(Right, Comm::Notify), STAY], &[Stay], &[Stay, Up]);
    assert_eq!(cells(5, w.drones())[0], (4, 1));
    assert_eq!(cells(5, w.attackers())[1], (4, 1), "a captured attacker stays put");
    assert_eq!(o.detected, vec![false, false], "a captured attacker is not present");
    assert_eq!(o.comm_rewards, vec![-0.1, 0.0]);
}

// ---------------------------------------------------------------------------------------------
// Signal (step 4)

/// Drone and attacker share (2,2); the drone uses `comm`, the attacker stays.
fn signal_step(beta: f64, kappa: f64, seed: u64, comm: Comm) -> (StepOutcome, World) {
    let s = Setup::new(5, 1, 1, 1).beta(beta).kappa(kappa);
    let a = alloc(&[(2, 2)], &[(4, 4)], &[(2, 2)]);
    let mut w = world(&s, seed, seed % 5, &a);
    let o = step(&mut w, &[da(Stay, comm)], &[Stay], &[Stay]);
    (o, w)
}

#[test]
fn a_signal_is_seen_at_kappa_0_and_never_at_kappa_1() {
    for seed in 0..300 {
        let (o, w) = signal_step(0.0, 0.0, seed, Comm::Signal);
        assert_eq!(o.signal_seen, vec![true], "seed {seed}");
        assert_eq!(w.status(), &[AttackerStatus::Fleeing]);
        assert_eq!(o.team_reward, 0.0, "deterred this step: no damage");
        assert_eq!(o.damage, 0.0);
        let (o, w) = signal_step(0.0, 1.0, seed, Comm::Signal);
        assert_eq!(o.signal_seen, vec![false], "seed {seed}");
        assert_eq!(w.status(), &[AttackerStatus::Active]);
        assert_eq!(o.team_reward, -1.0, "not deterred: it attacks");
    }
    let seen = (0..400).filter(|&seed| signal_step(0.0, 0.5, seed, Comm::Signal).0.signal_seen[0]).count();
    assert!((140..=260).contains(&seen), "{seen} of 400 at kappa 0.5");
}

#[test]
fn a_signal_works_whether_or_not_the_drone_detected() {
    for seed in 0..100 {
        let (o, w) = signal_step(1.0, 0.0, seed, Comm::Signal);
        assert_eq!(o.detected, vec![false]);
        assert_eq!(o.signal_seen, vec![true]);
        assert_eq!(w.status(), &[AttackerStatus::Fleeing]);
        assert_eq!(o.comm_rewards, vec![-0.1], "a signal without detection is a miss");
        assert_eq!(o.team_reward, 0.0);
    }
}

#[test]
fn notify_and_no_op_never_make_an_attacker_flee() {
    for seed in 0..100 {
        for comm in [Comm::Notify, Comm::None] {
            let (o, w) = signal_step(0.0, 0.0, seed, comm);
            assert_eq!(o.signal_seen, vec![false]);
            assert_eq!(w.status(), &[AttackerStatus::Active]);
            assert_eq!(o.team_reward, -1.0);
        }
    }
}

#[test]
fn a_fleeing_attacker_does_not_see_another_signal() {
    let (_, mut w) = signal_step(0.0, 0.0, 1, Comm::Signal);
    assert_eq!(w.status(), &[AttackerStatus::Fleeing]);
    let o = step(&mut w, &[da(Up, Comm::Signal)], &[Stay], &[Stay]);
    assert_eq!(cells(5, w.attackers()), vec![(1, 2)]);
    assert_eq!(o.detected, vec![true]);
    assert_eq!(o.signal_seen, vec![false], "signals concern active (not fleeing) attackers");
    assert_eq!(o.comm_rewards, vec![0.1]);
}

// ---------------------------------------------------------------------------------------------
// Capture (step 5)

#[test]
fn a_ranger_stepping_onto_a_fleeing_attacker_captures_it() {
    let s = Setup::new(5, 1, 1, 1).with(|s| s.rewards.capture = 3.5);
    let a = alloc(&[(2, 2)], &[(0, 2)], &[(2, 2)]);
    let mut w = world(&s, 0, 0, &a);
    let o = step(&mut w, &[da(Stay, Comm::Signal)], &[Stay], &[Stay]);
    assert_eq!(w.status(), &[AttackerStatus::Fleeing]);
    assert_eq!(o.team_reward, 0.0);
    // The attacker flees up to (1,2); the ranger comes down to (1,2).
    let o = step(&mut w, &[STAY], &[Down], &[Stay]);
    assert_eq!(cells(5, w.attackers()), vec![(1, 2)]);
    assert_eq!(cells(5, w.rangers()), vec![(1, 2)]);
    assert_eq!(w.status(), &[AttackerStatus::Captured]);
    assert_eq!(o.captures, 1);
    assert_eq!(o.fled, 0);
    assert_eq!(o.team_reward, 3.5);
    assert!(o.terminated && !o.truncated);
    assert_eq!(w.totals().captures, 1);
    assert_eq!(w.totals().defender_utility, 0.1 + 3.5);
}

#[test]
fn capturing_an_active_attacker_gives_r_capture_and_no_damage() {
    let s = Setup::new(5, 1, 1, 1).with(|s| s.rewards.capture = 3.5);
    let a = alloc(&[(0, 0)], &[(2, 2)], &[(2, 3)]);
    let mut w = world(&s, 0, 0, &a);
    let o = step(&mut w, &[STAY], &[Stay], &[Left]);
    assert_eq!(w.status(), &[AttackerStatus::Captured]);
    assert_eq!(o.team_reward, 3.5);
    assert_eq!(o.damage, 0.0);
}

#[test]
fn a_ranger_and_an_attacker_crossing_each_other_is_not_a_capture() {
    let s = Setup::new(5, 1, 1, 1);
    let a = alloc(&[(0, 0)], &[(2, 2)], &[(2, 3)]);
    let mut w = world(&s, 0, 0, &a);
    let o = step(&mut w, &[STAY], &[Right], &[Left]);
    assert_eq!(w.status(), &[AttackerStatus::Active]);
    assert_eq!(o.captures, 0);
    assert_eq!(o.team_reward, -1.0);
}

// ---------------------------------------------------------------------------------------------
// Flee path (step 2) and leaving (step 7)

#[test]
fn the_flee_path_goes_to_the_nearest_edge_with_tie_order_up_down_left_right() {
    let cases: &[((usize, usize), &[Move])] = &[
        ((4, 4), &[Up, Up, Up, Up]),   // centre: all four tie, up first
        ((5, 4), &[Down, Down, Down]), // bottom nearest
        ((4, 2), &[Left, Left]),       // left nearest
        ((3, 6), &[Right, Right]),     // right nearest
        ((6, 6), &[Down, Down]),       // down ~ right: down first
        ((2, 2), &[Up, Up]),           // up ~ left: up first
        ((6, 2), &[Down, Down]),       // down ~ left: down first
        ((2, 6), &[Up, Up]),           // up ~ right: up first
        ((1, 7), &[Up]),               // one step from two edges
        ((7, 4), &[Down]),             // one step
    ];
    for &(start, moves) in cases {
        let s = Setup::new(9, 1, 1, 1).beta(1.0).kappa(0.0);
        let a = alloc(&[start], &[(0, 0)], &[start]);
        let mut w = world(&s, 11, 0, &a);
        let o = step(&mut w, &[da(Stay, Comm::Signal)], &[Stay], &[Stay]);
        assert_eq!(w.status(), &[AttackerStatus::Fleeing], "{start:?}");
        assert_eq!(o.team_reward, 0.0);
        let (mut r, mut cc) = start;
        for (k, &m) in moves.iter().enumerate() {
            // The given attacker action is ignored while fleeing.
            let o = step(&mut w, &[STAY], &[Stay], &[Left]);
            match m {
                Up => r -= 1,
                Down => r += 1,
                Left => cc -= 1,
                Right => cc += 1,
                Stay => unreachable!(),
            }
            assert_eq!(o.attacker_moves, vec![m], "{start:?} step {k}");
            assert_eq!(cells(9, w.attackers()), vec![(r, cc)], "{start:?} step {k}");
            assert_eq!(o.team_reward, 0.0, "a fleeing attacker does no damage; fleeing is worth 0");
            let last = k + 1 == moves.len();
            let want = if last { AttackerStatus::Fled } else { AttackerStatus::Fleeing };
            assert_eq!(w.status(), &[want], "{start:?} step {k}");
            assert_eq!(o.fled, usize::from(last));
            assert_eq!(o.terminated, last);
        }
        assert_eq!(w.totals().fled, 1);
        assert_eq!(w.totals().captures, 0);
        assert_eq!(w.totals().steps, moves.len() + 1);
    }
}

#[test]
fn an_attacker_signalled_on_an_edge_cell_has_fled_in_the_same_step() {
    // Standing on the edge.
    let s = Setup::new(5, 1, 1, 1).kappa(0.0);
    let a = alloc(&[(0, 2)], &[(4, 4)], &[(0, 2)]);
    let mut w = world(&s, 0, 0, &a);
    let o = step(&mut w, &[da(Stay, Comm::Signal)], &[Stay], &[Stay]);
    assert_eq!(w.status(), &[AttackerStatus::Fled]);
    assert_eq!((o.fled, o.captures), (1, 0));
    assert_eq!(o.signal_seen, vec![true]);
    assert_eq!(o.team_reward, 0.0);
    assert_eq!(o.damage, 0.0);
    assert!(o.terminated && o.done());
    assert_eq!(cells(5, w.attackers()), vec![(0, 2)]);
    // Walking onto an edge cell where a drone signals.
    let a = alloc(&[(0, 2)], &[(4, 4)], &[(1, 2)]);
    let mut w = world(&s, 0, 0, &a);
    let o = step(&mut w, &[da(Stay, Comm::Signal)], &[Stay], &[Up]);
    assert_eq!(w.status(), &[AttackerStatus::Fled]);
    assert_eq!(o.fled, 1);
    assert_eq!(o.team_reward, 0.0);
}

#[test]
fn capture_comes_before_fleeing_on_an_edge_cell() {
    // Signal seen on an edge cell that a ranger also enters: step 5 (capture) precedes step 7.
    let s = Setup::new(5, 1, 1, 1).kappa(0.0);
    let a = alloc(&[(0, 2)], &[(0, 1)], &[(0, 2)]);
    let mut w = world(&s, 0, 0, &a);
    let o = step(&mut w, &[da(Stay, Comm::Signal)], &[Right], &[Stay]);
    assert_eq!(o.signal_seen, vec![true]);
    assert_eq!(w.status(), &[AttackerStatus::Captured]);
    assert_eq!((o.captures, o.fled), (1, 0));
    assert_eq!(o.team_reward, 5.0);
}

// ---------------------------------------------------------------------------------------------
// Damage (step 6)

/// Raw density, max 8: every value is exact in binary.
fn eighths() -> Vec<Vec<f64>> {
    vec![
        vec![1.0, 2.0, 3.0, 4.0, 5.0],
        vec![2.0, 3.0, 4.0, 5.0, 6.0],
        vec![8.0, 7.0, 0.0, 6.0, 7.0],
        vec![3.0, 4.0, 5.0, 6.0, 7.0],
        vec![4.0, 5.0, 6.0, 7.0, 8.0],
    ]
}

#[test]
fn damage_is_r_attack_times_the_density_of_the_cell_after_the_move() {
    let s = Setup::new(5, 1, 1, 2).density(eighths()).with(|s| s.rewards.attack = 1.5);
    let a = alloc(&[(0, 0)], &[(0, 4)], &[(1, 1), (3, 2)]);
    let mut w = world(&s, 0, 0, &a);
    assert_eq!(w.game().density()[ix(5, 1, 1)], 3.0 / 8.0);
    let o = step(&mut w, &[STAY], &[Stay], &[Stay, Stay]);
    // 1.5 * 3/8 + 1.5 * 5/8
    assert_eq!(o.damage, 0.5625 + 0.9375);
    assert_eq!(o.team_reward, -1.5);
    let o = step(&mut w, &[STAY], &[Stay], &[Right, Down]);
    // (1,2) = 4/8, (4,2) = 6/8
    assert_eq!(o.damage, 0.75 + 1.125);
    assert_eq!(o.team_reward, -1.875);
    // Onto the zero-density centre.
    let o = step(&mut w, &[STAY], &[Stay], &[Down, Up]);
    assert_eq!(cells(5, w.attackers()), vec![(2, 2), (3, 2)]);
    assert_eq!(o.damage, 0.9375);
    assert_eq!(w.totals().damage, 1.5 + 1.875 + 0.9375);
    assert_eq!(w.totals().defender_utility, -(1.5 + 1.875 + 0.9375));
}

#[test]
fn no_damage_from_deterred_captured_or_gone_attackers_and_they_stay_put() {
    let s = Setup::new(5, 1, 1, 3).density(eighths()).beta(0.0).kappa(0.0).with(|s| s.rewards.attack = 1.5);
    // attacker_0 at (2,1) is signalled on the spot; attacker_1 walks into ranger_0 at (3,3);
    // attacker_2 at (4,4) keeps attacking.
    let a = alloc(&[(2, 1)], &[(3, 3)], &[(2, 1), (3, 4), (4, 4)]);
    let mut w = world(&s, 0, 0, &a);
    let o = step(&mut w, &[da(Stay, Comm::Signal)], &[Stay], &[Stay, Left, Stay]);
    assert_eq!(w.status(), &[AttackerStatus::Fleeing, AttackerStatus::Captured, AttackerStatus::Active]);
    assert_eq!(o.damage, 1.5, "only attacker_2: 1.5 * 8/8");
    assert_eq!(o.team_reward, 5.0 - 1.5);
    assert_eq!(o.comm_rewards, vec![0.1]);
    // attacker_0 flees left to (2,0) and leaves; attacker_1 stays captured where it was.
    let o = step(&mut w, &[STAY], &[Left], &[Up, Up, Left]);
    assert_eq!(cells(5, w.attackers()), vec![(2, 0), (3, 3), (4, 3)]);
    assert_eq!(w.status(), &[AttackerStatus::Fled, AttackerStatus::Captured, AttackerStatus::Active]);
    assert_eq!(o.attacker_moves, vec![Left, Stay, Left], "flee move, gone attacker's stay, own move");
    assert_eq!(o.damage, 1.5 * 7.0 / 8.0);
    assert_eq!(o.team_reward, -(1.5 * 7.0 / 8.0));
    assert_eq!(o.fled, 1);
    // Gone attackers ignore their actions and stay at their last cells.
    for _ in 0..3 {
        let o = step(&mut w, &[STAY], &[Stay], &[Right, Down, Stay]);
        assert_eq!(cells(5, w.attackers()), vec![(2, 0), (3, 3), (4, 3)]);
        assert_eq!(o.attacker_moves, vec![Stay, Stay, Stay]);
        assert_eq!(o.damage, 1.5 * 7.0 / 8.0);
        assert_eq!((o.fled, o.captures), (0, 0));
    }
    assert_eq!(w.totals().fled, 1);
    assert_eq!(w.totals().captures, 1);
}

// ---------------------------------------------------------------------------------------------
// Comm rewards (step 8) and the rewards of the defender agents

#[test]
fn comm_rewards_per_drone() {
    let s = Setup::new(5, 5, 1, 3).beta(0.0).kappa(1.0).with(|s| {
        s.rewards.comm_hit = 0.25;
        s.rewards.comm_miss = -0.375;
    });
    // drone_0 signal + detection, drone_1 notify + detection, drone_2 signal alone,
    // drone_3 notify alone, drone_4 no-op + detection.
    let a = alloc(&[(1, 0), (1, 1), (1, 2), (1, 3), (1, 4)], &[(4, 4)], &[(1, 0), (1, 1), (1, 4)]);
    let mut w = world(&s, 0, 0, &a);
    let comms = [Comm::Signal, Comm::Notify, Comm::Signal, Comm::Notify, Comm::None];
    let acts: Vec<DroneAction> = comms.iter().map(|&cm| da(Stay, cm)).collect();
    let o = step(&mut w, &acts, &[Stay], &[Stay; 3]);
    assert_eq!(o.detected, vec![true, true, false, false, true]);
    assert_eq!(o.comm_rewards, vec![0.25, 0.25, -0.375, -0.375, 0.0]);
    assert_eq!(o.team_reward, -3.0, "comm terms are not part of the team reward");
    assert_eq!(o.defender_utility(), -3.25);
    assert_eq!(w.totals().defender_utility, -3.25);
    // All no-op: nothing.
    let o = step(&mut w, &[STAY; 5], &[Stay], &[Stay; 3]);
    assert_eq!(o.comm_rewards, vec![0.0; 5]);
    assert_eq!(w.totals().defender_utility, -6.25);
}

#[test]
fn env_rewards_add_each_drones_comm_term_to_the_team_reward() {
    // With density weight 1 the attacker's score is the density: from (2,2) it must go right.
    let mut rows = vec![vec![0.25; 5]; 5];
    rows[2][3] = 1.0;
    let s = Setup::new(5, 2, 1, 1).density(rows).beta(0.0).kappa(1.0).with(|s| {
        s.attacker.density_weight = 1.0;
        s.rewards.comm_hit = 0.25;
        s.rewards.comm_miss = -0.375;
    });
    let mut env = Env::new(s.game(), 0);
    env.reset_with(0, &alloc(&[(2, 4), (0, 0)], &[(4, 4)], &[(2, 2)])).unwrap();
    let r = env.step(&[da(Left, Comm::Notify), da(Stay, Comm::Signal)], &[Stay]).unwrap();
    assert_eq!(r.outcome.attacker_moves, vec![Right]);
    assert_eq!(r.outcome.detected, vec![true, false]);
    assert_eq!(r.outcome.team_reward, -1.0);
    assert_eq!(r.rewards, &[-1.0 + 0.25, -1.0 - 0.375, -1.0]);
    assert!(!r.terminated && !r.truncated);
    assert_eq!(env.slot().rewards(), &[-0.75, -1.375, -1.0]);
    assert_eq!(env.world().totals().defender_utility, -1.125);
}

// ---------------------------------------------------------------------------------------------
// Termination

#[test]
fn the_episode_is_truncated_at_t() {
    let s = Setup::new(5, 1, 1, 1).steps(4);
    let a = alloc(&[(0, 0)], &[(0, 1)], &[(4, 4)]);
    let mut w = World::new(s.game(), 0);
    assert_eq!(
        w.step(JointAction { drones: &[STAY], rangers: &[Stay], attackers: &[Stay] }).unwrap_err(),
        StepError::NotReset
    );
    w.reset(0, &a).unwrap();
    for t in 0..4 {
        assert_eq!(w.t(), t);
        assert!(!w.is_done());
        let o = step(&mut w, &[STAY], &[Stay], &[Stay]);
        assert_eq!(o.t, t);
        assert_eq!(o.truncated, t == 3, "t {t}");
        assert!(!o.terminated);
        assert_eq!(o.done(), t == 3);
    }
    assert!(w.is_done());
    assert_eq!(w.t(), 4);
    let e = w.step(JointAction { drones: &[STAY], rangers: &[Stay], attackers: &[Stay] }).unwrap_err();
    assert_eq!(e, StepError::EpisodeOver { t: 4, horizon: 4 });
    assert_eq!(w.totals().steps, 4);
    assert_eq!(w.totals().defender_utility, -4.0);
    // A reset starts afresh.
    w.reset(1, &a).unwrap();
    assert!(!w.is_done());
    assert_eq!(w.totals().steps, 0);
    step(&mut w, &[STAY], &[Stay], &[Stay]);
    assert_eq!(w.totals().steps, 1);
}

#[test]
fn the_default_horizon_is_3n_and_env_refuses_a_step_after_it() {
    // No ranger and no signal: nothing can end the episode before T.
    let s = Setup::new(6, 1, 0, 1);
    let game = s.game();
    assert_eq!(game.horizon(), 18);
    let mut env = Env::new(game, 2);
    env.reset_with(0, &alloc(&[(0, 0)], &[], &[(5, 5)])).unwrap();
    let mut steps = 0;
    loop {
        let r = env.step(&[STAY], &[]).unwrap();
        steps += 1;
        assert!(!r.terminated);
        if r.truncated {
            break;
        }
        assert!(steps < 18);
    }
    assert_eq!(steps, 18);
    assert_eq!(env.world().last_outcome().t, 17);
    assert!(matches!(env.step(&[STAY], &[]), Err(StepError::EpisodeOver { t: 18, horizon: 18 })));
}

#[test]
fn the_episode_terminates_when_every_attacker_is_gone() {
    let s = Setup::new(5, 1, 1, 2).steps(10).kappa(0.0);
    // attacker_0 is captured at step 0; attacker_1 is signalled at step 0 and flees up from
    // (2,2): (1,2) at step 1, (0,2) at step 2 -- gone, so the episode ends there.
    let a = alloc(&[(2, 2)], &[(4, 0)], &[(4, 1), (2, 2)]);
    let mut w = world(&s, 0, 0, &a);
    let o = step(&mut w, &[da(Stay, Comm::Signal)], &[Right], &[Stay, Stay]);
    assert_eq!(w.status(), &[AttackerStatus::Captured, AttackerStatus::Fleeing]);
    assert!(!o.done());
    let o = step(&mut w, &[STAY], &[Stay], &[Stay, Stay]);
    assert!(!o.done());
    let o = step(&mut w, &[STAY], &[Stay], &[Stay, Stay]);
    assert_eq!(w.status(), &[AttackerStatus::Captured, AttackerStatus::Fled]);
    assert!(o.terminated && !o.truncated && o.done());
    assert_eq!(w.t(), 3);
    assert!(w.is_done());
    assert!(matches!(
        w.step(JointAction { drones: &[STAY], rangers: &[Stay], attackers: &[Stay, Stay] }),
        Err(StepError::EpisodeOver { t: 3, horizon: 10 })
    ));
    let t = w.totals();
    assert_eq!((t.steps, t.captures, t.fled), (3, 1, 1));
    assert_eq!(t.defender_utility, 5.0 + 0.1);
}

#[test]
fn termination_on_the_last_step_is_termination() {
    let s = Setup::new(5, 1, 1, 1).steps(2);
    let a = alloc(&[(0, 0)], &[(2, 2)], &[(2, 4)]);
    let mut w = world(&s, 0, 0, &a);
    step(&mut w, &[STAY], &[Stay], &[Left]);
    let o = step(&mut w, &[STAY], &[Stay], &[Left]);
    assert_eq!(w.status(), &[AttackerStatus::Captured]);
    assert!(o.terminated && !o.truncated);
}

// ---------------------------------------------------------------------------------------------
// The attacker heuristic, through Env / Slot

fn rows_by_row() -> Vec<Vec<f64>> {
    // d(r, c) = (r + 1) / 5
    (0..5).map(|r| vec![(r + 1) as f64; 5]).collect()
}

#[test]
fn the_attacker_moves_to_the_best_unvisited_neighbour_away_from_defenders() {
    let s = Setup::new(5, 1, 1, 1).density(rows_by_row());
    let mut env = Env::new(s.game(), 0);
    env.reset_with(0, &alloc(&[(0, 0)], &[(0, 1)], &[(2, 3)])).unwrap();
    // Down, down (denser rows, farther), right (farther), up (the better (4,3) was attacked
    // already), up, up (not back to its entry (2,3), the better cell), left.
    let want =
        [(Down, (3, 3)), (Down, (4, 3)), (Right, (4, 4)), (Up, (3, 4)), (Up, (2, 4)), (Up, (1, 4)), (Left, (1, 3))];
    for (k, &(m, cell)) in want.iter().enumerate() {
        let r = env.step(&[STAY], &[Stay]).unwrap();
        assert_eq!(r.outcome.attacker_moves, vec![m], "step {k}");
        let d = (cell.0 + 1) as f64 / 5.0;
        assert_eq!(r.outcome.damage, d, "step {k}");
        assert_eq!(cells(5, env.world().attackers()), vec![cell], "step {k}");
    }
}

#[test]
fn with_every_neighbour_attacked_the_attacker_takes_the_best_neighbour() {
    let mut rows = vec![vec![0.0; 5]; 5];
    rows[0][0] = 1.0;
    for (r, cc, v) in
        [(3, 3, 0.9), (4, 4, 0.5), (2, 4, 0.1), (4, 3, 0.8), (2, 3, 0.1), (3, 2, 0.1), (4, 2, 0.1), (3, 4, 0.7)]
    {
        rows[r][cc] = v;
    }
    let s = Setup::new(5, 1, 1, 1).density(rows).with(|s| s.attacker.density_weight = 1.0);
    let mut env = Env::new(s.game(), 0);
    env.reset_with(0, &alloc(&[(0, 0)], &[(0, 1)], &[(3, 4)])).unwrap();
    let want = [Left, Down, Right, Left, Left];
    let got: Vec<Move> = want.iter().map(|_| env.step(&[STAY], &[Stay]).unwrap().outcome.attacker_moves[0]).collect();
    assert_eq!(got, want);
    assert_eq!(cells(5, env.world().attackers()), vec![(4, 2)]);
}

#[test]
fn the_attacker_score_map_persists_and_adapts_across_episodes() {
    let s = Setup::new(5, 1, 1, 1).density(rows_by_row());
    let game = s.game();
    let density = game.density().to_vec();
    let mut env = Env::new(game, 0);
    let first = [(0, 0), (0, 1)];
    let second = [(4, 4), (4, 3)];
    let s1 = spec_s_av(5, &density, &first, 0.5);
    let s2 = spec_s_av(5, &density, &second, 0.5);

    env.reset_with(0, &alloc(&[first[0]], &[first[1]], &[(2, 2)])).unwrap();
    let brain = &env.slot().attackers()[0];
    assert_eq!(brain.episodes(), 1);
    for (i, (&got, &want)) in brain.score().iter().zip(&s1).enumerate() {
        assert!((got - want).abs() < 1e-12, "cell {i}: {got} vs {want}");
    }
    // Pinned: the farthest cell (4,4) is densest and uniquely farthest: 0.5 * 1 + 0.5 * 1.
    assert_eq!(brain.score()[ix(5, 4, 4)], 1.0);
    // The two defender cells tie at distance 0: average rank 1.5, scaled 0.5 / 24.
    assert!((brain.score()[ix(5, 0, 0)] - (0.5 * 0.2 + 0.5 * (0.5 / 24.0))).abs() < 1e-15);
    // Steps do not touch the score map.
    let r = env.step(&[STAY], &[Stay]).unwrap();
    assert_eq!(r.outcome.attacker_moves, vec![Down]);
    for (&got, &want) in env.slot().attackers()[0].score().iter().zip(&s1) {
        assert!((got - want).abs() < 1e-12);
    }

    // Episode 2: score += 0.1 * (s_av - score), before the first move.
    env.reset_with(1, &alloc(&[second[0]], &[second[1]], &[(2, 2)])).unwrap();
    let brain = &env.slot().attackers()[0];
    assert_eq!(brain.episodes(), 2);
    let blended: Vec<f64> = s1.iter().zip(&s2).map(|(&a, &b)| a + 0.1 * (b - a)).collect();
    for (i, (&got, &want)) in brain.score().iter().zip(&blended).enumerate() {
        assert!((got - want).abs() < 1e-12, "cell {i}: {got} vs {want}");
    }
    // With this episode's s_av alone it would go left; with the blended score it still goes
    // down, as in episode 1.
    let r = env.step(&[STAY], &[Stay]).unwrap();
    assert_eq!(r.outcome.attacker_moves, vec![Down]);

    // Episode 3, same allocation again.
    env.reset_with(2, &alloc(&[second[0]], &[second[1]], &[(2, 2)])).unwrap();
    let third: Vec<f64> = blended.iter().zip(&s2).map(|(&a, &b)| a + 0.1 * (b - a)).collect();
    for (&got, &want) in env.slot().attackers()[0].score().iter().zip(&third) {
        assert!((got - want).abs() < 1e-12);
    }
    assert_eq!(env.slot().attackers()[0].episodes(), 3);
}

#[test]
fn the_score_rate_is_read_from_the_scenario() {
    let s = Setup::new(5, 1, 1, 1).density(rows_by_row()).with(|s| s.attacker.score_rate = 0.5);
    let game = s.game();
    let density = game.density().to_vec();
    let mut env = Env::new(game, 0);
    let s1 = spec_s_av(5, &density, &[(0, 0), (0, 1)], 0.5);
    let s2 = spec_s_av(5, &density, &[(4, 4), (4, 3)], 0.5);
    env.reset_with(0, &alloc(&[(0, 0)], &[(0, 1)], &[(2, 2)])).unwrap();
    env.reset_with(1, &alloc(&[(4, 4)], &[(4, 3)], &[(2, 2)])).unwrap();
    for ((&got, &a), &b) in env.slot().attackers()[0].score().iter().zip(&s1).zip(&s2) {
        assert!((got - (a + 0.5 * (b - a))).abs() < 1e-12);
    }
}

// ---------------------------------------------------------------------------------------------
// Observations

/// A `9 x 5 x 5` observation that is zero but at the given `(channel, row, col, value)`.
fn obs(entries: &[(usize, usize, usize, f32)]) -> Vec<f32> {
    let mut v = vec![0.0f32; CHANNELS * 25];
    for &(ch, r, cc, x) in entries {
        v[ch * 25 + r * 5 + cc] = x;
    }
    v
}

fn assert_obs(got: &[f32], want: &[f32], what: &str) {
    assert_eq!(got.len(), want.len());
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let (ch, cell) = (i / 25, i % 25);
        assert!(
            g.to_bits() == w.to_bits(),
            "{what}: channel {ch} cell ({}, {}): got {g}, want {w}",
            cell / 5,
            cell % 5
        );
    }
}

#[test]
fn every_observation_channel_at_t0_and_after_steps() {
    // Density weight 1 makes the attacker follow the density: (2,2) -> (2,1) -> (2,0).
    let s = Setup::new(5, 3, 2, 1)
        .density(eighths())
        .steps(10)
        .beta(0.0)
        .kappa(0.0)
        .with(|s| s.attacker.density_weight = 1.0);
    let mut env = Env::new(s.game(), 0);
    env.reset_with(0, &alloc(&[(2, 0), (0, 0), (0, 2)], &[(4, 0), (4, 2)], &[(2, 2)])).unwrap();
    let t = 1.0f32 / 10.0;
    let visits0 = [(8, 2, 0, t), (8, 0, 0, t), (8, 0, 2, t), (8, 4, 0, t), (8, 4, 2, t)];
    let with = |own: &[(usize, usize, usize, f32)], team: &[(usize, usize, usize, f32)]| obs(&[own, team].concat());
    // t = 0
    let d0 = with(
        &[(0, 2, 0, 1.0), (2, 0, 0, 1.0), (2, 0, 2, 1.0), (3, 4, 0, 1.0), (3, 4, 2, 1.0), (7, 2, 0, 1.0)],
        &visits0,
    );
    assert_obs(env.observation(AgentId::drone(0)).unwrap(), &d0, "drone_0 at t=0");
    let r0 = with(
        &[(0, 4, 0, 1.0), (2, 2, 0, 1.0), (2, 0, 0, 1.0), (2, 0, 2, 1.0), (3, 4, 2, 1.0), (7, 4, 0, 0.5)],
        &visits0,
    );
    assert_obs(env.observation(AgentId::ranger(0)).unwrap(), &r0, "ranger_0 at t=0");

    // Step 0: drone_0 right onto the attacker's new cell (2,1) and notifies; drone_1 and drone_2
    // meet at (0,1), drone_1 signalling (nobody there); both rangers meet at (4,1).
    let r =
        env.step(&[da(Right, Comm::Notify), da(Right, Comm::Signal), da(Left, Comm::None)], &[Right, Left]).unwrap();
    assert_eq!(r.outcome.attacker_moves, vec![Left]);
    assert_eq!(r.outcome.detected, vec![true, false, false]);
    assert_eq!(r.outcome.team_reward, -0.875);
    let team1 = [
        (4, 2, 1, 1.0),
        (5, 2, 1, 1.0),
        (6, 0, 1, 1.0),
        (8, 2, 0, t),
        (8, 0, 0, t),
        (8, 0, 2, t),
        (8, 4, 0, t),
        (8, 4, 2, t),
        (8, 2, 1, t),
        (8, 0, 1, 2.0f32 / 10.0),
        (8, 4, 1, 2.0f32 / 10.0),
    ];
    let d0 = with(
        &[(0, 2, 1, 1.0), (1, 2, 1, 1.0), (2, 0, 1, 2.0), (3, 4, 1, 2.0), (7, 2, 0, 1.0), (7, 2, 1, 0.875)],
        &team1,
    );
    assert_obs(env.observation(AgentId::drone(0)).unwrap(), &d0, "drone_0 at t=1");
    let d1 = with(
        &[(0, 0, 1, 1.0), (2, 2, 1, 1.0), (2, 0, 1, 1.0), (3, 4, 1, 2.0), (7, 0, 0, 0.125), (7, 0, 1, 0.25)],
        &team1,
    );
    assert_obs(env.observation(AgentId::drone(1)).unwrap(), &d1, "drone_1 at t=1");
    let d2 = with(
        &[(0, 0, 1, 1.0), (2, 2, 1, 1.0), (2, 0, 1, 1.0), (3, 4, 1, 2.0), (7, 0, 2, 0.375), (7, 0, 1, 0.25)],
        &team1,
    );
    assert_obs(env.observation(AgentId::drone(2)).unwrap(), &d2, "drone_2 at t=1");
    let r0 = with(
        &[(0, 4, 1, 1.0), (2, 2, 1, 1.0), (2, 0, 1, 2.0), (3, 4, 1, 1.0), (7, 4, 0, 0.5), (7, 4, 1, 0.625)],
        &team1,
    );
    assert_obs(env.observation(AgentId::ranger(0)).unwrap(), &r0, "ranger_0 at t=1");
    let r1 = with(
        &[(0, 4, 1, 1.0), (2, 2, 1, 1.0), (2, 0, 1, 2.0), (3, 4, 1, 1.0), (7, 4, 2, 0.75), (7, 4, 1, 0.625)],
        &team1,
    );
    assert_obs(env.observation(AgentId::ranger(1)).unwrap(), &r1, "ranger_1 at t=1");

    // Step 1: everyone stays silent; the attacker moves on to (2,0): no detection, no comms.
    let r = env.step(&[STAY; 3], &[Stay, Stay]).unwrap();
    assert_eq!(r.outcome.attacker_moves, vec![Left]);
    assert_eq!(r.outcome.detected, vec![false, false, false]);
    let team2 = [
        (8, 2, 0, t),
        (8, 0, 0, t),
        (8, 0, 2, t),
        (8, 4, 0, t),
        (8, 4, 2, t),
        (8, 2, 1, 2.0f32 / 10.0),
        (8, 0, 1, 4.0f32 / 10.0),
        (8, 4, 1, 4.0f32 / 10.0),
    ];
    let d0 = with(&[(0, 2, 1, 1.0), (2, 0, 1, 2.0), (3, 4, 1, 2.0), (7, 2, 0, 1.0), (7, 2, 1, 0.875)], &team2);
    assert_obs(env.observation(AgentId::drone(0)).unwrap(), &d0, "drone_0 at t=2");
    let r1 = with(
        &[(0, 4, 1, 1.0), (2, 2, 1, 1.0), (2, 0, 1, 2.0), (3, 4, 1, 1.0), (7, 4, 2, 0.75), (7, 4, 1, 0.625)],
        &team2,
    );
    assert_obs(env.observation(AgentId::ranger(1)).unwrap(), &r1, "ranger_1 at t=2");

    // The contiguous buffers hold the same blocks, drones then rangers in index order.
    let block = CHANNELS * 25;
    assert_eq!(&env.drone_observations()[0..block], &d0[..]);
    assert_eq!(&env.ranger_observations()[block..2 * block], &r1[..]);
    assert!(env.observation(AgentId::attacker(0)).is_none());
    assert!(env.observation(AgentId::drone(3)).is_none());

    // A from-scratch build agrees.
    let w = env.world();
    let mut buf = vec![0.0f32; block];
    write_observation(&TeamView::of_world(w), AgentId::drone(0), w.visited(0), w.game().density_f32(), &mut buf);
    assert_obs(&buf, &d0, "write_observation drone_0 at t=2");

    // A reset clears everything of the last episode.
    env.reset_with(1, &alloc(&[(2, 0), (0, 0), (0, 2)], &[(4, 0), (4, 2)], &[(2, 2)])).unwrap();
    let d0 = with(
        &[(0, 2, 0, 1.0), (2, 0, 0, 1.0), (2, 0, 2, 1.0), (3, 4, 0, 1.0), (3, 4, 2, 1.0), (7, 2, 0, 1.0)],
        &visits0,
    );
    assert_obs(env.observation(AgentId::drone(0)).unwrap(), &d0, "drone_0 at t=0 of episode 1");
}
