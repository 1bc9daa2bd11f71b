//! The sensors' per-sample noise, measured in hover from differences of consecutive samples.
//!
//! The estimator (`crate::estimation::Ekf`) weighs the IMU against the motion capture by their
//! noise. The configured values are a datasheet's; on a vehicle the accelerometer also reads the
//! rotors' vibration (in the default simulated world an amplitude of 2 m/s^2 against a white
//! noise of 0.05 m/s^2), and a motion-capture system's noise depends on its cameras and
//! markers. Measured in hover, where the vehicle's own motion is slow:
//!
//! - IMU (accelerometer and gyroscope, per axis), as the white noise that has the same effect
//!   on the estimate: what the estimator integrates is the noise's content below its own
//!   bandwidth, not the vibration at the blade-pass frequency, which averages out within a few
//!   samples however large it is. So the samples are averaged over clusters of `cluster_s` (the
//!   Allan variance at that cluster time): for white noise of `sigma` per sample the difference
//!   of two consecutive cluster means of `n` samples has a variance of `2 sigma^2 / n`, so
//!   `sigma^2 = n mean(|m_k - m_(k-1)|^2) / (2 * 3)`; the vehicle's own motion changes the
//!   specific force by its jerk times the cluster time (below 0.01 m/s^2 in 20 ms of hover);
//! - motion capture (position, and attitude as a rotation vector): the second difference of
//!   three consecutive poses `p_2 - p_1 - r (p_1 - p_0)`, `r = (t_2 - t_1) / (t_1 - t_0)`,
//!   removes the motion up to its acceleration times the period squared (0.25 m/s^2 over 10 ms:
//!   0.025 mm) and has the noise variance `(1 + (1 + r)^2 + r^2) sigma^2` per axis.
//!
//! Only pairs and triples with a positive spacing of at most `MAX_GAP_S` count.

use crate::math::{Quat, Vec3};

/// Longest spacing of consecutive samples that count, s (a lost sample or two at 100 Hz).
const MAX_GAP_S: f64 = 0.05;

/// Running sums of the squared differences.
#[derive(Clone, Copy, Debug, Default)]
pub struct SensorNoise {
    cluster_s: f64,
    last_imu_t: Option<f64>,
    sum: (Vec3, Vec3),
    count: f64,
    cluster_t: f64,
    last_mean: Option<(Vec3, Vec3)>,
    imu_n: f64,
    accel_sq: f64,
    gyro_sq: f64,
    poses: [(f64, Vec3, Quat); 2],
    poses_len: usize,
    pose_n: f64,
    position_sq: f64,
    attitude_sq: f64,
}

impl SensorNoise {
    /// A measurement whose IMU clusters are `cluster_s` long (0: every sample its own).
    pub fn new(cluster_s: f64) -> Self {
        Self {
            cluster_s: if cluster_s.is_finite() {
                cluster_s.max(0.0)
            } else {
                0.0
            },
            ..Self::default()
        }
    }

    /// One IMU sample at `t`: specific force and angular rate in B. Non-finite samples and
    /// gaps are skipped (and break the chain of clusters).
    pub fn imu(&mut self, t: f64, accel: &Vec3, gyro: &Vec3) {
        let finite = t.is_finite()
            && accel.iter().all(|v| v.is_finite())
            && gyro.iter().all(|v| v.is_finite());
        let gap = self.last_imu_t.map(|t0| t - t0);
        if !finite || gap.is_some_and(|g| !(g > 0.0 && g <= MAX_GAP_S)) {
            self.last_imu_t = if finite { Some(t) } else { None };
            self.count = 0.0;
            self.sum = (Vec3::zeros(), Vec3::zeros());
            self.cluster_t = 0.0;
            self.last_mean = None;
            if !finite {
                return;
            }
            self.sum = (*accel, *gyro);
            self.count = 1.0;
            return;
        }
        if let Some(g) = gap {
            self.cluster_t += g;
        }
        self.last_imu_t = Some(t);
        self.sum.0 += accel;
        self.sum.1 += gyro;
        self.count += 1.0;
        if self.cluster_t + 1e-9 >= self.cluster_s {
            let n = self.count;
            let mean = (self.sum.0 / n, self.sum.1 / n);
            if let Some((a0, g0)) = self.last_mean {
                self.accel_sq += n * (mean.0 - a0).norm_squared();
                self.gyro_sq += n * (mean.1 - g0).norm_squared();
                self.imu_n += 1.0;
            }
            self.last_mean = Some(mean);
            self.sum = (Vec3::zeros(), Vec3::zeros());
            self.count = 0.0;
            self.cluster_t = 0.0;
        }
    }

