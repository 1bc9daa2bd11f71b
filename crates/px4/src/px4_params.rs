//! The PX4 parameter file of this vehicle: everything `aeroscrew px4` needs PX4 v1.17 to be set
//! to, as `aeroscrew px4 --print-px4-params` prints it.
//!
//! One `NAME VALUE` per line, `#` comments between the groups: PX4's `param set NAME VALUE`
//! takes each line as it is (`sed 's/^[^#]/param set &/'` makes an NSH script of it, e.g. the SD
//! card's `etc/config.txt`), and so does SITL's `PX4_PARAM_NAME=VALUE` environment. Each value
//! was read against PX4's source at the v1.17 branch point (a64536802b); the comment above a
//! group says why it is set.

use crate::motors;
use aeroscrew_onboard::OnboardParams;

/// A parameter's value: PX4's INT32 or FLOAT.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    /// INT32 (enums, bitmasks, counts).
    Int(i64),
    /// FLOAT.
    Float(f64),
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Self::Int(i) => write!(f, "{i}"),
            // No "-0.0000" for a coordinate that is zero to the printed digits.
            Self::Float(x) => write!(f, "{:.4}", if x.abs() < 5e-5 { 0.0 } else { x }),
        }
    }
}

/// A line of the file.
#[derive(Clone, Debug, PartialEq)]
pub enum Line {
    /// A comment.
    Comment(String),
    /// A parameter.
    Param(String, Value),
}

/// The parameter file for the onboard parameters `p`.
pub fn parameter_file(p: &OnboardParams) -> Vec<Line> {
    use Value::{Float, Int};
    let c = |s: &str| Line::Comment(s.to_string());
    let i = |n: &str, v: i64| Line::Param(n.to_string(), Int(v));
    let f = |n: &str, v: f64| Line::Param(n.to_string(), Float(v));
    let geometry = motors::px4_params(&p.vehicle.rotors);
    let mut out = vec![
        c(
            "aeroscrew: PX4 v1.17 parameters of the tilted hexacopter (aeroscrew px4 --print-px4-params)",
        ),
        c(
            "Control allocation: positions and thrust axes in FRD with forward along the screwdriver, m;",
        ),
        c("CT thrust at full command, N; KM > 0 counter-clockwise seen from above"),
    ];
    for (k, v) in geometry.clone() {
        out.push(if k == "CA_AIRFRAME" || k == "CA_ROTOR_COUNT" {
            i(&k, v.round() as i64)
        } else {
            f(&k, v)
        });
    }
    out.push(i("MAV_TYPE", 13));
    out.push(c(
        "Outputs 1-6 are motors 1-6 (Motor m = function 100 + m; with CAN ESCs set UAVCAN_EC_FUNCn instead)",
    ));
    for m in 1..=6 {
        out.push(i(&format!("PWM_MAIN_FUNC{m}"), 100 + m));
    }
    out.push(c(
        "actuator_motors is normalised thrust: the ESC command is its square root (speed ~ command)",
    ));
    out.push(f("THR_MDL_FAC", 1.0));
    out.push(c(
        "PX4's own controller (take-off, position mode, the offboard-loss failsafe) starts from the hover thrust: the weight",
    ));
    out.push(c(
        "over the rotors' upward thrust at full command, mass g / sum(CT * -AZ). Its integrators are reset throughout offboard",
    ));
    out.push(c(
        "with direct actuators, so at PX4's default 0.5 the vehicle climbs when the failsafe takes over",
    ));
    out.push(f("MPC_THR_HOVER", hover_thrust(p.vehicle.mass, &geometry)));
    out.push(c(
        "sensor_combined at 250 Hz inside PX4 (stock v1.17 forwards it over DDS at 100 Hz)",
    ));
    out.push(i("IMU_INTEG_RATE", 250));
    out.push(c(
        "Offboard loss (the runtime stops streaming): after 0.2 s PX4 flies position mode itself. Until then its mixer",
    ));
    out.push(c(
        "keeps the last motor command: in the search, with the tip on the wall, PX4's default 1 s let it slide 9-14 cm",
    ));
    out.push(f("COM_OF_LOSS_T", 0.2));
    out.push(i("COM_OBL_RC_ACT", 0));
    out.push(c(
        "EKF2 fuses the motion capture as external vision (/fmu/in/vehicle_visual_odometry):",
    ));
    out.push(c(
        "horizontal and vertical position and yaw, height from vision; the runtime stamps each pose with",
    ));
    out.push(c(
        "its capture time (EV delay 0) and sends its variance (noise parameters at PX4's minimum)",
    ));
    out.push(i("EKF2_EV_CTRL", 11));
    out.push(i("EKF2_HGT_REF", 3));
    out.push(f("EKF2_EV_DELAY", 0.0));
    out.push(i("EKF2_EV_NOISE_MD", 0));
    out.push(f("EKF2_EVP_NOISE", 0.01));
    out.push(f("EKF2_EVA_NOISE", 0.05));
    out.push(c(
        "Indoors: no GNSS, no barometer, no magnetometer (the heading is the motion capture's)",
    ));
    out.push(i("EKF2_GPS_CTRL", 0));
    out.push(i("EKF2_BARO_CTRL", 0));
    out.push(i("EKF2_MAG_TYPE", 5));
    out
}

