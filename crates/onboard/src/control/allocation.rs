//! Control allocation for the hexacopter with alternately tilted rotors: `w_act = J u`,
//! `u = omega_rotor^2` (Sec. III-A; J as derived in the paper's ref. 14).
//!
//! Geometry is plain data ([`RotorGeometry`]) and J comes from a pure function
//! ([`RotorGeometry::effectiveness`]), as PX4's `ActuatorEffectivenessRotors` does.
//!
//! Saturation rule: the demand is split into lateral force (body x, y: the contact normal and the
//! sideways push), thrust (body z) and torque (attitude). When the unconstrained solution leaves
//! the rotor-speed limits, the lateral force is scaled down first (attitude before lateral force);
//! if that is not enough the torque is scaled down, keeping the thrust; any remainder is clipped.
//! An upset vehicle recovers its attitude before it goes on pushing a wall.

use crate::math::{Vec3, skew};
use nalgebra::{Matrix6, Vector6};
use serde::{Deserialize, Serialize};

/// Rotor layout and rotor constants of the fully actuated hexacopter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RotorGeometry {
    /// Distance from the body origin (centre of gravity) to each rotor hub, m. Default 0.42 m:
    /// six 15-inch (0.381 m) rotors need at least 0.381 m for tip clearance on a hexagon.
    pub arm_length: f64,
    /// Magnitude of the alternating rotor inclination about each arm axis, degrees.
    /// Default 20 deg (Sec. VI-A: "alternately inclined by +-20 deg").
    pub tilt_deg: f64,
    /// Azimuth of rotor 0 in the body x-y plane, degrees; rotors follow every 60 deg.
    /// Default 30 deg, so the screwdriver shaft along -x passes between rotors 2 and 3.
    pub first_azimuth_deg: f64,
    /// Thrust coefficient k_f, N s^2 / rad^2 (thrust = k_f omega^2). Default 2.5e-5, typical of
    /// a 15-inch propeller: hover at about 600 rad/s for 5.25 kg, 25 N per rotor at 1000 rad/s.
    pub thrust_coefficient: f64,
    /// Drag-torque-to-thrust ratio k_m / k_f, m. Default 0.016, typical of 15-inch propellers.
    pub drag_to_thrust: f64,
    /// Lowest commanded rotor speed (idle), rad/s. Default 100.
    pub speed_min: f64,
    /// Highest rotor speed, rad/s. Default 1000 (25 N per rotor, thrust-to-weight 2.6).
    pub speed_max: f64,
}

impl Default for RotorGeometry {
    fn default() -> Self {
        Self {
            arm_length: 0.42,
            tilt_deg: 20.0,
            first_azimuth_deg: 30.0,
            thrust_coefficient: 2.5e-5,
            drag_to_thrust: 0.016,
            speed_min: 100.0,
            speed_max: 1000.0,
        }
    }
}

/// Number of rotors.
pub const ROTORS: usize = 6;

impl RotorGeometry {
    /// Hub position of rotor `i` in B, m.
    pub fn position(&self, i: usize) -> Vec3 {
        let psi = (self.first_azimuth_deg + 60.0 * i as f64).to_radians();
        Vec3::new(libm::cos(psi), libm::sin(psi), 0.0) * self.arm_length
    }

    /// Thrust direction of rotor `i` in B: e_z tilted about the arm axis by +-tilt, alternating.
    pub fn axis(&self, i: usize) -> Vec3 {
        let psi = (self.first_azimuth_deg + 60.0 * i as f64).to_radians();
        let alpha = self.tilt_deg.to_radians() * self.tilt_sign(i);
        let tangent = Vec3::new(libm::sin(psi), -libm::cos(psi), 0.0);
        Vec3::z() * libm::cos(alpha) + tangent * libm::sin(alpha)
    }

    /// +1 for rotors tilted one way, -1 for the other (alternating).
    pub fn tilt_sign(&self, i: usize) -> f64 {
        if i.is_multiple_of(2) { 1.0 } else { -1.0 }
    }

    /// Spin direction of rotor `i` about its axis: +1 counter-clockwise. Paired with the tilt so
    /// that tilt and drag torque both add yaw authority.
    pub fn spin(&self, i: usize) -> f64 {
        -self.tilt_sign(i)
    }

    /// The effectiveness matrix J: column i is the body wrench `[f_B; tau_B]` per unit omega_i^2.
    pub fn effectiveness(&self) -> Matrix6<f64> {
        let mut j = Matrix6::zeros();
        for i in 0..ROTORS {
            let n = self.axis(i);
            let f = n * self.thrust_coefficient;
            // Reaction drag torque opposes the spin.
            let tau = skew(&self.position(i)) * f
                - n * (self.spin(i) * self.thrust_coefficient * self.drag_to_thrust);
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&f);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(&tau);
        }
        j
    }
}

