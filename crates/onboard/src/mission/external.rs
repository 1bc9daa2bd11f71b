//! An external source of the hole search's lateral reference velocity: a learned policy, a
//! ground station or an experimenter commands, every control period of Search Pattern, the TCP's
//! reference velocity in the plate's frame H (y, z) in place of the search pattern
//! ([`crate::Autopilot::set_search_velocity`]). Everything else stays the onboard software's:
//! the force control on the normal, the leash on the lateral push (`SearchParams::max_lag`), the
//! hole detector, the hole test, screwing and the search time limit.
//!
//! The command is sanitised here, so that no value from outside can drive the reference off the
//! plate or faster than the hole can capture the tip: each component is clamped to
//! +-[`MAX_SEARCH_VELOCITY`] (a non-finite one is taken as 0) and the reference stops at the
//! believed plate's edge. Pure and allocation-free.

use super::fsm::MissionParams;
use super::search::PlateBounds;

/// Largest commanded search speed per axis, m/s. Not in the paper: 2.5 times the star pattern's
/// default 2 cm/s. The +-1 mm hole still catches a tip crossing it at 3 cm/s; at 10 cm/s the tip
/// passes over it (`wall.rs::fast_sweep_passes_over_the_hole_and_slow_sweep_drops_in`).
pub const MAX_SEARCH_VELOCITY: f64 = 0.05;

/// The believed plate's bounds in H (y, z) for a mission: where the reference may go.
pub fn plate_bounds(m: &MissionParams) -> PlateBounds {
    PlateBounds {
        y_min: -m.plate_half_size - m.expected_hole[0],
        y_max: m.plate_half_size - m.expected_hole[0],
        z_min: -m.plate_half_size - m.expected_hole[1],
        z_max: m.plate_half_size - m.expected_hole[1],
    }
}

/// The command `v` (m/s, H) as it is applied: each component clamped to +-MAX_SEARCH_VELOCITY,
/// a non-finite one taken as 0.
pub fn sanitise(v: [f64; 2]) -> [f64; 2] {
    v.map(|x| {
        if x.is_finite() {
            x.clamp(-MAX_SEARCH_VELOCITY, MAX_SEARCH_VELOCITY)
        } else {
            0.0
        }
    })
}

/// One control period of `dt` s: the reference `p` (y, z in H, m) moved by the sanitised command
/// `v`, kept within `b`; returns the new reference and its velocity (0 along an axis where the
/// edge stopped it).
pub fn step(p: [f64; 2], v: [f64; 2], dt: f64, b: &PlateBounds) -> ([f64; 2], [f64; 2]) {
    let v = sanitise(v);
    let lim = [(b.y_min, b.y_max), (b.z_min, b.z_max)];
    let mut p_new = [0.0; 2];
    let mut v_new = [0.0; 2];
    for k in 0..2 {
        let raw = p[k] + v[k] * dt;
        p_new[k] = raw.clamp(lim[k].0, lim[k].1);
        v_new[k] = if p_new[k] == raw { v[k] } else { 0.0 };
    }
    (p_new, v_new)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bounds() -> PlateBounds {
        PlateBounds {
            y_min: -0.1,
            y_max: 0.1,
            z_min: -0.1,
            z_max: 0.1,
        }
    }

    #[test]
    fn command_moves_the_reference_at_its_speed() {
        let (p, v) = step([0.0, 0.01], [0.02, -0.01], 0.004, &bounds());
        assert_eq!(v, [0.02, -0.01]);
        assert!(
            (p[0] - 0.02 * 0.004).abs() < 1e-15 && (p[1] - (0.01 - 0.01 * 0.004)).abs() < 1e-15
        );
    }

    #[test]
    fn any_command_is_bounded_and_stays_on_the_plate() {
        for v in [
            [1e9, -1e9],
            [f64::NAN, f64::INFINITY],
            [-0.3, f64::NEG_INFINITY],
        ] {
            let s = sanitise(v);
            assert!(
                s.iter()
                    .all(|x| x.is_finite() && x.abs() <= MAX_SEARCH_VELOCITY)
            );
        }
        let (p, v) = step([0.0999, 0.0], [1.0, 0.0], 0.004, &bounds());
        assert_eq!(p[0], 0.1);
        assert_eq!(v[0], 0.0);
    }
}
