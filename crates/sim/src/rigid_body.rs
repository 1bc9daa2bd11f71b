//! Rigid-body dynamics of Eq. (1): `m p'' = f - m g e_z`, `Theta omega' = tau - omega x Theta omega`.
//!
//! Integrator: semi-implicit (symplectic) Euler for the translation; for the rotation a
//! kick-drift splitting: a kick by the applied torque (`omega += dt Theta^-1 tau`), then a
//! torque-free drift by the implicit midpoint rule (`omega_{k+1} = omega' - dt Theta^-1
//! (omega_m x Theta omega_m)`, `omega_m` the midpoint, solved by fixed-point iteration,
//! `q_{k+1} = q_k exp(omega_m dt)`). The drift conserves the quadratic invariants of the
//! torque-free body (kinetic energy, |angular momentum|) up to the iteration tolerance, which the
//! tests check; the kick-drift order keeps stiff contact springs at the TCP stable (a midpoint
//! update of the attitude under an explicit contact torque gains energy every step).

use aeroscrew_onboard::math::{Mat3, Quat, Vec3};
use aeroscrew_onboard::params::GRAVITY;

/// Mass and inertia of the body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassProperties {
    /// Mass, kg.
    pub mass: f64,
    /// Inertia about the centre of gravity in B, kg m^2.
    pub inertia: Mat3,
    /// Its inverse.
    pub inertia_inv: Mat3,
}

impl MassProperties {
    /// From mass and inertia (a singular inertia is replaced by the identity's inverse).
    pub fn new(mass: f64, inertia: Mat3) -> Self {
        Self {
            mass,
            inertia,
            inertia_inv: inertia.try_inverse().unwrap_or_else(Mat3::identity),
        }
    }
}

/// State of the body (truth).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidBody {
    /// p_WB, m.
    pub p: Vec3,
    /// Velocity in W, m/s.
    pub v: Vec3,
    /// q_WB.
    pub q: Quat,
    /// Angular velocity in B, rad/s.
    pub omega: Vec3,
    /// Acceleration in W over the last step, m/s^2 (what an accelerometer would have seen).
    pub a: Vec3,
}

impl RigidBody {
    /// At rest at `p`, level.
    pub fn at_rest(p: Vec3) -> Self {
        Self {
            p,
            v: Vec3::zeros(),
            q: Quat::identity(),
            omega: Vec3::zeros(),
            a: Vec3::zeros(),
        }
    }

    /// R_WB.
    pub fn rotation(&self) -> Mat3 {
        *self.q.to_rotation_matrix().matrix()
    }

    /// R_WB's element (2, 2) alone (the cosine of the tilt, what the crash rule reads every
    /// step), bit for bit [`RigidBody::rotation`]'s: the expression of nalgebra's
    /// `to_rotation_matrix`, `ww - ii - jj + kk`, without the other eight elements.
    pub fn rotation_zz(&self) -> f64 {
        let (w, i, j, k) = (self.q.w, self.q.i, self.q.j, self.q.k);
        w * w - i * i - j * j + k * k
    }

    /// Advance by `dt` under force `f_w` (W, gravity not included) and torque `tau_b` (B).
    pub fn step(&mut self, dt: f64, mp: &MassProperties, f_w: &Vec3, tau_b: &Vec3, gravity: bool) {
        let (mass, inertia, inertia_inv) = (mp.mass, &mp.inertia, &mp.inertia_inv);
        let g = if gravity {
            Vec3::new(0.0, 0.0, -GRAVITY)
        } else {
            Vec3::zeros()
        };
        self.a = f_w / mass + g;
        self.v += self.a * dt;
        self.p += self.v * dt;

        // Kick with the applied torque, then drift torque-free by the implicit midpoint rule.
        let w0 = self.omega + inertia_inv * tau_b * dt;
        let mut w1 = w0;
        for _ in 0..4 {
            let wm = 0.5 * (w0 + w1);
            let next = w0 - inertia_inv * wm.cross(&(inertia * wm)) * dt;
            let done = (next - w1).amax() < 1e-13;
            w1 = next;
            if done {
                break;
            }
        }
        let wm = 0.5 * (w0 + w1);
        self.omega = w1;
        self.q *= Quat::from_scaled_axis(wm * dt);
        self.q.renormalize_fast();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A torque-free body tumbling about an axis near the unstable intermediate axis: energy and
    /// world-frame angular momentum must be conserved by the integrator.
    #[test]
    fn torque_free_tumbling_keeps_energy_and_momentum() {
        let inertia = Mat3::from_diagonal(&Vec3::new(0.18, 0.25, 0.32));
        let mp = MassProperties::new(1.0, inertia);
        let mut b = RigidBody::at_rest(Vec3::zeros());
        b.omega = Vec3::new(0.05, 3.0, 0.1);
        let energy = |b: &RigidBody| 0.5 * b.omega.dot(&(inertia * b.omega));
        let momentum = |b: &RigidBody| b.rotation() * (inertia * b.omega);
        let (e0, l0) = (energy(&b), momentum(&b));
        let dt = 1e-3;
        // 20 s: several flips about the intermediate axis.
        for _ in 0..20_000 {
            b.step(dt, &mp, &Vec3::zeros(), &Vec3::zeros(), false);
        }
        let de = (energy(&b) - e0).abs() / e0;
        let dl = (momentum(&b) - l0).norm() / l0.norm();
        assert!(de < 1e-9, "relative energy error {de}");
        assert!(dl < 1e-4, "relative angular momentum error {dl}");
    }

    /// `rotation_zz` is `rotation()[(2, 2)]` bit for bit, for unit quaternions and for the
    /// slightly unnormalised ones the integrator's fast renormalisation leaves, signs of zero
    /// included.
    #[test]
    fn rotation_zz_is_the_rotation_matrix_element_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut b = RigidBody::at_rest(Vec3::zeros());
        let mut check = |q: nalgebra::Quaternion<f64>| {
            b.q = Quat::new_unchecked(q);
            assert_eq!(
                b.rotation_zz().to_bits(),
                b.rotation()[(2, 2)].to_bits(),
                "{q:?}"
            );
        };
        for _ in 0..100_000 {
            let c: [f64; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
            let q = nalgebra::Quaternion::new(c[0], c[1], c[2], c[3]);
            check(q);
            check(q.normalize() * (1.0 + 1e-12 * rng.random_range(-1.0..1.0)));
        }
        for c in [
            [1.0, 0.0, 0.0, 0.0],
            [-0.0, 1.0, -0.0, 0.0],
            [0.0, -0.0, 0.0, -1.0],
        ] {
            check(nalgebra::Quaternion::new(c[0], c[1], c[2], c[3]));
        }
    }

    #[test]
    fn free_fall_matches_closed_form() {
        let mp = MassProperties::new(2.0, Mat3::identity());
        let mut b = RigidBody::at_rest(Vec3::zeros());
        for _ in 0..1000 {
            b.step(1e-3, &mp, &Vec3::zeros(), &Vec3::zeros(), true);
        }
        // Symplectic Euler: z = -g t^2/2 - g t dt/2.
        assert!((b.p.z + 0.5 * GRAVITY * (1.0 + 1e-3)).abs() < 1e-9);
    }
}
