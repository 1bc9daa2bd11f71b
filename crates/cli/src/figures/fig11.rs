//! Fig. 11: true hole location against search time over a campaign.

// DrawResult by name: the plotters prelude has one too.
use super::common::{DrawResult, *};
use aeroscrew_onboard::mission::search::{PatternKind, PlateBounds};
use aeroscrew_onboard::mission::{SearchParams, SearchPattern};
use aeroscrew_sim::campaign::quantile;
use aeroscrew_sim::flight::FlightLog;
use aeroscrew_sim::{FlightResult, Outcome};
use plotters::coord::Shift;
use plotters::prelude::*;

pub(super) struct Fig11<'a> {
    pub(super) results: &'a [FlightResult],
    /// The desired search pattern in H, m.
    pub(super) pattern: &'a [[f64; 2]],
    pub(super) search: &'a SearchParams,
    pub(super) seed: u64,
    /// One flight of the campaign, flown with its log: its true TCP path in Search Pattern is
    /// drawn (the path actually searched, all passes, not only the pattern's first).
    pub(super) track: Option<(usize, &'a FlightResult, &'a FlightLog)>,
}

/// The true TCP path of a flight while in Search Pattern, relative to the pattern centre (the
/// expected hole), one run per stretch, m.
pub(super) fn searched_path(r: &FlightResult, log: &FlightLog) -> Vec<Vec<(f64, f64)>> {
    // The plate's y, z are H's; the pattern centre is the hole less its offset.
    let centre = [
        r.hole_m[0] - r.hole_offset_m[0],
        r.hole_m[1] - r.hole_offset_m[1],
    ];
    search_track(&log.samples, |v| {
        let p = v.truth.p_tcp_plate;
        (p.y - centre[0], p.z - centre[1])
    })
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
        let path = self
            .track
            .map(|(_, r, log)| searched_path(r, log))
            .unwrap_or_default();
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
        // The first pass of the pattern: the whole star, once (the coverage search has no fixed
        // pattern: only its path is drawn).
        let has_pattern = self.search.pattern != PatternKind::Coverage;
        let star: Vec<(f64, f64)> = first_pass(self.pattern, self.search)
            .iter()
            .map(|p| (p[0], p[1]))
            .collect();
        lines(&mut c, &path, C_GREY.mix(0.7).stroke_width(1))?;
        if has_pattern {
            lines(&mut c, &[star], C_Y.stroke_width(2))?;
        }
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
        let path_label = match self.track {
            Some((i, r, _)) => (
                "path searched, true TCP".to_string(),
                format!("  (flight {i} of these):"),
                match r.search_time_s {
                    Some(t) if r.outcome == Outcome::Success => format!("  found after {t:.0} s"),
                    _ => format!("  {}", r.reason.as_deref().unwrap_or("not found")),
                },
            ),
            None => (String::new(), String::new(), String::new()),
        };
        legend_column(
            &side,
            &[
                if has_pattern {
                    entry("desired pattern,", Glyph::Line(C_Y))
                } else {
                    entry("", Glyph::Thin(WHITE))
                },
                entry(
                    if has_pattern { "  first pass" } else { "" },
                    Glyph::Thin(WHITE),
                ),
                entry(path_label.0, Glyph::Line(C_GREY)),
                entry(path_label.1, Glyph::Thin(WHITE)),
                entry(path_label.2, Glyph::Thin(WHITE)),
                entry("success (colour,", Glyph::Dot(colour(0.5 * t_max))),
                entry("  size: search time)", Glyph::Thin(WHITE)),
                entry(format!("aborted ({})", aborted.len()), Glyph::Cross(BLACK)),
                entry(
                    format!("crashed, timeout ({})", failed.len()),
                    Glyph::Triangle(BLACK),
                ),
            ],
        )?;
        colour_bar(&side, t_max, colour, "search time [s]")?;
        Ok(())
    }
}

/// Arc length between two points of [`FlightLog::pattern`](aeroscrew_sim::flight::FlightLog::pattern), m (`fly` samples it every 1 mm).
pub(super) const PATTERN_STEP_M: f64 = 1e-3;

/// The first pass of the pattern (the whole star once, what the paper draws): the pass index
/// is a pure function of the arc length, and does not depend on the plate clamping.
pub(super) fn first_pass<'p>(pattern: &'p [[f64; 2]], search: &SearchParams) -> &'p [[f64; 2]] {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_pass_is_the_whole_star_once() {
        let search = SearchParams {
            pattern: PatternKind::Star,
            ..SearchParams::default()
        };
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

    /// The searched path is drawn in the figure's frame (relative to the pattern centre): where
    /// the search of a successful flight ends, the true tip is over the true hole.
    #[test]
    fn searched_path_ends_over_the_hole() {
        let mut config = aeroscrew_sim::SimConfig::default();
        config.mission.expected_hole = [0.01, -0.02];
        // Seed 2 draws its hole 9 mm from the pattern centre and finds it in about 45 s.
        let r = aeroscrew_sim::fly(&aeroscrew_sim::FlightSpec {
            config,
            seed: 2,
            hole: None,
            start: None,
            record: true,
        });
        assert_eq!(r.outcome, Outcome::Success, "{:?}", r.reason);
        let log = r.log.as_ref().expect("recorded");
        let path = searched_path(&r, log);
        let end = *path.last().and_then(|run| run.last()).expect("searched");
        let d = (end.0 - r.hole_offset_m[0]).hypot(end.1 - r.hole_offset_m[1]);
        // In the bore: its 1 mm clearance plus the tool's bending (6e3 N/m at the tip) under the
        // leashed lateral push of the pattern, which runs on while the detector confirms.
        assert!(d < 2e-3, "search ended {d} m from the hole: {end:?}");
        // It started at the pattern centre, give or take the TCP calibration error.
        let start = path[0][0];
        assert!(start.0.hypot(start.1) < 5e-3, "{start:?}");
    }
}
