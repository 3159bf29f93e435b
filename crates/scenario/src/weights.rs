//! Reading a weight file (safetensors) checked against its manifest: its size, its checksum,
//! and finite `f32` tensors. gsg-learn copies the tensors into libtorch; the light node binary
//! computes with them directly (`learned_policy`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use thiserror::Error;

#[derive(Debug, Error)]
pub enum WeightsError {
    /// The file cannot be read, or is not what its manifest lists.
    #[error("{}: {message}", path.display())]
    File { path: PathBuf, message: String },
    /// The file is sound but holds other tensors or shapes than the reader needs.
    #[error("{}: {message}", path.display())]
    Mismatch { path: PathBuf, message: String },
}

impl From<WeightsError> for crate::deployment::DeploymentError {
    fn from(e: WeightsError) -> Self {
        match e {
            WeightsError::File { path, message } | WeightsError::Mismatch { path, message } => {
                crate::deployment::DeploymentError { path, message }
            }
        }
    }
}

/// A weight file's expected checksum: FNV-1a 64 (patrol policies, allocation format 1) or
/// SHA-256 (allocation format 2 and embeddings).
#[derive(Clone, Copy, Debug)]
pub enum Digest<'a> {
    Fnv1a64(&'a str),
    Sha256(&'a str),
}

/// FNV-1a 64-bit: enough to catch a truncated or altered weight file.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// SHA-256 of bytes, lowercase hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest as _;
    sha2::Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// One tensor: its shape and its values, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Weights {
    pub shape: Vec<usize>,
    pub values: Vec<f32>,
}

/// Reads `path`, checks its size and checksum, and returns every tensor by name (all `F32`,
/// all finite).
pub fn read_checked(
    path: &Path,
    bytes_expected: u64,
    digest: Digest<'_>,
) -> Result<BTreeMap<String, Weights>, WeightsError> {
    let err = |message: String| WeightsError::File { path: path.to_path_buf(), message };
    let bytes = std::fs::read(path).map_err(|e| err(format!("cannot read weights: {e}")))?;
    if bytes.len() as u64 != bytes_expected {
        return Err(err(format!(
            "{} bytes, the manifest says {} (truncated or replaced?)",
            bytes.len(),
            bytes_expected
        )));
    }
    let (h, want) = match digest {
        Digest::Fnv1a64(want) => (format!("{:016x}", fnv1a64(&bytes)), want),
        Digest::Sha256(want) => (sha256_hex(&bytes), want),
    };
    if h != want {
        return Err(err(format!("hash {h} differs from the manifest's {want} (corrupt or replaced)")));
    }
    let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| err(format!("not a safetensors file: {e}")))?;
    let mut out = BTreeMap::new();
    for (name, view) in st.tensors() {
        if view.dtype() != safetensors::Dtype::F32 {
            return Err(err(format!("tensor {name} is {:?}, expected F32", view.dtype())));
        }
        let values: Vec<f32> =
            view.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        if values.iter().any(|x| !x.is_finite()) {
            return Err(err(format!("tensor {name} holds non-finite values")));
        }
        out.insert(name, Weights { shape: view.shape().to_vec(), values });
    }
    Ok(out)
}

/// The tensor `name` of shape `shape` from `tensors` read from `path`, or a mismatch naming both.
pub fn take<'a>(
    tensors: &'a BTreeMap<String, Weights>,
    name: &str,
    shape: &[usize],
    path: &Path,
) -> Result<&'a [f32], WeightsError> {
    let mismatch = |message: String| WeightsError::Mismatch { path: path.to_path_buf(), message };
    let t = tensors.get(name).ok_or_else(|| mismatch(format!("no tensor {name} (has {:?})", tensors.keys())))?;
    if t.shape != shape {
        return Err(mismatch(format!(
            "tensor {name} has shape {:?}, this scenario needs {shape:?} (another grid or role?)",
            t.shape
        )));
    }
    Ok(&t.values)
}
