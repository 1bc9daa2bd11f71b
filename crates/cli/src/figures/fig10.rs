//! Fig. 10: the corner experiment (lateral TCP motion against hard stops, hole confidence).

// DrawResult by name: the plotters prelude has one too.
use super::common::{DrawResult, *};
use crate::signals::*;
use aeroscrew_onboard::MissionState;
use aeroscrew_sim::flight::{FlightLog, LogSample};
use aeroscrew_sim::{FlightResult, SimConfig};
use plotters::coord::Shift;
use plotters::prelude::*;

pub(super) struct Fig10<'a> {
    pub(super) r: &'a FlightResult,
    pub(super) log: &'a FlightLog,
    pub(super) cfg: &'a SimConfig,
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
        // The paper's Fig. 10 is a corner flight: the pattern against two hard stops.
        let what = if stops.is_empty() {
            "NOT a corner flight (no hard stop in reach)"
        } else {
            "corner flight"
        };
        let body = frame(
            root,
            &format!(
                "Fig. 10 (simulated): lateral TCP motion and hole confidence\n{what}; hole tests {}, failed {}; {}",
                self.r.hole_tests,
                self.r.hole_tests_failed,
                flight_label(self.r)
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
