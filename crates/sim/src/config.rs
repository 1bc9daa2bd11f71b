//! Scenario configuration: every parameter of the vehicle, controllers, detectors, sensors and
//! environment, read from TOML tables such as `[vehicle]`. Every field is optional (defaults:
//! the paper's, or realistic ones stated where they are set); an unknown field, a wrong type or a
//! value outside its range is refused with the file, the field and what is allowed.

use aeroscrew_onboard::calibration::CalibrationParams;
use aeroscrew_onboard::control::{AdmittanceParams, PoseGains};
use aeroscrew_onboard::detection::{ContactParams, HoleParams};
use aeroscrew_onboard::estimation::{EkfParams, WrenchParams};
use aeroscrew_onboard::mission::{ManipulatorParams, MissionParams, SearchParams};
use aeroscrew_onboard::params::{Rate, Switch, VehicleModel};
use aeroscrew_onboard::{OnboardParams, ParamError};
use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::randomize::{Randomize, RandomizeError};
use crate::sensors::{ImuParams, MocapParams};
use crate::servo::ServoParams;
use crate::truth::Uncertainty;
use crate::wall::{ScrewParams, WallParams};

/// Onboard loop settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct OnboardLoop {
    /// Control rate, Hz. Default 250.
    pub rate_hz: Rate,
    /// Wrench coupling (13) while screwing. Default true.
    pub coupling: Switch,
}

/// Simulator settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimParams {
    /// Physics step, s. Default 1 ms (the stiffest lateral contact, the stuck-friction bristle of
    /// 1e4 N/m on the 0.46 kg effective lateral tip mass, has a period of 42 ms; the tool's bending
    /// against a held screw, 400 N m/rad on the body's 0.18 kg m^2, 130 ms).
    pub dt: f64,
    /// Mission time limit, s: the flight ends `timeout` after it. Default 300.
    pub time_limit_s: f64,
    /// Tilt beyond which the flight is a crash, degrees. Default 45.
    pub crash_tilt_deg: f64,
    /// TCP speed into the wall at contact beyond which the flight is a crash, m/s. Default 0.5.
    pub crash_impact_speed: f64,
    /// Propeller radius used to detect a rotor striking the wall, m. Default 0.19 (15 inch).
    pub prop_radius: f64,
    /// Linear aerodynamic drag of the body, N s/m. Default 0.3.
    pub body_drag: f64,
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            dt: 1e-3,
            time_limit_s: 300.0,
            crash_tilt_deg: 45.0,
            crash_impact_speed: 0.5,
            prop_radius: 0.19,
            body_drag: 0.3,
        }
    }
}

/// Faults injected into a flight. All off by default.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Faults {
    /// Motion-capture gaps: (start s, duration s) pairs.
    pub mocap_gaps: Vec<[f64; 2]>,
    /// Probability that a motion-capture pose is lost, in [0, 1).
    pub mocap_packet_loss: f64,
    /// Factor on the IMU noise (1 = nominal).
    pub imu_noise_scale: Option<f64>,
    /// Step in the accelerometer bias: at time t0 (s) the bias grows by (x, y, z) m/s^2: [t0, x, y, z].
    pub accel_bias_step: Option<[f64; 4]>,
    /// Steady wind force on the body, W, N.
    pub wind: [f64; 3],
    /// Steady external torque on the body, B, N m (e.g. a tether or cable pulling off-centre).
    pub torque: [f64; 3],
    /// A gust: [start s, duration s, fx, fy, fz N], a raised-cosine force profile.
    pub gust: Option<[f64; 5]>,
    /// Thrust scale per rotor (1 = nominal).
    pub rotor_thrust_scale: Option<[f64; 6]>,
}

/// The world apart from the mission's belief about it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct WorldParams {
    /// The distribution the true hole is drawn from around the expected position, as `--prior`
    /// writes a prior (`"uniform:R"`, `"gaussian:SIGMA"`, metres). Default none: the true hole
    /// is drawn from the onboard prior (`[search.prior]`), what the search believes, with the
    /// same random stream and the same draws. With it, the prior stays what the onboard software
    /// believes and the truth is this (e.g. a prior narrower than the truth: a hole surveyed
    /// worse than the mission was told).
    #[serde(with = "hole_dist_text", skip_serializing_if = "Option::is_none")]
    pub hole_dist: Option<aeroscrew_onboard::mission::HolePrior>,
}

