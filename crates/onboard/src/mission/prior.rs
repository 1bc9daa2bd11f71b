//! The hole prior: where the mission definition says the hole is, relative to the expected
//! position (the origin of H). It is knowledge handed to the vehicle with the mission (how well
//! the hole was surveyed), not the truth: the simulator draws the true hole from the same
//! distribution, and the coverage search spends its time where the prior puts the probability.
//!
//! Sec. II-1 says only that the hole "is only known within an area of several centimeters"; the
//! paper's Fig. 11 shows 30 holes without their distribution. Two families cover the cases a user
//! can state: a uniform disc (a hole known to lie within R) and an isotropic Gaussian (a survey
//! with standard deviation sigma per axis).

use serde::{Deserialize, Serialize};

/// Shape of the prior.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PriorKind {
    /// Uniform over a disc of `radius` around the expected position (default).
    Uniform,
    /// Isotropic Gaussian with standard deviation `sigma` per axis around the expected position.
    Gaussian,
}

/// The hole prior, in H (offsets from the expected hole), m.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HolePrior {
    /// Shape. Default `uniform`.
    pub kind: PriorKind,
    /// Radius of the uniform disc, m. Default 0.03: the paper's 6 cm search pattern (Sec. VI-A).
    pub radius: f64,
    /// Standard deviation per axis of the Gaussian, m. Default 0.01.
    pub sigma: f64,
    /// Error of where the vehicle believes the hole's frame is, per axis in the plate's plane,
    /// one standard deviation, m: how well the plate was located (the frame the hole's position
    /// is given in) and how well the tool's tip was measured on the vehicle (the TCP offset), the
    /// two added. The prior the search flies is the shape above blurred by it (the disc's edge
    /// softened, the Gaussian widened), as the hole seen from the vehicle lies where the drawing
    /// puts it plus these errors. A mission input: what the user knows of the setup. Default
    /// 0.002: a plate located by motion-capture markers or a tape measure (+-3 mm, 1.7 mm
    /// standard deviation) and a tip measured with a rule through the 0.65 m shaft (+-2 mm, 1.2
    /// mm), 2.1 mm together. 0 flies the shape alone. Measured in the default world (1000
    /// flights, with the near-miss drop at 6 sigma): without the blur 33 of the 82 flights of
    /// seed 1 that did not find the hole had it beyond the 3 cm disc as the vehicle saw it;
    /// 0/1/1.5/2/3 mm gave 91.8/93.6/92.7/93.0/93.0 % success on seed 1 and 92.0 % (0) and 92.6 %
    /// (2 mm) on seed 5; the world without plate error 95.3 % either way.
    pub position_sigma: f64,
}

impl Default for HolePrior {
    fn default() -> Self {
        Self {
            kind: PriorKind::Uniform,
            radius: 0.03,
            sigma: 0.01,
            position_sigma: 0.002,
        }
    }
}

/// Largest `position_sigma`, m: 5 cm, beyond which the plate is not located at all.
pub const MAX_POSITION_SIGMA: f64 = 0.05;

/// How far out a Gaussian prior is searched, in sigmas: 3 sigma holds all but exp(-4.5) = 1.1 %
/// of the mass (and a 3-sigma disc of the paper's scale, sigma = 1 cm, takes most of the 120 s
/// search limit to cover at the bound's rate).
pub const GAUSSIAN_EXTENT_SIGMAS: f64 = 3.0;

impl HolePrior {
    /// A uniform disc of radius `r`, m.
    pub fn uniform(r: f64) -> Self {
        Self {
            kind: PriorKind::Uniform,
            radius: r,
            ..Self::default()
        }
    }

    /// A Gaussian of standard deviation `sigma` per axis, m.
    pub fn gaussian(sigma: f64) -> Self {
        Self {
            kind: PriorKind::Gaussian,
            sigma,
            ..Self::default()
        }
    }

