//! In-flight calibration: measure what the detection thresholds depend on, then set them.
//!
//! A stage of its own in the control period ([`crate::Autopilot::step`], after the wrench
//! estimate and before the detectors). It sees only the onboard estimates and measures:
//!
//! - **the wrench estimate's noise in hover**, in free flight before the approach (clear of the
//!   wall): the spread of the estimated external force about its slow part (the free-flight
//!   wrench, learnt over 1 s), per axis, and the contact confidence `alpha_c` of Eq. (17) there,
//!   its mean and spread (what the contact detector sees when there is no contact);
//! - **the noise on the plate** once the Contact state settles (the tip still, pushed at the
//!   paper's 2 N): the spread of the normal contact force and of the tip's estimated lateral
//!   position (what the hole detector's envelope, Eq. 19, sees of a tip that does not move);
//! - **while the tip slides** in the search: the normal force's spread about its recent level
//!   (what the near-miss detector compares its drop with); the kinetic friction (the lateral
//!   force against the direction of sliding over the normal force, at speeds near the search's);
//!   and the break-away peaks (the largest lateral push on a stuck tip, over the normal force,
//!   when it starts to move: the static friction); and from the kinetic friction, the fling
//!   of the tip across the bore it gives (`Calibration::fling_m`, reported only).
//!
//! From them, when `enabled`, it chooses (each a stated multiple of what was measured, the
//! paper's value as a floor where the paper gives one):
//!
//! - the contact threshold `alpha_c,thresh` (Eq. 18): the hover mean of `alpha_c` plus
//!   `contact_sigmas` of its hover spread, at least Table I's 0.4, at most `contact_threshold_max`;
//! - the hole detector's reference envelope `eps_par,0` (Eq. 19): a still tip's lateral spread
//!   times `envelope_margin`, divided by `1 - alpha_h,thresh`, so that a tip held still reads
//!   `envelope_margin` times further above the threshold than its noise; at least Table I's 1 cm;
//! - the near-miss drop (`search.coverage.near_miss_drop`): `near_miss_sigmas` times the sliding
//!   normal force's spread (the plate's spread before the tip has slid), at least
//!   `near_miss_drop_min` (the paper has no near-miss detector);
//! - the hole test's lateral push: `stiction_margin` times the measured stiction `mu_s N` (the
//!   median of the recent break-away peaks; `mu_static_unmeasured` before the first), at least
//!   the paper's 0.5 N (Sec. VI-A: its 2 deg tilt gives about 0.5 N at the TCP); the hole test
//!   (`crate::autopilot`) must push the tip that hard in every direction before it may pass;
//! - the leash (`search.max_lag`) and the coverage search's largest lead of its reference over
//!   the tip (`search.coverage.max_lead`): long enough that the lateral position gain alone
//!   pushes a stuck tip with `stiction_margin` times the stiction at the search's contact force,
//!   at least the configured 5 mm and 4 mm, so a tip held by friction breaks away at once
//!   instead of waiting for the integral (it looks like a tip in the hole meanwhile).
//!
//! With `enabled = false` every threshold stays at its configured value (the paper's, in
//! `configs/paper.toml`); the measurements are still made and reported. What cannot be measured
//! in flight stays a parameter with a doc comment on how to measure it on the bench.
//!
//! Every window and filter is in seconds and runs on each step's own `dt`, so the calibration
//! means the same at any control rate and under jitter.

pub mod sensors;
pub mod stats;

use crate::math::Quat;
use crate::math::Vec3;
use sensors::SensorNoise;
use serde::{Deserialize, Serialize};
use stats::{LowPass, PlaneFit, Recent, RunningStats};

/// Break-away peaks remembered for the stiction's median.
pub const BREAKAWAYS: usize = 8;

