//! The simulated counterparts of the paper's Figs. 6-11, drawn as PNG and SVG with plotters.
//!
//! `aeroscrew figures` flies what each figure needs (a whole mission, its twin without wrench
//! coupling, a long search, the corner experiment, a campaign); `aeroscrew fly --plots` draws
//! Figs. 6-10 for the one flight it flew. Time-series figures shade the mission states as the
//! paper does, with a legend naming them. Text is drawn with the bundled DejaVu Sans, so no system
//! font is needed. Every file is written under a temporary name and renamed into place.

use crate::args::{FiguresArgs, ScenarioArgs};
use crate::fly::{EXIT_BAD_INPUT, load_config};
use crate::output::write_atomic;
use crate::signals::{Segment, desired_contact_force, first_entry, fresh, last_in, segments};
use aeroscrew_onboard::MissionState;
use aeroscrew_onboard::mission::search::PlateBounds;
use aeroscrew_onboard::mission::{SearchParams, SearchPattern};
use aeroscrew_sim::campaign::{Scenario, quantile};
use aeroscrew_sim::flight::{FlightLog, LogSample};
use aeroscrew_sim::{FlightResult, FlightSpec, Outcome, SimConfig, fly};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use rayon::prelude::*;
use std::error::Error;
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Font family every text uses; DejaVu Sans is registered under this name.
const FONT: &str = "sans-serif";
const DEJAVU_SANS: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// Width of every time-series figure, px; the legend column on its right, px.
const WIDTH: u32 = 1400;
const LEGEND_W: u32 = 270;

/// Colours of the x, y and z components (the paper's blue, red, yellow, darkened to read on the
/// state bands), the force sensor's green and the confidence purple.
const C_X: RGBColor = RGBColor(31, 119, 180);
const C_Y: RGBColor = RGBColor(214, 39, 40);
const C_Z: RGBColor = RGBColor(230, 145, 0);
const C_TRUTH: RGBColor = RGBColor(44, 160, 44);
const C_ALPHA: RGBColor = RGBColor(128, 60, 170);
const C_GREY: RGBColor = RGBColor(110, 110, 110);

/// Fig. 10's bands: Search Pattern light grey, Hole Test dark grey.
const C_SEARCH_GREY: RGBColor = RGBColor(222, 222, 222);
const C_HOLE_TEST_GREY: RGBColor = RGBColor(160, 160, 160);

/// Most points drawn per line: two per pixel column is all a 1400 px figure can show, and it
/// keeps the SVG small.
const MAX_POINTS: usize = 3000;

/// Offsets of the TCP y and z in Fig. 6's top plot, m ("with an offset for better visibility").
const OFFSET_Y: f64 = 0.1;
const OFFSET_Z: f64 = -0.1;

/// Light band colour and legend name of each mission state.
fn state_style(s: MissionState) -> (RGBColor, &'static str) {
    match s {
        MissionState::TrajectoryTracking => (RGBColor(236, 236, 236), "Trajectory Tracking"),
        MissionState::Contact => (RGBColor(255, 240, 170), "Contact"),
        MissionState::SearchPattern => (RGBColor(200, 222, 245), "Search Pattern"),
        MissionState::HoleTest => (RGBColor(253, 205, 160), "Hole Test"),
        MissionState::Screwing => (RGBColor(200, 235, 195), "Screwing"),
        MissionState::Detaching => (RGBColor(225, 210, 240), "Detaching"),
    }
}

/// What drawing a figure can fail with (the backend's error, boxed).
type DrawResult = Result<(), Box<dyn Error>>;

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A figure or its file could not be made.
#[derive(Debug)]
pub struct FigureError {
    /// The file being written.
    pub path: PathBuf,
    /// Why.
    pub message: String,
}

impl fmt::Display for FigureError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "cannot write `{}`: {}",
            self.path.display(),
            self.message
        )
    }
}

impl Error for FigureError {}

/// One figure, drawable on any plotters backend.
trait Figure {
    /// File stem: `fig6` gives `fig6.png` and `fig6.svg`.
    fn name(&self) -> &'static str;
    /// Size, px.
    fn size(&self) -> (u32, u32);
    /// Draw on a white root area of [`Figure::size`].
    fn draw<DB>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static;
}

/// Register the bundled font once per process (plotters keeps a global font table).
fn register_fonts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType file checked in with the sources; a failure here would
        // show as missing text, which the figure tests catch.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, DEJAVU_SANS);
    });
}

/// Draw `fig` into `dir` as PNG and SVG; returns both paths.
fn save(dir: &Path, fig: &impl Figure) -> Result<Vec<PathBuf>, FigureError> {
    register_fonts();
    let png = dir.join(format!("{}.png", fig.name()));
    let svg = dir.join(format!("{}.svg", fig.name()));
    let err = |path: &Path, e: &dyn fmt::Display| FigureError {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    std::fs::create_dir_all(dir).map_err(|e| err(dir, &e))?;
    // The bitmap backend picks the encoder from the extension, so the temporary name keeps it.
    let tmp = dir.join(format!(".{}.tmp{}.png", fig.name(), std::process::id()));
    let drawn = (|| -> DrawResult {
        let root = BitMapBackend::new(&tmp, fig.size()).into_drawing_area();
        root.fill(&WHITE)?;
        fig.draw(&root)?;
        root.present()?;
        Ok(())
    })()
    .map_err(|e| err(&png, &e))
    .and_then(|()| {
        // On disk before it takes the final name, as `write_atomic` does for the SVG.
        std::fs::File::open(&tmp)
            .and_then(|f| f.sync_all())
            .and_then(|()| std::fs::rename(&tmp, &png))
            .map_err(|e| err(&png, &e))
    });
    if let Err(e) = drawn {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    let mut text = String::new();
    (|| -> DrawResult {
        let root = SVGBackend::with_string(&mut text, fig.size()).into_drawing_area();
        root.fill(&WHITE)?;
        fig.draw(&root)?;
        root.present()?;
        Ok(())
    })()
    .map_err(|e| err(&svg, &e))?;
    write_atomic(&svg, text.as_bytes()).map_err(|e| err(&svg, &e))?;
    Ok(vec![png, svg])
}

// ---------------------------------------------------------------------------------------------
// Data helpers.

/// Every `k`-th sample so that at most [`MAX_POINTS`] remain (the last one always kept).
fn thin(samples: &[LogSample]) -> impl Iterator<Item = &LogSample> + Clone {
    let k = samples.len().div_ceil(MAX_POINTS).max(1);
    let n = samples.len();
    samples
        .iter()
        .enumerate()
        .filter(move |(i, _)| i % k == 0 || *i + 1 == n)
        .map(|(_, s)| s)
}

/// (t - t0, f(sample)) runs, split where `f` is `None` so that no line bridges a gap.
fn runs(
    samples: &[LogSample],
    t0: f64,
    f: impl Fn(&LogSample) -> Option<f64>,
) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for s in thin(samples) {
        match f(s).filter(|v| v.is_finite()) {
            Some(v) => out
                .last_mut()
                .expect("never empty")
                .push((s.onboard.t - t0, v)),
            None => {
                if !out.last().expect("never empty").is_empty() {
                    out.push(Vec::new());
                }
            }
        }
    }
    out.retain(|r| !r.is_empty());
    out
}

/// `f` through a first-order low-pass of time constant `tau` s, as one thinned run.
fn lowpass_run(
    samples: &[LogSample],
    t0: f64,
    tau: f64,
    f: impl Fn(&LogSample) -> f64,
) -> Vec<Vec<(f64, f64)>> {
    let mut y: Option<(f64, f64)> = None;
    let filtered: Vec<(f64, f64)> = samples
        .iter()
        .map(|s| {
            let (t, v) = (s.onboard.t, f(s));
            let out = match y {
                Some((tp, yp)) if v.is_finite() => yp + (1.0 - (-(t - tp) / tau).exp()) * (v - yp),
                Some((_, yp)) => yp,
                None => v,
            };
            y = Some((t, out));
            (t - t0, out)
        })
        .collect();
    let k = filtered.len().div_ceil(MAX_POINTS).max(1);
    let n = filtered.len();
    vec![
        filtered
            .into_iter()
            .enumerate()
            .filter(|(i, _)| i % k == 0 || *i + 1 == n)
            .map(|(_, p)| p)
            .collect(),
    ]
}

/// A y range covering `values` with 6 % margins, at least `min_span` wide.
fn y_range<'a>(values: impl IntoIterator<Item = &'a Vec<(f64, f64)>>, min_span: f64) -> Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for run in values {
        for &(_, y) in run {
            lo = lo.min(y);
            hi = hi.max(y);
        }
    }
    if !lo.is_finite() {
        return -min_span / 2.0..min_span / 2.0;
    }
    let mid = 0.5 * (lo + hi);
    let half = (0.5 * (hi - lo)).max(0.5 * min_span) * 1.06;
    mid - half..mid + half
}

