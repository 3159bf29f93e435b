pub mod alloc;
pub mod analyze;
pub mod bag;
pub mod bench;
pub mod eval;
pub mod eval_sweep;
pub mod eval_table;
pub mod launch;
pub mod node;
pub mod scenario;
pub mod simulate;
pub mod train;

use anyhow::{Context, Result};

/// Loads a scenario (preset or file) with optional beta/kappa overrides.
pub fn load_scenario(arg: &str, beta: Option<f64>, kappa: Option<f64>) -> Result<gsg_scenario::Loaded> {
    let mut src = gsg_scenario::read(arg).with_context(|| format!("loading scenario {arg:?}"))?;
    if let Some(b) = beta {
        src.scenario.patrol.beta = b;
    }
    if let Some(k) = kappa {
        src.scenario.patrol.kappa = k;
    }
    gsg_scenario::build(src).with_context(|| format!("loading scenario {arg:?}"))
}

/// Where each side's deployments come from: a planned deployment file's sides, else the
/// allocation policy (learned or LP), else uniform. Prints the loader's notes.
pub fn deployments(
    game: &std::sync::Arc<gsg_core::Game>,
    alloc_policy: Option<&std::path::Path>,
    deployment: Option<&std::path::Path>,
) -> Result<gsg_learn::alloc_policy::Deployments> {
    use gsg_learn::alloc_policy::{AllocationPolicy, Deployments, SideSource};
    let mut d = Deployments::uniform(game);
    if let Some(dir) = alloc_policy {
        let (p, notes) = AllocationPolicy::load(dir, game)
            .with_context(|| format!("loading the allocation policy {}", dir.display()))?;
        for n in notes {
            eprintln!("note: {n}");
        }
        let p = std::rc::Rc::new(p);
        d.defender = SideSource::Policy(p.clone());
        d.attacker = SideSource::Policy(p);
    }
    if let Some(path) = deployment {
        let plan = gsg_scenario::deployment::load(path, game)?;
        if let Some(c) = plan.defender {
            d.defender = SideSource::Fixed(c);
        }
        if let Some(c) = plan.attacker {
            d.attacker = SideSource::Fixed(c);
        }
    }
    Ok(d)
}

pub fn doctor() -> Result<()> {
    let t = gsg_learn::tch::Tensor::from_slice(&[1.0f32, 2.0, 3.0]);
    let sum = f64::try_from(t.sum(gsg_learn::tch::Kind::Double)).context("libtorch tensor sum")?;
    println!("libtorch: linked and working (1+2+3 = {sum})");
    println!("cuda available: {}", gsg_learn::tch::Cuda::is_available());
    println!("threads: {}", gsg_learn::tch::get_num_threads());
    Ok(())
}
