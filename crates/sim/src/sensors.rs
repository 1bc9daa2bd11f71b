//! Sensors: IMU and motion capture with rate, noise, bias and latency (all configurable).
//! Samples are queued at their capture time and delivered `latency` later.

use aeroscrew_onboard::math::{Mat3, Vec3};
use aeroscrew_onboard::params::GRAVITY;
use aeroscrew_onboard::{ImuSample, MocapSample};
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

use crate::rigid_body::RigidBody;
use crate::vibration::RotorVibration;

/// IMU model. Defaults: a Phidgets 1044-class MEMS IMU (Sec. VI-A) at 250 Hz.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImuParams {
    /// Sample rate, Hz. Default 250.
    pub rate_hz: f64,
    /// Delay from sample to delivery, s. Default 1 ms.
    pub latency_s: f64,
    /// Accelerometer white noise per sample (1 sigma), m/s^2. Default 0.05.
    pub accel_noise: f64,
    /// Gyroscope white noise per sample (1 sigma), rad/s. Default 0.003.
    pub gyro_noise: f64,
    /// Spread of the constant accelerometer bias drawn per flight (1 sigma), m/s^2. Default 0.05.
    pub accel_bias_sigma: f64,
    /// Spread of the constant gyroscope bias drawn per flight (1 sigma), rad/s. Default 0.002.
    pub gyro_bias_sigma: f64,
    /// Delivery through a link that forwards at most one sample per interval, s; 0 (default):
    /// every sample. `0.01` is stock PX4 v1.17 over DDS: `uxrce_dds_client` reads
    /// `sensor_combined` through a 10 ms `orb_set_interval` (PX4's `SubscriptionInterval`: a
    /// sample passes once the interval has run since the last one passed, the mark then moving
    /// on by the interval, never more than one interval behind), so a 250 Hz IMU arrives at
    /// 100 Hz, 8 and 12 ms apart. With an interval the onboard software runs on each delivered
    /// sample, as `aeroscrew px4` runs on each `sensor_combined`, and `onboard.rate_hz` must be
    /// `1 / poll_interval_s`.
    pub poll_interval_s: f64,
    /// Internal sample rate of the IMU, Hz: the rotor vibration is sampled at it and the mean of
    /// the samples since the last delivered one is delivered at `rate_hz` (see
    /// [`crate::vibration`]), with the mean of the body's specific force and rate over the
    /// physics steps of the same interval ([`Imu::sample`]). Default 1000: the accelerometers of flight controllers sample at
    /// 1-8 kHz (PX4 reports it as `vehicle_imu_status.accel_raw_rate_hz`); 1 kHz is the low
    /// end, four internal samples to a 250 Hz delivered one. At least `rate_hz`.
    pub internal_rate_hz: f64,
    /// Rotor vibration at the IMU: RMS of the accelerometer's vibration (vector magnitude, at
    /// the internal rate, before averaging) in hover, m/s^2; it scales with each rotor's speed
    /// squared. 0 turns the vibration off (`configs/ideal-world.toml`). Default 2.0 m/s^2, a
    /// well-damped flight controller on a large multirotor: ArduPilot's vibration guide reads its `VIBE` (the standard deviation of
    /// the raw accelerometer, per axis) as normal below 15 m/s^2 and acceptable below 30 on a
    /// small quadrotor; PX4's Flight Review guide calls the vibration too high when the raw
    /// z-axis trace (about -9.8 m/s^2) touches the x and y traces in hover, i.e. peaks of about
    /// g/2 per axis; a flight controller on silicone dampers reads about +-3 m/s^2 at 1 kHz on a
    /// small quadrotor (published logs). 2.0 m/s^2 RMS is 1.15 m/s^2 per axis, peaks near
    /// +-3 m/s^2: a quiet, well-balanced vehicle, not a bad one.
    pub vibration_accel: f64,
    /// RMS of the blade-pass part (2/rev, along each rotor axis: two-bladed propellers passing
    /// their arms) against the imbalance part (1/rev, in each rotor's disc plane). Default 1.0:
    /// published flight-log spectra of multirotors show both lines with comparable peaks, the
    /// blade pass dominating the vertical axis (PX4's Flight Review guide: "the blade passing
    /// frequency of the propellers at around 100 Hz" on a DJI F450).
    pub vibration_blade_pass: f64,
}

impl Default for ImuParams {
    fn default() -> Self {
        Self {
            rate_hz: 250.0,
            latency_s: 0.001,
            accel_noise: 0.05,
            gyro_noise: 0.003,
            accel_bias_sigma: 0.05,
            gyro_bias_sigma: 0.002,
            poll_interval_s: 0.0,
            internal_rate_hz: 1000.0,
            vibration_accel: 2.0,
            vibration_blade_pass: 1.0,
        }
    }
}

/// Motion-capture model. Defaults: a Vive-class tracker (Sec. VI-A) at 100 Hz.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MocapParams {
    /// Pose rate, Hz. Default 100.
    pub rate_hz: f64,
    /// Delay from capture to delivery, s. Default 10 ms.
    pub latency_s: f64,
    /// Position noise (1 sigma), m. Default 0.5 mm.
    pub position_noise: f64,
    /// Attitude noise (1 sigma), rad. Default 2e-3 (0.11 deg).
    pub attitude_noise: f64,
}