/// Parameters of the calibration stage (`[calibration]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationParams {
    /// Set the thresholds from the measurements. Default true; `false` (`configs/paper.toml`)
    /// keeps the configured values and only reports what was measured.
    pub enabled: bool,
    /// Free flight after the start before the hover noise counts, s. Default 1 (the free-flight
    /// wrench filter, 1 s, has settled).
    pub hover_settle_s: f64,
    /// Set the estimator's sensor noise (`ekf.accel_noise`, `gyro_noise`,
    /// `mocap_position_noise`, `mocap_attitude_noise`) from the noise measured in hover
    /// (`sensors`), once `sensor_min_s` of hover is measured (with `enabled`). Default true:
    /// the configured values are a datasheet's, and the accelerometer also reads the rotors'
    /// vibration. Measured (default world, 300 flights, seed 21): `ekf.accel_noise` 0.05 (the
    /// IMU's white noise) 96.7 %, 0.15 98.0 %, 0.5 98.3 %, 1.5 98.3 %; with 0.3 m/s^2 of
    /// accelerometer noise in the world (200 flights, seed 11) 63.0 % with the configured 0.05
    /// and 81.0 % with the true 0.3.
    pub estimator_noise: bool,
    /// Hover measured before the sensor noise is handed to the estimator, s. Default 1 (250 IMU
    /// samples and 100 poses: the noise within about 5 %).
    pub sensor_min_s: f64,
    /// Cluster time over which the IMU's samples are averaged before their noise is measured,
    /// s (`sensors`): the noise the estimator integrates, not the vibration that averages out
    /// within it. Default 0.02.
    pub sensor_cluster_s: f64,
    /// Time in Contact before the plate noise counts, s. Default 0.5: the force loop has settled
    /// from the first touch (at 1 cm/s) by then; the search starts at 1 s (`contact_settle_s`).
    pub plate_settle_s: f64,
    /// Time in Search Pattern before the sliding statistics count, s. Default 0.5 (the push
    /// steps from the Contact state's 2 N to the search's force when the search starts).
    pub sliding_settle_s: f64,
    /// Time constant of the sliding statistics (force spread, kinetic friction), s of sliding.
    /// Default 5.
    pub sliding_window_s: f64,
    /// Contact threshold: hover mean of alpha_c plus this many hover standard deviations.
    /// Default 6 (one exceedance in about 1e9 samples of Gaussian noise; alpha_c's noise is
    /// correlated over the 0.1 s of the wrench filter, so about once in 10^5 s of hover).
    pub contact_sigmas: f64,
    /// Largest contact threshold, in (0, 1). Default 0.7: the tip still on the plate at the
    /// paper's 2 N reads alpha_c of about 0.9 (force 5/9, envelope 2/9, position error up to 2/9).
    pub contact_threshold_max: f64,
    /// Near-miss drop: this many standard deviations of the sliding normal force about its
    /// recent level. Default 4. The force estimate is the wrench observer's, filtered over 0.1 s
    /// (`wrench.k_force`), so its noise gives about ten independent samples a second; a Gaussian
    /// spread passes 4 sigma once an hour of sliding, 3 sigma about once a minute. The signal is
    /// the dip of a tip crossing the bore without being caught, about 0.6 N at 0.8 mm beside the
    /// hole at the search's speed: with the vibrating flight controller of the default world
    /// (0.14 N of spread while sliding) 6 sigma put it out of reach. Measured (1000 flights each,
    /// default world): seed 1, 3/4/5/6 sigma gave 93.9/95.0/93.6/93.0 % success; on seed 5,
    /// not tuned on, 6 sigma 92.6 % and 4 sigma 95.2 %; the randomized worlds
    /// (`configs/randomize.toml`, 400 flights, seed 2001) 48.8 % and 50.2 %, the world without
    /// vibration or plate error 95.3 % and 95.4 %.
    pub near_miss_sigmas: f64,
    /// Smallest near-miss drop, N. Default 0.15: below it the tip's stick-slip is felt as a near
    /// miss everywhere (0.1 N gave false alarms in a world with 0.05 N of noise).
    pub near_miss_drop_min: f64,
    /// Hole detector's envelope: a still tip's lateral spread times this, over
    /// `1 - hole.threshold`. Default 2.
    pub envelope_margin: f64,
    /// The hole test's lateral push over the measured stiction `mu_s N`. Default 1.5: a tip held
    /// only by friction breaks away at `mu_s N`; the margin covers the force estimate's error
    /// (0.25 N RMS on the normal in the default world) and a stiction higher than the peaks seen.
    pub stiction_margin: f64,
    /// Static friction assumed before any break-away has been measured (a hole test at first
    /// contact, a search that never stuck), and whenever calibration is off for the leash.
    /// Default 0.5: the upper end of the plates the software is meant for (plastic and metal on
    /// painted, anodised or bare metal and wood: mu_s 0.1-0.5). To measure on the bench: pull the
    /// screw tip pressed on a sample of the plate with a spring scale.
    pub mu_static_unmeasured: f64,
    /// Largest static friction the hole test and the leash are sized for, whatever was
    /// measured. Default 0.7. Two reasons, one of physics and one of the test's reach: a
    /// break-away is measured wherever the tip sticks, and where it sticks in the bore or on its
    /// rim (the search crossing the hole before the hole detector has held for its second) the
    /// bore's wall, not friction, held it, and the peak reads as a friction of 0.5-1.4 (measured
    /// in the default world, with a true mu_s of 0.18); and the friction-proof test pushes at
    /// most about 2.3 N at its 12 deg (`mission.hole_test_max_deg`), which proves a stiction of
    /// 2.3 / (`stiction_margin` x 2 N) = 0.77 at most. A push sized beyond it can never be
    /// reached, and every hole test in the hole times out. 0.7 covers the plates the software
    /// is meant for (mu_k up to 0.4, break-away 0-50 % above it: mu_s up to 0.6). The
    /// measured value is reported as it is (`mu_static`); `mu_static_used` is capped.
    pub mu_static_max: f64,
    /// The tip counts as stuck while its estimate stays within this of where it stopped, m;
    /// at least `stuck_spread_factor` times the still tip's measured lateral spread. Default
    /// 1 mm: a tip sliding at the search's 2.5 cm/s leaves it in 40 ms, before `stuck_min_s`.
    pub stuck_radius: f64,
    /// The stuck radius over the still tip's measured lateral spread (its estimate's noise).
    /// Default 1.5.
    pub stuck_spread_factor: f64,
    /// Time the tip must stay stuck before its break-away counts, s. Default 0.1.
    pub stuck_min_s: f64,
    /// A tip stuck within this of where the last hole test started is not a measurement of
    /// friction, m: it may be in the bore, whose wall holds it against any push, and the hole
    /// test may have been rejected for a reason other than the tip being on bare plate (a push
    /// short of the calibration's within its time limit). Its break-away would read as a
    /// friction several times the plate's, raise the hole test's push beyond what the test
    /// can reach and reject the next test in the hole too. Default 4 mm: the bore's 2 mm play
    /// across, 1 mm of the estimate's error from the attitude on the shaft, and the 1 mm
    /// stuck radius.
    pub hole_test_exclusion_m: f64,
    /// Smallest normal force, over the search's contact force, at which a sample of the
    /// friction counts. Default 0.5: a tip that is leaving the surface (a bounce, a near miss,
    /// the far rim of the bore) pushes laterally with no normal force to divide it by.
    pub min_normal_ratio: f64,
    /// Least spread (standard deviation along y and along z) of the sliding tip's estimated
    /// positions before the plane fitted through its estimated depth counts as the plate's
    /// surface, m. Default 8 mm (the 6 cm disc searched out to about 16 mm): the depth
    /// estimate's error (about 0.2 mm, correlated over seconds) over a 3 mm spread tilted the
    /// fit by up to 1.1 deg after a 9 s search (measured), and the screw aligned with that jammed;
    /// over the whole disc the fit is within about 0.1 deg of the plate (default world, seeds 1,
    /// 3, 4, 5).
    pub plate_fit_min_spread_m: f64,
    /// Largest plate tilt the fit may report, degrees; a larger fit is not trusted (the tip
    /// crossing the raised border, a surface that is not a plane) and the plate is taken as
    /// believed. Default 3.
    pub plate_tilt_max_deg: f64,
    /// A sliding sample counts for the plate's plane only within this of the plane fitted so
    /// far (of the samples' mean depth while they span less than 1 mm), m. Default 1 mm: the
    /// depth estimate's noise is about 0.2 mm (measured in the default world), a tip caught in
    /// the bore is its lead-in depth (3 mm) below the surface.
    pub plate_fit_gate_m: f64,
    /// The hole detector's window (`hole.window_s`) is lengthened until the search's reference
    /// speed spans this many times the lateral extent at which a sliding tip reads as blocked,
    /// `(1 - alpha_h,thresh) eps_par,0`. Default 1.5. With the calibrated envelope a tip held
    /// still reads above the threshold however noisy its estimate; a sliding tip must read
    /// below it, which it does only if it moves more within the window than that extent: with a
    /// noisy estimate (a still tip's estimated extent of 11 mm, an envelope of 38 mm, measured
    /// in a randomized world) and a slow search (1.5 cm/s for a 0.6 mm clearance) the 0.5 s
    /// window spans 7 mm and the detector fired on the sliding tip 46 times in 120 s. In the
    /// default world the window stays the configured 0.5 s (it needs 0.36 s).
    pub hole_window_margin: f64,
    /// Longest hole-detector window the calibration may set, s. Default 3 (the window's
    /// capacity, [`crate::detection::hole::HOLE_WINDOW_CAPACITY`] samples, holds 3 s at 250 Hz).
    pub hole_window_max_s: f64,
}

impl Default for CalibrationParams {
    fn default() -> Self {
        Self {
            enabled: true,
            hover_settle_s: 1.0,
            estimator_noise: true,
            sensor_min_s: 1.0,
            sensor_cluster_s: 0.02,
            plate_settle_s: 0.5,
            sliding_settle_s: 0.5,
            sliding_window_s: 5.0,
            contact_sigmas: 6.0,
            contact_threshold_max: 0.7,
            near_miss_sigmas: 4.0,
            near_miss_drop_min: 0.15,
            envelope_margin: 2.0,
            stiction_margin: 1.5,
            mu_static_unmeasured: 0.5,
            mu_static_max: 0.7,
            stuck_radius: 0.001,
            stuck_spread_factor: 1.5,
            stuck_min_s: 0.1,
            hole_test_exclusion_m: 0.004,
            min_normal_ratio: 0.5,
            plate_fit_min_spread_m: 0.008,
            plate_tilt_max_deg: 3.0,
            plate_fit_gate_m: 0.001,
            hole_window_margin: 1.5,
            hole_window_max_s: 3.0,
        }
    }
}

