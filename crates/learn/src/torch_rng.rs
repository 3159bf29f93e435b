//! libtorch's CPU random generator is one per process, and every network initialiser draws from
//! it. A seeded build (`manual_seed`, then its networks) holds [`hold`] from the seed to its last
//! draw, and every other draw holds it too, so no thread's draws fall between another's seed and
//! its weights. Without it two threads building networks at once (parallel tests, a policy
//! loading beside a trainer) give a seeded run other initial weights.
//!
//! Invariant: every `nn::VarStore` initialiser and `Tensor::rand*` call in this crate runs while
//! this thread holds the guard. The guard is re-entrant per thread, so a seeded build may call
//! constructors that take it again.

use std::cell::Cell;
use std::sync::{Mutex, MutexGuard, PoisonError};

static GENERATOR: Mutex<()> = Mutex::new(());

thread_local! {
    static HELD: Cell<bool> = const { Cell::new(false) };
}

/// This thread's hold of the generator; released on drop (the outermost one only).
#[must_use = "the generator is released when the guard drops"]
pub struct TorchRng {
    guard: Option<MutexGuard<'static, ()>>,
}

impl Drop for TorchRng {
    fn drop(&mut self) {
        if self.guard.take().is_some() {
            HELD.with(|h| h.set(false));
        }
    }
}

/// Holds the generator (at once if this thread already does).
pub fn hold() -> TorchRng {
    if HELD.with(Cell::get) {
        return TorchRng { guard: None };
    }
    // A panic while held leaves no state to repair: the next seeded build reseeds.
    let guard = GENERATOR.lock().unwrap_or_else(PoisonError::into_inner);
    HELD.with(|h| h.set(true));
    TorchRng { guard: Some(guard) }
}

/// Holds the generator and seeds it; keep the guard until the last draw of the seeded build.
pub fn seeded(seed: i64) -> TorchRng {
    let g = hold();
    tch::manual_seed(seed);
    g
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind, Tensor};

    fn draws(seed: i64) -> Vec<f32> {
        let _g = seeded(seed);
        let a = Tensor::randn([16], (Kind::Float, Device::Cpu));
        std::thread::yield_now();
        let b = hold(); // re-entrant: no deadlock
        let c = Tensor::randn([16], (Kind::Float, Device::Cpu));
        drop(b);
        Vec::try_from(Tensor::cat(&[a, c], 0)).unwrap()
    }

    /// A seeded sequence of draws is the same while other threads draw and reseed at once.
    #[test]
    fn seeded_draws_are_not_interleaved_with_other_threads() {
        let alone = draws(11);
        let stop = std::sync::atomic::AtomicBool::new(false);
        let together = std::thread::scope(|s| {
            let noise = s.spawn(|| {
                let mut n = 0u64;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    let _g = seeded(n as i64);
                    let _ = Tensor::randn([64], (Kind::Float, Device::Cpu));
                    n += 1;
                }
                n
            });
            let runs: Vec<Vec<f32>> = (0..200).map(|_| draws(11)).collect();
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
            assert!(noise.join().unwrap() > 0, "the other thread drew");
            runs
        });
        assert!(together.iter().all(|r| *r == alone));
        assert!(!HELD.with(Cell::get), "released after the outermost guard");
    }
}
