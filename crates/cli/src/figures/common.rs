//! What every figure shares: the font, colours, the state bands and legends, chart and line
//! helpers, thinning and clipping, and saving as PNG and SVG.

use crate::output::write_atomic;
use crate::signals::Segment;
use aeroscrew_onboard::MissionState;
use aeroscrew_sim::flight::LogSample;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::error::Error;
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Font family every text uses; DejaVu Sans is registered under this name.
pub(super) const FONT: &str = "sans-serif";
pub(super) const DEJAVU_SANS: &[u8] = include_bytes!("../../../../assets/fonts/DejaVuSans.ttf");

/// Width of every time-series figure, px; the legend column on its right, px.
pub(super) const WIDTH: u32 = 1400;
pub(super) const LEGEND_W: u32 = 270;

/// Colours of the x, y and z components (the paper's blue, red, yellow, darkened to read on the
/// state bands), the force sensor's green and the confidence purple.
pub(super) const C_X: RGBColor = RGBColor(31, 119, 180);
pub(super) const C_Y: RGBColor = RGBColor(214, 39, 40);
pub(super) const C_Z: RGBColor = RGBColor(230, 145, 0);
pub(super) const C_TRUTH: RGBColor = RGBColor(44, 160, 44);
pub(super) const C_ALPHA: RGBColor = RGBColor(128, 60, 170);
pub(super) const C_GREY: RGBColor = RGBColor(110, 110, 110);

/// Fig. 10's bands: Search Pattern light grey, Hole Test dark grey.
pub(super) const C_SEARCH_GREY: RGBColor = RGBColor(222, 222, 222);
pub(super) const C_HOLE_TEST_GREY: RGBColor = RGBColor(160, 160, 160);

/// Most points drawn per line: two per pixel column is all a 1400 px figure can show, and it
/// keeps the SVG small.
pub(super) const MAX_POINTS: usize = 3000;

/// Light band colour and legend name of each mission state.
pub(super) fn state_style(s: MissionState) -> (RGBColor, &'static str) {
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
pub(super) type DrawResult = Result<(), Box<dyn Error>>;

pub(super) type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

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
pub(super) trait Figure {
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
pub(super) fn register_fonts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType file checked in with the sources; a failure here would
        // show as missing text, which the figure tests catch.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, DEJAVU_SANS);
    });
}

/// Draw `fig` into `dir` as PNG and SVG; returns both paths.
pub(super) fn save(dir: &Path, fig: &impl Figure) -> Result<Vec<PathBuf>, FigureError> {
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
pub(super) fn thin(samples: &[LogSample]) -> impl Iterator<Item = &LogSample> + Clone {
    let k = samples.len().div_ceil(MAX_POINTS).max(1);
    let n = samples.len();
    samples
        .iter()
        .enumerate()
        .filter(move |(i, _)| i % k == 0 || *i + 1 == n)
        .map(|(_, s)| s)
}

/// (t - t0, f(sample)) runs, split where `f` is `None` so that no line bridges a gap.
pub(super) fn runs(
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
pub(super) fn lowpass_run(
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
pub(super) fn y_range<'a>(
    values: impl IntoIterator<Item = &'a Vec<(f64, f64)>>,
    min_span: f64,
) -> Range<f64> {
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
pub(super) fn time_range(samples: &[LogSample], t0: f64) -> Range<f64> {
    match (samples.first(), samples.last()) {
        (Some(a), Some(b)) if b.onboard.t > a.onboard.t => {
            (a.onboard.t - t0).floor()..b.onboard.t - t0
        }
        _ => 0.0..1.0,
    }
}

/// The samples with `t0 + range.start <= t <= t0 + range.end`.
pub(super) fn window(samples: &[LogSample], t0: f64, range: &Range<f64>) -> Vec<LogSample> {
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
pub(super) enum Glyph {
    Line(RGBColor),
    Thin(RGBColor),
    Dashed(RGBColor),
    Band(RGBColor),
    Dot(RGBColor),
    Ring(RGBColor),
    Cross(RGBColor),
    Triangle(RGBColor),
}

pub(super) fn entry(label: impl Into<String>, glyph: Glyph) -> (String, Glyph) {
    (label.into(), glyph)
}

pub(super) fn draw_glyph<DB>(area: &DrawingArea<DB, Shift>, g: Glyph, x: i32, y: i32) -> DrawResult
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
pub(super) fn label_style() -> TextStyle<'static> {
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    TextStyle::from((FONT, 19).into_font()).pos(Pos::new(HPos::Left, VPos::Center))
}

/// A vertical legend in its own column, beside the plot it explains.
pub(super) fn legend_column<DB>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, Glyph)],
) -> DrawResult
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
pub(super) fn legend_row<DB>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, Glyph)],
) -> DrawResult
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

pub(super) fn state_entries(states: &[MissionState]) -> Vec<(String, Glyph)> {
    states
        .iter()
        .map(|s| {
            let (c, name) = state_style(*s);
            entry(name, Glyph::Band(c))
        })
        .collect()
}

/// States that occur in `segs`, in the order of Fig. 4.
pub(super) fn states_in(segs: &[Segment]) -> Vec<MissionState> {
    MissionState::ALL
        .into_iter()
        .filter(|s| segs.iter().any(|g| g.state == *s))
        .collect()
}

