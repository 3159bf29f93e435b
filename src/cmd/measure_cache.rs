//! Measurements kept between runs of a long evaluation (`gsg eval table --cache DIR`), so that
//! an interrupted table resumes where it stopped and the finished one is written from the same
//! numbers. An entry is keyed by the measurement's settings and the sha256 of every file of the
//! policies it plays (timing, logs and pictures left out) and by [`MEASUREMENT`], the version of
//! the measuring code, which a change to how a measurement is made must raise. Values are JSON
//! with every float stored as its bits (serde_json's default parser may return a float one unit
//! in the last place off), written to a temporary file and renamed, so a stopped run leaves no
//! half entry.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::Serialize;
use serde::de::DeserializeOwned;
use sha2::{Digest, Sha256};

/// The version of how `gsg eval table` measures, the first part of every key: raise it with any
/// change to what a measurement returns (the simulator, the best-response search, the draws), so
/// a kept folder (`scripts/results.sh` commits `results/eval-cache`) is measured again rather
/// than trusted.
pub const MEASUREMENT: &str = "v1";

/// Files of a policy folder that do not change what it plays.
const NOT_PLAYED: [&str; 3] = ["timing.json", "learning_curve.png", "alloc_log.csv"];

pub struct MeasureCache {
    dir: Option<PathBuf>,
    /// Prefix of this cache's file names (e.g. the setting), so that one setting's entries can
    /// be pruned without touching another's.
    scope: String,
    /// File names read or written so far (what `prune` keeps); shared by the threads of one
    /// setting's measurements.
    used: std::sync::Mutex<std::collections::BTreeSet<String>>,
}

#[derive(Serialize, serde::Deserialize)]
struct Stored {
    key: String,
    value: serde_json::Value,
}

/// The prefix of a float stored as its bits (no measurement writes strings like it).
const BITS: &str = "\u{1}f64:";

