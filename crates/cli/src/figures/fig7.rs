//! Fig. 7: contact confidence and hole confidence with their thresholds and indicators.

// DrawResult by name: the plotters prelude has one too.
use super::common::{DrawResult, *};
use crate::signals::*;
use aeroscrew_onboard::MissionState;
use aeroscrew_sim::flight::{FlightLog, LogSample};
use aeroscrew_sim::{FlightResult, SimConfig};
use plotters::coord::Shift;
use plotters::prelude::*;

pub(super) struct Fig7<'a> {
    pub(super) r: &'a FlightResult,
    pub(super) log: &'a FlightLog,
    pub(super) cfg: &'a SimConfig,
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
                "Fig. 7 (simulated): contact (top) and hole (bottom) confidence\n{}",
                flight_label(self.r)
            ),
            &state_entries(&states_in(&segs)),
        )?;
        let rows = rows(&body, 2);
        let xr = time_range(s, 0.0);

        // A detector quantity is drawn only where the mission uses it, so a frozen or idle value
        // does not read as a measurement: Δp_⊥ is not used in Screwing and Detaching (the tip
        // sinking into the bore is not a position error, Sec. VI-B), and the hole detector
        // decides only in Contact and Search Pattern (Hole Test runs its own test).
        let position_used =
            |v: &LogSample| !matches!(v.state, MissionState::Screwing | MissionState::Detaching);
        let hole_used =
            |v: &LogSample| matches!(v.state, MissionState::Contact | MissionState::SearchPattern);
        let ind = [
            runs(s, 0.0, |v| {
                position_used(v).then_some(v.onboard.contact.dp_perp)
            }),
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
                entry("Δp_⊥ (14), not used in", Glyph::Thin(C_X)),
                entry("  Screwing, Detaching", Glyph::Thin(WHITE)),
                entry("ε_⊥ (15)", Glyph::Thin(C_TRUTH)),
                entry("f_⊥ (16)", Glyph::Thin(C_Z)),
            ],
        )?;

        let env = runs(s, 0.0, |v| hole_used(v).then_some(v.onboard.hole.envelope));
        let dw = runs(s, 0.0, |v| {
            v.onboard.hole.wall_distance.filter(|_| hole_used(v))
        });
        let alpha = runs(s, 0.0, |v| {
            hole_used(v).then_some(v.onboard.hole.confidence)
        });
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
                entry("drawn where used:", Glyph::Thin(WHITE)),
                entry("  Contact, Search Pattern", Glyph::Thin(WHITE)),
            ],
        )?;
        Ok(())
    }
}
