//! In-hole detection, Eqs. (19)-(21), with the 1 s persistence rules of Sec. V-B.

use super::{SlidingExtrema, indicator};
use crate::math::ExpMemo;
use serde::{Deserialize, Serialize};

/// Samples the hole detector's window can hold: 3 s at 250 Hz, the longest window the
/// calibration sets (`calibration.hole_window_max_s`).
pub const HOLE_WINDOW_CAPACITY: usize = 768;

/// Hole detector parameters (Table I).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HoleParams {
    /// Reference lateral envelope eps_par,0 of (19), m. Table I: 1 cm.
    pub envelope0: f64,
    /// Wall-distance normalisation d_w,0 of (20), m. Table I: 5 mm.
    pub dw0: f64,
    /// Weight c4 of the lateral envelope. Table I: 2.
    pub c4: f64,
    /// Weight c5 of the wall distance. Table I: 1.
    pub c5: f64,
    /// Threshold alpha_h,thresh, in (0, 1). Table I: 0.4.
    pub threshold: f64,
    /// Time alpha_h must stay above the threshold, s. Sec. V-B: 1 s.
    pub hold_s: f64,
    /// Time contact must have been detected, s. Sec. V-B: 1 s.
    pub contact_hold_s: f64,
    /// Window of the lateral envelope, s. Not in the paper; default 0.5 s: at the search speed
    /// (2 cm/s) a sliding tip spans the full 1 cm reference envelope in that time.
    pub window_s: f64,
    /// Time constant of the wall-position estimate from the sliding TCP, s. Not in the paper;
    /// default 0.5 s.
    pub wall_filter_s: f64,
    /// Lateral TCP speed above which the tip counts as sliding (wall estimate updated), m/s.
    /// Not in the paper; default 3 mm/s.
    pub sliding_speed: f64,
    /// Sliding time before the wall estimate is valid, s. Not in the paper; default 0.5 s.
    pub wall_valid_s: f64,
    /// Depth below the learnt wall the tip must have sunk for the in-hole decision, m; 0 leaves
    /// the decision to Eqs. (19)-(21) alone (the paper's, `configs/paper.toml`). Not in the
    /// paper; default 1 mm: a tip caught in the bore sinks to where the thread starts (3 mm for
    /// the M20 plate; read it off the hole's drawing), one held on the plate by friction or by a
    /// hard stop stays at the plate's surface, so this vetoes the detections a stuck tip makes
    /// before a hole test is started on it (the same depth the set-downs decide by,
    /// `search.set_down.sink_depth`). Applied only once the wall estimate is valid and was
    /// learnt over `wall_min_travel`; a sample deeper than this below such a wall does not
    /// teach it (the paper's estimate, with 0, follows the tip into the bore).
    pub min_depth: f64,
    /// Lateral extent the wall estimate must have been learnt over before `min_depth` uses it,
    /// m. Not in the paper; default 5 mm: more than a bore's play and the estimate's noise, so a
    /// tip that dropped into the bore at the first touch and jiggles there (its estimate
    /// reading as sliding) has not taught the wall its own depth.
    pub wall_min_travel: f64,
}

impl Default for HoleParams {
    fn default() -> Self {
        Self {
            envelope0: 0.01,
            dw0: 0.005,
            c4: 2.0,
            c5: 1.0,
            threshold: 0.4,
            hold_s: 1.0,
            contact_hold_s: 1.0,
            window_s: 0.5,
            wall_filter_s: 0.5,
            sliding_speed: 0.003,
            wall_valid_s: 0.5,
            min_depth: 0.001,
            wall_min_travel: 0.005,
        }
    }
}

/// Inputs (estimated quantities in H).
#[derive(Clone, Copy, Debug)]
pub struct HoleInput {
    /// Estimated TCP position in H, m.
    pub p_tcp: [f64; 3],
    /// Estimated lateral (y-z) TCP speed, m/s.
    pub lateral_speed: f64,
    /// Contact detector's decision and how long it has held, s.
    pub contact_time: Option<f64>,
    /// Whether the wall estimate may learn from this sample (the tip slides on the surface).
    pub learn_wall: bool,
}

/// Output of one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HoleOutput {
    /// eps_par of (19), clamped.
    pub envelope: f64,
    /// d_w of (20), clamped; `None` while the wall estimate is invalid.
    pub wall_distance: Option<f64>,
    /// alpha_h of (21).
    pub confidence: f64,
    /// Time alpha_h has stayed above the threshold, s.
    pub above_time: f64,
    /// In-hole decision: contact >= 1 s and alpha_h above the threshold >= 1 s.
    pub in_hole: bool,
    /// Estimated wall position H p~_wall,x, m (NaN-free; 0 until valid).
    pub wall_x: f64,
}