impl Default for MocapParams {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            latency_s: 0.01,
            position_noise: 5e-4,
            attitude_noise: 2e-3,
        }
    }
}

/// Samples in flight from a sensor to the onboard computer: each is delivered at its time.
#[derive(Clone, Debug)]
struct DelayLine<T> {
    queue: VecDeque<(f64, T)>,
}

impl<T: Copy> DelayLine<T> {
    fn new() -> Self {
        Self {
            queue: VecDeque::with_capacity(64),
        }
    }

    fn push(&mut self, deliver_at: f64, sample: T) {
        self.queue.push_back((deliver_at, sample));
    }

    /// The newest sample due by `t` (older ones due too are dropped, as a driver overwriting its
    /// buffer would).
    fn deliver(&mut self, t: f64) -> Option<T> {
        let mut out = None;
        while let Some(&(td, s)) = self.queue.front() {
            if td > t + 1e-12 {
                break;
            }
            out = Some(s);
            self.queue.pop_front();
        }
        out
    }
}

fn gauss3(rng: &mut impl Rng, sigma: f64) -> Vec3 {
    let (a, b, c): (f64, f64, f64) = (
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
    );
    Vec3::new(a, b, c) * sigma
}

/// The IMU.
#[derive(Clone, Debug)]
pub struct Imu {
    /// Parameters.
    pub params: ImuParams,
    /// True accelerometer bias, m/s^2 (B).
    pub accel_bias: Vec3,
    /// True gyroscope bias, rad/s (B).
    pub gyro_bias: Vec3,
    /// Extra noise factor (faults). 1 = nominal.
    pub noise_scale: f64,
    /// Rotation from the IMU's axes to B, if the IMU is misaligned (model error); the onboard
    /// software takes its readings as B's. The IMU sits at the centre of mass: a few mm of lever
    /// add below 0.01 m/s^2 at the body rates of this mission, a fifth of the noise.
    pub r_bi: Option<Mat3>,
    /// The rotors' vibration (none when `params.vibration_accel` is 0), advanced by the world
    /// each physics step.
    pub vibration: Option<RotorVibration>,
    /// Sums of the specific force (B) and the angular velocity (B) over the physics steps since
    /// the last sample, and their count: each sample is the interval's mean.
    sum_f_b: Vec3,
    sum_omega: Vec3,
    summed: u32,
    next_t: f64,
    // The link's mark of its last forwarded sample (PX4's `SubscriptionInterval::_last_update`).
    poll_mark: Option<f64>,
    queue: DelayLine<ImuSample>,
}

impl Imu {
    /// An IMU with biases drawn from `rng`.
    pub fn new(params: ImuParams, rng: &mut impl Rng) -> Self {
        let accel_bias = gauss3(rng, params.accel_bias_sigma);
        let gyro_bias = gauss3(rng, params.gyro_bias_sigma);
        Self {
            params,
            accel_bias,
            gyro_bias,
            noise_scale: 1.0,
            r_bi: None,
            vibration: None,
            sum_f_b: Vec3::zeros(),
            sum_omega: Vec3::zeros(),
            summed: 0,
            next_t: 0.0,
            poll_mark: None,
            queue: DelayLine::new(),
        }
    }

    /// Take in the body at time `t` (called every physics step) and sample if a sample is due.
    ///
    /// A sample is the mean specific force and angular velocity over the physics steps since
    /// the last one, as an IMU's delta velocity and delta angle over its interval are (PX4's
    /// `sensor_combined` is the integrated `vehicle_imu`), not the state of one step: a contact
    /// whose force alternates from step to step would otherwise alias into a steady false
    /// acceleration, which the estimator integrates into a velocity error.
    pub fn sample(&mut self, t: f64, body: &RigidBody, rng: &mut impl Rng) {
        self.sum_f_b += body.rotation().transpose() * (body.a + Vec3::new(0.0, 0.0, GRAVITY));
        self.sum_omega += body.omega;
        self.summed += 1;
        if t + 1e-12 < self.next_t {
            return;
        }
        self.next_t += 1.0 / self.params.rate_hz;
        let n = f64::from(self.summed);
        let mut f_b = self.sum_f_b / n;
        let mut omega = self.sum_omega / n;
        self.sum_f_b = Vec3::zeros();
        self.sum_omega = Vec3::zeros();
        self.summed = 0;
        if let Some(v) = self.vibration.as_mut() {
            // Both parts are the interval's means: the body's over its physics steps (above),
            // the vibration's over its internal samples since the last delivered one.
            let (a, g) = v.take();
            f_b += a;
            omega += g;
        }
        if let Some(r_bi) = &self.r_bi {
            f_b = r_bi.transpose() * f_b;
            omega = r_bi.transpose() * omega;
        }
        let accel_b =
            f_b + self.accel_bias + gauss3(rng, self.params.accel_noise * self.noise_scale);
        let gyro_b =
            omega + self.gyro_bias + gauss3(rng, self.params.gyro_noise * self.noise_scale);
        if self.forwarded(t) {
            self.queue
                .push(t + self.params.latency_s, ImuSample { t, accel_b, gyro_b });
        }
    }

