//! The star-shaped search pattern of Sec. VI-A: straight rays from the expected hole position out
//! to the pattern radius and back, so the search is densest where the hole is most likely.
//!
//! The paper gives the 6 cm diameter and says the pattern "can be scaled up"; it does not give the
//! number of rays or the speed. Here each pass has `rays` rays; the next pass is turned by a van
//! der Corput fraction of the ray spacing (1/2, 1/4, 3/4, ...) so that passes fill the gaps
//! between earlier rays, and its radius grows by `growth` of the first radius (Sec. VI-A's scaling
//! after a full pass without the hole). Every point is clamped to the plate.
//!
//! The alternative `Spiral` pattern (not the paper's) is an Archimedean spiral out from the
//! centre whose pitch is below the hole's capture width: it covers the disc without gaps.

use serde::{Deserialize, Serialize};

use super::coverage::CoverageParams;
use super::prior::HolePrior;
use super::setdown::SetDownParams;

/// Which pattern.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PatternKind {
    /// The paper's star (`configs/star.toml`; `configs/paper.toml` as the paper describes it).
    Star,
    /// Archimedean spiral (an improvement, not in the paper).
    Spiral,
    /// Bayesian coverage search over the hole prior (`mission::coverage`; not in the paper): the
    /// default, measured against the star and the spiral in the README (issue 10).
    Coverage,
}

/// Search pattern parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SearchParams {
    /// Search: `coverage` (default: the Bayesian coverage search of `mission::coverage`),
    /// `star` (the paper's, grown after every pass, `configs/star.toml`; `configs/paper.toml`
    /// grows it only once its disc is searched) or `spiral` (`configs/improved.toml`).
    pub pattern: PatternKind,
    /// Diameter of the first pass, m. Sec. VI-A: 6 cm.
    pub diameter: f64,
    /// Rays per star pass. Not in the paper; default 8.
    pub rays: u32,
    /// Radius growth per pass, as a fraction of the first radius. Not in the paper; default 0.25.
    pub growth: f64,
    /// Largest radius growth factor (pattern radius <= first radius * this). Default 2.
    pub max_scale: f64,
    /// Star: keep the first radius until the rays have searched its whole disc, then grow
    /// (Sec. VI-A: "scaled up to cover a wider area" for a larger uncertainty). The disc counts
    /// as searched after the smallest power of two of passes (the van der Corput turns then
    /// space the rays evenly) that brings neighbouring rays within one capture width
    /// (2 x `coverage.capture_radius`) of each other at the rim. Default false: grow after
    /// every pass.
    pub grow_after_cover: bool,
    /// Speed of the reference along the pattern, m/s. Not in the paper; default 0.02 m/s, slow
    /// enough that a tip pushed at 2 N drops into a +-1 mm hole it crosses.
    pub speed: f64,
    /// Spiral pitch (radial spacing of turns), m. Default 1.5 mm, below the +-1 mm capture width.
    pub spiral_pitch: f64,
    /// Radius where the spiral starts (after a straight leg from the centre), m. Default 2 mm:
    /// its first turn covers 1-3 mm with the +-1 mm capture, the contact point the inner 1 mm.
    pub spiral_start: f64,
    /// Leash: the lateral TCP setpoint handed to the pose controller stays within this distance
    /// of the estimated TCP while in contact, m. Not in the paper; default 5 mm. The pattern runs
    /// on, but a tip held by stiction or a bore is pushed with at most K_Pt times this (0.75 N,
    /// twice the stiction) instead of a spring wound up by every second it is held; released, the
    /// wound-up spring flings the tip off the plate.
    pub max_lag: f64,
    /// Largest change of the lateral position integral since contact, N. Default 1: the same
    /// argument for the integral part of the push.
    pub max_integral_push: f64,
    /// Where the mission definition says the hole is (`[search.prior]`). Default: uniform over
    /// the 6 cm pattern. The simulator draws the true hole from it.
    pub prior: HolePrior,
    /// The coverage search (`pattern = "coverage"`), `[search.coverage]`.
    pub coverage: CoverageParams,
    /// The set-downs with which the coverage search answers a near miss, `[search.set_down]`.
    pub set_down: SetDownParams,
}

impl Default for SearchParams {
    fn default() -> Self {
        Self {
            pattern: PatternKind::Coverage,
            diameter: 0.06,
            rays: 8,
            growth: 0.25,
            max_scale: 2.0,
            grow_after_cover: false,
            speed: 0.02,
            spiral_pitch: 0.0015,
            spiral_start: 0.002,
            max_lag: 0.005,
            max_integral_push: 1.0,
            prior: HolePrior::default(),
            coverage: CoverageParams::default(),
            set_down: SetDownParams::default(),
        }
    }
}

