//! The experience replay of one role (DQN's replay memory, Mnih et al. 2015), storing each
//! observation once.
//!
//! An agent's transitions come in a stream, step after step: the next observation of one
//! transition is, bit for bit, the observation of that agent's next transition. So the ring
//! keeps one observation per transition and links a transition to the slot that holds its
//! next observation. What cannot be linked is kept apart: the next observation of a terminal
//! transition (the agent's next transition starts a new episode), of one whose stream was reset
//! from outside (its next observation differs from the one given), and of each stream's latest
//! transition until the stream's next push arrives. Sampled transitions are exactly those a
//! store of both observations would give (`tests::equals_a_store_of_both_observations`), at
//! about half the memory.

use std::collections::HashMap;

#[cfg(test)]
use gsg_core::CHANNELS;
use tch::Tensor;

/// Where the next observation of a transition lives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Next {
    /// The observation of the transition in this slot (pushed later by the same stream).
    Slot(usize),
    /// In `apart` (terminal, or the stream was reset from outside).
    Apart,
    /// The stream's latest transition: in `pending`.
    Pending(usize),
}

/// A ring buffer of one role's transitions, observations stored as `f32`, each once.
pub struct Replay {
    capacity: usize,
    obs_len: usize,
    obs: Vec<f32>,
    actions: Vec<i64>,
    rewards: Vec<f32>,
    dones: Vec<f32>,
    next: Vec<Next>,
    /// Push count at which each slot was written (to tell a slot's occupants apart).
    written: Vec<u64>,
    apart: HashMap<usize, Vec<f32>>,
    /// Per stream: its latest transition (slot, push count) and that transition's next observation.
    pending: HashMap<usize, (usize, u64, Vec<f32>)>,
    pushes: u64,
    len: usize,
    pos: usize,
}

