//! Sliding-window minimum and maximum over the last `window` seconds, allocation-free, amortised
//! O(1) per sample (monotonic queues in fixed arrays).
//!
//! The window is in time, not in samples: each sample is pushed with the interval since the one
//! before it, so a stream delivered with jitter (PX4's 100 Hz DDS stream of a 250 Hz IMU comes
//! 8 and 12 ms apart) or at another rate spans the same time. At a constant interval `dt` the
//! window holds exactly the last `round(window / dt)` samples, as a window of that many samples
//! would. Should more samples than the capacity `N` fall within the window (a faster stream than
//! the window was sized for), the oldest are dropped first: the window then spans less time,
//! and nothing is written out of bounds.

/// Running min and max of the samples of the last `window` seconds (at most `N` samples).
#[derive(Clone, Debug)]
pub struct SlidingExtrema<const N: usize> {
    window: f64,
    // Time covered since the last clear: the sum of the pushed intervals, s.
    covered: f64,
    pushed: bool,
    // Monotonic queues of (time stamp on the `covered` clock, value), stored as rings.
    max_q: [(f64, f64); N],
    max_head: usize,
    max_len: usize,
    min_q: [(f64, f64); N],
    min_head: usize,
    min_len: usize,
}

/// A window's length, s: `window` if it is finite and positive, else 0.
fn valid_window(window: f64) -> f64 {
    if window.is_finite() && window > 0.0 {
        window
    } else {
        0.0
    }
}

/// Relative tolerance on the window's length: sums of a constant interval carry rounding error.
const TOL: f64 = 1e-9;

impl<const N: usize> SlidingExtrema<N> {
    /// A window of `window` seconds (non-finite or negative: 0, the newest sample only).
    pub fn new(window: f64) -> Self {
        Self {
            window: valid_window(window),
            covered: 0.0,
            pushed: false,
            max_q: [(0.0, 0.0); N],
            max_head: 0,
            max_len: 0,
            min_q: [(0.0, 0.0); N],
            min_head: 0,
            min_len: 0,
        }
    }

    /// Change the window's length, s (non-finite or negative: 0). The samples kept stay; a
    /// shorter window lets the older ones go at the next push, a longer one keeps the ones
    /// pushed from now on longer.
    pub fn set_window(&mut self, window: f64) {
        self.window = valid_window(window);
    }

    /// The window's length, s.
    pub fn window(&self) -> f64 {
        self.window
    }

    /// Empty the window. The rings' entries are left as they are: only those between a queue's
    /// head and its length are ever read.
    pub fn clear(&mut self) {
        self.covered = 0.0;
        self.pushed = false;
        self.max_head = 0;
        self.max_len = 0;
        self.min_head = 0;
        self.min_len = 0;
    }

    /// `i % N` for `i < 2 N`.
    #[inline]
    fn wrap(i: usize) -> usize {
        if i >= N { i - N } else { i }
    }

    /// True once the samples pushed since the last clear cover the window (each sample covers
    /// the interval it was pushed with).
    pub fn full(&self) -> bool {
        self.pushed && self.covered >= self.window * (1.0 - TOL)
    }

    /// Push a sample taken `dt` s after the previous one (non-finite or negative `dt` counts as
    /// 0). A non-finite value is not kept, but its interval still passes.
    pub fn push(&mut self, x: f64, dt: f64) {
        let dt = if dt.is_finite() && dt > 0.0 { dt } else { 0.0 };
        self.covered += dt;
        self.pushed = true;
        let t = self.covered;
        // Entries a whole window old or older leave (at a constant interval: the one pushed
        // round(window / dt) samples ago).
        let window = self.window;
        let expired = |ti: f64| window == 0.0 || t - ti >= window * (1.0 - TOL);
        Self::expire(&self.max_q, &mut self.max_head, &mut self.max_len, &expired);
        Self::expire(&self.min_q, &mut self.min_head, &mut self.min_len, &expired);
        if !x.is_finite() {
            return;
        }
        Self::push_q(
            &mut self.max_q,
            &mut self.max_head,
            &mut self.max_len,
            t,
            x,
            |a, b| a <= b,
        );
        Self::push_q(
            &mut self.min_q,
            &mut self.min_head,
            &mut self.min_len,
            t,
            x,
            |a, b| a >= b,
        );
    }

    fn expire(
        q: &[(f64, f64); N],
        head: &mut usize,
        len: &mut usize,
        expired: &impl Fn(f64) -> bool,
    ) {
        while *len > 0 && expired(q[*head].0) {
            *head = Self::wrap(*head + 1);
            *len -= 1;
        }
    }

