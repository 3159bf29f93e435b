//! The OptGradFP baseline (Kamra, Gupta, Fang, Liu & Tambe 2018, "Policy Learning for
//! Continuous Space Security Games using Neural Networks", AAAI): fictitious play with policy
//! gradients. Each side keeps a replay memory of the opponent's past sampled actions (here
//! allocations) — the empirical mixture of its past strategies — and takes a REINFORCE step
//! toward a best response to that mixture, with a decaying step `alpha_t = alpha / (1 + t /
//! tau)`. Each iteration plays `n_s` pairs (own samples vs memory samples) per side.

use gsg_core::rng::Stream;

use crate::embed::SideCells;

/// The replay memory of one side's past allocations, bounded FIFO.
#[derive(Clone, Debug, Default)]
pub struct StrategyMemory {
    items: Vec<SideCells>,
    capacity: usize,
    next: usize,
}

impl StrategyMemory {
    pub fn new(capacity: usize) -> Self {
        StrategyMemory { items: Vec::new(), capacity: capacity.max(1), next: 0 }
    }

    pub fn push(&mut self, a: SideCells) {
        if self.items.len() < self.capacity {
            self.items.push(a);
        } else {
            self.items[self.next] = a;
            self.next = (self.next + 1) % self.capacity;
        }
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// `n` uniform draws from the memory (empty memory: none).
    pub fn sample(&self, n: usize, s: &mut Stream) -> Vec<SideCells> {
        if self.items.is_empty() {
            return vec![];
        }
        (0..n).map(|_| self.items[s.below(self.items.len())].clone()).collect()
    }
}

/// The decaying fictitious-play step.
pub fn step_size(alpha: f64, t: u64, tau: f64) -> f64 {
    alpha / (1.0 + t as f64 / tau.max(1e-9))
}

/// The REINFORCE direction `mean(A s)` of one side against memory samples.
pub fn reinforce(scores: &[Vec<f64>], advantage: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; scores.first().map_or(0, Vec::len)];
    let n = advantage.len().max(1) as f64;
    for (s, a) in scores.iter().zip(advantage) {
        for (o, x) in out.iter_mut().zip(s) {
            *o += a * x / n;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use gsg_core::Cell;
    use gsg_core::rng::{Purpose, RngKey};

    #[test]
    fn memory_is_bounded_fifo_and_samples_what_it_holds() {
        let mut m = StrategyMemory::new(3);
        for i in 0..5 {
            m.push(vec![Cell::new(i, 0)]);
        }
        assert_eq!(m.len(), 3);
        let mut s = RngKey::new(0, 0, 0, None, Purpose::Custom(1)).stream();
        for a in m.sample(50, &mut s) {
            assert!((2..5).contains(&a[0].row), "{a:?}");
        }
    }

    #[test]
    fn step_decays() {
        assert_eq!(step_size(1.0, 0, 10.0), 1.0);
        assert!((step_size(1.0, 10, 10.0) - 0.5).abs() < 1e-12);
        assert_eq!(reinforce(&[vec![1.0, 2.0], vec![3.0, 0.0]], &[2.0, -1.0]), vec![-0.5, 2.0]);
    }
}