/// From the first to the last sample, the start rounded down to a whole second (the log starts
/// one motion-capture latency after the flight does).
fn time_range(samples: &[LogSample], t0: f64) -> Range<f64> {
    match (samples.first(), samples.last()) {
        (Some(a), Some(b)) if b.onboard.t > a.onboard.t => {
            (a.onboard.t - t0).floor()..b.onboard.t - t0
        }
        _ => 0.0..1.0,
    }
}

/// The samples with `t0 + range.start <= t <= t0 + range.end`.
fn window(samples: &[LogSample], t0: f64, range: &Range<f64>) -> Vec<LogSample> {
    samples
        .iter()
        .filter(|s| s.onboard.t - t0 >= range.start && s.onboard.t - t0 <= range.end)
        .copied()
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Drawing helpers.

/// How a legend entry is drawn.
#[derive(Clone, Copy)]
enum Glyph {
    Line(RGBColor),
    Thin(RGBColor),
    Dashed(RGBColor),
    Band(RGBColor),
    Dot(RGBColor),
    Ring(RGBColor),
    Cross(RGBColor),
    Triangle(RGBColor),
}

fn entry(label: impl Into<String>, glyph: Glyph) -> (String, Glyph) {
    (label.into(), glyph)
}

fn draw_glyph<DB>(area: &DrawingArea<DB, Shift>, g: Glyph, x: i32, y: i32) -> DrawResult
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    match g {
        Glyph::Line(c) => area.draw(&PathElement::new(
            vec![(x, y), (x + 34, y)],
            c.stroke_width(3),
        ))?,
        Glyph::Thin(c) => area.draw(&PathElement::new(
            vec![(x, y), (x + 34, y)],
            c.stroke_width(1),
        ))?,
        Glyph::Dashed(c) => {
            for k in 0..3 {
                let x0 = x + k * 13;
                area.draw(&PathElement::new(
                    vec![(x0, y), (x0 + 8, y)],
                    c.stroke_width(3),
                ))?;
            }
        }
        Glyph::Band(c) => {
            area.draw(&Rectangle::new([(x, y - 9), (x + 34, y + 9)], c.filled()))?;
            area.draw(&Rectangle::new(
                [(x, y - 9), (x + 34, y + 9)],
                C_GREY.stroke_width(1),
            ))?;
        }
        Glyph::Dot(c) => area.draw(&Circle::new((x + 17, y), 7, c.filled()))?,
        Glyph::Ring(c) => area.draw(&Circle::new((x + 17, y), 8, c.stroke_width(2)))?,
        Glyph::Cross(c) => area.draw(&Cross::new((x + 17, y), 7, c.stroke_width(3)))?,
        Glyph::Triangle(c) => area.draw(&TriangleMarker::new((x + 17, y), 9, c.stroke_width(2)))?,
    }
    Ok(())
}

/// Legend text: left aligned, vertically centred on its glyph.
fn label_style() -> TextStyle<'static> {
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    TextStyle::from((FONT, 19).into_font()).pos(Pos::new(HPos::Left, VPos::Center))
}

/// A vertical legend in its own column, beside the plot it explains.
fn legend_column<DB>(area: &DrawingArea<DB, Shift>, entries: &[(String, Glyph)]) -> DrawResult
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let font = label_style();
    for (i, (label, g)) in entries.iter().enumerate() {
        let y = 28 + 30 * i as i32;
        draw_glyph(area, *g, 10, y)?;
        area.draw(&Text::new(label.clone(), (54, y), font.clone()))?;
    }
    Ok(())
}

/// A horizontal legend row (the mission states, above the plots).
fn legend_row<DB>(area: &DrawingArea<DB, Shift>, entries: &[(String, Glyph)]) -> DrawResult
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let font = label_style();
    let (_, h) = area.dim_in_pixel();
    let y = h as i32 / 2;
    let mut x = 100;
    for (label, g) in entries {
        draw_glyph(area, *g, x, y)?;
        area.draw(&Text::new(label.clone(), (x + 42, y), font.clone()))?;
        let (w, _) = area.estimate_text_size(label, &font)?;
        x += 42 + w as i32 + 28;
    }
    Ok(())
}

fn state_entries(states: &[MissionState]) -> Vec<(String, Glyph)> {
    states
        .iter()
        .map(|s| {
            let (c, name) = state_style(*s);
            entry(name, Glyph::Band(c))
        })
        .collect()
}

/// States that occur in `segs`, in the order of Fig. 4.
fn states_in(segs: &[Segment]) -> Vec<MissionState> {
    MissionState::ALL
        .into_iter()
        .filter(|s| segs.iter().any(|g| g.state == *s))
        .collect()
}

/// Title, then the state legend row, then the rest.
fn frame<DB>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    states: &[(String, Glyph)],
) -> Result<DrawingArea<DB, Shift>, Box<dyn Error>>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let body = root.titled(title, (FONT, 26))?;
    if states.is_empty() {
        return Ok(body);
    }
    let (row, rest) = body.split_vertically(44);
    legend_row(&row, states)?;
    Ok(rest)
}

/// A time (or other x) chart on `area`, the mesh not yet drawn.
fn chart<'a, DB>(
    area: &'a DrawingArea<DB, Shift>,
    x: Range<f64>,
    y: Range<f64>,
    x_label_area: u32,
) -> Result<Chart<'a, DB>, Box<dyn Error>>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    Ok(ChartBuilder::on(area)
        .margin_top(8)
        .margin_right(12)
        .margin_left(6)
        .margin_bottom(4)
        .x_label_area_size(x_label_area)
        .y_label_area_size(100)
        .build_cartesian_2d(x, y)?)
}

/// Axis numbers without trailing zeros or a negative zero ("10", "0.025", "-0.1").
fn tick(v: &f64) -> String {
    let t = format!("{v:.4}");
    let t = t.trim_end_matches('0').trim_end_matches('.');
    if t == "-0" || t.is_empty() {
        "0".into()
    } else {
        t.into()
    }
}

