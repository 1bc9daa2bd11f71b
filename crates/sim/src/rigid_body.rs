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
//!
//! The fixed-point iteration starts from the last step's drift (`omega_{k+1} - omega'`, which
//! changes little from step to step) and stops once the iterate is within [`DRIFT_TOLERANCE`] of
//! the midpoint rule's solution by the contraction's a-posteriori bound: in contact, one or two
//! evaluations of the gyroscopic term instead of three. The attitude's exponential
//! `exp(omega_m dt / 2)` is taken by its Taylor series below [`EXP_SERIES_MAX`] (every step of a
//! mission: |omega_m dt / 2| is below 0.01 for body rates below 20 rad/s), without `sin_cos`.

use aeroscrew_onboard::math::{Mat3, Quat, Vec3};
use aeroscrew_onboard::params::GRAVITY;

/// Largest error of the torque-free drift's fixed-point iterate against the implicit midpoint
/// rule's solution, rad/s (the bound of the contraction; the iteration stops below it).
pub const DRIFT_TOLERANCE: f64 = 1e-13;
/// Most evaluations of the gyroscopic term per step.
const DRIFT_ITERATIONS: usize = 4;
/// Largest half angle `|omega_m dt| / 2` (rad) whose quaternion exponential is taken by its Taylor
/// series: below it the series' remainder (`x^8 / 8!`) is below 1e-20, far below an ulp of 1.
pub const EXP_SERIES_MAX: f64 = 0.01;

/// Mass and inertia of the body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassProperties {
    /// Mass, kg.
    mass: f64,
    /// Inertia about the centre of gravity in B, kg m^2.
    inertia: Mat3,
    /// Its inverse.
    inertia_inv: Mat3,
    /// The diagonals of inertia and inverse when the inertia is diagonal (principal axes along
    /// B's, as every vehicle of the simulator has): their products are then three
    /// multiplications, each the full product's value bit for bit (the off-diagonal terms add
    /// signed zeros to a non-zero number), so the diagonal is taken whenever every product is
    /// non-zero and the vector finite.
    diagonal: Option<(Vec3, Vec3)>,
    /// `2 |I|_inf |I^-1|_inf`: the fixed-point iteration of the drift contracts by at most this
    /// times `dt |omega_m|_inf` per evaluation.
    contraction: f64,
}

impl MassProperties {
    /// From mass and inertia (a singular inertia is replaced by the identity's inverse).
    pub fn new(mass: f64, inertia: Mat3) -> Self {
        let inertia_inv = inertia.try_inverse().unwrap_or_else(Mat3::identity);
        let is_diagonal = |m: &Mat3| (0..3).all(|r| (0..3).all(|c| r == c || m[(r, c)] == 0.0));
        let diagonal = (is_diagonal(&inertia) && is_diagonal(&inertia_inv))
            .then(|| (inertia.diagonal(), inertia_inv.diagonal()));
        let inf_norm = |m: &Mat3| {
            (0..3)
                .map(|r| m.row(r).iter().map(|x| x.abs()).sum::<f64>())
                .fold(0.0, f64::max)
        };
        Self {
            mass,
            inertia,
            inertia_inv,
            diagonal,
            contraction: 2.0 * inf_norm(&inertia) * inf_norm(&inertia_inv),
        }
    }

    /// Mass, kg.
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// Inertia about the centre of gravity in B, kg m^2.
    pub fn inertia(&self) -> &Mat3 {
        &self.inertia
    }

    /// Its inverse.
    pub fn inertia_inv(&self) -> &Mat3 {
        &self.inertia_inv
    }

    /// `inertia * x`.
    #[inline]
    fn mul(&self, x: &Vec3) -> Vec3 {
        match &self.diagonal {
            Some((d, _)) => diagonal_mul(d, &self.inertia, x),
            None => self.inertia * x,
        }
    }

    /// `inertia_inv * x`.
    #[inline]
    fn mul_inv(&self, x: &Vec3) -> Vec3 {
        match &self.diagonal {
            Some((_, d)) => diagonal_mul(d, &self.inertia_inv, x),
            None => self.inertia_inv * x,
        }
    }
}

/// `m * x` for a diagonal `m` of diagonal `d`: `d` times `x` componentwise when that is the full
/// product's value (every component non-zero and `x` finite: each off-diagonal term is then a
/// signed zero added to a non-zero number), the full product otherwise.
#[inline]
fn diagonal_mul(d: &Vec3, m: &Mat3, x: &Vec3) -> Vec3 {
    let p = d.component_mul(x);
    if p.x != 0.0 && p.y != 0.0 && p.z != 0.0 && finite(x) {
        p
    } else {
        m * x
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
    /// The last step's torque-free drift of the angular velocity, `omega_{k+1} - omega'` (B,
    /// rad/s): where the next step's fixed-point iteration starts (zero: from `omega'`).
    pub drift: Vec3,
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
            drift: Vec3::zeros(),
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
        let g = if gravity {
            Vec3::new(0.0, 0.0, -GRAVITY)
        } else {
            Vec3::zeros()
        };
        self.a = f_w / mp.mass + g;
        self.v += self.a * dt;
        self.p += self.v * dt;

        // Kick with the applied torque, then drift torque-free by the implicit midpoint rule:
        // w1 = F(w1) = w0 - dt I^-1 (wm x I wm), wm = (w0 + w1) / 2. F's Lipschitz constant
        // near the iterates is at most `contraction * dt * |wm|_inf` (the cross product's
        // derivative, [wm]x I - [I wm]x, is at most 4 |I| |wm| in the infinity norm, halved by the
        // midpoint), so once it is below 1 the distance of F(w1) to the solution is at most
        // L / (1 - L) |F(w1) - w1|.
        let w0 = self.omega + mp.mul_inv(tau_b) * dt;
        let guess = w0 + self.drift;
        let mut w1 = if finite(&guess) { guess } else { w0 };
        let lipschitz = mp.contraction * dt;
        for _ in 0..DRIFT_ITERATIONS {
            let wm = 0.5 * (w0 + w1);
            let next = w0 - mp.mul_inv(&wm.cross(&mp.mul(&wm))) * dt;
            let change = (next - w1).amax();
            let l = lipschitz * (wm.amax() + change);
            w1 = next;
            if l < 0.5 && change * l < DRIFT_TOLERANCE * (1.0 - l) {
                break;
            }
        }
        let wm = 0.5 * (w0 + w1);
        self.drift = w1 - w0;
        self.omega = w1;
        self.q *= exp_half(&(wm * dt));
        self.q.renormalize_fast();
    }
}