    /// Whether the parameters describe a proper distribution (finite, positive, below 1 m; the
    /// position error finite, at least 0 and at most [`MAX_POSITION_SIGMA`]).
    pub fn is_valid(&self) -> bool {
        // Both, whichever the kind: a NaN in the field not in use is still a wrong input.
        let ok = |x: f64| x.is_finite() && x > 0.0 && x < 1.0;
        let ps = self.position_sigma;
        ok(self.radius)
            && ok(self.sigma)
            && ps.is_finite()
            && (0.0..=MAX_POSITION_SIGMA).contains(&ps)
    }

    /// Radius around the expected position beyond which the search does not look, m: the disc
    /// for a uniform prior, 3 sigma for a Gaussian; the blur of `position_sigma` adds 3 of its
    /// sigmas to the disc and widens the Gaussian.
    pub fn extent(&self) -> f64 {
        let ps = self.position_sigma.max(0.0);
        match self.kind {
            PriorKind::Uniform => self.radius + GAUSSIAN_EXTENT_SIGMAS * ps,
            PriorKind::Gaussian => GAUSSIAN_EXTENT_SIGMAS * self.blurred_sigma(),
        }
    }

    /// Radius the coverage search's spiral sweeps out to, m: [`Self::extent`] for a Gaussian;
    /// for the disc its radius plus one sigma of the blur, where the density has fallen to 16 %
    /// of the disc's. Beyond, a cell holds less than one the spiral has passed once
    /// (`1 - detection_probability` = 10 % of the disc's), so the planner's probability per
    /// second takes the rest of the blurred edge in turn with the second passes.
    pub fn spiral_extent(&self) -> f64 {
        match self.kind {
            PriorKind::Uniform => self.radius + self.position_sigma.max(0.0),
            PriorKind::Gaussian => self.extent(),
        }
    }

    /// The Gaussian's standard deviation widened by the position error, m.
    fn blurred_sigma(&self) -> f64 {
        let ps = self.position_sigma.max(0.0);
        libm::sqrt(self.sigma * self.sigma + ps * ps)
    }

    /// Probability density at offset `d` (y, z) from the expected position, 1/m^2: the shape
    /// blurred by `position_sigma`. For the disc the blur is that of its edge, `Phi((R - r) /
    /// s) / (pi (R^2 + s^2))` (the disc convolved with an isotropic Gaussian of `s` per axis,
    /// to first order in `s / R`; the factor makes it integrate to 1); for the Gaussian it is
    /// exact, the variances added.
    pub fn density(&self, d: [f64; 2]) -> f64 {
        let r2 = d[0] * d[0] + d[1] * d[1];
        let ps = self.position_sigma.max(0.0);
        match self.kind {
            PriorKind::Uniform if ps > 0.0 => {
                let r = libm::sqrt(r2);
                let edge = 0.5 * libm::erfc((r - self.radius) / (ps * core::f64::consts::SQRT_2));
                edge / (core::f64::consts::PI * (self.radius * self.radius + ps * ps))
            }
            PriorKind::Uniform => {
                if r2 <= self.radius * self.radius {
                    1.0 / (core::f64::consts::PI * self.radius * self.radius)
                } else {
                    0.0
                }
            }
            PriorKind::Gaussian => {
                let s = self.blurred_sigma();
                let s2 = s * s;
                libm::exp(-0.5 * r2 / s2) / (core::f64::consts::TAU * s2)
            }
        }
    }

    /// The probability mass of the densest region of area `a` m^2 (a disc around the expected
    /// position for both shapes): what a search that covers `a` without overlap finds at best.
    /// Of the shape alone, without the blur of `position_sigma` (the coverage bound's region:
    /// where the hole lies on the plate).
    pub fn mass_of_densest_area(&self, a: f64) -> f64 {
        let a = a.max(0.0);
        match self.kind {
            PriorKind::Uniform => {
                (a / (core::f64::consts::PI * self.radius * self.radius)).min(1.0)
            }
            // Disc of radius r: 1 - exp(-r^2 / 2 sigma^2), r^2 = a / pi.
            PriorKind::Gaussian => {
                1.0 - libm::exp(-a / (core::f64::consts::TAU * self.sigma * self.sigma))
            }
        }
    }