fn mesh<DB>(c: &mut Chart<'_, DB>, x_desc: Option<&str>, y_desc: &str) -> DrawResult
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let mut m = c.configure_mesh();
    m.light_line_style(RGBAColor(0, 0, 0, 0.06))
        .bold_line_style(RGBAColor(0, 0, 0, 0.15))
        .label_style((FONT, 18))
        .axis_desc_style((FONT, 20))
        .y_desc(y_desc)
        .y_labels(6)
        .x_labels(12)
        .x_label_formatter(&tick)
        .y_label_formatter(&tick);
    if let Some(d) = x_desc {
        m.x_desc(d);
    }
    m.draw()?;
    Ok(())
}

/// Shade the state bands over the whole y range.
fn bands<DB>(
    c: &mut Chart<'_, DB>,
    segs: &[Segment],
    t0: f64,
    colour: impl Fn(MissionState) -> Option<RGBColor>,
) -> DrawResult
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let xr = c.x_range();
    let yr = c.y_range();
    let rects: Vec<_> = segs
        .iter()
        .filter_map(|s| {
            let col = colour(s.state)?;
            let a = (s.t0 - t0).max(xr.start);
            let b = (s.t1 - t0).min(xr.end);
            (b > a).then(|| Rectangle::new([(a, yr.start), (b, yr.end)], col.filled()))
        })
        .collect();
    c.draw_series(rects)?;
    Ok(())
}

/// Clip the segment `a`-`b` to the rectangle `x` by `y` (Liang-Barsky); `None` if outside.
fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    x: &Range<f64>,
    y: &Range<f64>,
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    for (p, q) in [
        (-dx, a.0 - x.start),
        (dx, x.end - a.0),
        (-dy, a.1 - y.start),
        (dy, y.end - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    (t0 <= t1).then_some((
        (a.0 + t0 * dx, a.1 + t0 * dy),
        (a.0 + t1 * dx, a.1 + t1 * dy),
    ))
}

/// Cut a polyline into pieces the bitmap backend strokes cleanly: clipped to the plot (plotters
/// does not clip), without repeated pixels (a zero-length segment has no direction), and split
/// at turns sharper than 150 deg (plotters miters every joint, and a near reversal of a noisy
/// signal or of a search ray would draw a long spike).
fn stroke_pieces<DB>(c: &Chart<'_, DB>, run: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>>
where
    DB: DrawingBackend,
{
    let (xr, yr) = (c.x_range(), c.y_range());
    let mut clipped: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    for w in run.windows(2) {
        match clip_segment(w[0], w[1], &xr, &yr) {
            Some((a, b)) => {
                if cur.last() != Some(&a) {
                    if cur.len() > 1 {
                        clipped.push(std::mem::take(&mut cur));
                    }
                    cur.clear();
                    cur.push(a);
                }
                cur.push(b);
            }
            None => {
                if cur.len() > 1 {
                    clipped.push(std::mem::take(&mut cur));
                }
                cur.clear();
            }
        }
    }
    if cur.len() > 1 {
        clipped.push(cur);
    }
    if run.len() == 1 && xr.contains(&run[0].0) && yr.contains(&run[0].1) {
        clipped.push(run.to_vec());
    }
    let mut out = Vec::new();
    for piece in clipped {
        let mut px: Vec<(i32, i32)> = Vec::new();
        let mut pts: Vec<(f64, f64)> = Vec::new();
        for p in piece {
            let q = c.backend_coord(&p);
            if px.last() == Some(&q) {
                continue;
            }
            if let [.., a, b] = px[..] {
                let (ux, uy) = (f64::from(b.0 - a.0), f64::from(b.1 - a.1));
                let (vx, vy) = (f64::from(q.0 - b.0), f64::from(q.1 - b.1));
                let cos = (ux * vx + uy * vy) / (ux.hypot(uy) * vx.hypot(vy));
                if cos < -0.866 {
                    let last = *pts.last().expect("two points");
                    out.push(std::mem::replace(&mut pts, vec![last]));
                    px = vec![b];
                }
            }
            px.push(q);
            pts.push(p);
        }
        if !pts.is_empty() {
            out.push(pts);
        }
    }
    out
}

fn lines<DB>(c: &mut Chart<'_, DB>, runs: &[Vec<(f64, f64)>], style: ShapeStyle) -> DrawResult
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    for r in runs {
        for piece in stroke_pieces(c, r) {
            c.draw_series(LineSeries::new(piece, style))?;
        }
    }
    Ok(())
}

fn dashed<DB>(c: &mut Chart<'_, DB>, runs: &[Vec<(f64, f64)>], style: ShapeStyle) -> DrawResult
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    for r in runs {
        for piece in stroke_pieces(c, r) {
            c.draw_series(DashedLineSeries::new(piece, 9, 6, style))?;
        }
    }
    Ok(())
}

fn hline<DB>(c: &mut Chart<'_, DB>, y: f64, style: ShapeStyle) -> DrawResult
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let xr = c.x_range();
    dashed(c, &[vec![(xr.start, y), (xr.end, y)]], style)
}

fn vline<DB>(c: &mut Chart<'_, DB>, x: f64, style: ShapeStyle) -> DrawResult
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let yr = c.y_range();
    dashed(c, &[vec![(x, yr.start), (x, yr.end)]], style)
}

/// Rows for `n` stacked plots, each with a legend column; the bottom row gets the x axis title.
fn rows<DB>(
    area: &DrawingArea<DB, Shift>,
    n: usize,
) -> Vec<(DrawingArea<DB, Shift>, DrawingArea<DB, Shift>)>
where
    DB: DrawingBackend,
{
    let (w, _) = area.dim_in_pixel();
    area.split_evenly((n, 1))
        .into_iter()
        .map(|r| r.split_horizontally(w.saturating_sub(LEGEND_W)))
        .collect()
}

fn x_label_area(i: usize, n: usize) -> u32 {
    if i + 1 == n { 62 } else { 36 }
}

// ---------------------------------------------------------------------------------------------
// Fig. 6: TCP position, estimated forces, estimated torques.

struct Fig6<'a> {
    r: &'a FlightResult,
    log: &'a FlightLog,
    cfg: &'a SimConfig,
}

impl Figure for Fig6<'_> {
    fn name(&self) -> &'static str {
        "fig6"
    }
    fn size(&self) -> (u32, u32) {
        (WIDTH, 1150)
    }
    fn draw<DB>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static,
    {
        let s = &self.log.samples;
        let segs = segments(s);
        let body = frame(
            root,
            &format!(
                "Fig. 6 (simulated): TCP position, estimated forces and torques; seed {}, {}",
                self.r.seed,
                self.r.outcome.as_str()
            ),
            &state_entries(&states_in(&segs)),
        )?;
        let rows = rows(&body, 3);
        let xr = time_range(s, 0.0);
        let x_desc = Some("time [s]");

        // Position in H, y and z offset.
        let est = [
            runs(s, 0.0, |v| Some(v.onboard.p_ht.x)),
            runs(s, 0.0, |v| Some(v.onboard.p_ht.y + OFFSET_Y)),
            runs(s, 0.0, |v| Some(v.onboard.p_ht.z + OFFSET_Z)),
        ];
        let des = [
            runs(s, 0.0, |v| Some(v.onboard.p_ht_des.x)),
            runs(s, 0.0, |v| Some(v.onboard.p_ht_des.y + OFFSET_Y)),
            runs(s, 0.0, |v| Some(v.onboard.p_ht_des.z + OFFSET_Z)),
        ];
        let yr = y_range(est.iter().chain(des.iter()).flatten(), 0.1);
        let (plot, leg) = &rows[0];
        let mut c = chart(plot, xr.clone(), yr, x_label_area(0, 3))?;
        bands(&mut c, &segs, 0.0, |st| Some(state_style(st).0))?;
        mesh(&mut c, None, "TCP position in H [m]")?;
        for (k, col) in [C_X, C_Y, C_Z].into_iter().enumerate() {
            dashed(&mut c, &des[k], col.stroke_width(2))?;
            lines(&mut c, &est[k], col.stroke_width(2))?;
        }
        legend_column(
            leg,
            &[
                entry("x", Glyph::Line(C_X)),
                entry(format!("y {OFFSET_Y:+} m"), Glyph::Line(C_Y)),
                entry(format!("z {OFFSET_Z:+} m"), Glyph::Line(C_Z)),
                entry("desired", Glyph::Dashed(C_GREY)),
                entry("estimated", Glyph::Line(C_GREY)),
            ],
        )?;

        // Estimated external force in H, desired contact force, force-sensor truth.
        let f = [
            runs(s, 0.0, |v| Some(v.onboard.f_ext_w.x)),
            runs(s, 0.0, |v| Some(v.onboard.f_ext_w.y)),
            runs(s, 0.0, |v| Some(v.onboard.f_ext_w.z)),
        ];
        let f_des = runs(s, 0.0, |v| desired_contact_force(v.state, self.cfg));
        let f_true = runs(s, 0.0, |v| Some(v.truth.normal_force));
        // The impact at first touch is a spike of the true force some ten times the contact
        // force; it is clipped (and its peak named) so the 2 N tracking stays readable.
        let mut yr = y_range(f.iter().chain([&f_des]).flatten(), 1.0);
        let truth: Vec<f64> = f_true.iter().flatten().map(|p| p.1).collect();
        let peak = truth.iter().copied().fold(0.0, f64::max);
        if let Some(q) = quantile(&truth, 0.995) {
            yr.end = yr.end.max(q * 1.1);
        }
        let clipped_note = if peak > yr.end {
            format!("  (peak {peak:.0} N, clipped)")
        } else {
            String::new()
        };
        let (plot, leg) = &rows[1];
        let mut c = chart(plot, xr.clone(), yr, x_label_area(1, 3))?;
        bands(&mut c, &segs, 0.0, |st| Some(state_style(st).0))?;
        mesh(&mut c, None, "force [N]")?;
        lines(&mut c, &f_true, C_TRUTH.stroke_width(2))?;
        for (k, col) in [C_X, C_Y, C_Z].into_iter().enumerate() {
            lines(&mut c, &f[k], col.stroke_width(2))?;
        }
        dashed(&mut c, &f_des, C_X.stroke_width(2))?;
        legend_column(
            leg,
            &[
                entry("f_x (estimated)", Glyph::Line(C_X)),
                entry("f_y", Glyph::Line(C_Y)),
                entry("f_z", Glyph::Line(C_Z)),
                entry(
                    format!("desired f_x ({} N)", self.cfg.mission.contact_force),
                    Glyph::Dashed(C_X),
                ),
                entry("true normal force", Glyph::Line(C_TRUTH)),
                entry(clipped_note, Glyph::Thin(WHITE)),
            ],
        )?;

        // Estimated external torque in B.
        let tau = [
            runs(s, 0.0, |v| Some(v.onboard.tau_ext_b.x)),
            runs(s, 0.0, |v| Some(v.onboard.tau_ext_b.y)),
            runs(s, 0.0, |v| Some(v.onboard.tau_ext_b.z)),
        ];
        let yr = y_range(tau.iter().flatten(), 0.2);
        let (plot, leg) = &rows[2];
        let mut c = chart(plot, xr, yr, x_label_area(2, 3))?;
        bands(&mut c, &segs, 0.0, |st| Some(state_style(st).0))?;
        mesh(&mut c, x_desc, "torque in B [N m]")?;
        for (k, col) in [C_X, C_Y, C_Z].into_iter().enumerate() {
            lines(&mut c, &tau[k], col.stroke_width(2))?;
        }
        legend_column(
            leg,
            &[
                entry("tau_x (estimated)", Glyph::Line(C_X)),
                entry("tau_y", Glyph::Line(C_Y)),
                entry("tau_z", Glyph::Line(C_Z)),
            ],
        )?;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Fig. 7: contact and hole confidence with their indicators.

struct Fig7<'a> {
    r: &'a FlightResult,
    log: &'a FlightLog,
    cfg: &'a SimConfig,
}

