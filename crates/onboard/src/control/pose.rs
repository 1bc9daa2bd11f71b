//! 6-DOF PID pose control with feedback linearisation, Eqs. (2)-(7).
//!
//! Position loop in W (Eq. 2) plus gravity compensation from Eq. (1); attitude loop in B (Eq. 3)
//! with the gyroscopic linearisation torque of Eq. (4) and the vee-map error of Eq. (5). The
//! external-force feed-forward of Eqs. (6)-(7) is subtracted by the caller-chosen amount (see
//! [`crate::autopilot`] for which axes get it in which state, and why).

use crate::math::{Mat3, Vec3, attitude_error, clamp_vec, diag3, v3};
use serde::{Deserialize, Serialize};

/// Gains of the pose controller. The paper gives none; these are chosen for a 5.25 kg vehicle with
/// Theta ~ diag(0.18, 0.18, 0.32) kg m^2 and 30 ms rotor lag: along the wall normal (W x)
/// ~3.4 rad/s, laterally (W y, z, the search directions) ~5.3 rad/s, attitude ~8 rad/s, all about
/// 0.8 damped, well inside the rotor bandwidth. The lateral gains were raised from 60 to 150 N/m
/// after a 200-flight campaign: stiffer lateral tracking halves the tip's lag behind the search
/// pattern against stick-slip friction (success 32 % -> 46 % with the default star).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PoseGains {
    /// K_Pt, N/m per W axis. Default [60, 150, 150].
    pub kp_position: [f64; 3],
    /// K_Dt, N s/m per W axis. Default [30, 45, 45].
    pub kd_position: [f64; 3],
    /// K_It, N/(m s) per W axis. Default [10, 30, 30].
    pub ki_position: [f64; 3],
    /// Anti-windup limit on each component of the integral force K_It int(dp), N. Default 5.
    pub integral_force_limit: f64,
    /// K_Pq, N m/rad per B axis. Default [12, 12, 8]; with the 0.65 m shaft a 2 deg hole-test tilt
    /// gives about 0.5 N at the TCP, the paper's figure (Sec. VI-A).
    pub kp_attitude: [f64; 3],
    /// K_Dq, N m s/rad per B axis. Default [2.2, 2.2, 3.0].
    pub kd_attitude: [f64; 3],
    /// K_Iq, N m/(rad s) per B axis. Default [2, 2, 2].
    pub ki_attitude: [f64; 3],
    /// Anti-windup limit on each component of the integral torque, N m. Default 1.
    pub integral_torque_limit: f64,
    /// K_Pq while the tip slides on the wall (Search Pattern), N m/rad per B axis. Not in the
    /// paper. The tip, held by stiction at the end of the 0.65 m shaft, is pushed only through
    /// the attitude loop: its stiffness at the tip is K_Pq / L^2, 28 N/m in pitch and 19 N/m in
    /// yaw with `kp_attitude`, so the body swings about a stuck tip (by 1.9 cm before the push
    /// reaches the 0.36 N of stiction) instead of moving it, and the tip then breaks away in a
    /// burst. Stiffer here, the paper's soft gains still set the 2 deg hole test's ~0.5 N.
    /// Default [96, 96, 64] (8 x `kp_attitude`; 14 rad/s in yaw on Theta_zz 0.32 kg m^2).
    /// Measured in 200-flight campaigns (seed 1, coverage search, 2 N push): 77.0 % success with
    /// `kp_attitude`, 88.5 % at 3 x, 89.0 % at 5 x, 90.0 % at 8 x, 50.5 % with 8 x in every
    /// state; in 1000 flights with the 2.5 N `mission.search_contact_force`: 90.2 % at 5 x,
    /// 91.0 % at 8 x.
    pub kp_attitude_sliding: [f64; 3],
    /// K_Dq while the tip slides, N m s/rad per B axis. Default [6.2, 6.2, 8.5]: `kd_attitude`
    /// times sqrt(8), the same damping ratio as the default gains.
    pub kd_attitude_sliding: [f64; 3],
}