    /// The area of the densest region holding probability `p` in [0, 1), m^2 (inverse of
    /// [`Self::mass_of_densest_area`]).
    pub fn area_for_mass(&self, p: f64) -> f64 {
        let p = p.clamp(0.0, 1.0);
        match self.kind {
            PriorKind::Uniform => p * core::f64::consts::PI * self.radius * self.radius,
            PriorKind::Gaussian => {
                -core::f64::consts::TAU
                    * self.sigma
                    * self.sigma
                    * libm::log(1.0 - p.min(1.0 - 1e-12))
            }
        }
    }
}

/// Why a prior written as text (`uniform:R` or `gaussian:SIGMA`, metres) was refused; each
/// holds the part of the text at fault. Its `Display` is the message the command line
/// (`--prior`) and the Python package (`prior=`) print.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PriorParseError<'a> {
    /// No `:` between the kind and the value (the whole text).
    Syntax(&'a str),
    /// The value is not a number (the value).
    NotANumber(&'a str),
    /// The kind is neither `uniform` nor `gaussian` (the kind).
    UnknownKind(&'a str),
    /// The value is not a length in (0, 1) m (the value).
    OutOfRange(&'a str),
}

impl core::fmt::Display for PriorParseError<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Syntax(s) => write!(
                f,
                "expected uniform:R or gaussian:SIGMA in metres, got `{s}`"
            ),
            Self::NotANumber(v) => write!(f, "`{v}` is not a number (metres)"),
            Self::UnknownKind(k) => {
                write!(
                    f,
                    "unknown prior `{k}`: expected uniform:R or gaussian:SIGMA"
                )
            }
            Self::OutOfRange(v) => write!(f, "`{v}` must be a length in (0, 1) m"),
        }
    }
}

impl HolePrior {
    /// Parse `uniform:R` (a disc of radius R m) or `gaussian:SIGMA` (SIGMA m per axis); spaces
    /// around either part are allowed. The one parser of the command line's `--prior` and the
    /// Python package's `prior=`.
    pub fn parse(s: &str) -> Result<Self, PriorParseError<'_>> {
        let (kind, value) = s.split_once(':').ok_or(PriorParseError::Syntax(s))?;
        let v: f64 = value
            .trim()
            .parse()
            .map_err(|_| PriorParseError::NotANumber(value))?;
        let prior = match kind.trim() {
            "uniform" => Self::uniform(v),
            "gaussian" => Self::gaussian(v),
            _ => return Err(PriorParseError::UnknownKind(kind.trim())),
        };
        if !prior.is_valid() {
            return Err(PriorParseError::OutOfRange(value));
        }
        Ok(prior)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sum the density over a fine grid: the uniform prior integrates to 1 over its disc, the
    /// Gaussian to its mass over the square summed, erf(L / (sigma sqrt 2))^2.
    #[test]
    fn densities_integrate_to_one_and_invert() {
        let sharp = |p: HolePrior| HolePrior {
            position_sigma: 0.0,
            ..p
        };
        for prior in [
            HolePrior::uniform(0.03),
            sharp(HolePrior::uniform(0.03)),
            HolePrior::gaussian(0.01),
            sharp(HolePrior::gaussian(0.01)),
        ] {
            let h = 2e-4;
            let n = (prior.extent() / h).ceil() as i32 + 2;
            let mut sum = 0.0;
            for i in -n..=n {
                for j in -n..=n {
                    sum += prior.density([i as f64 * h, j as f64 * h]) * h * h;
                }
            }
            let l = (f64::from(n) + 0.5) * h;
            let expected = match prior.kind {
                PriorKind::Uniform => 1.0,
                PriorKind::Gaussian => libm::pow(
                    libm::erf(l / (prior.blurred_sigma() * core::f64::consts::SQRT_2)),
                    2.0,
                ),
            };
            assert!(
                (sum - expected).abs() < 2e-3,
                "{prior:?}: {sum} against {expected}"
            );
            for p in [0.1, 0.5, 0.9] {
                let a = prior.area_for_mass(p);
                assert!((prior.mass_of_densest_area(a) - p).abs() < 1e-9);
            }
        }
    }

