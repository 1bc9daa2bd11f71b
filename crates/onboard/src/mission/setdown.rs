//! Set-downs around a near miss: the tip lifted off the plate, moved through the air and put
//! down again, so that it reaches the place where the search felt the bore without sliding.
//!
//! Why not slide there again: a tip sliding on the plate is pushed against the friction
//! `mu_k N` through the 0.65 m shaft. The moment its centre is over the bore the support and the
//! friction vanish together, and that push flings the tip's small lateral effective mass
//! `m_eff` across the bore while the normal push sinks the whole vehicle's mass `m`: the tip
//! moves `b = mu_k h m / m_eff` while it sinks the catch depth `h`, whatever the push and
//! however slowly it slides (`calibration::fling_mass_ratio`; 0.5 mm in the default world,
//! 1.1 mm on a plate with mu_k 0.33, more than a tight hole's play). A tip that is lowered onto
//! the bore from the air has no lateral push to fling it: over the bore it sinks, held by the
//! bore wall, to the thread start; on the plate it stops at the surface. So the depth the tip
//! reaches after a set-down says which, and a set-down that did not sink proves there is no
//! bore within the play of that point.
//!
//! The set-downs are put where the hole must be: at the point where the near miss was felt
//! (the estimated tip when the normal force dipped; over 79 near misses of 40 flights each in
//! the default world and on a mu_k 0.33 plate the true hole lay a median 0.4-0.5 mm from it,
//! at most 1.3 mm in nine of ten, `crates/sim/examples/near_miss.rs`), then on `rings` hexagonal
//! rings around it, `ring_spacing` capture radii apart, the points behind the tip's travel first
//! (the hole lies behind the felt point more often than ahead: the dip is felt as the tip
//! strikes the far rim).
//!
//! First the tip is held where the near miss was felt (`Check`, the reference on the tip and
//! the force control pushing for `dwell_s`): the dip of the normal force is felt as the tip
//! sinks, and a tip that sank the bore's depth was caught there and then. Otherwise each
//! set-down, in phases (each bounded by `phase_limit_s`):
//! - `Lift`: the normal setpoint steps from where the search's force control held it (inside
//!   the wall by the push over the position gain, about 4 cm) to `lift` above the plate, and
//!   the phase waits until the tip is half of that above it;
//! - `Move`: the lateral reference moves at `move_speed` to the point, and waits until the tip
//!   has settled within `position_tolerance` of it;
//! - `Lower`: the normal setpoint steps back to where the force control held it: the position
//!   loop pulls the tip down with the search's push, so it touches down at a few cm/s after
//!   the lift's millimetre; the phase ends when the tip is within a quarter of the lift of
//!   the plate (or below it);
//! - `Dwell`: `dwell_s` with the force control pushing again; then the tip's depth below the
//!   plate says whether it sank into the bore (`sink_depth`).
//!
//! Fixed-size, `no_std`, no allocation.

use serde::{Deserialize, Serialize};

/// Most set-down points (the centre and up to two rings: 1 + 6 + 12).
pub const MAX_POINTS: usize = 19;

/// Parameters of the set-downs after a near miss (`[search.set_down]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SetDownParams {
    /// Answer a near miss of the coverage search with set-downs (true) or with the sliding
    /// recheck of `[search.coverage]` (`recheck_*`, false).
    pub enabled: bool,
    /// Height of the tip above the plate while it moves, m. Default 1 mm: clear of the plate
    /// with room for the estimate's noise (+-0.1 mm in depth) and the plate's flatness.
    pub lift: f64,
    /// Speed of the lateral reference to the next point, m/s. Default 0.02.
    pub move_speed: f64,
    /// The tip must have settled this close to the point before it is lowered, m. Default
    /// 0.15 mm.
    pub position_tolerance: f64,
    /// Rings of points around the felt point (0, 1 or 2). Default 1.
    pub rings: u32,
    /// Distance between rings, and between neighbouring points of the first ring, in capture
    /// radii (`search.coverage.capture_radius`). Default 1: with the points' own capture discs
    /// the centre and one ring leave no gap within 1.87 capture radii of the felt point.
    pub ring_spacing: f64,
    /// Time the tip is pushed, held where the near miss was felt and after each touch-down,
    /// before its depth is read, s. Default 0.3: a caught tip sinks the bore's 3 mm under the
    /// 2.5 N push on 5.25 kg in about 0.11 s (0.08 s under the search's 4.5 N).
    pub dwell_s: f64,
    /// Depth below the plate's surface, after a set-down, that says the tip sank into the bore,
    /// m. Default 1 mm: above the catch depth (0.3 mm) and the depth estimate's noise, below
    /// the bore's depth to its thread start, which a caught tip reaches (3 mm for the M20 plate;
    /// read it off the hole's drawing).
    pub sink_depth: f64,
    /// Longest time of one phase of a set-down, s; past it the set-down goes on to the next
    /// phase (Lift, Move) or gives up (Lower). Default 1.
    pub phase_limit_s: f64,
}

