//! Allocation policies (CombSGPO, AAMAS 2021, §4.3 and supplementary): for each side a
//! Gaussian actor over its allocation embedding — input the density map, FC + tanh, then a mean
//! head (FC + tanh) and a variance head (FC + sigmoid) — and for the defender a critic (FC +
//! tanh, one unit) used as the baseline. A sampled embedding becomes an allocation through the
//! nearest-allocation lookup of `embed`; each sampled pair is played through the patrolling
//! stage by `PayoffSimulator`, with the trained patrol networks, all pairs batched together.

use std::sync::Arc;

use gsg_core::rng::{Purpose, RngKey, Stream};
use gsg_core::{Allocation, DroneAction, Game, Move, PolicyContext, RandomPatrol, VecEnv};
use serde::{Deserialize, Serialize};
use tch::nn::{self, Module, OptimizerConfig};
use tch::{Device, Kind, Tensor};

use crate::embed::SideCells;
use crate::policy::LearnedPatrol;

/// Every hyper-parameter of allocation learning (contract §2 defaults); saved with every run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AllocConfig {
    /// Defender actor/critic width; `None`: 64 (N < 15) / 128 (N >= 15).
    pub hidden_defender: Option<usize>,
    pub hidden_attacker: usize,
    /// `n_s`: sampled allocation pairs per iteration.
    pub samples: usize,
    /// Actor learning rate (coPO's alpha); `None`: 15x15 4e-5 (1 attacker) / 3e-5 (2),
    /// 10x10 3e-5.
    pub actor_lr: Option<f64>,
    /// The attacker's step (coPO's two-step form, `copo`; PG, OptGradFP and Random's attacker
    /// too). Default 1e-3: measured on ss-10 (docs/allocation.md, "Step sizes"), the attacker then
    /// gets closest to a best response. `None`: `actor_lr`, the paper's single alpha.
    pub attacker_lr: Option<f64>,
    pub critic_lr: f64,
    /// Lower bound of the variance head (keeps log-probabilities finite).
    pub min_variance: f64,
    /// Entropy bonus of a categorical actor (`Representation::Cells`): each side also seeks
    /// `entropy * H(pi)`, so a softmax does not collapse onto the first good cell before the
    /// opponent has answered. 0: none. Gaussian actors ignore it (their floor is the variance's).
    pub entropy: f64,
    pub max_iterations: u64,
    /// Time to converge, judged after the run (`alloc_train::converged_at`): the first iteration
    /// from which the `window`-iteration mean payoff stays within `tolerance` (relative) of its
    /// final value, or three standard errors when noisier.
    pub window: u64,
    pub tolerance: f64,
}

impl Default for AllocConfig {
    fn default() -> Self {
        AllocConfig {
            hidden_defender: None,
            hidden_attacker: 32,
            samples: 10,
            actor_lr: None,
            attacker_lr: Some(1e-3),
            critic_lr: 1e-2,
            min_variance: 1e-3,
            entropy: 0.0,
            max_iterations: 3000,
            window: 200,
            tolerance: 0.02,
        }
    }
}

impl AllocConfig {
    pub fn hidden_defender(&self, game: &Game) -> usize {
        self.hidden_defender.unwrap_or(if game.n() >= 15 { 128 } else { 64 })
    }
    pub fn actor_lr(&self, game: &Game) -> f64 {
        self.actor_lr.unwrap_or(match (game.n() >= 15, game.n_attackers()) {
            (true, 1) => 4e-5,
            _ => 3e-5,
        })
    }
    pub fn attacker_lr(&self, game: &Game) -> f64 {
        self.attacker_lr.unwrap_or_else(|| self.actor_lr(game))
    }
}

pub use gsg_core::policy_space::normal;

/// The gradient of `f()` with respect to every variable of `vs`, flattened in `names` order
/// (variables `f` does not reach: zeros).
fn gradient(vs: &nn::VarStore, names: &[String], f: impl FnOnce() -> Tensor) -> Vec<f64> {
    vs.trainable_variables().iter().for_each(|t| {
        let mut g = t.grad();
        if g.defined() {
            let _ = g.zero_();
        }
    });
    f().backward();
    let vars = vs.variables();
    names
        .iter()
        .flat_map(|name| {
            let g = vars[name].grad();
            let v: Vec<f32> = if g.defined() {
                Vec::try_from(g.flatten(0, -1)).unwrap_or_default()
            } else {
                vec![0.0; vars[name].numel()]
            };
            v.into_iter().map(f64::from)
        })
        .collect()
}

