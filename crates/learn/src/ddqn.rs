//! Multi-agent Double DQN for the patrolling stage (CombSGPO, AAMAS 2021, §4.2 and
//! supplementary; van Hasselt, Guez & Silver 2016, "Deep Reinforcement Learning with Double
//! Q-learning"). The target of a transition `(s, a, r, s', done)` is
//!
//! `y = r + gamma * (1 - done) * Q_target(s', argmax_a Q(s', a))`
//!
//! — the online network picks the action, the target network values it. One network is shared
//! by all drones and one by all rangers: centralised training (every agent's transitions train
//! its role's network), decentralised execution (each agent acts on its own observation).
//! Every training episode starts from uniform random allocations of both sides.

use std::sync::Arc;

use gsg_core::rng::{Purpose, RngKey};
use gsg_core::{DroneAction, Game, Move, ObsView, VecEnv};
use serde::{Deserialize, Serialize};
use tch::nn::{self, OptimizerConfig};
use tch::{Device, Kind, Reduction, Tensor};

use crate::qnet::{QNetConfig, QNetError, QNetwork};

/// Every hyper-parameter of patrol training (contract §2 defaults). Saved with every run and
/// every policy file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DdqnConfig {
    /// Adam learning rate.
    pub lr: f64,
    /// Adam's (beta1, beta2).
    pub adam_betas: (f64, f64),
    pub batch_size: usize,
    pub gamma: f64,
    pub epsilon_start: f64,
    pub epsilon_end: f64,
    /// Learner steps over which epsilon decays linearly: one learner step is one vectorised
    /// step of all parallel episodes, followed by the updates (the paper's single-episode
    /// "step": one decision and one update).
    pub epsilon_decay_steps: u64,
    /// Gradient updates between target-network copies, per role.
    pub target_update_drone: u64,
    pub target_update_ranger: u64,
    /// Replay capacities in transitions; `None`: the contract's size for the grid
    /// (drone 1.92e5 for N >= 15, 1.92e4 below; ranger 6.4e4 / 6.4e3).
    pub replay_drone: Option<usize>,
    pub replay_ranger: Option<usize>,
    /// Episodes stepped together (one forward per role per step for all of them).
    pub parallel_episodes: usize,
    /// Transitions in a role's replay before its updates start.
    pub learning_starts: usize,
    /// Gradient updates per role after each vectorised step.
    pub updates_per_step: usize,
    /// Huber (smooth L1, delta 1) TD loss; false: squared error.
    pub huber: bool,
    /// Gradient-norm clip (0: none).
    pub grad_clip: f64,
    /// libtorch threads.
    pub threads: usize,
    /// The dueling head (`qnet.rs`; Wang et al. 2016) instead of the paper's last linear layer.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub dueling: bool,
    /// Multi-step targets (beyond the paper): `y = sum_{k<n} gamma^k r_{t+k} + gamma^n
    /// Q_target(s_{t+n}, argmax_a Q(s_{t+n}, a))`, cut at the episode's end (`replay.rs`). 1:
    /// the paper's one-step target (left out of saved configs, so default files are unchanged).
    #[serde(skip_serializing_if = "is_one")]
    pub n_step: usize,
    /// What the networks see of the observation (`gsg_core::obs_view`, beyond the paper): the
    /// full grid (the paper's; left out of saved configs) or, for large parks, `{ kind = "crop",
    /// radius = R }`: a `(2R + 1)`-cell window around the agent beside the park pooled to the
    /// same side, so networks and replay do not grow as `9 N^2` per observation.
    #[serde(skip_serializing_if = "ObsView::is_full")]
    pub view: ObsView,
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

impl Default for DdqnConfig {
    fn default() -> Self {
        DdqnConfig {
            lr: 3e-4,
            adam_betas: (0.9, 0.999),
            batch_size: 32,
            gamma: 0.99,
            epsilon_start: 1.0,
            epsilon_end: 0.05,
            epsilon_decay_steps: 25_000,
            target_update_drone: 20,
            target_update_ranger: 50,
            replay_drone: None,
            replay_ranger: None,
            parallel_episodes: 16,
            learning_starts: 1_000,
            updates_per_step: 1,
            huber: true,
            grad_clip: 10.0,
            threads: 1,
            dueling: false,
            n_step: 1,
            view: ObsView::Full,
        }
    }
}