impl Figure for Fig7<'_> {
    fn name(&self) -> &'static str {
        "fig7"
    }
    fn size(&self) -> (u32, u32) {
        (WIDTH, 860)
    }
    fn draw<DB>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static,
    {
        let s = &self.log.samples;
        let segs = segments(s);
        let body = frame(
            root,
            &format!(
                "Fig. 7 (simulated): contact confidence (top), hole confidence (bottom); seed {}",
                self.r.seed
            ),
            &state_entries(&states_in(&segs)),
        )?;
        let rows = rows(&body, 2);
        let xr = time_range(s, 0.0);

        let ind = [
            runs(s, 0.0, |v| Some(v.onboard.contact.dp_perp)),
            runs(s, 0.0, |v| Some(v.onboard.contact.envelope)),
            runs(s, 0.0, |v| Some(v.onboard.contact.force)),
        ];
        let alpha = runs(s, 0.0, |v| Some(v.onboard.contact.confidence));
        let yr = y_range(ind.iter().chain([&alpha]).flatten(), 1.0);
        let (plot, leg) = &rows[0];
        let mut c = chart(plot, xr.clone(), yr, x_label_area(0, 2))?;
        bands(&mut c, &segs, 0.0, |st| Some(state_style(st).0))?;
        mesh(&mut c, None, "contact detection [-]")?;
        for (k, col) in [C_X, C_TRUTH, C_Z].into_iter().enumerate() {
            lines(&mut c, &ind[k], col.stroke_width(1))?;
        }
        lines(&mut c, &alpha, C_ALPHA.stroke_width(3))?;
        hline(&mut c, self.cfg.contact.threshold, BLACK.stroke_width(2))?;
        legend_column(
            leg,
            &[
                entry("alpha_c", Glyph::Line(C_ALPHA)),
                entry(
                    format!("alpha_c,thresh = {}", self.cfg.contact.threshold),
                    Glyph::Dashed(BLACK),
                ),
                entry("Δp_⊥ (14)", Glyph::Thin(C_X)),
                entry("ε_⊥ (15)", Glyph::Thin(C_TRUTH)),
                entry("f_⊥ (16)", Glyph::Thin(C_Z)),
            ],
        )?;

        let env = runs(s, 0.0, |v| Some(v.onboard.hole.envelope));
        let dw = runs(s, 0.0, |v| v.onboard.hole.wall_distance);
        let alpha = runs(s, 0.0, |v| Some(v.onboard.hole.confidence));
        let yr = y_range([&env, &dw, &alpha].into_iter().flatten(), 1.0);
        let (plot, leg) = &rows[1];
        let mut c = chart(plot, xr, yr, x_label_area(1, 2))?;
        bands(&mut c, &segs, 0.0, |st| Some(state_style(st).0))?;
        mesh(&mut c, Some("time [s]"), "hole detection [-]")?;
        lines(&mut c, &env, C_X.stroke_width(1))?;
        lines(&mut c, &dw, C_Z.stroke_width(1))?;
        lines(&mut c, &alpha, C_Y.stroke_width(3))?;
        hline(&mut c, self.cfg.hole.threshold, BLACK.stroke_width(2))?;
        legend_column(
            leg,
            &[
                entry("alpha_h", Glyph::Line(C_Y)),
                entry(
                    format!("alpha_h,thresh = {}", self.cfg.hole.threshold),
                    Glyph::Dashed(BLACK),
                ),
                entry("ε_∥ (19)", Glyph::Thin(C_X)),
                entry("d_w (20), when valid", Glyph::Thin(C_Z)),
            ],
        )?;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Fig. 8: yaw error and yaw torque with and without wrench coupling.

/// Seconds shown after the later flight's detachment.
const FIG8_AFTER_S: f64 = 5.0;
/// Time constant of the low-pass on the commanded yaw torque in Fig. 8, s: the command carries
/// the estimator's noise, which would hide the slow build-up the figure is about.
const FIG8_TORQUE_TAU_S: f64 = 0.1;

struct Fig8<'a> {
    /// Coupling on.
    with: &'a FlightLog,
    /// Coupling off, same seed and hole.
    without: &'a FlightLog,
    seed: u64,
}

