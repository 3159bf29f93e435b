//! Loading scenarios: a preset name (`ss-15`) or a TOML file, plus the density map it names
//! (random, spatial, or a CSV/PNG file for a real park). Every error names the file and, where
//! there is one, the field. The game core stays free of I/O; this crate does the reading.

pub mod alloc_policy;
pub mod deployment;
pub mod learned_policy;
pub mod lp_policy;
pub mod weights;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use gsg_core::{DensityError, DensityKind, DensityMap, Game, GameError, Scenario, ScenarioError, Terrain};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum LoadError {
    #[error("{arg:?} is neither a preset ({presets}) nor a readable file: {cause}")]
    NotFound { arg: String, presets: String, cause: std::io::Error },
    #[error("cannot read {}: {cause}", path.display())]
    Io { path: PathBuf, cause: std::io::Error },
    #[error("{}: {message}", path.display())]
    Toml { path: PathBuf, message: String },
    #[error("{}: {cause}", path.display())]
    Field { path: PathBuf, cause: ScenarioError },
    #[error("density file {}: {cause}", path.display())]
    Density { path: PathBuf, cause: DensityError },
    #[error("density file {}: {message}", path.display())]
    DensityFormat { path: PathBuf, message: String },
}

/// A scenario ready to play: its config, density (and terrain when spatial), and the game.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// Where it came from: the preset name or the file path.
    pub origin: String,
    pub scenario: Scenario,
    pub density: DensityMap,
    pub terrain: Option<Terrain>,
    pub game: Arc<Game>,
}

/// A scenario config with the folder its relative paths are resolved from.
#[derive(Debug, Clone)]
pub struct Source {
    pub origin: String,
    pub scenario: Scenario,
    /// The scenario file's folder (`None` for presets).
    pub base_dir: Option<PathBuf>,
}

fn presets() -> String {
    Scenario::PRESETS.join(", ")
}

/// Reads a preset name or a TOML file, without building the game (so that callers can apply
/// overrides such as `--beta` first).
pub fn read(arg: &str) -> Result<Source, LoadError> {
    if let Some(s) = Scenario::preset(arg) {
        return Ok(Source { origin: arg.to_string(), scenario: s, base_dir: None });
    }
    let path = PathBuf::from(arg);
    let text = std::fs::read_to_string(&path).map_err(|cause| LoadError::NotFound {
        arg: arg.to_string(),
        presets: presets(),
        cause,
    })?;
    let scenario = parse_toml(&text, &path)?;
    Ok(Source {
        origin: arg.to_string(),
        scenario,
        base_dir: Some(path.parent().map(Path::to_path_buf).unwrap_or_default()),
    })
}

/// Parses scenario TOML; `path` is only used in error messages.
pub fn parse_toml(text: &str, path: &Path) -> Result<Scenario, LoadError> {
    toml::from_str::<Scenario>(text)
        .map_err(|e| LoadError::Toml { path: path.to_path_buf(), message: e.to_string().trim_end().to_string() })
}

/// Validates the scenario and builds its density map and game.
pub fn build(src: Source) -> Result<Loaded, LoadError> {
    let path_of = || PathBuf::from(&src.origin);
    src.scenario.validate().map_err(|cause| LoadError::Field { path: path_of(), cause })?;
    let s = &src.scenario;
    let n = s.park.grid;
    let (density, terrain) = match s.park.density {
        DensityKind::Random => (DensityMap::random(n, s.park.seed), None),
        DensityKind::Spatial => {
            let (d, t) = DensityMap::spatial(n, s.park.seed);
            (d, Some(t))
        }
        DensityKind::File => {
            let rel = s.park.density_file.as_deref().unwrap_or_default();
            let path = match &src.base_dir {
                Some(dir) => dir.join(rel),
                None => PathBuf::from(rel),
            };
            (load_density_file(&path, n)?, None)
        }
    };
    let game = Game::new(src.scenario.clone(), density.clone()).map_err(|e| match e {
        GameError::Scenario(cause) => LoadError::Field { path: path_of(), cause },
        GameError::DensityShape { got, want } => LoadError::DensityFormat {
            path: path_of(),
            message: format!("density is {got}x{got}, the park is {want}x{want}"),
        },
    })?;
    Ok(Loaded { origin: src.origin, scenario: src.scenario, density, terrain, game })
}

/// `read` then `build`.
pub fn load(arg: &str) -> Result<Loaded, LoadError> {
    build(read(arg)?)
}