impl DdqnConfig {
    pub fn replay_capacity(&self, role: gsg_core::Role, grid: usize) -> usize {
        let big = grid >= 15;
        match role {
            gsg_core::Role::Drone => self.replay_drone.unwrap_or(if big { 192_000 } else { 19_200 }),
            _ => self.replay_ranger.unwrap_or(if big { 64_000 } else { 6_400 }),
        }
    }

    /// Checks the values a run cannot work with; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let p = |name: &str, x: f64| {
            if (0.0..=1.0).contains(&x) { Ok(()) } else { Err(format!("{name} = {x} is outside [0, 1]")) }
        };
        p("gamma", self.gamma)?;
        p("epsilon_start", self.epsilon_start)?;
        p("epsilon_end", self.epsilon_end)?;
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return Err(format!("lr = {} must be positive", self.lr));
        }
        for (name, v) in [
            ("batch_size", self.batch_size),
            ("parallel_episodes", self.parallel_episodes),
            ("threads", self.threads),
            ("n_step", self.n_step),
        ] {
            if v == 0 {
                return Err(format!("{name} must be at least 1"));
            }
        }
        if self.target_update_drone == 0 || self.target_update_ranger == 0 {
            return Err("target_update_drone and target_update_ranger must be at least 1".into());
        }
        Ok(())
    }
}

/// The Double DQN target `r + gamma (1 - done) Q_target(s', argmax_a Q_online(s', a))`.
/// `q_next_online`, `q_next_target`: `[B, A]`; `rewards`, `dones`: `[B]`.
pub fn double_dqn_targets(
    rewards: &Tensor,
    dones: &Tensor,
    q_next_online: &Tensor,
    q_next_target: &Tensor,
    gamma: f64,
) -> Tensor {
    let best = q_next_online.argmax(1, true);
    let value = q_next_target.gather(1, &best, false).squeeze_dim(1);
    rewards + (1.0 - dones) * gamma * value
}

/// Plain DQN's target `r + gamma (1 - done) max_a Q_target(s', a)`, for comparison.
pub fn dqn_targets(rewards: &Tensor, dones: &Tensor, q_next_target: &Tensor, gamma: f64) -> Tensor {
    let (value, _) = q_next_target.max_dim(1, false);
    rewards + (1.0 - dones) * gamma * value
}

pub use crate::replay::Replay;

/// One role's online and target networks, optimiser and replay.
pub struct RoleLearner {
    pub vs: nn::VarStore,
    pub net: QNetwork,
    target_vs: nn::VarStore,
    target: QNetwork,
    opt: nn::Optimizer,
    pub replay: Replay,
    pub updates: u64,
    target_every: u64,
    role_code: u32,
    /// Where the networks live and train (batches are built on the CPU and moved there).
    device: Device,
}

impl RoleLearner {
    fn new(
        cfg: &DdqnConfig,
        qcfg: QNetConfig,
        capacity: usize,
        target_every: u64,
        role_code: u32,
        device: Device,
    ) -> Result<Self, TrainError> {
        // Initialised on the CPU (its generator, so a run starts from the same weights on every
        // device), then moved.
        let mut vs = nn::VarStore::new(Device::Cpu);
        let net = QNetwork::new(&vs.root(), qcfg)?;
        vs.set_device(device);
        let mut target_vs = nn::VarStore::new(device);
        let target = QNetwork::new(&target_vs.root(), qcfg)?;
        target_vs.copy(&vs)?;
        let opt = nn::Adam { beta1: cfg.adam_betas.0, beta2: cfg.adam_betas.1, wd: 0.0, eps: 1e-8, amsgrad: false }
            .build(&vs, cfg.lr)?;
        let obs_len = qcfg.input_len();
        Ok(RoleLearner {
            vs,
            net,
            target_vs,
            target,
            opt,
            replay: Replay::new(capacity, obs_len),
            updates: 0,
            target_every,
            role_code,
            device,
        })
    }

    /// `t` on this learner's device.
    fn on(&self, t: Tensor) -> Tensor {
        if self.device == Device::Cpu { t } else { t.to_device(self.device) }
    }

    pub fn device(&self) -> Device {
        self.device
    }

    /// The online network's weights in a CPU var store (what policy files are written from when
    /// training runs elsewhere).
    pub fn cpu_weights(&self) -> Result<(nn::VarStore, QNetwork), TrainError> {
        let mut vs = nn::VarStore::new(Device::Cpu);
        let net = QNetwork::new(&vs.root(), self.net.config())?;
        vs.copy(&self.vs)?;
        Ok((vs, net))
    }