    /// One motion-capture pose captured at `t`.
    pub fn pose(&mut self, t: f64, p: &Vec3, q: &Quat) {
        let finite = t.is_finite()
            && p.iter().all(|v| v.is_finite())
            && q.coords.iter().all(|v| v.is_finite());
        if !finite {
            self.poses_len = 0;
            return;
        }
        if self.poses_len == 2 {
            let (t0, p0, q0) = self.poses[0];
            let (t1, p1, q1) = self.poses[1];
            let (g1, g2) = (t1 - t0, t - t1);
            if g1 > 0.0 && g2 > 0.0 && g1 <= MAX_GAP_S && g2 <= MAX_GAP_S {
                let r = g2 / g1;
                let w = 1.0 + (1.0 + r) * (1.0 + r) + r * r;
                let dp = (p - p1) - (p1 - p0) * r;
                // Rotation vectors of the two steps, in the middle pose's frame.
                let d1 = (q0.inverse() * q1).scaled_axis();
                let d2 = (q1.inverse() * q).scaled_axis();
                let dq = d2 - d1 * r;
                if dp.iter().chain(dq.iter()).all(|v| v.is_finite()) {
                    self.position_sq += dp.norm_squared() / w;
                    self.attitude_sq += dq.norm_squared() / w;
                    self.pose_n += 1.0;
                }
            }
            self.poses[0] = self.poses[1];
            self.poses[1] = (t, *p, *q);
        } else {
            self.poses[self.poses_len] = (t, *p, *q);
            self.poses_len += 1;
        }
    }

    /// Differences of IMU cluster means counted.
    pub fn imu_samples(&self) -> f64 {
        self.imu_n
    }

    /// Second differences of poses counted.
    pub fn pose_samples(&self) -> f64 {
        self.pose_n
    }

    /// Accelerometer noise per sample and axis, m/s^2 (`None` before a difference).
    pub fn accel_sigma(&self) -> Option<f64> {
        (self.imu_n > 0.0).then(|| libm::sqrt(self.accel_sq / (6.0 * self.imu_n)))
    }

    /// Gyroscope noise per sample and axis, rad/s.
    pub fn gyro_sigma(&self) -> Option<f64> {
        (self.imu_n > 0.0).then(|| libm::sqrt(self.gyro_sq / (6.0 * self.imu_n)))
    }

    /// Motion-capture position noise per pose and axis, m.
    pub fn position_sigma(&self) -> Option<f64> {
        (self.pose_n > 0.0).then(|| libm::sqrt(self.position_sq / (3.0 * self.pose_n)))
    }

