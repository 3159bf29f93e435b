//! Fuzz targets (issue 15): every reader of outside input takes mutated well-formed inputs and
//! answers with a value or an error — never a panic, an abort or an unbounded allocation. Each
//! target starts from real inputs (the example payload of every message type, the presets'
//! TOML, density CSV and PNG, a planned deployment, the shipped ss-10 patrol and allocation
//! policy folders, a bag written by the recorder's writer) and applies 1-6 random edits: bit
//! flips, bytes and 32-bit words set to boundary values (lengths of 2 GiB, 0xffffffff), cuts,
//! insertions, removals, repeats, and for text numbers replaced by extreme literals.
//!
//! Bounded and reproducible: `GSG_FUZZ_CASES` cases per target (default 256) from the fixed seed
//! `GSG_FUZZ_SEED` (default 0); a longer run is `GSG_FUZZ_CASES=20000 GSG_FUZZ_SEED=7 cargo test
//! --release --test fuzz`. A failure prints the minimal edit list proptest shrank it to.

mod common;

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed, TestRunner};

/// One edit of an input; positions are taken modulo the input's length.
#[derive(Clone, Debug)]
enum Edit {
    Flip {
        at: usize,
        bit: u8,
    },
    Byte {
        at: usize,
        value: u8,
    },
    /// A little-endian 32-bit word: where CDR keeps lengths and counts.
    Word {
        at: usize,
        value: u32,
    },
    Cut {
        at: usize,
    },
    Insert {
        at: usize,
        bytes: Vec<u8>,
    },
    Remove {
        at: usize,
        len: usize,
    },
    Repeat {
        at: usize,
        len: usize,
    },
    /// Text: the `nth` number replaced by an extreme literal.
    Number {
        nth: usize,
        with: &'static str,
    },
}

const WORDS: [u32; 8] = [0, 1, 2, 0xff, 0xffff, 0x7fff_fff0, 0x8000_0000, 0xffff_ffff];
const NUMBERS: [&str; 12] =
    ["0", "-1", "1", "1e309", "-1e309", "nan", "inf", "1e-320", "4294967296", "18446744073709551616", "99999", "0.5"];

fn edit() -> impl Strategy<Value = Edit> {
    let at = any::<usize>();
    prop_oneof![
        (at, 0u8..8).prop_map(|(at, bit)| Edit::Flip { at, bit }),
        (at, any::<u8>()).prop_map(|(at, value)| Edit::Byte { at, value }),
        (at, prop::sample::select(WORDS.to_vec())).prop_map(|(at, value)| Edit::Word { at, value }),
        at.prop_map(|at| Edit::Cut { at }),
        (at, prop::collection::vec(any::<u8>(), 1..16)).prop_map(|(at, bytes)| Edit::Insert { at, bytes }),
        (at, 1usize..64).prop_map(|(at, len)| Edit::Remove { at, len }),
        (at, 1usize..64).prop_map(|(at, len)| Edit::Repeat { at, len }),
        (any::<usize>(), prop::sample::select(NUMBERS.to_vec())).prop_map(|(nth, with)| Edit::Number { nth, with }),
    ]
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    prop::collection::vec(edit(), 1..7)
}

/// `input` with `edits` applied in order.
fn apply(input: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut b = input.to_vec();
    for e in edits {
        let n = b.len().max(1);
        match e {
            Edit::Flip { at, bit } if !b.is_empty() => b[at % n] ^= 1 << bit,
            Edit::Byte { at, value } if !b.is_empty() => b[at % n] = *value,
            Edit::Word { at, value } if b.len() >= 4 => {
                // Aligned as CDR aligns a u32 (after the 4-byte encapsulation header).
                let i = (at % (b.len() - 3)) & !3;
                b[i..i + 4].copy_from_slice(&value.to_le_bytes());
            }
            Edit::Cut { at } => b.truncate(at % n),
            Edit::Insert { at, bytes } => {
                let i = at % (b.len() + 1);
                b.splice(i..i, bytes.iter().copied());
            }
            Edit::Remove { at, len } if !b.is_empty() => {
                let i = at % n;
                b.drain(i..(i + len).min(b.len()));
            }
            Edit::Repeat { at, len } if !b.is_empty() => {
                let i = at % n;
                let part = b[i..(i + len).min(b.len())].to_vec();
                b.splice(i..i, part);
            }
            Edit::Number { nth, with } => {
                let spans = number_spans(&b);
                if !spans.is_empty() {
                    let (s, e) = spans[nth % spans.len()];
                    b.splice(s..e, with.bytes());
                }
            }
            _ => {}
        }
    }
    b
}

