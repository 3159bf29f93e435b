//! The patrolling Q-network of CombSGPO: the network described in the supplementary material of
//! "Reinforcement Learning for Unified Allocation and Patrolling in Signaling Games with
//! Uncertainty" (AAMAS 2021). It maps one defender's observation, 9 channels on an N x N grid,
//! to one Q-value per patrol action (15 for a drone, 5 for a ranger): two 3x3 convolutions
//! without padding (9 -> 10 -> 20 channels), then fully connected layers 128 -> 64 -> actions,
//! with ReLU between all layers and none after the last.
//!
//! Option (`QNetConfig::dueling`, off by default: the paper's network): the dueling head of Wang
//! et al. 2016, eq. (9): after the 64-unit layer a value stream `V(s)` (64 -> 1) and an
//! advantage stream `A(s, a)` (64 -> actions), `Q(s, a) = V(s) + A(s, a) - mean_a' A(s, a')`.

use gsg_core::ObsView;
use serde::{Deserialize, Serialize};
use tch::Tensor;
use tch::nn::{self, Module};

/// Patrol actions of a drone.
pub const DRONE_ACTIONS: usize = 15;
/// Patrol actions of a ranger.
pub const RANGER_ACTIONS: usize = 5;
/// Smallest grid the two unpadded 3x3 convolutions accept (N - 4 >= 1).
pub const MIN_GRID: usize = 5;

const CONV1_OUT: i64 = 10;
const CONV2_OUT: i64 = 20;
const KERNEL: i64 = 3;
const FC1_OUT: i64 = 128;
const FC2_OUT: i64 = 64;

/// Shape of a Q-network: the grid side N and the number of actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct QNetConfig {
    /// Side N of the N x N observation grid.
    pub grid: usize,
    /// Number of Q-values out, one per action.
    pub n_actions: usize,
    /// The dueling head instead of the last linear layer (left out of files when off).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub dueling: bool,
    /// What the network sees of the observation (`gsg_core::obs_view`; left out of files when
    /// it is the paper's full grid).
    #[serde(default, skip_serializing_if = "ObsView::is_full")]
    pub view: ObsView,
}

impl QNetConfig {
    /// A drone's network on an N x N grid (15 actions).
    pub fn drone(grid: usize) -> Self {
        Self { grid, n_actions: DRONE_ACTIONS, dueling: false, view: ObsView::Full }
    }

    /// A ranger's network on an N x N grid (5 actions).
    pub fn ranger(grid: usize) -> Self {
        Self { grid, n_actions: RANGER_ACTIONS, dueling: false, view: ObsView::Full }
    }

    /// The same network with the dueling head on or off.
    pub fn with_dueling(self, dueling: bool) -> Self {
        Self { dueling, ..self }
    }

    /// The same network seeing `view` of the observation.
    pub fn with_view(self, view: ObsView) -> Self {
        Self { view, ..self }
    }

    /// Input channels: 9 for the full view.
    pub fn input_channels(&self) -> usize {
        self.view.channels()
    }

    /// Input side: N for the full view.
    pub fn input_side(&self) -> usize {
        self.view.side(self.grid)
    }

    /// Floats of one viewed observation.
    pub fn input_len(&self) -> usize {
        self.view.len(self.grid)
    }

    /// Checks the configuration without building anything.
    pub fn validate(&self) -> Result<(), QNetError> {
        if self.grid < MIN_GRID {
            return Err(QNetError::GridTooSmall { grid: self.grid, min: MIN_GRID });
        }
        if self.n_actions == 0 {
            return Err(QNetError::NoActions);
        }
        self.view.validate(self.grid).map_err(QNetError::View)?;
        // Both must fit the i64 sizes libtorch takes.
        let side = i64::try_from(self.input_side() - 4).map_err(|_| QNetError::TooLarge(*self))?;
        side.checked_mul(side).and_then(|s| s.checked_mul(CONV2_OUT)).ok_or(QNetError::TooLarge(*self))?;
        i64::try_from(self.n_actions).map_err(|_| QNetError::TooLarge(*self))?;
        Ok(())
    }

    /// Inputs of the first linear layer: 20 * (side - 4)^2. Assumes a valid configuration.
    fn flat_features(&self) -> i64 {
        let side = self.input_side() as i64 - 4;
        CONV2_OUT * side * side
    }
}

/// Why a Q-network could not be built or run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum QNetError {
    #[error("grid side {grid} is too small: the two unpadded 3x3 convolutions need at least {min}")]
    GridTooSmall { grid: usize, min: usize },
    #[error("a Q-network needs at least one action")]
    NoActions,
    #[error("configuration {0:?} is too large for libtorch's sizes")]
    TooLarge(QNetConfig),
    #[error("observation shape {got:?} does not match [B, {channels}, {grid}, {grid}]")]
    BadInput { got: Vec<i64>, channels: usize, grid: usize },
    #[error("observation view: {0}")]
    View(gsg_core::ObsViewError),
}

