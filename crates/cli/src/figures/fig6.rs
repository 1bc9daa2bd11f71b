//! Fig. 6: TCP position, estimated forces and estimated torques with the mission states shaded.

// DrawResult by name: the plotters prelude has one too.
use super::common::{DrawResult, *};
use crate::signals::*;
use aeroscrew_onboard::MissionState;
use aeroscrew_sim::campaign::quantile;
use aeroscrew_sim::flight::FlightLog;
use aeroscrew_sim::{FlightResult, SimConfig};
use plotters::coord::Shift;
use plotters::prelude::*;

pub(super) struct Fig6<'a> {
    pub(super) r: &'a FlightResult,
    pub(super) log: &'a FlightLog,
    pub(super) cfg: &'a SimConfig,
}

impl Figure for Fig6<'_> {
    fn name(&self) -> &'static str {
        "fig6"
    }
    fn size(&self) -> (u32, u32) {
        (WIDTH, 1450)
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
                "Fig. 6 (simulated): TCP position, estimated forces and torques\n{}, {}",
                flight_label(self.r),
                self.r.outcome.as_str()
            ),
            &state_entries(&states_in(&segs)),
        )?;
        let rows = rows(&body, 4);
        let xr = time_range(s, 0.0);
        let x_desc = Some("time [s]");

        // Position in H: the normal axis (the approach, metres) and the lateral axes (the search
        // motion, millimetres) on axes of their own, so the +-3 cm of the search is not squeezed
        // onto the approach's half metre. The lateral axis spans what happens in contact; the
        // approach and the return, which may run off it, are clipped.
        let est_x = runs(s, 0.0, |v| Some(v.onboard.p_ht.x));
        let des_x = runs(s, 0.0, |v| Some(v.onboard.p_ht_des.x));
        let yr = y_range(est_x.iter().chain(des_x.iter()), 0.1);
        let (plot, leg) = &rows[0];
        let mut c = chart(plot, xr.clone(), yr, x_label_area(0, 4))?;
        bands(&mut c, &segs, 0.0, |st| Some(state_style(st).0))?;
        mesh(&mut c, None, "TCP x in H [m]")?;
        dashed(&mut c, &des_x, C_X.stroke_width(2))?;
        lines(&mut c, &est_x, C_X.stroke_width(2))?;
        legend_column(
            leg,
            &[
                entry("x (normal)", Glyph::Line(C_X)),
                entry("desired", Glyph::Dashed(C_GREY)),
                entry("estimated", Glyph::Line(C_GREY)),
            ],
        )?;

        const MM: f64 = 1e3;
        let lateral = [
            runs(s, 0.0, |v| Some(MM * v.onboard.p_ht.y)),
            runs(s, 0.0, |v| Some(MM * v.onboard.p_ht.z)),
        ];
        let lateral_des = [
            runs(s, 0.0, |v| Some(MM * v.onboard.p_ht_des.y)),
            runs(s, 0.0, |v| Some(MM * v.onboard.p_ht_des.z)),
        ];
        let in_contact = |v: &aeroscrew_sim::flight::LogSample| {
            !matches!(v.state, MissionState::TrajectoryTracking)
        };
        let span: Vec<Vec<(f64, f64)>> = [
            runs(s, 0.0, |v| in_contact(v).then_some(MM * v.onboard.p_ht.y)),
            runs(s, 0.0, |v| in_contact(v).then_some(MM * v.onboard.p_ht.z)),
            runs(s, 0.0, |v| {
                in_contact(v).then_some(MM * v.onboard.p_ht_des.y)
            }),
            runs(s, 0.0, |v| {
                in_contact(v).then_some(MM * v.onboard.p_ht_des.z)
            }),
        ]
        .into_iter()
        .flatten()
        .collect();
        let yr = if span.is_empty() {
            y_range(lateral.iter().flatten(), 10.0)
        } else {
            y_range(span.iter(), 10.0)
        };
        let (plot, leg) = &rows[1];
        let mut c = chart(plot, xr.clone(), yr, x_label_area(1, 4))?;
        bands(&mut c, &segs, 0.0, |st| Some(state_style(st).0))?;
        mesh(&mut c, None, "TCP y, z in H [mm]")?;
        for (k, col) in [C_Y, C_Z].into_iter().enumerate() {
            dashed(&mut c, &lateral_des[k], col.stroke_width(2))?;
            lines(&mut c, &lateral[k], col.stroke_width(2))?;
        }
        legend_column(
            leg,
            &[
                entry("y (lateral)", Glyph::Line(C_Y)),
                entry("z (lateral)", Glyph::Line(C_Z)),
                entry("desired", Glyph::Dashed(C_GREY)),
                entry("estimated", Glyph::Line(C_GREY)),
                entry("axis: in contact", Glyph::Thin(WHITE)),
            ],
        )?;

        // Estimated external force in H, desired contact force, force-sensor truth.
        let f = [
            runs(s, 0.0, |v| Some(v.onboard.f_ext_w.x)),
            runs(s, 0.0, |v| Some(v.onboard.f_ext_w.y)),
            runs(s, 0.0, |v| Some(v.onboard.f_ext_w.z)),
        ];
        let f_des = runs(s, 0.0, |v| v.onboard.f_des);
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
        let (plot, leg) = &rows[2];
        let mut c = chart(plot, xr.clone(), yr, x_label_area(2, 4))?;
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
                    format!(
                        "desired f_x ({} N, sliding {} N)",
                        self.cfg.mission.contact_force, self.cfg.mission.search_contact_force
                    ),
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
        let (plot, leg) = &rows[3];
        let mut c = chart(plot, xr, yr, x_label_area(3, 4))?;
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