/// Detector state.
#[derive(Clone, Debug)]
pub struct HoleDetector {
    params: HoleParams,
    y: SlidingExtrema<HOLE_WINDOW_CAPACITY>,
    z: SlidingExtrema<HOLE_WINDOW_CAPACITY>,
    wall_x: f64,
    wall_time: f64,
    wall_box: [[f64; 2]; 2],
    wall_spanned: bool,
    above: f64,
    out: HoleOutput,
    exp_wall: ExpMemo,
}

impl HoleDetector {
    /// A detector; its window is `params.window_s` of time at any control rate.
    pub fn new(params: HoleParams) -> Self {
        Self {
            params,
            y: SlidingExtrema::new(params.window_s),
            z: SlidingExtrema::new(params.window_s),
            wall_x: 0.0,
            wall_time: 0.0,
            wall_box: [[0.0; 2]; 2],
            wall_spanned: false,
            above: 0.0,
            out: HoleOutput::default(),
            exp_wall: ExpMemo::new(),
        }
    }

    /// Forget the lateral history and the persistence timer (keeps the wall estimate).
    pub fn reset_window(&mut self) {
        self.y.clear();
        self.z.clear();
        self.above = 0.0;
        self.out.above_time = 0.0;
        self.out.in_hole = false;
    }

    /// Forget everything, the wall estimate included.
    pub fn reset(&mut self) {
        self.reset_window();
        self.wall_x = 0.0;
        self.wall_time = 0.0;
        self.wall_box = [[0.0; 2]; 2];
        self.wall_spanned = false;
        self.out = HoleOutput::default();
    }

    /// Last output.
    pub fn output(&self) -> HoleOutput {
        self.out
    }

    /// Set the reference envelope eps_par,0 of (19) (the calibration's, `crate::calibration`), m;
    /// a non-positive or non-finite value is ignored.
    pub fn set_envelope0(&mut self, envelope0: f64) {
        if envelope0.is_finite() && envelope0 > 0.0 {
            self.params.envelope0 = envelope0;
        }
    }

    /// Set the window of the lateral envelope (the calibration's, `crate::calibration`), s; a
    /// non-positive or non-finite value is ignored.
    pub fn set_window(&mut self, window_s: f64) {
        if window_s.is_finite() && window_s > 0.0 && window_s != self.y.window() {
            self.params.window_s = window_s;
            self.y.set_window(window_s);
            self.z.set_window(window_s);
        }
    }

    /// Whether the wall estimate is valid and was learnt over `wall_min_travel` of the plate:
    /// `min_depth` applies from then on.
    pub fn wall_travelled(&self) -> bool {
        self.wall_valid() && self.wall_spanned
    }

    /// Whether the depth veto applies: `min_depth` is on and the wall travelled.
    fn veto_armed(&self) -> bool {
        self.params.min_depth > 0.0 && self.wall_travelled()
    }

    /// Whether the wall estimate is valid.
    pub fn wall_valid(&self) -> bool {
        self.wall_time >= self.params.wall_valid_s
    }