/// Whether every component is finite: `x - x` is zero for a finite `x` and NaN otherwise (two
/// packed instructions and a compare, against three scalar tests).
#[inline]
#[allow(clippy::eq_op)]
fn finite(x: &Vec3) -> bool {
    (x - x) == Vec3::zeros()
}

/// The unit quaternion `exp(h / 2)` of the rotation vector `h` (rad): `UnitQuaternion::
/// from_scaled_axis(h)`, by the Taylor series of `cos x` and `sin x / x` in `x^2 = |h / 2|^2`
/// for `|h / 2|` below [`EXP_SERIES_MAX`] (to within an ulp of the closed form; the series'
/// remainder is below 1e-20), by the closed form above.
pub fn exp_half(h: &Vec3) -> Quat {
    let v = h * 0.5;
    let x2 = v.norm_squared();
    if x2 < EXP_SERIES_MAX * EXP_SERIES_MAX {
        let c = 1.0 - x2 * (1.0 / 2.0 - x2 * (1.0 / 24.0 - x2 * (1.0 / 720.0)));
        let s = 1.0 - x2 * (1.0 / 6.0 - x2 * (1.0 / 120.0 - x2 * (1.0 / 5040.0)));
        Quat::new_unchecked(nalgebra::Quaternion::from_parts(c, v * s))
    } else {
        Quat::from_scaled_axis(*h)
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

    /// The diagonal product is nalgebra's full product bit for bit whenever it is taken, and the
    /// full product is taken for zeros and non-finite vectors.
    #[test]
    fn diagonal_products_are_the_full_products_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let d = Vec3::new(0.21, 0.23, 0.37);
        let m = Mat3::from_diagonal(&d);
        let bits = |v: Vec3| v.map(f64::to_bits);
        let check = |x: Vec3| assert_eq!(bits(diagonal_mul(&d, &m, &x)), bits(m * x), "{x}");
        for _ in 0..100_000 {
            let scale = 10f64.powi(rng.random_range(-300..300));
            check(Vec3::from_fn(|_, _| rng.random_range(-1.0..1.0) * scale));
        }
        for x in [
            Vec3::zeros(),
            Vec3::new(-0.0, 1.0, 2.0),
            Vec3::new(1.0, -0.0, -0.0),
            Vec3::new(f64::NAN, 1.0, 1.0),
            Vec3::new(1.0, f64::INFINITY, 1.0),
            Vec3::new(1e-320, 1.0, -1.0),
        ] {
            check(x);
        }
    }

    /// The series exponential is the closed form's to within a few ulp, and is exactly unit to
    /// the same.
    #[test]
    fn series_exponential_is_the_closed_form() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..100_000 {
            let size = 10f64.powi(rng.random_range(-12..0)) * 2.0 * EXP_SERIES_MAX;
            let h = Vec3::from_fn(|_, _| rng.random_range(-1.0..1.0)) * size;
            let (a, b) = (exp_half(&h), Quat::from_scaled_axis(h));
            assert!(
                (a.coords - b.coords).amax() < 4.0 * f64::EPSILON,
                "{h}: {a:?} {b:?}"
            );
            assert!((a.coords.norm_squared() - 1.0).abs() < 4.0 * f64::EPSILON);
        }
    }

    /// The drift's fixed-point iteration, from the last step's drift and stopped by its bound,
    /// is within its tolerance of the implicit midpoint rule's solution (iterated to the end).
    #[test]
    fn drift_is_within_its_tolerance_of_the_midpoint_solution() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let inertia = Mat3::from_diagonal(&Vec3::new(0.18, 0.25, 0.32));
        let mp = MassProperties::new(5.0, inertia);
        let dt = 1e-3;
        for _ in 0..2000 {
            let mut b = RigidBody::at_rest(Vec3::zeros());
            // Up to 0.5 rad/s about each axis (a mission's rates are below 0.1 rad/s in contact):
            // beyond a few rad/s the four evaluations bound the work before the tolerance.
            b.omega = Vec3::from_fn(|_, _| rng.random_range(-1.0..1.0)) * 0.5;
            let tau = Vec3::from_fn(|_, _| rng.random_range(-1.0..1.0));
            // A few steps, so that the iteration starts from a drift of its own.
            for _ in 0..rng.random_range(0..5) {
                b.step(dt, &mp, &Vec3::zeros(), &tau, true);
            }
            let w0 = b.omega + mp.inertia_inv() * tau * dt;
            let mut w1 = w0;
            for _ in 0..100 {
                let wm = 0.5 * (w0 + w1);
                w1 = w0 - mp.inertia_inv() * wm.cross(&(mp.inertia() * wm)) * dt;
            }
            b.step(dt, &mp, &Vec3::zeros(), &tau, true);
            let err = (b.omega - w1).amax();
            assert!(err < 2.0 * DRIFT_TOLERANCE, "{err:e}");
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