impl WorldParams {
    /// Whether every field is its default (nothing to write out).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

/// `prior` as `--prior` and `[world] hole_dist` write it: `uniform:R` or `gaussian:SIGMA`.
pub fn prior_text(p: &aeroscrew_onboard::mission::HolePrior) -> String {
    use aeroscrew_onboard::mission::PriorKind;
    match p.kind {
        PriorKind::Uniform => format!("uniform:{}", p.radius),
        PriorKind::Gaussian => format!("gaussian:{}", p.sigma),
    }
}

/// `[world] hole_dist` as text, read by the onboard prior parser (`HolePrior::parse`).
mod hole_dist_text {
    use aeroscrew_onboard::mission::HolePrior;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(p: &Option<HolePrior>, s: S) -> Result<S::Ok, S::Error> {
        match p {
            Some(p) => s.serialize_str(&super::prior_text(p)),
            None => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<HolePrior>, D::Error> {
        let text = String::deserialize(d)?;
        HolePrior::parse(&text).map(Some).map_err(|e| {
            serde::de::Error::custom(format!(
                "`{text}` is not a hole distribution: {e} (expected uniform:R or gaussian:SIGMA, metres)"
            ))
        })
    }
}

/// The whole configuration of a flight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Onboard loop.
    pub onboard: OnboardLoop,
    /// The onboard model of the vehicle. The true vehicle of each flight is drawn around it
    /// with the spreads of `uncertainty`.
    pub vehicle: VehicleModel,
    /// Spreads of the true vehicle around the onboard model (model error), on by default.
    pub uncertainty: Uncertainty,
    /// Pose controller gains.
    pub control: PoseGains,
    /// Admittance filter and force controller.
    pub admittance: AdmittanceParams,
    /// Wrench estimator.
    pub wrench: WrenchParams,
    /// EKF tuning.
    pub ekf: EkfParams,
    /// Contact detector.
    pub contact: ContactParams,
    /// Hole detector.
    pub hole: HoleParams,
    /// Search pattern.
    pub search: SearchParams,
    /// Manipulator state machine.
    pub manipulator: ManipulatorParams,
    /// Mission.
    pub mission: MissionParams,
    /// The onboard software's in-flight calibration of its thresholds.
    pub calibration: CalibrationParams,
    /// Wall, plate and hole (truth).
    pub wall: WallParams,
    /// Screw and thread (truth).
    pub screw: ScrewParams,
    /// Servo (truth).
    pub servo: ServoParams,
    /// IMU (truth).
    pub imu: ImuParams,
    /// Motion capture (truth).
    pub mocap: MocapParams,
    /// Simulator.
    pub sim: SimParams,
    /// Faults.
    pub faults: Faults,
    /// The truth apart from the mission's belief (the true hole's distribution).
    #[serde(skip_serializing_if = "WorldParams::is_default")]
    pub world: WorldParams,
    /// World parameters drawn per flight from its seed ([`crate::randomize`]); empty by default.
    #[serde(skip_serializing_if = "Randomize::is_empty")]
    pub randomize: Randomize,
}

/// A configuration that cannot be flown.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// File.
        file: String,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML syntax, an unknown field or a wrong type.
    #[error("{file}: {message}")]
    Parse {
        /// File.
        file: String,
        /// What the parser said (names the field).
        message: String,
    },
    /// A value outside its range.
    #[error("{file}: {error}")]
    Invalid {
        /// File (or `<command line>`).
        file: String,
        /// Field and what is allowed.
        error: ParamError,
    },
    /// A `[randomize]` entry that cannot be drawn.
    #[error("{file}: {error}")]
    Randomize {
        /// File (or `<command line>`).
        file: String,
        /// The entry and what is wrong.
        error: RandomizeError,
    },
}

/// The dotted path (`table.key`) of the `key = value` line holding byte `offset` of a TOML text.
fn field_at(text: &str, offset: usize) -> Option<String> {
    let offset = offset.min(text.len());
    let line_start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next()?;
    let key = line.split('=').next()?.trim().trim_matches('"');
    if key.is_empty() || key.starts_with('[') {
        return None;
    }
    let table = text[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['));
    Some(match table {
        Some(t) => format!("{}.{key}", t.trim_matches(|c| c == '[' || c == ']').trim()),
        None => key.to_string(),
    })
}

fn check(ok: bool, field: &'static str, allowed: &'static str) -> Result<(), ParamError> {
    if ok {
        Ok(())
    } else {
        Err(ParamError { field, allowed })
    }
}

impl SimConfig {
    /// Read and validate a TOML file.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            file: file.clone(),
            source,
        })?;
        Self::from_toml(&text, &file)
    }

