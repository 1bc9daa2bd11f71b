//! Rotor vibration on the IMU: what each rotor's imbalance and blade passage shake into the
//! accelerometer and the gyroscope, sampled at the IMU's internal rate and averaged down to the
//! delivered rate as a flight controller's IMU integration does, so that the rotor lines alias
//! where they do on a real vehicle.
//!
//! Each rotor `i` turns at its simulated speed `omega_i`; its angle `phi_i` is integrated from it.
//! Two excitations per rotor, each growing with `omega_i^2` (a force of a rotating mass, and a
//! pressure pulse of the blade passing the arm beneath it):
//! - once per revolution (1/rev, `omega_i`): the imbalance of the propeller and the motor bell, a
//!   force turning with the rotor in its disc plane;
//! - at the blade-pass frequency (2/rev, `2 omega_i` for the two-bladed 15-inch propellers): a
//!   thrust pulsation along the rotor axis as each blade sweeps over its arm.
//!
//! What the IMU sees of these forces is set by the level a user reads off a hover log, not by the
//! forces themselves (which depend on the propellers' balance, the frame and the isolation mount
//! of the flight controller, none of which anyone knows to better than a factor of two):
//! [`ImuParams::vibration_accel`] is the RMS of the accelerometer's vibration (vector magnitude, at
//! the internal rate, before averaging) over a hover long enough for the six lines to beat, and
//! [`ImuParams::vibration_blade_pass`] the RMS of the 2/rev part against the 1/rev part. The
//! gyroscope's share follows from the same forces by rigid-body physics (the torque of each force
//! about the centre of mass through the true inertia, integrated to a rate): at the same mount
//! transmissibility, no parameter of its own. The vibration is a sensor effect only: its
//! displacement (`a / omega^2`, a few micrometres) is not fed to the rigid body or the contact.
//!
//! Averaging without stepping physics faster: over the internal samples of one delivered sample
//! (4 ms by default) each rotor's speed is held at its mean over them, so the phase advances
//! linearly from one internal sample to the next and the sum over the samples is a geometric
//! series of unit phasors, summed by rotating one phasor per rotor when the sample is delivered
//! (a few multiplications per internal sample; the rotation itself follows the mean speed's small
//! change from one delivered sample to the next and is set exactly every 64 internal samples).
//! The phase at the end of each delivered sample's samples is the integral of the speeds the
//! physics steps had (each step's mean, over the internal samples within it), so the lines keep
//! their phase over a flight; within one delivered sample the phase is off that of the stepped
//! speeds by the speed's change over it times the sample spacing, about 1e-3 rad at the rotors'
//! largest rates of change in a mission, and the amplitudes (with `omega^2` and `omega`) by its
//! square. Each physics step only adds up the speeds. The delivered sample is the mean of every
//! internal sample since the last one delivered, as PX4's `sensors/vehicle_imu` integrator and
//! the IMU's own FIFO averaging deliver.
//!
//! Per flight (from its own random stream of the seed): each propeller's imbalance (0.5-1.5 of the
//! mean, at a random angle on the hub), each rotor's blade-pass amplitude (0.75-1.25 of the mean)
//! and phase, and each rotor's starting angle; the amplitudes are then scaled so that the hover RMS
//! is the configured level exactly.

use aeroscrew_onboard::control::allocation::ROTORS;
use aeroscrew_onboard::math::{Mat3, Vec3};
use nalgebra::Complex;
use rand::Rng;

use crate::sensors::ImuParams;
use crate::truth::VehicleTruth;

type C = Complex<f64>;

/// A complex 3-vector `re + i im`: the line's amplitude and phase per axis.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct CVec3 {
    re: Vec3,
    im: Vec3,
}

impl CVec3 {
    /// `Re(s * self)`.
    fn re_times(&self, s: C) -> Vec3 {
        self.re * s.re - self.im * s.im
    }

    /// `self * s`.
    fn scale(&self, s: C) -> Self {
        Self {
            re: self.re * s.re - self.im * s.im,
            im: self.re * s.im + self.im * s.re,
        }
    }

    /// `m * self`.
    fn map(&self, m: &Mat3) -> Self {
        Self {
            re: m * self.re,
            im: m * self.im,
        }
    }

    /// `a x self`.
    fn cross_from(&self, a: &Vec3) -> Self {
        Self {
            re: a.cross(&self.re),
            im: a.cross(&self.im),
        }
    }