/// Adds `delta` (flattened in `names` order) to the variables of `vs`.
fn add_to(vs: &nn::VarStore, names: &[String], delta: &[f64]) {
    let vars = vs.variables();
    let mut off = 0;
    tch::no_grad(|| {
        for name in names {
            let mut v = vars[name].shallow_clone();
            let n = v.numel();
            let d: Vec<f32> = delta[off..off + n].iter().map(|&x| x as f32).collect();
            let _ = v.f_add_(&Tensor::from_slice(&d).view(v.size().as_slice()));
            off += n;
        }
    });
}

/// A Gaussian policy over a `k`-dimensional embedding.
pub struct GaussianActor {
    pub vs: nn::VarStore,
    fc: nn::Linear,
    mean: nn::Linear,
    var: nn::Linear,
    min_variance: f64,
    names: Vec<String>,
}

impl GaussianActor {
    pub fn new(n_in: usize, hidden: usize, k: usize, min_variance: f64) -> GaussianActor {
        let _rng = crate::torch_rng::hold();
        let vs = nn::VarStore::new(Device::Cpu);
        let r = vs.root();
        let fc = nn::linear(&r / "fc", n_in as i64, hidden as i64, Default::default());
        let mean = nn::linear(&r / "mean", hidden as i64, k as i64, Default::default());
        let var = nn::linear(&r / "var", hidden as i64, k as i64, Default::default());
        let mut names: Vec<String> = vs.variables().into_keys().collect();
        names.sort();
        GaussianActor { vs, fc, mean, var, min_variance, names }
    }

    /// `(mean, variance)`, each `[k]`, for the density input `[1, N^2]`.
    pub fn heads(&self, x: &Tensor) -> (Tensor, Tensor) {
        let h = self.fc.forward(x).tanh();
        let mean = self.mean.forward(&h).tanh().squeeze_dim(0);
        let var = self.var.forward(&h).sigmoid().squeeze_dim(0).clamp_min(self.min_variance);
        (mean, var)
    }

    /// `n` embeddings drawn from the policy (deterministic in the stream).
    pub fn sample(&self, x: &Tensor, n: usize, s: &mut Stream) -> Vec<Vec<f32>> {
        let (m, v) = tch::no_grad(|| self.heads(x));
        let m: Vec<f32> = Vec::try_from(m).unwrap_or_default();
        let sd: Vec<f32> = Vec::try_from(v.sqrt()).unwrap_or_default();
        (0..n).map(|_| gsg_core::policy_space::draw_gaussian(&m, &sd, s)).collect()
    }

    /// `log pi(e)` for embeddings `[B, k]`, with gradient.
    pub fn log_prob(&self, x: &Tensor, e: &Tensor) -> Tensor {
        let (m, v) = self.heads(x);
        let d = e - m.unsqueeze(0);
        let quad: Tensor = &d * &d / v.unsqueeze(0);
        let lp: Tensor = (quad + v.log().unsqueeze(0) + (2.0 * std::f64::consts::PI).ln()) * -0.5;
        lp.sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
    }

    /// The score vector `grad log pi(e_b)` of each sample, parameters in name order.
    pub fn score_vectors(&self, x: &Tensor, samples: &[Vec<f32>]) -> Vec<Vec<f64>> {
        samples
            .iter()
            .map(|e| {
                gradient(&self.vs, &self.names, || {
                    self.log_prob(x, &Tensor::from_slice(e).unsqueeze(0)).sum(Kind::Float)
                })
            })
            .collect()
    }

    /// Adds `delta` (parameters in name order) to the parameters.
    pub fn apply_delta(&self, delta: &[f64]) {
        add_to(&self.vs, &self.names, delta)
    }

    pub fn parameter_count(&self) -> usize {
        self.vs.variables().values().map(|t| t.numel()).sum()
    }