/// Reads an `n x n` density map from a CSV (numbers separated by commas or spaces, one row
/// per line, `#` comments) or a PNG (grey levels; colour images use their mean channel).
/// Values must be finite and non-negative; the map is max-normalised.
pub fn load_density_file(path: &Path, n: usize) -> Result<DensityMap, LoadError> {
    let bytes = std::fs::read(path).map_err(|cause| LoadError::Io { path: path.to_path_buf(), cause })?;
    let is_png = bytes.starts_with(b"\x89PNG");
    let rows = if is_png {
        png_rows(&bytes, n).map_err(|message| LoadError::DensityFormat { path: path.to_path_buf(), message })?
    } else {
        let text = String::from_utf8(bytes).map_err(|_| LoadError::DensityFormat {
            path: path.to_path_buf(),
            message: "neither a PNG nor UTF-8 text (CSV)".into(),
        })?;
        csv_rows(&text).map_err(|message| LoadError::DensityFormat { path: path.to_path_buf(), message })?
    };
    DensityMap::from_rows(n, &rows).map_err(|cause| LoadError::Density { path: path.to_path_buf(), cause })
}

fn csv_rows(text: &str) -> Result<Vec<Vec<f64>>, String> {
    let mut rows = Vec::new();
    for (lineno, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let row = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|t| !t.is_empty())
            .map(|t| t.parse::<f64>().map_err(|_| format!("line {}: {t:?} is not a number", lineno + 1)))
            .collect::<Result<Vec<f64>, String>>()?;
        rows.push(row);
    }
    Ok(rows)
}

