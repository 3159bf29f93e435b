pub mod alloc;
pub mod analyze;
pub mod bag;
pub mod bench;
pub mod common;
pub mod eval;
pub mod eval_geometry;
pub mod eval_sweep;
pub mod eval_table;
pub mod launch;
mod measure_cache;
pub mod node;
pub mod scenario;
pub mod security;
pub mod simulate;
pub mod train;

use anyhow::{Context, Result};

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
