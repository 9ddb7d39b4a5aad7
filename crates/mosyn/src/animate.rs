//! Animated stick figures: takes' world joint positions drawn frame by frame with plotters (front and side views,
//! a ground plane, a camera that follows each body) and encoded as a looping GIF with the `gif` crate.
//!
//! Every figure is drawn in a fixed palette (a 6x6x6 colour cube and 39 greys), so frames need no colour
//! quantisation. After the first, a frame stores only the rectangle that changed, with the pixels that did not
//! change transparent (they compress to almost nothing). Frames are drawn and LZW-compressed in parallel, a chunk
//! at a time, and written in order to a temporary file that is renamed into place (a failed render leaves no
//! GIF behind).

use std::io::BufWriter;
use std::path::Path;

use anyhow::{Context, Result, bail};
use mosyn_data::{Heading, Reference, Take, Vertical};
use ndarray::{Array3, ArrayView3};
use plotters::prelude::*;
use rayon::prelude::*;

use crate::plot::ensure_font;

/// A camera direction, orthographic, along the data's horizontal axes (`--views front,side`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum View {
    /// Looking along the second horizontal axis (for Y-up data: from +Z, x to the right).
    Front,
    /// Looking along the first horizontal axis (for Y-up data: from +X, -z to the right).
    Side,
}

impl View {
    /// The view's name on the command line and in captions.
    pub fn name(self) -> &'static str {
        match self {
            View::Front => "front",
            View::Side => "side",
        }
    }
}

/// One body in the animation: a row of the figure.
#[derive(Debug, Clone)]
pub struct Actor {
    /// The row's label (a file name, "ground truth", "prediction 1").
    pub label: String,
    /// World joint positions `(frames, joints, 3)`.
    pub positions: Array3<f64>,
    /// The parent of each joint (`None` for a root).
    pub parents: Vec<Option<usize>>,
    /// Joint names (for telling left from right).
    pub names: Vec<String>,
    /// Frames per second of `positions`.
    pub fps: f64,
    /// The data's vertical.
    pub up: Vertical,
    /// The joint the camera follows (the body root).
    pub root: usize,
    /// A second label from a frame on (`(25, "predicted")`): before it the row reads "context".
    pub after: Option<(usize, String)>,
}

impl Actor {
    /// The actor of a take with a skeleton: its world positions by forward kinematics, and the vertical and the
    /// body root of `heading` (a run's), else fitted to the take itself (`+Y` and joint 0 where that fails).
    pub fn of_take(take: &Take, label: impl Into<String>, heading: Option<Heading>) -> Result<Actor> {
        let positions = take.positions()?;
        Ok(Actor::of_positions(take, positions, label, heading))
    }

    /// As [`Actor::of_take`], for positions already computed from `take`'s layout.
    pub fn of_positions(
        take: &Take,
        positions: Array3<f64>,
        label: impl Into<String>,
        heading: Option<Heading>,
    ) -> Actor {
        let heading = heading
            .or_else(|| Heading::fit(&take.layout, &[take], Reference::Root).ok())
            .unwrap_or(Heading {
                up: Vertical::Y_UP,
                joint: 0,
                point: Reference::Root,
                level: false,
                compand_steps: false,
            });
        Actor {
            label: label.into(),
            positions,
            parents: take.layout.parents().unwrap_or_default(),
            names: take.layout.joint_names(),
            fps: take.fps,
            up: heading.up,
            root: heading.joint,
            after: None,
        }
    }
}

/// What an animation came out as.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Animation {
    /// Frames in the GIF.
    pub frames: usize,
    /// The GIF's frame rate (frames of the takes shown per second).
    pub fps: f64,
    /// Width and height in pixels.
    pub size: (u32, u32),
}

/// The highest frame rate a GIF plays at: its delays are in hundredths of a second, and players slow down
/// delays under 2.
pub const MAX_GIF_FPS: f64 = 50.0;

