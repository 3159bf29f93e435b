// Bakes libtorch's folder into the rpath of the gsg binary and its tests, so they run with no
// LD_LIBRARY_PATH (torch-sys reports the folder as DEP_TCH_LIBTORCH_LIB). Not the light
// `gsg-node` binary: it does not link libtorch. The CUDA backend is not linked either; a command
// that wants a GPU loads it (gsg_learn::cuda).
fn main() {
    // The code version recorded in every policy manifest.
    println!("cargo:rerun-if-changed=.git/HEAD");
    println!("cargo:rerun-if-changed=.git/refs/heads");
    let hash = std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=GSG_GIT_HASH={hash}");
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        for target in ["-bin=gsg=", "-tests="] {
            println!("cargo:rustc-link-arg{target}-Wl,-rpath,{lib}");
        }
    }
}