/// Every float of `v` as a string of its bits (`to`), or back (`!to`).
fn floats(v: serde_json::Value, to: bool) -> serde_json::Value {
    use serde_json::Value;
    match v {
        Value::Number(n) if to && !n.is_i64() && !n.is_u64() => {
            Value::String(format!("{BITS}{:016x}", n.as_f64().unwrap_or(f64::NAN).to_bits()))
        }
        Value::String(s) if !to && s.starts_with(BITS) => u64::from_str_radix(&s[BITS.len()..], 16)
            .ok()
            .and_then(|b| serde_json::Number::from_f64(f64::from_bits(b)))
            .map(Value::Number)
            .unwrap_or(Value::Null),
        Value::Array(a) => Value::Array(a.into_iter().map(|x| floats(x, to)).collect()),
        Value::Object(o) => Value::Object(o.into_iter().map(|(k, x)| (k, floats(x, to))).collect()),
        other => other,
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

impl MeasureCache {
    /// `None`: nothing is kept (every measurement runs).
    pub fn new(dir: Option<&Path>) -> Result<MeasureCache> {
        if let Some(d) = dir {
            std::fs::create_dir_all(d).with_context(|| format!("creating the cache folder {}", d.display()))?;
        }
        Ok(MeasureCache { dir: dir.map(Path::to_path_buf), scope: String::new(), used: Default::default() })
    }

    /// The same folder, its entries' file names prefixed by `scope` (one setting's measurements).
    pub fn scoped(dir: Option<&Path>, scope: &str) -> Result<MeasureCache> {
        let mut c = MeasureCache::new(dir)?;
        c.scope = format!("{scope}-");
        Ok(c)
    }

    /// Deletes this scope's entries that no `get_or` of this cache asked for (measurements of
    /// policies no longer shipped), returning how many. Call it after a complete run only.
    pub fn prune(&self) -> Result<usize> {
        let Some(dir) = &self.dir else { return Ok(0) };
        let used = self.used.lock().unwrap_or_else(|e| e.into_inner());
        // This scope's entries only: the scope, then exactly the 32 hex digits of a key's hash
        // (so scope `ss-15` leaves `ss-15-b0.25-k0.25-...` alone).
        let ours = |name: &str| {
            name.strip_prefix(&self.scope)
                .and_then(|r| r.strip_suffix(".json"))
                .is_some_and(|h| h.len() == 32 && h.bytes().all(|b| b.is_ascii_hexdigit()))
        };
        let mut n = 0;
        for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
            let name = e?.file_name().to_string_lossy().into_owned();
            if ours(&name) && !used.contains(&name) {
                let f = dir.join(&name);
                std::fs::remove_file(&f).with_context(|| format!("removing {}", f.display()))?;
                n += 1;
            }
        }
        Ok(n)
    }

    /// The sha256 of a folder's played files (names and bytes, sorted by name).
    pub fn digest(dir: &Path) -> Result<String> {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .with_context(|| format!("reading {}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file())
            .filter(|p| !NOT_PLAYED.iter().any(|n| p.file_name().is_some_and(|f| f == *n)))
            .collect();
        files.sort();
        let mut h = Sha256::new();
        for f in files {
            h.update(f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default().as_bytes());
            h.update([0]);
            h.update(std::fs::read(&f).with_context(|| format!("reading {}", f.display()))?);
            h.update([0]);
        }
        Ok(hex(&h.finalize()))
    }

    /// The stored value of `key`, or `measure()`'s, stored.
    pub fn get_or<T: Serialize + DeserializeOwned>(&self, key: &str, measure: impl FnOnce() -> T) -> Result<T> {
        let Some(dir) = &self.dir else { return Ok(measure()) };
        let name = format!("{}{}.json", self.scope, &hex(&Sha256::digest(key.as_bytes()))[..32]);
        self.used.lock().unwrap_or_else(|e| e.into_inner()).insert(name.clone());
        let file = dir.join(name);
        if let Ok(text) = std::fs::read_to_string(&file) {
            let stored = serde_json::from_str::<Stored>(&text)
                .ok()
                .filter(|s| s.key == key)
                .and_then(|s| serde_json::from_value::<T>(floats(s.value, false)).ok());
            match stored {
                Some(v) => return Ok(v),
                None => eprintln!("cache: {} is not an entry for this measurement; measuring again", file.display()),
            }
        }
        let value = measure();
        let tmp = file.with_extension("json.tmp");
        let stored = Stored { key: key.to_string(), value: floats(serde_json::to_value(&value)?, true) };
        std::fs::write(&tmp, serde_json::to_string(&stored)?).with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, &file).with_context(|| format!("writing {}", file.display()))?;
        Ok(value)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stored_value_comes_back_exactly_and_a_new_key_measures() {
        let dir = std::env::temp_dir().join(format!("gsg-cache-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let c = MeasureCache::new(Some(&dir)).unwrap();
        // -21.345270879918402 came back as ...8184 through serde_json's own float parser.
        let xs = vec![0.1f64 + 0.2, -1e-300, -21.345270879918402, 11.657986417039165];
        assert_eq!(c.get_or("a", || xs.clone()).unwrap(), xs);
        let back = c.get_or("a", || -> Vec<f64> { panic!("measured again") }).unwrap();
        assert_eq!(
            back.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            xs.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(c.get_or("b", || vec![2.0]).unwrap(), vec![2.0]);
        // A damaged entry is measured again, not trusted.
        for f in std::fs::read_dir(&dir).unwrap() {
            std::fs::write(f.unwrap().path(), "{").unwrap();
        }
        assert_eq!(c.get_or("a", || vec![3.0]).unwrap(), vec![3.0]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn prune_removes_only_this_scopes_unused_entries() {
        let dir = std::env::temp_dir().join(format!("gsg-prune-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (a, b) =
            (MeasureCache::scoped(Some(&dir), "ss-15").unwrap(), MeasureCache::scoped(Some(&dir), "sr-15").unwrap());
        a.get_or("kept", || 1.0).unwrap();
        a.get_or("stale", || 2.0).unwrap();
        b.get_or("other setting", || 3.0).unwrap();
        let longer = MeasureCache::scoped(Some(&dir), "ss-15-b0.25-k0.25").unwrap();
        longer.get_or("a level", || 5.0).unwrap();
        let again = MeasureCache::scoped(Some(&dir), "ss-15").unwrap();
        assert_eq!(again.get_or("kept", || -> f64 { panic!("measured again") }).unwrap(), 1.0);
        assert_eq!(again.prune().unwrap(), 1);
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 3);
        assert_eq!(again.get_or("stale", || 4.0).unwrap(), 4.0, "a pruned entry is measured again");
        assert_eq!(b.get_or("other setting", || -> f64 { panic!("another scope was pruned") }).unwrap(), 3.0);
        assert_eq!(longer.get_or("a level", || -> f64 { panic!("a longer scope was pruned") }).unwrap(), 5.0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_digest_follows_played_files_only() {
        let dir = std::env::temp_dir().join(format!("gsg-digest-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("alloc_manifest.json"), "{}").unwrap();
        let d0 = MeasureCache::digest(&dir).unwrap();
        std::fs::write(dir.join("timing.json"), "{}").unwrap();
        assert_eq!(MeasureCache::digest(&dir).unwrap(), d0);
        std::fs::write(dir.join("defender_actor.safetensors"), "x").unwrap();
        assert_ne!(MeasureCache::digest(&dir).unwrap(), d0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