    fn push_q(
        q: &mut [(f64, f64); N],
        head: &mut usize,
        len: &mut usize,
        t: f64,
        x: f64,
        dominated: impl Fn(f64, f64) -> bool,
    ) {
        // Drop entries the new value dominates from the back.
        while *len > 0 {
            let back = Self::wrap(*head + *len - 1);
            if dominated(q[back].1, x) {
                *len -= 1;
            } else {
                break;
            }
        }
        // Full: the oldest goes (more samples in the window than it was sized for).
        if *len == N {
            *head = Self::wrap(*head + 1);
            *len -= 1;
        }
        q[Self::wrap(*head + *len)] = (t, x);
        *len += 1;
    }

    /// Maximum over the window (0 when empty).
    pub fn max(&self) -> f64 {
        if self.max_len == 0 {
            0.0
        } else {
            self.max_q[self.max_head].1
        }
    }

    /// Minimum over the window (0 when empty).
    pub fn min(&self) -> f64 {
        if self.min_len == 0 {
            0.0
        } else {
            self.min_q[self.min_head].1
        }
    }

    /// max - min over the window.
    pub fn spread(&self) -> f64 {
        self.max() - self.min()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::vec::Vec;

    /// A window lengthened keeps its samples and spans the new length from then on; shortened,
    /// it lets the older samples go at the next push.
    #[test]
    fn the_window_can_be_lengthened_and_shortened() {
        let mut w = SlidingExtrema::<64>::new(0.1);
        for k in 0..10 {
            w.push(k as f64, 0.01);
        }
        assert_eq!((w.min(), w.max()), (0.0, 9.0));
        w.push(10.0, 0.01);
        assert_eq!(w.min(), 1.0);
        w.set_window(0.3);
        assert_eq!(w.window(), 0.3);
        for k in 11..40 {
            w.push(k as f64, 0.01);
        }
        // 30 samples of 10 ms in 0.3 s: 10 to 39.
        assert_eq!((w.min(), w.max()), (10.0, 39.0));
        w.set_window(0.05);
        w.push(40.0, 0.01);
        assert_eq!((w.min(), w.max()), (36.0, 40.0));
        w.set_window(f64::NAN);
        assert_eq!(w.window(), 0.0);
    }

    proptest! {
        #[test]
        fn matches_brute_force(values in proptest::collection::vec(-1e3f64..1e3, 1..300), len in 1usize..40) {
            // A constant interval: the window holds the last `len` samples.
            let mut w = SlidingExtrema::<64>::new(len as f64 * 0.004);
            for (k, &v) in values.iter().enumerate() {
                w.push(v, 0.004);
                prop_assert_eq!(w.full(), k + 1 >= len);
                let lo = (k + 1).saturating_sub(len);
                let slice = &values[lo..=k];
                let mx = slice.iter().cloned().fold(f64::MIN, f64::max);
                let mn = slice.iter().cloned().fold(f64::MAX, f64::min);
                prop_assert_eq!(w.max(), mx);
                prop_assert_eq!(w.min(), mn);
            }
        }

        #[test]
        fn matches_brute_force_in_time_under_jitter(
            samples in proptest::collection::vec((-1e3f64..1e3, prop_oneof![Just(0.008), Just(0.012), 0.0..0.03f64]), 1..300),
            window in 0.01..0.6f64,
        ) {
            let mut w = SlidingExtrema::<512>::new(window);
            let mut t = 0.0;
            let mut kept: Vec<(f64, f64)> = Vec::new();
            for &(v, dt) in &samples {
                w.push(v, dt);
                t += dt;
                kept.push((t, v));
                // Brute force: the samples less than a window old (a hair of tolerance for the
                // rounding of the sums).
                let inside: Vec<f64> = kept
                    .iter()
                    .filter(|(ti, _)| t - ti < window * (1.0 - 1e-9))
                    .map(|(_, x)| *x)
                    .collect();
                let mx = inside.iter().copied().fold(v, f64::max);
                let mn = inside.iter().copied().fold(v, f64::min);
                prop_assert_eq!(w.max(), mx);
                prop_assert_eq!(w.min(), mn);
                prop_assert_eq!(w.full(), t >= window * (1.0 - 1e-9));
            }
        }
    }

    #[test]
    fn a_stream_faster_than_the_capacity_keeps_the_newest_samples() {
        // 8 slots, a window of 1 s, samples every 10 ms: only the last 8 count.
        let mut w = SlidingExtrema::<8>::new(1.0);
        for k in 0..100 {
            w.push(k as f64, 0.01);
        }
        assert_eq!((w.min(), w.max()), (92.0, 99.0));
    }
}
