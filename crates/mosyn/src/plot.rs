//! PNG figures drawn with plotters: panels of channel traces over time (a decomposition: the original, then every
//! band; samples: one panel each), line charts (training curves, error against horizon) and stick-figure
//! filmstrips. Every figure is written to a temporary file and renamed.

use std::path::Path;
use std::sync::Once;

use anyhow::{Context, Result, bail};
use ndarray::{ArrayView2, ArrayView3};
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

/// The bundled font (DejaVu Sans Mono; its licence is in `assets/`), so figures need no system fonts.
static FONT: &[u8] = include_bytes!("../assets/DejaVuSansMono.ttf");

pub(crate) fn ensure_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bundled font is a valid TTF; if registration ever failed, text would be missing, not wrong.
        let _ = register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Band names in the documented order: base first, then textures coarse to fine.
pub fn band_title(i: usize, k: usize) -> String {
    match (i, k) {
        (_, 1) => "band 0 (the signal itself, k = 1)".to_string(),
        (0, _) => "band 0: base X^s = U_k".to_string(),
        (i, _) => format!("band {i}: texture X^{i} = U_{} - U_{}", k - i, k - i + 1),
    }
}

/// One panel of a figure: a caption and a `T x D` signal.
pub struct Panel<'a> {
    /// The caption.
    pub caption: String,
    /// The signal.
    pub data: ArrayView2<'a, f64>,
}

/// A figure of panels stacked vertically, each drawing the same channels over time.
pub struct Figure<'a> {
    /// Title on top.
    pub title: String,
    /// Frames per second (x axis in seconds).
    pub fps: f64,
    /// The panels.
    pub panels: Vec<Panel<'a>>,
    /// Columns to draw.
    pub channels: &'a [usize],
    /// A name for every column (legend of the first panel).
    pub names: &'a [String],
}

/// The band figure: the original on top, then every band of `bands` (`(K, T, D)`).
pub fn band_panels<'a>(original: ArrayView2<'a, f64>, bands: ArrayView3<'a, f64>) -> Vec<Panel<'a>> {
    let k = bands.dim().0;
    let mut panels = vec![Panel { caption: "original".into(), data: original }];
    for b in 0..k {
        panels.push(Panel { caption: band_title(b, k), data: bands.index_axis_move(ndarray::Axis(0), b) });
    }
    panels
}

/// Draws `fig` into a PNG at `path`, written to a temporary file first and then renamed.
pub fn plot(path: &Path, fig: &Figure<'_>) -> Result<()> {
    let Some(first) = fig.panels.first() else { bail!("a figure needs at least one panel") };
    let dims = first.data.ncols();
    if let Some(&c) = fig.channels.iter().find(|&&c| c >= dims) {
        bail!("channel {c} does not exist: the signal has {dims} channels (0..{})", dims.saturating_sub(1));
    }
    write_png(path, |tmp| draw(tmp, fig))
}

