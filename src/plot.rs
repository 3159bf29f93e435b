//! Pictures: learning curves (PNG, plotters with a bundled font so it works on any machine).

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use plotters::prelude::*;
use plotters::style::FontStyle;

/// The colours of a chart's series (bars or lines), in order; repeated past the last.
/// Distinct up to 12 series (the scale plot's 4 grids x in-process and two team modes).
const SERIES: [RGBColor; 12] = [
    RGBColor(200, 40, 40),
    RGBColor(40, 90, 200),
    RGBColor(40, 150, 60),
    RGBColor(230, 140, 20),
    RGBColor(130, 60, 170),
    RGBColor(120, 120, 120),
    RGBColor(150, 90, 40),
    RGBColor(20, 20, 20),
    RGBColor(0, 170, 170),
    RGBColor(230, 80, 160),
    RGBColor(120, 150, 20),
    RGBColor(20, 40, 110),
];

/// A chart's line: its label and points.
pub type Series = (String, Vec<(f64, f64)>);

/// Reference lines (dashed): black and a mid grey.
const REFERENCE_SHADES: [RGBColor; 2] = [RGBColor(0, 0, 0), RGBColor(150, 150, 150)];

static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

pub(crate) fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bundled font is known to parse; a failure would only lose the labels.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// A line chart of `(x, y)` points with a moving average of `window` points on top.
pub fn learning_curve(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    points: &[(f64, f64)],
    window: usize,
) -> Result<()> {
    register_font();
    if points.is_empty() {
        return Err(anyhow!("no points to plot"));
    }
    let root = BitMapBackend::new(path, (900, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let (x0, x1) = (points[0].0, points.last().map(|p| p.0).unwrap_or(1.0).max(points[0].0 + 1.0));
    let (mut y0, mut y1) = points.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    if (y1 - y0).abs() < 1e-9 {
        y0 -= 1.0;
        y1 += 1.0;
    }
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    // At most about 3000 dots (the PNG stays small); the moving average uses every point.
    let stride = points.len().div_ceil(3000).max(1);
    chart
        .draw_series(
            points.iter().step_by(stride).map(|&(x, y)| Circle::new((x, y), 1, RGBColor(150, 170, 220).filled())),
        )
        .map_err(|e| anyhow!("{e}"))?
        .label("episode")
        .legend(|(x, y)| Circle::new((x, y), 3, RGBColor(150, 170, 220).filled()));
    let w = window.max(1);
    let avg: Vec<(f64, f64)> = (0..points.len())
        .map(|i| {
            let lo = i.saturating_sub(w - 1);
            let s: f64 = points[lo..=i].iter().map(|p| p.1).sum();
            (points[i].0, s / (i + 1 - lo) as f64)
        })
        .collect();
    chart
        .draw_series(LineSeries::new(avg, RGBColor(200, 40, 40).stroke_width(2)))
        .map_err(|e| anyhow!("{e}"))?
        .label(format!("moving average ({w} episodes)"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(200, 40, 40).stroke_width(2)));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    root.present().with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Panels of `n x n` maps side by side (first usually the density), each normalised to its own
/// maximum, darker = higher.
pub fn heatmaps(path: &Path, title: &str, n: usize, panels: &[(String, Vec<f64>)]) -> Result<()> {
    register_font();
    let k = panels.len().max(1);
    let cell = (240 / n.max(1)).max(4) as i32;
    let side = cell * n as i32;
    let (w, h) = ((side + 20) * k as i32 + 20, side + 90);
    let root = BitMapBackend::new(path, (w as u32, h as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    root.draw(&Text::new(title.to_string(), (20, 8), ("sans-serif", 20))).map_err(|e| anyhow!("{e}"))?;
    for (p, (name, values)) in panels.iter().enumerate() {
        let x0 = 20 + p as i32 * (side + 20);
        let y0 = 60;
        root.draw(&Text::new(name.clone(), (x0, 38), ("sans-serif", 15))).map_err(|e| anyhow!("{e}"))?;
        let max = values.iter().copied().fold(0.0, f64::max).max(1e-12);
        for (i, v) in values.iter().enumerate() {
            let (r, c) = ((i / n) as i32, (i % n) as i32);
            let t = (v / max).clamp(0.0, 1.0);
            let shade = (255.0 * (1.0 - t)) as u8;
            let colour =
                if p == 0 { RGBColor(shade, 255 - (t * 90.0) as u8, shade) } else { RGBColor(255, shade, shade) };
            root.draw(&Rectangle::new(
                [(x0 + c * cell, y0 + r * cell), (x0 + (c + 1) * cell, y0 + (r + 1) * cell)],
                colour.filled(),
            ))
            .map_err(|e| anyhow!("{e}"))?;
        }
        root.draw(&Rectangle::new([(x0, y0), (x0 + side, y0 + side)], BLACK.stroke_width(1)))
            .map_err(|e| anyhow!("{e}"))?;
    }
    root.present().with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Grouped bars: one group per label, one bar per series (`values[group][series]`, `None`: no
/// bar), with the standard deviation as a whisker. Values may be negative (bars hang from 0).
pub fn grouped_bars(
    path: &Path,
    title: &str,
    y_label: &str,
    groups: &[String],
    series: &[String],
    values: &[Vec<Option<(f64, f64)>>],
) -> Result<()> {
    register_font();
    let all: Vec<f64> = values.iter().flatten().flatten().flat_map(|&(m, s)| [m - s, m + s]).collect();
    let lo = all.iter().copied().fold(0.0, f64::min);
    let hi = all.iter().copied().fold(0.0, f64::max);
    let pad = (hi - lo).max(1.0) * 0.08;
    // Room below the lowest bar for the legend.
    let room = (hi - lo).max(1.0) * 0.3;
    let (w, h) = ((180 + 110 * groups.len() as u32).max(720), 560);
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let k = series.len().max(1) as f64;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(60)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..groups.len() as f64, (lo - room)..(hi + pad))
        .map_err(|e| anyhow!("{e}"))?;
    let labels = groups.to_vec();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(groups.len() * 2 + 1)
        .x_label_formatter(&|x| {
            let i = (*x - 0.5).round();
            if (x - 0.5 - i).abs() < 1e-6 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .y_desc(y_label)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    for (si, name) in series.iter().enumerate() {
        let colour = SERIES[si % SERIES.len()];
        let bars: Vec<(f64, f64, f64)> = values
            .iter()
            .enumerate()
            .filter_map(|(g, row)| row.get(si).copied().flatten().map(|(m, s)| (g as f64, m, s)))
            .collect();
        let width = 0.8 / k;
        chart
            .draw_series(bars.iter().map(|&(g, m, _)| {
                let x0 = g + 0.1 + si as f64 * width;
                Rectangle::new([(x0, 0.0), (x0 + width * 0.9, m)], colour.filled())
            }))
            .map_err(|e| anyhow!("{e}"))?
            .label(name.clone())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], colour.filled()));
        chart
            .draw_series(bars.iter().map(|&(g, m, s)| {
                let x = g + 0.1 + si as f64 * width + width * 0.45;
                PathElement::new(vec![(x, m - s), (x, m + s)], BLACK.stroke_width(1))
            }))
            .map_err(|e| anyhow!("{e}"))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerLeft)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    root.present().with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// One matrix of [`matrices`]: a title, row and column labels, `values[i][j]`.
pub struct MatrixPanel {
    pub title: String,
    pub rows: Vec<String>,
    pub cols: Vec<String>,
    pub values: Vec<Vec<f64>>,
}

/// Labelled matrix heatmaps stacked top to bottom (cross-play): each cell annotated, coloured
/// from the panel's lowest value (red) to its highest (white); NaN cells grey.
pub fn matrices(path: &Path, title: &str, panels: &[MatrixPanel]) -> Result<()> {
    register_font();
    let (cw, ch, left) = (104i32, 34i32, 150i32);
    let ncols = panels.iter().map(|p| p.cols.len()).max().unwrap_or(1) as i32;
    let heights: Vec<i32> = panels.iter().map(|p| 60 + ch * p.rows.len() as i32).collect();
    let (w, h) = ((left + cw * ncols + 20).max(420), 40 + heights.iter().sum::<i32>());
    let root = BitMapBackend::new(path, (w as u32, h as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    root.draw(&Text::new(title.to_string(), (12, 8), ("sans-serif", 18))).map_err(|e| anyhow!("{e}"))?;
    let mut y0 = 40;
    for (p, ph) in panels.iter().zip(&heights) {
        root.draw(&Text::new(p.title.clone(), (12, y0 + 4), ("sans-serif", 15))).map_err(|e| anyhow!("{e}"))?;
        let top = y0 + 52;
        let finite: Vec<f64> = p.values.iter().flatten().copied().filter(|v| v.is_finite()).collect();
        let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        for (j, c) in p.cols.iter().enumerate() {
            root.draw(&Text::new(c.clone(), (left + j as i32 * cw + 4, top - 20), ("sans-serif", 13)))
                .map_err(|e| anyhow!("{e}"))?;
        }
        for (i, r) in p.rows.iter().enumerate() {
            let y = top + i as i32 * ch;
            root.draw(&Text::new(r.clone(), (12, y + 9), ("sans-serif", 13))).map_err(|e| anyhow!("{e}"))?;
            for (j, v) in p.values.get(i).map(Vec::as_slice).unwrap_or(&[]).iter().enumerate() {
                let x = left + j as i32 * cw;
                let colour = if v.is_finite() {
                    let t = if hi > lo { (hi - v) / (hi - lo) } else { 0.0 };
                    let shade = (255.0 * (1.0 - 0.75 * t)) as u8;
                    RGBColor(255, shade, shade)
                } else {
                    RGBColor(200, 200, 200)
                };
                root.draw(&Rectangle::new([(x, y), (x + cw - 2, y + ch - 2)], colour.filled()))
                    .map_err(|e| anyhow!("{e}"))?;
                let label = if v.is_finite() { format!("{v:.2}") } else { "-".into() };
                root.draw(&Text::new(label, (x + 22, y + 9), ("sans-serif", 13))).map_err(|e| anyhow!("{e}"))?;
            }
        }
        y0 += ph;
    }
    root.present().with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Several moving-average curves on one chart (learning curves side by side): each series is
/// `(label, points)`, smoothed over `window` points.
pub fn curves(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
    window: usize,
) -> Result<()> {
    curves_with_references(path, [title, x_label, y_label], (series, window), &[], SeriesLabelPosition::LowerRight)
}

/// [`curves`] (`labels`: title, x and y; `smoothed`: the series and their window) plus
/// unsmoothed reference lines (e.g. a cost model), dashed in grey shades, and the legend where
/// the chart leaves room for it.
pub fn curves_with_references(
    path: &Path,
    labels: [&str; 3],
    smoothed: (&[Series], usize),
    references: &[Series],
    legend: SeriesLabelPosition,
) -> Result<()> {
    let ([title, x_label, y_label], (series, window)) = (labels, smoothed);
    register_font();
    let w = window.max(1);
    let smooth: Vec<(String, Vec<(f64, f64)>)> = series
        .iter()
        .map(|(name, pts)| {
            let avg = (0..pts.len())
                .map(|i| {
                    let lo = i.saturating_sub(w - 1);
                    (pts[i].0, pts[lo..=i].iter().map(|p| p.1).sum::<f64>() / (i + 1 - lo) as f64)
                })
                .collect();
            (name.clone(), avg)
        })
        .collect();
    let all: Vec<(f64, f64)> = smooth.iter().chain(references).flat_map(|(_, p)| p.iter().copied()).collect();
    if all.is_empty() {
        return Err(anyhow!("no points to plot"));
    }
    let (x0, x1) = all.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (mut y0, mut y1) = all.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    if (y1 - y0).abs() < 1e-9 {
        y0 -= 1.0;
        y1 += 1.0;
    }
    let pad = (y1 - y0) * 0.05;
    let root = BitMapBackend::new(path, (960, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1.max(x0 + 1.0), (y0 - pad)..(y1 + pad))
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(if w > 1 { format!("{y_label} (moving average, {w})") } else { y_label.to_string() })
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    for (k, (name, pts)) in smooth.into_iter().enumerate() {
        let c = SERIES[k % SERIES.len()];
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(|e| anyhow!("{e}"))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    for (k, (name, pts)) in references.iter().enumerate() {
        let c = REFERENCE_SHADES[k % REFERENCE_SHADES.len()];
        chart
            .draw_series(DashedLineSeries::new(pts.clone(), 8, 5, c.stroke_width(2)))
            .map_err(|e| anyhow!("{e}"))?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 8, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .position(legend)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    root.present().with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
