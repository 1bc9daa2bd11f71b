//! The true vehicle of one flight, drawn from the seed around the onboard model.
//!
//! The onboard software flies on a model of its vehicle (`[vehicle]`: mass, inertia, TCP, rotor
//! geometry and constants, rotor lag) and of its screwdriver (`[manipulator]`). A real vehicle
//! differs from that model by what its build and calibration leave: [`Uncertainty`] holds the
//! spreads, [`ModelError`] one flight's draw, and [`VehicleTruth`] the vehicle the simulator flies.
//! The onboard software never sees any of it; whatever it must know it learns from what it
//! measures (the free-flight external wrench learnt before contact absorbs a weight or thrust
//! bias, the EKF's accelerometer bias absorbs most of the IMU misalignment).
//!
//! Every error is drawn uniformly within +-spread (bounded: a calibration that leaves an error
//! beyond its tolerance is redone), from its own random stream of the seed, in a fixed order
//! and whatever the spread, so that changing one spread leaves every other draw (hole, sensors,
//! faults, the other errors) where it was. All spreads 0 gives the onboard model exactly, and
//! the flights are those of a simulator without model error, bit for bit (tested).

use aeroscrew_onboard::control::RotorGeometry;
use aeroscrew_onboard::control::allocation::ROTORS;
use aeroscrew_onboard::math::{Mat3, Quat, Vec3, diag3, v3};
use aeroscrew_onboard::params::VehicleModel;
use nalgebra::Matrix6;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Spreads of the model error: each true parameter lies uniformly within +-spread of the onboard
/// model's value. Defaults: what a careful build and bench calibration of a 5.25 kg research
/// hexacopter leaves; `0` everywhere flies the model itself.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Uncertainty {
    /// Mass, relative. Default 0.03: the vehicle is weighed on a scale to 0.1 %, but the flown
    /// mass is not the weighed one: battery packs differ by ~50 g, the tethered power and data
    /// cables of Sec. VI-A hang a varying length, screws and holders are swapped (+-150 g).
    pub mass_rel: f64,
    /// Each principal moment of inertia, relative. Default 0.10: taken from CAD, where wiring,
    /// glue and fasteners are not modelled; a bifilar-pendulum measurement would do 3-5 %.
    pub inertia_rel: f64,
    /// Centre of mass against the body frame origin (the motion-capture marker frame), each
    /// axis, m. Default 3 mm: the marker frame is set on the frame's geometric centre; balancing
    /// on a knife edge finds the centre of gravity to a few mm, and the battery sits within a few mm.
    pub com_offset_m: f64,
    /// TCP (screw tip) position in B, each axis, m. Default 2 mm: measured with a rule from the
    /// marker frame through a 0.65 m carbon shaft and a screw holder.
    pub tcp_offset_m: f64,
    /// Each rotor's thrust coefficient k_f, relative. Default 0.05: propellers of one batch on one
    /// thrust stand differ by a few percent, and the coefficient falls with air density and
    /// battery sag (motor constant) between the calibration and the flight.
    pub thrust_coefficient_rel: f64,
    /// Each rotor's drag (torque) coefficient k_m, relative. Default 0.10: measured less well
    /// than thrust (a torque cell reads a tenth of the thrust cell's relative resolution) and
    /// more sensitive to blade finish.
    pub drag_coefficient_rel: f64,
    /// Each rotor's speed time constant, relative. Default 0.20: identified from a step response
    /// on the bench; it depends on the ESC's settings, battery voltage and the rotor's inertia.
    pub rotor_time_constant_rel: f64,
    /// Each rotor's tilt about its arm, degrees. Default 0.5: 3D-printed or machined tilted motor
    /// mounts on carbon arms, assembled by hand.
    pub rotor_tilt_deg: f64,
    /// Rotation of the IMU against the body frame (angle about a random axis), degrees. Default
    /// 0.5: a flight controller on vibration dampers, aligned by eye and not calibrated against
    /// the motion-capture frame.
    pub imu_misalignment_deg: f64,
    /// Screwdriver servo's torque per ampere, relative. Default 0.05: the Dynamixel datasheet
    /// gives the stall torque at one voltage and temperature; units differ by several percent.
    pub servo_torque_constant_rel: f64,
}

