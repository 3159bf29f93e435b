// Bakes libtorch's folder into the rpath of this crate's tests, so they run with no
// LD_LIBRARY_PATH (torch-sys reports the folder as DEP_TCH_LIBTORCH_LIB).
//
// It also keeps libtorch.so (and through it libtorch_cuda.so, where the wheel has one) as a
// dependency of the tests: nothing calls into libtorch_cuda directly, so the default
// `--as-needed` drops it and CUDA then reads as unavailable even on a GPU machine
// (tch-rs issues #907, #980).
fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
        // For tests/libtorch_link.rs, which checks the CUDA backend really got loaded.
        println!("cargo:rustc-env=GSG_LIBTORCH_LIB={lib}");
        if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
            println!("cargo:rustc-link-arg=-Wl,--no-as-needed");
            println!("cargo:rustc-link-arg=-ltorch");
        }
    }
}
