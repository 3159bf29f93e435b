//! Patrol policy files: a folder with one safetensors file per role (`drone.safetensors`,
//! `ranger.safetensors`) and `manifest.json` (scenario, network shapes, training config,
//! training figures, evaluation figures, code version, and each weight file's size and
//! FNV-1a-64 hash). Loading checks all of it, so a truncated file, a file of the other role or
//! a policy for another grid is a clear error naming the file — never a panic.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use gsg_core::{DroneAction, Move, PatrolPolicy, PolicyContext, Role, Scenario};
use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Device, Tensor};

use crate::ddqn::DdqnConfig;
use crate::qnet::{QNetConfig, QNetwork};

pub const MANIFEST: &str = "manifest.json";
pub const FORMAT: &str = "gsg-patrol-policy";
pub const FORMAT_VERSION: u32 = 1;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NetworkFile {
    pub role: Role,
    pub file: String,
    pub bytes: u64,
    /// FNV-1a-64 of the file, hex.
    pub fnv1a64: String,
    pub qnet: QNetConfig,
    pub parameters: usize,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainingInfo {
    pub seed: u64,
    pub env_steps: u64,
    pub episodes: u64,
    pub drone_updates: u64,
    pub ranger_updates: u64,
    pub wall_time_s: f64,
    pub threads: usize,
    /// Mean defender utility of the last 200 training episodes (exploration included).
    pub final_train_utility: Option<f64>,
    /// Set when the run fine-tuned another policy on an allocation policy's deployments.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fine_tuned: Option<FineTune>,
}

/// How a patrol policy was fine-tuned (`gsg train patrol --init --alloc-policy`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FineTune {
    /// The policy folder whose weights it started from.
    pub init: String,
    /// The allocation policy whose deployments its episodes started from.
    pub alloc_policy: Option<String>,
    /// Share of episodes whose attacker cells were uniform instead of the policy's.
    pub uniform_attacker: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicyManifest {
    pub format: String,
    pub format_version: u32,
    pub scenario: Scenario,
    pub networks: Vec<NetworkFile>,
    pub config: DdqnConfig,
    pub training: TrainingInfo,
    /// Filled by `gsg eval patrol --write-manifest`: the figures `eval` reproduces.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evaluation: Option<serde_json::Value>,
    pub code_version: String,
}

#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    #[error("{}: {message}", path.display())]
    File { path: PathBuf, message: String },
    #[error("{}: {message}", path.display())]
    Mismatch { path: PathBuf, message: String },
    #[error("{}: libtorch: {cause}", path.display())]
    Torch { path: PathBuf, cause: tch::TchError },
}

pub fn file_err(path: &Path, message: impl Into<String>) -> PolicyError {
    PolicyError::File { path: path.to_path_buf(), message: message.into() }
}

pub use gsg_scenario::weights::{Digest, fnv1a64, sha256_hex};

/// A role's network with its variables.
pub struct RoleNet {
    pub vs: nn::VarStore,
    pub net: QNetwork,
}

impl RoleNet {
    pub fn new(qnet: QNetConfig) -> Result<RoleNet, crate::qnet::QNetError> {
        let vs = nn::VarStore::new(Device::Cpu);
        let net = QNetwork::new(&vs.root(), qnet)?;
        Ok(RoleNet { vs, net })
    }

    /// Greedy actions for full `[B, 9, N, N]` observations (projected to the network's view).
    pub fn greedy(&self, obs: &[f32]) -> Vec<usize> {
        let cfg = self.net.config();
        let n = cfg.grid as i64;
        let per = (gsg_core::CHANNELS as i64) * n * n;
        let b = obs.len() as i64 / per;
        if b == 0 {
            return vec![];
        }
        let viewed;
        let input: &[f32] = if cfg.view.is_full() {
            obs
        } else {
            let mut v = Vec::new();
            cfg.view.project_batch(cfg.grid, &obs[..(b * per) as usize], &mut v);
            viewed = v;
            &viewed
        };
        let (c, side) = (cfg.input_channels() as i64, cfg.input_side() as i64);
        let q = tch::no_grad(|| self.net.forward(&Tensor::from_slice(input).view([b, c, side, side])));
        Vec::<i64>::try_from(q.argmax(1, false)).unwrap_or_default().into_iter().map(|a| a as usize).collect()
    }
}

