//! The CUDA backend is loaded on demand (src/cuda.rs): a process starts without it, and
//! `cuda::load_backend` loads it where the libtorch we link ships one (libtorch_cuda.so), or CUDA
//! would read as unavailable even on a GPU machine. `has_cudart` is true once the CUDA backend
//! is loaded, GPU or no GPU.

use std::path::Path;

#[test]
fn cuda_backend_loaded_on_demand_when_libtorch_has_one() {
    let Some(lib) = gsg_learn::cuda::LIBTORCH_LIB else {
        eprintln!("torch-sys reported no libtorch folder; nothing to check");
        return;
    };
    // Not asked through tch before loading: libtorch caches the first answer of its CUDA hooks.
    let mapped = || std::fs::read_to_string("/proc/self/maps").unwrap().contains("libtorch_cuda.so");
    assert!(!mapped(), "the CUDA backend is linked in: every process pays for it");
    let ships_cuda = Path::new(lib).join("libtorch_cuda.so").exists();
    assert_eq!(gsg_learn::cuda::load_backend(), Ok(ships_cuda));
    assert_eq!(mapped(), ships_cuda);
    assert_eq!(tch::utils::has_cudart(), ships_cuda, "libtorch at {lib}: ships libtorch_cuda.so = {ships_cuda}");
    let t = tch::Tensor::from_slice(&[1.0f32, 2.0, 3.0]);
    assert_eq!(f64::try_from((&t * &t).sum(tch::Kind::Double)).unwrap(), 14.0, "CPU math after loading");
}

#[test]
fn cpu_tensor_math_works() {
    let t = tch::Tensor::from_slice(&[1.0f32, 2.0, 3.0]);
    assert_eq!(f64::try_from((&t * &t).sum(tch::Kind::Double)).unwrap(), 14.0);
}
