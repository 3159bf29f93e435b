//! gsg-core: the pure game core of gsg — a two-stage green security game (CombSGPO, AAMAS 2021)
//! in which drones and rangers protect a park's animals from attackers.
//!
//! No I/O, no ROS, no tensors, no wall clock, no global RNG: training, evaluation and the DDS
//! runtime all drive this crate, so they cannot drift apart. `docs/contract.md` §1 is the
//! contract it implements; `docs/game.md` lists the choices made where the contract is silent.

pub mod agent;
pub mod attacker;
pub mod behaviour;
pub mod density;
pub mod deploy;
pub mod env;
pub mod game;
pub mod geometry;
pub mod grid;
pub mod obs;
pub mod obs_view;
pub mod policy;
pub mod policy_space;
pub mod rng;
pub mod rollout;
pub mod scenario;
pub mod trace;
pub mod world;

pub use agent::{AgentId, Comm, DroneAction, Role};
pub use density::{DensityError, DensityMap, Terrain};
pub use deploy::{DeploymentPolicy, Deployments, MixedDeployment, Side, SideCells, SideSource, side_cells};
pub use env::{Env, Slot, StepResult, VecEnv};
pub use game::{Allocation, AllocationError, Game, GameError};
pub use grid::{Cell, Grid, Move};
pub use obs::{CHANNELS, ObservationWriter, TeamView, write_observation};
pub use obs_view::{ObsView, ObsViewError};
pub use policy::{PatrolPolicy, PolicyContext, RandomPatrol, StayPatrol, SweepPatrol};
pub use scenario::{DensityKind, Scenario, ScenarioError};
pub use world::{AttackerStatus, EpisodeTotals, JointAction, StepError, StepOutcome, World};
