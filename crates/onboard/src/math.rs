//! Small rotation and numeric helpers shared by the onboard units.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// 3-vector of `f64` (SI units; the frame is in the variable name).
pub type Vec3 = Vector3<f64>;
/// 3x3 matrix of `f64`.
pub type Mat3 = Matrix3<f64>;
/// Unit quaternion of `f64`.
pub type Quat = UnitQuaternion<f64>;

/// Skew-symmetric matrix `[v]x` with `[v]x w = v x w`.
#[inline]
pub fn skew(v: &Vec3) -> Mat3 {
    Mat3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The vee map: the vector of a skew-symmetric matrix (inverse of [`skew`]).
#[inline]
pub fn vee(m: &Mat3) -> Vec3 {
    Vec3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

/// Orientation error of Eq. (5): `dq = 1/2 [R_des^T R - R^T R_des]_vee`, expressed in B.
///
/// Sign convention: this is the error of the *current* attitude relative to the desired one, so
/// the controller applies `-K_P dq` (the paper writes `+K_P dq` with `dq` of opposite sense).
#[inline]
pub fn attitude_error(r_wb: &Mat3, r_wb_des: &Mat3) -> Vec3 {
    0.5 * vee(&(r_wb_des.transpose() * r_wb - r_wb.transpose() * r_wb_des))
}

/// `libm::exp` remembered for its last argument: the filters' `exp(-dt / tau)` of a control
/// period that is nearly always the same length is taken once, not every period (the same bits
/// as the call: the argument is compared bit for bit).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExpMemo {
    x_bits: u64,
    value: f64,
}

impl ExpMemo {
    /// Nothing remembered yet (NaN's bits, with NaN, `exp(NaN)`, as the value).
    pub const fn new() -> Self {
        Self {
            x_bits: f64::NAN.to_bits(),
            value: f64::NAN,
        }
    }

    /// `libm::exp(x)`.
    #[inline]
    pub fn exp(&mut self, x: f64) -> f64 {
        if x.to_bits() != self.x_bits {
            self.x_bits = x.to_bits();
            self.value = libm::exp(x);
        }
        self.value
    }
}

impl Default for ExpMemo {
    fn default() -> Self {
        Self::new()
    }
}

/// `x` if finite, otherwise `fallback`: keeps a non-finite value from spreading through a loop.
#[inline]
pub fn finite_or(x: f64, fallback: f64) -> f64 {
    if x.is_finite() { x } else { fallback }
}

/// True when every component is finite.
#[inline]
pub fn all_finite(v: &Vec3) -> bool {
    v.x.is_finite() && v.y.is_finite() && v.z.is_finite()
}

/// Clamp each component of `v` to `[-limit, limit]`; non-finite components become 0.
#[inline]
pub fn clamp_vec(v: &Vec3, limit: f64) -> Vec3 {
    v.map(|x| finite_or(x, 0.0).clamp(-limit, limit))
}

/// `[f64; 3]` to a vector (parameters are stored as arrays so they serialise plainly).
#[inline]
pub fn v3(a: [f64; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

/// Diagonal matrix from a 3-array.
#[inline]
pub fn diag3(a: [f64; 3]) -> Mat3 {
    Mat3::from_diagonal(&v3(a))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn vee_inverts_skew() {
        let v = Vec3::new(0.3, -1.2, 2.0);
        assert_relative_eq!(vee(&skew(&v)), v);
    }

    #[test]
    fn attitude_error_is_axis_angle_for_small_rotations() {
        let r_des = Mat3::identity();
        let r = *Quat::from_scaled_axis(Vec3::new(0.0, 0.0, 0.02))
            .to_rotation_matrix()
            .matrix();
        let e = attitude_error(&r, &r_des);
        assert_relative_eq!(e, Vec3::new(0.0, 0.0, 0.02), epsilon = 1e-5);
    }
}