impl Fig8<'_> {
    /// Screwing start and end of detaching of a flight, s.
    fn marks(log: &FlightLog) -> Option<(f64, f64)> {
        let s = &log.samples;
        let t0 = first_entry(s, MissionState::Screwing)?;
        let t1 =
            last_in(s, MissionState::Detaching).or_else(|| last_in(s, MissionState::Screwing))?;
        Some((t0, t1))
    }

    fn drawable(&self) -> bool {
        Self::marks(self.with).is_some() && Self::marks(self.without).is_some()
    }
}

impl Figure for Fig8<'_> {
    fn name(&self) -> &'static str {
        "fig8"
    }
    fn size(&self) -> (u32, u32) {
        (WIDTH, 860)
    }
    fn draw<DB>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static,
    {
        let (Some((on0, on1)), Some((off0, off1))) =
            (Self::marks(self.with), Self::marks(self.without))
        else {
            return Err("neither flight reached Screwing".into());
        };
        let xr = 0.0..(on1 - on0).max(off1 - off0) + FIG8_AFTER_S;
        let on = window(&self.with.samples, on0, &xr);
        let off = window(&self.without.samples, off0, &xr);
        // The bands are the coupled flight's; the uncoupled one's detachment is a dashed line.
        let segs = segments(&on);
        let body = frame(
            root,
            &format!(
                "Fig. 8 (simulated): yaw error and yaw torque without (blue) and with (red) wrench coupling; seed {}",
                self.seed
            ),
            &state_entries(&states_in(&segs)),
        )?;
        let rows = rows(&body, 2);
        let yaw_on = runs(&on, on0, |v| Some(v.onboard.attitude_error.z.to_degrees()));
        let yaw_off = runs(&off, off0, |v| {
            Some(v.onboard.attitude_error.z.to_degrees())
        });
        let tq_on = lowpass_run(&on, on0, FIG8_TORQUE_TAU_S, |v| v.onboard.tau_cmd_b.z);
        let tq_off = lowpass_run(&off, off0, FIG8_TORQUE_TAU_S, |v| v.onboard.tau_cmd_b.z);
        let detach_marks = |c: &mut Chart<'_, DB>| -> DrawResult {
            vline(c, off1 - off0, C_X.mix(0.6).stroke_width(1))?;
            vline(c, on1 - on0, C_Y.mix(0.6).stroke_width(1))
        };

        let yr = y_range([&yaw_on, &yaw_off].into_iter().flatten(), 0.2);
        let (plot, leg) = &rows[0];
        let mut c = chart(plot, xr.clone(), yr, x_label_area(0, 2))?;
        bands(&mut c, &segs, on0, |st| Some(state_style(st).0))?;
        mesh(&mut c, None, "yaw error [deg]")?;
        detach_marks(&mut c)?;
        lines(&mut c, &yaw_off, C_X.stroke_width(2))?;
        lines(&mut c, &yaw_on, C_Y.stroke_width(2))?;
        legend_column(
            leg,
            &[
                entry("without coupling", Glyph::Line(C_X)),
                entry("with coupling", Glyph::Line(C_Y)),
                entry("end of Detaching", Glyph::Dashed(C_GREY)),
            ],
        )?;

        let yr = y_range([&tq_on, &tq_off].into_iter().flatten(), 0.05);
        let (plot, leg) = &rows[1];
        let mut c = chart(plot, xr, yr, x_label_area(1, 2))?;
        bands(&mut c, &segs, on0, |st| Some(state_style(st).0))?;
        mesh(
            &mut c,
            Some("time since Screwing started [s]"),
            "commanded yaw torque [N m]",
        )?;
        detach_marks(&mut c)?;
        lines(&mut c, &tq_off, C_X.stroke_width(2))?;
        lines(&mut c, &tq_on, C_Y.stroke_width(2))?;
        legend_column(
            leg,
            &[
                entry("tau_cmd,z without", Glyph::Line(C_X)),
                entry("tau_cmd,z with", Glyph::Line(C_Y)),
                entry(
                    format!("(low-pass, {FIG8_TORQUE_TAU_S} s)"),
                    Glyph::Thin(WHITE),
                ),
            ],
        )?;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Fig. 9: search-pattern tracking in the y-z plane.

struct Fig9<'a> {
    r: &'a FlightResult,
    log: &'a FlightLog,
    cfg: &'a SimConfig,
}

/// A square range (equal scales on both axes) around all points.
fn square_range(
    points: impl Iterator<Item = (f64, f64)>,
    min_span: f64,
) -> (Range<f64>, Range<f64>) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in points {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        return (-min_span..min_span, -min_span..min_span);
    }
    let half = (0.5 * (x1 - x0).max(y1 - y0)).max(0.5 * min_span) * 1.08;
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    (cx - half..cx + half, cy - half..cy + half)
}

/// The part of the pattern a search of `duration` s at `speed` m/s covers (the pattern is
/// sampled every 1 mm of arc).
fn pattern_prefix(pattern: &[[f64; 2]], duration: f64, speed: f64) -> &[[f64; 2]] {
    let n = ((duration * speed / 1e-3).ceil() as usize + 1).min(pattern.len());
    &pattern[..n]
}

