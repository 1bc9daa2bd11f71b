//! The pose controller's gains against the loop delay: each PD loop keeps the phase margin it was
//! tuned with.
//!
//! Each axis of the pose controller is, about its crossover, a PD loop on a rigid body through
//! the rotors' first-order lag and a pure delay:
//!
//! `L(s) = (K_P + K_D s) / (J s^2) * 1 / (1 + T_r s) * exp(-s d)`,
//!
//! with `J` the axis' inertia (the mass for a position axis, the moment of inertia for an attitude
//! axis), `T_r` the rotor time constant and `d` the loop's delay: from the instant the sensors
//! sample the body to the instant the rotors receive the command that answers the sample (the
//! sample's age when the onboard software runs, the link from the onboard software to the motors,
//! and half a control period for the zero-order hold of the command). At the crossover `w_c`
//! (`|L(j w_c)| = 1`) the phase margin is
//!
//! `PM = atan(w_c K_D / K_P) - atan(w_c T_r) - w_c d`,
//!
//! so each millisecond of delay takes `w_c` mrad off it: 2.1 deg per ms for the sliding
//! attitude gains (`w_c` about 37 rad/s on 0.18 kg m^2), 0.8 deg per ms for the free attitude
//! gains (13 rad/s), 0.5 deg per ms for the lateral position gains (9 rad/s). The sliding gains
//! have about 13 deg of margin at the delay they were tuned at ([`TUNED_DELAY_S`]): 6 ms more
//! leaves none, which is what flying through PX4 (4-24 ms from `sensor_combined` to its mixer)
//! showed: the roll and then the pitch loop oscillating with growing amplitude in the search.
//!
//! [`delay_scale`] lowers an axis' crossover until the margin at the present delay is the one
//! the gains had at [`TUNED_DELAY_S`] (at most [`MAX_REQUIRED_MARGIN`]: a loop with more margin
//! than that is not slowed for the part beyond it): `K_P s^2`, `K_D s`, `K_I s^3`, which moves
//! the crossover to about `s w_c` with the PD's phase lead at it unchanged (the zero `K_P / K_D`
//! moves with it), so the margin grows back as `s` shrinks. At or below the tuned delay the gains
//! are the configured ones (`s = 1`): the default world flies its gains unchanged.

/// The loop delay the default gains were tuned and measured at, s: the default world's (250 Hz,
/// `imu.latency_s` 1 ms): each control period answers the sample of the period before, taken 4 ms
/// earlier and delivered 1 ms after it, plus half the 4 ms period for the zero-order hold of the
/// command, 6 ms in all.
pub const TUNED_DELAY_S: f64 = 0.006;

/// A delay within this of [`TUNED_DELAY_S`] is the tuned delay, s: the measured sample age
/// rounds by the physics step and the filter (0.1 ms is 0.2 deg of margin on the fastest loop).
pub const TUNED_DELAY_TOLERANCE_S: f64 = 1e-4;

/// The most phase margin a loop is held to, rad (45 deg): a loop tuned with more (the free
/// attitude and the position loops have about 45-55 deg at the tuned delay) keeps at least this
/// and is slowed only below it.
pub const MAX_REQUIRED_MARGIN: f64 = 45.0 * core::f64::consts::PI / 180.0;

/// The smallest scale [`delay_scale`] returns: a loop at a tenth of its crossover is as slow as the
/// mission can use; beyond it the gains stay there rather than vanish.
pub const MIN_SCALE: f64 = 0.1;