    /// Sum of the squared moduli of the components.
    fn norm_squared(&self) -> f64 {
        self.re.norm_squared() + self.im.norm_squared()
    }
}

/// Internal samples after which each rotor's per-sample phasor is set exactly again (one
/// `sin_cos` per rotor every so many samples rather than at every delivered sample).
const RESYNC_SAMPLES: u32 = 64;
/// Largest change of the per-sample phase advance taken incrementally, rad (20 rad/s of mean
/// rotor speed from one delivered sample to the next at a 1 kHz internal rate); beyond it the
/// phasor is set exactly.
const MAX_INCREMENT: f64 = 0.02;

/// One complex number per rotor, as two arrays (the loops over the rotors vectorise).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Lanes {
    re: [f64; ROTORS],
    im: [f64; ROTORS],
}

impl Lanes {
    fn get(&self, i: usize) -> C {
        C::new(self.re[i], self.im[i])
    }
}

/// The rotor vibration of one flight, accumulated between delivered IMU samples.
#[derive(Clone, Debug)]
pub struct RotorVibration {
    /// Internal sample rate, Hz.
    internal_rate_hz: f64,
    /// Index of the next internal sample (at `next_k / internal_rate_hz`).
    next_k: u64,
    /// `1 / internal_rate_hz`, s, and `1 / omega_hover`, s/rad (omega_hover: the speed at which
    /// the levels are set, the model's hover speed).
    internal_period: f64,
    inv_omega_hover: f64,
    /// Each rotor's phasor `e^{i phi}` at the first internal sample not yet delivered.
    z: Lanes,
    /// Each rotor's phase advance from one internal sample to the next over the last delivered
    /// sample's samples, rad, and its phasor `r = e^{i delta}`, updated by the (small) change of
    /// `delta` from one delivered sample to the next and set exactly every [`RESYNC_SAMPLES`]
    /// internal samples or on a large change.
    delta: [f64; ROTORS],
    r: Lanes,
    /// Internal samples since `r` was last set exactly.
    since_sync: u32,
    /// 1/rev and 2/rev acceleration lines at hover per rotor, m/s^2 (B): `a = Re(z c1 + z^2 c2)`.
    c1: [CVec3; ROTORS],
    c2: [CVec3; ROTORS],
    /// The same lines' angular rates at hover per rotor, rad/s (B).
    g1: [CVec3; ROTORS],
    g2: [CVec3; ROTORS],
    /// Sum of each rotor's speed over the internal samples not yet delivered, rad/s (each
    /// sample at the mean speed of the physics step it falls in).
    speed_sum: [f64; ROTORS],
    /// Internal samples not yet delivered.
    count: u32,
}

