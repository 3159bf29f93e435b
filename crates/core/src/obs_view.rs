//! What a patrol network sees of the 9-channel observation (`obs.rs`): the paper's full grid, or
//! for large parks an agent-centred crop beside a pooled picture of the whole park, so the input
//! does not grow as `9 N^2` per agent (issue 12; beyond the paper, which uses the full grid).
//!
//! `Crop { radius: r }`, side `W = 2r + 1`, `19 x W x W` floats:
//! - channels 0-8: the 9 observation channels in the `W x W` window centred on the agent's own
//!   cell (channel 0's one-hot); cells outside the park are 0;
//! - channel 9: 1 where the window lies inside the park;
//! - channels 10-18: the 9 channels pooled over the whole park onto `W x W` blocks (block
//!   `(I, J)` covers rows `floor(I N / W) .. floor((I + 1) N / W)` and the same columns):
//!   channels 0-6 (positions, detections, comms) summed, 7-8 (visited density, visit counts)
//!   averaged.
//!
//! The projection is a pure function of the full observation, so training, evaluation and the
//! distributed agents (which all build the full observation) see the same input.

use serde::{Deserialize, Serialize};

use crate::obs::CHANNELS;
// Smallest side a view may have: the patrol network's two unpadded 3x3 convolutions.
use crate::scenario::MIN_GRID as MIN_SIDE;

/// The network's view of an observation. `Full` is the paper's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ObsView {
    /// The full `9 x N x N` observation.
    #[default]
    Full,
    /// A `(2 radius + 1)`-cell window around the agent plus the park pooled to the same side.
    Crop { radius: usize },
}

/// Channels of a crop view: 9 cropped, the in-park mask, 9 pooled.
pub const CROP_CHANNELS: usize = 2 * CHANNELS + 1;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ObsViewError {
    #[error("crop radius {radius} gives a {side}x{side} window; it must be at least {MIN_SIDE} cells (radius >= 2)")]
    TooSmall { radius: usize, side: usize },
    #[error("crop radius {radius} gives a {side}x{side} window, larger than the {grid}x{grid} park; use the full view")]
    LargerThanPark { radius: usize, side: usize, grid: usize },
}

impl ObsView {
    pub fn is_full(&self) -> bool {
        *self == ObsView::Full
    }

    /// Checks the view against a park of side `grid`.
    pub fn validate(&self, grid: usize) -> Result<(), ObsViewError> {
        match *self {
            ObsView::Full => Ok(()),
            ObsView::Crop { radius } => {
                let side = radius.saturating_mul(2).saturating_add(1);
                if side < MIN_SIDE {
                    Err(ObsViewError::TooSmall { radius, side })
                } else if side > grid {
                    Err(ObsViewError::LargerThanPark { radius, side, grid })
                } else {
                    Ok(())
                }
            }
        }
    }

    /// Input channels of the network.
    pub fn channels(&self) -> usize {
        match self {
            ObsView::Full => CHANNELS,
            ObsView::Crop { .. } => CROP_CHANNELS,
        }
    }

    /// Input side of the network on a park of side `grid`.
    pub fn side(&self, grid: usize) -> usize {
        match *self {
            ObsView::Full => grid,
            ObsView::Crop { radius } => 2 * radius + 1,
        }
    }

    /// Floats per viewed observation.
    pub fn len(&self, grid: usize) -> usize {
        let s = self.side(grid);
        self.channels() * s * s
    }

    /// In words, for logs and tables.
    pub fn describe(&self) -> String {
        match *self {
            ObsView::Full => "full".into(),
            ObsView::Crop { radius } => format!("crop radius {radius}"),
        }
    }

    /// Writes the view of one full observation (`9 N^2` floats of a park of side `grid`) into
    /// `out` (`self.len(grid)` floats). Panics on wrong lengths (a programming error, not input).
    pub fn project(&self, grid: usize, full: &[f32], out: &mut [f32]) {
        let n2 = grid * grid;
        assert_eq!(full.len(), CHANNELS * n2, "full observation size");
        assert_eq!(out.len(), self.len(grid), "viewed observation size");
        let ObsView::Crop { radius } = *self else {
            out.copy_from_slice(full);
            return;
        };
        let w = 2 * radius + 1;
        let w2 = w * w;
        out.fill(0.0);
        // The own cell: channel 0's one-hot (the first cell if it is missing).
        let me = full[..n2].iter().position(|&v| v > 0.0).unwrap_or(0);
        let (mr, mc) = ((me / grid) as isize, (me % grid) as isize);
        let r = radius as isize;
        for i in 0..w {
            let row = mr - r + i as isize;
            if row < 0 || row >= grid as isize {
                continue;
            }
            for j in 0..w {
                let col = mc - r + j as isize;
                if col < 0 || col >= grid as isize {
                    continue;
                }
                let c = row as usize * grid + col as usize;
                for ch in 0..CHANNELS {
                    out[ch * w2 + i * w + j] = full[ch * n2 + c];
                }
                out[CHANNELS * w2 + i * w + j] = 1.0;
            }
        }
        let bounds = |k: usize| (k * grid / w, (k + 1) * grid / w);
        let pooled = &mut out[(CHANNELS + 1) * w2..];
        for bi in 0..w {
            let (r0, r1) = bounds(bi);
            for bj in 0..w {
                let (c0, c1) = bounds(bj);
                let area = ((r1 - r0) * (c1 - c0)).max(1) as f32;
                for ch in 0..CHANNELS {
                    let plane = &full[ch * n2..(ch + 1) * n2];
                    let mut sum = 0.0f32;
                    for row in r0..r1 {
                        sum += plane[row * grid + c0..row * grid + c1].iter().sum::<f32>();
                    }
                    pooled[ch * w2 + bi * w + bj] = if ch >= 7 { sum / area } else { sum };
                }
            }
        }
    }