    /// Whether the link would forward a sample taken at `t` (always without a poll interval).
    fn passes(&self, t: f64) -> bool {
        let iv = self.params.poll_interval_s;
        // 1 us of slack: PX4 compares integer microseconds.
        iv <= 0.0 || self.poll_mark.is_none_or(|mark| t - mark >= iv - 1e-6)
    }

    /// Whether the link forwards the sample taken at `t`; moves its mark if so.
    fn forwarded(&mut self, t: f64) -> bool {
        if !self.passes(t) {
            return false;
        }
        let iv = self.params.poll_interval_s;
        if iv > 0.0 {
            self.poll_mark = Some(self.poll_mark.map_or(t, |m| (m + iv).clamp(t - iv, t)));
        }
        true
    }

    /// Whether [`Imu::sample`] then [`Imu::deliver`] at `t` would hand over a sample.
    pub fn will_deliver(&self, t: f64) -> bool {
        let in_flight = self
            .queue
            .queue
            .front()
            .is_some_and(|&(td, _)| td <= t + 1e-12);
        let fresh = self.params.latency_s <= 1e-12 && t + 1e-12 >= self.next_t && self.passes(t);
        in_flight || fresh
    }

    /// The newest sample delivered by time `t`, if any (older ones are dropped).
    pub fn deliver(&mut self, t: f64) -> Option<ImuSample> {
        self.queue.deliver(t)
    }
}

/// The motion capture.
#[derive(Clone, Debug)]
pub struct Mocap {
    /// Parameters.
    pub params: MocapParams,
    /// The marker frame's origin (B's) from the body's centre of mass, in B, m (zero unless the
    /// centre of mass is off the origin, a model error).
    pub p_cb: Vec3,
    next_t: f64,
    queue: DelayLine<MocapSample>,
}

impl Mocap {
    /// A motion capture.
    pub fn new(params: MocapParams) -> Self {
        Self {
            params,
            p_cb: Vec3::zeros(),
            next_t: 0.0,
            queue: DelayLine::new(),
        }
    }

    /// Capture the body at `t` if a pose is due; `lost` drops it (dropout, packet loss).
    pub fn sample(&mut self, t: f64, body: &RigidBody, lost: bool, rng: &mut impl Rng) {
        if t + 1e-12 < self.next_t {
            return;
        }
        self.next_t += 1.0 / self.params.rate_hz;
        let mut p_wb = body.p;
        if self.p_cb != Vec3::zeros() {
            p_wb += body.rotation() * self.p_cb;
        }
        let p_wb = p_wb + gauss3(rng, self.params.position_noise);
        let q_wb = body.q * crate::rigid_body::exp_half(&gauss3(rng, self.params.attitude_noise));
        if !lost {
            let sample = MocapSample {
                t_capture: t,
                p_wb,
                q_wb,
            };
            self.queue.push(t + self.params.latency_s, sample);
        }
    }

    /// The newest pose delivered by time `t`, if any.
    pub fn deliver(&mut self, t: f64) -> Option<MocapSample> {
        self.queue.deliver(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A sample is the mean over its interval, not the last physics step: a body whose
    /// acceleration alternates +-2 m/s^2 from one 1 ms step to the next (a contact chattering at
    /// the step rate) reads about 0 at 250 Hz, where a point sample every fourth step would read
    /// +2 m/s^2 every time, a false steady acceleration.
    #[test]
    fn a_sample_is_the_mean_over_its_interval() {
        let params = ImuParams {
            accel_noise: 0.0,
            gyro_noise: 0.0,
            accel_bias_sigma: 0.0,
            gyro_bias_sigma: 0.0,
            latency_s: 0.0,
            ..ImuParams::default()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut imu = Imu::new(params, &mut rng);
        let mut body = RigidBody::at_rest(Vec3::zeros());
        let mut samples = Vec::new();
        for k in 0..400u32 {
            let t = f64::from(k) * 1e-3;
            let s = if k % 2 == 0 { 2.0 } else { -2.0 };
            body.a = Vec3::new(0.0, s, 0.5);
            body.omega = Vec3::new(0.0, 0.0, 0.1 * s);
            imu.sample(t, &body, &mut rng);
            if let Some(x) = imu.deliver(t) {
                samples.push(x);
            }
        }
        assert_eq!(samples.len(), 100);
        // The first sample holds one step; every later one four (two of each sign).
        for x in &samples[1..] {
            assert!(x.accel_b.y.abs() < 1e-12, "{:?}", x.accel_b);
            assert!((x.accel_b.z - (0.5 + GRAVITY)).abs() < 1e-12);
            assert!(x.gyro_b.z.abs() < 1e-12, "{:?}", x.gyro_b);
        }
    }
}
