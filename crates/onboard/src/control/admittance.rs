//! Admittance filter with contact-force control and wrench coupling, Eqs. (11)-(13).
//!
//! The filter shifts the TCP reference: `p_des = p_ref + dp_f`, with
//! `M ddp_f + B dp_f' + C dp_f = P f_ext~ + f_coup + f_fc`.
//!
//! Departures from the printed equations, and why:
//! - Sign of (12). The paper prints `p_des = p_ref - dp_f`. With `f_ext` the force *on* the vehicle,
//!   as in Eqs. (1) and (9), that moves the reference against a push (anti-compliance). We use
//!   `+dp_f`, so the vehicle yields along the external force, which is what an admittance does.
//! - Force controller. `f_fc = P PID(f_ext~ - f_des)` enters with `+`, so a contact force above
//!   `f_des` backs the vehicle off the wall (the working sign found in `shared/notes/contact-loop.md`).
//!   In steady state the integral makes `f_ext~ = f_des` whatever the position gains are.
//! - Coupling (13). The printed matrix maps tau_x to f_z, while the text says tau_y gives the
//!   vertical alignment force. From the lever of the TCP at `p_BT = (-L, 0, 0)`, a lateral TCP
//!   force `F` gives `tau_y = L F_z`, `tau_z = -L F_y`; we use `f_coup = k R_WB (0, -tau_z, tau_y)`,
//!   so with `k = 1/L` the coupling force is the TCP constraint force the torque implies.

use crate::math::{Mat3, Vec3, diag3, finite_or};
use serde::{Deserialize, Serialize};

/// Parameters of the admittance filter and force controller. M, B, C from Table II.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdmittanceParams {
    /// Virtual mass M per H axis, kg. Table II: 5 I.
    pub mass: [f64; 3],
    /// Virtual damping B per H axis, N s/m. Table II: diag(100, 100, 122).
    pub damping: [f64; 3],
    /// Virtual stiffness C per H axis, N/m. Table II: diag(20, 20, 30).
    pub stiffness: [f64; 3],
    /// Coupling gain k_coup of Eq. (13), 1/m. Not in the paper; default 1/0.65 = 1.54, the inverse
    /// of the shaft lever, so that the coupling force equals the implied TCP constraint force.
    pub coupling_gain: f64,
    /// Proportional gain of the contact-force PID, N/N. Not in the paper; default 1.0.
    pub force_kp: f64,
    /// Integral gain of the contact-force PID, 1/s. Not in the paper; default 4.0.
    pub force_ki: f64,
    /// Derivative gain of the contact-force PID, s. Not in the paper; default 0.
    pub force_kd: f64,
    /// Largest admittance displacement per axis, m. Default 0.25: bounds the force integral.
    pub max_displacement: f64,
}

impl Default for AdmittanceParams {
    fn default() -> Self {
        Self {
            mass: [5.0, 5.0, 5.0],
            damping: [100.0, 100.0, 122.0],
            stiffness: [20.0, 20.0, 30.0],
            coupling_gain: 1.0 / 0.65,
            force_kp: 1.0,
            force_ki: 4.0,
            force_kd: 0.0,
            max_displacement: 0.25,
        }
    }
}

/// Modes the state machine switches.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct AdmittanceMode {
    /// Force control on the contact normal (H x) active.
    pub force_control: bool,
    /// Desired contact force along H x (positive: pushing on the wall), N.
    pub f_des: f64,
    /// Wrench coupling (13) active.
    pub coupling: bool,
    /// Compliance along the normal to the external force (the P f_ext~ term) active.
    pub compliance: bool,
}

/// Filter state.
#[derive(Clone, Debug)]
pub struct Admittance {
    params: AdmittanceParams,
    m_inv: Mat3,
    b: Mat3,
    c: Mat3,
    dp: Vec3,
    dv: Vec3,
    f_int: f64,
    last_err: Option<f64>,
    last_f_coup: Vec3,
    last_f_fc: f64,
}

impl Admittance {
    /// A filter at rest.
    pub fn new(params: AdmittanceParams) -> Self {
        Self {
            params,
            m_inv: diag3([
                1.0 / params.mass[0],
                1.0 / params.mass[1],
                1.0 / params.mass[2],
            ]),
            b: diag3(params.damping),
            c: diag3(params.stiffness),
            dp: Vec3::zeros(),
            dv: Vec3::zeros(),
            f_int: 0.0,
            last_err: None,
            last_f_coup: Vec3::zeros(),
            last_f_fc: 0.0,
        }
    }

    /// Back to rest, force integral cleared.
    pub fn reset(&mut self) {
        *self = Self::new(self.params);
    }