/// Saves one role's variables as safetensors and describes the file.
pub fn save_role(dir: &Path, role: Role, vs: &nn::VarStore, net: &QNetwork) -> Result<NetworkFile, PolicyError> {
    let file = format!("{}.safetensors", role.name());
    let (bytes, fnv1a64) = save_checked(&dir.join(&file), vs)?;
    Ok(NetworkFile { role, file, bytes, fnv1a64, qnet: net.config(), parameters: net.parameter_count() })
}

pub fn write_manifest(dir: &Path, m: &PolicyManifest) -> Result<(), PolicyError> {
    let path = dir.join(MANIFEST);
    let text = serde_json::to_string_pretty(m).map_err(|e| file_err(&path, e.to_string()))?;
    // Write then rename, so a crash never leaves half a manifest.
    let tmp = dir.join(format!("{MANIFEST}.tmp"));
    std::fs::write(&tmp, text + "\n").map_err(|e| file_err(&tmp, e.to_string()))?;
    std::fs::rename(&tmp, &path).map_err(|e| file_err(&path, e.to_string()))
}

pub fn read_manifest(dir: &Path) -> Result<PolicyManifest, PolicyError> {
    let path = dir.join(MANIFEST);
    let text =
        std::fs::read_to_string(&path).map_err(|e| file_err(&path, format!("cannot read the policy manifest: {e}")))?;
    let m: PolicyManifest =
        serde_json::from_str(&text).map_err(|e| file_err(&path, format!("not a valid policy manifest: {e}")))?;
    if m.format != FORMAT || m.format_version != FORMAT_VERSION {
        return Err(file_err(
            &path,
            format!(
                "format {:?} version {} (expected {FORMAT:?} version {FORMAT_VERSION})",
                m.format, m.format_version
            ),
        ));
    }
    Ok(m)
}

/// Loads one role's weights into `target`, after checking size, hash, names, shapes and dtype.
fn load_role(dir: &Path, nf: &NetworkFile, role: Role, target: &mut RoleNet) -> Result<(), PolicyError> {
    let path = dir.join(&nf.file);
    if nf.role != role {
        return Err(PolicyError::Mismatch {
            path,
            message: format!(
                "the manifest lists this file as the {} network, expected the {} network",
                nf.role.name(),
                role.name()
            ),
        });
    }
    load_checked(&path, nf.bytes, &nf.fnv1a64, &target.vs, &format!("a {} network", role.name()))
}

/// Writes a var store as safetensors and returns `(bytes, fnv1a64 hex)`.
pub fn save_checked(path: &Path, vs: &nn::VarStore) -> Result<(u64, String), PolicyError> {
    vs.save(path).map_err(|cause| PolicyError::Torch { path: path.to_path_buf(), cause })?;
    let bytes = std::fs::read(path).map_err(|e| file_err(path, e.to_string()))?;
    Ok((bytes.len() as u64, format!("{:016x}", fnv1a64(&bytes))))
}

/// Writes a var store as safetensors and returns `(bytes, sha256 hex)`.
pub fn save_sha256(path: &Path, vs: &nn::VarStore) -> Result<(u64, String), PolicyError> {
    vs.save(path).map_err(|cause| PolicyError::Torch { path: path.to_path_buf(), cause })?;
    let bytes = std::fs::read(path).map_err(|e| file_err(path, e.to_string()))?;
    Ok((bytes.len() as u64, sha256_hex(&bytes)))
}