    /// The policy's mean embedding.
    pub fn mean_embedding(&self, x: &Tensor) -> Vec<f32> {
        tch::no_grad(|| Vec::try_from(self.heads(x).0).unwrap_or_default())
    }
}

/// A categorical policy over cells (beyond the paper; `Representation::Cells`): for each of
/// `agents` agents a softmax over the `cells` cells, from the density input through FC + tanh.
/// It can express any mixture over start cells — a Gaussian over coordinates is one blob.
pub struct CategoricalActor {
    pub vs: nn::VarStore,
    fc: nn::Linear,
    logits: nn::Linear,
    agents: usize,
    cells: usize,
    names: Vec<String>,
}

impl CategoricalActor {
    pub fn new(n_in: usize, hidden: usize, agents: usize, cells: usize) -> CategoricalActor {
        let _rng = crate::torch_rng::hold();
        let vs = nn::VarStore::new(Device::Cpu);
        let r = vs.root();
        let fc = nn::linear(&r / "fc", n_in as i64, hidden as i64, Default::default());
        let logits = nn::linear(&r / "logits", hidden as i64, (agents * cells) as i64, Default::default());
        let mut names: Vec<String> = vs.variables().into_keys().collect();
        names.sort();
        CategoricalActor { vs, fc, logits, agents, cells, names }
    }

    /// Log-probabilities `[agents, cells]` for the density input `[1, N^2]`.
    pub fn log_probs(&self, x: &Tensor) -> Tensor {
        let h = self.fc.forward(x).tanh();
        self.logits.forward(&h).view([self.agents as i64, self.cells as i64]).log_softmax(1, Kind::Float)
    }

    /// Probabilities, agent-major.
    pub fn probabilities(&self, x: &Tensor) -> Vec<f32> {
        tch::no_grad(|| Vec::try_from(self.log_probs(x).exp().flatten(0, -1)).unwrap_or_default())
    }

    /// `n` draws, each the cell index of every agent (as `f32`), deterministic in the stream.
    pub fn sample(&self, x: &Tensor, n: usize, s: &mut Stream) -> Vec<Vec<f32>> {
        let p = self.probabilities(x);
        (0..n).map(|_| gsg_core::policy_space::draw_cells(&p, self.agents, self.cells, s)).collect()
    }

    /// `log pi(e)` of one draw, with gradient.
    fn log_prob(&self, x: &Tensor, e: &[f32]) -> Tensor {
        let lp = self.log_probs(x);
        let idx: Vec<i64> = e.iter().map(|&v| (v.max(0.0) as i64).min(self.cells as i64 - 1)).collect();
        lp.gather(1, &Tensor::from_slice(&idx).unsqueeze(1), false).sum(Kind::Float)
    }
}

/// An allocation actor: the paper's Gaussian over an embedding, or a categorical policy over
/// cells. Both give draws, per-draw score vectors (parameters in name order) and steps.
pub enum Actor {
    Gaussian(GaussianActor),
    Categorical(CategoricalActor),
}

impl Actor {
    pub fn vs(&self) -> &nn::VarStore {
        match self {
            Actor::Gaussian(a) => &a.vs,
            Actor::Categorical(a) => &a.vs,
        }
    }

    fn names(&self) -> &[String] {
        match self {
            Actor::Gaussian(a) => &a.names,
            Actor::Categorical(a) => &a.names,
        }
    }

    pub fn sample(&self, x: &Tensor, n: usize, s: &mut Stream) -> Vec<Vec<f32>> {
        match self {
            Actor::Gaussian(a) => a.sample(x, n, s),
            Actor::Categorical(a) => a.sample(x, n, s),
        }
    }

    /// The score vector `grad log pi(e_b)` of each draw, parameters in name order.
    pub fn score_vectors(&self, x: &Tensor, samples: &[Vec<f32>]) -> Vec<Vec<f64>> {
        match self {
            Actor::Gaussian(a) => a.score_vectors(x, samples),
            Actor::Categorical(a) => samples.iter().map(|e| gradient(&a.vs, &a.names, || a.log_prob(x, e))).collect(),
        }
    }

    /// Adds `delta` (parameters in name order) to the parameters.
    pub fn apply_delta(&self, delta: &[f64]) {
        add_to(self.vs(), self.names(), delta)
    }