impl Default for PoseGains {
    fn default() -> Self {
        Self {
            kp_position: [60.0, 150.0, 150.0],
            kd_position: [30.0, 45.0, 45.0],
            ki_position: [10.0, 30.0, 30.0],
            integral_force_limit: 5.0,
            kp_attitude: [12.0, 12.0, 8.0],
            kd_attitude: [2.2, 2.2, 3.0],
            ki_attitude: [2.0, 2.0, 2.0],
            integral_torque_limit: 1.0,
            kp_attitude_sliding: [96.0, 96.0, 64.0],
            kd_attitude_sliding: [6.2, 6.2, 8.5],
        }
    }
}

/// Estimated state the controller acts on.
#[derive(Clone, Copy, Debug)]
pub struct PoseEstimate {
    /// p_WB, m.
    pub p_wb: Vec3,
    /// Velocity of B in W, m/s.
    pub v_wb: Vec3,
    /// R_WB.
    pub r_wb: Mat3,
    /// Angular velocity of B in B, rad/s.
    pub omega_b: Vec3,
}

/// Setpoint (PX4's `_sp`).
#[derive(Clone, Copy, Debug)]
pub struct PoseSetpoint {
    /// Desired p_WB, m.
    pub p_wb: Vec3,
    /// Desired velocity in W, m/s.
    pub v_wb: Vec3,
    /// Desired R_WB.
    pub r_wb: Mat3,
}

/// Output wrench.
#[derive(Clone, Copy, Debug, Default)]
pub struct PoseOutput {
    /// Actuation force in W, N (Eq. 6, including gravity compensation).
    pub f_w: Vec3,
    /// Actuation torque in B, N m.
    pub tau_b: Vec3,
    /// The PID part of the force, f_ctrl of Eq. (2), N.
    pub f_ctrl_w: Vec3,
}

/// The pose controller's state: integrators.
#[derive(Clone, Debug)]
pub struct PoseController {
    gains: PoseGains,
    kp_t: Mat3,
    kd_t: Mat3,
    ki_t: Mat3,
    kp_q: Mat3,
    kd_q: Mat3,
    ki_q: Mat3,
    sliding: bool,
    // The crossover scales of `delay::delay_scale` for the loop delay of `set_loop_delay`:
    // position (W axes), attitude and sliding attitude (B axes).
    scale_position: [f64; 3],
    scale_attitude: [f64; 3],
    scale_sliding: [f64; 3],
    int_f: Vec3,
    int_tau: Vec3,
}

impl PoseController {
    /// A controller with zeroed integrators.
    pub fn new(gains: PoseGains) -> Self {
        Self {
            gains,
            kp_t: diag3(gains.kp_position),
            kd_t: diag3(gains.kd_position),
            ki_t: diag3(gains.ki_position),
            kp_q: diag3(gains.kp_attitude),
            kd_q: diag3(gains.kd_attitude),
            ki_q: diag3(gains.ki_attitude),
            sliding: false,
            scale_position: [1.0; 3],
            scale_attitude: [1.0; 3],
            scale_sliding: [1.0; 3],
            int_f: Vec3::zeros(),
            int_tau: Vec3::zeros(),
        }
    }

    /// Fit the gains to the loop delay `delay` (s: from the sensors' sample to the rotors taking
    /// the command that answers it, the zero-order hold's half period included) of a vehicle of
    /// `mass` (kg), principal `inertia` (kg m^2) and rotor time constant `t_rotor` (s): each
    /// position and attitude axis keeps the phase margin it has at
    /// [`super::delay::TUNED_DELAY_S`] ([`super::delay::delay_scale`]: `K_P s^2`, `K_D s`,
    /// `K_I s^3`). At or below the tuned delay the configured gains are used. The integrals keep
    /// their value (they hold a force and a torque, not an error).
    pub fn set_loop_delay(&mut self, delay: f64, mass: f64, inertia: [f64; 3], t_rotor: f64) {
        use super::delay::delay_scale;
        let g = self.gains;
        self.scale_position = core::array::from_fn(|k| {
            delay_scale(g.kp_position[k], g.kd_position[k], mass, t_rotor, delay)
        });
        self.scale_attitude = core::array::from_fn(|k| {
            delay_scale(
                g.kp_attitude[k],
                g.kd_attitude[k],
                inertia[k],
                t_rotor,
                delay,
            )
        });
        self.scale_sliding = core::array::from_fn(|k| {
            let (kp, kd) = (g.kp_attitude_sliding[k], g.kd_attitude_sliding[k]);
            delay_scale(kp, kd, inertia[k], t_rotor, delay)
        });
        let (p, a) = (self.scale_position, self.scale_attitude);
        self.kp_t = diag3(core::array::from_fn(|k| g.kp_position[k] * p[k] * p[k]));
        self.kd_t = diag3(core::array::from_fn(|k| g.kd_position[k] * p[k]));
        self.ki_t = diag3(core::array::from_fn(|k| {
            g.ki_position[k] * p[k] * p[k] * p[k]
        }));
        self.ki_q = diag3(core::array::from_fn(|k| {
            g.ki_attitude[k] * a[k] * a[k] * a[k]
        }));
        self.apply_attitude_gains();
    }

