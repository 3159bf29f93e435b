// Bakes libtorch's folder into the rpath of this crate's tests, so they run with no
// LD_LIBRARY_PATH (torch-sys reports the folder as DEP_TCH_LIBTORCH_LIB), and tells the crate
// where it is (`GSG_LIBTORCH_LIB`): the CUDA backend is loaded from there on demand
// (`cuda::load_backend`), not linked into every process (src/cuda.rs says why).
fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
        println!("cargo:rustc-env=GSG_LIBTORCH_LIB={lib}");
    }
}
