//! Fig. 8: yaw attitude error and commanded yaw torque with and without wrench coupling.

// DrawResult by name: the plotters prelude has one too.
use super::common::{DrawResult, *};
use crate::signals::*;
use aeroscrew_onboard::MissionState;
use aeroscrew_sim::flight::FlightLog;
use plotters::coord::Shift;
use plotters::prelude::*;

/// Seconds shown after the later flight's detachment.
pub(super) const FIG8_AFTER_S: f64 = 5.0;
/// Time constant of the low-pass on the commanded yaw torque in Fig. 8, s: the command carries
/// the estimator's noise, which would hide the slow build-up the figure is about.
pub(super) const FIG8_TORQUE_TAU_S: f64 = 0.1;

pub(super) struct Fig8<'a> {
    /// Coupling on.
    pub(super) with: &'a FlightLog,
    /// Coupling off, same seed and hole.
    pub(super) without: &'a FlightLog,
    pub(super) seed: u64,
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

    pub(super) fn drawable(&self) -> bool {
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
                "Fig. 8 (simulated): onboard yaw attitude error and yaw torque without (blue) and with (red) wrench coupling; seed {}",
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
        mesh(&mut c, None, "yaw attitude error, onboard [deg]")?;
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