    /// The gradient of the policy's entropy (summed over agents), parameters in name order; a
    /// Gaussian's: zeros (its spread is bounded by its variance floor instead).
    pub fn entropy_gradient(&self, x: &Tensor) -> Vec<f64> {
        match self {
            Actor::Gaussian(a) => vec![0.0; a.parameter_count()],
            Actor::Categorical(a) => gradient(&a.vs, &a.names, || {
                let lp = a.log_probs(x);
                -(lp.exp() * &lp).sum(Kind::Float)
            }),
        }
    }

    /// Where the policy stands, for logs: the Gaussian's mean, or the probabilities.
    pub fn location(&self, x: &Tensor) -> Vec<f32> {
        match self {
            Actor::Gaussian(a) => a.mean_embedding(x),
            Actor::Categorical(a) => a.probabilities(x),
        }
    }

    /// How spread the policy is: the Gaussian's mean variance, or agent 0's entropy over
    /// `ln(cells)` (1: uniform, 0: one cell).
    pub fn spread(&self, x: &Tensor) -> f64 {
        match self {
            Actor::Gaussian(a) => tch::no_grad(|| a.heads(x).1.mean(Kind::Float).double_value(&[])),
            Actor::Categorical(a) => {
                let p = a.probabilities(x);
                let h: f64 = p[..a.cells].iter().filter(|&&q| q > 0.0).map(|&q| -(q as f64) * (q as f64).ln()).sum();
                h / (a.cells as f64).ln().max(1e-12)
            }
        }
    }

    /// Agent 0's point in coordinates, for logs: the Gaussian's mean (its first two
    /// dimensions), or the expected cell centre under the categorical.
    pub fn first_point(&self, x: &Tensor, n: usize) -> (f64, f64) {
        match self {
            Actor::Gaussian(a) => {
                let m = a.mean_embedding(x);
                (m.first().copied().unwrap_or(0.0) as f64, m.get(1).copied().unwrap_or(0.0) as f64)
            }
            Actor::Categorical(a) => {
                let p = a.probabilities(x);
                let (mut r, mut c) = (0.0, 0.0);
                for (i, &q) in p[..a.cells].iter().enumerate() {
                    r += q as f64 * crate::embed::centre(i / n, n) as f64;
                    c += q as f64 * crate::embed::centre(i % n, n) as f64;
                }
                (r, c)
            }
        }
    }
}

/// The defender's critic: a state-value baseline for the payoff.
pub struct Critic {
    pub vs: nn::VarStore,
    fc: nn::Linear,
    out: nn::Linear,
    opt: nn::Optimizer,
}

impl Critic {
    pub fn new(n_in: usize, hidden: usize, lr: f64) -> Result<Critic, tch::TchError> {
        let _rng = crate::torch_rng::hold();
        let vs = nn::VarStore::new(Device::Cpu);
        let fc = nn::linear(vs.root() / "fc", n_in as i64, hidden as i64, Default::default());
        let out = nn::linear(vs.root() / "out", hidden as i64, 1, Default::default());
        let opt = nn::Adam::default().build(&vs, lr)?;
        Ok(Critic { vs, fc, out, opt })
    }

    pub fn value(&self, x: &Tensor) -> f64 {
        tch::no_grad(|| self.out.forward(&self.fc.forward(x).tanh()).double_value(&[0, 0]))
    }

    /// One Adam step on the squared error to the sampled payoffs.
    pub fn fit(&mut self, x: &Tensor, payoffs: &[f64]) {
        let v = self.out.forward(&self.fc.forward(x).tanh()).squeeze();
        let y = Tensor::from_slice(&payoffs.iter().map(|&p| p as f32).collect::<Vec<_>>());
        let loss = (v - y).pow_tensor_scalar(2).mean(Kind::Float);
        self.opt.backward_step(&loss);
    }
}

/// Who patrols while allocations are evaluated.
pub enum Patrol {
    /// Trained networks, one batched forward per role for all running pairs.
    Learned(Box<LearnedPatrol>),
    /// Uniform random patrol (for tests and when no trained policy exists).
    Random,
    /// Every defender stays where it was deployed, without comm (tests with known answers).
    Stay,
}

