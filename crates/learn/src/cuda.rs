//! libtorch's CUDA backend, loaded on demand.
//!
//! The PyTorch wheel's `libtorch_cuda.so` (with cuBLAS, cuDNN, NCCL, ... behind it) registers
//! the CUDA device when it is loaded; nothing calls into it directly, so the linker's default
//! `--as-needed` leaves it out (tch-rs issues #907, #980). Linking it into every process with
//! `--no-as-needed -ltorch` costs each one about 270 MB of resident memory and start-up time
//! (measured: a patrol node 400-520 MB instead of 136 MB; `gsg bench nodes`, BENCHMARKS.md) on
//! machines that have no GPU. So processes start CPU-only and a command that wants a GPU calls
//! [`load_backend`] first, before its first tensor on the device.

/// The folder of the libtorch this crate was built against (torch-sys's `DEP_TCH_LIBTORCH_LIB`).
pub const LIBTORCH_LIB: Option<&str> = option_env!("GSG_LIBTORCH_LIB");

/// Loads `libtorch_cuda.so` from [`LIBTORCH_LIB`] once (later calls return the first answer).
/// Call it before anything asks libtorch about CUDA: libtorch keeps its first answer.
/// `Ok(false)`: this libtorch has no CUDA backend (a CPU build). After `Ok(true)`,
/// `tch::Cuda::is_available()` says whether a GPU is usable.
pub fn load_backend() -> Result<bool, String> {
    static LOADED: std::sync::OnceLock<Result<bool, String>> = std::sync::OnceLock::new();
    LOADED
        .get_or_init(|| {
            let Some(dir) = LIBTORCH_LIB else { return Ok(false) };
            let path = std::path::Path::new(dir).join("libtorch_cuda.so");
            if !path.exists() {
                return Ok(false);
            }
            let c = std::ffi::CString::new(path.as_os_str().as_encoded_bytes())
                .map_err(|_| format!("{}: a NUL byte in the path", path.display()))?;
            // SAFETY: a valid C string; the library stays loaded for the life of the process.
            let handle = unsafe { libc::dlopen(c.as_ptr(), libc::RTLD_NOW | libc::RTLD_GLOBAL) };
            if handle.is_null() {
                // SAFETY: dlerror returns a thread-local message or null.
                let why = unsafe { libc::dlerror() };
                let why = if why.is_null() {
                    "unknown error".to_string()
                } else {
                    // SAFETY: dlerror's message is a NUL-terminated string.
                    unsafe { std::ffi::CStr::from_ptr(why) }.to_string_lossy().into_owned()
                };
                return Err(format!("loading {}: {why}", path.display()));
            }
            Ok(true)
        })
        .clone()
}

/// Whether training can run on `device`: always for the CPU; for `Cuda(i)` after loading the
/// backend ([`load_backend`]), when libtorch then sees more than `i` CUDA devices. The error says
/// why not.
pub fn check_device(device: tch::Device) -> Result<(), String> {
    let tch::Device::Cuda(i) = device else { return Ok(()) };
    match load_backend()? {
        false => Err("this libtorch has no CUDA backend (a CPU build)".into()),
        true => {
            let n = tch::Cuda::device_count();
            if tch::Cuda::is_available() && (i as i64) < n {
                Ok(())
            } else {
                Err(format!("libtorch sees {n} CUDA device(s) here (no GPU, no driver, or a CPU-only libtorch)"))
            }
        }
    }
}