impl CalibrationParams {
    /// Whether the values can be flown (for [`crate::OnboardParams::validate`]): the field that
    /// is not, with what is allowed.
    pub fn check(&self) -> Result<(), (&'static str, &'static str)> {
        let nonneg = |x: f64| x.is_finite() && x >= 0.0;
        let pos = |x: f64| x.is_finite() && x > 0.0;
        if !nonneg(self.hover_settle_s) {
            return Err(("calibration.hover_settle_s", "a finite time >= 0 s"));
        }
        if !pos(self.sensor_min_s) {
            return Err(("calibration.sensor_min_s", "a finite time > 0 s"));
        }
        if !(nonneg(self.sensor_cluster_s) && self.sensor_cluster_s <= 1.0) {
            return Err(("calibration.sensor_cluster_s", "a time in [0, 1] s"));
        }
        if !nonneg(self.plate_settle_s) {
            return Err(("calibration.plate_settle_s", "a finite time >= 0 s"));
        }
        if !nonneg(self.sliding_settle_s) {
            return Err(("calibration.sliding_settle_s", "a finite time >= 0 s"));
        }
        if !pos(self.sliding_window_s) {
            return Err(("calibration.sliding_window_s", "a finite time > 0 s"));
        }
        if !(pos(self.contact_sigmas) && self.contact_sigmas <= 20.0) {
            return Err(("calibration.contact_sigmas", "a number in (0, 20]"));
        }
        if !(self.contact_threshold_max > 0.0 && self.contact_threshold_max < 1.0) {
            return Err(("calibration.contact_threshold_max", "a number in (0, 1)"));
        }
        if !(pos(self.near_miss_sigmas) && self.near_miss_sigmas <= 50.0) {
            return Err(("calibration.near_miss_sigmas", "a number in (0, 50]"));
        }
        if !(nonneg(self.near_miss_drop_min) && self.near_miss_drop_min <= 10.0) {
            return Err(("calibration.near_miss_drop_min", "a force in [0, 10] N"));
        }
        if !(nonneg(self.hole_window_margin) && self.hole_window_margin <= 20.0) {
            return Err(("calibration.hole_window_margin", "a number in [0, 20]"));
        }
        if !(pos(self.hole_window_max_s) && self.hole_window_max_s <= 3.0) {
            return Err(("calibration.hole_window_max_s", "a time in (0, 3] s"));
        }
        if !(pos(self.envelope_margin) && self.envelope_margin <= 20.0) {
            return Err(("calibration.envelope_margin", "a number in (0, 20]"));
        }
        if !(self.stiction_margin.is_finite() && (1.0..=5.0).contains(&self.stiction_margin)) {
            return Err(("calibration.stiction_margin", "a number in [1, 5]"));
        }
        if !(pos(self.mu_static_unmeasured) && self.mu_static_unmeasured <= 2.0) {
            return Err((
                "calibration.mu_static_unmeasured",
                "a coefficient in (0, 2]",
            ));
        }
        if !(pos(self.mu_static_max) && self.mu_static_max <= 2.0) {
            return Err(("calibration.mu_static_max", "a coefficient in (0, 2]"));
        }
        if !(pos(self.stuck_radius) && self.stuck_radius < 0.02) {
            return Err(("calibration.stuck_radius", "a distance in (0, 20 mm)"));
        }
        if !(nonneg(self.stuck_spread_factor) && self.stuck_spread_factor <= 20.0) {
            return Err(("calibration.stuck_spread_factor", "a number in [0, 20]"));
        }
        if !nonneg(self.stuck_min_s) {
            return Err(("calibration.stuck_min_s", "a finite time >= 0 s"));
        }
        if !(nonneg(self.hole_test_exclusion_m) && self.hole_test_exclusion_m < 0.05) {
            return Err((
                "calibration.hole_test_exclusion_m",
                "a distance in [0, 50 mm)",
            ));
        }
        if !(nonneg(self.min_normal_ratio) && self.min_normal_ratio <= 1.0) {
            return Err(("calibration.min_normal_ratio", "a number in [0, 1]"));
        }
        if !(pos(self.plate_fit_min_spread_m) && self.plate_fit_min_spread_m < 0.1) {
            return Err((
                "calibration.plate_fit_min_spread_m",
                "a length in (0, 0.1) m",
            ));
        }
        if !(pos(self.plate_fit_gate_m) && self.plate_fit_gate_m < 0.1) {
            return Err(("calibration.plate_fit_gate_m", "a length in (0, 0.1) m"));
        }
        if !(pos(self.plate_tilt_max_deg) && self.plate_tilt_max_deg <= 30.0) {
            return Err((
                "calibration.plate_tilt_max_deg",
                "an angle in (0, 30] degrees",
            ));
        }
        Ok(())
    }
}

/// What the calibration has measured and what it chose from it. `None`: not measured yet.
/// Forces in N along W (x: the wall normal, out of the wall; y, z: along the plate).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Calibration {
    /// Whether the thresholds below are set from the measurements (else: configured values).
    pub enabled: bool,
    /// Seconds of hover measured.
    pub hover_s: f64,
    /// The accelerometer's noise per sample and axis measured in hover (its white noise and
    /// the vibration it reads), m/s^2.
    pub accel_noise: Option<f64>,
    /// The gyroscope's noise per sample and axis measured in hover, rad/s.
    pub gyro_noise: Option<f64>,
    /// The motion capture's position noise per pose and axis measured in hover, m.
    pub mocap_position_noise: Option<f64>,
    /// The motion capture's attitude noise per pose and axis measured in hover, rad.
    pub mocap_attitude_noise: Option<f64>,
    /// Whether the estimator runs on the measured sensor noise (else on the configured).
    pub estimator_noise_set: bool,
    /// Standard deviation of the estimated external force in hover about its free-flight part,
    /// per axis (x, y, z), N.
    pub hover_force_sigma_n: Option<[f64; 3]>,
    /// Mean of the contact confidence alpha_c in hover.
    pub hover_alpha_c_mean: Option<f64>,
    /// Standard deviation of alpha_c in hover.
    pub hover_alpha_c_sigma: Option<f64>,
    /// Seconds of the settled Contact state measured.
    pub plate_s: f64,
    /// Standard deviation of the estimated normal contact force with the tip still, N.
    pub plate_force_sigma_n: Option<f64>,
    /// Extent (max - min, the norm of y and z) of the still tip's estimated lateral position
    /// over the last settled Contact, m.
    pub plate_lateral_spread_m: Option<f64>,
    /// Seconds of sliding measured.
    pub sliding_s: f64,
    /// Standard deviation of the sliding normal force about its recent (0.2 s) level, N.
    pub sliding_force_sigma_n: Option<f64>,
    /// Kinetic friction: lateral force against the sliding direction over the normal force.
    pub mu_kinetic: Option<f64>,
    /// Static friction: median of the recent break-away peaks over the normal force.
    pub mu_static: Option<f64>,
    /// Break-away peaks measured.
    pub breakaways: u32,
    /// Contact threshold alpha_c,thresh in use.
    pub contact_threshold: f64,
    /// Hole detector's reference envelope eps_par,0 in use, m.
    pub hole_envelope_m: f64,
    /// Hole detector's window in use, s: the configured `hole.window_s`, lengthened until the
    /// search's speed spans `hole_window_margin` times the extent a blocked tip reads within.
    pub hole_window_s: f64,
    /// Near-miss drop in use, N.
    pub near_miss_drop_n: f64,
    /// Static friction the hole test and the leash are sized for.
    pub mu_static_used: f64,
    /// Lateral push the hole test must reach in every direction before it may pass, N.
    pub hole_test_push_n: f64,
    /// Leash (largest lateral setpoint lead over the estimated tip) in use, m.
    pub leash_m: f64,
    /// Largest lead of the coverage search's reference over the estimated tip in use, m.
    pub search_lead_m: f64,
    /// The plate's tilt against the believed plane, measured by the plane fitted through the
    /// sliding tip's estimated depth: the angles (degrees) of its surface along y and along z
    /// (`atan` of `dx/dy`, `dx/dz`; x out of the wall). The screw is aligned with the normal it
    /// gives (`mission.align_to_plate`).
    pub plate_tilt_deg: Option<[f64; 2]>,
    /// The fling across the bore this plate gives, m: over the bore the sliding tip loses its
    /// support and the friction the body was pushing against, and that push flings the tip
    /// across the bore by `mu_k h m / m_eff` while it sinks the catch depth `h`, whatever the
    /// push (`m / m_eff`: the body's mass over the tip's lateral effective mass at the end of
    /// the shaft, [`fling_mass_ratio`]). From the measured `mu_kinetic` and the mission's
    /// `search.coverage.catch_depth`. Reported, not acted on.
    pub fling_m: Option<f64>,
    /// `fling_m` over the play the bore gives a crossing tip, twice the clearance
    /// (`search.coverage.capture_radius`): at 1 or more no sliding pass can be caught, however
    /// slow (in the randomized worlds of `configs/randomize.toml`, success falls from about 75 %
    /// below 0.25 to 0-4 % above 1; the default world's is 0.24).
    pub fling_to_play: Option<f64>,
}