    /// [`ObsView::project`] for a batch of full observations, appended to `out`.
    pub fn project_batch(&self, grid: usize, full: &[f32], out: &mut Vec<f32>) {
        let per = CHANNELS * grid * grid;
        let len = self.len(grid);
        out.clear();
        if per == 0 {
            return;
        }
        let b = full.len() / per;
        out.resize(b * len, 0.0);
        for k in 0..b {
            self.project(grid, &full[k * per..(k + 1) * per], &mut out[k * len..(k + 1) * len]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn full_with(grid: usize, me: usize, set: &[(usize, usize, f32)]) -> Vec<f32> {
        let n2 = grid * grid;
        let mut v = vec![0.0; CHANNELS * n2];
        v[me] = 1.0;
        for &(ch, c, x) in set {
            v[ch * n2 + c] = x;
        }
        v
    }

    #[test]
    fn the_full_view_is_the_observation() {
        let v = full_with(6, 7, &[(3, 20, 2.0), (8, 35, 0.5)]);
        let mut out = vec![9.0; ObsView::Full.len(6)];
        ObsView::Full.project(6, &v, &mut out);
        assert_eq!(out, v);
        assert!(ObsView::Full.validate(5).is_ok());
        assert_eq!(ObsView::Full.channels(), 9);
    }

    #[test]
    fn a_crop_is_centred_on_the_agent_and_masks_the_outside() {
        let (grid, radius) = (10, 2);
        let view = ObsView::Crop { radius };
        let w = 5;
        let w2 = w * w;
        // The agent in the corner (0, 0): a ranger at (1, 2) in channel 3, a density far away.
        let v = full_with(grid, 0, &[(3, 12, 1.0), (7, 99, 0.7)]);
        let mut out = vec![0.0; view.len(grid)];
        view.project(grid, &v, &mut out);
        assert_eq!(out.len(), 19 * 25);
        // Own cell at the window's centre (2, 2); the ranger 1 row down and 2 columns right.
        assert_eq!(out[2 * w + 2], 1.0);
        assert_eq!(out[3 * w2 + 3 * w + 4], 1.0);
        // The far density is outside the window.
        assert_eq!(out[7 * w2..8 * w2].iter().sum::<f32>(), 0.0);
        // Mask: rows and columns 0-1 of the window are outside the park.
        let mask = &out[9 * w2..10 * w2];
        assert_eq!(mask.iter().sum::<f32>(), 9.0);
        assert_eq!(mask[w + 1], 0.0);
        assert_eq!(mask[2 * w + 2], 1.0);
        // Pooled: 10 rows over 5 blocks of 2; the ranger at (1, 2) is in block (0, 1), summed.
        let pooled = &out[10 * w2..];
        assert_eq!(pooled[3 * w2 + 1], 1.0);
        assert_eq!(pooled[3 * w2..4 * w2].iter().sum::<f32>(), 1.0);
        // The density at (9, 9) in block (4, 4), averaged over its 4 cells.
        assert!((pooled[7 * w2 + 4 * w + 4] - 0.7 / 4.0).abs() < 1e-6);
        // The own position, pooled, counts once.
        assert_eq!(pooled[..w2].iter().sum::<f32>(), 1.0);
    }

    #[test]
    fn pooling_covers_every_cell_once_on_uneven_blocks() {
        // 13 cells over 7 blocks: some blocks 1 wide, some 2; every cell counted once.
        let (grid, view) = (13, ObsView::Crop { radius: 3 });
        let n2 = grid * grid;
        let mut v = vec![0.0; CHANNELS * n2];
        v[0] = 1.0;
        for c in 0..n2 {
            v[2 * n2 + c] = 1.0 + c as f32;
        }
        let mut out = vec![0.0; view.len(grid)];
        view.project(grid, &v, &mut out);
        let w2 = 49;
        let total: f32 = out[(10 + 2) * w2..(10 + 3) * w2].iter().sum();
        assert_eq!(total, (1..=n2).map(|x| x as f32).sum::<f32>());
    }

    #[test]
    fn bad_radii_are_named() {
        assert!(matches!(ObsView::Crop { radius: 1 }.validate(10), Err(ObsViewError::TooSmall { side: 3, .. })));
        assert!(matches!(ObsView::Crop { radius: 5 }.validate(10), Err(ObsViewError::LargerThanPark { side: 11, .. })));
        assert!(ObsView::Crop { radius: 5 }.validate(11).is_ok());
        assert!(ObsView::Crop { radius: usize::MAX }.validate(10).is_err());
    }

    #[test]
    fn files_name_the_view() {
        let crop: ObsView = serde_json::from_str(r#"{"kind":"crop","radius":4}"#).unwrap();
        assert_eq!(crop, ObsView::Crop { radius: 4 });
        assert_eq!(serde_json::to_string(&ObsView::Full).unwrap(), r#"{"kind":"full"}"#);
        assert!(serde_json::from_str::<ObsView>(r#"{"kind":"crop","radius":4,"extra":1}"#).is_err());
    }

    #[test]
    fn batches_project_each_block() {
        let (grid, view) = (8, ObsView::Crop { radius: 2 });
        let a = full_with(grid, 9, &[(4, 9, 1.0)]);
        let b = full_with(grid, 63, &[(5, 62, 1.0)]);
        let mut both = a.clone();
        both.extend_from_slice(&b);
        let mut out = Vec::new();
        view.project_batch(grid, &both, &mut out);
        let len = view.len(grid);
        let mut one = vec![0.0; len];
        view.project(grid, &a, &mut one);
        assert_eq!(&out[..len], &one[..]);
        view.project(grid, &b, &mut one);
        assert_eq!(&out[len..], &one[..]);
    }
}
