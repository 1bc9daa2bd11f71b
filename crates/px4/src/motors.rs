//! Rotor commands on PX4's wire: the onboard rotor speeds as `actuator_motors` normalised
//! thrusts in PX4's motor order, and the PX4 parameters (`CA_ROTOR*`) of this geometry.
//!
//! Normalised thrust of a rotor: `u = k_f w^2 / (k_f w_max^2) = (w / w_max)^2`, in [0, 1]
//! (PX4's `actuator_motors.control` is thrust, not ESC command; with `THR_MDL_FAC = 1` PX4 sends
//! the ESC `sqrt(u)`, i.e. a command proportional to rotor speed).
//!
//! Motor order: PX4 motor `m` (output function "Motor m+1") is onboard rotor [`MOTOR_ROTOR`]`[m]`,
//! chosen so that the motor positions are those of PX4's stock Hexarotor X (motor 1 right,
//! 2 left, 3 front-left, 4 rear-right, 5 front-right, 6 rear-left) with the autopilot's forward
//! along the screwdriver (see [`crate::frames`]). The spin directions are the opposite of the stock
//! Hexarotor X's and the rotors are tilted: both come from the `CA_ROTOR*` parameters.

use crate::frames::r_bf;
use aeroscrew_onboard::control::allocation::{ROTORS, RotorGeometry};

/// PX4 motor index (0-based) -> onboard rotor index.
pub const MOTOR_ROTOR: [usize; ROTORS] = [1, 4, 3, 0, 2, 5];

/// Why a command was not published.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// A rotor speed is NaN or infinite.
    #[error("rotor {0} command is not finite")]
    NonFinite(usize),
    /// A rotor speed is outside [0, speed_max].
    #[error("rotor {rotor} command {speed} rad/s is outside [0, {max}] rad/s")]
    OutOfRange {
        /// Onboard rotor.
        rotor: usize,
        /// Commanded speed, rad/s.
        speed: f64,
        /// Highest speed, rad/s.
        max: f64,
    },
}

/// Onboard rotor speeds (rad/s) as `actuator_motors.control` (unused entries NaN, as PX4 wants
/// for outputs that are not motors). Refuses a non-finite or out-of-range command rather than
/// clamping it: the caller must not publish it.
pub fn to_actuator_controls(
    speeds: &[f64; ROTORS],
    geometry: &RotorGeometry,
) -> Result<[f32; 12], CommandError> {
    let max = geometry.speed_max;
    let mut out = [f32::NAN; 12];
    for (m, &r) in MOTOR_ROTOR.iter().enumerate() {
        let w = speeds[r];
        if !w.is_finite() {
            return Err(CommandError::NonFinite(r));
        }
        if !(w >= 0.0 && w <= max * (1.0 + 1e-9)) {
            return Err(CommandError::OutOfRange {
                rotor: r,
                speed: w,
                max,
            });
        }
        out[m] = ((w / max).powi(2)).min(1.0) as f32;
    }
    Ok(out)
}

/// `actuator_motors.control` as onboard rotor speeds (rad/s), for the stand-in vehicle. `None`
/// when a motor entry is non-finite or outside [0, 1].
pub fn from_actuator_controls(
    control: &[f32; 12],
    geometry: &RotorGeometry,
) -> Option<[f64; ROTORS]> {
    let mut speeds = [0.0; ROTORS];
    for (m, &r) in MOTOR_ROTOR.iter().enumerate() {
        let u = control[m] as f64;
        if !(u.is_finite() && (0.0..=1.0).contains(&u)) {
            return None;
        }
        speeds[r] = geometry.speed_max * u.sqrt();
    }
    Some(speeds)
}

