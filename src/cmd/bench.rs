use std::time::Instant;

use anyhow::Result;
use clap::{Args as ClapArgs, Subcommand};
use gsg_core::{DroneAction, Env, Move, PatrolPolicy, PolicyContext, RandomPatrol};

#[derive(ClapArgs)]
pub struct Args {
    #[command(subcommand)]
    what: What,
}

#[derive(Subcommand)]
enum What {
    /// Environment steps per second: random-action episodes, every defender's observation
    /// built every step, one thread.
    Env {
        #[arg(long, default_value = "ms-15")]
        scenario: String,
        /// Seconds to measure (after a short warm-up).
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Print one JSON object as the last line.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(a: Args) -> Result<()> {
    match a.what {
        What::Env { scenario, seconds, seed, json } => bench_env(&scenario, seconds, seed, json),
    }
}

fn bench_env(scenario: &str, seconds: f64, seed: u64, json: bool) -> Result<()> {
    anyhow::ensure!(seconds > 0.0 && seconds.is_finite(), "--seconds must be positive");
    let l = super::load_scenario(scenario, None, None)?;
    let game = l.game.clone();
    let mut env = Env::new(game.clone(), seed);
    let mut policy = RandomPatrol;
    let mut drones = vec![DroneAction::STAY; game.n_drones()];
    let mut rangers = vec![Move::Stay; game.n_rangers()];
    let mut checksum = 0.0f64;
    let mut run = |budget: f64, episode0: u64| -> Result<(u64, u64, f64)> {
        let start = Instant::now();
        let (mut steps, mut episodes) = (0u64, 0u64);
        let mut ep = episode0;
        while start.elapsed().as_secs_f64() < budget {
            // Check the clock once per episode only.
            env.reset(ep);
            loop {
                let ctx = PolicyContext { seed, episode: ep, t: env.world().t() };
                policy.act(&ctx, env.drone_observations(), env.ranger_observations(), &mut drones, &mut rangers);
                let r = env.step(&drones, &rangers)?;
                steps += 1;
                checksum += r.rewards[0];
                if r.terminated || r.truncated {
                    break;
                }
            }
            // Touch the observations so the writes cannot be optimised away.
            checksum += env.drone_observations()[0] as f64;
            episodes += 1;
            ep += 1;
        }
        Ok((steps, episodes, start.elapsed().as_secs_f64()))
    };
    run(0.3, 1 << 40)?;
    let (steps, episodes, secs) = run(seconds, 0)?;
    let rate = steps as f64 / secs;
    let out = serde_json::json!({
        "env_steps_per_s": rate.round(),
        "scenario": l.origin,
        "steps": steps,
        "episodes": episodes,
        "seconds": secs,
        "threads": 1,
        "observations_per_step": game.n_defenders(),
        "observation_floats_per_step": game.n_defenders() * gsg_core::CHANNELS * game.cells(),
        "checksum": checksum,
    });
    if json {
        println!("{out}");
    } else {
        println!(
            "{}: {:.0} env steps/s ({steps} steps, {episodes} episodes in {secs:.2} s, one thread, {} observations per step)",
            l.origin,
            rate,
            game.n_defenders()
        );
    }
    Ok(())
}
