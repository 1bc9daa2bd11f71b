//! Rotor vibration on the IMU (issue 19): in a hover, the delivered accelerometer spectrum carries
//! the rotor lines where sampling theory puts them. The rotation line (1/rev) and the blade-pass
//! line (2/rev) at `f_h = h omega_hover / 2 pi` are sampled at the IMU's internal rate, averaged
//! over the `N = internal / delivered` samples of each delivered one (gain
//! `|sin(N pi f / f_int) / (N sin(pi f / f_int))|`) and delivered at `f_s`, where they appear at
//! their alias `|f - f_s round(f / f_s)|`.

use aeroscrew_onboard::ServoCommand;
use aeroscrew_onboard::params::GRAVITY;
use aeroscrew_sim::SimConfig;
use aeroscrew_sim::truth::Uncertainty;
use aeroscrew_sim::world::World;
use nalgebra::{DMatrix, DVector};
use std::f64::consts::{PI, TAU};

/// A world hovering on exactly balanced rotors: no model error (every rotor at the one hover
/// speed, so each line is a single frequency), no white noise or bias (the lines alone), the IMU
/// at `rate` Hz delivered from `internal` Hz.
fn hover(rate: f64, internal: f64) -> World {
    let mut cfg = SimConfig {
        uncertainty: Uncertainty::none(),
        ..SimConfig::default()
    };
    // The default level, set here so that the test does not move with the default.
    cfg.imu.vibration_accel = 2.0;
    cfg.imu.rate_hz = rate;
    cfg.imu.internal_rate_hz = internal;
    cfg.imu.accel_noise = 0.0;
    cfg.imu.gyro_noise = 0.0;
    cfg.imu.accel_bias_sigma = 0.0;
    cfg.imu.gyro_bias_sigma = 0.0;
    cfg.validate().expect("valid");
    World::new(&cfg, 11, [0.0, 0.0], [0.0, 0.0])
}

/// `seconds` of hover: the delivered accelerometer samples (time, specific force).
fn delivered(world: &mut World, seconds: f64) -> Vec<(f64, [f64; 3])> {
    let cmd = world.rotors.speeds;
    let servo = ServoCommand::default();
    let mut out = Vec::new();
    while world.t() < seconds {
        if let Some(s) = world.sense().and_then(|i| i.imu) {
            out.push((s.t, [s.accel_b.x, s.accel_b.y, s.accel_b.z]));
        }
        world.physics(&cmd, &servo);
    }
    out
}

fn alias(f: f64, fs: f64) -> f64 {
    (f - fs * (f / fs).round()).abs()
}

/// Least-squares amplitude (norm over the three axes) of the lines at `freqs` in `x`, with a
/// constant and a linear trend (the hover's slow drift) fitted alongside.
fn line_amplitudes(x: &[(f64, [f64; 3])], freqs: &[f64]) -> Vec<f64> {
    let cols = 2 + 2 * freqs.len();
    let a = DMatrix::from_fn(x.len(), cols, |r, c| {
        let t = x[r].0;
        match c {
            0 => 1.0,
            1 => t,
            _ => {
                let w = TAU * freqs[(c - 2) / 2] * t;
                if c % 2 == 0 { w.cos() } else { w.sin() }
            }
        }
    });
    let ata = a.transpose() * &a;
    let mut amp2 = vec![0.0; freqs.len()];
    for axis in 0..3 {
        let y = DVector::from_iterator(x.len(), x.iter().map(|s| s.1[axis]));
        let coef = ata
            .clone()
            .lu()
            .solve(&(a.transpose() * y))
            .expect("well posed");
        for (k, a2) in amp2.iter_mut().enumerate() {
            *a2 += coef[2 + 2 * k].powi(2) + coef[3 + 2 * k].powi(2);
        }
    }
    amp2.into_iter().map(f64::sqrt).collect()
}

/// Magnitude (norm over the axes) of the Blackman-Harris-windowed DFT of the mean-free samples at
/// `f` Hz, on the samples' own times.
fn spectrum_at(x: &[(f64, [f64; 3])], f: f64) -> f64 {
    let n = x.len() as f64;
    let mean: Vec<f64> = (0..3)
        .map(|k| x.iter().map(|s| s.1[k]).sum::<f64>() / n)
        .collect();
    let mut m2 = 0.0;
    for (k, mean) in mean.iter().enumerate() {
        let (mut re, mut im) = (0.0, 0.0);
        for (j, s) in x.iter().enumerate() {
            let p = TAU * j as f64 / (n - 1.0);
            let w =
                0.35875 - 0.48829 * p.cos() + 0.14128 * (2.0 * p).cos() - 0.01168 * (3.0 * p).cos();
            let v = (s.1[k] - mean) * w;
            let ph = TAU * f * s.0;
            re += v * ph.cos();
            im -= v * ph.sin();
        }
        m2 += re * re + im * im;
    }
    m2.sqrt()
}