/// The crossover `w_c` (rad/s) of the loop of the module doc: `|K_P + j w K_D| = J w^2 |1 + j w T_r|`.
/// `None` for gains that give no crossover (both zero, or not finite).
pub fn crossover(kp: f64, kd: f64, inertia: f64, t_rotor: f64) -> Option<f64> {
    if !(kp >= 0.0 && kd >= 0.0 && kp + kd > 0.0 && inertia > 0.0 && t_rotor >= 0.0) {
        return None;
    }
    let excess = |w: f64| {
        let plant = inertia * w * w * libm::sqrt(1.0 + (w * t_rotor) * (w * t_rotor));
        plant - libm::hypot(kp, kd * w)
    };
    // excess < 0 at w -> 0 and grows without bound: bisect on a bracket.
    let (mut lo, mut hi) = (1e-6, 1.0);
    while excess(hi) < 0.0 {
        hi *= 2.0;
        if hi > 1e7 {
            return None;
        }
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if excess(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// The phase margin (rad) of the loop of the module doc with the gains scaled by `s`
/// (`K_P s^2`, `K_D s`) and the delay `delay` (s); `None` without a crossover.
pub fn phase_margin(
    kp: f64,
    kd: f64,
    inertia: f64,
    t_rotor: f64,
    s: f64,
    delay: f64,
) -> Option<f64> {
    let (kp, kd) = (kp * s * s, kd * s);
    let w = crossover(kp, kd, inertia, t_rotor)?;
    let lead = if kp > 0.0 {
        libm::atan(w * kd / kp)
    } else {
        core::f64::consts::FRAC_PI_2
    };
    Some(lead - libm::atan(w * t_rotor) - w * delay)
}

/// The scale `s` in [[`MIN_SCALE`], 1] of a PD loop's crossover (`K_P s^2`, `K_D s`, `K_I s^3`)
/// that keeps, at the loop delay `delay` (s), the phase margin the gains have at
/// [`TUNED_DELAY_S`], capped at [`MAX_REQUIRED_MARGIN`]. 1 at or below the tuned delay, and for
/// gains without a crossover.
pub fn delay_scale(kp: f64, kd: f64, inertia: f64, t_rotor: f64, delay: f64) -> f64 {
    if !(delay.is_finite() && delay > TUNED_DELAY_S + TUNED_DELAY_TOLERANCE_S) {
        return 1.0;
    }
    let Some(tuned) = phase_margin(kp, kd, inertia, t_rotor, 1.0, TUNED_DELAY_S) else {
        return 1.0;
    };
    let required = tuned.min(MAX_REQUIRED_MARGIN);
    let ok =
        |s: f64| phase_margin(kp, kd, inertia, t_rotor, s, delay).is_some_and(|m| m >= required);
    if ok(1.0) {
        return 1.0;
    }
    if !ok(MIN_SCALE) {
        return MIN_SCALE;
    }
    let (mut lo, mut hi) = (MIN_SCALE, 1.0);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if ok(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEG: f64 = core::f64::consts::PI / 180.0;

    /// The crossover solves |L| = 1, and without a rotor lag a PD on J s^2 crosses where
    /// J^2 w^4 = K_P^2 + K_D^2 w^2.
    #[test]
    fn crossover_is_where_the_loop_gain_is_one() {
        let (kp, kd, j) = (96.0, 6.2, 0.18);
        let w = crossover(kp, kd, j, 0.0).unwrap();
        let w2 = (kd * kd + libm::sqrt(kd.powi(4) + 4.0 * j * j * kp * kp)) / (2.0 * j * j);
        assert!((w - libm::sqrt(w2)).abs() < 1e-6, "{w}");
        let wl = crossover(kp, kd, j, 0.03).unwrap();
        let gain = libm::hypot(kp, kd * wl) / (j * wl * wl * libm::hypot(1.0, wl * 0.03));
        assert!((gain - 1.0).abs() < 1e-9 && wl < w);
        assert!(crossover(0.0, 0.0, j, 0.03).is_none());
    }

    /// The default gains' margins at the tuned delay, as the module doc states them, and the
    /// delay that takes the sliding gains' margin to zero.
    #[test]
    fn the_sliding_attitude_gains_have_little_margin() {
        let g = crate::control::PoseGains::default();
        let pm = |kp: f64, kd: f64, j: f64, d: f64| phase_margin(kp, kd, j, 0.03, 1.0, d).unwrap();
        let sliding = pm(
            g.kp_attitude_sliding[1],
            g.kd_attitude_sliding[1],
            0.18,
            TUNED_DELAY_S,
        );
        assert!(
            (10.0 * DEG..16.0 * DEG).contains(&sliding),
            "{}",
            sliding / DEG
        );
        let free = pm(g.kp_attitude[1], g.kd_attitude[1], 0.18, TUNED_DELAY_S);
        assert!((40.0 * DEG..48.0 * DEG).contains(&free), "{}", free / DEG);
        let lateral = pm(g.kp_position[1], g.kd_position[1], 5.25, TUNED_DELAY_S);
        assert!(
            (50.0 * DEG..60.0 * DEG).contains(&lateral),
            "{}",
            lateral / DEG
        );
        // 12 ms more delay than tuned: the sliding loop has no margin left.
        assert!(
            pm(
                g.kp_attitude_sliding[1],
                g.kd_attitude_sliding[1],
                0.18,
                0.018
            ) < 0.0
        );
    }

    /// The scaled gains keep the tuned margin (or 45 deg) at every delay up to 40 ms, never
    /// exceed the configured gains, and are the configured gains at the tuned delay.
    #[test]
    fn the_scale_restores_the_tuned_margin() {
        let cases = [
            (96.0, 6.2, 0.18),
            (12.0, 2.2, 0.18),
            (64.0, 8.5, 0.32),
            (150.0, 45.0, 5.25),
        ];
        for (kp, kd, j) in cases {
            let tuned = phase_margin(kp, kd, j, 0.03, 1.0, TUNED_DELAY_S).unwrap();
            let required = tuned.min(MAX_REQUIRED_MARGIN);
            assert_eq!(delay_scale(kp, kd, j, 0.03, TUNED_DELAY_S), 1.0);
            assert_eq!(delay_scale(kp, kd, j, 0.03, 0.001), 1.0);
            let mut last = 1.0;
            for ms in 7..=40 {
                let d = ms as f64 * 1e-3;
                let s = delay_scale(kp, kd, j, 0.03, d);
                assert!(
                    s <= last + 1e-12 && s >= MIN_SCALE,
                    "kp {kp} at {ms} ms: {s}"
                );
                let m = phase_margin(kp, kd, j, 0.03, s, d).unwrap();
                assert!(m >= required - 1e-6, "kp {kp} at {ms} ms: {} deg", m / DEG);
                last = s;
            }
        }
        // The sliding gains at 20 ms of delay run at about half their crossover.
        let s = delay_scale(96.0, 6.2, 0.18, 0.03, 0.025);
        assert!((0.35..0.65).contains(&s), "{s}");
    }
}