/// The byte ranges of the numbers (runs of digits, with their sign, point and exponent) in `b`.
fn number_spans(b: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i].is_ascii_digit() {
            let mut s = i;
            if s > 0 && b[s - 1] == b'-' {
                s -= 1;
            }
            let mut e = i;
            while e < b.len() && (b[e].is_ascii_digit() || matches!(b[e], b'.' | b'e' | b'E')) {
                e += 1;
            }
            out.push((s, e));
            i = e;
        } else {
            i += 1;
        }
    }
    out
}

fn cases() -> u32 {
    std::env::var("GSG_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(256)
}

/// Runs `target` on `cases` edit lists of `inputs` (input `k` chosen at random), from the fixed
/// seed; `target` says whether the reader accepted the mutated input (reported, so a run shows
/// how deep the mutations reach).
fn fuzz(name: &str, cases: u32, inputs: &[Vec<u8>], target: impl Fn(usize, &[u8]) -> bool) {
    assert!(!inputs.is_empty(), "{name}: no seed inputs");
    let seed = std::env::var("GSG_FUZZ_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(0);
    let config = Config { cases, failure_persistence: None, rng_seed: RngSeed::Fixed(seed), ..Config::default() };
    let mut runner = TestRunner::new(config);
    let accepted = std::cell::Cell::new(0u32);
    let result = runner.run(&(0..inputs.len(), edits()), |(k, e)| {
        accepted.set(accepted.get() + target(k, &apply(&inputs[k], &e)) as u32);
        Ok(())
    });
    if let Err(e) = result {
        panic!("{name}: {e}");
    }
    eprintln!(
        "fuzz {name}: {cases} cases over {} seed inputs, seed {seed}: no panic; {} mutated inputs accepted",
        inputs.len(),
        accepted.get()
    );
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The files of folder `dir`, in name order (a policy folder to mutate one file of).
fn folder_files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .filter(|e| e.path().is_file())
        .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap()))
        .collect();
    v.sort();
    v
}

/// `manifest` re-signed for `file` now holding `new` instead of `old`: its `"bytes"` and its
/// checksum (FNV-1a 64 or SHA-256, whichever the manifest holds) follow, so the mutated file gets
/// past the checksum to the parser behind it.
fn resign(manifest: &[u8], old: &[u8], new: &[u8]) -> Vec<u8> {
    use gsg_scenario::weights::{fnv1a64, sha256_hex};
    let text = String::from_utf8_lossy(manifest)
        .replace(&format!("\"bytes\": {}", old.len()), &format!("\"bytes\": {}", new.len()))
        .replace(&format!("{:016x}", fnv1a64(old)), &format!("{:016x}", fnv1a64(new)))
        .replace(&sha256_hex(old), &sha256_hex(new));
    text.into_bytes()
}

/// Fuzzes a policy folder: each case writes a copy of `src` with one of `files` mutated (a
/// mutated weights file with `manifest` re-signed for it) and hands the copy to `load`.
fn fuzz_folder(name: &str, src: &Path, manifest: &str, files: &[&str], cases: u32, load: impl Fn(&Path) -> bool) {
    let work = common::tmpdir(&format!("fuzz-{name}"));
    let all = folder_files(src);
    let original = |f: &str| all.iter().find(|(n, _)| n == f).unwrap_or_else(|| panic!("{f}")).1.clone();
    let inputs: Vec<Vec<u8>> = files.iter().map(|f| original(f)).collect();
    let dir = work.join("policy");
    let write = |k: usize, bytes: &[u8]| {
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for (n, b) in &all {
            let b = if n == files[k] {
                bytes.to_vec()
            } else if n == manifest {
                resign(b, &inputs[k], bytes)
            } else {
                b.clone()
            };
            std::fs::write(dir.join(n), b).unwrap();
        }
    };
    write(0, &inputs[0]);
    assert!(load(&dir), "{name}: the unmutated folder loads");
    fuzz(name, cases, &inputs, |k, bytes| {
        write(k, bytes);
        load(&dir)
    });
    std::fs::remove_dir_all(&work).ok();
}