/// The patrolling Q-network; its variables live under the `nn::Path` it was built on.
#[derive(Debug)]
pub struct QNetwork {
    config: QNetConfig,
    conv1: nn::Conv2D,
    conv2: nn::Conv2D,
    fc1: nn::Linear,
    fc2: nn::Linear,
    head: Head,
}

/// The last layer: one linear layer (the paper), or the dueling value and advantage streams.
#[derive(Debug)]
enum Head {
    Plain(nn::Linear),
    Dueling { value: nn::Linear, advantage: nn::Linear },
}

impl QNetwork {
    /// Builds the network's variables under `path` (names `conv1`, `conv2`, `fc1`, `fc2`,
    /// `fc3` — dueling: `value` and `advantage` instead of `fc3` —, each with `weight` and
    /// `bias`), with tch's default (PyTorch-like) initialisation.
    pub fn new(path: &nn::Path, config: QNetConfig) -> Result<Self, QNetError> {
        config.validate()?;
        let _rng = crate::torch_rng::hold();
        let conv = nn::ConvConfig { stride: 1, padding: 0, ..Default::default() };
        let obs_channels = config.input_channels() as i64;
        Ok(Self {
            config,
            conv1: nn::conv2d(path / "conv1", obs_channels, CONV1_OUT, KERNEL, conv),
            conv2: nn::conv2d(path / "conv2", CONV1_OUT, CONV2_OUT, KERNEL, conv),
            fc1: nn::linear(path / "fc1", config.flat_features(), FC1_OUT, Default::default()),
            fc2: nn::linear(path / "fc2", FC1_OUT, FC2_OUT, Default::default()),
            head: if config.dueling {
                Head::Dueling {
                    value: nn::linear(path / "value", FC2_OUT, 1, Default::default()),
                    advantage: nn::linear(path / "advantage", FC2_OUT, config.n_actions as i64, Default::default()),
                }
            } else {
                Head::Plain(nn::linear(path / "fc3", FC2_OUT, config.n_actions as i64, Default::default()))
            },
        })
    }

    /// The configuration the network was built with.
    pub fn config(&self) -> QNetConfig {
        self.config
    }

    /// Q-values `[B, n_actions]` for float observations `[B, C, S, S]` (the view's channels and
    /// side; `[B, 9, N, N]` for the full view).
    ///
    /// Panics, as tch does, if the shape or kind is wrong; see [`QNetwork::try_forward`].
    pub fn forward(&self, obs: &Tensor) -> Tensor {
        let h = self.trunk(obs);
        match &self.head {
            Head::Plain(fc3) => h.apply(fc3),
            Head::Dueling { value, advantage } => {
                let a = h.apply(advantage);
                h.apply(value) + &a - a.mean_dim([1i64].as_slice(), true, tch::Kind::Float)
            }
        }
    }

    /// The 64 features before the head.
    fn trunk(&self, obs: &Tensor) -> Tensor {
        obs.apply(&self.conv1)
            .relu()
            .apply(&self.conv2)
            .relu()
            .flatten(1, -1)
            .apply(&self.fc1)
            .relu()
            .apply(&self.fc2)
            .relu()
    }

    /// [`QNetwork::forward`] after checking the observation's shape.
    pub fn try_forward(&self, obs: &Tensor) -> Result<Tensor, QNetError> {
        let got = obs.size();
        let (c, side) = (self.config.input_channels(), self.config.input_side());
        let n = side as i64;
        if got.len() != 4 || got[1] != c as i64 || got[2] != n || got[3] != n {
            return Err(QNetError::BadInput { got, channels: c, grid: side });
        }
        Ok(self.forward(obs))
    }

    /// The network's parameters (weights and biases, in layer order).
    pub fn parameters(&self) -> Vec<&Tensor> {
        let mut out = Vec::with_capacity(10);
        for (ws, bs) in [
            (&self.conv1.ws, self.conv1.bs.as_ref()),
            (&self.conv2.ws, self.conv2.bs.as_ref()),
            (&self.fc1.ws, self.fc1.bs.as_ref()),
            (&self.fc2.ws, self.fc2.bs.as_ref()),
        ] {
            out.push(ws);
            out.extend(bs);
        }
        let heads: Vec<&nn::Linear> = match &self.head {
            Head::Plain(fc3) => vec![fc3],
            Head::Dueling { value, advantage } => vec![value, advantage],
        };
        for l in heads {
            out.push(&l.ws);
            out.extend(l.bs.as_ref());
        }
        out
    }

