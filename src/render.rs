//! `gsg render`: pictures of recorded patrols, from a bag's `/gsg/map` and `/gsg/world/state`.
//!
//! Frames use the paper's colours: rangers green, drones blue (grey while signalling, yellow while
//! notifying), attackers red; the density map is the background shade (darker = more animals); a
//! captured attacker is a red disc crossed in black, a fled one a hollow red ring, a fleeing one a
//! red disc ringed in white.

use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use gsg_msgs::std_types::OccupancyGrid;
use gsg_msgs::{AgentSensor, Cell, TeamState, WorldState, from_cdr};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::plot;

/// The park and its recorded states.
pub struct Recording {
    pub n: usize,
    /// Row-major, in `[0, 1]`.
    pub density: Vec<f64>,
    /// Every world state, in recorded order.
    pub states: Vec<WorldState>,
}

/// Reads the map and the world states of a bag.
pub fn load(bag: &Path) -> Result<Recording> {
    let c = gsg_bag::read_bag(bag).with_context(|| format!("reading bag {}", bag.display()))?;
    let map = c
        .of_topic("/gsg/map")
        .next()
        .ok_or_else(|| anyhow!("{}: no /gsg/map message (the density map) in the bag", bag.display()))?;
    let map: OccupancyGrid =
        from_cdr(&map.data).map_err(|e| anyhow!("{}: /gsg/map does not decode: {e}", bag.display()))?;
    let n = map.info.width as usize;
    if n == 0 || map.info.height as usize != n || map.data.len() != n * n {
        bail!(
            "{}: /gsg/map is {}x{} with {} cells; expected a square park",
            bag.display(),
            map.info.width,
            map.info.height,
            map.data.len()
        );
    }
    let density = map.data.iter().map(|&v| f64::from(v.clamp(0, 100)) / 100.0).collect();
    let mut states = Vec::new();
    for (i, m) in c.of_topic("/gsg/world/state").enumerate() {
        let ws: WorldState = from_cdr(&m.data)
            .map_err(|e| anyhow!("{}: /gsg/world/state message {i} does not decode: {e}", bag.display()))?;
        states.push(ws);
    }
    if states.is_empty() {
        bail!("{}: no /gsg/world/state messages in the bag", bag.display());
    }
    Ok(Recording { n, density, states })
}

impl Recording {
    /// The states of episode `e`, one per step (`t = 0` the reset), in step order.
    pub fn episode(&self, e: u64) -> Result<Vec<&WorldState>> {
        let mut v: Vec<&WorldState> = self.states.iter().filter(|s| s.episode == e).collect();
        if v.is_empty() {
            let mut eps: Vec<u64> = self.states.iter().map(|s| s.episode).collect();
            eps.dedup();
            bail!("episode {e} is not in the bag (episodes: {eps:?})");
        }
        v.sort_by_key(|s| s.t);
        v.dedup_by_key(|s| s.t);
        Ok(v)
    }
}

const CELL: i32 = 32;
const TOP: i32 = 34;
const LEGEND: i32 = 28;

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing: {e}")
}

fn background(d: f64) -> RGBColor {
    // Pale sand (no animals) to dark brown (the densest cell).
    let t = d.clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64| (a + (b - a) * t) as u8;
    RGBColor(lerp(250.0, 140.0), lerp(246.0, 100.0), lerp(232.0, 50.0))
}

const RANGER: RGBColor = RGBColor(20, 160, 40);
const DRONE: RGBColor = RGBColor(30, 80, 230);
const SIGNAL: RGBColor = RGBColor(150, 150, 150);
const NOTIFY: RGBColor = RGBColor(245, 200, 0);
const ATTACKER: RGBColor = RGBColor(220, 30, 30);

fn centre(n: usize, c: &Cell) -> Option<(i32, i32)> {
    ((c.row as usize) < n && (c.col as usize) < n)
        .then(|| (c.col as i32 * CELL + CELL / 2, TOP + c.row as i32 * CELL + CELL / 2))
}

/// What a snapshot adds to a frame: boxed drones (the ones the moment is about), a star on each
/// attacker that starts to flee, and its own title.
#[derive(Default)]
struct Marks {
    boxed: Vec<usize>,
    stars: Vec<usize>,
    title: Option<String>,
}