impl Default for SetDownParams {
    fn default() -> Self {
        Self {
            enabled: true,
            lift: 0.001,
            move_speed: 0.02,
            position_tolerance: 1.5e-4,
            rings: 1,
            ring_spacing: 1.0,
            dwell_s: 0.3,
            sink_depth: 0.001,
            phase_limit_s: 1.0,
        }
    }
}

impl SetDownParams {
    /// Check the values; the error names the offending field.
    pub fn check(&self) -> Result<(), &'static str> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !(pos(self.lift) && self.lift <= 0.01) {
            return Err("search.set_down.lift");
        }
        if !pos(self.move_speed) {
            return Err("search.set_down.move_speed");
        }
        if !pos(self.position_tolerance) {
            return Err("search.set_down.position_tolerance");
        }
        if self.rings > 2 {
            return Err("search.set_down.rings");
        }
        if !(pos(self.ring_spacing) && self.ring_spacing <= 10.0) {
            return Err("search.set_down.ring_spacing");
        }
        if !(self.dwell_s.is_finite() && self.dwell_s >= 0.0) {
            return Err("search.set_down.dwell_s");
        }
        if !pos(self.sink_depth) {
            return Err("search.set_down.sink_depth");
        }
        if !pos(self.phase_limit_s) {
            return Err("search.set_down.phase_limit_s");
        }
        Ok(())
    }
}

/// Phase of the set-downs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SetDownPhase {
    /// No set-down under way.
    #[default]
    Idle,
    /// Held where the near miss was felt, pushed: did it sink there?
    Check,
    /// Lifting the tip off the plate.
    Lift,
    /// Moving the lifted tip to the next point.
    Move,
    /// Lowering the tip onto the point.
    Lower,
    /// Pushing the set-down tip, then reading its depth.
    Dwell,
}

impl SetDownPhase {
    /// Name used in telemetry.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Idle => "idle",
            Self::Check => "check",
            Self::Lift => "lift",
            Self::Move => "move",
            Self::Lower => "lower",
            Self::Dwell => "dwell",
        }
    }
}

/// Inputs of one control period (estimated quantities, H).
#[derive(Clone, Copy, Debug)]
pub struct SetDownInput {
    /// Estimated TCP (x out of the wall, y, z), m.
    pub p_tcp: [f64; 3],
    /// Estimated lateral TCP velocity (y, z), m/s.
    pub v_lateral: [f64; 2],
}

/// What the set-downs ask of the controller this period.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SetDownOutput {
    /// Phase.
    pub phase: SetDownPhase,
    /// The lateral TCP reference (y, z), m.
    pub p_lateral: [f64; 2],
    /// While the tip is to be off the plate or touching down: the TCP's normal setpoint (H x),
    /// m, in place of the force control's; `None` while the force control pushes.
    pub normal_setpoint: Option<f64>,
    /// The tip sank into the bore at this period's set-down (the hole is found); the set-downs
    /// have stopped.
    pub sank: bool,
}

/// The set-downs around one near miss at a time.
#[derive(Clone, Debug)]
pub struct SetDown {
    params: SetDownParams,
    phase: SetDownPhase,
    t: f64,
    points: [[f64; 2]; MAX_POINTS],
    len: usize,
    next: usize,
    x_surface: f64,
    x_pushed: f64,
    x_set: f64,
    p_ref: [f64; 2],
    count: u32,
}

impl SetDown {
    /// Idle set-downs.
    pub fn new(params: SetDownParams) -> Self {
        Self {
            params,
            phase: SetDownPhase::Idle,
            t: 0.0,
            points: [[0.0; 2]; MAX_POINTS],
            len: 0,
            next: 0,
            x_surface: 0.0,
            x_pushed: 0.0,
            x_set: 0.0,
            p_ref: [0.0; 2],
            count: 0,
        }
    }

    /// Parameters.
    pub fn params(&self) -> &SetDownParams {
        &self.params
    }

    /// Whether a set-down is under way.
    pub fn active(&self) -> bool {
        self.phase != SetDownPhase::Idle
    }

    /// Phase.
    pub fn phase(&self) -> SetDownPhase {
        self.phase
    }

    /// Set-downs made so far.
    pub fn count(&self) -> u32 {
        self.count
    }

