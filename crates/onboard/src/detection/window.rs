//! Sliding-window minimum and maximum over the last N samples, allocation-free, amortised O(1)
//! per sample (monotonic queues in fixed arrays).

/// Running min and max of the last `len` pushed values (`len <= N`).
#[derive(Clone, Debug)]
pub struct SlidingExtrema<const N: usize> {
    len: usize,
    count: u64,
    // Monotonic queues of (sample index, value), stored as rings.
    max_q: [(u64, f64); N],
    max_head: usize,
    max_len: usize,
    min_q: [(u64, f64); N],
    min_head: usize,
    min_len: usize,
}

impl<const N: usize> SlidingExtrema<N> {
    /// A window of `len` samples (clamped to 1..=N).
    pub fn new(len: usize) -> Self {
        Self {
            len: len.clamp(1, N),
            count: 0,
            max_q: [(0, 0.0); N],
            max_head: 0,
            max_len: 0,
            min_q: [(0, 0.0); N],
            min_head: 0,
            min_len: 0,
        }
    }

    /// Empty the window.
    pub fn clear(&mut self) {
        *self = Self::new(self.len);
    }

    /// True once the window has seen `len` samples since the last clear.
    pub fn full(&self) -> bool {
        self.count >= self.len as u64
    }

    /// Push a sample; non-finite samples are ignored.
    pub fn push(&mut self, x: f64) {
        if !x.is_finite() {
            return;
        }
        let i = self.count;
        self.count += 1;
        let oldest = i.saturating_sub(self.len as u64 - 1);
        Self::push_q(
            &mut self.max_q,
            &mut self.max_head,
            &mut self.max_len,
            i,
            x,
            oldest,
            |a, b| a <= b,
        );
        Self::push_q(
            &mut self.min_q,
            &mut self.min_head,
            &mut self.min_len,
            i,
            x,
            oldest,
            |a, b| a >= b,
        );
    }

    fn push_q(
        q: &mut [(u64, f64); N],
        head: &mut usize,
        len: &mut usize,
        i: u64,
        x: f64,
        oldest: u64,
        dominated: impl Fn(f64, f64) -> bool,
    ) {
        // Drop expired entries from the front.
        while *len > 0 && q[*head].0 < oldest {
            *head = (*head + 1) % N;
            *len -= 1;
        }
        // Drop entries the new value dominates from the back.
        while *len > 0 {
            let back = (*head + *len - 1) % N;
            if dominated(q[back].1, x) {
                *len -= 1;
            } else {
                break;
            }
        }
        q[(*head + *len) % N] = (i, x);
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

    proptest! {
        #[test]
        fn matches_brute_force(values in proptest::collection::vec(-1e3f64..1e3, 1..300), len in 1usize..40) {
            let mut w = SlidingExtrema::<64>::new(len);
            for (k, &v) in values.iter().enumerate() {
                w.push(v);
                let lo = (k + 1).saturating_sub(len);
                let slice = &values[lo..=k];
                let mx = slice.iter().cloned().fold(f64::MIN, f64::max);
                let mn = slice.iter().cloned().fold(f64::MAX, f64::min);
                prop_assert_eq!(w.max(), mx);
                prop_assert_eq!(w.min(), mn);
            }
        }
    }
}