    /// Motion-capture attitude noise per pose and axis, rad.
    pub fn attitude_sigma(&self) -> Option<f64> {
        (self.pose_n > 0.0).then(|| libm::sqrt(self.attitude_sq / (3.0 * self.pose_n)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic Gaussian draws (Box-Muller on a linear congruential generator).
    fn gauss(k: &mut u64) -> f64 {
        let mut u = || {
            *k = k
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((*k >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (a, b) = (u(), u());
        libm::sqrt(-2.0 * libm::log(a)) * libm::cos(core::f64::consts::TAU * b)
    }

    #[test]
    fn the_noise_of_a_moving_vehicle_is_measured_within_five_percent() {
        let mut s = SensorNoise::new(0.0);
        let mut k = 7;
        let (sa, sg, sp, sq) = (0.3, 0.01, 4e-4, 3e-3);
        // 4 s of hover at 250 Hz (IMU) and 100 Hz with a jittered clock (poses), the vehicle
        // drifting at 2 cm/s, turning at 0.1 rad/s and accelerating at 0.2 m/s^2.
        for i in 0..1000 {
            let t = i as f64 * 0.004;
            let a = Vec3::new(0.2 * t, 0.0, 9.81)
                + Vec3::new(gauss(&mut k), gauss(&mut k), gauss(&mut k)) * sa;
            let g = Vec3::new(0.0, 0.0, 0.1)
                + Vec3::new(gauss(&mut k), gauss(&mut k), gauss(&mut k)) * sg;
            s.imu(t, &a, &g);
        }
        let mut t = 0.0;
        for i in 0..400 {
            t += 0.01 + if i % 3 == 0 { 0.002 } else { -0.001 };
            let p = Vec3::new(0.02 * t + 0.1 * t * t, 0.0, 1.0)
                + Vec3::new(gauss(&mut k), gauss(&mut k), gauss(&mut k)) * sp;
            let noise = Vec3::new(gauss(&mut k), gauss(&mut k), gauss(&mut k)) * sq;
            let q = Quat::from_scaled_axis(Vec3::new(0.0, 0.0, 0.1 * t))
                * Quat::from_scaled_axis(noise);
            s.pose(t, &p, &q);
        }
        let near = |m: Option<f64>, truth: f64| {
            let m = m.expect("measured");
            assert!((m / truth - 1.0).abs() < 0.05, "{m} against {truth}");
        };
        near(s.accel_sigma(), sa);
        near(s.gyro_sigma(), sg);
        near(s.position_sigma(), sp);
        near(s.attitude_sigma(), sq);
    }

    #[test]
    fn clusters_leave_out_the_vibration_and_keep_the_white_noise() {
        // 0.05 m/s^2 of white noise and a 2 m/s^2 vibration at 160 Hz, sampled at 250 Hz.
        let run = |cluster: f64, vibration: f64| {
            let mut s = SensorNoise::new(cluster);
            let mut k = 3;
            for i in 0..2500 {
                let t = i as f64 * 0.004;
                let v = vibration * libm::sin(core::f64::consts::TAU * 160.0 * t);
                let a = Vec3::new(v, 0.0, 9.81)
                    + Vec3::new(gauss(&mut k), gauss(&mut k), gauss(&mut k)) * 0.05;
                s.imu(t, &a, &Vec3::zeros());
            }
            s.accel_sigma().expect("measured")
        };
        // Each sample its own: the vibration counts in full (2 / sqrt(2 * 3) of it and more).
        assert!(run(0.0, 2.0) > 0.5);
        // Clusters of 20 ms: the white noise as it is, the vibration mostly averaged out.
        let white = run(0.02, 0.0);
        assert!((white / 0.05 - 1.0).abs() < 0.1, "{white}");
        let (raw, clustered) = (run(0.0, 2.0), run(0.02, 2.0));
        assert!(clustered < 0.4 * raw, "{clustered} against {raw}");
    }

    #[test]
    fn gaps_and_non_finite_samples_do_not_count() {
        let mut s = SensorNoise::new(0.0);
        s.imu(0.0, &Vec3::new(0.0, 0.0, 9.8), &Vec3::zeros());
        s.imu(1.0, &Vec3::new(5.0, 0.0, 9.8), &Vec3::zeros());
        assert_eq!(s.accel_sigma(), None);
        s.imu(1.004, &Vec3::new(f64::NAN, 0.0, 9.8), &Vec3::zeros());
        s.imu(1.008, &Vec3::new(5.0, 0.0, 9.8), &Vec3::zeros());
        assert_eq!(s.imu_samples(), 0.0);
        s.pose(0.0, &Vec3::zeros(), &Quat::identity());
        s.pose(0.01, &Vec3::zeros(), &Quat::identity());
        s.pose(0.5, &Vec3::new(1.0, 0.0, 0.0), &Quat::identity());
        assert_eq!(s.pose_samples(), 0.0);
    }
}