/// The body's mass over the screw tip's lateral effective mass, `m / m_eff` with
/// `1 / m_eff = 1 / m + l^2 / I` (a lateral force at the tip accelerates the body and turns it
/// about the axis through the centre of mass perpendicular to the force and the shaft),
/// averaged over the two lateral directions: W y turns the body about B z (lever `p_bt` in x-y,
/// inertia `I_zz`), W z about B y (lever in x-z, `I_yy`). For the default vehicle (5.25 kg,
/// inertia 0.18/0.18/0.32 kg m^2, tip 0.65 m ahead): 7.9 and 13.3, 10.6 on average. 1 for a
/// non-positive mass or inertia.
pub fn fling_mass_ratio(mass: f64, inertia: [f64; 3], p_bt: [f64; 3]) -> f64 {
    let [_, iyy, izz] = inertia;
    if !(mass > 0.0 && iyy > 0.0 && izz > 0.0) {
        return 1.0;
    }
    let [x, y, z] = p_bt;
    let about_z = 1.0 / mass + (x * x + y * y) / izz;
    let about_y = 1.0 / mass + (x * x + z * z) / iyy;
    let r = mass * 0.5 * (about_z + about_y);
    if r.is_finite() { r } else { 1.0 }
}

/// What the stage is told each step (all onboard estimates).
#[derive(Clone, Copy, Debug)]
pub struct CalibrationInput {
    /// Free flight before the approach, clear of the wall (the free-flight wrench is learnt).
    pub hover: bool,
    /// In the Contact state (tip on the plate, force loop on, before the search).
    pub contact_state: bool,
    /// Sliding in Search Pattern with contact detected.
    pub sliding: bool,
    /// Time in the present mission state, s.
    pub t_state: f64,
    /// Estimated external force less the free-flight part learnt before contact, W, N.
    pub f_contact: Vec3,
    /// Contact confidence alpha_c of this step (Eq. 17).
    pub alpha_c: f64,
    /// Estimated TCP in H (y, z), m.
    pub p_lateral: [f64; 2],
    /// Estimated TCP depth in H (x, out of the wall), m.
    pub p_depth: f64,
    /// Estimated TCP velocity in H (y, z), m/s.
    pub v_lateral: [f64; 2],
    /// The search's reference speed, m/s.
    pub search_speed: f64,
    /// The tip is within reach of the plate's hard stops (a push there is not friction).
    pub near_stop: bool,
    /// Estimated TCP in H (y, z) where the last hole test started, if one has, m.
    pub hole_test_at: Option<[f64; 2]>,
    /// Time constant of the wrench estimate's force filter (1 / K_f), s: a first-order filter's
    /// input is its output plus this times its rate, which undoes its lag on a break-away peak.
    pub force_filter_s: f64,
    /// The IMU sample that arrived this period: time, specific force and angular rate in B.
    pub imu: Option<(f64, Vec3, Vec3)>,
    /// The motion-capture pose that arrived this period: capture time, p_WB and q_WB.
    pub pose: Option<(f64, Vec3, Quat)>,
}

/// What the thresholds are chosen from that is not measured (configured values and gains).
#[derive(Clone, Copy, Debug)]
pub struct Configured {
    /// Contact threshold (Table I: 0.4).
    pub contact_threshold: f64,
    /// Hole detector's envelope eps_par,0 (Table I: 1 cm), m.
    pub hole_envelope: f64,
    /// Hole detector's threshold alpha_h,thresh (Table I: 0.4).
    pub hole_threshold: f64,
    /// Hole detector's window (`hole.window_s`), s.
    pub hole_window: f64,
    /// Near-miss drop, N.
    pub near_miss_drop: f64,
    /// Hole test contact force (the paper's 2 N), N.
    pub hole_test_force: f64,
    /// Search contact force, N.
    pub search_force: f64,
    /// Leash, m.
    pub leash: f64,
    /// Largest lead of the coverage search's reference over the tip, m.
    pub max_lead: f64,
    /// Lateral position gain K_Pt (W y, z, the smaller), N/m.
    pub lateral_gain: f64,
    /// The fling across the bore per unit of kinetic friction, `h m / m_eff`, m (the mission's
    /// catch depth times [`fling_mass_ratio`]).
    pub fling_per_mu: f64,
    /// The play the bore gives a crossing tip, twice the mission's clearance, m.
    pub bore_play: f64,
}

/// The paper's lateral push of the hole test (Sec. VI-A: "lateral forces of approx. 0.5 N"), N.
pub const PAPER_HOLE_TEST_PUSH: f64 = 0.5;

/// Time constant of the normal force's recent level (the near-miss detector's, 0.2 s), s.
const LEVEL_S: f64 = 0.2;

/// Time constant of the smoothing of the force's rate in the lag compensation, s: the push on a stuck tip ramps over 0.1-0.5 s, and the smoothing keeps the raw force's noise (the accelerometer's, times the mass) out of the peak.
const RATE_FILTER_S: f64 = 0.05;