impl Replay {
    pub fn new(capacity: usize, obs_len: usize) -> Replay {
        let capacity = capacity.max(1);
        Replay {
            capacity,
            obs_len,
            obs: Vec::new(),
            actions: vec![0; capacity],
            rewards: vec![0.0; capacity],
            dones: vec![0.0; capacity],
            next: vec![Next::Apart; capacity],
            written: vec![0; capacity],
            apart: HashMap::new(),
            pending: HashMap::new(),
            pushes: 0,
            len: 0,
            pos: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bytes held by observations (the ring, what is kept apart, the pending ones).
    pub fn observation_bytes(&self) -> usize {
        let f = std::mem::size_of::<f32>();
        (self.obs.len() + self.apart.values().map(Vec::len).sum::<usize>()) * f
            + self.pending.values().map(|(_, _, v)| v.len() * f).sum::<usize>()
    }

    /// Adds one transition of agent stream `stream` (e.g. slot `i`, agent `k`: `i * n + k`).
    pub fn push(&mut self, stream: usize, obs: &[f32], action: i64, reward: f32, next_obs: &[f32], done: bool) {
        let (l, i) = (self.obs_len, self.pos);
        self.pushes += 1;
        // The slot's old occupant leaves. Nothing alive links to it (links point forward in
        // time, and the ring overwrites in time order), but it may be a stream's latest
        // transition (a ring smaller than the streams): that stream then has none pending.
        self.apart.remove(&i);
        if self.len == self.capacity
            && let Next::Pending(s) = self.next[i]
            && self.pending.get(&s).is_some_and(|(slot, _, _)| *slot == i)
        {
            self.pending.remove(&s);
        }
        // This stream's latest transition learns where its next observation is.
        if let Some((slot, at, next)) = self.pending.remove(&stream)
            && self.written[slot] == at
        {
            if next == obs {
                self.next[slot] = Next::Slot(i);
            } else {
                self.next[slot] = Next::Apart;
                self.apart.insert(slot, next);
            }
        }
        if self.obs.len() < (i + 1) * l {
            // Grow lazily so that small runs never allocate the full capacity.
            self.obs.extend_from_slice(obs);
        } else {
            self.obs[i * l..(i + 1) * l].copy_from_slice(obs);
        }
        self.actions[i] = action;
        self.rewards[i] = reward;
        self.dones[i] = if done { 1.0 } else { 0.0 };
        self.written[i] = self.pushes;
        if done {
            self.next[i] = Next::Apart;
            self.apart.insert(i, next_obs.to_vec());
        } else {
            self.next[i] = Next::Pending(stream);
            self.pending.insert(stream, (i, self.pushes, next_obs.to_vec()));
        }
        self.pos = (i + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// The next observation of the transition in slot `i`.
    fn next_obs(&self, i: usize) -> &[f32] {
        let l = self.obs_len;
        match self.next[i] {
            Next::Slot(j) => &self.obs[j * l..(j + 1) * l],
            Next::Apart => &self.apart[&i],
            Next::Pending(s) => &self.pending[&s].2,
        }
    }

    /// One transition: `(obs, action, reward, next_obs, done)`.
    pub fn transition(&self, i: usize) -> (&[f32], i64, f32, &[f32], bool) {
        let l = self.obs_len;
        (&self.obs[i * l..(i + 1) * l], self.actions[i], self.rewards[i], self.next_obs(i), self.dones[i] != 0.0)
    }

    /// The `n`-step view of the transition in slot `i` (Sutton 1988; Rainbow's multi-step
    /// target): `(R, s_{t+m}, gamma^m)` with `R = sum_{k<m} gamma^k r_{t+k}`, following the
    /// stream's links for `m <= n` steps. The chain stops early at a terminal transition
    /// (discount 0: no bootstrap), at an outside reset and at the stream's latest transition
    /// (bootstrap from that transition's next observation after `m < n` steps).
    pub fn n_step(&self, i: usize, n: usize, gamma: f64) -> (f64, &[f32], f64) {
        let (mut cur, mut ret, mut g) = (i, 0.0f64, 1.0f64);
        for k in 0..n.max(1) {
            ret += g * self.rewards[cur] as f64;
            g *= gamma;
            if self.dones[cur] != 0.0 {
                return (ret, self.next_obs(cur), 0.0);
            }
            match self.next[cur] {
                Next::Slot(j) if k + 1 < n => cur = j,
                _ => break,
            }
        }
        (ret, self.next_obs(cur), g)
    }

    /// Gathers `n`-step transitions at `idx` into tensors `(obs, actions, returns, s_{t+m},
    /// discounts)` (see [`Replay::n_step`]).
    pub(crate) fn batch_n_step(
        &self,
        idx: &[usize],
        shape: [i64; 3],
        n: usize,
        gamma: f64,
    ) -> (Tensor, Tensor, Tensor, Tensor, Tensor) {
        let l = self.obs_len;
        let mut o = Vec::with_capacity(idx.len() * l);
        let mut next = Vec::with_capacity(idx.len() * l);
        let (mut returns, mut discounts) = (Vec::with_capacity(idx.len()), Vec::with_capacity(idx.len()));
        for &i in idx {
            o.extend_from_slice(&self.obs[i * l..(i + 1) * l]);
            let (r, s, d) = self.n_step(i, n, gamma);
            next.extend_from_slice(s);
            returns.push(r as f32);
            discounts.push(d as f32);
        }
        let shape = [idx.len() as i64, shape[0], shape[1], shape[2]];
        (
            Tensor::from_slice(&o).view(shape),
            Tensor::from_slice(&idx.iter().map(|&i| self.actions[i]).collect::<Vec<_>>()),
            Tensor::from_slice(&returns),
            Tensor::from_slice(&next).view(shape),
            Tensor::from_slice(&discounts),
        )
    }

    /// Gathers the transitions at `idx` into tensors `(obs, actions, rewards, next_obs, dones)`.
    /// `shape`: one observation's `[channels, side, side]`.
    pub(crate) fn batch(&self, idx: &[usize], shape: [i64; 3]) -> (Tensor, Tensor, Tensor, Tensor, Tensor) {
        let l = self.obs_len;
        let mut o = Vec::with_capacity(idx.len() * l);
        let mut n = Vec::with_capacity(idx.len() * l);
        for &i in idx {
            o.extend_from_slice(&self.obs[i * l..(i + 1) * l]);
            n.extend_from_slice(self.next_obs(i));
        }
        let b = idx.len() as i64;
        let shape = [b, shape[0], shape[1], shape[2]];
        (
            Tensor::from_slice(&o).view(shape),
            Tensor::from_slice(&idx.iter().map(|&i| self.actions[i]).collect::<Vec<_>>()),
            Tensor::from_slice(&idx.iter().map(|&i| self.rewards[i]).collect::<Vec<_>>()),
            Tensor::from_slice(&n).view(shape),
            Tensor::from_slice(&idx.iter().map(|&i| self.dones[i]).collect::<Vec<_>>()),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gsg_core::rng::{Purpose, RngKey};

    /// `(obs, action, reward, next_obs, done)`, owned.
    type Owned = (Vec<f32>, i64, f32, Vec<f32>, bool);

    /// The old layout: both observations of every transition.
    struct Both {
        cap: usize,
        items: Vec<Option<Owned>>,
        pos: usize,
    }

    impl Both {
        fn push(&mut self, o: &[f32], a: i64, r: f32, n: &[f32], d: bool) {
            if self.items.len() < self.cap {
                self.items.push(None);
            }
            self.items[self.pos] = Some((o.to_vec(), a, r, n.to_vec(), d));
            self.pos = (self.pos + 1) % self.cap;
        }
    }

    /// Streams of agents in episodes: each next observation is the stream's next observation,
    /// except at episode ends and at outside resets (a new observation out of nowhere).
    fn check(capacity: usize, streams: usize, steps: usize, seed: u64) {
        let l = 4;
        let mut r = Replay::new(capacity, l);
        let mut both = Both { cap: capacity, items: Vec::new(), pos: 0 };
        let mut s = RngKey::new(seed, 0, 0, None, Purpose::Exploration).stream();
        let fresh = |s: &mut gsg_core::rng::Stream| (0..l).map(|_| s.below(1000) as f32).collect::<Vec<f32>>();
        let mut cur: Vec<Vec<f32>> = (0..streams).map(|_| fresh(&mut s)).collect();
        for step in 0..steps {
            for (k, c) in cur.iter_mut().enumerate() {
                let next = fresh(&mut s);
                let done = s.below(7) == 0;
                let (a, rw) = (s.below(15) as i64, step as f32 + k as f32 / 10.0);
                r.push(k, c, a, rw, &next, done);
                both.push(c, a, rw, &next, done);
                // After an episode end, or an outside reset (1 in 9), the stream's next
                // observation is not the one given.
                *c = if done || s.below(9) == 0 { fresh(&mut s) } else { next };
            }
            assert_eq!(r.len(), both.items.len());
            for i in 0..r.len() {
                let (o, a, rw, n, d) = r.transition(i);
                let (bo, ba, brw, bn, bd) = both.items[i].as_ref().unwrap();
                assert_eq!((o, a, rw, n, d), (&bo[..], *ba, *brw, &bn[..], *bd), "slot {i} after step {step}");
            }
        }
    }

    #[test]
    fn equals_a_store_of_both_observations() {
        check(50, 6, 40, 1); // wraps several times
        check(7, 3, 30, 2);
        check(4, 6, 20, 3); // a ring smaller than the streams
        check(1, 2, 10, 4);
        check(1000, 5, 30, 5); // never wraps
    }

    /// n-step returns against a direct computation over each stream's own history.
    #[test]
    fn n_step_follows_the_stream_to_the_episode_end() {
        let (l, gamma) = (3, 0.9);
        let mut r = Replay::new(100, l);
        // Stream 0: one episode of 5 steps; stream 1: 4 steps, then still running.
        let obs = |k: usize, t: usize| vec![(10 * k + t) as f32; l];
        for t in 0..5 {
            r.push(0, &obs(0, t), 0, t as f32 + 1.0, &obs(0, t + 1), t == 4);
            if t < 4 {
                r.push(1, &obs(1, t), 0, 10.0, &obs(1, t + 1), false);
            }
        }
        // Slot 0: stream 0 at t = 0, three steps: 1 + .9 * 2 + .81 * 3, bootstrap from s_3.
        let (ret, s, d) = r.n_step(0, 3, gamma);
        assert!((ret - (1.0 + 0.9 * 2.0 + 0.81 * 3.0)).abs() < 1e-9);
        assert_eq!((s, d), (&obs(0, 3)[..], 0.9f64.powi(3)));
        // Stream 0 at t = 3 (slot 6): the episode ends after two steps: no bootstrap.
        let (ret, s, d) = r.n_step(6, 3, gamma);
        assert!((ret - (4.0 + 0.9 * 5.0)).abs() < 1e-9);
        assert_eq!((s, d), (&obs(0, 5)[..], 0.0));
        // Stream 1 at t = 2 (slot 5): its latest transition is t = 3: two steps, then pending.
        let (ret, s, d) = r.n_step(5, 3, gamma);
        assert!((ret - (10.0 + 9.0)).abs() < 1e-9);
        assert_eq!((s, d), (&obs(1, 4)[..], 0.81));
        // n = 1 is the one-step transition.
        for i in 0..r.len() {
            let (_, _, rw, next, done) = r.transition(i);
            let (ret, s, d) = r.n_step(i, 1, gamma);
            assert_eq!((ret, s, d), (rw as f64, next, if done { 0.0 } else { gamma }));
        }
    }

    #[test]
    fn keeps_each_linked_observation_once() {
        let l = 100;
        let mut r = Replay::new(1000, l);
        let mut o = vec![0.0f32; l];
        for t in 0..1000 {
            let n = vec![t as f32 + 1.0; l];
            r.push(0, &o, 0, 0.0, &n, false);
            o = n;
        }
        // The ring plus one pending next observation, not two per transition.
        assert_eq!(r.observation_bytes(), (1000 + 1) * l * 4);
    }

    #[test]
    fn wraps_and_keeps_the_latest() {
        // A 1x1 "grid": 9 floats per observation.
        let mut r = Replay::new(3, CHANNELS);
        for i in 0..5 {
            let v = i as f32;
            r.push(0, &[v; CHANNELS], i, v, &[v + 0.5; CHANNELS], i == 4);
        }
        assert_eq!(r.len(), 3);
        let (o, a, rw, n, d) = r.batch(&[0, 1, 2], [CHANNELS as i64, 1, 1]);
        assert_eq!(o.size(), vec![3, CHANNELS as i64, 1, 1]);
        assert_eq!(Vec::<f32>::try_from(n.flatten(0, -1)).unwrap()[0], 3.5);
        // Positions 0 and 1 were overwritten by transitions 3 and 4.
        assert_eq!(Vec::<i64>::try_from(a).unwrap(), vec![3, 4, 2]);
        assert_eq!(Vec::<f32>::try_from(rw).unwrap(), vec![3.0, 4.0, 2.0]);
        assert_eq!(Vec::<f32>::try_from(d).unwrap(), vec![0.0, 1.0, 0.0]);
    }
}