impl Figure for Fig9<'_> {
    fn name(&self) -> &'static str {
        "fig9"
    }
    fn size(&self) -> (u32, u32) {
        (1150, 1000)
    }
    fn draw<DB>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static,
    {
        let s = &self.log.samples;
        // The TCP in Search Pattern, one run per stretch (a failed hole test interrupts it).
        let search = runs(s, 0.0, |v| {
            (v.state == MissionState::SearchPattern).then_some(v.onboard.p_ht.y)
        });
        let search_z = runs(s, 0.0, |v| {
            (v.state == MissionState::SearchPattern).then_some(v.onboard.p_ht.z)
        });
        let search: Vec<Vec<(f64, f64)>> = search
            .iter()
            .zip(&search_z)
            .map(|(y, z)| y.iter().zip(z).map(|(a, b)| (a.1, b.1)).collect())
            .collect();
        // The desired path: as much of the pattern as the search lasted (it runs at constant
        // speed along the arc while in Search Pattern).
        let searching = s
            .iter()
            .filter(|v| v.state == MissionState::SearchPattern)
            .count() as f64
            / self.cfg.onboard.rate_hz.0;
        let desired: Vec<(f64, f64)> =
            pattern_prefix(&self.log.pattern, searching, self.cfg.search.speed)
                .iter()
                .map(|p| (p[0], p[1]))
                .collect();
        let hole = (self.log.hole_h[0], self.log.hole_h[1]);
        let (xr, yr) = square_range(
            search
                .iter()
                .flatten()
                .copied()
                .chain(desired.iter().copied())
                .chain([hole]),
            0.07,
        );
        let title = format!(
            "Fig. 9 (simulated): search pattern tracking, {:.1} s search; seed {}",
            self.r.search_time_s.unwrap_or(f64::NAN),
            self.r.seed
        );
        let body = root.titled(&title, (FONT, 26))?;
        let (w, _) = body.dim_in_pixel();
        let (plot, leg) = body.split_horizontally(w - LEGEND_W);
        let mut c = ChartBuilder::on(&plot)
            .margin(14)
            .x_label_area_size(62)
            .y_label_area_size(100)
            .build_cartesian_2d(xr, yr)?;
        c.configure_mesh()
            .light_line_style(RGBAColor(0, 0, 0, 0.06))
            .bold_line_style(RGBAColor(0, 0, 0, 0.15))
            .label_style((FONT, 18))
            .axis_desc_style((FONT, 20))
            .x_desc("y in H [m]")
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .y_desc("z in H [m]")
            .draw()?;
        // The desired path on top: its straight rays stay visible through the TCP's wiggles.
        lines(&mut c, &search, C_X.stroke_width(2))?;
        lines(&mut c, &[desired], C_Y.stroke_width(2))?;
        if let Some(p) = search.first().and_then(|r| r.first()) {
            c.draw_series([Circle::new(*p, 7, C_X.filled())])?;
        }
        c.draw_series([Circle::new(hole, 9, BLACK.stroke_width(3))])?;
        c.draw_series([Cross::new(hole, 5, BLACK.stroke_width(2))])?;
        legend_column(
            &leg,
            &[
                entry("desired pattern", Glyph::Line(C_Y)),
                entry("TCP, estimated", Glyph::Line(C_X)),
                entry("search start", Glyph::Dot(C_X)),
                entry("true hole", Glyph::Ring(BLACK)),
            ],
        )?;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Fig. 10: the corner experiment.

struct Fig10<'a> {
    r: &'a FlightResult,
    log: &'a FlightLog,
    cfg: &'a SimConfig,
}

impl Figure for Fig10<'_> {
    fn name(&self) -> &'static str {
        "fig10"
    }
    fn size(&self) -> (u32, u32) {
        (WIDTH, 860)
    }
    fn draw<DB>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static,
    {
        let s = &self.log.samples;
        let segs = segments(s);
        let grey = |st: MissionState| match st {
            MissionState::SearchPattern => Some(C_SEARCH_GREY),
            MissionState::HoleTest => Some(C_HOLE_TEST_GREY),
            _ => None,
        };
        let body = frame(
            root,
            &format!(
                "Fig. 10 (simulated): lateral TCP motion and hole confidence; hole tests {}, failed {}; seed {}",
                self.r.hole_tests, self.r.hole_tests_failed, self.r.seed
            ),
            &[
                entry("Search Pattern", Glyph::Band(C_SEARCH_GREY)),
                entry("Hole Test", Glyph::Band(C_HOLE_TEST_GREY)),
            ],
        )?;
        let rows = rows(&body, 2);
        // From the first contact on: before it the tip is in free flight, far from any stop.
        let t_from = first_entry(s, MissionState::Contact).unwrap_or(0.0) - 2.0;
        let xr = t_from.max(0.0)..time_range(s, 0.0).end;
        let s = window(s, 0.0, &xr);
        let y = runs(&s, 0.0, |v| Some(v.onboard.p_ht.y));
        let z = runs(&s, 0.0, |v| Some(v.onboard.p_ht.z));
        let in_contact = |v: &LogSample| v.state != MissionState::TrajectoryTracking;
        let yz_contact = runs(&s, 0.0, |v| in_contact(v).then_some(v.onboard.p_ht.y))
            .into_iter()
            .chain(runs(&s, 0.0, |v| in_contact(v).then_some(v.onboard.p_ht.z)))
            .collect::<Vec<_>>();
        let mut yr = y_range(&yz_contact, 0.03);
        // The y range is the contact phase's (free flight is clipped). Stops within reach of the search are drawn; the far ones would squash the plot. A y and
        // a z stop at the same offset (a square plate's corner) are one black line.
        let [y_min, y_max, z_min, z_max] = self.log.stops_h;
        let reach = 0.5 * self.cfg.search.diameter * self.cfg.search.max_scale + 0.01;
        let mut stops: Vec<(f64, RGBColor, &str)> = Vec::new();
        for (v, axis) in [(y_min, "y"), (y_max, "y"), (z_min, "z"), (z_max, "z")] {
            if v.abs() > reach {
                continue;
            }
            match stops.iter_mut().find(|(w, _, _)| (w - v).abs() < 1e-6) {
                Some(same) => *same = (v, BLACK, "y, z"),
                None => stops.push((v, if axis == "y" { C_Y } else { C_Z }, axis)),
            }
        }
        for (v, _, _) in &stops {
            yr.start = yr.start.min(v - 0.004);
            yr.end = yr.end.max(v + 0.004);
        }
        let (plot, leg) = &rows[0];
        let mut c = chart(plot, xr.clone(), yr, x_label_area(0, 2))?;
        bands(&mut c, &segs, 0.0, grey)?;
        mesh(&mut c, None, "TCP position in H [m]")?;
        for (v, col, _) in &stops {
            hline(&mut c, *v, col.stroke_width(2))?;
        }
        lines(&mut c, &y, C_Y.stroke_width(2))?;
        lines(&mut c, &z, C_Z.stroke_width(2))?;
        let mut entries = vec![entry("y", Glyph::Line(C_Y)), entry("z", Glyph::Line(C_Z))];
        let mut named: Vec<&str> = Vec::new();
        for (_, col, axes) in &stops {
            if !named.contains(axes) {
                named.push(axes);
                entries.push(entry(format!("hard stop {axes}"), Glyph::Dashed(*col)));
            }
        }
        legend_column(leg, &entries)?;

        let alpha = runs(&s, 0.0, |v| Some(v.onboard.hole.confidence));
        let yr = y_range([&alpha].into_iter().flatten(), 1.0);
        let (plot, leg) = &rows[1];
        let mut c = chart(plot, xr, yr, x_label_area(1, 2))?;
        bands(&mut c, &segs, 0.0, grey)?;
        mesh(&mut c, Some("time [s]"), "hole confidence [-]")?;
        lines(&mut c, &alpha, C_Y.stroke_width(2))?;
        hline(&mut c, self.cfg.hole.threshold, BLACK.stroke_width(2))?;
        legend_column(
            leg,
            &[
                entry("alpha_h", Glyph::Line(C_Y)),
                entry(
                    format!("alpha_h,thresh = {}", self.cfg.hole.threshold),
                    Glyph::Dashed(BLACK),
                ),
            ],
        )?;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Fig. 11: hole location against search duration over a campaign.

struct Fig11<'a> {
    results: &'a [FlightResult],
    /// The desired search pattern in H, m.
    pattern: &'a [[f64; 2]],
    search: &'a SearchParams,
    seed: u64,
}

