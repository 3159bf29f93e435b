//! Guards the link flags of build.rs: where the libtorch we link ships a CUDA backend
//! (libtorch_cuda.so), the test binaries must load it, or CUDA reads as unavailable even on a
//! GPU machine. `has_cudart` is true once the CUDA backend is loaded, GPU or no GPU.

use std::path::Path;

#[test]
fn cuda_backend_loaded_when_libtorch_has_one() {
    let Some(lib) = option_env!("GSG_LIBTORCH_LIB") else {
        eprintln!("torch-sys reported no libtorch folder; nothing to check");
        return;
    };
    let ships_cuda = Path::new(lib).join("libtorch_cuda.so").exists();
    assert_eq!(tch::utils::has_cudart(), ships_cuda, "libtorch at {lib}: ships libtorch_cuda.so = {ships_cuda}");
}

#[test]
fn cpu_tensor_math_works() {
    let t = tch::Tensor::from_slice(&[1.0f32, 2.0, 3.0]);
    assert_eq!(f64::try_from((&t * &t).sum(tch::Kind::Double)).unwrap(), 14.0);
}