fn png_rows(bytes: &[u8], n: usize) -> Result<Vec<Vec<f64>>, String> {
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = decoder.read_info().map_err(|e| format!("bad PNG: {e}"))?;
    // Refused before the pixel buffer is allocated: a header may claim any size.
    let (w, h) = (reader.info().width as usize, reader.info().height as usize);
    if (w, h) != (n, n) {
        return Err(format!("the image is {w}x{h} pixels ({h} rows), the park is {n}x{n}"));
    }
    let size = reader.output_buffer_size().ok_or("PNG too large")?;
    let mut buf = vec![0; size];
    let info = reader.next_frame(&mut buf).map_err(|e| format!("bad PNG: {e}"))?;
    let channels = info.color_type.samples();
    // Grey (+alpha): the grey level; colour (+alpha): the mean of R, G, B.
    let colour = channels >= 3;
    let (w, h) = (info.width as usize, info.height as usize);
    let mut rows = Vec::with_capacity(h);
    for r in 0..h {
        let line = &buf[r * info.line_size..r * info.line_size + w * channels];
        rows.push(
            line.chunks(channels)
                .map(|px| {
                    if colour {
                        (px[0] as f64 + px[1] as f64 + px[2] as f64) / (3.0 * 255.0)
                    } else {
                        px[0] as f64 / 255.0
                    }
                })
                .collect(),
        );
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str, content: &[u8]) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("gsg-scenario-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        std::fs::write(&p, content).unwrap();
        p
    }

    #[test]
    fn presets_load() {
        for p in Scenario::PRESETS {
            let l = load(p).unwrap();
            assert_eq!(l.game.n(), l.scenario.park.grid);
        }
    }

    #[test]
    fn minimal_toml_gets_every_default() {
        let p = tmp("min.toml", b"[park]\ngrid = 10\n");
        let l = load(p.to_str().unwrap()).unwrap();
        assert_eq!(l.scenario.agents.drones, 3);
        assert_eq!(l.scenario.horizon(), 30);
        assert_eq!(l.scenario.rewards.comm_miss, -0.1);
    }

    #[test]
    fn malformed_and_unknown_fields_name_file_and_key() {
        let p = tmp("bad.toml", b"[park]\ngrid = = 10\n");
        let e = load(p.to_str().unwrap()).unwrap_err().to_string();
        assert!(e.contains("bad.toml"), "{e}");
        let p = tmp("unknown.toml", b"[patrol]\nbeta = 0.25\nbetta = 0.5\n");
        let e = load(p.to_str().unwrap()).unwrap_err().to_string();
        assert!(e.contains("unknown.toml") && e.contains("betta"), "{e}");
        let p = tmp("range.toml", b"[patrol]\nbeta = 1.5\n");
        let e = load(p.to_str().unwrap()).unwrap_err().to_string();
        assert!(e.contains("range.toml") && e.contains("patrol.beta"), "{e}");
    }

    #[test]
    fn density_files_csv_and_png() {
        let csv = "# a 5x5 park\n0,0,0,0,0\n0,1,2,1,0\n0,2,4,2,0\n0,1,2,1,0\n0 0 0 0 0\n";
        tmp("park.csv", csv.as_bytes());
        let p = tmp("csv.toml", b"[park]\ngrid = 5\ndensity = \"file\"\ndensity_file = \"park.csv\"\n");
        let l = load(p.to_str().unwrap()).unwrap();
        assert_eq!(l.density.values()[12], 1.0);
        assert_eq!(l.density.values()[7], 0.5);

        // A 5x5 grey PNG with one bright pixel.
        let mut png_bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut png_bytes, 5, 5);
            enc.set_color(png::ColorType::Grayscale);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header().unwrap();
            let mut data = vec![51u8; 25];
            data[6] = 255;
            w.write_image_data(&data).unwrap();
        }
        let path = tmp("park.png", &png_bytes);
        let d = load_density_file(&path, 5).unwrap();
        assert_eq!(d.values()[6], 1.0);
        assert!((d.values()[0] - 0.2).abs() < 1e-12);
        let e = load_density_file(&path, 6).unwrap_err().to_string();
        assert!(e.contains("park.png") && e.contains("5 rows"), "{e}");

        // The 5x5 image with a header claiming 60000 x 60000 pixels (its CRC made good) is refused
        // before 3.6 GB are allocated for the pixels.
        let mut huge = png_bytes.clone();
        huge[16..20].copy_from_slice(&60_000u32.to_be_bytes());
        huge[20..24].copy_from_slice(&60_000u32.to_be_bytes());
        let crc = crc32(&huge[12..29]);
        huge[29..33].copy_from_slice(&crc.to_be_bytes());
        let path = tmp("huge.png", &huge);
        let e = load_density_file(&path, 5).unwrap_err().to_string();
        assert!(e.contains("huge.png") && e.contains("60000x60000") && e.contains("the park is 5x5"), "{e}");
    }

    /// CRC-32 (ISO 3309) as PNG chunks use it.
    fn crc32(bytes: &[u8]) -> u32 {
        let mut c = 0xffff_ffffu32;
        for &b in bytes {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 == 1 { 0xedb8_8320 ^ (c >> 1) } else { c >> 1 };
            }
        }
        !c
    }

    #[test]
    fn bad_density_files_name_the_file() {
        let p = tmp("neg.csv", b"1,1,1,1,1\n1,1,1,1,1\n1,1,-1,1,1\n1,1,1,1,1\n1,1,1,1,1\n");
        let e = load_density_file(&p, 5).unwrap_err().to_string();
        assert!(e.contains("neg.csv") && e.contains("row 2, column 2"), "{e}");
        let p = tmp("shape.csv", b"1,1,1\n1,1,1\n");
        let e = load_density_file(&p, 5).unwrap_err().to_string();
        assert!(e.contains("shape.csv") && e.contains("2 rows"), "{e}");
        let p = tmp("word.csv", b"1,x\n");
        let e = load_density_file(&p, 5).unwrap_err().to_string();
        assert!(e.contains("word.csv") && e.contains("line 1"), "{e}");
        let e = load_density_file(Path::new("/nonexistent/park.csv"), 5).unwrap_err().to_string();
        assert!(e.contains("/nonexistent/park.csv"), "{e}");
    }

    #[test]
    fn grid_too_small_and_too_many_agents() {
        let p = tmp("small.toml", b"[park]\ngrid = 4\n");
        let e = load(p.to_str().unwrap()).unwrap_err().to_string();
        assert!(e.contains("small.toml") && e.contains("park.grid") && e.contains("N >= 5"), "{e}");
        let p = tmp("crowd.toml", b"[park]\ngrid = 5\n[agents]\ndrones = 20\nrangers = 6\n");
        let e = load(p.to_str().unwrap()).unwrap_err().to_string();
        assert!(e.contains("crowd.toml") && e.contains("agents"), "{e}");
    }

    #[test]
    fn unknown_preset_or_missing_file() {
        let e = load("zz-15").unwrap_err().to_string();
        assert!(e.contains("zz-15") && e.contains("ss-15"), "{e}");
    }
}
