//! Running statistics weighted by time (every sample counts for its own dt, s), so that a window
//! or a filter means the same at 100 Hz with jitter as at 250 Hz. Allocation-free.

use crate::math::ExpMemo;

/// Time-weighted running mean and variance, forgetting with time constant `tau` (s; infinite:
/// cumulative). West's weighted incremental algorithm with exponential forgetting.
#[derive(Clone, Copy, Debug, Default)]
pub struct RunningStats {
    weight: f64,
    mean: f64,
    m2: f64,
    /// The forgetting factor `exp(-dt / tau)` of the last push (the same `dt` and `tau` in
    /// every period).
    decay: ExpMemo,
}

/// The statistics, not the remembered factor.
impl PartialEq for RunningStats {
    fn eq(&self, other: &Self) -> bool {
        self.weight == other.weight && self.mean == other.mean && self.m2 == other.m2
    }
}

impl RunningStats {
    /// Add sample `x` held for `dt` s; forget with time constant `tau` s. A non-finite sample or
    /// a non-positive `dt` is ignored.
    pub fn push(&mut self, x: f64, dt: f64, tau: f64) {
        if !(x.is_finite() && dt > 0.0 && dt.is_finite()) {
            return;
        }
        if tau.is_finite() && tau > 0.0 {
            let k = self.decay.exp(-dt / tau);
            self.weight *= k;
            self.m2 *= k;
        }
        let w = self.weight + dt;
        let d = x - self.mean;
        self.mean += d * dt / w;
        self.m2 += dt * d * (x - self.mean);
        self.weight = w;
    }

    /// Seconds of data held (with forgetting: the effective weight).
    pub fn weight(&self) -> f64 {
        self.weight
    }

    /// Mean (0 when empty).
    pub fn mean(&self) -> f64 {
        self.mean
    }

    /// Standard deviation (0 when empty).
    pub fn sigma(&self) -> f64 {
        if self.weight > 0.0 {
            libm::sqrt((self.m2 / self.weight).max(0.0))
        } else {
            0.0
        }
    }
}

/// First-order low-pass filter with time constant `tau` s, started at its first sample.
#[derive(Clone, Copy, Debug, Default)]
pub struct LowPass {
    value: f64,
    started: bool,
    /// `exp(-dt / tau)` of the last step.
    decay: ExpMemo,
}

/// The filter's state, not the remembered factor.
impl PartialEq for LowPass {
    fn eq(&self, other: &Self) -> bool {
        self.value == other.value && self.started == other.started
    }
}

impl LowPass {
    /// Filter `x` over `dt` s; returns the new value. Non-finite input holds the value.
    pub fn step(&mut self, x: f64, dt: f64, tau: f64) -> f64 {
        if !(x.is_finite() && dt.is_finite() && dt >= 0.0) {
            return self.value;
        }
        if !self.started {
            self.value = x;
            self.started = true;
        } else {
            let a = if tau > 0.0 {
                1.0 - self.decay.exp(-dt / tau)
            } else {
                1.0
            };
            self.value += a * (x - self.value);
        }
        self.value
    }

    /// Value (0 before the first sample).
    pub fn value(&self) -> f64 {
        self.value
    }

    /// Whether a sample has been filtered since the last reset.
    pub fn started(&self) -> bool {
        self.started
    }

    /// Forget.
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

/// The last `N` values of a measurement, for a median robust to an outlier.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Recent<const N: usize> {
    values: [f64; N],
    len: usize,
    head: usize,
}

impl<const N: usize> Default for Recent<N> {
    fn default() -> Self {
        Self {
            values: [0.0; N],
            len: 0,
            head: 0,
        }
    }
}

impl<const N: usize> Recent<N> {
    /// Keep `x` (non-finite ignored), dropping the oldest when full.
    pub fn push(&mut self, x: f64) {
        if !x.is_finite() || N == 0 {
            return;
        }
        self.values[self.head] = x;
        self.head = (self.head + 1) % N;
        self.len = (self.len + 1).min(N);
    }