impl Figure for Fig11<'_> {
    fn name(&self) -> &'static str {
        "fig11"
    }
    fn size(&self) -> (u32, u32) {
        (1200, 1000)
    }
    fn draw<DB>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static,
    {
        let ok: Vec<&FlightResult> = self
            .results
            .iter()
            .filter(|r| r.outcome == Outcome::Success && r.search_time_s.is_some())
            .collect();
        let aborted: Vec<&FlightResult> = self
            .results
            .iter()
            .filter(|r| r.outcome == Outcome::Aborted)
            .collect();
        let failed: Vec<&FlightResult> = self
            .results
            .iter()
            .filter(|r| matches!(r.outcome, Outcome::Crashed | Outcome::Timeout))
            .collect();
        let t_max = ok
            .iter()
            .filter_map(|r| r.search_time_s)
            .fold(1.0_f64, f64::max);
        let times: Vec<f64> = ok.iter().filter_map(|r| r.search_time_s).collect();
        let median = quantile(&times, 0.5).unwrap_or(f64::NAN);
        let title = format!(
            "Fig. 11 (simulated): hole location vs. search time; {} flights, {} successful, median {:.1} s; seed {}",
            self.results.len(),
            ok.len(),
            median,
            self.seed
        );
        let body = root.titled(&title, (FONT, 24))?;
        let (w, _) = body.dim_in_pixel();
        let (plot, side) = body.split_horizontally(w - LEGEND_W);
        let pts = self
            .results
            .iter()
            .map(|r| (r.hole_offset_m[0], r.hole_offset_m[1]))
            .chain(self.pattern.iter().take(600).map(|p| (p[0], p[1])));
        let (xr, yr) = square_range(pts, 0.07);
        let mut c = ChartBuilder::on(&plot)
            .margin(14)
            .x_label_area_size(62)
            .y_label_area_size(100)
            .build_cartesian_2d(xr, yr)?;
        c.configure_mesh()
            .light_line_style(RGBAColor(0, 0, 0, 0.06))
            .bold_line_style(RGBAColor(0, 0, 0, 0.15))
            .label_style((FONT, 18))
            .axis_desc_style((FONT, 20))
            .x_desc("true hole y relative to the pattern centre [m]")
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .y_desc("true hole z relative to the pattern centre [m]")
            .draw()?;
        // The first pass of the pattern: the whole star, once.
        let star: Vec<(f64, f64)> = first_pass(self.pattern, self.search)
            .iter()
            .map(|p| (p[0], p[1]))
            .collect();
        lines(&mut c, &[star], C_Y.stroke_width(2))?;
        let colour = |t: f64| ViridisRGB::get_color_normalized(t, 0.0, t_max);
        let radius = |t: f64| (5.0 + 9.0 * (t / t_max).sqrt()) as i32;
        c.draw_series(ok.iter().map(|r| {
            let t = r.search_time_s.unwrap_or(0.0);
            Circle::new(
                (r.hole_offset_m[0], r.hole_offset_m[1]),
                radius(t),
                colour(t).filled(),
            )
        }))?;
        c.draw_series(ok.iter().map(|r| {
            let t = r.search_time_s.unwrap_or(0.0);
            Circle::new(
                (r.hole_offset_m[0], r.hole_offset_m[1]),
                radius(t),
                BLACK.mix(0.5).stroke_width(1),
            )
        }))?;
        c.draw_series(aborted.iter().map(|r| {
            Cross::new(
                (r.hole_offset_m[0], r.hole_offset_m[1]),
                7,
                BLACK.stroke_width(2),
            )
        }))?;
        c.draw_series(failed.iter().map(|r| {
            TriangleMarker::new(
                (r.hole_offset_m[0], r.hole_offset_m[1]),
                9,
                BLACK.stroke_width(2),
            )
        }))?;

        // Legend and colour bar.
        legend_column(
            &side,
            &[
                entry("desired pattern", Glyph::Line(C_Y)),
                entry("success (colour,", Glyph::Dot(colour(0.5 * t_max))),
                entry("  size: search time)", Glyph::Thin(WHITE)),
                entry(format!("aborted ({})", aborted.len()), Glyph::Cross(BLACK)),
                entry(
                    format!("crashed, timeout ({})", failed.len()),
                    Glyph::Triangle(BLACK),
                ),
            ],
        )?;
        let (sw, sh) = side.dim_in_pixel();
        let bar = side.margin(200, 90, 20, sw as i32 - 110);
        let _ = sh;
        let mut cb = ChartBuilder::on(&bar)
            .y_label_area_size(0)
            .right_y_label_area_size(60)
            .x_label_area_size(0)
            .build_cartesian_2d(0.0..1.0, 0.0..t_max)?;
        let steps = 100;
        cb.draw_series((0..steps).map(|k| {
            let a = t_max * k as f64 / steps as f64;
            let b = t_max * (k + 1) as f64 / steps as f64;
            Rectangle::new([(0.0, a), (1.0, b)], colour(0.5 * (a + b)).filled())
        }))?;
        cb.configure_mesh()
            .disable_x_mesh()
            .disable_y_mesh()
            .disable_x_axis()
            // A space keeps "100" from reading as "-100" against its tick mark.
            .y_label_formatter(&|v| format!(" {}", tick(v)))
            .label_style((FONT, 17))
            .axis_desc_style((FONT, 19))
            .y_desc("search time [s]")
            .draw()?;
        Ok(())
    }
}

/// Arc length between two points of [`FlightLog::pattern`], m (`fly` samples it every 1 mm).
const PATTERN_STEP_M: f64 = 1e-3;

/// The first pass of the pattern (the whole star once, what the paper draws): the pass index
/// is a pure function of the arc length, and does not depend on the plate clamping.
fn first_pass<'p>(pattern: &'p [[f64; 2]], search: &SearchParams) -> &'p [[f64; 2]] {
    let unbounded = PlateBounds {
        y_min: f64::NEG_INFINITY,
        y_max: f64::INFINITY,
        z_min: f64::NEG_INFINITY,
        z_max: f64::INFINITY,
    };
    let p = SearchPattern::new(*search, unbounded);
    let n = (0..pattern.len())
        .find(|&k| p.at(k as f64 * PATTERN_STEP_M).pass >= 1)
        .unwrap_or(pattern.len());
    &pattern[..n]
}

// ---------------------------------------------------------------------------------------------
// Commands.

/// `fly --plots DIR`: Figs. 6-10 of the one flight `r` (flown from `spec`, recorded). Fig. 8
/// flies the same seed and hole once more with the wrench coupling switched the other way.
pub fn flight_figures(
    dir: &Path,
    spec: &FlightSpec,
    r: &FlightResult,
) -> Result<Vec<PathBuf>, FigureError> {
    if r.log.is_none() {
        return Err(FigureError {
            path: dir.to_path_buf(),
            message: "the flight was not recorded".into(),
        });
    }
    let log = &fresh_log(r);
    let cfg = &spec.config;
    let mut out = Vec::new();
    out.extend(save(dir, &Fig6 { r, log, cfg })?);
    out.extend(save(dir, &Fig7 { r, log, cfg })?);
    let mut twin_spec = spec.clone();
    twin_spec.config.onboard.coupling.0 = !cfg.onboard.coupling.0;
    twin_spec.hole = Some(r.hole_m);
    twin_spec.record = true;
    let twin = fresh_log(&fly(&twin_spec));
    let (with, without) = if cfg.onboard.coupling.0 {
        (log, &twin)
    } else {
        (&twin, log)
    };
    let fig8 = Fig8 {
        with,
        without,
        seed: r.seed,
    };
    if fig8.drawable() {
        out.extend(save(dir, &fig8)?);
    } else {
        eprintln!("fig8 not drawn: the flight never reached Screwing");
    }
    out.extend(save(dir, &Fig9 { r, log, cfg })?);
    out.extend(save(dir, &Fig10 { r, log, cfg })?);
    Ok(out)
}

/// The flight's log without the periods whose telemetry is stale (see [`fresh`]); empty if the
/// flight was not recorded.
fn fresh_log(r: &FlightResult) -> FlightLog {
    let Some(log) = r.log.as_ref() else {
        return FlightLog::default();
    };
    FlightLog {
        samples: fresh(&log.samples).copied().collect(),
        ..log.clone()
    }
}