impl RotorVibration {
    /// The vibration of the true vehicle `truth` with the levels of `params`, rotor spin
    /// directions `spin` (+1 counter-clockwise about the rotor axis), levels set at
    /// `omega_hover` (rad/s); per-flight imbalances and phases from `rng` (always the same number
    /// of draws). `None` when `params.vibration_accel` is 0 (no vibration, no cost).
    pub fn new(
        params: &ImuParams,
        truth: &VehicleTruth,
        spin: [f64; ROTORS],
        omega_hover: f64,
        rng: &mut impl Rng,
    ) -> Option<Self> {
        let mut draw = || -> [f64; 5] { std::array::from_fn(|_| rng.random::<f64>()) };
        let draws: [[f64; 5]; ROTORS] = std::array::from_fn(|_| draw());
        if params.vibration_accel == 0.0 {
            return None;
        }
        let tau = std::f64::consts::TAU;
        let imbalance: [f64; ROTORS] = std::array::from_fn(|i| 0.5 + draws[i][0]);
        let blade: [f64; ROTORS] = std::array::from_fn(|i| 0.75 + 0.5 * draws[i][2]);
        // Mean squares at hover: sum_i A1^2 u_i^2 (a rotating vector of modulus A1 u_i) and
        // sum_i (A2 v_i)^2 / 2 (an axial sinusoid); their sum is vibration_accel^2 and their
        // ratio vibration_blade_pass^2.
        let v2 = params.vibration_accel * params.vibration_accel;
        let b2 = params.vibration_blade_pass * params.vibration_blade_pass;
        let su: f64 = imbalance.iter().map(|u| u * u).sum();
        let sv: f64 = blade.iter().map(|v| v * v).sum();
        let a1 = (v2 / (1.0 + b2) / su).sqrt();
        let a2 = (2.0 * v2 * b2 / (1.0 + b2) / sv).sqrt();
        let inertia_inv = truth.inertia.try_inverse().unwrap_or_else(Mat3::zeros);
        let mut c1 = [CVec3::default(); ROTORS];
        let mut c2 = [CVec3::default(); ROTORS];
        let mut g1 = [CVec3::default(); ROTORS];
        let mut g2 = [CVec3::default(); ROTORS];
        let mut z = Lanes::default();
        for i in 0..ROTORS {
            let j = &truth.effectiveness;
            let n = Vec3::new(j[(0, i)], j[(1, i)], j[(2, i)])
                .try_normalize(1e-12)
                .unwrap_or_else(Vec3::z);
            let hub = truth.hubs[i];
            // In-plane axes: e1 radial (the hub direction off the rotor axis), e2 = n x e1.
            let radial = hub - n * hub.dot(&n);
            let e1 = radial
                .try_normalize(1e-9)
                .unwrap_or_else(|| n.cross(&Vec3::x()).normalize());
            let e2 = n.cross(&e1);
            // Imbalance at angle theta on the hub, turning in the spin sense:
            // Re(e^{i phi} e^{i theta} (e1 - i s e2)) = cos(phi + theta) e1 + s sin(phi + theta) e2.
            let theta = C::from_polar(1.0, tau * draws[i][1]);
            let rot = CVec3 {
                re: e1 * a1 * imbalance[i],
                im: -e2 * (spin[i] * a1 * imbalance[i]),
            };
            c1[i] = rot.scale(theta);
            // Blade pass: Re(e^{2 i phi} e^{i psi} n) = cos(2 phi + psi) n.
            let psi = C::from_polar(1.0, tau * draws[i][3]);
            c2[i] = CVec3 {
                re: n * (a2 * blade[i]),
                im: Vec3::zeros(),
            }
            .scale(psi);
            // The angular rate of the same force (its acceleration times the mass, at the hub):
            // alpha = I^-1 (h x m a); a line e^{i h omega t} integrates to alpha / (i h omega).
            let to_rate = |c: &CVec3, harmonic: f64| -> CVec3 {
                c.cross_from(&hub)
                    .map(&(inertia_inv * truth.mass))
                    .scale(C::new(0.0, -1.0 / (harmonic * omega_hover)))
            };
            g1[i] = to_rate(&c1[i], 1.0);
            g2[i] = to_rate(&c2[i], 2.0);
            (z.im[i], z.re[i]) = (tau * draws[i][4]).sin_cos();
        }
        Some(Self {
            internal_rate_hz: params.internal_rate_hz,
            next_k: 0,
            internal_period: 1.0 / params.internal_rate_hz,
            inv_omega_hover: 1.0 / omega_hover,
            z,
            delta: [0.0; ROTORS],
            r: Lanes::default(),
            since_sync: RESYNC_SAMPLES,
            c1,
            c2,
            g1,
            g2,
            speed_sum: [0.0; ROTORS],
            count: 0,
        })
    }

    /// The internal samples in `[t, t + dt)` with the rotors at `speeds` (rad/s, the step's mean).
    pub fn advance(&mut self, t: f64, dt: f64, speeds: &[f64; ROTORS]) {
        let end = (t + dt) * self.internal_rate_hz - 1e-9;
        // Internal samples k at k / rate in [t, t + dt): from next_k up to ceil(end). `ceil` is a
        // libm call on the baseline x86-64 target (no SSE4.1); in the usual case, one internal
        // sample a step, `end` is in (next_k, next_k + 1] and its ceiling is next_k + 1 without
        // it (below 2^53 both are exact as f64).
        let next = self.next_k as f64;
        if self.next_k < 1 << 53 && end > next && end <= next + 1.0 {
            self.next_k += 1;
            for (s, w) in self.speed_sum.iter_mut().zip(speeds) {
                *s += w;
            }
            self.count += 1;
            return;
        }
        let last = end.ceil().max(0.0) as u64;
        if last <= self.next_k {
            return;
        }
        let n = (last - self.next_k) as u32;
        self.next_k = last;
        for (s, w) in self.speed_sum.iter_mut().zip(speeds) {
            *s += w * n as f64;
        }
        self.count += n;
    }