/// Bounds of the believed plate in H coordinates (y, z), m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlateBounds {
    /// Lowest y.
    pub y_min: f64,
    /// Highest y.
    pub y_max: f64,
    /// Lowest z.
    pub z_min: f64,
    /// Highest z.
    pub z_max: f64,
}

/// One point of the pattern.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PatternPoint {
    /// Position (y, z) in H, m.
    pub p: [f64; 2],
    /// Velocity (y, z) in H, m/s (zero where clamped).
    pub v: [f64; 2],
    /// Index of the pass (0 = first).
    pub pass: u32,
}

/// Stateless pattern: a pure function of the path length travelled.
#[derive(Clone, Copy, Debug)]
pub struct SearchPattern {
    params: SearchParams,
    bounds: PlateBounds,
}

fn van_der_corput(mut k: u32) -> f64 {
    let mut q = 0.0;
    let mut denom = 1.0;
    while k > 0 {
        denom *= 2.0;
        q += (k & 1) as f64 / denom;
        k >>= 1;
    }
    q
}

impl SearchPattern {
    /// A pattern on a plate with the given bounds.
    pub fn new(params: SearchParams, bounds: PlateBounds) -> Self {
        Self { params, bounds }
    }

    /// Parameters.
    pub fn params(&self) -> &SearchParams {
        &self.params
    }

    /// Star passes at the first radius before it grows (1 unless `grow_after_cover`).
    pub fn passes_before_growth(&self) -> u32 {
        if !self.params.grow_after_cover {
            return 1;
        }
        let r0 = 0.5 * self.params.diameter;
        let width = 2.0 * self.params.coverage.capture_radius;
        let rays = self.params.rays.max(1) as f64;
        let needed = libm::ceil(core::f64::consts::TAU * r0 / (rays * width)).clamp(1.0, 1024.0);
        (needed as u32).next_power_of_two()
    }

    fn radius(&self, pass: u32) -> f64 {
        let r0 = 0.5 * self.params.diameter;
        let grown = (pass + 1).saturating_sub(self.passes_before_growth());
        r0 * (1.0 + self.params.growth * grown as f64).min(self.params.max_scale)
    }

    /// The unclamped point at path length `s` m, with its unit direction.
    fn raw(&self, s: f64) -> ([f64; 2], [f64; 2], u32) {
        let s = s.max(0.0);
        match self.params.pattern {
            PatternKind::Star => {
                let n = self.params.rays.max(1);
                let mut rem = s;
                let mut pass = 0u32;
                // Bounded walk over passes (each at least one diameter long).
                while pass < 10_000 {
                    let r = self.radius(pass);
                    let len = 2.0 * r * n as f64;
                    if rem < len {
                        let leg = libm::floor(rem / r) as u32; // 0..2n
                        let ray = leg / 2;
                        let along = rem - leg as f64 * r;
                        let spacing = core::f64::consts::TAU / n as f64;
                        let ang = spacing * (ray as f64 + van_der_corput(pass));
                        let (sa, ca) = (libm::sin(ang), libm::cos(ang));
                        let (d, sign) = if leg.is_multiple_of(2) {
                            (along, 1.0)
                        } else {
                            (r - along, -1.0)
                        };
                        return ([d * ca, d * sa], [sign * ca, sign * sa], pass);
                    }
                    rem -= len;
                    pass += 1;
                }
                ([0.0, 0.0], [0.0, 0.0], pass)
            }
            // The coverage search plans its own path (mission::coverage); no fixed pattern.
            PatternKind::Coverage => ([0.0, 0.0], [0.0, 0.0], 0),
            PatternKind::Spiral => {
                // Each pass: a straight leg out to r0, then r = r0 + b theta (b = pitch / 2pi,
                // arc length ~ r0 theta + b theta^2 / 2) out to the pass radius, then straight back
                // to the centre. Starting at r0 keeps the first turns from being so tight that a
                // sliding tip looks blocked to the hole detector; the disc inside r0 is covered by
                // the contact point and the leg. Every other pass is shifted by half a pitch and
                // turned by half a turn, so it runs between the rings of the one before (a hole
                // missed by the tracking error gets a second chance), and passes grow like the
                // star's (`growth`, up to `max_scale`).
                let b = self.params.spiral_pitch / core::f64::consts::TAU;
                let r_pattern = 0.5 * self.params.diameter;
                let mut rem = s;
                let mut pass = 0u32;
                while pass < 10_000 {
                    let odd = pass % 2 == 1;
                    let r0 = self.params.spiral_start
                        + if odd {
                            0.5 * self.params.spiral_pitch
                        } else {
                            0.0
                        };
                    let phi = if odd { core::f64::consts::PI } else { 0.0 };
                    let rk = (r_pattern
                        * (1.0 + self.params.growth * pass as f64).min(self.params.max_scale))
                    .max(r0);
                    let theta_max = (rk - r0) / b;
                    let arc = r0 * theta_max + 0.5 * b * theta_max * theta_max;
                    let len = r0 + arc + rk;
                    if rem >= len {
                        rem -= len;
                        pass += 1;
                        continue;
                    }
                    let (sp, cp) = (libm::sin(phi), libm::cos(phi));
                    if rem < r0 {
                        return ([rem * cp, rem * sp], [cp, sp], pass);
                    }
                    if rem < r0 + arc {
                        let u = rem - r0;
                        let theta = (-r0 + libm::sqrt(r0 * r0 + 2.0 * b * u)) / b;
                        let r = r0 + b * theta;
                        let (st, ct) = (libm::sin(theta + phi), libm::cos(theta + phi));
                        // Direction of d/dtheta (r cos, r sin) = (b cos - r sin, b sin + r cos).
                        let (dx, dy) = (b * ct - r * st, b * st + r * ct);
                        let nrm = libm::hypot(dx, dy).max(1e-12);
                        return ([r * ct, r * st], [dx / nrm, dy / nrm], pass);
                    }
                    let back = rk - (rem - r0 - arc);
                    let (st, ct) = (libm::sin(theta_max + phi), libm::cos(theta_max + phi));
                    return ([back * ct, back * st], [-ct, -st], pass);
                }
                ([0.0, 0.0], [0.0, 0.0], pass)
            }
        }
    }