/// The allocator: J and its inverse, computed once.
#[derive(Clone, Debug)]
pub struct Allocator {
    geometry: RotorGeometry,
    j: Matrix6<f64>,
    j_inv: Matrix6<f64>,
    /// The squared speed limits and the demand bound of [`Allocator::allocate`], computed once.
    lo: f64,
    hi: f64,
    limit: f64,
}

/// Result of one allocation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Allocation {
    /// Commanded rotor speeds, rad/s, inside `[speed_min, speed_max]`.
    pub speeds: [f64; ROTORS],
    /// The body wrench `[f_B; tau_B]` these speeds produce (J u), N and N m.
    pub wrench: Vector6<f64>,
    /// Fraction of the lateral force demand kept (1 = all).
    pub lateral_scale: f64,
    /// Fraction of the torque demand kept (1 = all).
    pub torque_scale: f64,
}

impl Allocator {
    /// Build the allocator; `None` when J is singular (a degenerate geometry, e.g. zero tilt).
    pub fn new(geometry: RotorGeometry) -> Option<Self> {
        let j = geometry.effectiveness();
        let j_inv = j.try_inverse()?;
        // A geometry whose J is numerically rank deficient cannot be flown fully actuated.
        let cond_check = (j * j_inv - Matrix6::identity()).amax();
        if !(cond_check < 1e-6) {
            return None;
        }
        let lo = geometry.speed_min * geometry.speed_min;
        let hi = geometry.speed_max * geometry.speed_max;
        let limit = 1e3 * ROTORS as f64 * hi * j.amax();
        Some(Self {
            geometry,
            j,
            j_inv,
            lo,
            hi,
            limit,
        })
    }

    /// The effectiveness matrix J.
    pub fn effectiveness(&self) -> &Matrix6<f64> {
        &self.j
    }

    /// The geometry.
    pub fn geometry(&self) -> &RotorGeometry {
        &self.geometry
    }

    /// Rotor speeds for the body wrench `[f_B; tau_B]`, applying the saturation rule of the module.
    /// A non-finite demand is treated as zero wrench plus hover-free idle (never NaN commands).
    /// A finite demand is first bounded to a thousand times what the rotors can produce at all:
    /// beyond that it saturates the same way, and `J^-1 w` cannot overflow to infinity (whose
    /// product with a zero scale would be NaN).
    pub fn allocate(&self, wrench_b: &Vector6<f64>) -> Allocation {
        let (lo, hi, limit) = (self.lo, self.hi, self.limit);
        let mut w = [0.0; ROTORS];
        for (wi, x) in w.iter_mut().zip(wrench_b.iter()) {
            *wi = if x.is_finite() {
                x.max(-limit).min(limit)
            } else {
                0.0
            };
        }
        let lateral = [w[0], w[1], 0.0, 0.0, 0.0, 0.0];
        let torque = [0.0, 0.0, 0.0, w[3], w[4], w[5]];
        let thrust = [0.0, 0.0, w[2], 0.0, 0.0, 0.0];
        let u_thrust = mul6(&self.j_inv, &thrust);
        let u_torque = mul6(&self.j_inv, &torque);
        let u_lateral = mul6(&self.j_inv, &lateral);
        // Keep all the torque, and as much lateral force as fits.
        let base: [f64; ROTORS] = core::array::from_fn(|i| u_thrust[i] + u_torque[i]);
        let (torque_scale, lateral_scale) = if in_box(&base, lo, hi) {
            (1.0, max_scale(&base, &u_lateral, lo, hi))
        } else {
            (max_scale(&u_thrust, &u_torque, lo, hi), 0.0)
        };
        let u: [f64; ROTORS] = core::array::from_fn(|i| {
            (u_thrust[i] + u_torque[i] * torque_scale + u_lateral[i] * lateral_scale).clamp(lo, hi)
        });
        let speeds = u.map(libm::sqrt);
        Allocation {
            speeds,
            wrench: Vector6::from(mul6(&self.j, &u)),
            lateral_scale,
            torque_scale,
        }
    }

    /// The body wrench that rotor speeds produce (J omega^2).
    pub fn wrench_of(&self, speeds: &[f64; ROTORS]) -> Vector6<f64> {
        Vector6::from(mul6(&self.j, &speeds.map(|s| s * s)))
    }
}

/// `m x` as nalgebra's `Matrix6 * Vector6` computes it (column by column, `m[:, 0] x[0]` first,
/// then each next column's product added), so bit for bit its result, on plain arrays.
#[inline]
fn mul6(m: &Matrix6<f64>, x: &[f64; ROTORS]) -> [f64; ROTORS] {
    let c = &m.data.0;
    let mut y: [f64; ROTORS] = core::array::from_fn(|i| c[0][i] * x[0]);
    for (ck, xk) in c[1..].iter().zip(&x[1..]) {
        for (yi, cki) in y.iter_mut().zip(ck) {
            *yi += cki * xk;
        }
    }
    y
}