    /// The mean specific force and angular rate of the vibration over the internal samples since
    /// the last call (B: m/s^2, rad/s), and a fresh start; zero if there were none.
    // The loops run over the rotors' lanes of several parallel arrays at once (they vectorise);
    // an iterator over one of them would index the others anyway.
    #[allow(clippy::needless_range_loop)]
    pub fn take(&mut self) -> (Vec3, Vec3) {
        if self.count == 0 {
            return (Vec3::zeros(), Vec3::zeros());
        }
        let n = self.count;
        let inv = 1.0 / n as f64;
        // Each rotor at its mean speed over the samples: the per-sample advance and the level.
        let mut speed = [0.0; ROTORS];
        let mut delta = [0.0; ROTORS];
        let mut exact = self.since_sync >= RESYNC_SAMPLES;
        for i in 0..ROTORS {
            speed[i] = self.speed_sum[i] * inv;
            delta[i] = speed[i] * self.internal_period;
            exact |= (delta[i] - self.delta[i]).abs() > MAX_INCREMENT;
        }
        let r = &mut self.r;
        if exact {
            for i in 0..ROTORS {
                (r.im[i], r.re[i]) = delta[i].sin_cos();
            }
            self.since_sync = 0;
        } else {
            for i in 0..ROTORS {
                // r e^{i d}: cos d to fourth order, sin d to third (error below d^5 / 120,
                // 3e-11 at the largest |d| taken so; a rotor's mean speed changes by a few rad/s
                // from one delivered sample to the next, d ~ 4e-3 and the error ~1e-14).
                let d = delta[i] - self.delta[i];
                let d2 = d * d;
                let (er, ei) = (1.0 - d2 * (0.5 - d2 / 24.0), d * (1.0 - d2 / 6.0));
                (r.re[i], r.im[i]) = (r.re[i] * er - r.im[i] * ei, r.re[i] * ei + r.im[i] * er);
            }
        }
        self.since_sync += n;
        self.delta = delta;
        // The geometric series of the samples' phasors: sum z and z^2, z rotated by r each.
        let (mut s1, mut s2) = (Lanes::default(), Lanes::default());
        let z = &mut self.z;
        for _ in 0..n {
            for i in 0..ROTORS {
                let (zr, zi) = (z.re[i], z.im[i]);
                s1.re[i] += zr;
                s1.im[i] += zi;
                s2.re[i] += zr * zr - zi * zi;
                s2.im[i] += 2.0 * zr * zi;
                z.re[i] = zr * r.re[i] - zi * r.im[i];
                z.im[i] = zr * r.im[i] + zi * r.re[i];
            }
        }
        if exact {
            // Back onto the unit circle (one Newton step) whenever r is set exactly: the
            // rounding of the rotations drifts |z| by ~1e-16 each.
            for i in 0..ROTORS {
                let f = 1.5 - 0.5 * (z.re[i] * z.re[i] + z.im[i] * z.im[i]);
                z.re[i] *= f;
                z.im[i] *= f;
            }
        }
        // The acceleration lines grow with k^2, the rate lines with k, k = omega / omega_hover.
        let mut a = Vec3::zeros();
        let mut g = Vec3::zeros();
        for i in 0..ROTORS {
            let (s1, s2) = (s1.get(i), s2.get(i));
            let k = speed[i] * self.inv_omega_hover;
            a += (self.c1[i].re_times(s1) + self.c2[i].re_times(s2)) * (k * k);
            g += (self.g1[i].re_times(s1) + self.g2[i].re_times(s2)) * k;
        }
        self.speed_sum = [0.0; ROTORS];
        self.count = 0;
        (a * inv, g * inv)
    }

    /// The hover RMS the lines add up to (incoherently, as rotors at slightly different speeds
    /// beat): acceleration m/s^2 and angular rate rad/s.
    pub fn hover_rms(&self) -> (f64, f64) {
        let ms = |a: &[CVec3; ROTORS], b: &[CVec3; ROTORS]| -> f64 {
            a.iter()
                .chain(b.iter())
                .map(|c| 0.5 * c.norm_squared())
                .sum::<f64>()
        };
        (ms(&self.c1, &self.c2).sqrt(), ms(&self.g1, &self.g2).sqrt())
    }