/// A frame rate as text: whole rates without decimals (`30`), others with two (`33.33`).
pub fn rate_text(fps: f64) -> String {
    if (fps - fps.round()).abs() < 1e-9 { format!("{}", fps.round()) } else { format!("{fps:.2}") }
}

/// Pixels of one view of one actor.
const CELL: (u32, u32) = (300, 330);
/// Pixels of the title strip on top.
const TITLE_H: u32 = 28;

/// Colours as palette entries of the 6-level cube (`0, 51, ..., 255` per channel).
const WHITE: RGBColor = RGBColor(255, 255, 255);
const GROUND: RGBColor = RGBColor(153, 153, 153);
const TICK: RGBColor = RGBColor(204, 204, 204);
const LEFT: RGBColor = RGBColor(0, 102, 204);
const RIGHT: RGBColor = RGBColor(204, 51, 0);
const MIDDLE: RGBColor = RGBColor(51, 51, 51);
const PREDICTED: RGBColor = RGBColor(204, 0, 0);

/// Greys after the cube in the palette.
const GREYS: u32 = 39;
/// The palette index of "unchanged since the last frame".
const TRANSPARENT: u8 = 255;

/// The fixed palette: the colour cube (index `36 r + 6 g + b`, levels of 51), then [`GREYS`] greys, then the
/// transparent entry.
fn palette() -> Vec<u8> {
    let mut p = Vec::with_capacity(768);
    for r in 0..6u8 {
        for g in 0..6u8 {
            for b in 0..6u8 {
                p.extend([r * 51, g * 51, b * 51]);
            }
        }
    }
    for i in 0..GREYS {
        let v = u8::try_from(i * 255 / (GREYS - 1)).unwrap_or(255);
        p.extend([v, v, v]);
    }
    p.extend([255, 0, 255]);
    p
}

/// The palette index nearest to an RGB pixel: a grey ramp for (nearly) grey pixels such as anti-aliased text,
/// the cube otherwise.
fn index_of(r: u8, g: u8, b: u8) -> u8 {
    let (lo, hi) = (r.min(g).min(b), r.max(g).max(b));
    let q = |c: u8| (u32::from(c) * 5 + 127) / 255;
    if hi - lo < 12 {
        // The nearer of the ramp's grey and the cube's (the cube's greys are drawing colours).
        let v = (u32::from(r) + u32::from(g) + u32::from(b)) / 3;
        let ramp = (v * (GREYS - 1) + 127) / 255;
        let (cube, ramp_v) = (q(u8::try_from(v).unwrap_or(255)), ramp * 255 / (GREYS - 1));
        return if (51 * cube).abs_diff(v) <= ramp_v.abs_diff(v) {
            u8::try_from(43 * cube).unwrap_or(0)
        } else {
            216 + u8::try_from(ramp).unwrap_or(0)
        };
    }
    u8::try_from(36 * q(r) + 6 * q(g) + q(b)).unwrap_or(0)
}

/// Frame `cur` as a GIF frame over `prev` (the picture shown before it): the rectangle where they differ, with
/// the pixels that did not change transparent; a 1x1 transparent frame where nothing changed.
fn delta_frame(prev: Option<&[u8]>, cur: Vec<u8>, (w, h): (u16, u16)) -> gif::Frame<'static> {
    let Some(prev) = prev else { return gif::Frame::from_indexed_pixels(w, h, cur, None) };
    let (wu, hu) = (usize::from(w), usize::from(h));
    let (mut x0, mut y0, mut x1, mut y1) = (wu, hu, 0, 0);
    for y in 0..hu {
        let (a, b) = (&prev[y * wu..(y + 1) * wu], &cur[y * wu..(y + 1) * wu]);
        if a == b {
            continue;
        }
        let first = a.iter().zip(b).position(|(p, q)| p != q).unwrap_or(0);
        let last = wu - 1 - a.iter().rev().zip(b.iter().rev()).position(|(p, q)| p != q).unwrap_or(0);
        (x0, x1, y0, y1) = (x0.min(first), x1.max(last), y0.min(y), y);
    }
    if x0 > x1 {
        return gif::Frame::from_indexed_pixels(1, 1, vec![TRANSPARENT], Some(TRANSPARENT));
    }
    let mut px = Vec::with_capacity((x1 - x0 + 1) * (y1 - y0 + 1));
    for y in y0..=y1 {
        for x in x0..=x1 {
            let i = y * wu + x;
            px.push(if cur[i] == prev[i] { TRANSPARENT } else { cur[i] });
        }
    }
    let size = |v: usize| u16::try_from(v).unwrap_or(u16::MAX);
    let mut f = gif::Frame::from_indexed_pixels(size(x1 - x0 + 1), size(y1 - y0 + 1), px, Some(TRANSPARENT));
    (f.left, f.top) = (size(x0), size(y0));
    f
}