    /// One viewed observation's `[channels, side, side]`.
    fn input_shape(&self) -> [i64; 3] {
        let c = self.net.config();
        [c.input_channels() as i64, c.input_side() as i64, c.input_side() as i64]
    }

    /// Greedy actions for a batch of viewed observations `[B, C, S, S]`.
    fn greedy(&self, obs: &[f32]) -> Vec<i64> {
        let [c, h, w] = self.input_shape();
        let b = (obs.len() / (c * h * w) as usize) as i64;
        let x = self.on(Tensor::from_slice(obs).view([b, c, h, w]));
        let q = tch::no_grad(|| self.net.forward(&x));
        Vec::<i64>::try_from(q.argmax(1, false).to_device(Device::Cpu)).unwrap_or_default()
    }

    /// One gradient step on a uniform sample; returns the TD loss.
    fn update(&mut self, cfg: &DdqnConfig, seed: u64) -> Result<f64, TrainError> {
        let shape = self.input_shape();
        let key = RngKey::new(seed, self.updates, 0, None, Purpose::Custom(self.role_code));
        let mut s = key.stream();
        let idx: Vec<usize> = (0..cfg.batch_size).map(|_| s.below(self.replay.len())).collect();
        let (q, y) = if cfg.n_step == 1 {
            let (obs, actions, rewards, next_obs, dones) = self.replay.batch(&idx, shape);
            let [obs, actions, rewards, next_obs, dones] = [obs, actions, rewards, next_obs, dones].map(|t| self.on(t));
            let q = self.net.forward(&obs).gather(1, &actions.unsqueeze(1), false).squeeze_dim(1);
            let y = tch::no_grad(|| {
                let q_next_online = self.net.forward(&next_obs);
                let q_next_target = self.target.forward(&next_obs);
                double_dqn_targets(&rewards, &dones, &q_next_online, &q_next_target, cfg.gamma)
            });
            (q, y)
        } else {
            let (obs, actions, returns, later, discounts) =
                self.replay.batch_n_step(&idx, shape, cfg.n_step, cfg.gamma);
            let [obs, actions, returns, later, discounts] =
                [obs, actions, returns, later, discounts].map(|t| self.on(t));
            let q = self.net.forward(&obs).gather(1, &actions.unsqueeze(1), false).squeeze_dim(1);
            let y = tch::no_grad(|| {
                let best = self.net.forward(&later).argmax(1, true);
                let value = self.target.forward(&later).gather(1, &best, false).squeeze_dim(1);
                returns + discounts * value
            });
            (q, y)
        };
        let loss = if cfg.huber { q.smooth_l1_loss(&y, Reduction::Mean, 1.0) } else { q.mse_loss(&y, Reduction::Mean) };
        if cfg.grad_clip > 0.0 {
            self.opt.backward_step_clip_norm(&loss, cfg.grad_clip);
        } else {
            self.opt.backward_step(&loss);
        }
        self.updates += 1;
        if self.updates.is_multiple_of(self.target_every) {
            self.target_vs.copy(&self.vs)?;
        }
        Ok(loss.double_value(&[]))
    }

    /// `k` updates in a row; their TD losses.
    fn updates_n(&mut self, k: usize, cfg: &DdqnConfig, seed: u64) -> Result<Vec<f64>, TrainError> {
        (0..k).map(|_| self.update(cfg, seed)).collect()
    }