/// Loads a safetensors file into `vs` after checking its size and hash against the manifest's,
/// and every tensor's name, shape, dtype and values. `what` names the model in errors.
pub fn load_checked(
    path: &Path,
    bytes_expected: u64,
    hash_expected: &str,
    vs: &nn::VarStore,
    what: &str,
) -> Result<(), PolicyError> {
    load_with_digest(path, bytes_expected, Digest::Fnv1a64(hash_expected), vs, what)
}

/// [`load_checked`] with either checksum.
pub fn load_with_digest(
    path: &Path,
    bytes_expected: u64,
    digest: Digest<'_>,
    vs: &nn::VarStore,
    what: &str,
) -> Result<(), PolicyError> {
    let path = path.to_path_buf();
    let tensors = gsg_scenario::weights::read_checked(&path, bytes_expected, digest).map_err(|e| match e {
        gsg_scenario::weights::WeightsError::File { path, message } => PolicyError::File { path, message },
        gsg_scenario::weights::WeightsError::Mismatch { path, message } => PolicyError::Mismatch { path, message },
    })?;
    let vars = vs.variables();
    let names: BTreeSet<&str> = tensors.keys().map(String::as_str).collect();
    let want: BTreeSet<&str> = vars.keys().map(String::as_str).collect();
    if names != want {
        return Err(PolicyError::Mismatch { path, message: format!("tensors {names:?}, {what} has {want:?}") });
    }
    for (name, var) in vars {
        let t = &tensors[&name];
        let shape: Vec<i64> = t.shape.iter().map(|&d| d as i64).collect();
        if shape != var.size() {
            return Err(PolicyError::Mismatch {
                path,
                message: format!(
                    "tensor {name} has shape {shape:?}, {what} for this scenario needs {:?} (another grid or role?)",
                    var.size()
                ),
            });
        }
        let data = &t.values;
        let src = Tensor::from_slice(data).view(shape.as_slice());
        let mut var = var;
        tch::no_grad(|| var.f_copy_(&src)).map_err(|cause| PolicyError::Torch { path: path.clone(), cause })?;
    }
    Ok(())
}

/// A trained patrol policy: greedy drones and rangers.
pub struct LearnedPatrol {
    pub dir: PathBuf,
    pub manifest: PolicyManifest,
    pub drone: RoleNet,
    pub ranger: RoleNet,
    /// Decide agent by agent (batch 1), as the distributed agents do; otherwise one batched
    /// forward per role.
    pub per_agent: bool,
    name: String,
}

impl LearnedPatrol {
    /// Loads a policy folder for playing `scenario`: the grid must match (the network's shape
    /// depends on it). Differences that still let the policy run (beta, kappa, attackers,
    /// density) are returned as notes for the caller to show.
    pub fn load(dir: &Path, scenario: &Scenario) -> Result<(LearnedPatrol, Vec<String>), PolicyError> {
        let manifest = read_manifest(dir)?;
        let mpath = dir.join(MANIFEST);
        let trained = &manifest.scenario;
        if trained.park.grid != scenario.park.grid {
            return Err(PolicyError::Mismatch {
                path: mpath,
                message: format!(
                    "policy trained on {0}x{0} ({1}), the scenario is {2}x{2}: the networks' shapes differ",
                    trained.park.grid, trained.name, scenario.park.grid
                ),
            });
        }
        let n = scenario.park.grid;
        let mut nets = Vec::new();
        for role in [Role::Drone, Role::Ranger] {
            let nf = manifest
                .networks
                .iter()
                .find(|f| f.file == format!("{}.safetensors", role.name()) || f.role == role)
                .ok_or_else(|| file_err(&mpath, format!("no {} network listed", role.name())))?;
            // The shape is the role's on this grid; the head is the one the file was trained with.
            let shape = if role == Role::Drone { QNetConfig::drone(n) } else { QNetConfig::ranger(n) };
            let mut net = RoleNet::new(shape.with_dueling(nf.qnet.dueling).with_view(nf.qnet.view))
                .map_err(|e| file_err(&mpath, format!("the {} network: {e}", role.name())))?;
            load_role(dir, nf, role, &mut net)?;
            nets.push(net);
        }
        let (ranger, drone) = (nets.pop().expect("two roles"), nets.pop().expect("two roles"));
        let mut notes = Vec::new();
        let (a, b) = (&trained.patrol, &scenario.patrol);
        if a.beta != b.beta || a.kappa != b.kappa {
            notes.push(format!(
                "trained at beta {} kappa {}, playing beta {} kappa {}",
                a.beta, a.kappa, b.beta, b.kappa
            ));
        }
        if trained.agents != scenario.agents {
            notes.push(format!("trained with {:?}, playing {:?}", trained.agents, scenario.agents));
        }
        if trained.park.density != scenario.park.density || trained.park.seed != scenario.park.seed {
            notes.push(format!("trained on the {} park, playing {}", trained.name, scenario.name));
        }
        let name = format!("learned:{}", dir.display());
        Ok((LearnedPatrol { dir: dir.to_path_buf(), manifest, drone, ranger, per_agent: false, name }, notes))
    }
}