fn draw_frame(
    area: &DrawingArea<BitMapBackend, Shift>,
    n: usize,
    density: &[f64],
    ws: &WorldState,
    horizon: u32,
    marks: &Marks,
) -> Result<()> {
    area.fill(&WHITE).map_err(err)?;
    for (i, &d) in density.iter().enumerate() {
        let (r, c) = ((i / n) as i32, (i % n) as i32);
        area.draw(&Rectangle::new(
            [(c * CELL, TOP + r * CELL), ((c + 1) * CELL, TOP + (r + 1) * CELL)],
            background(d).filled(),
        ))
        .map_err(err)?;
        area.draw(&Rectangle::new(
            [(c * CELL, TOP + r * CELL), ((c + 1) * CELL, TOP + (r + 1) * CELL)],
            RGBColor(215, 210, 195).stroke_width(1),
        ))
        .map_err(err)?;
    }
    // Rangers: big green discs; drones: squares above them; attackers: small discs on top.
    for c in &ws.rangers {
        if let Some((x, y)) = centre(n, c) {
            area.draw(&Circle::new((x, y), CELL * 2 / 5, RANGER.filled())).map_err(err)?;
        }
    }
    for (i, c) in ws.drones.iter().enumerate() {
        let colour = match ws.drone_comm.get(i).copied() {
            Some(TeamState::COMM_SIGNAL) => SIGNAL,
            Some(TeamState::COMM_NOTIFY) => NOTIFY,
            _ => DRONE,
        };
        if let Some((x, y)) = centre(n, c) {
            let h = CELL / 4;
            area.draw(&Rectangle::new([(x - h - 4, y - h - 4), (x + h - 4, y + h - 4)], colour.filled()))
                .map_err(err)?;
            area.draw(&Rectangle::new([(x - h - 4, y - h - 4), (x + h - 4, y + h - 4)], BLACK.stroke_width(1)))
                .map_err(err)?;
            if marks.boxed.contains(&i) {
                let (x0, y0) = (x - CELL / 2 + 1, y - CELL / 2 + 1);
                area.draw(&Rectangle::new([(x0, y0), (x0 + CELL - 2, y0 + CELL - 2)], BLACK.stroke_width(3)))
                    .map_err(err)?;
            }
        }
    }
    for (i, c) in ws.attackers.iter().enumerate() {
        let Some((x, y)) = centre(n, c) else { continue };
        let (x, y) = (x + 5, y + 5);
        let r = CELL / 5;
        match ws.attacker_status.get(i).copied() {
            Some(AgentSensor::STATUS_CAPTURED) => {
                area.draw(&Circle::new((x, y), r, ATTACKER.filled())).map_err(err)?;
                area.draw(&PathElement::new(
                    vec![(x - r - 2, y - r - 2), (x + r + 2, y + r + 2)],
                    BLACK.stroke_width(3),
                ))
                .map_err(err)?;
                area.draw(&PathElement::new(
                    vec![(x - r - 2, y + r + 2), (x + r + 2, y - r - 2)],
                    BLACK.stroke_width(3),
                ))
                .map_err(err)?;
            }
            Some(AgentSensor::STATUS_FLED) => {
                area.draw(&Circle::new((x, y), r, ATTACKER.stroke_width(2))).map_err(err)?;
            }
            Some(AgentSensor::STATUS_FLEEING) => {
                area.draw(&Circle::new((x, y), r, ATTACKER.filled())).map_err(err)?;
                area.draw(&Circle::new((x, y), r, WHITE.stroke_width(2))).map_err(err)?;
            }
            _ => {
                area.draw(&Circle::new((x, y), r, ATTACKER.filled())).map_err(err)?;
            }
        }
        if marks.stars.contains(&i) {
            // A five-pointed star over the attacker that flees now (the paper's flee mark).
            let pts: Vec<(i32, i32)> = (0..10)
                .map(|k| {
                    let a = std::f64::consts::PI * (k as f64) / 5.0 - std::f64::consts::FRAC_PI_2;
                    let rad = if k % 2 == 0 { f64::from(CELL) * 0.45 } else { f64::from(CELL) * 0.18 };
                    (x + (rad * a.cos()) as i32, y + (rad * a.sin()) as i32)
                })
                .collect();
            area.draw(&Polygon::new(pts.clone(), RGBColor(255, 215, 0).filled())).map_err(err)?;
            let mut outline = pts;
            outline.push(outline[0]);
            area.draw(&PathElement::new(outline, BLACK.stroke_width(1))).map_err(err)?;
        }
    }
    let title = marks.title.clone().unwrap_or_else(|| {
        format!(
            "episode {}  t {}/{}  utility {:.2}  captures {}  fled {}",
            ws.episode, ws.t, horizon, ws.defender_utility, ws.captures, ws.fled
        )
    });
    area.draw(&Text::new(title, (6, 8), ("sans-serif", 16))).map_err(err)?;
    let y = TOP + n as i32 * CELL + 8;
    let mut x = 6;
    let items: [(&str, RGBColor); 5] =
        [("ranger", RANGER), ("drone", DRONE), ("signal", SIGNAL), ("notify", NOTIFY), ("attacker", ATTACKER)];
    for (label, colour) in items {
        area.draw(&Rectangle::new([(x, y), (x + 12, y + 12)], colour.filled())).map_err(err)?;
        area.draw(&Text::new(label, (x + 16, y - 1), ("sans-serif", 13))).map_err(err)?;
        x += 22 + 8 * label.len() as i32;
    }
    Ok(())
}