    /// Complex amplitude per axis of the 1/rev (`harmonic` 1) or 2/rev (2) acceleration line of
    /// all rotors together when they turn in step at hover (as without model error), at the
    /// rotor angles of the first internal sample not yet delivered (the next one, right after a
    /// delivery or before the first step): `(re, im)` with the line `Re((re + i im) e^{i h omega
    /// t'})`, t' from that sample. For the spectrum test.
    pub fn coherent_line(&self, harmonic: u32) -> (Vec3, Vec3) {
        let mut s = CVec3::default();
        for i in 0..ROTORS {
            let (c, z) = if harmonic == 1 {
                (self.c1[i], self.z.get(i))
            } else {
                (self.c2[i], self.z.get(i) * self.z.get(i))
            };
            let t = c.scale(z);
            s.re += t.re;
            s.im += t.im;
        }
        (s.re, s.im)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::truth::{ModelError, VehicleTruth};
    use aeroscrew_onboard::params::VehicleModel;
    use rand::SeedableRng;

    fn vib(params: &ImuParams, seed: u64) -> (RotorVibration, f64) {
        let model = VehicleModel::default();
        let truth = VehicleTruth::new(&model, &ModelError::default());
        let spin = std::array::from_fn(|i| model.rotors.spin(i));
        let hover = 604.0;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (
            RotorVibration::new(params, &truth, spin, hover, &mut rng).unwrap(),
            hover,
        )
    }

    /// Delivered at the internal rate (one internal sample per delivered one), rotors at
    /// slightly different hover speeds so that their lines beat: the RMS of the delivered
    /// vibration over a long hover is the configured level, and the 2/rev share is as set.
    #[test]
    fn hover_rms_is_the_configured_level() {
        for (level, blade) in [(2.0, 1.0), (0.5, 0.3), (4.0, 2.0)] {
            let params = ImuParams {
                vibration_accel: level,
                vibration_blade_pass: blade,
                internal_rate_hz: 1000.0,
                ..ImuParams::default()
            };
            let (mut v, hover) = vib(&params, 3);
            let (rms_a, rms_g) = v.hover_rms();
            assert!((rms_a - level).abs() < 1e-12 * level, "{rms_a}");
            let speeds: [f64; ROTORS] =
                std::array::from_fn(|i| hover * (1.0 + 0.013 * i as f64 - 0.03));
            let (mut ms_a, mut ms_g) = (0.0, 0.0);
            let steps = 60_000;
            for k in 0..steps {
                v.advance(k as f64 * 1e-3, 1e-3, &speeds);
                let (a, g) = v.take();
                ms_a += a.norm_squared();
                ms_g += g.norm_squared();
            }
            // Speeds 3 % below to 3.5 % above hover: the levels scale with omega^2 (acceleration)
            // and omega (rate); the sample mean of beating lines over 60 s is within 2 %.
            let ka: f64 = speeds.iter().map(|w| (w / hover).powi(4)).sum::<f64>() / 6.0;
            let kg: f64 = speeds.iter().map(|w| (w / hover).powi(2)).sum::<f64>() / 6.0;
            let got_a = (ms_a / steps as f64 / ka).sqrt();
            let got_g = (ms_g / steps as f64 / kg).sqrt();
            assert!((got_a - level).abs() < 0.02 * level, "{got_a} vs {level}");
            assert!((got_g - rms_g).abs() < 0.02 * rms_g, "{got_g} vs {rms_g}");
            // The gyro's share, from rigid-body physics: well below the accelerometer's in its
            // units (a force at 100 Hz turns the 0.2 kg m^2 body by little).
            assert!(rms_g > 0.0 && rms_g < 0.05 * level, "{rms_g}");
        }
    }

    /// The closed-form average is the mean of the internal samples: a vibration averaged over
    /// 4 internal samples per delivered one equals the mean of the 4 single-sample deliveries
    /// of an identical vibration.
    #[test]
    fn the_average_is_the_mean_of_the_internal_samples() {
        let params = ImuParams {
            internal_rate_hz: 4000.0,
            vibration_accel: 2.0,
            ..ImuParams::default()
        };
        let (mut avg, hover) = vib(&params, 5);
        let mut single = avg.clone();
        let speeds: [f64; ROTORS] = std::array::from_fn(|i| hover * (0.9 + 0.04 * i as f64));
        for step in 0..200u32 {
            // The average over one 1 ms physics step (4 internal samples).
            avg.advance(step as f64 * 1e-3, 1e-3, &speeds);
            let (a, g) = avg.take();
            let (mut sa, mut sg) = (Vec3::zeros(), Vec3::zeros());
            for q in 0..4 {
                single.advance(step as f64 * 1e-3 + q as f64 * 2.5e-4, 2.5e-4, &speeds);
                let (a1, g1) = single.take();
                sa += a1;
                sg += g1;
            }
            assert!((a - sa / 4.0).norm() < 1e-12, "{a} {sa}");
            assert!((g - sg / 4.0).norm() < 1e-12, "{g} {sg}");
        }
    }
}