impl Default for Uncertainty {
    fn default() -> Self {
        Self {
            mass_rel: 0.03,
            inertia_rel: 0.10,
            com_offset_m: 0.003,
            tcp_offset_m: 0.002,
            thrust_coefficient_rel: 0.05,
            drag_coefficient_rel: 0.10,
            rotor_time_constant_rel: 0.20,
            rotor_tilt_deg: 0.5,
            imu_misalignment_deg: 0.5,
            servo_torque_constant_rel: 0.05,
        }
    }
}

impl Uncertainty {
    /// No model error: the simulator flies the onboard model itself.
    pub fn none() -> Self {
        Self {
            mass_rel: 0.0,
            inertia_rel: 0.0,
            com_offset_m: 0.0,
            tcp_offset_m: 0.0,
            thrust_coefficient_rel: 0.0,
            drag_coefficient_rel: 0.0,
            rotor_time_constant_rel: 0.0,
            rotor_tilt_deg: 0.0,
            imu_misalignment_deg: 0.0,
            servo_torque_constant_rel: 0.0,
        }
    }

    /// Each spread with its field name and largest allowed value.
    pub fn fields(&self) -> [(&'static str, f64, f64); 10] {
        [
            ("uncertainty.mass_rel", self.mass_rel, 0.2),
            ("uncertainty.inertia_rel", self.inertia_rel, 0.5),
            ("uncertainty.com_offset_m", self.com_offset_m, 0.02),
            ("uncertainty.tcp_offset_m", self.tcp_offset_m, 0.01),
            (
                "uncertainty.thrust_coefficient_rel",
                self.thrust_coefficient_rel,
                0.3,
            ),
            (
                "uncertainty.drag_coefficient_rel",
                self.drag_coefficient_rel,
                0.5,
            ),
            (
                "uncertainty.rotor_time_constant_rel",
                self.rotor_time_constant_rel,
                0.5,
            ),
            ("uncertainty.rotor_tilt_deg", self.rotor_tilt_deg, 5.0),
            (
                "uncertainty.imu_misalignment_deg",
                self.imu_misalignment_deg,
                5.0,
            ),
            (
                "uncertainty.servo_torque_constant_rel",
                self.servo_torque_constant_rel,
                0.3,
            ),
        ]
    }
}

/// One flight's model error: the true value minus the onboard model's, relative (`_rel`) or
/// absolute (with its unit), per parameter. Rotors are numbered as in the onboard geometry.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Default)]
pub struct ModelError {
    /// Mass, relative.
    pub mass_rel: f64,
    /// Principal moments of inertia (x, y, z), relative.
    pub inertia_rel: [f64; 3],
    /// Centre of mass in B, m.
    pub com_offset_m: [f64; 3],
    /// TCP in B, m.
    pub tcp_offset_m: [f64; 3],
    /// Thrust coefficient per rotor, relative.
    pub thrust_coefficient_rel: [f64; ROTORS],
    /// Drag coefficient per rotor, relative.
    pub drag_coefficient_rel: [f64; ROTORS],
    /// Rotor time constant per rotor, relative.
    pub rotor_time_constant_rel: [f64; ROTORS],
    /// Tilt about the arm per rotor (in the sense of that rotor's nominal tilt), degrees.
    pub rotor_tilt_deg: [f64; ROTORS],
    /// IMU misalignment as a rotation vector (B to IMU), degrees.
    pub imu_misalignment_deg: [f64; 3],
    /// Servo torque constant, relative.
    pub servo_torque_constant_rel: f64,
}

/// Number of scalar model-error values (CSV columns).
pub const MODEL_ERROR_VALUES: usize = 1 + 3 + 3 + 3 + 4 * ROTORS + 3 + 1;

fn within(rng: &mut impl Rng, spread: f64) -> f64 {
    // Always draw, so that a zero spread does not shift the draws after it.
    let u: f64 = rng.random();
    if spread == 0.0 {
        0.0
    } else {
        spread * (2.0 * u - 1.0)
    }
}

impl ModelError {
    /// Draw one flight's errors.
    pub fn draw(u: &Uncertainty, rng: &mut impl Rng) -> Self {
        let mass_rel = within(rng, u.mass_rel);
        let inertia_rel = std::array::from_fn(|_| within(rng, u.inertia_rel));
        let com_offset_m = std::array::from_fn(|_| within(rng, u.com_offset_m));
        let tcp_offset_m = std::array::from_fn(|_| within(rng, u.tcp_offset_m));
        let thrust_coefficient_rel = std::array::from_fn(|_| within(rng, u.thrust_coefficient_rel));
        let drag_coefficient_rel = std::array::from_fn(|_| within(rng, u.drag_coefficient_rel));
        let rotor_time_constant_rel =
            std::array::from_fn(|_| within(rng, u.rotor_time_constant_rel));
        let rotor_tilt_deg = std::array::from_fn(|_| within(rng, u.rotor_tilt_deg));
        // A rotation by an angle uniform in [0, spread] about an axis uniform on the sphere.
        let (a, b, c): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
        let imu_misalignment_deg = if u.imu_misalignment_deg == 0.0 {
            [0.0; 3]
        } else {
            let z = 2.0 * a - 1.0;
            let phi = std::f64::consts::TAU * b;
            let s = (1.0 - z * z).max(0.0).sqrt();
            let angle = u.imu_misalignment_deg * c;
            [angle * s * phi.cos(), angle * s * phi.sin(), angle * z]
        };
        let servo_torque_constant_rel = within(rng, u.servo_torque_constant_rel);
        Self {
            mass_rel,
            inertia_rel,
            com_offset_m,
            tcp_offset_m,
            thrust_coefficient_rel,
            drag_coefficient_rel,
            rotor_time_constant_rel,
            rotor_tilt_deg,
            imu_misalignment_deg,
            servo_torque_constant_rel,
        }
    }

