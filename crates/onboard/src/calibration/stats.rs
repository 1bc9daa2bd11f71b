//! Running statistics weighted by time (every sample counts for its own dt, s), so that a window
//! or a filter means the same at 100 Hz with jitter as at 250 Hz. Allocation-free.

/// Time-weighted running mean and variance, forgetting with time constant `tau` (s; infinite:
/// cumulative). West's weighted incremental algorithm with exponential forgetting.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RunningStats {
    weight: f64,
    mean: f64,
    m2: f64,
}

impl RunningStats {
    /// Add sample `x` held for `dt` s; forget with time constant `tau` s. A non-finite sample or
    /// a non-positive `dt` is ignored.
    pub fn push(&mut self, x: f64, dt: f64, tau: f64) {
        if !(x.is_finite() && dt > 0.0 && dt.is_finite()) {
            return;
        }
        if tau.is_finite() && tau > 0.0 {
            let k = libm::exp(-dt / tau);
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
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LowPass {
    value: f64,
    started: bool,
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
                1.0 - libm::exp(-dt / tau)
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
}
