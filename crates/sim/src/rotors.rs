//! Rotors: first-order speed dynamics with limits, thrust `k_f omega^2` along each tilted axis
//! and drag torque `k_m omega^2` about it: J of the true rotors (`truth::VehicleTruth`), which
//! differ from the onboard geometry by the flight's model error. Rotor gyroscopic and
//! blade-flapping effects are neglected: at <= 2 deg/s body rates during contact they are
//! orders of magnitude below the contact torques.

use aeroscrew_onboard::control::allocation::ROTORS;
use nalgebra::{Matrix6, Vector6};

/// The six rotors (truth).
#[derive(Clone, Debug)]
pub struct Rotors {
    j: Matrix6<f64>,
    speed_max: f64,
    time_constants: [f64; ROTORS],
    /// Thrust scale per rotor (1 = nominal; a weak rotor is below 1).
    pub thrust_scale: [f64; ROTORS],
    /// Present speeds, rad/s.
    pub speeds: [f64; ROTORS],
    /// The step `dt` of `lag` and each rotor's `1 - exp(-dt / time_constant)` for it: the
    /// physics step is fixed, so the six `exp` are taken once rather than every step.
    lag_dt: f64,
    lag: [f64; ROTORS],
}

impl Rotors {
    /// Rotors of effectiveness `j` (body wrench per omega^2, columns) with speed time constants
    /// `time_constants` (s) and top speed `speed_max` (rad/s), spinning at `speed`.
    pub fn new(j: Matrix6<f64>, speed_max: f64, time_constants: [f64; ROTORS], speed: f64) -> Self {
        Self {
            j,
            speed_max,
            time_constants,
            thrust_scale: [1.0; ROTORS],
            speeds: [speed; ROTORS],
            lag_dt: f64::NAN,
            lag: [0.0; ROTORS],
        }
    }

    /// The effectiveness J (body wrench about the centre of mass per omega^2).
    pub fn effectiveness(&self) -> &Matrix6<f64> {
        &self.j
    }

    /// Track the commanded speeds for `dt` (exact first-order step), within [0, speed_max].
    pub fn step(&mut self, dt: f64, cmd: &[f64; ROTORS]) {
        // Bit for bit `dt`'s (NaN never equals itself: the first step computes them).
        if dt.to_bits() != self.lag_dt.to_bits() {
            for (a, tc) in self.lag.iter_mut().zip(&self.time_constants) {
                *a = 1.0 - (-dt / tc).exp();
            }
            self.lag_dt = dt;
        }
        for ((w, c), a) in self.speeds.iter_mut().zip(cmd).zip(&self.lag) {
            let c = c.clamp(0.0, self.speed_max);
            *w += a * (c - *w);
        }
    }

    /// Body wrench `[f_B; tau_B]` of the present speeds, N and N m.
    pub fn wrench(&self) -> Vector6<f64> {
        let u = Vector6::from_iterator(
            self.speeds
                .iter()
                .zip(self.thrust_scale.iter())
                .map(|(w, s)| s * w * w),
        );
        self.j * u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aeroscrew_onboard::control::RotorGeometry;

    #[test]
    fn speed_reaches_63_percent_after_one_time_constant() {
        let g = RotorGeometry::default();
        let mut tcs = [0.03; ROTORS];
        tcs[1] = 0.036;
        let mut r = Rotors::new(g.effectiveness(), g.speed_max, tcs, 0.0);
        for _ in 0..30 {
            r.step(1e-3, &[100.0; ROTORS]);
        }
        assert!((r.speeds[0] - 100.0 * (1.0 - (-1.0f64).exp())).abs() < 1e-9);
        // Each rotor has its own lag: the slower one is behind after the same 30 ms.
        assert!((r.speeds[1] - 100.0 * (1.0 - (-30.0f64 / 36.0).exp())).abs() < 1e-9);
    }
}
