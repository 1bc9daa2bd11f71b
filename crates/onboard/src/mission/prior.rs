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
}

impl Default for HolePrior {
    fn default() -> Self {
        Self {
            kind: PriorKind::Uniform,
            radius: 0.03,
            sigma: 0.01,
        }
    }
}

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

    /// Whether the parameters describe a proper distribution (finite, positive, below 1 m).
    pub fn is_valid(&self) -> bool {
        // Both, whichever the kind: a NaN in the field not in use is still a wrong input.
        let ok = |x: f64| x.is_finite() && x > 0.0 && x < 1.0;
        ok(self.radius) && ok(self.sigma)
    }

    /// Radius around the expected position beyond which the search does not look, m: the disc
    /// for a uniform prior, 3 sigma for a Gaussian.
    pub fn extent(&self) -> f64 {
        match self.kind {
            PriorKind::Uniform => self.radius,
            PriorKind::Gaussian => GAUSSIAN_EXTENT_SIGMAS * self.sigma,
        }
    }

    /// Probability density at offset `d` (y, z) from the expected position, 1/m^2.
    pub fn density(&self, d: [f64; 2]) -> f64 {
        let r2 = d[0] * d[0] + d[1] * d[1];
        match self.kind {
            PriorKind::Uniform => {
                if r2 <= self.radius * self.radius {
                    1.0 / (core::f64::consts::PI * self.radius * self.radius)
                } else {
                    0.0
                }
            }
            PriorKind::Gaussian => {
                let s2 = self.sigma * self.sigma;
                libm::exp(-0.5 * r2 / s2) / (core::f64::consts::TAU * s2)
            }
        }
    }

    /// The probability mass of the densest region of area `a` m^2 (a disc around the expected
    /// position for both shapes): what a search that covers `a` without overlap finds at best.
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
        for prior in [HolePrior::uniform(0.03), HolePrior::gaussian(0.01)] {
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
                    libm::erf(l / (prior.sigma * core::f64::consts::SQRT_2)),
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