    /// Values held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether none is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Median of the values held (the upper median of an even count), `None` when empty.
    pub fn median(&self) -> Option<f64> {
        if self.len == 0 {
            return None;
        }
        let mut v = self.values;
        let s = &mut v[..self.len];
        // Insertion sort: N is small.
        for i in 1..s.len() {
            let mut j = i;
            while j > 0 && s[j - 1] > s[j] {
                s.swap(j - 1, j);
                j -= 1;
            }
        }
        Some(s[s.len() / 2])
    }
}

/// Least-squares plane `x = a + b y + c z` through time-weighted samples (no forgetting): the
/// plate's surface from the tip's estimated depth where it slides. Allocation-free: the sums of
/// the normal equations, about the first sample (so that the sums stay well conditioned far
/// from the origin).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlaneFit {
    origin: Option<[f64; 3]>,
    w: f64,
    sy: f64,
    sz: f64,
    syy: f64,
    szz: f64,
    syz: f64,
    sx: f64,
    sxy: f64,
    sxz: f64,
}

impl PlaneFit {
    /// Add the point (x, y, z) held for `dt` s. Non-finite samples or a non-positive `dt` are
    /// ignored.
    pub fn push(&mut self, x: f64, y: f64, z: f64, dt: f64) {
        if !(x.is_finite() && y.is_finite() && z.is_finite() && dt.is_finite() && dt > 0.0) {
            return;
        }
        let o = *self.origin.get_or_insert([x, y, z]);
        let (x, y, z) = (x - o[0], y - o[1], z - o[2]);
        self.w += dt;
        self.sy += dt * y;
        self.sz += dt * z;
        self.syy += dt * y * y;
        self.szz += dt * z * z;
        self.syz += dt * y * z;
        self.sx += dt * x;
        self.sxy += dt * x * y;
        self.sxz += dt * x * z;
    }

    /// Seconds of samples held.
    pub fn weight(&self) -> f64 {
        self.w
    }

    /// The fitted plane's x at (y, z); the samples' mean x while they do not span a plane (or
    /// reach less than `min_spread` m along y or z); `None` before the first sample.
    pub fn predict(&self, y: f64, z: f64, min_spread: f64) -> Option<f64> {
        let o = self.origin?;
        let w = self.w;
        let (my, mz, mx) = (self.sy / w, self.sz / w, self.sx / w);
        let sp = self.spread();
        match self.slopes() {
            Some([b, c]) if sp[0] >= min_spread && sp[1] >= min_spread => {
                Some(o[0] + mx + b * (y - o[1] - my) + c * (z - o[2] - mz))
            }
            _ => Some(o[0] + mx),
        }
    }

    /// Standard deviation of the samples' (y, z) about their mean, m: how far the fit reaches.
    pub fn spread(&self) -> [f64; 2] {
        if self.w <= 0.0 {
            return [0.0, 0.0];
        }
        let my = self.sy / self.w;
        let mz = self.sz / self.w;
        [
            libm::sqrt((self.syy / self.w - my * my).max(0.0)),
            libm::sqrt((self.szz / self.w - mz * mz).max(0.0)),
        ]
    }