/// The PX4 parameters of this geometry under direct actuator control, as (name, value) in the
/// order a parameter file lists them. Positions and axes in FRD (forward = the screwdriver).
pub fn px4_params(geometry: &RotorGeometry) -> Vec<(String, f64)> {
    let mut p = vec![
        ("CA_AIRFRAME".to_string(), 0.0),
        ("CA_ROTOR_COUNT".to_string(), ROTORS as f64),
    ];
    let r_fb = r_bf().transpose();
    let ct = geometry.thrust_coefficient * geometry.speed_max * geometry.speed_max;
    for (m, &r) in MOTOR_ROTOR.iter().enumerate() {
        let pos = r_fb * geometry.position(r);
        let axis = r_fb * geometry.axis(r);
        // PX4's KM: positive for a rotor turning counter-clockwise seen from above. The onboard
        // spin is +1 for counter-clockwise about the rotor axis, which points up.
        let km = geometry.spin(r) * geometry.drag_to_thrust;
        for (k, v) in [
            ("PX", pos.x),
            ("PY", pos.y),
            ("PZ", pos.z),
            ("AX", axis.x),
            ("AY", axis.y),
            ("AZ", axis.z),
            ("CT", ct),
            ("KM", km),
        ] {
            p.push((format!("CA_ROTOR{m}_{k}"), v));
        }
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn motor_positions_are_those_of_px4_hexarotor_x_with_forward_along_the_tool() {
        // PX4's Hexarotor X: motor 1 at 90 deg (right), 2 at 270 (left), 3 at 330 (front-left),
        // 4 at 150 (rear-right), 5 at 30 (front-right), 6 at 210 (rear-left); angles from forward
        // towards right.
        let g = RotorGeometry::default();
        let params = px4_params(&g);
        let get = |n: &str| params.iter().find(|(k, _)| k == n).unwrap().1;
        for (m, deg) in [90.0f64, 270.0, 330.0, 150.0, 30.0, 210.0]
            .iter()
            .enumerate()
        {
            let a = deg.to_radians();
            assert_relative_eq!(
                get(&format!("CA_ROTOR{m}_PX")),
                g.arm_length * a.cos(),
                epsilon = 1e-9
            );
            assert_relative_eq!(
                get(&format!("CA_ROTOR{m}_PY")),
                g.arm_length * a.sin(),
                epsilon = 1e-9
            );
            // Thrust points up, which is -z in FRD, tilted by 20 deg.
            assert_relative_eq!(
                get(&format!("CA_ROTOR{m}_AZ")),
                -g.tilt_deg.to_radians().cos(),
                epsilon = 1e-9
            );
        }
    }

    #[test]
    fn the_tool_lies_between_the_two_front_rotors() {
        // The screwdriver is forward (+x FRD): motors 3 and 5 (front-left, front-right) flank it.
        let g = RotorGeometry::default();
        let params = px4_params(&g);
        let get = |n: &str| params.iter().find(|(k, _)| k == n).unwrap().1;
        assert!(get("CA_ROTOR2_PX") > 0.0 && get("CA_ROTOR2_PY") < 0.0);
        assert!(get("CA_ROTOR4_PX") > 0.0 && get("CA_ROTOR4_PY") > 0.0);
    }

    #[test]
    fn hover_speed_maps_to_the_hover_thrust_fraction() {
        // 5.25 kg on six rotors tilted 20 deg: each carries m g / (6 cos 20) = 9.13 N of 25 N.
        let g = RotorGeometry::default();
        let thrust = 5.25 * 9.81 / (6.0 * 20f64.to_radians().cos());
        let w = (thrust / g.thrust_coefficient).sqrt();
        let c = to_actuator_controls(&[w; 6], &g).unwrap();
        for u in &c[..6] {
            assert_relative_eq!(*u as f64, thrust / 25.0, epsilon = 1e-6);
        }
        assert!(c[6..].iter().all(|u| u.is_nan()));
        let back = from_actuator_controls(&c, &g).unwrap();
        for s in back {
            assert_relative_eq!(s, w, epsilon = 1e-3);
        }
    }

    #[test]
    fn each_rotor_goes_to_its_own_motor() {
        let g = RotorGeometry::default();
        let mut w = [500.0; 6];
        w[3] = 1000.0;
        let c = to_actuator_controls(&w, &g).unwrap();
        // Rotor 3 is motor 3 (index 2), front-left.
        assert_eq!(c[2], 1.0);
        assert_eq!(c.iter().filter(|u| **u == 1.0).count(), 1);
    }

    #[test]
    fn non_finite_and_out_of_range_commands_are_refused() {
        let g = RotorGeometry::default();
        let mut w = [500.0; 6];
        w[2] = f64::NAN;
        assert_eq!(
            to_actuator_controls(&w, &g),
            Err(CommandError::NonFinite(2))
        );
        w[2] = 1200.0;
        assert!(matches!(
            to_actuator_controls(&w, &g),
            Err(CommandError::OutOfRange { rotor: 2, .. })
        ));
        w[2] = -1.0;
        assert!(to_actuator_controls(&w, &g).is_err());
        let mut c = [0.5f32; 12];
        c[0] = f32::NAN;
        assert!(from_actuator_controls(&c, &g).is_none());
        c[0] = 1.5;
        assert!(from_actuator_controls(&c, &g).is_none());
    }
}