#[test]
fn message_payloads() {
    let examples = gsg_msgs::examples::payloads();
    let inputs: Vec<Vec<u8>> = examples.iter().map(|(_, b)| b.clone()).collect();
    fuzz("message payloads (CDR, every type)", cases() * 8, &inputs, |k, bytes| {
        let ty = examples[k].0;
        use gsg_msgs::{GetDeployment_Request as Req, GetDeployment_Response as Resp, RosMessage};
        if ty == Req::ROS_TYPE_NAME {
            gsg_msgs::from_cdr::<Req>(bytes).is_ok()
        } else if ty == Resp::ROS_TYPE_NAME {
            gsg_msgs::from_cdr::<Resp>(bytes).is_ok()
        } else {
            // What nodes and `gsg bag dump` decode with: the same adapter as ros2-client's.
            gsg_bag::decode_json(ty, bytes).unwrap_or_else(|| panic!("{ty} is a recorded type")).is_ok()
        }
    });
}

#[test]
fn scenario_toml() {
    let inputs: Vec<Vec<u8>> = gsg_core::Scenario::PRESETS
        .iter()
        .map(|p| toml::to_string(&gsg_core::Scenario::preset(p).unwrap()).unwrap().into_bytes())
        .collect();
    let dir = common::tmpdir("fuzz-scenario");
    let path = dir.join("park.toml");
    fuzz("scenario TOML", cases(), &inputs, |_, bytes| {
        let text = String::from_utf8_lossy(bytes);
        gsg_scenario::parse_toml(&text, &path).is_ok_and(|scenario| {
            let src = gsg_scenario::Source { origin: "park.toml".into(), scenario, base_dir: Some(dir.clone()) };
            gsg_scenario::build(src).is_ok()
        })
    });
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn density_csv_and_png() {
    let n = 5;
    let csv: String = (0..n)
        .map(|r| (0..n).map(|c| format!("{:.2}", (r * n + c) as f64 / 7.0)).collect::<Vec<_>>().join(", ") + "\n")
        .collect();
    let csv = format!("# a 5x5 park\n{csv}");
    let mut png = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png, n as u32, n as u32);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().unwrap();
        w.write_image_data(&(0..(n * n) as u8).map(|v| v * 10).collect::<Vec<_>>()).unwrap();
    }
    let dir = common::tmpdir("fuzz-density");
    let path = dir.join("park.density");
    // The seeds load: a failure below is the fuzzing's, not the inputs'.
    for seed in [csv.as_bytes(), &png] {
        std::fs::write(&path, seed).unwrap();
        gsg_scenario::load_density_file(&path, n).unwrap();
    }
    fuzz("density CSV and PNG", cases() * 4, &[csv.into_bytes(), png], |_, bytes| {
        std::fs::write(&path, bytes).unwrap();
        gsg_scenario::load_density_file(&path, n).is_ok()
    });
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn planned_deployment() {
    let game = gsg_scenario::load("ms-10").unwrap().game;
    let toml = "[defender]\ndrone_0 = [3, 4]\ndrone_1 = [7, 7]\ndrone_2 = [1, 2]\nranger_0 = [5, 5]\nranger_1 = [9, 2]\n\n[attacker]\nattacker_0 = [0, 9]\nattacker_1 = [9, 0]\n";
    let json = r#"{"defender": {"drone_0": [3, 4], "drone_1": [7, 7], "drone_2": [1, 2], "ranger_0": [5, 5], "ranger_1": [9, 2]}, "attacker": {"attacker_0": [0, 9], "attacker_1": [9, 0]}}"#;
    let paths = [Path::new("plan.toml"), Path::new("plan.json")];
    for (text, path) in [toml, json].iter().zip(paths) {
        gsg_scenario::deployment::parse(text, path, &game).unwrap();
    }
    fuzz("planned deployment (TOML, JSON)", cases(), &[toml.into(), json.into()], |k, bytes| {
        gsg_scenario::deployment::parse(&String::from_utf8_lossy(bytes), paths[k], &game).is_ok()
    });
}