    /// One step.
    pub fn step(&mut self, dt: f64, inp: &HoleInput) -> HoleOutput {
        let p = &self.params;
        let [x, y, z] = inp.p_tcp;
        if !(x.is_finite() && y.is_finite() && z.is_finite()) {
            return self.out;
        }
        self.y.push(y, dt);
        self.z.push(z, dt);
        // A tip deeper than `min_depth` below the wall learnt so far is in the bore or sinking
        // over it, not on the plate: the wall does not follow it down.
        let below = self.veto_armed() && self.wall_x - x > p.min_depth;
        if inp.learn_wall && inp.lateral_speed > p.sliding_speed && !below {
            if self.wall_time <= 0.0 {
                self.wall_x = x;
                self.wall_box = [[y, z], [y, z]];
                self.wall_spanned = p.wall_min_travel <= 0.0;
            } else {
                // The box of the learning samples only grows: once it spans the travel it does.
                if !self.wall_spanned {
                    let b = [
                        [self.wall_box[0][0].min(y), self.wall_box[0][1].min(z)],
                        [self.wall_box[1][0].max(y), self.wall_box[1][1].max(z)],
                    ];
                    self.wall_box = b;
                    self.wall_spanned =
                        libm::hypot(b[1][0] - b[0][0], b[1][1] - b[0][1]) >= p.wall_min_travel;
                }
                let a = 1.0 - self.exp_wall.exp(-dt / p.wall_filter_s);
                let w = self.wall_x + a * (x - self.wall_x);
                // Between extreme samples `x - wall_x` overflows: keep the estimate NaN-free.
                if w.is_finite() {
                    self.wall_x = w;
                }
            }
            self.wall_time += dt;
        }
        // (19), sign flipped: 1 when the tip does not move laterally, 0 at the 1 cm envelope.
        let envelope = if self.y.full() {
            let spread = libm::hypot(self.y.spread(), self.z.spread());
            indicator((p.envelope0 - spread) / p.envelope0)
        } else {
            0.0
        };
        // (20): positive when the TCP is deeper than the wall (H x points out of the wall).
        let wall_distance = if self.wall_valid() {
            Some(indicator((self.wall_x - x) / p.dw0))
        } else {
            None
        };
        // (21)
        let confidence = match wall_distance {
            None => envelope,
            Some(dw) => (p.c4 * envelope + p.c5 * dw) / (p.c4 + p.c5),
        };
        if confidence > p.threshold && self.y.full() {
            self.above += dt;
        } else {
            self.above = 0.0;
        }
        let contact_ok = inp.contact_time.is_some_and(|t| t >= p.contact_hold_s);
        let deep = !self.veto_armed() || self.wall_x - x > p.min_depth;
        let in_hole = contact_ok && self.above >= p.hold_s && deep;
        self.out = HoleOutput {
            envelope,
            wall_distance,
            confidence,
            above_time: self.above,
            in_hole,
            wall_x: self.wall_x,
        };
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocked_tip_is_detected_only_after_one_second() {
        let mut d = HoleDetector::new(HoleParams::default());
        let mut t = 0.0;
        // Sliding at 2 cm/s for 2 s: the wall is learnt, no detection.
        for k in 0..500 {
            let y = 0.02 * k as f64 * 0.004;
            let out = d.step(
                0.004,
                &HoleInput {
                    p_tcp: [0.0, y, 0.0],
                    lateral_speed: 0.02,
                    contact_time: Some(t),
                    learn_wall: true,
                },
            );
            assert!(!out.in_hole);
            t += 0.004;
        }
        assert!(d.wall_valid());
        // Tip stops 2 mm deeper: in hole after window (0.5 s) + 1 s.
        let mut first = None;
        for k in 0..500 {
            let out = d.step(
                0.004,
                &HoleInput {
                    p_tcp: [-0.002, 0.04, 0.0],
                    lateral_speed: 0.0,
                    contact_time: Some(t),
                    learn_wall: true,
                },
            );
            t += 0.004;
            if out.in_hole && first.is_none() {
                first = Some(k as f64 * 0.004);
            }
        }
        let first = first.expect("never detected");
        assert!(first > 1.0 && first < 1.6, "detected after {first} s");
    }

    /// Slide 2 s on the plate at depth 0, then hold the tip still at `depth` below it, its
    /// estimate jiggling laterally (a tip in the bore's play); whether the detector fires.
    fn held_at(params: HoleParams, depth: f64) -> bool {
        let mut d = HoleDetector::new(params);
        let mut t = 0.0;
        let mut fired = false;
        for k in 0..1500 {
            let sliding = k < 500;
            let y = if sliding {
                0.02 * k as f64 * 0.004
            } else {
                0.04 + 2e-4 * libm::sin(k as f64)
            };
            let out = d.step(
                0.004,
                &HoleInput {
                    p_tcp: [if sliding { 0.0 } else { -depth }, y, 0.0],
                    // The jiggle reads as sliding: the wall must not follow the tip down.
                    lateral_speed: if sliding { 0.02 } else { 0.01 },
                    contact_time: Some(t),
                    learn_wall: true,
                },
            );
            fired |= out.in_hole;
            t += 0.004;
        }
        fired
    }

    #[test]
    fn a_still_tip_on_the_plate_is_not_in_the_hole_and_one_sunk_into_the_bore_is() {
        let p = HoleParams::default();
        // Held by friction at the plate's surface: vetoed by the depth.
        assert!(!held_at(p, 0.0));
        // Sunk 3 mm to the thread start: in the hole, though the estimate jiggles.
        assert!(held_at(p, 0.003));
        // The paper's decision alone (min_depth 0): the still tip on the plate fires it.
        assert!(held_at(
            HoleParams {
                min_depth: 0.0,
                ..p
            },
            0.0
        ));
    }
}