    /// Parse and validate TOML text; `file` names it in errors.
    pub fn from_toml(text: &str, file: &str) -> Result<Self, ConfigError> {
        let cfg: SimConfig = toml::from_str(text).map_err(|e| {
            let mut message = e
                .to_string()
                .trim_end()
                .replace("expected f64", "expected a number")
                .replace("expected u32", "expected a whole number");
            // A `[randomize]` error names its entry itself (the span is the table's).
            if !message.contains("`randomize")
                && let Some(field) = e.span().and_then(|sp| field_at(text, sp.start))
            {
                message = format!("field `{field}`: {message}");
            }
            ConfigError::Parse {
                file: file.to_string(),
                message,
            }
        })?;
        cfg.check(file)?;
        Ok(cfg)
    }

    /// Check every field ([`SimConfig::validate`]) and the `[randomize]` table against the rest;
    /// `file` names the source in errors.
    pub fn check(&self, file: &str) -> Result<(), ConfigError> {
        self.validate().map_err(|error| ConfigError::Invalid {
            file: file.to_string(),
            error,
        })?;
        self.randomize
            .check(self)
            .map_err(|error| ConfigError::Randomize {
                file: file.to_string(),
                error,
            })
    }

    /// Read the `[randomize]` table of `--randomize FILE.toml`, a file that holds that table
    /// alone (the world's fixed values belong in `--config`).
    pub fn randomize_from_file(path: &Path) -> Result<Randomize, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            file: file.clone(),
            source,
        })?;
        Self::randomize_from_toml(&text, &file)
    }

    /// [`SimConfig::randomize_from_file`] on TOML text; `file` names it in errors.
    pub fn randomize_from_toml(text: &str, file: &str) -> Result<Randomize, ConfigError> {
        let parse = |message: String| ConfigError::Parse {
            file: file.to_string(),
            message,
        };
        let table: toml::Table = toml::from_str(text).map_err(|e| parse(e.to_string()))?;
        if let Some(other) = table.keys().find(|k| *k != "randomize") {
            return Err(parse(format!(
                "a --randomize file holds only a [randomize] table; `{other}` belongs in the --config file"
            )));
        }
        let Some(r) = table.get("randomize") else {
            return Err(parse(
                "no [randomize] table (e.g. `[randomize]` then `wall.mu_kinetic = { uniform = [0.05, 0.4] }`)".into(),
            ));
        };
        r.clone()
            .try_into::<Randomize>()
            .map_err(|e| parse(e.to_string().trim_end().to_string()))
    }

    /// The onboard software's parameters.
    pub fn onboard_params(&self) -> OnboardParams {
        OnboardParams {
            rate_hz: self.onboard.rate_hz,
            vehicle: self.vehicle,
            control: self.control,
            admittance: self.admittance,
            wrench: self.wrench,
            ekf: self.ekf,
            contact: self.contact,
            hole: self.hole,
            search: self.search,
            manipulator: self.manipulator,
            mission: self.mission,
            coupling: self.onboard.coupling,
            calibration: self.calibration,
        }
    }

    /// Check every field.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.onboard_params().validate()?;
        let w = &self.wall;
        let fin = |x: f64| x.is_finite();
        let pos = |x: f64| x.is_finite() && x > 0.0;
        check(
            fin(w.x) && w.x.abs() < 1.0,
            "wall.x",
            "a finite position within 1 m of the mission's wall",
        )?;
        check(
            w.tilt_deg.iter().all(|a| fin(*a) && a.abs() <= 20.0),
            "wall.tilt_deg",
            "angles within +-20 degrees",
        )?;
        for (f, x, max) in [
            ("wall.pose_error_x_m", w.pose_error_x_m, 0.05),
            ("wall.pose_error_y_m", w.pose_error_y_m, 0.05),
            ("wall.pose_error_z_m", w.pose_error_z_m, 0.05),
        ] {
            check(
                fin(x) && (0.0..=max).contains(&x),
                f,
                "a spread in [0, 0.05] m",
            )?;
        }
        check(
            fin(w.pose_error_tilt_deg) && (0.0..=5.0).contains(&w.pose_error_tilt_deg),
            "wall.pose_error_tilt_deg",
            "a spread in [0, 5] degrees",
        )?;
        check(
            w.plate_center.iter().all(|a| fin(*a)),
            "wall.plate_center",
            "finite coordinates",
        )?;
        check(
            pos(w.plate_half_size),
            "wall.plate_half_size",
            "a finite number > 0",
        )?;
        check(
            pos(w.border_height),
            "wall.border_height",
            "a finite number > 0",
        )?;
        check(
            pos(w.stiffness) && w.stiffness <= 1e6,
            "wall.stiffness",
            "a stiffness in (0, 1e6] N/m (stiffer needs a smaller sim.dt)",
        )?;
        check(
            w.damping.is_finite() && w.damping >= 0.0,
            "wall.damping",
            "a finite number >= 0",
        )?;
        check(
            pos(w.lateral_stiffness) && w.lateral_stiffness <= 1e6,
            "wall.lateral_stiffness",
            "a stiffness in (0, 1e6] N/m",
        )?;
        check(
            w.lateral_damping.is_finite() && w.lateral_damping >= 0.0,
            "wall.lateral_damping",
            "a finite number >= 0",
        )?;
        check(
            pos(w.stick_stiffness) && w.stick_stiffness <= 1e6,
            "wall.stick_stiffness",
            "a stiffness in (0, 1e6] N/m",
        )?;
        check(
            w.stick_damping.is_finite() && w.stick_damping >= 0.0,
            "wall.stick_damping",
            "a finite number >= 0",
        )?;
        check(
            fin(w.mu_kinetic) && (0.0..=2.0).contains(&w.mu_kinetic),
            "wall.mu_kinetic",
            "a coefficient in [0, 2]",
        )?;
        check(
            fin(w.mu_static) && w.mu_static >= w.mu_kinetic && w.mu_static <= 2.0,
            "wall.mu_static",
            "a coefficient in [wall.mu_kinetic, 2]",
        )?;
        check(
            pos(w.stick_speed),
            "wall.stick_speed",
            "a finite number > 0",
        )?;
        check(
            pos(w.tip_radius) && w.tip_radius < w.plate_half_size,
            "wall.tip_radius",
            "a radius > 0 smaller than the plate",
        )?;
        check(
            pos(w.hole_clearance) && w.hole_clearance < 0.01,
            "wall.hole_clearance",
            "a clearance in (0, 10 mm)",
        )?;
        check(
            pos(w.catch_depth) && w.catch_depth < w.lead_in_depth,
            "wall.catch_depth",
            "a depth > 0 below wall.lead_in_depth",
        )?;
        check(
            pos(w.lead_in_depth),
            "wall.lead_in_depth",
            "a finite number > 0",
        )?;
        for (field, x, max) in self.uncertainty.fields() {
            check(
                x.is_finite() && (0.0..=max).contains(&x),
                field,
                "a spread >= 0 within its physical range (see the doc of `Uncertainty`)",
            )?;
        }
        check(
            self.world.hole_dist.is_none_or(|p| p.is_valid()),
            "world.hole_dist",
            "uniform:R or gaussian:SIGMA with R, SIGMA in (0, 1) m",
        )?;
        let s = &self.screw;
        check(pos(s.pitch), "screw.pitch", "a finite number > 0")?;
        check(
            pos(s.thread_length),
            "screw.thread_length",
            "a finite number > 0",
        )?;
        check(
            s.run_torque.is_finite() && s.run_torque >= 0.0,
            "screw.run_torque",
            "a finite number >= 0",
        )?;
        check(
            pos(s.seat_stiffness),
            "screw.seat_stiffness",
            "a finite number > 0",
        )?;
        check(
            pos(s.socket_depth),
            "screw.socket_depth",
            "a finite number > 0",
        )?;
        check(
            pos(s.major_diameter) && s.major_diameter > 2.0 * s.pitch && s.major_diameter < 0.1,
            "screw.major_diameter",
            "a diameter above twice screw.pitch and below 0.1 m",
        )?;
        check(
            pos(s.tool_lateral_stiffness) && s.tool_lateral_stiffness <= 1e6,
            "screw.tool_lateral_stiffness",
            "a stiffness in (0, 1e6] N/m",
        )?;
        check(
            pos(s.tool_bending_stiffness) && s.tool_bending_stiffness <= 1e4,
            "screw.tool_bending_stiffness",
            "a stiffness in (0, 1e4] N m/rad (stiffer needs a smaller sim.dt)",
        )?;
        check(
            s.tool_bending_damping.is_finite() && (0.0..=50.0).contains(&s.tool_bending_damping),
            "screw.tool_bending_damping",
            "a damping in [0, 50] N m s/rad",
        )?;
        check(
            s.socket_play.is_finite() && s.socket_play >= 0.0 && s.socket_play < w.hole_clearance,
            "screw.socket_play",
            "a play >= 0 below wall.hole_clearance",
        )?;
        check(
            s.socket_tilt_play_deg.is_finite() && (0.0..=10.0).contains(&s.socket_tilt_play_deg),
            "screw.socket_tilt_play_deg",
            "an angle in [0, 10] degrees",
        )?;
        check(
            s.thread_friction.is_finite() && (0.0..=1.0).contains(&s.thread_friction),
            "screw.thread_friction",
            "a coefficient in [0, 1]",
        )?;
        check(
            s.jam_at.is_none_or(|j| fin(j) && j > 0.0 && j < 1.0),
            "screw.jam_at",
            "a fraction of the thread length in (0, 1)",
        )?;
        let v = &self.servo;
        check(pos(v.inertia), "servo.inertia", "a finite number > 0")?;
        check(
            v.viscous.is_finite() && v.viscous >= 0.0,
            "servo.viscous",
            "a finite number >= 0",
        )?;
        check(
            pos(v.velocity_gain),
            "servo.velocity_gain",
            "a finite number > 0",
        )?;
        check(
            pos(v.torque_constant),
            "servo.torque_constant",
            "a finite number > 0",
        )?;
        check(
            v.current_noise.is_finite() && v.current_noise >= 0.0,
            "servo.current_noise",
            "a finite number >= 0",
        )?;
        let i = &self.imu;
        check(
            fin(i.rate_hz) && (50.0..=2000.0).contains(&i.rate_hz),
            "imu.rate_hz",
            "a rate in [50, 2000] Hz",
        )?;
        check(
            fin(i.latency_s) && (0.0..0.05).contains(&i.latency_s),
            "imu.latency_s",
            "a latency in [0, 0.05) s",
        )?;
        check(
            i.poll_interval_s == 0.0
                || (fin(i.poll_interval_s)
                    && i.poll_interval_s >= 1.0 / i.rate_hz - 1e-9
                    && i.poll_interval_s <= 0.05),
            "imu.poll_interval_s",
            "0 (every sample) or an interval in [1 / imu.rate_hz, 0.05] s",
        )?;
        check(
            i.poll_interval_s == 0.0
                || (self.onboard.rate_hz.0 * i.poll_interval_s - 1.0).abs() < 0.01,
            "onboard.rate_hz",
            "the rate imu.poll_interval_s delivers, 1 / imu.poll_interval_s",
        )?;
        check(
            fin(i.internal_rate_hz)
                && i.internal_rate_hz >= i.rate_hz
                && i.internal_rate_hz <= 32_000.0,
            "imu.internal_rate_hz",
            "a rate in [imu.rate_hz, 32000] Hz",
        )?;
        check(
            fin(i.vibration_accel) && (0.0..=50.0).contains(&i.vibration_accel),
            "imu.vibration_accel",
            "an RMS in [0, 50] m/s^2 (0: no vibration; an accelerometer clips at 16 g)",
        )?;
        check(
            fin(i.vibration_blade_pass) && (0.0..=10.0).contains(&i.vibration_blade_pass),
            "imu.vibration_blade_pass",
            "a ratio in [0, 10]",
        )?;
        for (f, x) in [
            ("imu.accel_noise", i.accel_noise),
            ("imu.gyro_noise", i.gyro_noise),
            ("imu.accel_bias_sigma", i.accel_bias_sigma),
            ("imu.gyro_bias_sigma", i.gyro_bias_sigma),
        ] {
            check(x.is_finite() && x >= 0.0, f, "a finite number >= 0")?;
        }
        let m = &self.mocap;
        check(
            fin(m.rate_hz) && (10.0..=1000.0).contains(&m.rate_hz),
            "mocap.rate_hz",
            "a rate in [10, 1000] Hz",
        )?;
        check(
            fin(m.latency_s) && (0.0..0.1).contains(&m.latency_s),
            "mocap.latency_s",
            "a latency in [0, 0.1) s (the EKF keeps 128 ms of history)",
        )?;
        check(
            m.position_noise.is_finite() && m.position_noise >= 0.0,
            "mocap.position_noise",
            "a finite number >= 0",
        )?;
        check(
            m.attitude_noise.is_finite() && m.attitude_noise >= 0.0,
            "mocap.attitude_noise",
            "a finite number >= 0",
        )?;
        let sim = &self.sim;
        check(
            fin(sim.dt) && sim.dt >= 1e-5 && sim.dt <= 2e-3,
            "sim.dt",
            "a step in [1e-5, 2e-3] s",
        )?;
        let ratio = 1.0 / (self.onboard.rate_hz.0 * sim.dt);
        check(
            (ratio - ratio.round()).abs() < 1e-6 && ratio >= 1.0,
            "sim.dt",
            "a step that divides the onboard control period",
        )?;
        check(
            fin(sim.time_limit_s) && sim.time_limit_s > 0.0 && sim.time_limit_s <= 3600.0,
            "sim.time_limit_s",
            "a time in (0, 3600] s",
        )?;
        check(
            fin(sim.crash_tilt_deg) && sim.crash_tilt_deg > 0.0 && sim.crash_tilt_deg < 90.0,
            "sim.crash_tilt_deg",
            "an angle in (0, 90) degrees",
        )?;
        check(
            pos(sim.crash_impact_speed),
            "sim.crash_impact_speed",
            "a finite number > 0",
        )?;
        check(
            pos(sim.prop_radius),
            "sim.prop_radius",
            "a finite number > 0",
        )?;
        check(
            sim.body_drag.is_finite() && sim.body_drag >= 0.0,
            "sim.body_drag",
            "a finite number >= 0",
        )?;
        let f = &self.faults;
        check(
            f.mocap_gaps
                .iter()
                .all(|g| fin(g[0]) && g[0] >= 0.0 && fin(g[1]) && g[1] > 0.0),
            "faults.mocap_gaps",
            "pairs [start >= 0 s, duration > 0 s]",
        )?;
        check(
            fin(f.mocap_packet_loss) && (0.0..1.0).contains(&f.mocap_packet_loss),
            "faults.mocap_packet_loss",
            "a probability in [0, 1)",
        )?;
        check(
            f.imu_noise_scale
                .is_none_or(|x| fin(x) && (0.0..=100.0).contains(&x)),
            "faults.imu_noise_scale",
            "a factor in [0, 100]",
        )?;
        check(
            f.accel_bias_step.is_none_or(|s| {
                s.iter().all(|x| fin(*x)) && s[0] >= 0.0 && s[1..].iter().all(|b| b.abs() <= 5.0)
            }),
            "faults.accel_bias_step",
            "[t0 >= 0 s, bx, by, bz] with |b| <= 5 m/s^2",
        )?;
        check(
            f.wind.iter().all(|x| fin(*x) && x.abs() <= 50.0),
            "faults.wind",
            "forces within +-50 N",
        )?;
        check(
            f.torque.iter().all(|x| fin(*x) && x.abs() <= 10.0),
            "faults.torque",
            "torques within +-10 N m",
        )?;
        check(
            f.gust.is_none_or(|g| {
                g.iter().all(|x| fin(*x))
                    && g[0] >= 0.0
                    && g[1] > 0.0
                    && g[2..].iter().all(|x| x.abs() <= 50.0)
            }),
            "faults.gust",
            "[start >= 0 s, duration > 0 s, fx, fy, fz] with forces within +-50 N",
        )?;
        check(
            f.rotor_thrust_scale
                .is_none_or(|s| s.iter().all(|x| fin(*x) && (0.0..=1.5).contains(x))),
            "faults.rotor_thrust_scale",
            "six factors in [0, 1.5]",
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_is_the_default() {
        assert_eq!(
            SimConfig::from_toml("", "x.toml").unwrap(),
            SimConfig::default()
        );
    }

    #[test]
    fn unknown_field_is_refused_with_its_name() {
        let e = SimConfig::from_toml("[vehicle]\nmas = 5.0\n", "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.toml") && e.contains("mas"), "{e}");
    }

    #[test]
    fn negative_mass_and_nan_are_refused() {
        for text in ["[vehicle]\nmass = -5.0\n", "[vehicle]\nmass = nan\n"] {
            let e = SimConfig::from_toml(text, "x.toml")
                .unwrap_err()
                .to_string();
            assert!(e.contains("vehicle.mass") && e.contains("> 0"), "{e}");
        }
    }

    #[test]
    fn wrong_type_threshold_and_oversized_pattern_are_refused() {
        let e = SimConfig::from_toml("[vehicle]\nmass = \"heavy\"\n", "x.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`vehicle.mass`") && e.contains("expected a number"),
            "{e}"
        );
        let e = SimConfig::from_toml("[contact]\nthreshold = 1.5\n", "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("contact.threshold"), "{e}");
        let e = SimConfig::from_toml("[search]\ndiameter = 0.5\n", "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("search.diameter") && e.contains("plate"), "{e}");
    }
}