/// Plays allocation pairs through the patrolling stage, batched: `batch` worlds, each taking
/// the next pair as soon as its episode ends, so no world idles while pairs remain.
pub struct PayoffSimulator {
    pub game: Arc<Game>,
    pub patrol: Patrol,
    seed: u64,
    venv: VecEnv,
    next_episode: u64,
    /// When set, counts per cell the steps in which an active attacker attacked it.
    pub attack_counts: Option<Vec<u64>>,
    /// Episodes played since construction (all calls).
    pub episodes_played: u64,
}

impl PayoffSimulator {
    pub fn new(game: Arc<Game>, patrol: Patrol, seed: u64, batch: usize) -> PayoffSimulator {
        PayoffSimulator {
            venv: VecEnv::new(Arc::clone(&game), seed, batch.max(1)),
            game,
            patrol,
            seed,
            next_episode: 0,
            attack_counts: None,
            episodes_played: 0,
        }
    }

    pub fn batch(&self) -> usize {
        self.venv.len()
    }

    /// Starts over: fresh worlds in every batch slot (attackers with no score-map memory) and
    /// the episode counter back at 0, as right after [`PayoffSimulator::new`]. An evaluation that
    /// restarts before each strategy plays every strategy on the same episode numbers (the same
    /// detection, signal and tie-break draws), whatever was evaluated before.
    pub fn restart(&mut self) {
        let b = self.venv.len();
        self.venv = VecEnv::new(Arc::clone(&self.game), self.seed, b);
        self.next_episode = 0;
    }

    /// The defender's payoff `R_d` of one episode per pair (defender cells: drones then
    /// rangers); pair `k` of a call is episode `first + k`, `first` counting on from the last
    /// call. A pair that is not a valid allocation scores NaN (callers pass decoded or validated
    /// allocations; see [`gsg_core::game::validate_sides`]).
    pub fn play(&mut self, pairs: &[(SideCells, SideCells)]) -> Vec<f64> {
        let b = self.venv.len();
        let (nd, nr) = (self.game.n_drones(), self.game.n_rangers());
        let first = self.next_episode;
        self.next_episode += pairs.len() as u64;
        let mut out = vec![f64::NAN; pairs.len()];
        let mut playing: Vec<Option<usize>> = vec![None; b];
        let mut next = 0usize;
        let mut drones = vec![DroneAction::STAY; b * nd];
        let mut rangers = vec![Move::Stay; b * nr];
        let mut gathered: (Vec<f32>, Vec<f32>) = (Vec::new(), Vec::new());
        loop {
            for (i, slot) in playing.iter_mut().enumerate() {
                while slot.is_none() && next < pairs.len() {
                    let (def, att) = &pairs[next];
                    let alloc = Allocation {
                        drones: def.get(..nd).unwrap_or(def).to_vec(),
                        rangers: def.get(nd..).unwrap_or(&[]).to_vec(),
                        attackers: att.clone(),
                    };
                    if self.venv.reset_slot_with(i, first + next as u64, &alloc).is_ok() {
                        *slot = Some(next);
                    }
                    next += 1;
                }
            }
            let running: Vec<bool> = playing.iter().map(Option::is_some).collect();
            if !running.iter().any(|&r| r) {
                break;
            }
            self.decide(&running, &mut drones, &mut rangers, &mut gathered);
            if self.venv.step_running_masked(&drones, &rangers, &running).is_err() {
                break;
            }
            for (i, slot) in playing.iter_mut().enumerate() {
                let Some(k) = *slot else { continue };
                let w = self.venv.slot(i).world();
                if let Some(counts) = self.attack_counts.as_mut() {
                    for (&c, st) in w.attackers().iter().zip(w.status()) {
                        if st.is_active() {
                            counts[c] += 1;
                        }
                    }
                }
                if w.is_done() {
                    out[k] = w.totals().defender_utility;
                    *slot = None;
                    self.episodes_played += 1;
                }
            }
        }
        out
    }