fn in_box(u: &[f64; ROTORS], lo: f64, hi: f64) -> bool {
    u.iter().all(|&x| x >= lo && x <= hi)
}

/// Largest `s` in [0, 1] with `base + s * dir` inside [lo, hi] per component (base assumed inside;
/// if it is not, the components already outside do not restrict `s`).
fn max_scale(base: &[f64; ROTORS], dir: &[f64; ROTORS], lo: f64, hi: f64) -> f64 {
    let mut s: f64 = 1.0;
    for (&b, &d) in base.iter().zip(dir.iter()) {
        if d > 0.0 && b + d > hi {
            s = s.min(((hi - b) / d).max(0.0));
        } else if d < 0.0 && b + d < lo {
            s = s.min(((lo - b) / d).max(0.0));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn make_hex_geometry() -> RotorGeometry {
        RotorGeometry::default()
    }

    #[test]
    fn effectiveness_is_full_rank() {
        let j = make_hex_geometry().effectiveness();
        let svd = j.svd(false, false);
        let smin = svd.singular_values.min();
        let smax = svd.singular_values.max();
        assert!(
            smin > 1e-3 * smax,
            "J rank deficient: singular values {:?}",
            svd.singular_values
        );
    }

    /// The allocator's products on plain arrays are nalgebra's `Matrix6 * Vector6` bit for bit,
    /// zeros and signs included.
    #[test]
    fn array_product_is_nalgebras_bit_for_bit() {
        let a = Allocator::new(make_hex_geometry()).unwrap();
        for x in [
            [0.0, 0.0, 51.5, 0.0, 0.0, 0.0],
            [1.5, -0.3, 0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.02, -0.7, 0.004],
            [-0.0, 3e5, -2.5, 1.0 / 3.0, 7.0, -1e-9],
        ] {
            for m in [&a.j, &a.j_inv] {
                let expect: [f64; ROTORS] = (m * Vector6::from(x)).into();
                let got = mul6(m, &x);
                let bits = |v: &[f64; ROTORS]| v.map(f64::to_bits);
                assert_eq!(bits(&got), bits(&expect), "{x:?}");
            }
        }
    }

    #[test]
    fn zero_tilt_is_not_fully_actuated() {
        let g = RotorGeometry {
            tilt_deg: 0.0,
            ..make_hex_geometry()
        };
        assert!(Allocator::new(g).is_none());
    }

    #[test]
    fn hover_wrench_is_reproduced() {
        let a = Allocator::new(make_hex_geometry()).unwrap();
        let w = Vector6::new(2.0, -1.0, 5.25 * 9.81, 0.1, -0.2, 0.05);
        let out = a.allocate(&w);
        assert_relative_eq!(out.wrench, w, epsilon = 1e-9);
        assert_eq!(out.lateral_scale, 1.0);
        assert_eq!(out.torque_scale, 1.0);
        assert_relative_eq!(a.wrench_of(&out.speeds), w, epsilon = 1e-9);
    }

    #[test]
    fn saturating_demand_keeps_attitude() {
        let a = Allocator::new(make_hex_geometry()).unwrap();
        // 60 N sideways is beyond what +-20 deg tilts can give at hover; the torque must survive.
        let w = Vector6::new(0.0, 60.0, 5.25 * 9.81, 1.5, -1.0, 0.3);
        let out = a.allocate(&w);
        assert!(out.lateral_scale < 1.0);
        assert_eq!(out.torque_scale, 1.0);
        assert_relative_eq!(
            out.wrench.fixed_rows::<3>(3).into_owned(),
            w.fixed_rows::<3>(3).into_owned(),
            epsilon = 1e-9
        );
        assert_relative_eq!(out.wrench[2], w[2], epsilon = 1e-9);
        let (lo, hi) = (a.geometry().speed_min, a.geometry().speed_max);
        assert!(out.speeds.iter().all(|&s| s >= lo - 1e-9 && s <= hi + 1e-9));
    }

    #[test]
    fn huge_finite_demand_gives_finite_speeds() {
        let a = Allocator::new(make_hex_geometry()).unwrap();
        for w in [
            Vector6::new(f64::MAX, 0.0, 0.0, 0.0, 0.0, 0.0),
            Vector6::new(0.0, 0.0, 50.0, 0.0, -1e305, 0.0),
            Vector6::new(-1e300, 1e300, f64::MIN, 1e300, 1e300, -1e300),
        ] {
            let out = a.allocate(&w);
            assert!(
                out.speeds.iter().all(|&s| (100.0..=1000.0).contains(&s)),
                "{w:?}: {:?}",
                out.speeds
            );
        }
    }

    #[test]
    fn non_finite_demand_gives_finite_speeds() {
        let a = Allocator::new(make_hex_geometry()).unwrap();
        let out = a.allocate(&Vector6::new(f64::NAN, 0.0, f64::INFINITY, 0.0, 0.0, 0.0));
        assert!(out.speeds.iter().all(|s| s.is_finite()));
    }
}