/// The calibration stage.
#[derive(Clone, Debug)]
pub struct Calibrator {
    params: CalibrationParams,
    configured: Configured,
    search_speed: f64,
    hover_time: f64,
    hover_force: [RunningStats; 3],
    hover_alpha: RunningStats,
    plate_force: RunningStats,
    plate_lat: [[f64; 2]; 2],
    plate_lat_s: f64,
    plate_spread: Option<f64>,
    level: LowPass,
    sliding_force: RunningStats,
    mu_k: RunningStats,
    anchor: Option<[f64; 2]>,
    rate: [LowPass; 2],
    prev_f: Option<[f64; 2]>,
    stuck_s: f64,
    stuck_peak: f64,
    stuck_normal: f64,
    breakaway: Recent<BREAKAWAYS>,
    /// `breakaway.median()`, kept from the last push (the median sorts the peaks).
    breakaway_median: Option<f64>,
    breakaways: u32,
    plate_fit: PlaneFit,
    sensors: SensorNoise,
    sensor_s: f64,
    out: Calibration,
    /// Whether anything `choose` reads may have changed since it last ran: `choose` is a
    /// function of the measurements and the search speed alone, so a period that measured
    /// nothing keeps its output as it is.
    dirty: bool,
}

impl Calibrator {
    /// A stage with nothing measured yet: every threshold at its configured value.
    pub fn new(params: CalibrationParams, configured: Configured) -> Self {
        let mut c = Self {
            params,
            configured,
            search_speed: 0.0,
            hover_time: 0.0,
            hover_force: [RunningStats::default(); 3],
            hover_alpha: RunningStats::default(),
            plate_force: RunningStats::default(),
            plate_lat: [[0.0; 2]; 2],
            plate_lat_s: 0.0,
            plate_spread: None,
            level: LowPass::default(),
            sliding_force: RunningStats::default(),
            mu_k: RunningStats::default(),
            anchor: None,
            rate: [LowPass::default(); 2],
            prev_f: None,
            stuck_s: 0.0,
            stuck_peak: 0.0,
            stuck_normal: 0.0,
            breakaway: Recent::default(),
            breakaway_median: None,
            breakaways: 0,
            plate_fit: PlaneFit::default(),
            sensors: SensorNoise::new(params.sensor_cluster_s),
            sensor_s: 0.0,
            out: Calibration::default(),
            dirty: true,
        };
        c.choose();
        // The first step reports its output as new.
        c.dirty = true;
        c
    }

    /// Parameters.
    pub fn params(&self) -> &CalibrationParams {
        &self.params
    }

    /// What has been measured and chosen so far.
    pub fn output(&self) -> &Calibration {
        &self.out
    }

    /// One control period of `dt` s. Returns whether the output ([`Self::output`]) may differ
    /// from the one the last call returned `true` for (always `true` for the first call): a
    /// period that measures nothing leaves the output as it was, and the caller need not copy
    /// it again.
    pub fn step(&mut self, dt: f64, inp: &CalibrationInput) -> bool {
        if !(dt.is_finite() && dt > 0.0) {
            return core::mem::take(&mut self.dirty);
        }
        if self.search_speed.to_bits() != inp.search_speed.to_bits() {
            self.search_speed = inp.search_speed;
            self.dirty = true;
        }
        let p = self.params;
        let f = inp.f_contact;
        // Hover: the estimate less its free-flight part is the estimate's noise (and whatever
        // the free-flight filter, 1 s, does not follow).
        if inp.hover {
            self.hover_time += dt;
            if self.hover_time >= p.hover_settle_s {
                self.dirty = true;
                for k in 0..3 {
                    self.hover_force[k].push(f[k], dt, f64::INFINITY);
                }
                self.hover_alpha.push(inp.alpha_c, dt, f64::INFINITY);
                if let Some((t, a, g)) = inp.imu {
                    self.sensors.imu(t, &a, &g);
                }
                if let Some((t, pos, q)) = inp.pose {
                    self.sensors.pose(t, &pos, &q);
                }
                self.sensor_s += dt;
            }
        }
        // The settled Contact state: the tip still on the plate.
        if inp.contact_state && inp.t_state >= p.plate_settle_s {
            self.dirty = true;
            self.plate_force.push(f.x, dt, f64::INFINITY);
            let [y, z] = inp.p_lateral;
            if y.is_finite() && z.is_finite() {
                if self.plate_lat_s <= 0.0 {
                    self.plate_lat = [[y, y], [z, z]];
                } else {
                    self.plate_lat[0][0] = self.plate_lat[0][0].min(y);
                    self.plate_lat[0][1] = self.plate_lat[0][1].max(y);
                    self.plate_lat[1][0] = self.plate_lat[1][0].min(z);
                    self.plate_lat[1][1] = self.plate_lat[1][1].max(z);
                }
                self.plate_lat_s += dt;
                if self.plate_lat_s >= 0.25 {
                    self.plate_spread = Some(libm::hypot(
                        self.plate_lat[0][1] - self.plate_lat[0][0],
                        self.plate_lat[1][1] - self.plate_lat[1][0],
                    ));
                }
            }
        } else {
            self.plate_lat_s = 0.0;
        }
        if inp.sliding {
            self.dirty = true;
            self.breakaway_step(dt, inp);
        } else {
            self.rate = [LowPass::default(); 2];
            self.prev_f = None;
            self.anchor = None;
            self.stuck_s = 0.0;
            self.stuck_peak = 0.0;
        }
        if inp.sliding && inp.t_state >= p.sliding_settle_s {
            // The tip in the bore (the hole detector holds for its second before the search
            // stops) or sinking over it is not on the surface: a sample further from the
            // plane fitted so far than `plate_fit_gate_m` does not count.
            let [y, z] = inp.p_lateral;
            let near = self
                .plate_fit
                .predict(y, z, 0.001)
                .is_none_or(|x| (inp.p_depth - x).abs() <= p.plate_fit_gate_m);
            if near {
                self.plate_fit.push(inp.p_depth, y, z, dt);
            }
            self.slide(dt, inp);
        } else {
            self.level.reset();
        }
        if self.dirty {
            self.choose();
        }
        core::mem::take(&mut self.dirty)
    }

    /// The sliding statistics: the normal force about its level, and the kinetic friction.
    fn slide(&mut self, dt: f64, inp: &CalibrationInput) {
        let p = self.params;
        let f = inp.f_contact;
        let n = f.x;
        if !(n.is_finite() && f.y.is_finite() && f.z.is_finite()) {
            return;
        }
        // The normal force about its recent level, as the near-miss detector sees it; a sample
        // beyond 4 sigma (a near miss itself, a bounce) is clipped so that it does not widen
        // the threshold it is judged by.
        if self.level.started() {
            let dev = n - self.level.value();
            let s = self.sliding_force.sigma();
            let lim = if self.sliding_force.weight() > 1.0 && s > 0.0 {
                4.0 * s
            } else {
                f64::INFINITY
            };
            let d = dev.clamp(-lim, lim);
            // Root mean square about zero: push d and -d (a symmetric sample has mean 0).
            self.sliding_force.push(d, 0.5 * dt, p.sliding_window_s);
            self.sliding_force.push(-d, 0.5 * dt, p.sliding_window_s);
        }
        self.level.step(n, dt, LEVEL_S);
        // Kinetic friction: sliding near the search's speed, the lateral force against the
        // velocity over the normal force.
        let [vy, vz] = inp.v_lateral;
        let v = libm::hypot(vy, vz);
        let vs = inp.search_speed;
        if v.is_finite() && v > 0.4 * vs && v < 2.0 * vs && !inp.near_stop && n >= self.min_normal()
        {
            let along = -(f.y * vy + f.z * vz) / v;
            self.mu_k.push(along / n.max(0.1), dt, p.sliding_window_s);
        }
    }

