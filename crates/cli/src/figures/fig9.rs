//! Fig. 9: search-pattern tracking in the y-z plane.

// DrawResult by name: the plotters prelude has one too.
use super::common::{DrawResult, *};
use aeroscrew_onboard::MissionState;
use aeroscrew_onboard::mission::search::PatternKind;
use aeroscrew_sim::flight::FlightLog;
use aeroscrew_sim::{FlightResult, SimConfig};
use plotters::coord::Shift;
use plotters::prelude::*;

pub(super) struct Fig9<'a> {
    pub(super) r: &'a FlightResult,
    pub(super) log: &'a FlightLog,
    pub(super) cfg: &'a SimConfig,
}

/// The part of the pattern a search of `duration` s at `speed` m/s covers (the pattern is
/// sampled every 1 mm of arc).
pub(super) fn pattern_prefix(pattern: &[[f64; 2]], duration: f64, speed: f64) -> &[[f64; 2]] {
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
        // The coverage search plans its path as it goes: its reference is what it asked for.
        let desired: Vec<(f64, f64)> = if self.cfg.search.pattern == PatternKind::Coverage {
            s.iter()
                .filter(|v| v.state == MissionState::SearchPattern)
                .map(|v| (v.onboard.p_ht_ref.y, v.onboard.p_ht_ref.z))
                .collect()
        } else {
            pattern_prefix(&self.log.pattern, searching, self.cfg.search.speed)
                .iter()
                .map(|p| (p[0], p[1]))
                .collect()
        };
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
            "Fig. 9 (simulated): search tracking, {:.1} s search\n{}",
            self.r.search_time_s.unwrap_or(f64::NAN),
            flight_label(self.r)
        );
        let body = titled(root, &title)?;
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
                entry(
                    if self.cfg.search.pattern == PatternKind::Coverage {
                        "reference (coverage)"
                    } else {
                        "desired pattern"
                    },
                    Glyph::Line(C_Y),
                ),
                entry("TCP, estimated", Glyph::Line(C_X)),
                entry("search start", Glyph::Dot(C_X)),
                entry("true hole", Glyph::Ring(BLACK)),
            ],
        )?;
        Ok(())
    }
}
