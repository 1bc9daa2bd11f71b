//! All onboard parameters in one tree, with the paper's defaults, and their validation.

use crate::calibration::CalibrationParams;
use crate::control::{AdmittanceParams, PoseGains, RotorGeometry};
use crate::detection::{ContactParams, HoleParams, WINDOW_CAPACITY};
use crate::estimation::{EkfParams, WrenchParams};
use crate::mission::{ManipulatorParams, MissionParams, SearchParams};
use core::fmt;
use serde::{Deserialize, Serialize};

/// Standard gravity, m/s^2.
pub const GRAVITY: f64 = 9.81;

/// The onboard model of the vehicle (what the flight software believes it flies).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VehicleModel {
    /// Mass, kg. Sec. VI-A: 5.25 kg.
    pub mass: f64,
    /// Principal moments of inertia about B's axes, kg m^2. Not in the paper; default
    /// (0.18, 0.18, 0.32): a 5.25 kg hexacopter with 0.42 m arms (six ~0.45 kg motor-rotor units
    /// on the arms, battery and shaft near the centre).
    pub inertia: [f64; 3],
    /// TCP (screw tip) in B, m. Not in the paper; default (-0.65, 0, 0): the shaft along -x
    /// reaches past the 15-inch rotors (hub 0.42 m, tip radius 0.19 m).
    pub p_bt: [f64; 3],
    /// Rotor layout and constants.
    pub rotors: RotorGeometry,
    /// First-order time constant of the rotor speed, s. Not in the paper; default 0.03 s, typical
    /// of a 15-inch rotor on its ESC.
    pub rotor_time_constant: f64,
    /// Delay from the onboard software's command to the motors taking it, s, beyond what the
    /// IMU samples' time stamps show (the onboard software measures a sample's age on arrival
    /// itself). Default 0: the simulator's rotors take each command at once. The pose
    /// controller fits its gains to the whole loop delay (`crate::control::delay`), so a link
    /// that delays the commands must be given here. With `aeroscrew px4` this is PX4's part, from
    /// `sensor_combined`'s time stamp to its mixer sending the command: through stock PX4 v1.17
    /// SITL and the Micro XRCE-DDS Agent 4 ms median, 8-24 ms at the 99th percentile
    /// (`aeroscrew vehicle --sitl` reports it as `sitl.commands.px4_lag_ms`; give the 99th
    /// percentile). On the bench, propellers off: log `sensor_combined` and `actuator_outputs`
    /// (`SDLOG_PROFILE` high rate) while the runtime streams, step the command (a pose offset
    /// moved by hand) and read the time from the sample that first shows the step's cause to
    /// the output that answers it, less the runtime's own share (`aeroscrew px4` prints it).
    pub actuation_delay_s: f64,
}

impl Default for VehicleModel {
    fn default() -> Self {
        Self {
            mass: 5.25,
            inertia: [0.18, 0.18, 0.32],
            p_bt: [-0.65, 0.0, 0.0],
            rotors: RotorGeometry::default(),
            rotor_time_constant: 0.03,
            actuation_delay_s: 0.0,
        }
    }
}

/// Everything the onboard software is configured with.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct OnboardParams {
    /// Control loop rate, Hz. Not in the paper; default 250 Hz (the IMU rate).
    pub rate_hz: Rate,
    /// Vehicle model.
    pub vehicle: VehicleModel,
    /// Pose controller gains.
    pub control: PoseGains,
    /// Admittance filter and force controller.
    pub admittance: AdmittanceParams,
    /// Wrench estimator.
    pub wrench: WrenchParams,
    /// Pose EKF.
    pub ekf: EkfParams,
    /// Contact detection.
    pub contact: ContactParams,
    /// Hole detection.
    pub hole: HoleParams,
    /// Search pattern.
    pub search: SearchParams,
    /// Manipulator.
    pub manipulator: ManipulatorParams,
    /// Mission and state-machine timing.
    pub mission: MissionParams,
    /// Wrench coupling (13) while screwing. Default on.
    pub coupling: Switch,
    /// In-flight calibration of the detection thresholds (`crate::calibration`).
    pub calibration: CalibrationParams,
}