    /// Break-away peaks: while the tip's estimate stays within the stuck radius of where it
    /// stopped, the largest lateral push (lag-compensated) over the normal force; when it
    /// leaves after `stuck_min_s`, that peak is a measurement of the static friction. From the
    /// first period of the search on: its start, from the rest of the Contact state, is one.
    fn breakaway_step(&mut self, dt: f64, inp: &CalibrationInput) {
        let p = self.params;
        let f = inp.f_contact;
        let [y, z] = inp.p_lateral;
        if !(f.x.is_finite()
            && f.y.is_finite()
            && f.z.is_finite()
            && y.is_finite()
            && z.is_finite())
        {
            return;
        }
        // The first-order filter of Eq. (9): its input is its output plus tau times its rate,
        // which undoes the lag on a peak (the rate smoothed over 50 ms).
        let fl = [f.y, f.z];
        let mut comp = fl;
        if let Some(prev) = self.prev_f {
            for k in 0..2 {
                let r = self.rate[k].step((fl[k] - prev[k]) / dt, dt, RATE_FILTER_S);
                comp[k] = fl[k] + inp.force_filter_s * r;
            }
        }
        self.prev_f = Some(fl);
        let push = libm::hypot(comp[0], comp[1]);
        let r = p
            .stuck_radius
            .max(p.stuck_spread_factor * self.plate_spread.unwrap_or(0.0));
        let anchor = *self.anchor.get_or_insert([y, z]);
        if libm::hypot(y - anchor[0], z - anchor[1]) <= r {
            self.stuck_s += dt;
            if push > self.stuck_peak {
                self.stuck_peak = push;
                self.stuck_normal = f.x.max(0.1);
            }
        } else {
            let by_hole_test = inp.hole_test_at.is_some_and(|h| {
                libm::hypot(anchor[0] - h[0], anchor[1] - h[1]) <= p.hole_test_exclusion_m
            });
            if self.stuck_s >= p.stuck_min_s
                && !inp.near_stop
                && !by_hole_test
                && self.stuck_peak > 0.0
                && self.stuck_normal >= self.min_normal()
            {
                self.breakaway.push(self.stuck_peak / self.stuck_normal);
                self.breakaway_median = self.breakaway.median();
                self.breakaways = self.breakaways.saturating_add(1);
            }
            self.anchor = Some([y, z]);
            self.stuck_s = 0.0;
            self.stuck_peak = 0.0;
        }
    }

    /// Smallest normal force at which a friction sample counts, N (`min_normal_ratio` of the
    /// search's contact force).
    fn min_normal(&self) -> f64 {
        self.params.min_normal_ratio * self.configured.search_force
    }

