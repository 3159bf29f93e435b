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

pub use gsg_nodes::cli::load_scenario;

/// Loads an allocation policy folder (learned or LP) for `game`; prints the loader's notes.
pub fn allocation_policy(
    dir: &std::path::Path,
    game: &std::sync::Arc<gsg_core::Game>,
) -> Result<std::rc::Rc<gsg_learn::alloc_policy::AllocationPolicy>> {
    let (p, notes) = gsg_learn::alloc_policy::AllocationPolicy::load(dir, game)
        .with_context(|| format!("loading the allocation policy {}", dir.display()))?;
    for n in notes {
        eprintln!("note: {n}");
    }
    Ok(std::rc::Rc::new(p))
}

/// Where each side's deployments come from: a planned deployment file's sides, else the
/// allocation policy (learned or LP), else uniform. Prints the loader's notes.
pub fn deployments(
    game: &std::sync::Arc<gsg_core::Game>,
    alloc_policy: Option<&std::path::Path>,
    deployment: Option<&std::path::Path>,
) -> Result<gsg_core::Deployments> {
    let policy = match alloc_policy {
        Some(dir) => Some(allocation_policy(dir, game)? as std::rc::Rc<dyn gsg_core::DeploymentPolicy>),
        None => None,
    };
    gsg_nodes::cli::deployments(game, policy, deployment)
}

pub fn doctor() -> Result<()> {
    let t = gsg_learn::tch::Tensor::from_slice(&[1.0f32, 2.0, 3.0]);
    let sum = f64::try_from(t.sum(gsg_learn::tch::Kind::Double)).context("libtorch tensor sum")?;
    println!("libtorch: linked and working (1+2+3 = {sum})");
    match gsg_learn::cuda::load_backend() {
        Ok(true) => println!("cuda backend: loaded; cuda available: {}", gsg_learn::tch::Cuda::is_available()),
        Ok(false) => println!("cuda backend: none in this libtorch (CPU only)"),
        Err(e) => println!("cuda backend: {e}"),
    }
    println!("threads: {}", gsg_learn::tch::get_num_threads());
    Ok(())
}