/// Runs `draw` on a temporary file beside `path`, then renames it to `path` (no half-written figure is left).
fn write_png(path: &Path, draw: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    ensure_font();
    let tmp = path.with_file_name(format!(
        ".{}.tmp-{}.png",
        path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        std::process::id()
    ));
    match draw(&tmp).and_then(|()| {
        std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot write", path.display()))
    }) {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// A named line of `(x, y)` points.
pub type Series = (String, Vec<(f64, f64)>);

/// One panel of line charts: a caption, the axes' names and its series.
pub struct Chart {
    /// Caption above the panel.
    pub caption: String,
    /// X axis name.
    pub x_desc: String,
    /// Y axis name.
    pub y_desc: String,
    /// The lines (non-finite points are left out).
    pub series: Vec<Series>,
}

/// Line charts stacked vertically into a PNG at `path` (training curves, error against horizon).
pub fn curves(path: &Path, title: &str, charts: &[Chart]) -> Result<()> {
    if charts.is_empty() {
        bail!("a figure needs at least one chart");
    }
    write_png(path, |file| {
        let height = 60 + 320 * u32::try_from(charts.len()).unwrap_or(1);
        let root = BitMapBackend::new(file, (1000, height)).into_drawing_area();
        let err = |e: DrawingAreaErrorKind<_>| anyhow::anyhow!("drawing {}: {e}", file.display());
        root.fill(&WHITE).map_err(err)?;
        let root = root.titled(title, ("sans-serif", 22)).map_err(err)?;
        for (area, c) in root.split_evenly((charts.len(), 1)).iter().zip(charts) {
            let pts =
                || c.series.iter().flat_map(|s| s.1.iter()).filter(|p| p.0.is_finite() && p.1.is_finite());
            let (mut x0, mut x1, mut y0, mut y1) =
                (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
            for &(x, y) in pts() {
                (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
            }
            if x1.partial_cmp(&x0) != Some(std::cmp::Ordering::Greater) {
                (x0, x1) = (0.0, 1.0);
            }
            if y1.partial_cmp(&y0) != Some(std::cmp::Ordering::Greater) {
                (y0, y1) = (y0.min(0.0) - 1.0, y1.max(0.0) + 1.0);
            }
            let pad = 0.05 * (y1 - y0);
            let mut chart = ChartBuilder::on(area)
                .caption(&c.caption, ("sans-serif", 16))
                .margin(10)
                .x_label_area_size(36)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc(c.x_desc.as_str())
                .y_desc(c.y_desc.as_str())
                .light_line_style(WHITE.mix(0.0))
                .draw()
                .map_err(err)?;
            for (i, (label, points)) in c.series.iter().enumerate() {
                let colour = COLOURS[i % COLOURS.len()];
                let dashed = i >= COLOURS.len();
                let line = points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite());
                let style = colour.stroke_width(if dashed { 1 } else { 2 });
                chart
                    .draw_series(LineSeries::new(line, style))
                    .map_err(err)?
                    .label(label.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK.mix(0.3))
                .draw()
                .map_err(err)?;
        }
        root.present().map_err(err)?;
        Ok(())
    })
}

/// Stick figures: for every strip (a caption and world positions `(T, J, 3)`), `frames` poses evenly spaced in
/// time side by side, seen from the front (x across, y up), bones from `parents`; the same scale for all.
pub fn filmstrip(
    path: &Path,
    title: &str,
    strips: &[(String, ndarray::Array3<f64>)],
    parents: &[Option<usize>],
    frames: usize,
) -> Result<()> {
    if strips.is_empty() || frames == 0 {
        bail!("a filmstrip needs at least one strip and one frame");
    }
    // Every pose centred on its root's x; one scale from the tallest extent.
    let (mut span, mut ylo, mut yhi) = (0.0f64, f64::INFINITY, f64::NEG_INFINITY);
    for (_, p) in strips {
        for t in 0..p.dim().0 {
            let cx = p[[t, 0, 0]];
            for j in 0..p.dim().1 {
                span = span.max((p[[t, j, 0]] - cx).abs());
                ylo = ylo.min(p[[t, j, 1]]);
                yhi = yhi.max(p[[t, j, 1]]);
            }
        }
    }
    if yhi.partial_cmp(&ylo) != Some(std::cmp::Ordering::Greater) || !span.is_finite() {
        bail!("{title}: the poses have no extent");
    }
    let cell = (1.2 * (2.0 * span).max(yhi - ylo)).max(1e-9);
    write_png(path, |file| {
        let (w, h) = (170 * frames as u32, 60 + 220 * strips.len() as u32);
        let root = BitMapBackend::new(file, (w.max(400), h)).into_drawing_area();
        let err = |e: DrawingAreaErrorKind<_>| anyhow::anyhow!("drawing {}: {e}", file.display());
        root.fill(&WHITE).map_err(err)?;
        let root = root.titled(title, ("sans-serif", 22)).map_err(err)?;
        for (row, (caption, p)) in root.split_evenly((strips.len(), 1)).iter().zip(strips) {
            let x_end = cell * frames as f64;
            let mut chart = ChartBuilder::on(row)
                .caption(caption, ("sans-serif", 15))
                .margin(6)
                .build_cartesian_2d(0.0..x_end, (ylo - 0.1 * cell)..(ylo + 0.9 * cell))
                .map_err(err)?;
            let t_max = p.dim().0.saturating_sub(1);
            for k in 0..frames {
                let t = if frames == 1 { 0 } else { k * t_max / (frames - 1) };
                let (ox, cx) = (cell * (k as f64 + 0.5), p[[t, 0, 0]]);
                let colour = COLOURS[k % 2];
                let bones = parents.iter().enumerate().filter_map(|(j, &par)| par.map(|q| (j, q)));
                chart
                    .draw_series(bones.map(|(j, q)| {
                        PathElement::new(
                            vec![
                                (ox + p[[t, j, 0]] - cx, p[[t, j, 1]]),
                                (ox + p[[t, q, 0]] - cx, p[[t, q, 1]]),
                            ],
                            colour.stroke_width(2),
                        )
                    }))
                    .map_err(err)?;
            }
        }
        root.present().map_err(err)?;
        Ok(())
    })
}

fn draw(file: &Path, fig: &Figure<'_>) -> Result<()> {
    let fps = fig.fps;
    let panel_h = 220u32;
    let height = 60 + panel_h * u32::try_from(fig.panels.len()).unwrap_or(1);
    let root = BitMapBackend::new(file, (1200, height)).into_drawing_area();
    let err = |e: DrawingAreaErrorKind<_>| anyhow::anyhow!("drawing {}: {e}", file.display());
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(&fig.title, ("sans-serif", 22)).map_err(err)?;
    let areas = root.split_evenly((fig.panels.len(), 1));
    let frames_max = fig.panels.iter().map(|p| p.data.nrows()).max().unwrap_or(2);
    let t_end = (frames_max.max(2) - 1) as f64 / fps;
    for (p, (area, panel)) in areas.iter().zip(&fig.panels).enumerate() {
        let data = panel.data;
        let frames = data.nrows();
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for &c in fig.channels {
            for t in 0..frames {
                lo = lo.min(data[[t, c]]);
                hi = hi.max(data[[t, c]]);
            }
        }
        if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
            lo -= 1.0;
            hi += 1.0;
        }
        let pad = 0.05 * (hi - lo);
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.caption, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
            .map_err(err)?;
        chart.configure_mesh().x_desc("seconds").light_line_style(WHITE.mix(0.0)).draw().map_err(err)?;
        for (i, &c) in fig.channels.iter().enumerate() {
            let colour = COLOURS[i % COLOURS.len()];
            let series = chart
                .draw_series(LineSeries::new(
                    (0..frames).map(|t| (t as f64 / fps, data[[t, c]])),
                    colour.stroke_width(2),
                ))
                .map_err(err)?;
            if p == 0 {
                let label = fig.names.get(c).cloned().unwrap_or_else(|| format!("channel {c}"));
                series.label(label).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                });
            }
        }
        if p == 0 {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK.mix(0.3))
                .draw()
                .map_err(err)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}