    /// Pattern point at path length `s`, clamped to the plate.
    pub fn at(&self, s: f64) -> PatternPoint {
        let (p, dir, pass) = self.raw(s);
        let b = &self.bounds;
        let y = p[0].clamp(b.y_min, b.y_max);
        let z = p[1].clamp(b.z_min, b.z_max);
        let vy = if y == p[0] {
            dir[0] * self.params.speed
        } else {
            0.0
        };
        let vz = if z == p[1] {
            dir[1] * self.params.speed
        } else {
            0.0
        };
        PatternPoint {
            p: [y, z],
            v: [vy, vz],
            pass,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wide() -> PlateBounds {
        PlateBounds {
            y_min: -1.0,
            y_max: 1.0,
            z_min: -1.0,
            z_max: 1.0,
        }
    }

    #[test]
    fn star_stays_within_its_radius_and_returns_to_centre() {
        let star = SearchParams {
            pattern: PatternKind::Star,
            ..SearchParams::default()
        };
        let pat = SearchPattern::new(star, wide());
        let r0 = 0.03;
        for k in 0..480 {
            let s = k as f64 * 0.001;
            let pt = pat.at(s);
            assert!(libm::hypot(pt.p[0], pt.p[1]) <= r0 + 1e-9);
            assert_eq!(pt.pass, 0);
        }
        // End of each ray pair is back at the centre.
        let c = pat.at(2.0 * r0 * 3.0);
        assert!(libm::hypot(c.p[0], c.p[1]) < 1e-9);
        // The second pass is larger.
        let p1 = pat.at(2.0 * r0 * 8.0 + 0.0349);
        assert_eq!(p1.pass, 1);
        assert!(libm::hypot(p1.p[0], p1.p[1]) > r0);
    }

    #[test]
    fn pattern_is_clamped_to_the_plate() {
        let b = PlateBounds {
            y_min: -0.01,
            y_max: 0.01,
            z_min: -0.005,
            z_max: 0.2,
        };
        let star = SearchParams {
            pattern: PatternKind::Star,
            ..SearchParams::default()
        };
        let pat = SearchPattern::new(star, b);
        for k in 0..2000 {
            let pt = pat.at(k as f64 * 0.001);
            assert!(pt.p[0] >= -0.01 && pt.p[0] <= 0.01 && pt.p[1] >= -0.005);
        }
    }

    #[test]
    fn spiral_covers_the_disc_without_gaps_wider_than_its_pitch() {
        let pat = SearchPattern::new(
            SearchParams {
                pattern: PatternKind::Spiral,
                ..SearchParams::default()
            },
            wide(),
        );
        // Every point of a grid in the first 3 cm disc passes within 1 mm of the path.
        let path: std::vec::Vec<[f64; 2]> =
            (0..200_000).map(|k| pat.at(k as f64 * 1e-5).p).collect();
        for iy in -5..=5 {
            for iz in -5..=5 {
                let q = [iy as f64 * 0.005, iz as f64 * 0.005];
                if libm::hypot(q[0], q[1]) > 0.028 {
                    continue;
                }
                let d = path
                    .iter()
                    .map(|p| libm::hypot(p[0] - q[0], p[1] - q[1]))
                    .fold(f64::MAX, f64::min);
                assert!(d < 0.001, "gap at {q:?}: {d}");
            }
        }
    }
}