/// Default delivery (250 Hz from 1 kHz), no averaging (250 Hz from 250 Hz: the 2/rev line aliases
/// at full amplitude) and 200 Hz from 2 kHz (the 2/rev line folds down to 7.7 Hz): each line is at
/// its alias, with the amplitude of the averaging's gain on the rotor line, and the spectrum has
/// nothing else.
#[test]
fn delivered_spectrum_carries_the_aliased_rotor_lines() {
    let v = SimConfig::default().vehicle;
    let g = v.rotors;
    // The hover speed from first principles: six tilted rotors carry the weight.
    let omega =
        (v.mass * GRAVITY / (6.0 * g.tilt_deg.to_radians().cos() * g.thrust_coefficient)).sqrt();
    let f_rot = omega / TAU;
    assert!((f_rot - 96.2).abs() < 0.1, "{f_rot}"); // 5770 rpm
    for (fs, f_int) in [(250.0, 1000.0), (250.0, 250.0), (200.0, 2000.0)] {
        let mut world = hover(fs, f_int);
        let vib = world.imu().vibration.clone().expect("vibration on");
        let lines = [vib.coherent_line(1), vib.coherent_line(2)];
        let x = delivered(&mut world, 8.0);
        assert!(x.len() as f64 >= 8.0 * fs - 2.0, "{} samples", x.len());
        let n = f_int / fs;
        let expected: Vec<(f64, f64)> = [1.0, 2.0]
            .iter()
            .zip(&lines)
            .map(|(h, (re, im))| {
                let f = h * f_rot;
                let d = ((n * PI * f / f_int).sin() / (n * (PI * f / f_int).sin())).abs();
                (
                    alias(f, fs),
                    d * (re.norm_squared() + im.norm_squared()).sqrt(),
                )
            })
            .collect();
        let freqs: Vec<f64> = expected.iter().map(|e| e.0).collect();
        let amps = line_amplitudes(&x, &freqs);
        for ((f, want), got) in expected.iter().zip(&amps) {
            assert!(
                (got - want).abs() < 0.01 * want,
                "{fs} Hz from {f_int} Hz: line at {f:.2} Hz of {got:.4} m/s^2, theory {want:.4}"
            );
        }
        // The spectrum: each line is the highest point within 3 Hz of it, at its alias to a
        // tenth of a hertz; away from the lines (more than 1 Hz) it is flat below 5 % of the
        // weaker line.
        let grid: Vec<f64> = (10..(fs / 2.0 / 0.05) as usize)
            .map(|k| k as f64 * 0.05)
            .collect();
        let spec: Vec<f64> = grid.iter().map(|&f| spectrum_at(&x, f)).collect();
        let weaker = freqs
            .iter()
            .map(|&f| spectrum_at(&x, f))
            .fold(f64::INFINITY, f64::min);
        for &f in &freqs {
            let (k, _) = grid
                .iter()
                .enumerate()
                .filter(|(_, g)| (**g - f).abs() < 3.0)
                .max_by(|a, b| spec[a.0].total_cmp(&spec[b.0]))
                .expect("grid near the line");
            assert!(
                (grid[k] - f).abs() <= 0.1,
                "{fs}/{f_int} Hz: peak at {} Hz, alias at {f:.2} Hz",
                grid[k]
            );
        }
        let off_line = grid
            .iter()
            .zip(&spec)
            .filter(|(g, _)| freqs.iter().all(|f| (*g - f).abs() > 1.0))
            .map(|(_, s)| *s)
            .fold(0.0, f64::max);
        assert!(
            off_line < 0.05 * weaker,
            "{fs}/{f_int} Hz: {off_line} off the lines against {weaker}"
        );
    }
}

/// The vibration is the configured level: 0 turns it off and the IMU delivers the rigid body
/// alone (a constant specific force in a balanced hover).
#[test]
fn zero_level_turns_the_vibration_off() {
    let mut cfg = SimConfig {
        uncertainty: Uncertainty::none(),
        ..SimConfig::default()
    };
    cfg.imu.vibration_accel = 0.0;
    cfg.imu.accel_noise = 0.0;
    cfg.imu.accel_bias_sigma = 0.0;
    let mut world = World::new(&cfg, 11, [0.0, 0.0], [0.0, 0.0]);
    assert!(world.imu().vibration.is_none());
    let x = delivered(&mut world, 1.0);
    let z0 = x[5].1[2];
    assert!((z0 - GRAVITY).abs() < 1e-6, "{z0}");
    assert!(x[5..].iter().all(|s| (s.1[2] - z0).abs() < 1e-6));
}