    /// The blurred disc against the disc convolved with the Gaussian by quadrature, at the
    /// centre, on the edge and beyond it, within 1.5 % of the disc's density (the edge's
    /// curvature, which the first-order blur leaves out, is 1.1 % on the edge at s / R = 1 /
    /// 15); and 0 blur is the disc itself.
    #[test]
    fn the_blurred_disc_is_the_disc_convolved_with_the_position_error() {
        let (r, s) = (0.03, 0.002);
        let prior = HolePrior {
            position_sigma: s,
            ..HolePrior::uniform(r)
        };
        // The disc's mass within the Gaussian around (x, 0), by the midpoint rule in polar
        // coordinates over the disc.
        let conv = |x: f64| {
            let (nr, nt) = (600, 720);
            let (dr, dt) = (r / nr as f64, core::f64::consts::TAU / nt as f64);
            let mut sum = 0.0;
            for i in 0..nr {
                let rho = (i as f64 + 0.5) * dr;
                for j in 0..nt {
                    let th = (j as f64 + 0.5) * dt;
                    let (y, z) = (rho * libm::cos(th), rho * libm::sin(th));
                    let d2 = (x - y) * (x - y) + z * z;
                    sum += libm::exp(-0.5 * d2 / (s * s)) * rho * dr * dt;
                }
            }
            sum / (core::f64::consts::TAU * s * s) / (core::f64::consts::PI * r * r)
        };
        let peak = conv(0.0);
        for x in [0.0, 0.026, 0.03, 0.032, 0.035] {
            let (a, b) = (prior.density([x, 0.0]), conv(x));
            assert!((a - b).abs() < 0.015 * peak, "{x}: {a} against {b}");
        }
        let disc = HolePrior {
            position_sigma: 0.0,
            ..prior
        };
        assert_eq!(
            disc.density([0.029, 0.0]),
            1.0 / (core::f64::consts::PI * r * r)
        );
        assert_eq!(disc.density([0.031, 0.0]), 0.0);
        assert_eq!(disc.extent(), r);
        assert!((prior.extent() - (r + 3.0 * s)).abs() < 1e-12);
        assert!((prior.spiral_extent() - (r + s)).abs() < 1e-12);
    }

    #[test]
    fn parse_reads_both_kinds_and_refuses_the_rest_with_the_part_at_fault() {
        assert_eq!(
            HolePrior::parse("uniform:0.02"),
            Ok(HolePrior::uniform(0.02))
        );
        assert_eq!(
            HolePrior::parse(" gaussian : 0.01 "),
            Ok(HolePrior::gaussian(0.01))
        );
        assert_eq!(
            HolePrior::parse("paper"),
            Err(PriorParseError::Syntax("paper"))
        );
        assert_eq!(
            HolePrior::parse("uniform:x"),
            Err(PriorParseError::NotANumber("x"))
        );
        assert_eq!(
            HolePrior::parse("disc:0.01"),
            Err(PriorParseError::UnknownKind("disc"))
        );
        for bad in ["0", "-0.01", "1", "NaN", "inf"] {
            let text = std::format!("gaussian:{bad}");
            assert_eq!(
                HolePrior::parse(&text),
                Err(PriorParseError::OutOfRange(bad)),
                "{text}"
            );
        }
        // The messages the command line and the Python package print.
        let msg = |s: &str| std::string::ToString::to_string(&HolePrior::parse(s).unwrap_err());
        assert_eq!(
            msg("paper"),
            "expected uniform:R or gaussian:SIGMA in metres, got `paper`"
        );
        assert_eq!(msg("uniform:x"), "`x` is not a number (metres)");
        assert_eq!(
            msg("disc:1"),
            "unknown prior `disc`: expected uniform:R or gaussian:SIGMA"
        );
        assert_eq!(msg("gaussian:0"), "`0` must be a length in (0, 1) m");
    }
}