/// Title, then the state legend row, then the rest.
pub(super) fn frame<DB>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    states: &[(String, Glyph)],
) -> Result<DrawingArea<DB, Shift>, Box<dyn Error>>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let body = titled(root, title)?;
    if states.is_empty() {
        return Ok(body);
    }
    let (row, rest) = body.split_vertically(44);
    legend_row(&row, states)?;
    Ok(rest)
}

/// The title (26 px) and, after a newline in `title`, a second line (19 px) naming the flight.
pub(super) fn titled<DB>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<DrawingArea<DB, Shift>, Box<dyn Error>>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let (main, sub) = title.split_once('\n').unwrap_or((title, ""));
    let body = root.titled(main, (FONT, 26))?;
    if sub.is_empty() {
        return Ok(body);
    }
    let (row, rest) = body.split_vertically(30);
    let (w, _) = row.dim_in_pixel();
    let style = TextStyle::from((FONT, 19).into_font()).pos(Pos::new(HPos::Center, VPos::Top));
    row.draw(&Text::new(sub.to_string(), (w as i32 / 2, 2), style))?;
    Ok(rest)
}

/// A time (or other x) chart on `area`, the mesh not yet drawn.
pub(super) fn chart<'a, DB>(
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
pub(super) fn tick(v: &f64) -> String {
    let t = format!("{v:.4}");
    let t = t.trim_end_matches('0').trim_end_matches('.');
    if t == "-0" || t.is_empty() {
        "0".into()
    } else {
        t.into()
    }
}

pub(super) fn mesh<DB>(c: &mut Chart<'_, DB>, x_desc: Option<&str>, y_desc: &str) -> DrawResult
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
pub(super) fn bands<DB>(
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
pub(super) fn clip_segment(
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
pub(super) fn stroke_pieces<DB>(c: &Chart<'_, DB>, run: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>>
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

pub(super) fn lines<DB>(
    c: &mut Chart<'_, DB>,
    runs: &[Vec<(f64, f64)>],
    style: ShapeStyle,
) -> DrawResult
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

pub(super) fn dashed<DB>(
    c: &mut Chart<'_, DB>,
    runs: &[Vec<(f64, f64)>],
    style: ShapeStyle,
) -> DrawResult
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

pub(super) fn hline<DB>(c: &mut Chart<'_, DB>, y: f64, style: ShapeStyle) -> DrawResult
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let xr = c.x_range();
    dashed(c, &[vec![(xr.start, y), (xr.end, y)]], style)
}

pub(super) fn vline<DB>(c: &mut Chart<'_, DB>, x: f64, style: ShapeStyle) -> DrawResult
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let yr = c.y_range();
    dashed(c, &[vec![(x, yr.start), (x, yr.end)]], style)
}

/// A vertical colour bar of `colour` over `0..max`, titled `desc`, in the lower part of a legend
/// column (below its first 330 px of entries).
pub(super) fn colour_bar<DB>(
    side: &DrawingArea<DB, Shift>,
    max: f64,
    colour: impl Fn(f64) -> RGBColor,
    desc: &str,
) -> DrawResult
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let (sw, _) = side.dim_in_pixel();
    let bar = side.margin(330, 90, 20, sw as i32 - 110);
    let mut cb = ChartBuilder::on(&bar)
        .y_label_area_size(0)
        .right_y_label_area_size(60)
        .x_label_area_size(0)
        .build_cartesian_2d(0.0..1.0, 0.0..max)?;
    let steps = 100;
    cb.draw_series((0..steps).map(|k| {
        let a = max * k as f64 / steps as f64;
        let b = max * (k + 1) as f64 / steps as f64;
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
        .y_desc(desc)
        .draw()?;
    Ok(())
}

/// The (y, z) point `at` of every sample in Search Pattern, one run per stretch (a hole test or a
/// lost contact interrupts it), every sample kept.
pub(super) fn search_track(
    samples: &[LogSample],
    at: impl Fn(&LogSample) -> (f64, f64),
) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for v in samples {
        if v.state == MissionState::SearchPattern {
            out.last_mut().expect("never empty").push(at(v));
        } else if !out.last().expect("never empty").is_empty() {
            out.push(Vec::new());
        }
    }
    out.retain(|r| !r.is_empty());
    out
}

/// Rows for `n` stacked plots, each with a legend column; the bottom row gets the x axis title.
pub(super) fn rows<DB>(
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

pub(super) fn x_label_area(i: usize, n: usize) -> u32 {
    if i + 1 == n { 62 } else { 36 }
}

/// A square range (equal scales on both axes) around all points.
pub(super) fn square_range(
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

/// Which flight a figure shows: seed, true hole and pattern centre (the expected hole), metres
/// from the plate centre.
pub(super) fn flight_label(r: &aeroscrew_sim::FlightResult) -> String {
    format!(
        "seed {}, hole ({:+.3}, {:+.3}) m, pattern centre ({:+.3}, {:+.3})",
        r.seed, r.hole_m[0], r.hole_m[1], r.expected_m[0], r.expected_m[1]
    )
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
}
