//! Contact detection, Eqs. (14)-(18).

use super::{SlidingExtrema, WINDOW_CAPACITY, indicator};
use serde::{Deserialize, Serialize};

/// Contact detector parameters (Table I).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactParams {
    /// Normalisation Delta p_0 of the normal position error (14), m. Table I: 2 cm.
    pub dp0: f64,
    /// Reference envelope width eps_perp,0 of (15), m. Table I: 1 cm.
    pub envelope0: f64,
    /// Desired contact force H f_x bar normalising (16), N. Table I: 2 N.
    pub f_norm: f64,
    /// Weight c1 of the position error. Table I: 2.
    pub c1: f64,
    /// Weight c2 of the envelope. Table I: 2.
    pub c2: f64,
    /// Weight c3 of the force. Table I: 5.
    pub c3: f64,
    /// Threshold alpha_c,thresh of (18), in (0, 1). Table I: 0.4.
    pub threshold: f64,
    /// Window of the envelope (the paper's "last N estimates"), s. Not in the paper; default
    /// 0.5 s, long enough to see the free-flight wobble, short enough to react within the approach.
    pub window_s: f64,
    /// Time alpha_c must stay above the threshold before contact is declared, s. Not in the paper;
    /// default 0.1 s (a debounce against single noisy samples).
    pub on_delay_s: f64,
    /// Time alpha_c must stay below the threshold before contact is declared lost, s. Not in the
    /// paper; default 0.3 s, so that stick-slip and one bounce do not drop the contact.
    pub off_delay_s: f64,
}

impl Default for ContactParams {
    fn default() -> Self {
        Self {
            dp0: 0.02,
            envelope0: 0.01,
            f_norm: 2.0,
            c1: 2.0,
            c2: 2.0,
            c3: 5.0,
            threshold: 0.4,
            window_s: 0.5,
            on_delay_s: 0.1,
            off_delay_s: 0.3,
        }
    }
}

/// Inputs, all estimated or desired (never true) quantities in H.
#[derive(Clone, Copy, Debug)]
pub struct ContactInput {
    /// Estimated TCP normal position H p~_T,x, m.
    pub p_tcp_x: f64,
    /// Desired TCP normal position H p-bar_T,x, m.
    pub p_tcp_des_x: f64,
    /// Desired TCP normal velocity H v-bar_x, m/s (negative: towards the wall).
    pub v_tcp_des_x: f64,
    /// Estimated contact force H f~_x, N (positive: the wall pushes the vehicle out).
    pub f_x: f64,
    /// Whether the position-error indicator (14) is used; off once screwing starts (Sec. VI-B).
    pub use_position_error: bool,
}

/// Detector output of one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactOutput {
    /// Delta p_perp of (14), clamped.
    pub dp_perp: f64,
    /// eps_perp of (15), clamped.
    pub envelope: f64,
    /// f_perp of (16), clamped.
    pub force: f64,
    /// alpha_c of (17).
    pub confidence: f64,
    /// Debounced decision (18).
    pub in_contact: bool,
    /// How long the decision has been `in_contact` without interruption, s.
    pub contact_time: f64,
}

/// Contact detector state.
#[derive(Clone, Debug)]
pub struct ContactDetector {
    params: ContactParams,
    window: SlidingExtrema<WINDOW_CAPACITY>,
    above: f64,
    below: f64,
    out: ContactOutput,
}

impl ContactDetector {
    /// A detector; its window is `params.window_s` of time at any control rate.
    pub fn new(params: ContactParams) -> Self {
        Self {
            params,
            window: SlidingExtrema::new(params.window_s),
            above: 0.0,
            below: 0.0,
            out: ContactOutput::default(),
        }
    }

    /// Forget the history.
    pub fn reset(&mut self) {
        self.window.clear();
        self.above = 0.0;
        self.below = 0.0;
        self.out = ContactOutput::default();
    }

    /// Last output.
    pub fn output(&self) -> ContactOutput {
        self.out
    }

    /// The threshold alpha_c,thresh of (18) in use.
    pub fn threshold(&self) -> f64 {
        self.params.threshold
    }

    /// Set alpha_c,thresh (the calibration's, `crate::calibration`); a value outside (0, 1) is
    /// ignored.
    pub fn set_threshold(&mut self, threshold: f64) {
        if threshold > 0.0 && threshold < 1.0 {
            self.params.threshold = threshold;
        }
    }

    /// One step.
    pub fn step(&mut self, dt: f64, inp: &ContactInput) -> ContactOutput {
        let p = &self.params;
        self.window.push(inp.p_tcp_x, dt);
        // (14), sign flipped: positive when the TCP is held out of a desired position in the wall.
        let dp_perp = if inp.use_position_error && inp.v_tcp_des_x <= 0.0 {
            indicator((inp.p_tcp_x - inp.p_tcp_des_x) / p.dp0)
        } else {
            0.0
        };
        // (15): 1 when the TCP does not move along the normal, 0 at an envelope of eps_perp,0.
        let envelope = if self.window.full() {
            indicator((p.envelope0 - self.window.spread()) / p.envelope0)
        } else {
            0.0
        };
        // (16)
        let force = indicator(inp.f_x / p.f_norm);
        let c1 = if inp.use_position_error { p.c1 } else { 0.0 };
        let confidence = (c1 * dp_perp + p.c2 * envelope + p.c3 * force) / (c1 + p.c2 + p.c3);
        if confidence > p.threshold {
            self.above += dt;
            self.below = 0.0;
        } else {
            self.below += dt;
            self.above = 0.0;
        }
        let was = self.out.in_contact;
        let in_contact = if was {
            self.below < p.off_delay_s
        } else {
            self.above >= p.on_delay_s
        };
        let contact_time = if in_contact {
            if was { self.out.contact_time + dt } else { 0.0 }
        } else {
            0.0
        };
        self.out = ContactOutput {
            dp_perp,
            envelope,
            force,
            confidence,
            in_contact,
            contact_time,
        };
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(
        det: &mut ContactDetector,
        steps: usize,
        f: f64,
        p_des: f64,
        jitter: f64,
    ) -> ContactOutput {
        let mut out = ContactOutput::default();
        for k in 0..steps {
            let x = if k % 2 == 0 { jitter } else { -jitter };
            out = det.step(
                0.004,
                &ContactInput {
                    p_tcp_x: x,
                    p_tcp_des_x: p_des,
                    v_tcp_des_x: 0.0,
                    f_x: f,
                    use_position_error: true,
                },
            );
        }
        out
    }

    #[test]
    fn pushing_still_tip_is_contact_and_wobbling_free_tip_is_not() {
        let mut d = ContactDetector::new(ContactParams::default());
        let free = run(&mut d, 500, 0.0, 0.0, 0.002);
        assert!(!free.in_contact && free.confidence < 0.4, "{free:?}");
        let mut d = ContactDetector::new(ContactParams::default());
        let contact = run(&mut d, 500, 2.0, -0.03, 0.0002);
        assert!(
            contact.in_contact && contact.confidence > 0.8,
            "{contact:?}"
        );
    }
}