    /// The crossover scales in use (position per W axis, attitude and sliding attitude per B
    /// axis), 1 at the tuned delay.
    pub fn delay_scales(&self) -> [[f64; 3]; 3] {
        [self.scale_position, self.scale_attitude, self.scale_sliding]
    }

    fn apply_attitude_gains(&mut self) {
        let g = &self.gains;
        let (kp, kd, s) = if self.sliding {
            (
                g.kp_attitude_sliding,
                g.kd_attitude_sliding,
                self.scale_sliding,
            )
        } else {
            (g.kp_attitude, g.kd_attitude, self.scale_attitude)
        };
        self.kp_q = diag3(core::array::from_fn(|k| kp[k] * s[k] * s[k]));
        self.kd_q = diag3(core::array::from_fn(|k| kd[k] * s[k]));
    }

    /// Use the attitude gains for a tip sliding on the wall (`kp_attitude_sliding`,
    /// `kd_attitude_sliding`) or the default ones.
    pub fn set_sliding(&mut self, sliding: bool) {
        if sliding != self.sliding {
            self.sliding = sliding;
            self.apply_attitude_gains();
        }
    }

    /// Zero the integrators.
    pub fn reset(&mut self) {
        self.int_f = Vec3::zeros();
        self.int_tau = Vec3::zeros();
    }

    /// The integral force K_It int(dp), N (W).
    pub fn integral_force(&self) -> Vec3 {
        self.int_f
    }

    /// The integral torque K_Iq int(dq), N m (B).
    pub fn integral_torque(&self) -> Vec3 {
        self.int_tau
    }

    /// Overwrite the integral torque (the hole test's tilt winds it up against a held tip: see
    /// the autopilot's Hole Test exit), N m.
    pub fn set_integral_torque(&mut self, t: Vec3) {
        self.int_tau = clamp_vec(&t, self.gains.integral_torque_limit);
    }

    /// Overwrite the integral force (anti-preload: see the autopilot's Hole Test entry), N.
    pub fn set_integral_force(&mut self, f: Vec3) {
        self.int_f = clamp_vec(&f, self.gains.integral_force_limit);
    }