    /// The points of the set-downs under way (the first `len`).
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points[..self.len]
    }

    /// The points around a near miss felt at `p` (H, y z) while the tip moved along `u` (a unit
    /// vector), with capture radius `c`, m: the felt point, then each ring's points, the
    /// ones behind the tip first. Non-finite inputs give no points.
    pub fn pattern(&self, p: [f64; 2], u: [f64; 2], c: f64) -> ([[f64; 2]; MAX_POINTS], usize) {
        let mut pts = [[0.0; 2]; MAX_POINTS];
        if !(p[0].is_finite() && p[1].is_finite() && c.is_finite() && c > 0.0) {
            return (pts, 0);
        }
        let nu = libm::hypot(u[0], u[1]);
        let u = if nu.is_finite() && nu > 1e-9 {
            [u[0] / nu, u[1] / nu]
        } else {
            [1.0, 0.0]
        };
        pts[0] = p;
        let mut len = 1;
        let spacing = self.params.ring_spacing * c;
        for ring in 1..=self.params.rings.min(2) as usize {
            let n = 6 * ring;
            let r = spacing * ring as f64;
            // Behind first (the angle pi from u), then alternately to either side.
            for k in 0..n {
                let step = k.div_ceil(2) as f64 * core::f64::consts::TAU / n as f64;
                let a = core::f64::consts::PI + if k % 2 == 1 { step } else { -step };
                let (s, co) = libm::sincos(a);
                // Rotate u by a.
                let d = [u[0] * co - u[1] * s, u[0] * s + u[1] * co];
                pts[len] = [p[0] + r * d[0], p[1] + r * d[1]];
                len += 1;
            }
        }
        (pts, len)
    }

    /// Start set-downs around a near miss felt at `p` while the tip moved along `u`, capture
    /// radius `c`; the tip is now at `p_tcp` (H) on a plate whose surface is at `x_surface`
    /// (H x), pushed with its TCP setpoint at `x_pushed`. Ignored while a set-down is under way
    /// or for non-finite inputs.
    pub fn start(
        &mut self,
        p: [f64; 2],
        u: [f64; 2],
        c: f64,
        p_tcp: [f64; 3],
        x_surface: f64,
        x_pushed: f64,
    ) {
        if self.active()
            || !(x_surface.is_finite()
                && x_pushed.is_finite()
                && p_tcp.iter().all(|v| v.is_finite()))
        {
            return;
        }
        let (pts, len) = self.pattern(p, u, c);
        if len == 0 {
            return;
        }
        self.points = pts;
        self.len = len;
        self.next = 0;
        self.x_surface = x_surface;
        self.x_pushed = x_pushed;
        self.x_set = x_pushed;
        self.p_ref = [p_tcp[1], p_tcp[2]];
        self.enter(SetDownPhase::Check);
    }

    /// Stop the set-downs (the search left, or the hole was found).
    pub fn stop(&mut self) {
        self.phase = SetDownPhase::Idle;
        self.len = 0;
        self.next = 0;
    }

    fn enter(&mut self, phase: SetDownPhase) {
        self.phase = phase;
        self.t = 0.0;
    }

    /// One control period of `dt` s.
    pub fn step(&mut self, dt: f64, inp: &SetDownInput) -> SetDownOutput {
        let pr = self.params;
        let finite =
            inp.p_tcp.iter().all(|v| v.is_finite()) && inp.v_lateral.iter().all(|v| v.is_finite());
        if !self.active() {
            return SetDownOutput::default();
        }
        if !finite {
            // Hold the references as they are this period.
            return self.output(false);
        }
        self.t += dt;
        let [x, y, z] = inp.p_tcp;
        let x_air = self.x_surface + pr.lift;
        let limit = self.t >= pr.phase_limit_s;
        // Held and pushed for the dwell: sunk below the plate by `sink_depth`, it is in the bore.
        let sunk = self.x_surface - x > pr.sink_depth;
        let mut sank = false;
        match self.phase {
            SetDownPhase::Idle => {}
            SetDownPhase::Check => {
                if self.t >= pr.dwell_s {
                    if sunk {
                        sank = true;
                        self.stop();
                    } else {
                        self.enter(SetDownPhase::Lift);
                    }
                }
            }
            SetDownPhase::Lift => {
                self.x_set = x_air;
                if x >= self.x_surface + 0.5 * pr.lift || limit {
                    self.enter(SetDownPhase::Move);
                }
            }
            SetDownPhase::Move => {
                let q = self.points[self.next];
                let d = [q[0] - self.p_ref[0], q[1] - self.p_ref[1]];
                let n = libm::hypot(d[0], d[1]);
                let s = pr.move_speed * dt;
                if n <= s {
                    self.p_ref = q;
                } else {
                    self.p_ref[0] += d[0] / n * s;
                    self.p_ref[1] += d[1] / n * s;
                }
                let settled = self.p_ref == q
                    && libm::hypot(y - q[0], z - q[1]) <= pr.position_tolerance
                    && libm::hypot(inp.v_lateral[0], inp.v_lateral[1]) <= 0.005;
                if settled || limit {
                    self.enter(SetDownPhase::Lower);
                }
            }
            SetDownPhase::Lower => {
                self.x_set = self.x_pushed;
                if x <= self.x_surface + 0.25 * pr.lift {
                    self.enter(SetDownPhase::Dwell);
                } else if limit {
                    self.stop();
                }
            }
            SetDownPhase::Dwell => {
                if self.t >= pr.dwell_s {
                    self.count = self.count.wrapping_add(1);
                    if sunk {
                        sank = true;
                        self.stop();
                    } else {
                        self.next += 1;
                        if self.next < self.len {
                            self.enter(SetDownPhase::Lift);
                        } else {
                            self.stop();
                        }
                    }
                }
            }
        }
        self.output(sank)
    }

    fn output(&self, sank: bool) -> SetDownOutput {
        SetDownOutput {
            phase: self.phase,
            p_lateral: self.p_ref,
            normal_setpoint: match self.phase {
                SetDownPhase::Lift | SetDownPhase::Move | SetDownPhase::Lower => Some(self.x_set),
                _ => None,
            },
            sank,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pattern_starts_at_the_felt_point_then_behind_it() {
        let s = SetDown::new(SetDownParams::default());
        let (pts, len) = s.pattern([0.01, 0.0], [1.0, 0.0], 0.001);
        assert_eq!(len, 7);
        assert_eq!(pts[0], [0.01, 0.0]);
        // Behind the travel along +y.
        assert!((pts[1][0] - 0.009).abs() < 1e-12 && pts[1][1].abs() < 1e-12);
        for p in &pts[1..len] {
            let r = libm::hypot(p[0] - 0.01, p[1]);
            assert!((r - 0.001).abs() < 1e-12);
        }
        // Neighbours on the ring are one spacing apart: no gap for the 1 mm capture discs.
        let two = SetDown::new(SetDownParams {
            rings: 2,
            ..SetDownParams::default()
        });
        assert_eq!(two.pattern([0.0; 2], [0.0, 1.0], 0.001).1, 19);
        assert_eq!(s.pattern([f64::NAN, 0.0], [1.0, 0.0], 0.001).1, 0);
    }

    /// A tip that follows its setpoints at once: on the plate at x = 0 unless over a bore at
    /// `hole` (capture radius 1 mm), where it sinks to 3 mm.
    fn fly(hole: [f64; 2]) -> (bool, u32) {
        let mut s = SetDown::new(SetDownParams::default());
        s.start([0.0, 0.0], [1.0, 0.0], 0.001, [0.0; 3], 0.0, -0.005);
        let dt = 0.004;
        let mut tip = [0.0, 0.0, 0.0];
        for _ in 0..20_000 {
            let out = s.step(
                dt,
                &SetDownInput {
                    p_tcp: tip,
                    v_lateral: [0.0; 2],
                },
            );
            if !s.active() {
                return (out.sank, s.count());
            }
            tip[1] = out.p_lateral[0];
            tip[2] = out.p_lateral[1];
            let floor = if libm::hypot(tip[1] - hole[0], tip[2] - hole[1]) < 0.001 {
                -0.003
            } else {
                0.0
            };
            tip[0] = out.normal_setpoint.unwrap_or(-0.005).max(floor);
        }
        panic!("the set-downs did not end");
    }

    #[test]
    fn a_set_down_over_the_bore_sinks_and_one_on_the_plate_does_not() {
        // Hole 1.2 mm behind the felt point: the centre misses it, the first ring point finds it.
        assert_eq!(fly([-0.0012, 0.0]), (true, 2));
        // Hole at 1.5 mm across: a ring point 60 degrees round finds it.
        let (sank, n) = fly([0.0, 0.0015]);
        assert!(sank && n <= 7, "{n}");
        // No hole within reach: all seven set-downs, none sinks.
        assert_eq!(fly([0.01, 0.0]), (false, 7));
    }

    #[test]
    fn bad_values_are_named() {
        let bad = SetDownParams {
            lift: f64::NAN,
            ..SetDownParams::default()
        };
        assert_eq!(bad.check(), Err("search.set_down.lift"));
        let bad = SetDownParams {
            rings: 3,
            ..SetDownParams::default()
        };
        assert_eq!(bad.check(), Err("search.set_down.rings"));
        assert!(SetDownParams::default().check().is_ok());
    }
}