/// PX4's normalised hover thrust (`MPC_THR_HOVER`) of a vehicle of `mass` kg with the
/// `CA_ROTOR*` parameters `geometry`: with `THR_MDL_FAC 1` every motor at command `u` gives
/// `u * CT` along its axis, so all at `u` carry `u * sum(CT * -AZ)` upward (FRD: AZ < 0 is up).
/// Within PX4's range for the parameter, [0.1, 0.8].
pub fn hover_thrust(mass: f64, geometry: &[(String, f64)]) -> f64 {
    let get = |n: &str| {
        geometry
            .iter()
            .find(|(k, _)| k == n)
            .map_or(0.0, |(_, v)| *v)
    };
    let up: f64 = (0..6)
        .map(|m| get(&format!("CA_ROTOR{m}_CT")) * -get(&format!("CA_ROTOR{m}_AZ")))
        .sum();
    (mass * aeroscrew_onboard::params::GRAVITY / up).clamp(0.1, 0.8)
}

/// The file as text.
pub fn to_text(lines: &[Line]) -> String {
    let mut s = String::new();
    for l in lines {
        match l {
            Line::Comment(c) => s.push_str(&format!("# {c}\n")),
            Line::Param(n, v) => s.push_str(&format!("{n} {v}\n")),
        }
    }
    s
}

/// Read a parameter file back (`#` comments and blank lines skipped); the error names the line.
pub fn parse(text: &str) -> Result<Vec<(String, f64)>, String> {
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut it = line.split_whitespace();
        let (Some(name), Some(value), None) = (it.next(), it.next(), it.next()) else {
            return Err(format!(
                "line {}: expected `NAME VALUE`, got `{line}`",
                k + 1
            ));
        };
        let ok_name = name.len() <= 16
            && name
                .chars()
                .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_');
        if !ok_name {
            return Err(format!(
                "line {}: `{name}` is not a PX4 parameter name",
                k + 1
            ));
        }
        let v: f64 = value
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| format!("line {}: `{value}` is not a finite number", k + 1))?;
        out.push((name.to_string(), v));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn get(p: &[(String, f64)], n: &str) -> f64 {
        p.iter()
            .find(|(k, _)| k == n)
            .unwrap_or_else(|| panic!("{n} missing"))
            .1
    }

    #[test]
    fn the_file_reads_back_and_names_are_px4_length() {
        let text = to_text(&parameter_file(&OnboardParams::default()));
        let p = parse(&text).unwrap();
        // PX4 parameter names are at most 16 characters (param_info_s name).
        assert!(p.iter().all(|(k, _)| k.len() <= 16));
        assert_eq!(get(&p, "CA_ROTOR_COUNT"), 6.0);
        assert_eq!(get(&p, "CA_ROTOR5_KM"), 0.016);
        // Output n drives motor n.
        for m in 1..=6 {
            assert_eq!(get(&p, &format!("PWM_MAIN_FUNC{m}")), 100.0 + m as f64);
        }
        // External vision: horizontal position (bit 0), vertical position (bit 1), yaw (bit 3).
        assert_eq!(get(&p, "EKF2_EV_CTRL") as i64, 0b1011);
        assert_eq!(get(&p, "EKF2_HGT_REF"), 3.0);
        // EKF2_EVP_NOISE's minimum in PX4 is 0.01 m, EKF2_EVA_NOISE's 0.05 rad.
        assert!(get(&p, "EKF2_EVP_NOISE") >= 0.01 && get(&p, "EKF2_EVA_NOISE") >= 0.05);
        // PX4's controller starts from this vehicle's hover thrust: 5.25 kg on six 25 N rotors
        // tilted 20 deg, 51.5 N / (6 * 25 N * cos 20 deg).
        let hover = get(&p, "MPC_THR_HOVER");
        assert!((hover - 5.25 * 9.81 / (150.0 * 20f64.to_radians().cos())).abs() < 1e-4);
        assert!((hover - 0.3654).abs() < 1e-4, "{hover}");
        // The offboard-loss failsafe: position mode 0.2 s after the last command.
        assert_eq!(get(&p, "COM_OF_LOSS_T"), 0.2);
        assert_eq!(get(&p, "COM_OBL_RC_ACT"), 0.0);
        // A name appears once.
        let mut names: Vec<_> = p.iter().map(|(k, _)| k.clone()).collect();
        names.sort();
        let n = names.len();
        names.dedup();
        assert_eq!(names.len(), n);
    }

    #[test]
    fn malformed_lines_are_refused_with_their_number() {
        assert!(parse("CA_ROTOR_COUNT 6\n# c\n\nX 1").is_ok());
        assert!(parse("CA_ROTOR_COUNT").unwrap_err().starts_with("line 1"));
        assert!(parse("A 1\nca_rotor 2").unwrap_err().starts_with("line 2"));
        assert!(parse("A nan").is_err());
        assert!(parse("A 1 2").is_err());
    }
}