    /// The slopes `(b, c)` = (dx/dy, dx/dz) of the fitted plane, or `None` while the samples
    /// do not span a plane.
    pub fn slopes(&self) -> Option<[f64; 2]> {
        if self.w <= 0.0 {
            return None;
        }
        let w = self.w;
        let (my, mz, mx) = (self.sy / w, self.sz / w, self.sx / w);
        // Centred second moments.
        let cyy = self.syy / w - my * my;
        let czz = self.szz / w - mz * mz;
        let cyz = self.syz / w - my * mz;
        let cxy = self.sxy / w - mx * my;
        let cxz = self.sxz / w - mx * mz;
        let det = cyy * czz - cyz * cyz;
        if !(det.is_finite() && det > 1e-6 * (cyy * czz).max(1e-30)) {
            return None;
        }
        let b = (cxy * czz - cxz * cyz) / det;
        let c = (cxz * cyy - cxy * cyz) / det;
        (b.is_finite() && c.is_finite()).then_some([b, c])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_statistics_do_not_depend_on_the_sample_rate() {
        // A square wave of +-1 around 2, sampled at 250 Hz and at 100 Hz with 8/12 ms jitter.
        let run = |dts: &[f64]| {
            let mut s = RunningStats::default();
            let mut t = 0.0;
            let mut k = 0;
            while t < 20.0 {
                let dt = dts[k % dts.len()];
                let x = if libm::fmod(t, 0.2) < 0.1 { 3.0 } else { 1.0 };
                s.push(x, dt, f64::INFINITY);
                t += dt;
                k += 1;
            }
            s
        };
        let a = run(&[0.004]);
        let b = run(&[0.008, 0.012]);
        assert!((a.mean() - 2.0).abs() < 0.02, "{}", a.mean());
        assert!((b.mean() - 2.0).abs() < 0.02, "{}", b.mean());
        assert!((a.sigma() - 1.0).abs() < 0.02, "{}", a.sigma());
        assert!((b.sigma() - 1.0).abs() < 0.02, "{}", b.sigma());
        assert!((a.weight() - b.weight()).abs() < 0.02);
    }

    #[test]
    fn forgetting_follows_a_change() {
        let mut s = RunningStats::default();
        for _ in 0..2500 {
            s.push(1.0, 0.004, 1.0);
        }
        for _ in 0..2500 {
            s.push(5.0, 0.004, 1.0);
        }
        assert!((s.mean() - 5.0).abs() < 1e-3, "{}", s.mean());
        // The effective weight of a 1 s time constant is about 1 s.
        assert!((s.weight() - 1.0).abs() < 0.01, "{}", s.weight());
    }

    #[test]
    fn median_of_the_recent_values() {
        let mut r = Recent::<5>::default();
        assert_eq!(r.median(), None);
        for x in [9.0, 1.0, 2.0, f64::NAN, 3.0, 100.0, 2.5] {
            r.push(x);
        }
        // The last five finite values: 1, 2, 3, 100, 2.5 (9 was dropped); 100 does not move it.
        assert_eq!(r.len(), 5);
        assert_eq!(r.median(), Some(2.5));
    }

    #[test]
    fn the_plane_fit_recovers_a_tilted_plate_through_noise() {
        // A plate 1 cm out, tilted 0.8 deg along y and -0.5 deg along z, sampled on a spiral
        // with 0.1 mm of depth noise (a fixed pseudo-random sequence).
        let (b, c) = (0.8_f64.to_radians().tan(), (-0.5_f64).to_radians().tan());
        let mut f = PlaneFit::default();
        assert_eq!(f.slopes(), None);
        let mut r: u64 = 0x9e37_79b9_7f4a_7c15;
        for i in 0..20_000 {
            let t = i as f64 * 0.004;
            let rad = 0.0005 * t;
            let (y, z) = (
                0.01 + rad * libm::cos(3.0 * t),
                -0.02 + rad * libm::sin(3.0 * t),
            );
            r ^= r << 13;
            r ^= r >> 7;
            r ^= r << 17;
            let noise = ((r >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.0002 * 3.46;
            f.push(0.01 + b * y + c * z + noise, y, z, 0.004);
        }
        let [fb, fc] = f.slopes().expect("a plane");
        assert!((fb - b).abs() < 5e-4 && (fc - c).abs() < 5e-4, "{fb} {fc}");
        assert!(f.spread()[0] > 0.005 && f.spread()[1] > 0.005);
        // Samples on a line do not span a plane.
        let mut g = PlaneFit::default();
        for i in 0..100 {
            g.push(0.0, i as f64 * 1e-4, 0.0, 0.004);
        }
        assert_eq!(g.slopes(), None);
    }
}