    /// The defenders' actions of every running slot.
    fn decide(
        &self,
        running: &[bool],
        drones: &mut [DroneAction],
        rangers: &mut [Move],
        gathered: &mut (Vec<f32>, Vec<f32>),
    ) {
        let (nd, nr) = (self.game.n_drones(), self.game.n_rangers());
        match &self.patrol {
            Patrol::Learned(p) => {
                let all = running.iter().all(|&r| r);
                let rows: Vec<usize> = (0..running.len()).filter(|&i| running[i]).collect();
                let obs = |buf: &[f32], per: usize, out: &mut Vec<f32>| {
                    out.clear();
                    for &i in &rows {
                        out.extend_from_slice(&buf[i * per..(i + 1) * per]);
                    }
                };
                let block = gsg_core::CHANNELS * self.game.cells();
                let (d_obs, r_obs) = if all {
                    (self.venv.drone_observations(), self.venv.ranger_observations())
                } else {
                    obs(self.venv.drone_observations(), nd * block, &mut gathered.0);
                    obs(self.venv.ranger_observations(), nr * block, &mut gathered.1);
                    (&gathered.0[..], &gathered.1[..])
                };
                let (d_act, r_act) = (p.drone.greedy(d_obs), p.ranger.greedy(r_obs));
                for (row, &i) in rows.iter().enumerate() {
                    for k in 0..nd {
                        let a = d_act.get(row * nd + k).copied().unwrap_or(usize::MAX);
                        drones[i * nd + k] = DroneAction::from_index(a).unwrap_or(DroneAction::STAY);
                    }
                    for k in 0..nr {
                        let a = r_act.get(row * nr + k).copied().unwrap_or(usize::MAX);
                        rangers[i * nr + k] = Move::from_index(a).unwrap_or(Move::Stay);
                    }
                }
            }
            Patrol::Random => {
                for i in (0..running.len()).filter(|&i| running[i]) {
                    let w = self.venv.slot(i).world();
                    let ctx = PolicyContext { seed: self.seed, episode: w.episode(), t: w.t() };
                    for k in 0..nd {
                        drones[i * nd + k] = RandomPatrol::drone_action(&ctx, k);
                    }
                    for k in 0..nr {
                        rangers[i * nr + k] = RandomPatrol::ranger_move(&ctx, k);
                    }
                }
            }
            Patrol::Stay => {
                drones.fill(DroneAction::STAY);
                rangers.fill(Move::Stay);
            }
        }
    }
}

/// The density map as the policies' input `[1, N^2]`.
pub fn density_input(game: &Game) -> Tensor {
    Tensor::from_slice(game.density_f32()).unsqueeze(0)
}

