//! Learning for gsg, on libtorch through tch.

pub mod alloc;
pub mod alloc_eval;
pub mod alloc_policy;
pub mod alloc_train;
pub mod copo;
pub mod cuda;
pub mod ddqn;
pub mod embed;
pub mod exploit;
pub mod lp;
pub mod optgradfp;
pub mod pg;
pub mod policy;
pub mod qnet;
pub mod replay;
pub mod shipped;
pub mod torch_rng;
pub use tch;

/// The instruction set libtorch's CPU kernels may use, pinned for every process that runs a
/// network: oneDNN (convolutions) and MKL (matrix products) otherwise pick theirs per machine
/// (AVX-512 on one, AVX2 on another), sum in another order, and a near tie of a greedy argmax can
/// then flip, so a policy would play other episodes on another CPU (big-50's manifest figure
/// -278.36 on the machine that recorded it, -278.18 on an AVX2 AMD EPYC, 2026-12-22). A value
/// already in the environment is kept. AVX2 is the common level of the machines this project has
/// run on (`ONEDNN_MAX_CPU_ISA` is an upper bound; what MKL does with `MKL_CBWR=AVX2` on a CPU
/// without AVX2 is not checked).
pub const CPU_KERNEL_PINS: [(&str, &str); 2] = [("ONEDNN_MAX_CPU_ISA", "AVX2"), ("MKL_CBWR", "AVX2")];

/// Sets [`CPU_KERNEL_PINS`] where the environment does not name them. Call it first thing in
/// `main` (and in a test that compares a network's play with recorded figures), before any
/// thread is spawned and before libtorch runs a kernel (both libraries read
/// the variables once, at their first use).
///
/// # Safety
/// No other thread may be reading or writing the environment (`std::env::set_var`).
pub unsafe fn pin_cpu_kernels() {
    for (k, v) in CPU_KERNEL_PINS {
        if std::env::var_os(k).is_none() {
            // SAFETY: the caller guarantees that no other thread touches the environment.
            unsafe { std::env::set_var(k, v) };
        }
    }
}
