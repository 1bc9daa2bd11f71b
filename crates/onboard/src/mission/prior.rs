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
}