/// Frames drawn, compressed and written per chunk (bounds the memory a long take needs).
const CHUNK: usize = 32;

/// How a joint's bone is coloured: left limbs, right limbs, the rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    Left,
    Right,
    Middle,
}

/// A joint is on a side when swapping its side mark for the other's names another joint (`lfemur` / `rfemur`,
/// `LeftArm` / `RightArm`, `Foot_L` / `Foot_R`): `lowerback` has no `rowerback`, so it stays in the middle.
fn sides(names: &[String]) -> Vec<Side> {
    let lower: Vec<String> = names.iter().map(|n| n.to_ascii_lowercase()).collect();
    let has = |n: &str| lower.iter().any(|m| m == n);
    let swaps = |n: &str, from: &str, to: &str| -> bool {
        let cands = [
            n.strip_prefix(&format!("{from}eft")).map(|r| format!("{to}ight{r}")),
            n.strip_prefix(from).map(|r| format!("{to}{r}")),
            n.strip_suffix(&format!("_{from}")).map(|r| format!("{r}_{to}")),
            n.strip_suffix(&format!(".{from}")).map(|r| format!("{r}.{to}")),
            n.strip_suffix(from).map(|r| format!("{r}{to}")),
        ];
        cands.into_iter().flatten().any(|c| c != n && has(&c))
    };
    let swaps_right = |n: &str| -> bool {
        n.strip_prefix("right").is_some_and(|r| has(&format!("left{r}")))
            || n.contains("right") && has(&n.replacen("right", "left", 1))
            || swaps(n, "r", "l")
    };
    lower
        .iter()
        .map(|n| {
            if n.contains("left") && has(&n.replacen("left", "right", 1)) || swaps(n, "l", "r") {
                Side::Left
            } else if swaps_right(n) {
                Side::Right
            } else {
                Side::Middle
            }
        })
        .collect()
}