    /// Clear only the lateral (H y, z) displacement and the coupling, keeping the normal axis.
    pub fn reset_lateral(&mut self) {
        self.dp.y = 0.0;
        self.dp.z = 0.0;
        self.dv.y = 0.0;
        self.dv.z = 0.0;
    }

    /// Displacement dp_f (H = W axes), m.
    pub fn displacement(&self) -> Vec3 {
        self.dp
    }

    /// Rate of dp_f, m/s.
    pub fn rate(&self) -> Vec3 {
        self.dv
    }

    /// Last coupling force f_coup, N.
    pub fn coupling_force(&self) -> Vec3 {
        self.last_f_coup
    }

    /// Last force-controller output f_fc (H x), N.
    pub fn force_control_output(&self) -> f64 {
        self.last_f_fc
    }

    /// Shift the normal displacement by `delta` m (used to hand over a reference without a jump).
    pub fn shift_normal(&mut self, delta: f64) {
        self.dp.x += delta;
    }

    /// Advance the filter by `dt` s. `f_ext_w`: estimated external force in W; `tau_ext_b`:
    /// estimated external torque in B; `r_wb`: estimated attitude.
    pub fn step(
        &mut self,
        dt: f64,
        mode: &AdmittanceMode,
        f_ext_w: &Vec3,
        tau_ext_b: &Vec3,
        r_wb: &Mat3,
    ) -> Vec3 {
        let fx = finite_or(f_ext_w.x, 0.0);
        let mut u = Vec3::zeros();
        if mode.compliance {
            u.x += fx;
        }
        self.last_f_fc = 0.0;
        if mode.force_control {
            let err = fx - mode.f_des;
            let d = match self.last_err {
                Some(e0) if dt > 0.0 => (err - e0) / dt,
                _ => 0.0,
            };
            self.last_err = Some(err);
            // Anti-windup: the integral stops when the displacement is at its limit.
            let at_limit =
                self.dp.x.abs() >= self.params.max_displacement && (err * self.dp.x) > 0.0;
            if !at_limit {
                self.f_int += self.params.force_ki * err * dt;
            }
            self.last_f_fc = self.params.force_kp * err + self.f_int + self.params.force_kd * d;
            u.x += self.last_f_fc;
        } else {
            self.last_err = None;
        }
        self.last_f_coup = if mode.coupling {
            let t = tau_ext_b.map(|x| finite_or(x, 0.0));
            r_wb * Vec3::new(0.0, -t.z, t.y) * self.params.coupling_gain
        } else {
            Vec3::zeros()
        };
        u += self.last_f_coup;
        // Semi-implicit Euler of M a + B v + C x = u.
        let acc = self.m_inv * (u - self.b * self.dv - self.c * self.dp);
        self.dv += acc * dt;
        self.dp += self.dv * dt;
        let lim = self.params.max_displacement;
        for k in 0..3 {
            if self.dp[k].abs() > lim {
                self.dp[k] = self.dp[k].clamp(-lim, lim);
                self.dv[k] = 0.0;
            }
        }
        self.dp
    }

    /// Set the force integral so the filter's static output is `dp_x` under the present force:
    /// used on entering contact so that switching the force loop on does not jump the reference.
    pub fn prime_force_integral(&mut self, f_int: f64) {
        self.f_int = f_int;
    }

    /// The force integral, N.
    pub fn force_integral(&self) -> f64 {
        self.f_int
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn excess_contact_force_backs_off() {
        let mut a = Admittance::new(AdmittanceParams::default());
        let mode = AdmittanceMode {
            force_control: true,
            f_des: 2.0,
            coupling: false,
            compliance: true,
        };
        for _ in 0..250 {
            a.step(
                0.004,
                &mode,
                &Vec3::new(5.0, 0.0, 0.0),
                &Vec3::zeros(),
                &Mat3::identity(),
            );
        }
        // Force on the vehicle along +x (out of the wall) above f_des: the reference moves out.
        assert!(a.displacement().x > 0.0);
    }

    #[test]
    fn yaw_torque_couples_into_lateral_force_along_the_constraint() {
        let mut a = Admittance::new(AdmittanceParams::default());
        let mode = AdmittanceMode {
            force_control: false,
            f_des: 0.0,
            coupling: true,
            compliance: false,
        };
        // A 1 N TCP force +y at p_BT = (-0.65,0,0) gives tau_z = -0.65 N m; the filter settles at F/C.
        for _ in 0..10_000 {
            a.step(
                0.004,
                &mode,
                &Vec3::zeros(),
                &Vec3::new(0.0, 0.0, -0.65),
                &Mat3::identity(),
            );
        }
        let dp = a.displacement();
        assert!((dp.y - 1.0 / 20.0).abs() < 2e-3, "dp = {dp:?}");
        assert!(dp.z.abs() < 1e-12);
    }
}