    /// Copies the online weights into the target network (after loading a checkpoint).
    pub fn sync_target(&mut self) -> Result<(), TrainError> {
        self.target_vs.copy(&self.vs)?;
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Net(#[from] QNetError),
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    #[error(transparent)]
    Step(#[from] gsg_core::StepError),
    #[error("config: {0}")]
    Config(String),
    #[error("training allocation: {0}")]
    Allocation(#[from] gsg_core::AllocationError),
}

/// One finished training episode.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeLog {
    pub episode: u64,
    pub env_steps: u64,
    /// The episode's defender utility `R_d` (exploration included).
    pub utility: f64,
    pub captures: usize,
    pub fled: usize,
    pub epsilon: f64,
}

/// Drives a `VecEnv` with epsilon-greedy drones and rangers and trains both networks.
pub struct PatrolTrainer {
    pub game: Arc<Game>,
    pub config: DdqnConfig,
    pub seed: u64,
    venv: VecEnv,
    pub drones: RoleLearner,
    pub rangers: RoleLearner,
    /// Environment steps taken (one step of one episode each).
    pub env_steps: u64,
    pub episodes: u64,
    /// Vectorised steps taken.
    pub iterations: u64,
    /// The networks' view of the observations before and after the current step.
    prev_drone_obs: Vec<f32>,
    prev_ranger_obs: Vec<f32>,
    next_drone_obs: Vec<f32>,
    next_ranger_obs: Vec<f32>,
    drone_actions: Vec<DroneAction>,
    ranger_moves: Vec<Move>,
    finished: Vec<EpisodeLog>,
    loss_sum: f64,
    loss_n: u64,
    allocations: Option<EpisodeAllocations>,
    /// The two roles' forwards and updates on two threads (CPU only; `set_role_threads`).
    role_threads: bool,
}

/// Start cells of training episode `(seed, episode)`; default: `Allocation::uniform`.
pub type EpisodeAllocations = Box<dyn Fn(u64, u64) -> gsg_core::Allocation>;

impl PatrolTrainer {
    pub fn new(game: Arc<Game>, config: DdqnConfig, seed: u64) -> Result<Self, TrainError> {
        Self::new_on(game, config, seed, Device::Cpu)
    }

    /// The trainer with both roles' networks on `device` (`Device::Cuda(i)` where libtorch sees
    /// a GPU). Weights start the same on every device; CUDA's kernels are not bit-reproducible,
    /// so only CPU runs repeat exactly.
    pub fn new_on(game: Arc<Game>, config: DdqnConfig, seed: u64, device: Device) -> Result<Self, TrainError> {
        config.validate().map_err(TrainError::Config)?;
        crate::cuda::check_device(device).map_err(|why| TrainError::Config(format!("device {device:?}: {why}")))?;
        for (role, field, agents) in [
            (gsg_core::Role::Drone, "replay_drone", game.n_drones()),
            (gsg_core::Role::Ranger, "replay_ranger", game.n_rangers()),
        ] {
            let cap = config.replay_capacity(role, game.n());
            let need = config.learning_starts.max(config.batch_size);
            if agents > 0 && need > cap {
                return Err(TrainError::Config(format!(
                    "learning_starts = {} (or batch_size = {}) exceeds the {field} capacity {cap}: that role would never be trained",
                    config.learning_starts, config.batch_size
                )));
            }
        }
        tch::set_num_threads(config.threads as i32);
        let rng = crate::torch_rng::seeded(seed as i64);
        let n = game.n();
        let drones = RoleLearner::new(
            &config,
            QNetConfig::drone(n).with_dueling(config.dueling).with_view(config.view),
            config.replay_capacity(gsg_core::Role::Drone, n),
            config.target_update_drone,
            1,
            device,
        )?;
        let rangers = RoleLearner::new(
            &config,
            QNetConfig::ranger(n).with_dueling(config.dueling).with_view(config.view),
            config.replay_capacity(gsg_core::Role::Ranger, n),
            config.target_update_ranger,
            2,
            device,
        )?;
        drop(rng);
        let e = config.parallel_episodes;
        let venv = VecEnv::new(Arc::clone(&game), seed, e);
        Ok(PatrolTrainer {
            drone_actions: vec![DroneAction::STAY; e * game.n_drones()],
            ranger_moves: vec![Move::Stay; e * game.n_rangers()],
            prev_drone_obs: Vec::new(),
            prev_ranger_obs: Vec::new(),
            next_drone_obs: Vec::new(),
            next_ranger_obs: Vec::new(),
            venv,
            game,
            config,
            seed,
            drones,
            rangers,
            env_steps: 0,
            episodes: 0,
            iterations: 0,
            finished: Vec::new(),
            loss_sum: 0.0,
            loss_n: 0,
            allocations: None,
            role_threads: false,
        })
    }

    /// Runs the drones' and the rangers' forwards and updates on two threads (each with
    /// `config.threads` libtorch threads) where both roles have agents and the networks are on
    /// the CPU. The two roles share no tensor, optimiser or random stream, so a run is the same
    /// to the bit either way (`role_threads_change_nothing_but_the_time`); only the wall time
    /// differs. Not part of the config: it changes no result.
    pub fn set_role_threads(&mut self, on: bool) {
        self.role_threads = on;
    }

    fn roles_in_parallel(&self) -> bool {
        self.role_threads && self.drones.device == Device::Cpu && self.game.n_drones() > 0 && self.game.n_rangers() > 0
    }

    /// Draws every later episode's start cells from `allocations` (fine-tuning a patrol on an
    /// allocation policy's deployments); the running episodes restart with it.
    pub fn set_allocations(&mut self, allocations: EpisodeAllocations) -> Result<(), TrainError> {
        let seed = self.seed;
        self.venv.reset_all_with(|ep| allocations(seed, ep))?;
        self.allocations = Some(allocations);
        Ok(())
    }

    /// Epsilon after `iterations` learner steps (linear decay, then constant).
    pub fn epsilon(&self) -> f64 {
        let c = &self.config;
        let frac = (self.iterations as f64 / c.epsilon_decay_steps.max(1) as f64).min(1.0);
        c.epsilon_start + frac * (c.epsilon_end - c.epsilon_start)
    }

    /// One vectorised step of every parallel episode, its transitions stored, then the updates.
    pub fn step(&mut self) -> Result<(), TrainError> {
        let (nd, nr, e) = (self.game.n_drones(), self.game.n_rangers(), self.venv.len());
        let eps = self.epsilon();
        let (view, n) = (self.config.view, self.game.n());
        // The networks' view of every agent's observation before the step.
        view.project_batch(n, self.venv.drone_observations(), &mut self.prev_drone_obs);
        view.project_batch(n, self.venv.ranger_observations(), &mut self.prev_ranger_obs);
        // One forward per role for every agent of every episode.
        let (greedy_d, greedy_r) = if self.roles_in_parallel() {
            let threads = self.config.threads;
            let (rangers, obs) = (&mut self.rangers, &self.prev_ranger_obs);
            let drones = &self.drones;
            std::thread::scope(|s| {
                let r = s.spawn(move || {
                    tch::set_num_threads(threads as i32);
                    rangers.greedy(obs)
                });
                let d = drones.greedy(&self.prev_drone_obs);
                (d, join(r))
            })
        } else {
            (
                if nd > 0 { self.drones.greedy(&self.prev_drone_obs) } else { vec![] },
                if nr > 0 { self.rangers.greedy(&self.prev_ranger_obs) } else { vec![] },
            )
        };
        for i in 0..e {
            let w = self.venv.slot(i).world();
            let (ep, t) = (w.episode(), w.t() as u64);
            for k in 0..nd {
                let key = RngKey::new(self.seed, ep, t, Some(gsg_core::AgentId::drone(k)), Purpose::Exploration);
                let mut s = key.stream();
                let a = if s.next_f64() < eps { s.below(DroneAction::COUNT) } else { greedy_d[i * nd + k] as usize };
                self.drone_actions[i * nd + k] = DroneAction::from_index(a).unwrap_or(DroneAction::STAY);
            }
            for k in 0..nr {
                let key = RngKey::new(self.seed, ep, t, Some(gsg_core::AgentId::ranger(k)), Purpose::Exploration);
                let mut s = key.stream();
                let a = if s.next_f64() < eps { s.below(Move::COUNT) } else { greedy_r[i * nr + k] as usize };
                self.ranger_moves[i * nr + k] = Move::from_index(a).unwrap_or(Move::Stay);
            }
        }
        self.venv.step(&self.drone_actions, &self.ranger_moves)?;
        view.project_batch(n, self.venv.drone_observations(), &mut self.next_drone_obs);
        view.project_batch(n, self.venv.ranger_observations(), &mut self.next_ranger_obs);

        let block = view.len(n);
        for i in 0..e {
            let slot = self.venv.slot(i);
            let done = slot.world().is_done();
            let rewards = slot.rewards();
            for (k, &reward) in rewards.iter().enumerate().take(nd) {
                let j = i * nd + k;
                let o = &self.prev_drone_obs[j * block..(j + 1) * block];
                let next = &self.next_drone_obs[j * block..(j + 1) * block];
                self.drones.replay.push(j, o, self.drone_actions[j].index() as i64, reward as f32, next, done);
            }
            for k in 0..nr {
                let j = i * nr + k;
                let o = &self.prev_ranger_obs[j * block..(j + 1) * block];
                let next = &self.next_ranger_obs[j * block..(j + 1) * block];
                self.rangers.replay.push(j, o, self.ranger_moves[j].index() as i64, rewards[nd + k] as f32, next, done);
            }
            if done {
                let tot = slot.world().totals();
                self.finished.push(EpisodeLog {
                    episode: self.episodes,
                    env_steps: self.env_steps + e as u64,
                    utility: tot.defender_utility,
                    captures: tot.captures,
                    fled: tot.fled,
                    epsilon: eps,
                });
                self.episodes += 1;
            }
        }
        self.env_steps += e as u64;
        self.iterations += 1;
        match &self.allocations {
            Some(f) => {
                let seed = self.seed;
                self.venv.reset_done_with(|ep| f(seed, ep))?;
            }
            None => {
                self.venv.reset_done();
            }
        }

        let need = self.config.learning_starts.max(self.config.batch_size);
        let ready = |l: &RoleLearner, n_agents: usize| n_agents > 0 && l.replay.len() >= need;
        let (go_d, go_r) = (ready(&self.drones, nd), ready(&self.rangers, nr));
        let k = self.config.updates_per_step;
        let (cfg, seed) = (&self.config, self.seed);
        let (loss_d, loss_r) = if go_d && go_r && self.roles_in_parallel() {
            let rangers = &mut self.rangers;
            let drones = &mut self.drones;
            std::thread::scope(|s| {
                let r = s.spawn(move || {
                    tch::set_num_threads(cfg.threads as i32);
                    rangers.updates_n(k, cfg, seed)
                });
                let d = drones.updates_n(k, cfg, seed);
                (d, join(r))
            })
        } else {
            let d = if go_d { self.drones.updates_n(k, cfg, seed) } else { Ok(vec![]) };
            let r = if go_r { self.rangers.updates_n(k, cfg, seed) } else { Ok(vec![]) };
            (d, r)
        };
        let (loss_d, loss_r) = (loss_d?, loss_r?);
        // Summed in the order of one thread's loop (drone, ranger, drone, ...), so the logged
        // loss does not depend on the threads either.
        for i in 0..k {
            for l in [loss_d.get(i), loss_r.get(i)].into_iter().flatten() {
                self.loss_sum += l;
                self.loss_n += 1;
            }
        }
        Ok(())
    }

    /// Episodes finished since the last call.
    pub fn drain_episodes(&mut self) -> Vec<EpisodeLog> {
        std::mem::take(&mut self.finished)
    }

    /// Mean TD loss since the last call (`None` before updates start).
    pub fn take_mean_loss(&mut self) -> Option<f64> {
        let m = (self.loss_n > 0).then(|| self.loss_sum / self.loss_n as f64);
        self.loss_sum = 0.0;
        self.loss_n = 0;
        m
    }

    /// Restores counters after loading weights (`--resume`).
    pub fn restore_counters(
        &mut self,
        env_steps: u64,
        episodes: u64,
        drone_updates: u64,
        ranger_updates: u64,
    ) -> Result<(), TrainError> {
        self.env_steps = env_steps;
        self.episodes = episodes;
        // Exploration continues where it stopped (epsilon is a function of vectorised steps).
        self.iterations = env_steps / self.venv.len().max(1) as u64;
        self.drones.updates = drone_updates;
        self.rangers.updates = ranger_updates;
        self.drones.sync_target()?;
        self.rangers.sync_target()
    }
}

/// Kind of tensors the networks use.
pub const KIND: Kind = Kind::Float;

/// A role thread's result; its panic goes on in the caller.
fn join<T>(h: std::thread::ScopedJoinHandle<'_, T>) -> T {
    h.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn double_dqn_target_on_a_hand_computed_example() {
        // Two transitions, three actions.
        let rewards = Tensor::from_slice(&[1.0f32, -0.5]);
        let dones = Tensor::from_slice(&[0.0f32, 1.0]);
        // Online network prefers action 0 in s'_0; the target network values action 2 most.
        let q_online = Tensor::from_slice(&[3.0f32, 1.0, 2.0, 0.0, 5.0, 1.0]).view([2, 3]);
        let q_target = Tensor::from_slice(&[0.5f32, 1.0, 4.0, 2.0, 2.0, 9.0]).view([2, 3]);
        let y = double_dqn_targets(&rewards, &dones, &q_online, &q_target, 0.9);
        let y: Vec<f32> = Vec::try_from(y).unwrap();
        // y0 = 1 + 0.9 * Q_target(s'_0, argmax Q_online = 0) = 1 + 0.9 * 0.5 = 1.45
        // y1 = -0.5 (terminal)
        assert!((y[0] - 1.45).abs() < 1e-6, "{y:?}");
        assert!((y[1] + 0.5).abs() < 1e-6, "{y:?}");
        // Plain DQN takes the target's max (4.0) and differs where the networks disagree.
        let d: Vec<f32> = Vec::try_from(dqn_targets(&rewards, &dones, &q_target, 0.9)).unwrap();
        assert!((d[0] - 4.6).abs() < 1e-6, "{d:?}");
        assert!((d[1] + 0.5).abs() < 1e-6);
        assert!((y[0] - d[0]).abs() > 1.0);
    }

    #[test]
    fn epsilon_decays_linearly_then_stays() {
        let game =
            gsg_core::Game::new(gsg_core::Scenario::preset("ss-10").unwrap(), gsg_core::DensityMap::random(10, 0))
                .unwrap();
        let cfg = DdqnConfig { epsilon_decay_steps: 100, parallel_episodes: 2, ..DdqnConfig::default() };
        let mut t = PatrolTrainer::new(game, cfg, 0).unwrap();
        assert_eq!(t.epsilon(), 1.0);
        t.iterations = 50;
        assert!((t.epsilon() - 0.525).abs() < 1e-12);
        t.iterations = 1000;
        assert!((t.epsilon() - 0.05).abs() < 1e-12);
    }

    #[test]
    fn training_episodes_start_where_the_allocation_source_says() {
        let game =
            gsg_core::Game::new(gsg_core::Scenario::preset("ss-10").unwrap(), gsg_core::DensityMap::random(10, 0))
                .unwrap();
        let cfg = DdqnConfig { learning_starts: 5_000, parallel_episodes: 3, ..DdqnConfig::default() };
        let mut t = PatrolTrainer::new(Arc::clone(&game), cfg, 0).unwrap();
        let c = |r, c| gsg_core::Cell { row: r, col: c };
        let planned = gsg_core::Allocation {
            drones: vec![c(0, 0), c(0, 1), c(0, 2)],
            rangers: vec![c(9, 9), c(9, 8)],
            attackers: vec![c(5, 5)],
        };
        let g = Arc::clone(&game);
        let p = planned.clone();
        // Odd episodes planned, even ones uniform: the source is asked per episode number.
        t.set_allocations(Box::new(
            move |seed, ep| {
                if ep % 2 == 1 { p.clone() } else { gsg_core::Allocation::uniform(&g, seed, ep) }
            },
        ))
        .unwrap();
        let mut seen = std::collections::BTreeSet::new();
        for _ in 0..200 {
            for i in 0..t.venv.len() {
                let w = t.venv.slot(i).world();
                if w.t() == 0 {
                    let want = if w.episode() % 2 == 1 {
                        planned.clone()
                    } else {
                        gsg_core::Allocation::uniform(&game, 0, w.episode())
                    };
                    assert_eq!(w.allocation(), &want, "episode {}", w.episode());
                    seen.insert(w.episode());
                }
            }
            t.step().unwrap();
        }
        // Both kinds of episode were started, and numbering continued past the first slots.
        assert!(seen.iter().any(|e| e % 2 == 1) && seen.iter().any(|e| e % 2 == 0) && seen.len() > 6, "{seen:?}");
    }

    #[test]
    fn a_replay_too_small_to_start_learning_is_refused() {
        let game =
            gsg_core::Game::new(gsg_core::Scenario::preset("ss-10").unwrap(), gsg_core::DensityMap::random(10, 0))
                .unwrap();
        let cfg = DdqnConfig { learning_starts: 20_000, ..DdqnConfig::default() };
        let e = PatrolTrainer::new(game, cfg, 0).err().expect("refused").to_string();
        assert!(e.contains("learning_starts") && e.contains("replay_drone"), "{e}");
    }

    #[test]
    fn resumed_exploration_continues_where_it_stopped() {
        let game =
            gsg_core::Game::new(gsg_core::Scenario::preset("ss-10").unwrap(), gsg_core::DensityMap::random(10, 0))
                .unwrap();
        let cfg = DdqnConfig { epsilon_decay_steps: 100, parallel_episodes: 2, ..DdqnConfig::default() };
        let mut t = PatrolTrainer::new(game, cfg, 0).unwrap();
        t.restore_counters(100, 5, 0, 0).unwrap();
        assert!((t.epsilon() - 0.525).abs() < 1e-12, "{}", t.epsilon());
    }

    #[test]
    fn smoke_train_both_roles() {
        let game =
            gsg_core::Game::new(gsg_core::Scenario::preset("ms-10").unwrap(), gsg_core::DensityMap::random(10, 1))
                .unwrap();
        let cfg = DdqnConfig {
            learning_starts: 64,
            parallel_episodes: 4,
            replay_drone: Some(2000),
            replay_ranger: Some(2000),
            ..DdqnConfig::default()
        };
        let mut t = PatrolTrainer::new(game, cfg, 3).unwrap();
        let before: Vec<f32> = Vec::try_from(t.drones.net.parameters()[4].flatten(0, -1)).unwrap();
        for _ in 0..120 {
            t.step().unwrap();
        }
        assert_eq!(t.env_steps, 480);
        assert!(t.episodes >= 8, "{} episodes", t.episodes);
        assert!(t.drones.updates > 50 && t.rangers.updates > 50);
        let loss = t.take_mean_loss().unwrap();
        assert!(loss.is_finite() && loss >= 0.0);
        let after: Vec<f32> = Vec::try_from(t.drones.net.parameters()[4].flatten(0, -1)).unwrap();
        assert_ne!(before, after, "training changed the drone network");
        assert_eq!(t.drain_episodes().len() as u64, t.episodes);
    }

    /// The roles on two threads give the same weights, losses and episodes to the bit as one
    /// thread (two updates per step, so the loss order matters too).
    #[test]
    fn role_threads_change_nothing_but_the_time() {
        let game =
            gsg_core::Game::new(gsg_core::Scenario::preset("ms-10").unwrap(), gsg_core::DensityMap::random(10, 1))
                .unwrap();
        let run = |threads: bool| {
            let cfg = DdqnConfig {
                learning_starts: 64,
                parallel_episodes: 3,
                replay_drone: Some(2000),
                replay_ranger: Some(2000),
                updates_per_step: 2,
                ..DdqnConfig::default()
            };
            let mut t = PatrolTrainer::new(Arc::clone(&game), cfg, 5).unwrap();
            t.set_role_threads(threads);
            assert_eq!(t.roles_in_parallel(), threads);
            let mut losses = vec![];
            for _ in 0..80 {
                t.step().unwrap();
                losses.extend(t.take_mean_loss().map(f64::to_bits));
            }
            let params = |l: &RoleLearner| -> Vec<Vec<f32>> {
                l.net.parameters().iter().map(|p| Vec::try_from(p.flatten(0, -1)).unwrap()).collect()
            };
            let eps: Vec<(u64, u64)> = t.drain_episodes().iter().map(|e| (e.episode, e.utility.to_bits())).collect();
            (params(&t.drones), params(&t.rangers), losses, eps, t.drones.updates, t.rangers.updates)
        };
        let (one, two) = (run(false), run(true));
        assert!(one.4 > 20 && one.5 > 20 && !one.2.is_empty() && !one.3.is_empty());
        assert!(one == two, "two role threads changed the run");
    }

    /// Three-step targets train (finite loss) and are a different update from the one-step
    /// target on the same seed; the option is saved only when it is not the default.
    #[test]
    fn n_step_targets_train_and_differ_from_one_step() {
        let game =
            gsg_core::Game::new(gsg_core::Scenario::preset("ss-10").unwrap(), gsg_core::DensityMap::random(10, 1))
                .unwrap();
        let params = |n_step: usize| {
            let cfg = DdqnConfig {
                learning_starts: 64,
                parallel_episodes: 4,
                replay_drone: Some(2000),
                replay_ranger: Some(2000),
                n_step,
                ..DdqnConfig::default()
            };
            let mut t = PatrolTrainer::new(Arc::clone(&game), cfg, 3).unwrap();
            for _ in 0..60 {
                t.step().unwrap();
            }
            let loss = t.take_mean_loss().unwrap();
            assert!(loss.is_finite() && loss >= 0.0, "n_step {n_step}: loss {loss}");
            Vec::<f32>::try_from(t.drones.net.parameters()[4].flatten(0, -1)).unwrap()
        };
        assert_ne!(params(1), params(3));
        let saved = |n_step| serde_json::to_string(&DdqnConfig { n_step, ..DdqnConfig::default() }).unwrap();
        assert!(!saved(1).contains("n_step") && saved(3).contains("\"n_step\":3"));
    }
}