#[test]
fn allocation_policy_folders() {
    let game = gsg_scenario::load("ss-10").unwrap().game;
    let lp = repo().join("policies/alloc/ss-10/lp/seed-0");
    fuzz_folder("LP allocation policy", &lp, "lp_policy.json", &["lp_policy.json"], cases(), |dir| {
        gsg_scenario::alloc_policy::load(dir, &game).is_ok()
    });
    // A learned folder that loads computes 100,000 codes: fewer cases.
    let copo = repo().join("policies/alloc/ss-10/copo/seed-0");
    let files = ["alloc_manifest.json", "defender_actor.safetensors", "defender_embedding.safetensors"];
    fuzz_folder("coPO allocation policy", &copo, "alloc_manifest.json", &files, cases().div_ceil(4), |dir| {
        gsg_scenario::alloc_policy::load(dir, &game).is_ok()
    });
}

#[test]
fn patrol_policy_folder() {
    let scenario = gsg_scenario::load("ss-10").unwrap().scenario;
    let src = repo().join("policies/ss-10");
    let files = ["manifest.json", "drone.safetensors", "ranger.safetensors"];
    fuzz_folder("patrol policy", &src, "manifest.json", &files, cases().div_ceil(2), |dir| {
        gsg_learn::policy::LearnedPatrol::load(dir, &scenario).is_ok()
    });
}

#[test]
fn bag_reader_and_repair() {
    use gsg_bag::QosSpec;
    use gsg_bag::{BagWriter, TopicSpec};
    let work = common::tmpdir("fuzz-bag");
    let seed_bag = work.join("seed");
    let topics = [
        TopicSpec::of::<gsg_msgs::WorldState>("/gsg/world/state", QosSpec::RELIABLE),
        TopicSpec::of::<gsg_msgs::Action>("/gsg/drone_0/action", QosSpec::RELIABLE),
        TopicSpec::of::<gsg_msgs::EpisodeSummary>("/gsg/episode/summary", QosSpec::RELIABLE),
    ];
    let payloads = gsg_msgs::examples::payloads();
    let mut w = BagWriter::create(&seed_bag, &topics).unwrap();
    for t in 0..20u64 {
        for (i, spec) in topics.iter().enumerate() {
            let (_, bytes) = payloads.iter().find(|(ty, _)| *ty == spec.ros_type).unwrap();
            w.write(i, 1_000 + t, 1_000 + t, bytes).unwrap();
        }
    }
    w.finish().unwrap();
    let mcap = gsg_bag::mcap_file(&seed_bag).unwrap();
    let name = mcap.file_name().unwrap().to_owned();
    gsg_bag::read_bag(&seed_bag).unwrap();
    let inputs = [std::fs::read(&mcap).unwrap(), std::fs::read(seed_bag.join("metadata.yaml")).unwrap()];
    fuzz("bag reader, info and repair", cases(), &inputs, |k, bytes| {
        let bag = work.join("bag");
        let _ = std::fs::remove_dir_all(&bag);
        std::fs::create_dir_all(&bag).unwrap();
        let (m, y) = if k == 0 { (bytes, &inputs[1][..]) } else { (&inputs[0][..], bytes) };
        std::fs::write(bag.join(&name), m).unwrap();
        std::fs::write(bag.join("metadata.yaml"), y).unwrap();
        let read = gsg_bag::read_bag(&bag).is_ok();
        let _ = gsg_bag::info(&bag);
        if gsg_bag::repair(&bag).is_ok() {
            // A repaired bag reads back.
            let _ = gsg_bag::read_bag(&bag);
        }
        read
    });
    std::fs::remove_dir_all(&work).ok();
}