    /// One control step. `mass` and `inertia` are the vehicle model; `f_ff_w` is the feed-forward
    /// of Eq. (7) to subtract (already masked by the caller); `freeze` stops the position integral
    /// per W axis (used on the contact normal, where the force loop owns the steady state).
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        dt: f64,
        est: &PoseEstimate,
        sp: &PoseSetpoint,
        mass: f64,
        inertia: &Mat3,
        f_ff_w: &Vec3,
        freeze: [bool; 3],
    ) -> PoseOutput {
        let dp = sp.p_wb - est.p_wb;
        let dv = sp.v_wb - est.v_wb;
        let di = self.ki_t * dp * dt;
        for k in 0..3 {
            if !freeze[k] {
                self.int_f[k] += di[k];
            }
        }
        self.int_f = clamp_vec(&self.int_f, self.gains.integral_force_limit);
        let f_ctrl = self.kp_t * dp + self.kd_t * dv + self.int_f;
        let f_w = f_ctrl + v3([0.0, 0.0, mass * crate::params::GRAVITY]) - f_ff_w;

        let dq = attitude_error(&est.r_wb, &sp.r_wb);
        // The desired angular rate is taken as zero: references change slowly (<= 2 deg/s).
        let dw = est.omega_b;
        self.int_tau += self.ki_q * dq * dt;
        self.int_tau = clamp_vec(&self.int_tau, self.gains.integral_torque_limit);
        let tau_lin = est.omega_b.cross(&(inertia * est.omega_b));
        let tau_b = -(self.kp_q * dq) - self.kd_q * dw - self.int_tau + tau_lin;
        PoseOutput {
            f_w,
            tau_b,
            f_ctrl_w: f_ctrl,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One step from rest at the origin with attitude `r_wb`, setpoint level at the origin.
    fn step_from(r_wb: Mat3) -> PoseOutput {
        let mut c = PoseController::new(PoseGains::default());
        let est = PoseEstimate {
            p_wb: Vec3::zeros(),
            v_wb: Vec3::zeros(),
            r_wb,
            omega_b: Vec3::zeros(),
        };
        let sp = PoseSetpoint {
            p_wb: Vec3::zeros(),
            v_wb: Vec3::zeros(),
            r_wb: Mat3::identity(),
        };
        c.step(
            0.004,
            &est,
            &sp,
            5.25,
            &Mat3::identity(),
            &Vec3::zeros(),
            [false; 3],
        )
    }

    #[test]
    fn hover_at_setpoint_needs_only_gravity() {
        let out = step_from(Mat3::identity());
        assert!((out.f_w - Vec3::new(0.0, 0.0, 5.25 * 9.81)).norm() < 1e-9);
        assert!(out.tau_b.norm() < 1e-12);
    }

    #[test]
    fn sliding_gains_apply_only_while_sliding() {
        let r = *crate::math::Quat::from_scaled_axis(Vec3::new(0.0, 0.01, -0.02))
            .to_rotation_matrix()
            .matrix();
        let g = PoseGains::default();
        let est = PoseEstimate {
            p_wb: Vec3::zeros(),
            v_wb: Vec3::zeros(),
            r_wb: r,
            omega_b: Vec3::new(0.0, -0.01, 0.02),
        };
        let sp = PoseSetpoint {
            p_wb: Vec3::zeros(),
            v_wb: Vec3::zeros(),
            r_wb: Mat3::identity(),
        };
        let mut c = PoseController::new(g);
        let i = Mat3::identity();
        let step = |c: &mut PoseController| {
            c.reset();
            c.step(0.004, &est, &sp, 5.25, &i, &Vec3::zeros(), [false; 3])
        };
        let soft = step(&mut c);
        c.set_sliding(true);
        let stiff = step(&mut c);
        c.set_sliding(false);
        let back = step(&mut c);
        // Without the integral (reset before each step) and the gyroscopic term (tau_lin is the
        // same in all three), the torque is -(K_P dq + K_D w): compare it per axis.
        let dq = attitude_error(&r, &Mat3::identity());
        let lin = est.omega_b.cross(&(i * est.omega_b));
        for k in 1..3 {
            let pd = |kp: [f64; 3], kd: [f64; 3]| -(kp[k] * dq[k] + kd[k] * est.omega_b[k]);
            let ki = g.ki_attitude[k] * dq[k] * 0.004;
            let want_soft = pd(g.kp_attitude, g.kd_attitude) - ki + lin[k];
            let want_stiff = pd(g.kp_attitude_sliding, g.kd_attitude_sliding) - ki + lin[k];
            assert!((soft.tau_b[k] - want_soft).abs() < 1e-12, "axis {k}");
            assert!((stiff.tau_b[k] - want_stiff).abs() < 1e-12, "axis {k}");
            assert!((back.tau_b[k] - want_soft).abs() < 1e-12, "axis {k}");
            assert!(stiff.tau_b[k].abs() > 2.0 * soft.tau_b[k].abs(), "axis {k}");
        }
        // The force loop is not scheduled.
        assert!((soft.f_w - stiff.f_w).norm() < 1e-12);
    }

    #[test]
    fn yaw_error_gives_restoring_torque() {
        let r = *crate::math::Quat::from_scaled_axis(Vec3::new(0.0, 0.0, 0.1))
            .to_rotation_matrix()
            .matrix();
        assert!(step_from(r).tau_b.z < 0.0);
    }
}