fn frame_size(n: usize) -> (u32, u32) {
    let w = (n as i32 * CELL).max(420);
    (w as u32, (TOP + n as i32 * CELL + LEGEND) as u32)
}

/// Renders episode `e` of a bag: an animated GIF (one frame per step) for `.gif`, a contact sheet
/// of every step for `.png`. Returns the number of frames.
pub fn render_episode(bag: &Path, e: u64, out: &Path, frame_ms: u32) -> Result<usize> {
    plot::register_font();
    let rec = load(bag)?;
    let frames = rec.episode(e)?;
    let horizon = frames.last().map(|s| s.t).unwrap_or(0);
    let (w, h) = frame_size(rec.n);
    match out.extension().and_then(|x| x.to_str()) {
        Some("gif") => {
            let root = BitMapBackend::gif(out, (w, h), frame_ms.max(20))
                .map_err(|e| anyhow!("creating {}: {e}", out.display()))?
                .into_drawing_area();
            for ws in &frames {
                draw_frame(&root, rec.n, &rec.density, ws, horizon, &Marks::default())?;
                root.present().map_err(|e| anyhow!("writing {}: {e}", out.display()))?;
            }
        }
        Some("png") => {
            let cols = frames.len().clamp(1, 6);
            let rows = frames.len().div_ceil(cols);
            let root = BitMapBackend::new(out, (w * cols as u32, h * rows as u32)).into_drawing_area();
            root.fill(&WHITE).map_err(err)?;
            let panels = root.split_evenly((rows, cols));
            for (ws, panel) in frames.iter().zip(panels.iter()) {
                draw_frame(panel, rec.n, &rec.density, ws, horizon, &Marks::default())?;
            }
            root.present().map_err(|e| anyhow!("writing {}: {e}", out.display()))?;
        }
        _ => bail!("--out {}: give a .gif (animation) or .png (contact sheet) file", out.display()),
    }
    Ok(frames.len())
}

/// A snapshot of one moment of a behaviour report (gsg_core::behaviour::Moment) in the paper's
/// style: the drones it is about boxed, a star on an attacker that flees now, a captured one
/// crossed; `caption` is the title.
pub fn snapshot(m: &gsg_core::behaviour::Moment, caption: &str, out: &Path) -> Result<()> {
    plot::register_font();
    let n = m.density.len();
    if n == 0 || m.density.iter().any(|r| r.len() != n) {
        bail!("snapshot {}: the density map is not square", out.display());
    }
    let density: Vec<f64> = m.density.iter().flatten().copied().collect();
    let cell = |p: &[usize; 2]| Cell { row: p[0] as u16, col: p[1] as u16 };
    let ws = WorldState {
        episode: m.episode,
        t: m.t as u32 + 1,
        drones: m.drones.iter().map(cell).collect(),
        rangers: m.rangers.iter().map(cell).collect(),
        attackers: m.attackers.iter().map(cell).collect(),
        drone_comm: m.comm.iter().map(|&c| c as u8).collect(),
        attacker_status: m.status.iter().map(|&s| gsg_nodes::world::status_code(s)).collect(),
        ..WorldState::default()
    };
    let (w, h) = frame_size(n);
    let root = BitMapBackend::new(out, (w.max(560), h)).into_drawing_area();
    let marks =
        Marks { boxed: m.drones_of_note.clone(), stars: m.fleeing_now.clone(), title: Some(caption.to_string()) };
    draw_frame(&root, n, &density, &ws, 0, &marks)?;
    root.present().map_err(|e| anyhow!("writing {}: {e}", out.display()))?;
    Ok(())
}

/// Where the attackers were: for every recorded world state, each active or fleeing attacker's
/// cell counts one; drawn beside the density map (the paper's Fig. 6). Returns the counts.
pub fn attack_heatmap(bag: &Path, out: &Path) -> Result<Vec<f64>> {
    let rec = load(bag)?;
    let mut counts = vec![0.0; rec.n * rec.n];
    let mut seen = std::collections::BTreeSet::new();
    for ws in &rec.states {
        if !seen.insert((ws.episode, ws.t)) {
            continue;
        }
        for (i, c) in ws.attackers.iter().enumerate() {
            let present = ws.attacker_status.get(i).is_some_and(|&s| s <= AgentSensor::STATUS_FLEEING);
            if present && (c.row as usize) < rec.n && (c.col as usize) < rec.n {
                counts[c.row as usize * rec.n + c.col as usize] += 1.0;
            }
        }
    }
    let episodes = rec.states.iter().map(|s| s.episode).collect::<std::collections::BTreeSet<_>>().len();
    plot::heatmaps(
        out,
        &format!("attacker presence over {episodes} recorded episodes"),
        rec.n,
        &[("animal density".to_string(), rec.density.clone()), ("attacker-steps per cell".to_string(), counts.clone())],
    )?;
    Ok(counts)
}