impl PatrolPolicy for LearnedPatrol {
    fn name(&self) -> &str {
        &self.name
    }

    fn act(
        &mut self,
        _: &PolicyContext,
        drone_obs: &[f32],
        ranger_obs: &[f32],
        drones: &mut [DroneAction],
        rangers: &mut [Move],
    ) {
        let block = drone_obs.len() / drones.len().max(1);
        let d: Vec<usize> = if self.per_agent {
            drone_obs.chunks(block.max(1)).flat_map(|o| self.drone.greedy(o)).collect()
        } else {
            self.drone.greedy(drone_obs)
        };
        let block = ranger_obs.len() / rangers.len().max(1);
        let r: Vec<usize> = if self.per_agent {
            ranger_obs.chunks(block.max(1)).flat_map(|o| self.ranger.greedy(o)).collect()
        } else {
            self.ranger.greedy(ranger_obs)
        };
        for (a, i) in drones.iter_mut().zip(d) {
            *a = DroneAction::from_index(i).unwrap_or(DroneAction::STAY);
        }
        for (m, i) in rangers.iter_mut().zip(r) {
            *m = Move::from_index(i).unwrap_or(Move::Stay);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("gsg-policy-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn write_policy(dir: &Path, scenario: &Scenario) {
        let n = scenario.park.grid;
        let d = RoleNet::new(QNetConfig::drone(n)).unwrap();
        let r = RoleNet::new(QNetConfig::ranger(n)).unwrap();
        let networks = vec![
            save_role(dir, Role::Drone, &d.vs, &d.net).unwrap(),
            save_role(dir, Role::Ranger, &r.vs, &r.net).unwrap(),
        ];
        let m = PolicyManifest {
            format: FORMAT.into(),
            format_version: FORMAT_VERSION,
            scenario: scenario.clone(),
            networks,
            config: DdqnConfig::default(),
            training: TrainingInfo::default(),
            evaluation: None,
            code_version: "test".into(),
        };
        write_manifest(dir, &m).unwrap();
    }

    #[test]
    fn round_trip_keeps_the_weights() {
        let s = Scenario::preset("ss-10").unwrap();
        let dir = tmp("roundtrip");
        let n = 10;
        let d = RoleNet::new(QNetConfig::drone(n)).unwrap();
        let r = RoleNet::new(QNetConfig::ranger(n)).unwrap();
        let networks = vec![
            save_role(&dir, Role::Drone, &d.vs, &d.net).unwrap(),
            save_role(&dir, Role::Ranger, &r.vs, &r.net).unwrap(),
        ];
        let m = PolicyManifest {
            format: FORMAT.into(),
            format_version: FORMAT_VERSION,
            scenario: s.clone(),
            networks,
            config: DdqnConfig::default(),
            training: TrainingInfo::default(),
            evaluation: None,
            code_version: "test".into(),
        };
        write_manifest(&dir, &m).unwrap();
        let (p, notes) = LearnedPatrol::load(&dir, &s).unwrap();
        assert!(notes.is_empty());
        let x = {
            let _rng = crate::torch_rng::hold();
            Tensor::randn([2, 9, 10, 10], (tch::Kind::Float, Device::Cpu))
        };
        let a = d.net.forward(&x);
        let b = p.drone.net.forward(&x);
        assert_eq!(f64::try_from((a - b).abs().max()).unwrap(), 0.0);
    }

    #[test]
    fn wrong_grid_is_named() {
        let dir = tmp("grid");
        write_policy(&dir, &Scenario::preset("ss-15").unwrap());
        let e = LearnedPatrol::load(&dir, &Scenario::preset("ss-10").unwrap()).err().unwrap().to_string();
        assert!(e.contains("manifest.json") && e.contains("15x15") && e.contains("10x10"), "{e}");
    }

    #[test]
    fn truncated_or_corrupt_weights_are_named() {
        let s = Scenario::preset("ss-10").unwrap();
        let dir = tmp("trunc");
        write_policy(&dir, &s);
        let f = dir.join("drone.safetensors");
        let bytes = std::fs::read(&f).unwrap();
        std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
        let e = LearnedPatrol::load(&dir, &s).err().unwrap().to_string();
        assert!(e.contains("drone.safetensors") && e.contains("truncated"), "{e}");
        // Same size, one byte flipped.
        let mut flipped = bytes.clone();
        let k = flipped.len() - 10;
        flipped[k] ^= 0xff;
        std::fs::write(&f, &flipped).unwrap();
        let e = LearnedPatrol::load(&dir, &s).err().unwrap().to_string();
        assert!(e.contains("drone.safetensors") && e.contains("hash"), "{e}");
        // Garbage with a matching manifest entry: not a safetensors file.
        std::fs::write(&f, vec![7u8; bytes.len()]).unwrap();
        let mut m = read_manifest(&dir).unwrap();
        m.networks[0].fnv1a64 = format!("{:016x}", fnv1a64(&vec![7u8; bytes.len()]));
        write_manifest(&dir, &m).unwrap();
        let e = LearnedPatrol::load(&dir, &s).err().unwrap().to_string();
        assert!(e.contains("drone.safetensors") && e.contains("safetensors"), "{e}");
    }

    #[test]
    fn wrong_role_is_named() {
        let s = Scenario::preset("ss-10").unwrap();
        let dir = tmp("role");
        write_policy(&dir, &s);
        // Put the ranger's weights where the drone's should be, with a consistent manifest.
        let mut m = read_manifest(&dir).unwrap();
        std::fs::copy(dir.join("ranger.safetensors"), dir.join("drone.safetensors")).unwrap();
        m.networks[0].bytes = m.networks[1].bytes;
        m.networks[0].fnv1a64 = m.networks[1].fnv1a64.clone();
        write_manifest(&dir, &m).unwrap();
        let e = LearnedPatrol::load(&dir, &s).err().unwrap().to_string();
        assert!(e.contains("drone.safetensors") && e.contains("fc3.") && e.contains("drone network"), "{e}");
    }

    #[test]
    fn missing_or_bad_manifest_is_named() {
        let dir = tmp("nomanifest");
        let e = LearnedPatrol::load(&dir, &Scenario::preset("ss-10").unwrap()).err().unwrap().to_string();
        assert!(e.contains("manifest.json"), "{e}");
        std::fs::write(dir.join(MANIFEST), "{\"format\": 3}").unwrap();
        let e = LearnedPatrol::load(&dir, &Scenario::preset("ss-10").unwrap()).err().unwrap().to_string();
        assert!(e.contains("manifest.json") && e.contains("not a valid policy manifest"), "{e}");
    }
}