    /// Column names of [`Self::values`] in `flights.csv`.
    pub fn columns() -> Vec<String> {
        let mut c = vec!["err_mass_rel".to_string()];
        for ax in ["x", "y", "z"] {
            c.push(format!("err_inertia_{ax}_rel"));
        }
        for ax in ["x", "y", "z"] {
            c.push(format!("err_com_{ax}_m"));
        }
        for ax in ["x", "y", "z"] {
            c.push(format!("err_tcp_{ax}_m"));
        }
        for name in [
            "thrust_coefficient",
            "drag_coefficient",
            "rotor_time_constant",
        ] {
            for i in 0..ROTORS {
                c.push(format!("err_{name}_{i}_rel"));
            }
        }
        for i in 0..ROTORS {
            c.push(format!("err_rotor_tilt_{i}_deg"));
        }
        for ax in ["x", "y", "z"] {
            c.push(format!("err_imu_misalignment_{ax}_deg"));
        }
        c.push("err_servo_torque_constant_rel".to_string());
        c
    }

    /// All values, in the order of [`Self::columns`].
    pub fn values(&self) -> [f64; MODEL_ERROR_VALUES] {
        let mut v = Vec::with_capacity(MODEL_ERROR_VALUES);
        v.push(self.mass_rel);
        v.extend(self.inertia_rel);
        v.extend(self.com_offset_m);
        v.extend(self.tcp_offset_m);
        v.extend(self.thrust_coefficient_rel);
        v.extend(self.drag_coefficient_rel);
        v.extend(self.rotor_time_constant_rel);
        v.extend(self.rotor_tilt_deg);
        v.extend(self.imu_misalignment_deg);
        v.push(self.servo_torque_constant_rel);
        v.try_into().expect("MODEL_ERROR_VALUES counts every field")
    }
}

/// The vehicle the simulator flies (truth), built from the onboard model and a [`ModelError`].
#[derive(Clone, Debug)]
pub struct VehicleTruth {
    /// Mass, kg.
    pub mass: f64,
    /// Inertia about the centre of mass in B, kg m^2.
    pub inertia: Mat3,
    /// Centre of mass in B (from the marker-frame origin), m.
    pub p_bc: Vec3,
    /// TCP in B (from the marker-frame origin), m.
    pub p_bt: Vec3,
    /// Body wrench about the centre of mass per omega_i^2 of each rotor (columns), `[f_B; tau_B]`.
    pub effectiveness: Matrix6<f64>,
    /// Rotor hubs from the centre of mass, in B, m.
    pub hubs: [Vec3; ROTORS],
    /// Speed time constant per rotor, s.
    pub rotor_time_constants: [f64; ROTORS],
    /// Rotation from the IMU's axes to B (identity if aligned).
    pub r_bi: Mat3,
    /// Servo torque constant factor on the configured (true-by-datasheet) one.
    pub servo_torque_factor: f64,
}

impl VehicleTruth {
    /// The true vehicle for `model` with errors `e`.
    pub fn new(model: &VehicleModel, e: &ModelError) -> Self {
        let g: RotorGeometry = model.rotors;
        let p_bc = v3(e.com_offset_m);
        let nominal = g.effectiveness();
        let mut effectiveness = nominal;
        for i in 0..ROTORS {
            let (ef, ed, et) = (
                e.thrust_coefficient_rel[i],
                e.drag_coefficient_rel[i],
                e.rotor_tilt_deg[i],
            );
            if ef != 0.0 || ed != 0.0 || et != 0.0 {
                // The same geometry code with this rotor's constants: tilt about its arm in the
                // sense of its nominal tilt, thrust k_f (1 + ef), drag k_m (1 + ed).
                let gi = RotorGeometry {
                    tilt_deg: g.tilt_deg + et,
                    thrust_coefficient: g.thrust_coefficient * (1.0 + ef),
                    drag_to_thrust: g.drag_to_thrust * (1.0 + ed) / (1.0 + ef),
                    ..g
                };
                let col = gi.effectiveness().column(i).into_owned();
                effectiveness.set_column(i, &col);
            }
            if p_bc != Vec3::zeros() {
                // About the centre of mass: tau_C = tau_B - p_BC x f_B.
                let f = Vec3::new(
                    effectiveness[(0, i)],
                    effectiveness[(1, i)],
                    effectiveness[(2, i)],
                );
                let shift = p_bc.cross(&f);
                for k in 0..3 {
                    effectiveness[(3 + k, i)] -= shift[k];
                }
            }
        }
        let r_bi = if e.imu_misalignment_deg == [0.0; 3] {
            Mat3::identity()
        } else {
            let rv = v3(e.imu_misalignment_deg).map(f64::to_radians);
            *Quat::from_scaled_axis(rv).to_rotation_matrix().matrix()
        };
        Self {
            mass: model.mass * (1.0 + e.mass_rel),
            inertia: diag3(std::array::from_fn(|k| {
                model.inertia[k] * (1.0 + e.inertia_rel[k])
            })),
            p_bc,
            p_bt: v3(model.p_bt) + v3(e.tcp_offset_m),
            effectiveness,
            hubs: std::array::from_fn(|i| g.position(i) - p_bc),
            rotor_time_constants: std::array::from_fn(|i| {
                model.rotor_time_constant * (1.0 + e.rotor_time_constant_rel[i])
            }),
            r_bi,
            servo_torque_factor: 1.0 + e.servo_torque_constant_rel,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
        rand_chacha::ChaCha8Rng::seed_from_u64(seed)
    }

    /// All spreads 0: the truth is the onboard model, to the bit (no arithmetic touches it).
    #[test]
    fn zero_spreads_give_the_model_exactly() {
        let model = VehicleModel::default();
        let e = ModelError::draw(&Uncertainty::none(), &mut rng(3));
        assert_eq!(e, ModelError::default());
        assert!(e.values().iter().all(|x| x.to_bits() == 0));
        let t = VehicleTruth::new(&model, &e);
        assert_eq!(t.mass.to_bits(), model.mass.to_bits());
        assert_eq!(t.inertia, diag3(model.inertia));
        assert_eq!(t.p_bc, Vec3::zeros());
        assert_eq!(t.p_bt, v3(model.p_bt));
        assert_eq!(t.effectiveness, model.rotors.effectiveness());
        assert_eq!(t.r_bi, Mat3::identity());
        assert_eq!(t.servo_torque_factor, 1.0);
        for i in 0..ROTORS {
            assert_eq!(t.hubs[i], model.rotors.position(i));
            assert_eq!(t.rotor_time_constants[i], model.rotor_time_constant);
        }
    }

    /// Each error stays within its spread, and changing one spread leaves the other draws alone.
    #[test]
    fn draws_stay_within_their_spreads_and_do_not_shift_each_other() {
        let u = Uncertainty::default();
        for seed in 0..200 {
            let e = ModelError::draw(&u, &mut rng(seed));
            assert!(e.mass_rel.abs() <= u.mass_rel);
            assert!(e.inertia_rel.iter().all(|x| x.abs() <= u.inertia_rel));
            assert!(e.com_offset_m.iter().all(|x| x.abs() <= u.com_offset_m));
            assert!(e.tcp_offset_m.iter().all(|x| x.abs() <= u.tcp_offset_m));
            assert!(
                e.thrust_coefficient_rel
                    .iter()
                    .all(|x| x.abs() <= u.thrust_coefficient_rel)
            );
            assert!(e.rotor_tilt_deg.iter().all(|x| x.abs() <= u.rotor_tilt_deg));
            assert!(v3(e.imu_misalignment_deg).norm() <= u.imu_misalignment_deg + 1e-12);
            let mut u2 = u;
            u2.mass_rel = 0.0;
            let e2 = ModelError::draw(&u2, &mut rng(seed));
            assert_eq!(e2.mass_rel, 0.0);
            assert_eq!(e2.servo_torque_constant_rel, e.servo_torque_constant_rel);
            assert_eq!(e2.rotor_tilt_deg, e.rotor_tilt_deg);
        }
    }

    /// The true effectiveness is the physics of the drawn rotors: a thrust error scales that
    /// rotor's force alone; with the centre of mass 3 mm ahead of the rotors' centre (+x), the
    /// hover thrust T acts 3 mm behind it and pitches the nose down: +3e-3 T about y.
    #[test]
    fn true_effectiveness_follows_the_drawn_rotor_constants() {
        let model = VehicleModel::default();
        let j0 = model.rotors.effectiveness();
        let e = ModelError {
            thrust_coefficient_rel: [0.05, 0.0, 0.0, 0.0, 0.0, 0.0],
            ..ModelError::default()
        };
        let j = VehicleTruth::new(&model, &e).effectiveness;
        for k in 0..3 {
            assert!((j[(k, 0)] - 1.05 * j0[(k, 0)]).abs() < 1e-18);
            assert_eq!(j[(k, 1)], j0[(k, 1)]);
        }
        let e = ModelError {
            com_offset_m: [0.003, 0.0, 0.0],
            ..ModelError::default()
        };
        let j = VehicleTruth::new(&model, &e).effectiveness;
        let u = nalgebra::Vector6::repeat(600.0 * 600.0);
        let (w0, w) = (j0 * u, j * u);
        let thrust = w0[2];
        assert!(
            (w[4] - w0[4] - 3e-3 * thrust).abs() < 1e-9 * thrust,
            "{w} {w0}"
        );
        assert!((w[3] - w0[3]).abs() < 1e-9 && (w[5] - w0[5]).abs() < 1e-9);
    }
}
