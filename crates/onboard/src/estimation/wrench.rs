//! Hybrid external-wrench estimator, Eqs. (8)-(10) (after the paper's ref. 1).
//!
//! Force: a first-order filter of the force balance of Eq. (1), `f~' = K_f (m (p'' + g e_z) - f_act - f~)`
//! (Eq. 9), with `m (p'' + g e_z) = m R_WB (a_imu - b_a)` taken straight from the bias-corrected
//! accelerometer. Torque: the momentum observer of Eq. (10),
//! `tau~ = K_tau (int[omega x Theta omega - tau~ - tau_act] dt + Theta omega)`.

use crate::math::{ExpMemo, Mat3, Vec3, all_finite, diag3};
use serde::{Deserialize, Serialize};

/// Estimator gains, Tables I/II.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WrenchParams {
    /// K_f diagonal, 1/s. Table I/II: 10 I.
    pub k_force: [f64; 3],
    /// K_tau diagonal, 1/s. Table I/II: 10 I.
    pub k_torque: [f64; 3],
}

impl Default for WrenchParams {
    fn default() -> Self {
        Self {
            k_force: [10.0; 3],
            k_torque: [10.0; 3],
        }
    }
}

/// Estimator state.
#[derive(Clone, Debug)]
pub struct WrenchEstimator {
    k_f: Mat3,
    k_tau: Mat3,
    f_ext: Vec3,
    tau_ext: Vec3,
    momentum_int: Vec3,
    started: bool,
    exp_force: [ExpMemo; 3],
}

/// What the estimator is fed each step.
#[derive(Clone, Copy, Debug)]
pub struct WrenchInput {
    /// m (p'' + g e_z) in W, N: the mass times the bias-corrected specific force rotated into W.
    pub m_specific_force_w: Vec3,
    /// Actuation force in W, N (model of the rotors' output).
    pub f_act_w: Vec3,
    /// Actuation torque in B, N m.
    pub tau_act_b: Vec3,
    /// Angular velocity in B, rad/s.
    pub omega_b: Vec3,
}

impl WrenchEstimator {
    /// An estimator at zero.
    pub fn new(params: WrenchParams) -> Self {
        Self {
            k_f: diag3(params.k_force),
            k_tau: diag3(params.k_torque),
            f_ext: Vec3::zeros(),
            tau_ext: Vec3::zeros(),
            momentum_int: Vec3::zeros(),
            started: false,
            exp_force: [ExpMemo::new(); 3],
        }
    }

    /// Back to zero.
    pub fn reset(&mut self) {
        self.f_ext = Vec3::zeros();
        self.tau_ext = Vec3::zeros();
        self.momentum_int = Vec3::zeros();
        self.started = false;
    }

    /// Estimated external force f_ext~ in W, N.
    pub fn force(&self) -> Vec3 {
        self.f_ext
    }

    /// Estimated external torque tau_ext~ in B, N m.
    pub fn torque(&self) -> Vec3 {
        self.tau_ext
    }

    /// One step of Eqs. (9)-(10). A non-finite input is skipped (the estimate holds).
    pub fn step(&mut self, dt: f64, inertia: &Mat3, input: &WrenchInput) {
        if !(all_finite(&input.m_specific_force_w)
            && all_finite(&input.f_act_w)
            && all_finite(&input.tau_act_b)
            && all_finite(&input.omega_b))
            || !(dt > 0.0)
        {
            return;
        }
        let h = inertia * input.omega_b;
        if !self.started {
            // Start the observer with zero estimate: int = -Theta omega_0.
            self.momentum_int = -h;
            self.started = true;
        }
        // Exact discretisation of the first-order force filter (stable for any dt).
        let target = input.m_specific_force_w - input.f_act_w;
        for k in 0..3 {
            let a = 1.0 - self.exp_force[k].exp(-self.k_f[(k, k)] * dt);
            self.f_ext[k] += a * (target[k] - self.f_ext[k]);
        }
        self.momentum_int += (input.omega_b.cross(&h) - self.tau_ext - input.tau_act_b) * dt;
        self.tau_ext = self.k_tau * (self.momentum_int + h);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_force_converges_with_time_constant_one_over_k() {
        let mut w = WrenchEstimator::new(WrenchParams::default());
        let inp = WrenchInput {
            m_specific_force_w: Vec3::new(3.0, 0.0, 51.5),
            f_act_w: Vec3::new(0.0, 0.0, 51.5),
            tau_act_b: Vec3::zeros(),
            omega_b: Vec3::zeros(),
        };
        for _ in 0..25 {
            w.step(0.004, &Mat3::identity(), &inp);
        }
        // After 0.1 s = 1/K_f the estimate is at 1 - 1/e of the force.
        assert!((w.force().x - 3.0 * (1.0 - (-1.0f64).exp())).abs() < 1e-6);
    }
}
