//! Rotors: first-order speed dynamics with limits, thrust `k_f omega^2` along each tilted axis
//! and drag torque `k_m omega^2` about it (the onboard geometry's J). Rotor gyroscopic and
//! blade-flapping effects are neglected: at <= 2 deg/s body rates during contact they are
//! orders of magnitude below the contact torques.

use aeroscrew_onboard::control::{RotorGeometry, allocation::ROTORS};
use nalgebra::{Matrix6, Vector6};

/// The six rotors (truth).
#[derive(Clone, Debug)]
pub struct Rotors {
    j: Matrix6<f64>,
    geometry: RotorGeometry,
    time_constant: f64,
    /// Thrust scale per rotor (1 = nominal; a weak rotor is below 1).
    pub thrust_scale: [f64; ROTORS],
    /// Present speeds, rad/s.
    pub speeds: [f64; ROTORS],
}

impl Rotors {
    /// Rotors spinning at `speed`.
    pub fn new(geometry: RotorGeometry, time_constant: f64, speed: f64) -> Self {
        Self {
            j: geometry.effectiveness(),
            geometry,
            time_constant,
            thrust_scale: [1.0; ROTORS],
            speeds: [speed; ROTORS],
        }
    }

    /// Track the commanded speeds for `dt` (exact first-order step), within [0, speed_max].
    pub fn step(&mut self, dt: f64, cmd: &[f64; ROTORS]) {
        let a = 1.0 - (-dt / self.time_constant).exp();
        for (w, c) in self.speeds.iter_mut().zip(cmd) {
            let c = c.clamp(0.0, self.geometry.speed_max);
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

    #[test]
    fn speed_reaches_63_percent_after_one_time_constant() {
        let mut r = Rotors::new(RotorGeometry::default(), 0.03, 0.0);
        for _ in 0..30 {
            r.step(1e-3, &[100.0; ROTORS]);
        }
        assert!((r.speeds[0] - 100.0 * (1.0 - (-1.0f64).exp())).abs() < 1e-9);
    }
}