    /// The thresholds from what has been measured.
    fn choose(&mut self) {
        let p = self.params;
        let c = self.configured;
        let hover_ok = self.hover_alpha.weight() >= 1.0;
        let plate_ok = self.plate_force.weight() >= 0.25;
        let sliding_ok = self.sliding_force.weight() >= 1.0;
        let mu_k = (self.mu_k.weight() >= 1.0).then(|| self.mu_k.mean());
        let mu_s = self.breakaway_median.map(|m| m.max(mu_k.unwrap_or(0.0)));
        let mut out = Calibration {
            enabled: p.enabled,
            hover_s: self.hover_alpha.weight(),
            accel_noise: self.sensors.accel_sigma(),
            gyro_noise: self.sensors.gyro_sigma(),
            mocap_position_noise: self.sensors.position_sigma(),
            mocap_attitude_noise: self.sensors.attitude_sigma(),
            estimator_noise_set: false,
            hover_force_sigma_n: hover_ok.then(|| {
                [
                    self.hover_force[0].sigma(),
                    self.hover_force[1].sigma(),
                    self.hover_force[2].sigma(),
                ]
            }),
            hover_alpha_c_mean: hover_ok.then(|| self.hover_alpha.mean()),
            hover_alpha_c_sigma: hover_ok.then(|| self.hover_alpha.sigma()),
            plate_s: self.plate_force.weight(),
            plate_force_sigma_n: plate_ok.then(|| self.plate_force.sigma()),
            plate_lateral_spread_m: self.plate_spread,
            sliding_s: self.sliding_force.weight(),
            sliding_force_sigma_n: sliding_ok.then(|| self.sliding_force.sigma()),
            mu_kinetic: mu_k,
            mu_static: mu_s,
            breakaways: self.breakaways,
            contact_threshold: c.contact_threshold,
            hole_envelope_m: c.hole_envelope,
            hole_window_s: c.hole_window,
            near_miss_drop_n: c.near_miss_drop,
            mu_static_used: p.mu_static_unmeasured,
            hole_test_push_n: PAPER_HOLE_TEST_PUSH,
            leash_m: c.leash,
            search_lead_m: c.max_lead,
            plate_tilt_deg: None,
            fling_m: None,
            fling_to_play: None,
        };
        if let Some(mu) = mu_k {
            let b = mu.max(0.0) * c.fling_per_mu;
            if b.is_finite() {
                out.fling_m = Some(b);
                out.fling_to_play = (c.bore_play > 0.0).then(|| b / c.bore_play);
            }
        }
        let spread = self.plate_fit.spread();
        if spread[0] >= p.plate_fit_min_spread_m
            && spread[1] >= p.plate_fit_min_spread_m
            && let Some([b, c]) = self.plate_fit.slopes()
        {
            let t = [libm::atan(b).to_degrees(), libm::atan(c).to_degrees()];
            if libm::hypot(t[0], t[1]) <= p.plate_tilt_max_deg {
                out.plate_tilt_deg = Some(t);
            }
        }
        if p.enabled {
            out.estimator_noise_set = p.estimator_noise
                && self.sensor_s >= p.sensor_min_s
                && out.accel_noise.is_some()
                && out.mocap_position_noise.is_some();
            if let (Some(m), Some(s)) = (out.hover_alpha_c_mean, out.hover_alpha_c_sigma) {
                out.contact_threshold = (m + p.contact_sigmas * s)
                    .min(p.contact_threshold_max)
                    .max(c.contact_threshold);
            }
            if let Some(s) = out.plate_lateral_spread_m {
                let need = p.envelope_margin * s / (1.0 - c.hole_threshold).max(1e-3);
                out.hole_envelope_m = c.hole_envelope.max(need);
            }
            let v = self.search_speed;
            if v > 0.0 && v.is_finite() {
                let need =
                    p.hole_window_margin * (1.0 - c.hole_threshold) * out.hole_envelope_m / v;
                out.hole_window_s = c.hole_window.max(need.min(p.hole_window_max_s));
            }
            let sigma = out.sliding_force_sigma_n.or(out.plate_force_sigma_n);
            // A configured drop of 0 switches the near-miss recheck off; it stays off.
            if let Some(s) = sigma.filter(|_| c.near_miss_drop > 0.0) {
                out.near_miss_drop_n = (p.near_miss_sigmas * s).max(p.near_miss_drop_min);
            }
            let mu = mu_s.unwrap_or(p.mu_static_unmeasured).min(p.mu_static_max);
            out.mu_static_used = mu;
            out.hole_test_push_n =
                (p.stiction_margin * mu * c.hole_test_force).max(PAPER_HOLE_TEST_PUSH);
            let lateral = c.lateral_gain.max(1e-3);
            let need = p.stiction_margin * mu * c.search_force / lateral;
            out.leash_m = c.leash.max(need);
            out.search_lead_m = c.max_lead.max(need);
        }
        self.out = out;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn configured() -> Configured {
        Configured {
            contact_threshold: 0.4,
            hole_envelope: 0.01,
            hole_threshold: 0.4,
            hole_window: 0.5,
            near_miss_drop: 0.3,
            hole_test_force: 2.0,
            search_force: 2.5,
            leash: 0.005,
            max_lead: 0.004,
            lateral_gain: 150.0,
            fling_per_mu: 3e-4 * 10.63,
            bore_play: 0.002,
        }
    }

    fn input() -> CalibrationInput {
        CalibrationInput {
            hover: false,
            contact_state: false,
            sliding: false,
            t_state: 0.0,
            f_contact: Vec3::zeros(),
            alpha_c: 0.0,
            p_lateral: [0.0; 2],
            p_depth: 0.0,
            v_lateral: [0.0; 2],
            search_speed: 0.025,
            near_stop: false,
            hole_test_at: None,
            force_filter_s: 0.1,
            imu: None,
            pose: None,
        }
    }

    /// A deterministic noise in [-1, 1] (a fixed linear congruential sequence).
    fn noise(k: &mut u64) -> f64 {
        *k = k
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*k >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// Slide at 2.5 cm/s along y with kinetic friction mu_k N and normal `n` plus `amp` of
    /// noise, sticking every 2 s for 0.3 s while the push ramps to mu_s N (the estimate lagging
    /// it through the wrench filter's 0.1 s).
    fn slide(c: &mut Calibrator, mu_k: f64, mu_s: f64, n: f64, amp: f64, seconds: f64, dt: f64) {
        let mut k = 7u64;
        let mut inp = input();
        inp.sliding = true;
        let mut t = 0.0;
        let mut y = 0.0;
        let mut f_est = mu_k * n;
        while t < seconds {
            let phase = libm::fmod(t, 2.0);
            let (v, f_true) = if phase < 0.3 {
                // Stuck: the push grows linearly up to the stiction.
                (0.0, mu_k * n + (mu_s - mu_k) * n * phase / 0.3)
            } else {
                (0.025, mu_k * n)
            };
            f_est += (dt / 0.1) * (f_true - f_est);
            inp.t_state = t + 1.0;
            inp.v_lateral = [v, 0.0];
            y += v * dt;
            inp.p_lateral = [y, 0.0];
            // The wall pushes the vehicle against the sliding direction (-y) while sliding, and
            // the stuck tip's push is in +y, so the reaction is -y as well.
            inp.f_contact = Vec3::new(n + amp * noise(&mut k), -f_est, 0.0);
            c.step(dt, &inp);
            t += dt;
        }
    }

    #[test]
    fn the_friction_is_measured_on_a_sliding_tip_and_sets_the_hole_test_and_the_leash() {
        for dt in [0.004, 0.01] {
            for (mu_k, mu_s) in [(0.15, 0.18), (0.4, 0.48)] {
                let mut c = Calibrator::new(CalibrationParams::default(), configured());
                // Before any measurement: the stiction assumed for an unknown plate.
                assert_eq!(c.output().mu_static_used, 0.5);
                slide(&mut c, mu_k, mu_s, 2.5, 0.0, 20.0, dt);
                let o = c.output();
                let mk = o.mu_kinetic.expect("mu_k measured");
                let ms = o.mu_static.expect("mu_s measured");
                assert!((mk - mu_k).abs() < 0.01, "dt {dt}: mu_k {mk} vs {mu_k}");
                assert!((ms - mu_s).abs() < 0.03, "dt {dt}: mu_s {ms} vs {mu_s}");
                assert!(o.breakaways >= 9, "{}", o.breakaways);
                assert!((o.hole_test_push_n - (1.5 * ms * 2.0).max(0.5)).abs() < 1e-12);
                assert!((o.leash_m - (1.5 * ms * 2.5 / 150.0).max(0.005)).abs() < 1e-12);
                // The fling it gives: mu_k h m / m_eff, over the 2 mm play of a 1 mm clearance.
                let b = o.fling_m.expect("the fling, once mu_k is measured");
                assert!((b - mk * 3e-4 * 10.63).abs() < 1e-15, "{b}");
                assert!((o.fling_to_play.unwrap() - b / 0.002).abs() < 1e-12);
            }
        }
        let fresh = Calibrator::new(CalibrationParams::default(), configured());
        assert_eq!(fresh.output().fling_m, None);
    }

    /// The tip's lateral effective mass from first principles: a lateral force F at the tip,
    /// l from the centre of mass, accelerates the body at F / m and turns it at F l / I, so the
    /// tip accelerates at F (1/m + l^2/I).
    #[test]
    fn the_fling_mass_ratio_is_the_bodys_mass_over_the_tips_lateral_effective_mass() {
        let r = fling_mass_ratio(5.25, [0.18, 0.18, 0.32], [-0.65, 0.0, 0.0]);
        let about_z: f64 = 5.25 * (1.0 / 5.25 + 0.65 * 0.65 / 0.32);
        let about_y: f64 = 5.25 * (1.0 / 5.25 + 0.65 * 0.65 / 0.18);
        assert!((about_z - 7.93).abs() < 0.01 && (about_y - 13.32).abs() < 0.01);
        assert!((r - 0.5 * (about_z + about_y)).abs() < 1e-12 && (r - 10.63).abs() < 0.01);
        // A tip at the centre of mass has the body's mass: the ratio is 1.
        assert_eq!(fling_mass_ratio(5.25, [0.18, 0.18, 0.32], [0.0; 3]), 1.0);
        assert_eq!(
            fling_mass_ratio(0.0, [0.18, 0.18, 0.32], [-0.65, 0.0, 0.0]),
            1.0
        );
        assert_eq!(
            fling_mass_ratio(5.25, [0.18, f64::NAN, 0.32], [-0.65, 0.0, 0.0]),
            1.0
        );
    }

    #[test]
    fn the_noise_sets_the_near_miss_drop_and_the_contact_threshold() {
        let mut drops = [0.0; 2];
        for (i, amp) in [0.05, 0.3].into_iter().enumerate() {
            let mut c = Calibrator::new(CalibrationParams::default(), configured());
            let mut inp = input();
            inp.hover = true;
            let mut k = 3u64;
            for _ in 0..1500 {
                inp.alpha_c = 0.2 + 0.1 * amp * noise(&mut k);
                c.step(0.004, &inp);
            }
            slide(&mut c, 0.15, 0.18, 2.5, amp, 20.0, 0.004);
            let o = c.output();
            let s = o.sliding_force_sigma_n.unwrap();
            // Uniform noise of amplitude a has sigma a / sqrt(3); the level filter (0.2 s)
            // removes little of white noise.
            let want = amp / libm::sqrt(3.0);
            assert!((s - want).abs() < 0.25 * want, "{s} vs {want}");
            let k = CalibrationParams::default().near_miss_sigmas;
            assert!((o.near_miss_drop_n - (k * s).max(0.15)).abs() < 1e-12);
            drops[i] = o.near_miss_drop_n;
            assert!(o.contact_threshold >= 0.4 && o.contact_threshold <= 0.7);
        }
        assert!(drops[1] > 4.0 * drops[0], "{drops:?}");
    }

    #[test]
    fn switched_off_it_measures_and_keeps_the_configured_thresholds() {
        let p = CalibrationParams {
            enabled: false,
            ..CalibrationParams::default()
        };
        let mut c = Calibrator::new(p, configured());
        slide(&mut c, 0.4, 0.48, 2.5, 0.3, 20.0, 0.004);
        let o = c.output();
        assert!(o.mu_kinetic.is_some() && o.mu_static.is_some());
        assert_eq!(o.near_miss_drop_n, 0.3);
        assert_eq!(o.leash_m, 0.005);
        assert_eq!(o.hole_test_push_n, PAPER_HOLE_TEST_PUSH);
        assert_eq!(o.contact_threshold, 0.4);
    }

    /// A still tip on the plate whose estimate wanders over `extent` (m): the envelope
    /// follows the extent, and the window lengthens once the search's speed no longer spans
    /// 1.5 times the extent a blocked tip reads within, `(1 - 0.4) eps_par,0`, in it.
    #[test]
    fn a_noisy_estimate_widens_the_envelope_and_lengthens_the_hole_window() {
        let run = |extent: f64, speed: f64| {
            let mut c = Calibrator::new(CalibrationParams::default(), configured());
            let mut inp = input();
            inp.contact_state = true;
            inp.search_speed = speed;
            inp.f_contact = Vec3::new(2.0, 0.0, 0.0);
            let mut k = 7u64;
            for i in 0..500 {
                inp.t_state = 0.004 * i as f64;
                inp.p_lateral = [0.5 * extent * noise(&mut k), 0.0];
                c.step(0.004, &inp);
            }
            *c.output()
        };
        // A quiet estimate at the search's speed: the configured 1 cm and 0.5 s.
        let quiet = run(0.001, 0.025);
        assert_eq!(quiet.hole_envelope_m, 0.01);
        assert_eq!(quiet.hole_window_s, 0.5);
        // 11 mm of wander at 1.5 cm/s: the envelope 2 x 11 / 0.6 = 37 mm, the window
        // 1.5 x 0.6 x 37 mm / 1.5 cm/s = 2.2 s.
        let noisy = run(0.011, 0.015);
        let spread = noisy.plate_lateral_spread_m.unwrap();
        assert!((spread - 0.011).abs() < 0.001, "{spread}");
        assert!((noisy.hole_envelope_m - 2.0 * spread / 0.6).abs() < 1e-12);
        let want = 1.5 * 0.6 * noisy.hole_envelope_m / 0.015;
        assert!(
            (noisy.hole_window_s - want).abs() < 1e-12,
            "{}",
            noisy.hole_window_s
        );
        assert!((2.0..2.4).contains(&noisy.hole_window_s));
        // At most hole_window_max_s, however slow the search.
        assert_eq!(run(0.011, 0.002).hole_window_s, 3.0);
        // Switched off: the configured window.
        let p = CalibrationParams {
            enabled: false,
            ..CalibrationParams::default()
        };
        let mut c = Calibrator::new(p, configured());
        let mut inp = input();
        inp.contact_state = true;
        inp.search_speed = 0.015;
        let mut k = 7u64;
        for i in 0..500 {
            inp.t_state = 0.004 * i as f64;
            inp.p_lateral = [0.0055 * noise(&mut k), 0.0];
            c.step(0.004, &inp);
        }
        assert_eq!(c.output().hole_window_s, 0.5);
    }

    /// A tip sliding out on a spiral over a plate tilted 0.6 deg along y and -0.4 deg along z,
    /// with 0.2 mm of depth noise and, once a turn, 0.3 s in the bore 3 mm below the surface:
    /// the plate's tilt is reported once the samples spread 8 mm each way, within 0.05 deg,
    /// and the samples in the bore do not count.
    #[test]
    fn the_plates_tilt_is_measured_from_the_sliding_tips_depth() {
        let (ty, tz) = (0.6_f64, -0.4_f64);
        let (b, c_) = (ty.to_radians().tan(), tz.to_radians().tan());
        let mut c = Calibrator::new(CalibrationParams::default(), configured());
        let mut k = 7u64;
        let dt = 0.004;
        let mut first = None;
        for i in 0..25_000 {
            let t = i as f64 * dt;
            let r = 0.003 + 0.0003 * t;
            let phase = 0.025 / 0.0003 * libm::log(r / 0.003);
            let (y, z) = (r * libm::cos(phase), r * libm::sin(phase));
            let in_bore = libm::fmod(t, 10.0) < 0.3;
            let depth = 0.002 + b * y + c_ * z - if in_bore { 0.003 } else { 0.0 };
            let mut inp = input();
            inp.sliding = true;
            inp.t_state = 1.0 + t;
            inp.p_lateral = [y, z];
            inp.p_depth = depth + 0.0002 * 1.7 * noise(&mut k);
            c.step(dt, &inp);
            if c.output().plate_tilt_deg.is_some() && first.is_none() {
                first = Some(r);
            }
        }
        let r = first.expect("a tilt was reported");
        // The radius grows linearly in time, so the samples' spread along y (or z) is about
        // r / sqrt(6): 8 mm at a radius of about 2 cm.
        assert!(
            r > 0.016 && r < 0.026,
            "first reported at a radius of {r} m"
        );
        let [my, mz] = c.output().plate_tilt_deg.expect("the tilt");
        assert!(
            (my - ty).abs() < 0.05 && (mz - tz).abs() < 0.05,
            "{my} {mz}"
        );
    }

    #[test]
    fn non_finite_input_changes_nothing() {
        let mut c = Calibrator::new(CalibrationParams::default(), configured());
        slide(&mut c, 0.2, 0.25, 2.0, 0.05, 10.0, 0.004);
        let before = *c.output();
        let mut inp = input();
        inp.sliding = true;
        inp.t_state = 20.0;
        inp.f_contact = Vec3::new(f64::NAN, f64::INFINITY, 0.0);
        inp.v_lateral = [f64::NAN, 0.0];
        for dt in [0.004, f64::NAN, -1.0, 0.0] {
            c.step(dt, &inp);
        }
        let after = *c.output();
        assert_eq!(before.mu_kinetic, after.mu_kinetic);
        assert_eq!(before.mu_static, after.mu_static);
        assert_eq!(before.near_miss_drop_n, after.near_miss_drop_n);
    }
}
