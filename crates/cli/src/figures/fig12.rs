//! Fig. 12 (not in the paper): one flight's coverage map as it stood when the hole was found,
//! the probability that the hole is in each cell and has not yet been passed, as a fraction of
//! the prior there, with the estimated TCP track the map was updated from.

// DrawResult by name: the plotters prelude has one too.
use super::common::{DrawResult, *};
use aeroscrew_sim::FlightResult;
use aeroscrew_sim::flight::FlightLog;
use plotters::coord::Shift;
use plotters::prelude::*;

pub(super) struct Fig12<'a> {
    pub(super) r: &'a FlightResult,
    pub(super) log: &'a FlightLog,
}

impl Fig12<'_> {
    /// Drawn only for a flight whose map was recorded.
    pub(super) fn drawable(&self) -> bool {
        self.log.coverage_prior.is_some() && self.log.coverage_last.is_some()
    }
}

impl Figure for Fig12<'_> {
    fn name(&self) -> &'static str {
        "fig12"
    }
    fn size(&self) -> (u32, u32) {
        (1200, 1000)
    }
    fn draw<DB>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static,
    {
        let (Some(prior), Some(map)) = (&self.log.coverage_prior, &self.log.coverage_last) else {
            return Ok(());
        };
        let [ny, nz] = map.size;
        let total: f64 = prior.mass.iter().map(|&m| f64::from(m)).sum();
        let left: f64 = map.mass.iter().map(|&m| f64::from(m)).sum();
        let when = if map.at_hole_test {
            format!("entering the last Hole Test at {:.1} s", map.t)
        } else {
            format!("at the end of the flight, {:.1} s (no Hole Test)", map.t)
        };
        let title = format!(
            "Fig. 12 (simulated, not in the paper): coverage map {when}\n{}; {:.0} % of the prior left unsearched",
            flight_label(self.r),
            if total > 0.0 {
                100.0 * left / total
            } else {
                0.0
            }
        );
        let body = titled(root, &title)?;
        let (w, _) = body.dim_in_pixel();
        let (plot, side) = body.split_horizontally(w - LEGEND_W);
        let lo = map.origin;
        let hi = [lo[0] + map.cell * ny as f64, lo[1] + map.cell * nz as f64];
        // The track the map was updated from, up to the moment of the map.
        let upto = self.log.samples.partition_point(|v| v.onboard.t <= map.t);
        let track = search_track(&self.log.samples[..upto], |v| {
            (v.onboard.p_ht.y, v.onboard.p_ht.z)
        });
        let hole = (self.log.hole_h[0], self.log.hole_h[1]);
        let (xr, yr) = square_range([(lo[0], lo[1]), (hi[0], hi[1]), hole].into_iter(), 0.01);
        let mut c = ChartBuilder::on(&plot)
            .margin(14)
            .x_label_area_size(62)
            .y_label_area_size(100)
            .build_cartesian_2d(xr, yr)?;
        c.configure_mesh()
            .disable_mesh()
            .label_style((FONT, 18))
            .axis_desc_style((FONT, 20))
            .x_desc("y in H [m] (from the expected hole)")
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .y_desc("z in H [m]")
            .draw()?;
        let colour = |f: f64| ViridisRGB::get_color_normalized(f, 0.0, 1.0);
        let mut cells = Vec::with_capacity(ny * nz);
        for j in 0..nz {
            for i in 0..ny {
                let k = j * ny + i;
                let p = f64::from(prior.mass.get(k).copied().unwrap_or(0.0));
                if p <= 0.0 {
                    continue;
                }
                let f = (f64::from(map.mass[k]) / p).clamp(0.0, 1.0);
                let a = (lo[0] + i as f64 * map.cell, lo[1] + j as f64 * map.cell);
                let b = (a.0 + map.cell, a.1 + map.cell);
                cells.push(Rectangle::new([a, b], colour(f).filled()));
            }
        }
        c.draw_series(cells)?;
        lines(&mut c, &track, WHITE.mix(0.8).stroke_width(1))?;
        c.draw_series([Circle::new(hole, 9, RED.stroke_width(3))])?;
        c.draw_series([Cross::new(hole, 5, RED.stroke_width(2))])?;
        legend_column(
            &side,
            &[
                entry("TCP, estimated,", Glyph::Line(C_GREY)),
                entry("  in Search Pattern", Glyph::Thin(WHITE)),
                entry("true hole", Glyph::Ring(RED)),
                entry("colour: fraction of", Glyph::Thin(WHITE)),
                entry("  the prior left", Glyph::Thin(WHITE)),
                entry("  (1 unsearched,", Glyph::Thin(WHITE)),
                entry("  0 searched)", Glyph::Thin(WHITE)),
            ],
        )?;
        colour_bar(&side, 1.0, colour, "prior left [-]")?;
        Ok(())
    }
}