fn spec(cfg: &SimConfig, seed: u64, hole: Option<[f64; 2]>, record: bool) -> FlightSpec {
    FlightSpec {
        config: cfg.clone(),
        seed,
        hole,
        start: None,
        record,
    }
}

/// Seeds tried from `--seed` on for a whole mission (Figs. 6-8 show a successful one).
const WHOLE_MISSION_TRIES: u64 = 20;

/// `aeroscrew figures`.
pub fn run_cmd(a: &FiguresArgs) -> ExitCode {
    let cfg = match load_config(&ScenarioArgs {
        config: a.config.clone(),
        ..ScenarioArgs::default()
    }) {
        Ok(c) => c,
        Err(code) => return code,
    };
    if a.flights == 0 {
        eprintln!("error: `--flights` must be at least 1 (the Fig. 11 campaign)");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    match figures(a, &cfg) {
        Ok(paths) => {
            for p in paths {
                println!("{}", p.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}

fn figures(a: &FiguresArgs, cfg: &SimConfig) -> Result<Vec<PathBuf>, FigureError> {
    let dir = &a.out;
    let mut out = Vec::new();

    // Figs. 6-8: a whole mission, and its twin without coupling.
    let seed = (a.seed..a.seed.saturating_add(WHOLE_MISSION_TRIES))
        .find(|s| fly(&spec(cfg, *s, None, false)).outcome == Outcome::Success)
        .unwrap_or(a.seed);
    if seed != a.seed {
        eprintln!(
            "figs. 6-8: seed {} did not succeed, using seed {seed}",
            a.seed
        );
    }
    let main = fly(&spec(cfg, seed, None, true));
    let log = &fresh_log(&main);
    out.extend(save(dir, &Fig6 { r: &main, log, cfg })?);
    out.extend(save(dir, &Fig7 { r: &main, log, cfg })?);
    let mut off_cfg = cfg.clone();
    off_cfg.onboard.coupling.0 = false;
    let mut on_cfg = cfg.clone();
    on_cfg.onboard.coupling.0 = true;
    let on = fresh_log(&fly(&spec(&on_cfg, seed, Some(main.hole_m), true)));
    let off = fresh_log(&fly(&spec(&off_cfg, seed, Some(main.hole_m), true)));
    let fig8 = Fig8 {
        with: &on,
        without: &off,
        seed,
    };
    if fig8.drawable() {
        out.extend(save(dir, &fig8)?);
    } else {
        eprintln!("fig8 not drawn: seed {seed} never reached Screwing");
    }

    // Fig. 9: a long search. Holes half-way between the first pass's rays are missed by it and
    // found on the next pass, turned by half a ray spacing: one whole star, then the catch. Of
    // those that succeed, the longest search within two passes is drawn (a longer one repeats
    // the star several times over and hides the tracking).
    let r0 = 0.5 * cfg.search.diameter;
    let rays = cfg.search.rays.max(1);
    let pass_s = 2.0 * r0 * f64::from(rays) / cfg.search.speed;
    let e = cfg.mission.expected_hole;
    let candidates: Vec<[f64; 2]> = (0..rays)
        .flat_map(|k| {
            let ang = std::f64::consts::TAU * (f64::from(k) + 0.5) / f64::from(rays);
            [0.45, 0.7].map(|f| [e[0] + f * r0 * ang.cos(), e[1] + f * r0 * ang.sin()])
        })
        .collect();
    let flown: Vec<([f64; 2], FlightResult)> = candidates
        .into_par_iter()
        .map(|h| (h, fly(&spec(cfg, a.seed, Some(h), false))))
        .collect();
    let long_enough = |r: &FlightResult| r.search_time_s.unwrap_or(0.0);
    let ok = flown.iter().filter(|(_, r)| r.outcome == Outcome::Success);
    let hole9 = ok
        .clone()
        .filter(|(_, r)| long_enough(r) <= 2.0 * pass_s)
        .max_by(|x, y| long_enough(&x.1).total_cmp(&long_enough(&y.1)))
        .or_else(|| ok.max_by(|x, y| long_enough(&x.1).total_cmp(&long_enough(&y.1))))
        .map_or(main.hole_m, |(h, _)| *h);
    let r9 = fly(&spec(cfg, a.seed, Some(hole9), true));
    let log9 = &fresh_log(&r9);
    out.extend(save(
        dir,
        &Fig9 {
            r: &r9,
            log: log9,
            cfg,
        },
    )?);

    // Fig. 10: the corner experiment.
    let mut corner = cfg.clone();
    corner.mission.expected_hole = [0.085, 0.085];
    let r10 = fly(&spec(&corner, a.seed, Some([0.0, 0.0]), true));
    let log10 = &fresh_log(&r10);
    out.extend(save(
        dir,
        &Fig10 {
            r: &r10,
            log: log10,
            cfg: &corner,
        },
    )?);

    // Fig. 11: a campaign.
    let results: Vec<FlightResult> =
        aeroscrew_sim::campaign::run(cfg, Scenario::Standard, a.seed, 0..a.flights, &|| {})
            .into_iter()
            .map(|(_, r)| r)
            .collect();
    out.extend(save(
        dir,
        &Fig11 {
            results: &results,
            pattern: &log.pattern,
            search: &cfg.search,
            seed: a.seed,
        },
    )?);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_drop_trailing_zeros_and_negative_zero() {
        assert_eq!(tick(&10.0), "10");
        assert_eq!(tick(&0.025), "0.025");
        assert_eq!(tick(&-0.1), "-0.1");
        assert_eq!(tick(&-0.00001), "0");
        assert_eq!(tick(&0.0), "0");
    }

    #[test]
    fn clipping_keeps_the_part_inside() {
        let (x, y) = (0.0..10.0, 0.0..1.0);
        // A spike to 10 through the top edge: the line ends on the edge.
        let (a, b) = clip_segment((1.0, 0.5), (2.0, 10.5), &x, &y).expect("crosses");
        assert_eq!(a, (1.0, 0.5));
        assert!((b.0 - 1.05).abs() < 1e-12 && (b.1 - 1.0).abs() < 1e-12);
        assert_eq!(clip_segment((1.0, 2.0), (3.0, 5.0), &x, &y), None);
        let inside = ((2.0, 0.2), (3.0, 0.3));
        assert_eq!(clip_segment(inside.0, inside.1, &x, &y), Some(inside));
    }

    #[test]
    fn bundled_font_measures_text() {
        // Without a registered font plotters cannot lay out (or draw) any text.
        register_fonts();
        let mut svg = String::new();
        let root = SVGBackend::with_string(&mut svg, (200, 100)).into_drawing_area();
        let (w, h) = root
            .estimate_text_size("alpha_h", &(FONT, 20).into())
            .expect("the font is registered");
        assert!(w > 40 && h > 10, "{w} x {h} px");
    }

    #[test]
    fn first_pass_is_the_whole_star_once() {
        let search = SearchParams::default();
        let p = SearchPattern::new(
            search,
            PlateBounds {
                y_min: -1.0,
                y_max: 1.0,
                z_min: -1.0,
                z_max: 1.0,
            },
        );
        let pattern: Vec<[f64; 2]> = (0..4000)
            .map(|k| p.at(k as f64 * PATTERN_STEP_M).p)
            .collect();
        // Out and back along each ray: diameter times rays of path.
        let star = first_pass(&pattern, &search);
        let len = (star.len() - 1) as f64 * PATTERN_STEP_M;
        assert!(
            (len - search.diameter * f64::from(search.rays)).abs() < 2e-3,
            "{len} m"
        );
    }
}