    /// Number of scalar parameters of this network (not of the whole `VarStore`).
    pub fn parameter_count(&self) -> usize {
        self.parameters().iter().map(|t| t.numel()).sum()
    }
}

impl Module for QNetwork {
    fn forward(&self, xs: &Tensor) -> Tensor {
        QNetwork::forward(self, xs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::nn::OptimizerConfig;
    use tch::{Device, Kind, Reduction};

    fn build(config: QNetConfig) -> (nn::VarStore, QNetwork) {
        let vs = nn::VarStore::new(Device::Cpu);
        let net = QNetwork::new(&vs.root(), config).expect("valid config");
        (vs, net)
    }

    fn obs(batch: i64, grid: usize) -> Tensor {
        let n = grid as i64;
        let _rng = crate::torch_rng::hold();
        Tensor::randn([batch, gsg_core::CHANNELS as i64, n, n], (Kind::Float, Device::Cpu))
    }

    #[test]
    fn the_dueling_head_is_value_plus_centred_advantage() {
        let _rng = crate::torch_rng::seeded(3);
        let (vs, net) = build(QNetConfig::drone(10).with_dueling(true));
        let names: std::collections::BTreeSet<String> = vs.variables().into_keys().collect();
        assert!(names.contains("value.weight") && names.contains("advantage.bias") && !names.contains("fc3.weight"));
        let x = obs(6, 10);
        let q = net.forward(&x);
        assert_eq!(q.size(), vec![6, 15]);
        // The mean over actions of Q is V(s): the advantage is centred.
        let h = net.trunk(&x);
        let Head::Dueling { value, .. } = &net.head else { panic!("no dueling head") };
        let v = h.apply(value).squeeze_dim(1);
        let diff = (q.mean_dim([1i64].as_slice(), false, Kind::Float) - v).abs().max().double_value(&[]);
        assert!(diff < 1e-5, "{diff}");
        // One more layer's worth of parameters than the plain head: 65 for V.
        let (_p, plain) = build(QNetConfig::drone(10));
        assert_eq!(net.parameter_count(), plain.parameter_count() + 65);
        // Files of the plain network do not mention the option.
        assert!(!serde_json::to_string(&QNetConfig::drone(10)).unwrap().contains("dueling"));
    }

    #[test]
    fn forward_shapes_drone_and_ranger() {
        let _rng = crate::torch_rng::seeded(1);
        for grid in [15, 10] {
            for (config, actions) in [(QNetConfig::drone(grid), 15), (QNetConfig::ranger(grid), 5)] {
                let (_vs, net) = build(config);
                let q = net.forward(&obs(4, grid));
                assert_eq!(q.size(), vec![4, actions], "{config:?}");
                assert_eq!(q.kind(), Kind::Float);
                assert!(bool::try_from(q.isfinite().all()).unwrap(), "{config:?}");
            }
        }
    }

    #[test]
    fn smallest_grid_works() {
        let (_vs, net) = build(QNetConfig::ranger(MIN_GRID));
        assert_eq!(net.forward(&obs(2, MIN_GRID)).size(), vec![2, 5]);
    }

    #[test]
    fn parameter_count_matches_hand_count() {
        let (vs, net) = build(QNetConfig::drone(15));
        let conv1 = 9 * 10 * 9 + 10;
        let conv2 = 10 * 20 * 9 + 20;
        let fc1 = 20 * 11 * 11 * 128 + 128;
        let fc2 = 128 * 64 + 64;
        let fc3 = 64 * 15 + 15;
        let expected = conv1 + conv2 + fc1 + fc2 + fc3;
        assert_eq!(expected, 321_759);
        assert_eq!(net.parameter_count(), expected);
        // Alone on its VarStore, the network owns every variable there.
        let in_store: usize = vs.trainable_variables().iter().map(Tensor::numel).sum();
        assert_eq!(in_store, expected);
        assert_eq!(vs.variables().len(), 10);
    }

    #[test]
    fn adam_reduces_mse_and_reaches_every_parameter() {
        let _rng = crate::torch_rng::seeded(7);
        let config = QNetConfig::drone(10);
        let (vs, net) = build(config);
        let x = obs(8, config.grid);
        let target = Tensor::randn([8, config.n_actions as i64], (Kind::Float, Device::Cpu));
        let mut opt = nn::Adam::default().build(&vs, 1e-2).unwrap();

        let loss_of = |net: &QNetwork| net.forward(&x).mse_loss(&target, Reduction::Mean);
        let first = loss_of(&net);
        let initial = first.double_value(&[]);
        opt.zero_grad();
        first.backward();
        for (i, p) in net.parameters().into_iter().enumerate() {
            let g = p.grad();
            assert!(g.defined(), "parameter {i} has no gradient");
            let norm = g.abs().sum(Kind::Double).double_value(&[]);
            assert!(norm > 0.0 && norm.is_finite(), "parameter {i}: |grad| = {norm}");
        }
        opt.step();

        for _ in 1..50 {
            opt.backward_step(&loss_of(&net));
        }
        let last = tch::no_grad(|| loss_of(&net)).double_value(&[]);
        eprintln!("MSE {initial:.4} -> {last:.4} after 50 Adam steps");
        assert!(last.is_finite());
        assert!(last * 2.0 <= initial, "loss went {initial} -> {last}, wanted at least halved");
    }

    #[test]
    fn bad_configs_are_typed_errors() {
        let vs = nn::VarStore::new(Device::Cpu);
        let err = QNetwork::new(&vs.root(), QNetConfig::drone(4)).unwrap_err();
        assert_eq!(err, QNetError::GridTooSmall { grid: 4, min: 5 });
        assert!(err.to_string().contains("at least 5"));
        let err = QNetwork::new(&vs.root(), QNetConfig { n_actions: 0, ..QNetConfig::drone(15) }).unwrap_err();
        assert_eq!(err, QNetError::NoActions);
        let err = QNetwork::new(&vs.root(), QNetConfig::ranger(0)).unwrap_err();
        assert!(matches!(err, QNetError::GridTooSmall { grid: 0, .. }));
        // A failed build leaves nothing in the store.
        assert!(vs.variables().is_empty());
    }

    #[test]
    fn try_forward_rejects_wrong_shapes() {
        let (_vs, net) = build(QNetConfig::ranger(10));
        assert_eq!(net.try_forward(&obs(3, 10)).unwrap().size(), vec![3, 5]);
        for bad in [
            obs(3, 11),
            Tensor::zeros([3, 8, 10, 10], (Kind::Float, Device::Cpu)),
            Tensor::zeros([9, 10, 10], (Kind::Float, Device::Cpu)),
        ] {
            assert!(matches!(net.try_forward(&bad), Err(QNetError::BadInput { .. })));
        }
    }

    #[test]
    fn config_round_trips_through_json() {
        let config = QNetConfig::drone(15);
        let json = serde_json::to_string(&config).unwrap();
        assert_eq!(json, r#"{"grid":15,"n_actions":15}"#);
        assert_eq!(serde_json::from_str::<QNetConfig>(&json).unwrap(), config);
    }

    #[test]
    fn a_crop_view_shrinks_the_input_and_is_named_in_files() {
        let _rng = crate::torch_rng::seeded(2);
        let config = QNetConfig::drone(50).with_view(ObsView::Crop { radius: 5 });
        let (_vs, net) = build(config);
        assert_eq!((config.input_channels(), config.input_side(), config.input_len()), (19, 11, 19 * 121));
        let x = Tensor::randn([2, 19, 11, 11], (Kind::Float, Device::Cpu));
        assert_eq!(net.try_forward(&x).unwrap().size(), vec![2, 15]);
        assert!(matches!(net.try_forward(&obs(2, 50)), Err(QNetError::BadInput { channels: 19, grid: 11, .. })));
        // The 50x50 paper network's first linear layer alone has 20 * 46^2 * 128 weights.
        let (_p, full) = build(QNetConfig::drone(50));
        assert!(
            net.parameter_count() * 20 < full.parameter_count(),
            "{} vs {}",
            net.parameter_count(),
            full.parameter_count()
        );
        let json = serde_json::to_string(&config).unwrap();
        assert_eq!(json, r#"{"grid":50,"n_actions":15,"view":{"kind":"crop","radius":5}}"#);
        assert_eq!(serde_json::from_str::<QNetConfig>(&json).unwrap(), config);
        let vs = nn::VarStore::new(Device::Cpu);
        let err = QNetwork::new(&vs.root(), QNetConfig::drone(9).with_view(ObsView::Crop { radius: 5 })).unwrap_err();
        assert!(err.to_string().contains("larger than the 9x9 park"), "{err}");
    }

    #[test]
    fn variables_are_named_under_the_path() {
        let vs = nn::VarStore::new(Device::Cpu);
        let _net = QNetwork::new(&(vs.root() / "online"), QNetConfig::ranger(7)).unwrap();
        let mut names: Vec<String> = vs.variables().into_keys().collect();
        names.sort();
        assert_eq!(names[0], "online.conv1.bias");
        assert_eq!(names.len(), 10);
        assert!(names.iter().all(|n| n.starts_with("online.")));
    }
}