/// A stream for iteration `it` of a run (purpose-separated per use).
pub fn stream(seed: u64, it: u64, what: u32) -> Stream {
    RngKey::new(seed, it, 0, None, Purpose::Custom(200 + what)).stream()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_prob_matches_the_gaussian_formula_and_scores_match_finite_differences() {
        let a = GaussianActor::new(4, 8, 3, 1e-3);
        let x = Tensor::from_slice(&[0.2f32, 0.5, 1.0, 0.0]).unsqueeze(0);
        let (m, v) = a.heads(&x);
        let (m, v): (Vec<f32>, Vec<f32>) = (Vec::try_from(m).unwrap(), Vec::try_from(v).unwrap());
        let e = vec![0.1f32, -0.3, 0.7];
        let want: f64 = (0..3)
            .map(|i| -0.5 * ((e[i] - m[i]).powi(2) / v[i] + v[i].ln() + (2.0 * std::f32::consts::PI).ln()) as f64)
            .sum();
        let got = a.log_prob(&x, &Tensor::from_slice(&e).unsqueeze(0)).double_value(&[0]);
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
        // Score vector against a finite difference on every 7th parameter.
        let s = &a.score_vectors(&x, std::slice::from_ref(&e))[0];
        assert_eq!(s.len(), a.parameter_count());
        let h = 1e-2;
        for j in (0..s.len()).step_by(7) {
            let mut d = vec![0.0; s.len()];
            d[j] = h;
            a.apply_delta(&d);
            let up = a.log_prob(&x, &Tensor::from_slice(&e).unsqueeze(0)).double_value(&[0]);
            d[j] = -2.0 * h;
            a.apply_delta(&d);
            let down = a.log_prob(&x, &Tensor::from_slice(&e).unsqueeze(0)).double_value(&[0]);
            d[j] = h;
            a.apply_delta(&d);
            let fd = (up - down) / (2.0 * h);
            assert!((fd - s[j]).abs() < 2e-2 * (1.0 + s[j].abs()), "param {j}: fd {fd} vs {}", s[j]);
        }
    }

    #[test]
    fn categorical_draws_follow_the_probabilities_and_scores_match_finite_differences() {
        let a = CategoricalActor::new(4, 6, 2, 5);
        let x = Tensor::from_slice(&[0.2f32, 0.5, 1.0, 0.0]).unsqueeze(0);
        let p = a.probabilities(&x);
        assert_eq!(p.len(), 10);
        assert!((p[..5].iter().sum::<f32>() - 1.0).abs() < 1e-5 && (p[5..].iter().sum::<f32>() - 1.0).abs() < 1e-5);
        let mut s = RngKey::new(1, 0, 0, None, Purpose::Custom(9)).stream();
        let draws = a.sample(&x, 20_000, &mut s);
        for k in 0..2 {
            for c in 0..5 {
                let f = draws.iter().filter(|d| d[k] as usize == c).count() as f32 / 20_000.0;
                assert!((f - p[k * 5 + c]).abs() < 0.015, "agent {k} cell {c}: {f} vs {}", p[k * 5 + c]);
            }
        }
        let actor = Actor::Categorical(a);
        let e = vec![3.0f32, 1.0];
        let sv = &actor.score_vectors(&x, std::slice::from_ref(&e))[0];
        let Actor::Categorical(a) = &actor else { unreachable!() };
        let lp = |a: &CategoricalActor| a.log_prob(&x, &e).double_value(&[]);
        let h = 1e-2;
        for j in (0..sv.len()).step_by(5) {
            let mut d = vec![0.0; sv.len()];
            d[j] = h;
            actor.apply_delta(&d);
            let up = lp(a);
            d[j] = -2.0 * h;
            actor.apply_delta(&d);
            let down = lp(a);
            d[j] = h;
            actor.apply_delta(&d);
            let fd = (up - down) / (2.0 * h);
            assert!((fd - sv[j]).abs() < 2e-2 * (1.0 + sv[j].abs()), "param {j}: fd {fd} vs {}", sv[j]);
        }
        // The entropy gradient against finite differences of the entropy.
        let eg = actor.entropy_gradient(&x);
        let ent = |a: &CategoricalActor| {
            let lp = tch::no_grad(|| a.log_probs(&x));
            -(lp.exp() * &lp).sum(Kind::Float).double_value(&[])
        };
        for j in (0..eg.len()).step_by(7) {
            let mut d = vec![0.0; eg.len()];
            d[j] = h;
            actor.apply_delta(&d);
            let up = ent(a);
            d[j] = -2.0 * h;
            actor.apply_delta(&d);
            let down = ent(a);
            d[j] = h;
            actor.apply_delta(&d);
            let fd = (up - down) / (2.0 * h);
            assert!((fd - eg[j]).abs() < 1e-2 * (1.0 + eg[j].abs()), "param {j}: fd {fd} vs {}", eg[j]);
        }
    }

    #[test]
    fn payoff_simulator_matches_one_episode_at_a_time() {
        let game =
            Game::new(gsg_core::Scenario::preset("ms-10").unwrap(), gsg_core::DensityMap::random(10, 0)).unwrap();
        let pairs: Vec<(SideCells, SideCells)> = (0..7)
            .map(|i| {
                let a = Allocation::uniform(&game, 9, i);
                (a.drones.into_iter().chain(a.rangers).collect(), a.attackers)
            })
            .collect();
        let mut batched = PayoffSimulator::new(game.clone(), Patrol::Random, 4, 3);
        let got = batched.play(&pairs);
        assert_eq!(got.len(), 7);
        assert!(got.iter().all(|u| u.is_finite()));
        // The same pairs, one per call: the same payoffs only where the attacker's score map
        // history is the same (first use of each slot), so compare the first chunk.
        let mut single = PayoffSimulator::new(game, Patrol::Random, 4, 3);
        assert_eq!(single.play(&pairs[..3]), got[..3].to_vec());
    }
}