/// An actor's projections: per view, every frame's joints as (across, up) in world units, the camera's
/// position across, and the floor.
struct Projected {
    /// `[view][frame][joint]` -> (across, height above the floor).
    points: Vec<Vec<Vec<(f64, f64)>>>,
    /// `[view][frame]`: the root across (where the camera looks).
    camera: Vec<Vec<f64>>,
    bones: Vec<(usize, usize, Side)>,
    head: Option<usize>,
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// The floor (the median over frames of the lowest joint's height) and the body's height (the median of the
/// highest joint over the floor).
fn floor_and_height(p: ArrayView3<'_, f64>, up: [f64; 3]) -> (f64, f64) {
    let (t, j, _) = p.dim();
    let h = |f: usize, k: usize| dot([p[[f, k, 0]], p[[f, k, 1]], p[[f, k, 2]]], up);
    let low: Vec<f64> = (0..t).map(|f| (0..j).map(|k| h(f, k)).fold(f64::INFINITY, f64::min)).collect();
    let high: Vec<f64> = (0..t).map(|f| (0..j).map(|k| h(f, k)).fold(f64::NEG_INFINITY, f64::max)).collect();
    let floor = median(low);
    (floor, median(high) - floor)
}

fn project(a: &Actor, views: &[View]) -> Result<(Projected, f64)> {
    let (t, j, c) = a.positions.dim();
    if c != 3 || j == 0 || t == 0 {
        bail!(
            "{}: positions must be (frames, joints, 3) with frames and joints, got {:?}",
            a.label,
            (t, j, c)
        );
    }
    if a.parents.len() != j || a.root >= j {
        bail!("{}: {} parents and root {} for {j} joints", a.label, a.parents.len(), a.root);
    }
    if let Some(bad) = a.positions.iter().find(|v| !v.is_finite()) {
        bail!("{}: a joint position is not finite ({bad})", a.label);
    }
    let up = a.up.unit();
    let [ha, hb] = a.up.horizontal();
    let unit = |i: usize| {
        let mut e = [0.0; 3];
        e[i] = 1.0;
        e
    };
    let (floor, height) = floor_and_height(a.positions.view(), up);
    let p = &a.positions;
    let mut points = Vec::new();
    let mut camera = Vec::new();
    for v in views {
        // The camera looks along -forward from the forward axis' positive side; right = forward' x up.
        let look = match v {
            View::Front => unit(hb),
            View::Side => unit(ha),
        };
        let right = cross([-look[0], -look[1], -look[2]], up);
        let at = |f: usize, k: usize| [p[[f, k, 0]], p[[f, k, 1]], p[[f, k, 2]]];
        points.push(
            (0..t)
                .map(|f| (0..j).map(|k| (dot(at(f, k), right), dot(at(f, k), up) - floor)).collect())
                .collect(),
        );
        camera.push((0..t).map(|f| dot(at(f, a.root), right)).collect());
    }
    let side = sides(&a.names);
    let bones = a
        .parents
        .iter()
        .enumerate()
        .filter_map(|(k, &q)| {
            q.filter(|&q| q < j).map(|q| (k, q, side.get(k).copied().unwrap_or(Side::Middle)))
        })
        .collect();
    let head = mosyn_data::root::head_joint(&a.names).filter(|&h| h < j);
    Ok((Projected { points, camera, bones, head }, height))
}

/// The frame of an actor shown at time `s` seconds: the nearest, held at the last once its take has ended.
fn frame_at(a: &Actor, s: f64) -> usize {
    let n = a.positions.dim().0;
    ((s * a.fps).round().max(0.0) as usize).min(n - 1)
}

/// Renders `actors` (one row each, every row in step: the same time in every frame) in `views` (columns) to a
/// looping GIF at `path`. The GIF plays in real time at `fps` (default: the first actor's frame rate), every
/// `ceil(fps / 50)`-th frame (a GIF shows at most [`MAX_GIF_FPS`]); it lasts as long as the longest take, and a
/// shorter one holds its last pose.
pub fn animate(
    path: &Path,
    title: &str,
    actors: &[Actor],
    views: &[View],
    fps: Option<f64>,
) -> Result<Animation> {
    if actors.is_empty() || views.is_empty() {
        bail!("{}: an animation needs at least one take and one view", path.display());
    }
    let rate = fps.unwrap_or(actors[0].fps);
    if !(rate.is_finite() && rate > 0.0) {
        bail!("{}: the frame rate must be positive, got {rate}", path.display());
    }
    let stride = (rate / MAX_GIF_FPS).ceil().max(1.0);
    let gif_fps = rate / stride;
    // With a frame rate given, every take plays at it; otherwise each at its own.
    let actors: Vec<Actor> =
        actors.iter().map(|a| Actor { fps: fps.unwrap_or(a.fps), ..a.clone() }).collect();
    let duration =
        actors.iter().map(|a| (a.positions.dim().0.saturating_sub(1)) as f64 / a.fps).fold(0.0, f64::max);
    let frames = (duration * gif_fps + 1e-9).floor() as usize + 1;
    let mut projected = Vec::new();
    let mut body = 0.0f64;
    for a in &actors {
        let (p, h) = project(a, views)?;
        body = body.max(h);
        projected.push(p);
    }
    let body = if body > 0.0 { body } else { 1.0 };
    let (w, h) = (CELL.0 * views.len() as u32, TITLE_H + CELL.1 * actors.len() as u32);
    let (gw, gh) = (
        u16::try_from(w).context("the animation is too wide for a GIF")?,
        u16::try_from(h).context("the animation is too tall for a GIF (too many takes)")?,
    );
    ensure_font();
    // Delays from the exact times, so that they add up to real time (30 frames/s: 3, 4, 3, 3, 4, 3 ...).
    let cs = |i: usize| (i as f64 * 100.0 / gif_fps).round() as i64;
    let draw = |i: usize| -> Result<Vec<u8>> {
        let rgb = draw_frame((w, h), title, i as f64 / gif_fps, &actors, &projected, views, body)?;
        Ok(rgb.chunks_exact(3).map(|c| index_of(c[0], c[1], c[2])).collect())
    };
    let write = |tmp: &Path| -> Result<()> {
        let file = std::fs::File::create(tmp)?;
        let mut enc = gif::Encoder::new(BufWriter::new(file), gw, gh, &palette())?;
        enc.set_repeat(gif::Repeat::Infinite)?;
        let mut last: Option<Vec<u8>> = None;
        for start in (0..frames).step_by(CHUNK) {
            let ids: Vec<usize> = (start..(start + CHUNK).min(frames)).collect();
            let pictures: Vec<Vec<u8>> = ids.par_iter().map(|&i| draw(i)).collect::<Result<_>>()?;
            let encoded: Vec<gif::Frame<'static>> = (0..ids.len())
                .into_par_iter()
                .map(|k| {
                    let prev = if k == 0 { last.as_deref() } else { Some(pictures[k - 1].as_slice()) };
                    let mut f = delta_frame(prev, pictures[k].clone(), (gw, gh));
                    let i = ids[k];
                    f.delay = u16::try_from((cs(i + 1) - cs(i)).max(1)).unwrap_or(u16::MAX);
                    f.dispose = gif::DisposalMethod::Keep;
                    f.make_lzw_pre_encoded();
                    f
                })
                .collect();
            for f in &encoded {
                enc.write_lzw_pre_encoded_frame(f)?;
            }
            last = pictures.into_iter().last();
        }
        enc.into_inner()?.into_inner().map_err(|e| e.into_error())?;
        Ok(())
    };
    // The one atomic writer (synced, renamed over `path`, the temporary file removed on failure).
    mosyn_data::replace_atomic(path, |tmp| write(tmp).map_err(|e| std::io::Error::other(format!("{e:#}"))))
        .with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(Animation { frames, fps: gif_fps, size: (w, h) })
}

/// One frame as RGB bytes.
#[allow(clippy::too_many_arguments)]
fn draw_frame(
    (w, h): (u32, u32),
    title: &str,
    s: f64,
    actors: &[Actor],
    projected: &[Projected],
    views: &[View],
    body: f64,
) -> Result<Vec<u8>> {
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let err = |e: DrawingAreaErrorKind<_>| anyhow::anyhow!("drawing a frame: {e}");
        root.fill(&WHITE).map_err(err)?;
        root.draw(&Text::new(
            format!("{title}   t = {s:.2} s"),
            (8, 6),
            ("sans-serif", 16).into_font().color(&BLACK),
        ))
        .map_err(err)?;
        let (cw, ch) = (f64::from(CELL.0), f64::from(CELL.1));
        // World units to pixels: the body's height is 70% of a cell.
        let scale = 0.7 * ch / body;
        let spacing = 0.5 * body;
        for (row, (a, p)) in actors.iter().zip(projected).enumerate() {
            let f = frame_at(a, s);
            let top = f64::from(TITLE_H) + ch * row as f64;
            let floor_y = top + 0.86 * ch;
            for (col, v) in views.iter().enumerate() {
                let left = cw * col as f64;
                let cam = p.camera[col][f];
                let to_px = |(x, y): (f64, f64)| -> (i32, i32) {
                    (
                        (left + 0.5 * cw + scale * (x - cam)).round() as i32,
                        (floor_y - scale * y).round() as i32,
                    )
                };
                // The ground: a line, and ticks fixed in the world that pass by as the body moves.
                let (x0, x1) = (left as i32 + 4, (left + cw) as i32 - 4);
                root.draw(&PathElement::new(
                    vec![(x0, floor_y as i32), (x1, floor_y as i32)],
                    GROUND.stroke_width(2),
                ))
                .map_err(err)?;
                let half = 0.5 * cw / scale;
                let first = ((cam - half) / spacing).ceil() as i64;
                let last = ((cam + half) / spacing).floor() as i64;
                for k in first..=last {
                    let (x, y) = to_px((k as f64 * spacing, 0.0));
                    if x > x0 && x < x1 {
                        root.draw(&PathElement::new(vec![(x, y), (x - 10, y + 14)], TICK.stroke_width(2)))
                            .map_err(err)?;
                    }
                }
                for &(j, q, side) in &p.bones {
                    let colour = match side {
                        Side::Left => LEFT,
                        Side::Right => RIGHT,
                        Side::Middle => MIDDLE,
                    };
                    let (a_px, b_px) = (to_px(p.points[col][f][j]), to_px(p.points[col][f][q]));
                    root.draw(&PathElement::new(vec![a_px, b_px], colour.stroke_width(3))).map_err(err)?;
                }
                if let Some(hd) = p.head {
                    let (x, y) = to_px(p.points[col][f][hd]);
                    let r = (0.05 * body * scale).round() as i32;
                    root.draw(&Circle::new((x, y - r / 2), r, MIDDLE.stroke_width(2))).map_err(err)?;
                }
                let label =
                    if col == 0 { format!("{} ({})", a.label, v.name()) } else { v.name().to_string() };
                root.draw(&Text::new(
                    label,
                    (left as i32 + 8, top as i32 + 6),
                    ("sans-serif", 14).into_font().color(&BLACK),
                ))
                .map_err(err)?;
                if let Some((from, what)) = a.after.as_ref().filter(|_| col == 0) {
                    let (text, colour) =
                        if f >= *from { (what.as_str(), PREDICTED) } else { ("context", MIDDLE) };
                    root.draw(&Text::new(
                        text,
                        (left as i32 + 8, top as i32 + 24),
                        ("sans-serif", 14).into_font().color(&colour),
                    ))
                    .map_err(err)?;
                }
            }
        }
        root.present().map_err(err)?;
    }
    Ok(buf)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sides_come_from_mirrored_names() {
        let names: Vec<String> =
            ["root", "lfemur", "rfemur", "lowerback", "LeftArm", "RightArm", "Foot_L", "Foot_R", "Head"]
                .iter()
                .map(|s| s.to_string())
                .collect();
        use Side::*;
        assert_eq!(sides(&names), vec![Middle, Left, Right, Middle, Left, Right, Left, Right, Middle]);
    }

    #[test]
    fn the_palette_holds_every_drawing_colour_exactly() {
        let p = palette();
        assert_eq!(p.len(), 768);
        assert_eq!(&p[3 * usize::from(TRANSPARENT)..], &[255, 0, 255], "the last entry is never drawn");
        for c in [WHITE, GROUND, TICK, LEFT, RIGHT, MIDDLE, PREDICTED, BLACK] {
            let i = usize::from(index_of(c.0, c.1, c.2));
            assert_eq!(&p[3 * i..3 * i + 3], &[c.0, c.1, c.2], "{c:?}");
        }
    }
}