/// Control rate wrapper with its default (250 Hz).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Rate(pub f64);
impl Default for Rate {
    fn default() -> Self {
        Rate(250.0)
    }
}

/// A boolean that defaults to on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Switch(pub bool);
impl Default for Switch {
    fn default() -> Self {
        Switch(true)
    }
}

/// A parameter outside what is allowed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParamError {
    /// Dotted path of the field, e.g. `vehicle.mass`.
    pub field: &'static str,
    /// What is allowed, e.g. `a finite number > 0`.
    pub allowed: &'static str,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{}` must be {}", self.field, self.allowed)
    }
}

fn positive(field: &'static str, x: f64) -> Result<(), ParamError> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(ParamError {
            field,
            allowed: "a finite number > 0",
        })
    }
}
fn non_negative(field: &'static str, x: f64) -> Result<(), ParamError> {
    if x.is_finite() && x >= 0.0 {
        Ok(())
    } else {
        Err(ParamError {
            field,
            allowed: "a finite number >= 0",
        })
    }
}
fn finite(field: &'static str, x: f64) -> Result<(), ParamError> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(ParamError {
            field,
            allowed: "a finite number",
        })
    }
}
fn unit_open(field: &'static str, x: f64) -> Result<(), ParamError> {
    if x.is_finite() && x > 0.0 && x < 1.0 {
        Ok(())
    } else {
        Err(ParamError {
            field,
            allowed: "a number in (0, 1)",
        })
    }
}
fn all3(
    field: &'static str,
    a: [f64; 3],
    check: fn(&'static str, f64) -> Result<(), ParamError>,
) -> Result<(), ParamError> {
    a.iter().try_for_each(|&x| check(field, x))
}

impl OnboardParams {
    /// Check every field; the first offending one is returned.
    pub fn validate(&self) -> Result<(), ParamError> {
        let rate = self.rate_hz.0;
        if !(rate.is_finite() && (50.0..=2000.0).contains(&rate)) {
            return Err(ParamError {
                field: "onboard.rate_hz",
                allowed: "a rate in [50, 2000] Hz",
            });
        }
        let v = &self.vehicle;
        positive("vehicle.mass", v.mass)?;
        all3("vehicle.inertia", v.inertia, positive)?;
        all3("vehicle.p_bt", v.p_bt, finite)?;
        if !(v.p_bt[0] < -0.05) {
            return Err(ParamError {
                field: "vehicle.p_bt",
                allowed: "a tool point on the -x side of the body, x < -0.05 m",
            });
        }
        positive("vehicle.rotor_time_constant", v.rotor_time_constant)?;
        if !(v.actuation_delay_s.is_finite() && (0.0..0.1).contains(&v.actuation_delay_s)) {
            return Err(ParamError {
                field: "vehicle.actuation_delay_s",
                allowed: "a delay in [0, 0.1) s",
            });
        }
        let r = &v.rotors;
        positive("vehicle.rotors.arm_length", r.arm_length)?;
        if !(r.tilt_deg.is_finite() && r.tilt_deg > 1.0 && r.tilt_deg < 60.0) {
            return Err(ParamError {
                field: "vehicle.rotors.tilt_deg",
                allowed: "an angle in (1, 60) degrees",
            });
        }
        finite("vehicle.rotors.first_azimuth_deg", r.first_azimuth_deg)?;
        positive("vehicle.rotors.thrust_coefficient", r.thrust_coefficient)?;
        positive("vehicle.rotors.drag_to_thrust", r.drag_to_thrust)?;
        non_negative("vehicle.rotors.speed_min", r.speed_min)?;
        positive("vehicle.rotors.speed_max", r.speed_max)?;
        if r.speed_min >= r.speed_max {
            return Err(ParamError {
                field: "vehicle.rotors.speed_min",
                allowed: "below vehicle.rotors.speed_max",
            });
        }
        let hover = v.mass * GRAVITY / (6.0 * libm::cos(r.tilt_deg.to_radians()));
        if r.thrust_coefficient * r.speed_max * r.speed_max < 1.2 * hover {
            return Err(ParamError {
                field: "vehicle.rotors.speed_max",
                allowed: "high enough for 1.2 x hover thrust per rotor",
            });
        }
        let c = &self.control;
        all3("control.kp_position", c.kp_position, positive)?;
        all3("control.kd_position", c.kd_position, positive)?;
        all3("control.ki_position", c.ki_position, non_negative)?;
        all3("control.kp_attitude", c.kp_attitude, positive)?;
        all3("control.kd_attitude", c.kd_attitude, positive)?;
        all3(
            "control.kp_attitude_sliding",
            c.kp_attitude_sliding,
            positive,
        )?;
        all3(
            "control.kd_attitude_sliding",
            c.kd_attitude_sliding,
            positive,
        )?;
        all3("control.ki_attitude", c.ki_attitude, non_negative)?;
        non_negative("control.integral_force_limit", c.integral_force_limit)?;
        non_negative("control.integral_torque_limit", c.integral_torque_limit)?;
        let a = &self.admittance;
        all3("admittance.mass", a.mass, positive)?;
        all3("admittance.damping", a.damping, positive)?;
        all3("admittance.stiffness", a.stiffness, non_negative)?;
        non_negative("admittance.coupling_gain", a.coupling_gain)?;
        non_negative("admittance.force_kp", a.force_kp)?;
        non_negative("admittance.force_ki", a.force_ki)?;
        non_negative("admittance.force_kd", a.force_kd)?;
        positive("admittance.max_displacement", a.max_displacement)?;
        all3("wrench.k_force", self.wrench.k_force, positive)?;
        all3("wrench.k_torque", self.wrench.k_torque, positive)?;
        let e = &self.ekf;
        positive("ekf.accel_noise", e.accel_noise)?;
        positive("ekf.gyro_noise", e.gyro_noise)?;
        positive("ekf.accel_bias_walk", e.accel_bias_walk)?;
        positive("ekf.gyro_bias_walk", e.gyro_bias_walk)?;
        positive("ekf.mocap_position_noise", e.mocap_position_noise)?;
        positive("ekf.mocap_attitude_noise", e.mocap_attitude_noise)?;
        positive("ekf.initial_accel_bias_sigma", e.initial_accel_bias_sigma)?;
        positive("ekf.initial_gyro_bias_sigma", e.initial_gyro_bias_sigma)?;
        positive("ekf.gate", e.gate)?;
        if e.reset_after_rejections == 0 {
            return Err(ParamError {
                field: "ekf.reset_after_rejections",
                allowed: "an integer >= 1",
            });
        }
        let window_ok = |s: f64| s.is_finite() && s > 0.0 && s * rate <= WINDOW_CAPACITY as f64;
        let d = &self.contact;
        positive("contact.dp0", d.dp0)?;
        positive("contact.envelope0", d.envelope0)?;
        positive("contact.f_norm", d.f_norm)?;
        non_negative("contact.c1", d.c1)?;
        non_negative("contact.c2", d.c2)?;
        positive("contact.c3", d.c3)?;
        unit_open("contact.threshold", d.threshold)?;
        if !window_ok(d.window_s) {
            return Err(ParamError {
                field: "contact.window_s",
                allowed: "a window > 0 s of at most 256 control periods",
            });
        }
        non_negative("contact.on_delay_s", d.on_delay_s)?;
        non_negative("contact.off_delay_s", d.off_delay_s)?;
        let h = &self.hole;
        positive("hole.envelope0", h.envelope0)?;
        positive("hole.dw0", h.dw0)?;
        positive("hole.c4", h.c4)?;
        non_negative("hole.c5", h.c5)?;
        unit_open("hole.threshold", h.threshold)?;
        non_negative("hole.hold_s", h.hold_s)?;
        non_negative("hole.contact_hold_s", h.contact_hold_s)?;
        if !window_ok(h.window_s) {
            return Err(ParamError {
                field: "hole.window_s",
                allowed: "a window > 0 s of at most 256 control periods",
            });
        }
        positive("hole.wall_filter_s", h.wall_filter_s)?;
        non_negative("hole.sliding_speed", h.sliding_speed)?;
        non_negative("hole.wall_valid_s", h.wall_valid_s)?;
        non_negative("hole.min_depth", h.min_depth)?;
        non_negative("hole.wall_min_travel", h.wall_min_travel)?;
        let s = &self.search;
        positive("search.diameter", s.diameter)?;
        if s.rays == 0 || s.rays > 64 {
            return Err(ParamError {
                field: "search.rays",
                allowed: "an integer in 1..=64",
            });
        }
        non_negative("search.growth", s.growth)?;
        if !(s.max_scale.is_finite() && s.max_scale >= 1.0) {
            return Err(ParamError {
                field: "search.max_scale",
                allowed: "a number >= 1",
            });
        }
        if !(s.speed.is_finite() && s.speed > 0.0 && s.speed <= 0.2) {
            return Err(ParamError {
                field: "search.speed",
                allowed: "a speed in (0, 0.2] m/s",
            });
        }
        positive("search.spiral_pitch", s.spiral_pitch)?;
        positive("search.max_lag", s.max_lag)?;
        non_negative("search.spiral_start", s.spiral_start)?;
        positive("search.max_integral_push", s.max_integral_push)?;
        if let Err(field) = s.coverage.check() {
            return Err(ParamError {
                field,
                allowed: "a value in the range stated in its documentation (mission/coverage.rs)",
            });
        }
        if let Err(field) = s.set_down.check() {
            return Err(ParamError {
                field,
                allowed: "a value in the range stated in its documentation (mission/setdown.rs)",
            });
        }
        let ps = s.prior.position_sigma;
        if !(ps.is_finite() && (0.0..=crate::mission::prior::MAX_POSITION_SIGMA).contains(&ps)) {
            return Err(ParamError {
                field: "search.prior.position_sigma",
                allowed: "a length in [0, 0.05] m",
            });
        }
        if !s.prior.is_valid() {
            return Err(ParamError {
                field: "search.prior",
                allowed: "a uniform radius or a Gaussian sigma in (0, 1) m",
            });
        }
        let m = &self.mission;
        finite("mission.wall_x", m.wall_x)?;
        finite("mission.plate_center", m.plate_center[0])?;
        finite("mission.plate_center", m.plate_center[1])?;
        positive("mission.plate_half_size", m.plate_half_size)?;
        if !(m.expected_hole[0].is_finite() && m.expected_hole[1].is_finite())
            || m.expected_hole[0].abs() > m.plate_half_size
            || m.expected_hole[1].abs() > m.plate_half_size
        {
            return Err(ParamError {
                field: "mission.expected_hole",
                allowed: "a point on the plate, |y|, |z| <= mission.plate_half_size",
            });
        }
        if s.diameter > 2.0 * m.plate_half_size {
            return Err(ParamError {
                field: "search.diameter",
                allowed: "at most the plate width (2 x mission.plate_half_size)",
            });
        }
        if !(m.home_distance.is_finite() && m.home_distance > 0.1 && m.home_distance < 5.0) {
            return Err(ParamError {
                field: "mission.home_distance",
                allowed: "a distance in (0.1, 5) m",
            });
        }
        positive("mission.cruise_speed", m.cruise_speed)?;
        positive("mission.creep_speed", m.creep_speed)?;
        non_negative("mission.creep_distance", m.creep_distance)?;
        positive("mission.touch_speed", m.touch_speed)?;
        non_negative("mission.touch_distance", m.touch_distance)?;
        positive("mission.approach_overshoot", m.approach_overshoot)?;
        non_negative("mission.contact_settle_s", m.contact_settle_s)?;
        for (field, f) in [
            ("mission.contact_force", m.contact_force),
            ("mission.search_contact_force", m.search_contact_force),
        ] {
            if !(f.is_finite() && f > 0.0 && f <= 20.0) {
                return Err(ParamError {
                    field,
                    allowed: "a force in (0, 20] N",
                });
            }
        }
        if !(m.detach_force.is_finite() && m.detach_force < 0.0) {
            return Err(ParamError {
                field: "mission.detach_force",
                allowed: "a finite force < 0 N (pulling)",
            });
        }
        positive("mission.search_time_limit_s", m.search_time_limit_s)?;
        if !(m.hole_test_deg.is_finite() && m.hole_test_deg > 0.0 && m.hole_test_deg <= 10.0) {
            return Err(ParamError {
                field: "mission.hole_test_deg",
                allowed: "an angle in (0, 10] degrees",
            });
        }
        if !(m.hole_test_max_deg.is_finite()
            && m.hole_test_max_deg >= m.hole_test_deg
            && m.hole_test_max_deg <= 20.0)
        {
            return Err(ParamError {
                field: "mission.hole_test_max_deg",
                allowed: "an angle in [mission.hole_test_deg, 20] degrees",
            });
        }
        positive("mission.hole_test_rate_deg_s", m.hole_test_rate_deg_s)?;
        non_negative("mission.hole_test_ramp_s", m.hole_test_ramp_s)?;
        positive("mission.hole_test_circle_s", m.hole_test_circle_s)?;
        positive("mission.hole_test_limit_s", m.hole_test_limit_s)?;
        positive("mission.hole_test_tolerance", m.hole_test_tolerance)?;
        positive("mission.centre_tolerance", m.centre_tolerance)?;
        positive("mission.centre_limit_s", m.centre_limit_s)?;
        positive("mission.centre_speed", m.centre_speed)?;
        positive("mission.screw_pitch", m.screw_pitch)?;
        positive("mission.screw_thread_length", m.screw_thread_length)?;
        positive("mission.no_advance_turns", m.no_advance_turns)?;
        unit_open("mission.min_advance_ratio", m.min_advance_ratio)?;
        unit_open("mission.min_thread_fraction", m.min_thread_fraction)?;
        positive("mission.screwing_limit_s", m.screwing_limit_s)?;
        positive("mission.detach_distance", m.detach_distance)?;
        positive("mission.detach_limit_s", m.detach_limit_s)?;
        positive("mission.home_tolerance", m.home_tolerance)?;
        non_negative("mission.home_hold_s", m.home_hold_s)?;
        positive("mission.mocap_timeout_s", m.mocap_timeout_s)?;
        if let Err((field, allowed)) = self.calibration.check() {
            return Err(ParamError { field, allowed });
        }
        let p = &self.manipulator;
        positive("manipulator.tightening_torque", p.tightening_torque)?;
        positive("manipulator.torque_constant", p.torque_constant)?;
        positive("manipulator.speed_limit", p.speed_limit)?;
        unit_open("manipulator.current_fraction", p.current_fraction)?;
        positive("manipulator.hold_s", p.hold_s)?;
        positive("manipulator.still_rad", p.still_rad)?;
        if crate::control::Allocator::new(v.rotors).is_none() {
            return Err(ParamError {
                field: "vehicle.rotors",
                allowed: "a geometry whose allocation matrix J is full rank",
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        OnboardParams::default().validate().unwrap();
    }

    #[test]
    fn negative_mass_is_refused_by_name() {
        let mut p = OnboardParams::default();
        p.vehicle.mass = -1.0;
        assert_eq!(p.validate().unwrap_err().field, "vehicle.mass");
        p.vehicle.mass = f64::NAN;
        assert_eq!(p.validate().unwrap_err().field, "vehicle.mass");
    }
}
