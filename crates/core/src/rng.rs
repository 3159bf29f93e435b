//! Counter-based randomness (contract §1 "Randomness").
//!
//! Every random value is a pure function of `(run seed, episode, step, agent, purpose)`: a
//! SplitMix64 finaliser folded over the five words. Any node can draw its own values, and a run
//! over DDS reproduces an in-process run of the same seed bit for bit. The exact algorithm is
//! documented in `docs/randomness.md` so that other implementations can match it.

use crate::agent::AgentId;

const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

/// SplitMix64's output function: a bijective 64-bit mixer.
#[inline]
pub const fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// What a random value is for. Each purpose has its own stream, so adding a draw for one
/// purpose never shifts the values of another.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Purpose {
    /// The park's random density map (agent: none, episode/step 0).
    Density,
    /// The spatial density's river and road.
    Terrain,
    /// A uniform defender allocation.
    DefenderAllocation,
    /// A uniform attacker allocation.
    AttackerAllocation,
    /// One detection draw of a drone (the agent) for the given attacker.
    Detection { attacker: u32 },
    /// One signal draw of a signalling drone (the agent) for the given attacker.
    Signal { attacker: u32 },
    /// The attacker's tie break between equally scored neighbours.
    AttackerTie,
    /// A random patrol policy's action.
    Action,
    /// Exploration (epsilon-greedy) in training.
    Exploration,
    /// Free for learners and tools: never used by the game itself.
    Custom(u32),
}

impl Purpose {
    /// The stable numeric code hashed into the key.
    pub const fn code(self) -> u64 {
        match self {
            Purpose::Density => 1,
            Purpose::Terrain => 2,
            Purpose::DefenderAllocation => 3,
            Purpose::AttackerAllocation => 4,
            Purpose::Detection { attacker } => (5 << 32) | attacker as u64,
            Purpose::Signal { attacker } => (6 << 32) | attacker as u64,
            Purpose::AttackerTie => 7,
            Purpose::Action => 8,
            Purpose::Exploration => 9,
            Purpose::Custom(x) => (10 << 32) | x as u64,
        }
    }
}

/// The address of one random value.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct RngKey {
    pub seed: u64,
    pub episode: u64,
    pub step: u64,
    /// `AgentId::code()`, or 0 for draws that belong to no agent.
    pub agent: u64,
    pub purpose: Purpose,
}

impl RngKey {
    pub fn new(seed: u64, episode: u64, step: u64, agent: Option<AgentId>, purpose: Purpose) -> Self {
        RngKey { seed, episode, step, agent: agent.map_or(0, AgentId::code), purpose }
    }

    /// The 64-bit hash of the key: `h = mix64(h + GOLDEN ^ word)` over
    /// `seed, episode, step, agent, purpose`, starting from `h = 0`.
    #[inline]
    pub fn hash(&self) -> u64 {
        let mut h = 0u64;
        for w in [self.seed, self.episode, self.step, self.agent, self.purpose.code()] {
            h = mix64(h.wrapping_add(GOLDEN) ^ w);
        }
        h
    }

    /// One uniform value in `[0, 1)` (53 bits).
    #[inline]
    pub fn uniform(&self) -> f64 {
        to_unit(self.hash())
    }

    /// A stream of values for draws that need more than one (allocations, terrain).
    pub fn stream(&self) -> Stream {
        Stream { state: self.hash() }
    }
}

#[inline]
fn to_unit(x: u64) -> f64 {
    (x >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// SplitMix64 seeded by a key's hash.
#[derive(Clone, Debug)]
pub struct Stream {
    state: u64,
}

impl Stream {
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN);
        mix64(self.state)
    }

    /// Uniform in `[0, 1)`.
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        to_unit(self.next_u64())
    }

    /// Uniform integer in `0..n` (multiply-high; `n > 0`).
    #[inline]
    pub fn below(&mut self, n: usize) -> usize {
        debug_assert!(n > 0);
        ((self.next_u64() as u128 * n as u128) >> 64) as usize
    }
}

/// A uniform integer in `0..n` from one key, without building a stream.
#[inline]
pub fn below(key: &RngKey, n: usize) -> usize {
    ((key.hash() as u128 * n as u128) >> 64) as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_pure_and_distinct() {
        let a = RngKey::new(1, 2, 3, Some(AgentId::drone(0)), Purpose::Detection { attacker: 0 });
        assert_eq!(a.hash(), a.hash());
        let variants = [
            RngKey { seed: 2, ..a },
            RngKey { episode: 3, ..a },
            RngKey { step: 4, ..a },
            RngKey::new(1, 2, 3, Some(AgentId::drone(1)), a.purpose),
            RngKey::new(1, 2, 3, Some(AgentId::ranger(0)), a.purpose),
            RngKey { purpose: Purpose::Detection { attacker: 1 }, ..a },
            RngKey { purpose: Purpose::Signal { attacker: 0 }, ..a },
        ];
        for v in variants {
            assert_ne!(v.hash(), a.hash(), "{v:?}");
        }
    }

    #[test]
    fn uniform_is_in_unit_interval_and_roughly_uniform() {
        let mut sum = 0.0;
        let n = 20_000;
        for i in 0..n {
            let u = RngKey::new(7, i, 0, None, Purpose::Action).uniform();
            assert!((0.0..1.0).contains(&u));
            sum += u;
        }
        let mean = sum / n as f64;
        assert!((mean - 0.5).abs() < 0.01, "mean {mean}");
    }

    #[test]
    fn below_covers_range() {
        let mut s = RngKey::new(3, 0, 0, None, Purpose::Terrain).stream();
        let mut seen = [0usize; 5];
        for _ in 0..5000 {
            seen[s.below(5)] += 1;
        }
        assert!(seen.iter().all(|&c| c > 800), "{seen:?}");
    }

    #[test]
    fn hash_is_stable_across_versions() {
        // Literal values, pinned on 2026-12-16 from this implementation: a change to the
        // algorithm (which would break the reproducibility of every recorded run, trace and
        // bag) fails here loudly.
        let k = RngKey::new(0, 0, 0, None, Purpose::Density);
        assert_eq!(k.hash(), 0xd9ac_f02f_0a41_b2b9);
        let mut s = k.stream();
        assert_eq!((s.next_u64(), s.below(1000)), (0x0e61_b751_18ff_5bdf, 638));
        let k = RngKey::new(7, 3, 11, Some(crate::AgentId::drone(2)), Purpose::Exploration);
        assert_eq!(k.hash(), 0x3a09_19b0_09cf_0526);
        let mut s = k.stream();
        assert_eq!((s.next_u64(), s.below(1000)), (0xd04d_70d0_5712_d564, 623));
        assert_eq!(mix64(0), 0);
        assert_eq!(mix64(GOLDEN), 0xE220_A839_7B1D_CDAF);
    }
}
