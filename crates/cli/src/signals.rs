//! Signals the figures and the MCAP log share that a [`LogSample`] does not carry directly: they
//! are derived here, once, from the log and the configuration the flight was flown with.

use aeroscrew_onboard::MissionState;
use aeroscrew_sim::flight::LogSample;

/// The samples whose telemetry the onboard software computed in that control period.
///
/// Until the estimator has its first motion-capture fix (one mocap latency after the start), and
/// while it re-initialises after a non-finite estimate, the autopilot only holds the hover
/// command and leaves its telemetry as it was: such a sample carries no onboard signal (at the
/// start all zeros, even the time and the quaternion) and no time of its own. A fresh sample is
/// one whose onboard time moved on and whose attitude estimate is a rotation.
pub fn fresh(samples: &[LogSample]) -> impl Iterator<Item = &LogSample> {
    let mut last = f64::NEG_INFINITY;
    samples.iter().filter(move |s| {
        let q = s.onboard.q_wb;
        let ok = s.onboard.t > last && q.iter().map(|c| c * c).sum::<f64>() > 0.5;
        if ok {
            last = s.onboard.t;
        }
        ok
    })
}

/// Index of a state in [`MissionState::ALL`] (0 = trajectory tracking ... 5 = detaching), for
/// plotting the state as a number.
pub fn state_index(state: MissionState) -> u8 {
    MissionState::ALL
        .iter()
        .position(|s| *s == state)
        .unwrap_or(0) as u8
}

/// One stretch of time spent in one mission state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// The state.
    pub state: MissionState,
    /// First sample time, s.
    pub t0: f64,
    /// Time of the first sample of the next segment (or of the last sample), s.
    pub t1: f64,
}

/// The log cut into maximal runs of one state, in time order.
pub fn segments(samples: &[LogSample]) -> Vec<Segment> {
    let mut out: Vec<Segment> = Vec::new();
    for s in samples {
        let t = s.onboard.t;
        match out.last_mut() {
            Some(last) if last.state == s.state => last.t1 = t,
            Some(last) => {
                // Close the previous band where this one starts, so bands tile the time axis.
                last.t1 = t;
                out.push(Segment {
                    state: s.state,
                    t0: t,
                    t1: t,
                });
            }
            None => out.push(Segment {
                state: s.state,
                t0: t,
                t1: t,
            }),
        }
    }
    out
}

/// Time of the first sample in `state`, s.
pub fn first_entry(samples: &[LogSample], state: MissionState) -> Option<f64> {
    samples
        .iter()
        .find(|s| s.state == state)
        .map(|s| s.onboard.t)
}

/// Time of the last sample in `state`, s.
pub fn last_in(samples: &[LogSample], state: MissionState) -> Option<f64> {
    samples
        .iter()
        .rev()
        .find(|s| s.state == state)
        .map(|s| s.onboard.t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64, state: MissionState) -> LogSample {
        let mut s = LogSample {
            state,
            onboard: Default::default(),
            truth: Default::default(),
        };
        s.onboard.t = t;
        s
    }

    #[test]
    fn segments_tile_the_time_axis() {
        use MissionState::*;
        let log = [
            sample(0.0, TrajectoryTracking),
            sample(1.0, TrajectoryTracking),
            sample(2.0, Contact),
            sample(3.0, SearchPattern),
            sample(4.0, SearchPattern),
        ];
        let s = segments(&log);
        assert_eq!(s.len(), 3);
        assert_eq!((s[0].t0, s[0].t1), (0.0, 2.0));
        assert_eq!((s[1].t0, s[1].t1), (2.0, 3.0));
        assert_eq!((s[2].state, s[2].t0, s[2].t1), (SearchPattern, 3.0, 4.0));
        assert_eq!(first_entry(&log, SearchPattern), Some(3.0));
        assert_eq!(last_in(&log, TrajectoryTracking), Some(1.0));
    }

    #[test]
    fn stale_telemetry_is_not_fresh() {
        use MissionState::*;
        let mut log = vec![sample(0.0, TrajectoryTracking); 3];
        for t in [0.012, 0.016, 0.016, 0.020] {
            let mut s = sample(t, TrajectoryTracking);
            s.onboard.q_wb = [1.0, 0.0, 0.0, 0.0];
            log.push(s);
        }
        // Before the first fix: zero quaternion; then a period that repeated the last one.
        let t: Vec<f64> = fresh(&log).map(|s| s.onboard.t).collect();
        assert_eq!(t, [0.012, 0.016, 0.020]);
    }
}
