//! Bayesian coverage search (Koopman's search theory, Stone's optimal allocation): a map of the
//! probability that the hole is in each cell, updated with the negative evidence of every pass
//! the tip has truly made, and a planner that sends the tip where the most probability per
//! second is to be gained.
//!
//! The map is a fixed grid of [`GRID`] x [`GRID`] cells over the prior's extent, bounded by the
//! plate's hard stops (where the tip's centre can go). It starts as the prior (cell mass = density
//! times cell area) and is never renormalised: a cell's value is the prior probability that the
//! hole is there *and* has not been passed, so the sum is the probability that the hole is still
//! to be found.
//!
//! Negative evidence, from the *estimated* TCP track only (never the truth, never the reference):
//! - the tip drops into the bore only if it crosses it within the capture radius `c` (Sec. VI-A:
//!   +-1 mm) and slowly enough to sink in while over it: it needs `sink_time` to sink the catch
//!   depth, so at speed `v` the chord `2 sqrt(c^2 - d^2)` must be at least `v sink_time`: the swath
//!   half-width is `w(v) = sqrt(c^2 - (v sink_time / 2)^2)`, less `track_margin` for the
//!   estimate's error. A stretch driven faster than `max_cover_speed` (a stick-slip burst) covers
//!   nothing;
//! - a stretch counts only once the tip has moved on `confirm_distance` beyond it in sliding
//!   contact: had it been caught there it would have stopped. A stretch still pending when the
//!   search stops (a hole test, a lost contact) is dropped, never credited;
//! - each cell whose centre lies in a stretch's swath (projected inside the stretch, so that
//!   consecutive stretches tile the track) is multiplied by `1 - detection_probability`.
//!
//! Planning, in three phases, each time the reference reaches the end of its leg:
//! - first, if `centre_rays` > 0 (default 3, measured in [`CoverageParams::centre_rays`]), the
//!   disc inside the spiral's start, by diameters through the expected position (a star:
//!   straight passes rather than a tight circle, which would make the tip look blocked to the
//!   hole detector), so that a hole where it was expected is found at once;
//! - then an Archimedean spiral out from the expected position, whose turns are
//!   `pitch_factor` swath widths apart: the densest part of any prior that falls off with the
//!   distance first, without gaps. A stretch of the spiral whose swath already holds less than a
//!   quarter of the prior's mass there (searched before, or beyond a hard stop) is skipped. Near the
//!   centre the reference slows to `max_turn_rate` times the radius, below the lateral loop's
//!   natural frequency;
//! - once the spiral has passed the prior's extent, gap filling: straight legs of `leg_length` in
//!   `headings` directions, and a transit to the densest cell of each block of the map, are scored
//!   by expected probability found per second (swath gain over the leg time, a turn costing
//!   `turn_cost` s per radian, a transit its travel time); the best is taken. The swath of the
//!   legs planned but not yet confirmed on the map is left out of the gain, so the planner does
//!   not double back over the stretch the tip is still on.
//!
//! Any phase but the centre star is interrupted by a near miss ([`CoverageSearch::feel`]): where
//! the tip crosses the bore without being caught it loses its support and strikes the far rim,
//! and the estimated normal force dips; the search then drives two slow passes to either side of
//! the track there (`recheck_*`) and goes on as planned. The capture swath is narrower than the
//! bore (the tip must sink before it reaches the far rim); the near miss is felt across the
//! bore's whole width, so the recheck catches holes the pass went over too fast or too far out.
//!
//! The reference waits while it is more than `max_lead` ahead of the tip (a held tip is not left
//! behind by its own path).
//!
//! Everything is fixed-size (`no_std`, no allocation). A planning step reads at most a few
//! thousand cells; the map update a few dozen per control period.

use super::prior::HolePrior;
use super::search::{PatternPoint, PlateBounds};
use serde::{Deserialize, Serialize};

/// Cells per side of the coverage map.
pub const GRID: usize = 96;
/// Cells per side of a planning block (transit targets).
const BLOCK: usize = 6;
/// Planning blocks per side of the map.
const BLOCKS: usize = GRID.div_ceil(BLOCK);
/// Pending (unconfirmed) track stretches.
const PENDING: usize = 48;
/// Planned legs remembered as not yet on the map.
const RECENT: usize = 6;

/// Places rechecked after a near miss that are remembered, so the recheck's own passes over the
/// rim do not send it back again.
const CHECKED: usize = 8;

/// Time constant of the normal force's recent level for the near-miss detector, s.
const NEAR_MISS_LEVEL_S: f64 = 0.2;

/// Sliding time before the near-miss detector listens (the force settling after the search's
/// push is applied), s.
const NEAR_MISS_SETTLE_S: f64 = 0.5;

/// Parameters of the coverage search (`[search.coverage]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CoverageParams {
    /// Reference speed along the legs, m/s. Default 0.025: below the speed of fastest coverage
    /// `2 w(v) v` of the capture model (about 4 cm/s), with room below `max_cover_speed` for the
    /// tip's tracking error. Measured on the current defaults in 1000-flight campaigns (default
    /// world, uniform prior), success on seeds 1 / 5: 2.25 cm/s 94.9 / 93.4 %, 2.5 cm/s
    /// 95.0 / 95.2 %, 2.75 cm/s 94.1 / 96.1 %, 3 cm/s 96.1 / 95.8 %, 3.25 cm/s 95.2 / 95.1 %,
    /// 3.5 cm/s 94.2 / 94.2 %; on seeds 9 / 13, not looked at before, 2.5 cm/s 95.4 / 93.9 %
    /// and 3 cm/s 94.5 / 95.4 %. Flat from 2.5 to 3.25 cm/s within the +-0.7 % of 1000
    /// flights; 3 cm/s searches 2-3 s faster at the median (36.2-36.9 s against 38.1-39.7 s)
    /// but gave 48.5 % against 49.8 % in the randomized worlds (400 flights, seed 2001), so
    /// 2.5 cm/s stays.
    pub speed: f64,
    /// Radius around the hole's axis within which the tip drops in: the hole's radial
    /// clearance (the bore's radius less the tip's), m. A mission input, read off the drawing
    /// of the hole and the screw; the search's speeds follow it
    /// ([`CoverageParams::for_clearance`]). Sec. VI-A: about 1 mm. In a randomized campaign
    /// that draws `wall.hole_clearance`, it is set to the drawn clearance (the hole's drawing).
    pub capture_radius: f64,
    /// Time the pushed tip needs to sink to the catch depth over the bore, s, at the
    /// [`REFERENCE_CATCH_DEPTH`]. Default 0.038: falling 0.26 mm under the 2 N push on 5.25 kg,
    /// `sqrt(2 h m / F)`. For another `catch_depth` it is flown scaled by
    /// `sqrt(catch_depth / REFERENCE_CATCH_DEPTH)`, as that fall under a constant push
    /// ([`CoverageParams::for_clearance`]).
    pub sink_time: f64,
    /// Depth the tip must sink below the plate's surface over the bore before the bore wall
    /// holds it, m: the screw tip's edge radius or chamfer, with the hole's edge break if it
    /// has one. A mission input, read off the drawings of the screw and the hole, as
    /// `capture_radius`; the search's speeds follow it ([`CoverageParams::for_clearance`]).
    /// Default 0.3 mm (the default screw's edge radius, `wall.catch_depth`). In a randomized
    /// campaign that draws `wall.catch_depth`, it is set to the drawn depth (the screw's drawing).
    pub catch_depth: f64,
    /// Error of the estimated TCP track, m: a cell's credit falls linearly from
    /// `detection_probability` at `w - track_margin` from the track to 0 at `w + track_margin`.
    /// Default 0.3 mm (measured in flight: median 0.28 mm, p90 0.5 mm between the estimated and
    /// the true TCP while searching).
    pub track_margin: f64,
    /// Probability that a pass inside the credited swath would have caught the hole. Default 0.9.
    pub detection_probability: f64,
    /// Estimated tip speed above which a stretch covers nothing (a stick-slip burst), m/s.
    /// Default 0.045.
    pub max_cover_speed: f64,
    /// Track decimation: a stretch ends when the tip has moved this far, m. Default 0.3 mm.
    pub track_step: f64,
    /// The tip must slide on this far beyond a stretch before the stretch counts, m. Default 2 mm.
    pub confirm_distance: f64,
    /// Spacing of the spiral's turns as a fraction of the swath width `2 w(speed)`. Default 0.9.
    pub pitch_factor: f64,
    /// Radius where the spiral starts, m. Default 3 mm: a smaller start made the tip look blocked
    /// to the hole detector (100 flights: 1.2 failed hole tests per flight at 2 mm, 0.1 at 3 mm).
    /// The disc inside is searched first by the centre star (`centre_rays`).
    pub spiral_start: f64,
    /// Diameters of the centre star, driven before the spiral, each `2 spiral_start` long, evenly
    /// turned: 3 diameters 60 degrees apart cover, with the swath of about 0.9 mm each side, the
    /// disc within about 1.8 mm of the centre, and the spiral's first turn the ring beyond.
    /// Default 3. Measured in 1000 flights (uniform prior, seed 1): with the paper's soft
    /// attitude gains in the search the tip stuck at the star's corners (1.08 rejected hole tests
    /// per flight at 1 cm/s, 77.1 % success against 77.4 % without the star); with the stiffer
    /// `control.kp_attitude_sliding` it follows the star (0.006 per flight at 2 cm/s) and the
    /// star costs little: 87.0 % success, median search 48.4 s over all flights, against 87.4 %
    /// and 47.0 s without it. It is kept for the hole at the expected position, which the spiral
    /// alone leaves to the gap filling (`--hole 0,0 --seed 1`: found in 1.9 s with the star, not
    /// within the 120 s limit without it). With the 2.5 N `mission.search_contact_force` and
    /// the 8 x sliding gains (1000 flights): 91.0 % with 3 diameters, 89.1 % with 4, 90.2 % with
    /// 5, 91.1 % with 6.
    pub centre_rays: u32,
    /// Reference speed on the centre star, m/s. Default 0.02 (200 flights with the sliding
    /// gains: 89.0 % success and 0.005 rejected hole tests per flight at 2 cm/s, 86.5 % and 0.145
    /// at 1 cm/s, where the slow tip looks blocked to the hole detector; with the soft gains, at
    /// 2.5 cm/s the tip cut across the star's corners).
    pub centre_speed: f64,
    /// Largest angular rate round the spiral's centre, rad/s: near the centre the reference
    /// slows to `max_turn_rate * r`. The lateral loop (150 N/m on 5.25 kg) has its
    /// natural frequency near 5.3 rad/s; a spiral turn of 5 mm at 3 cm/s (6 rad/s) swung the
    /// tip out to twice the reference's radius (measured), leaving the turns far from where
    /// they were planned. Default 3 (100 flights: 70 % success at 4 rad/s, 90 % at 3 rad/s).
    pub max_turn_rate: f64,
    /// Length of a planned leg, m. Default 4 mm.
    pub leg_length: f64,
    /// Directions tried at each plan. Default 24.
    pub headings: u32,
    /// Time a change of direction costs, s/rad. Default 0.15 (the tip lags the reference round a
    /// corner and sticks where it slows down).
    pub turn_cost: f64,
    /// Largest lead of the reference over the estimated tip, m. Default 4 mm.
    pub max_lead: f64,
    /// The raised border stops the tip's centre this far inside the plate edge, m. Default
    /// 8.5 mm: the radius of the M20 bolt's flat tip (the vehicle's own tool).
    pub stop_inset: f64,
    /// Drop of the estimated normal contact force below its recent level that marks a near miss,
    /// N; 0 turns the recheck off. Where the tip crosses the bore without being caught it loses
    /// its support for the ~30 ms it sinks, then strikes the far rim: the wrench estimate's
    /// normal force dips by about 0.6 N (a straight pass 0.8 mm beside the hole at 2.5 cm/s,
    /// against +-0.05 N of noise on the plate). The hole then lies within the bore's radius of
    /// the track there, and the search goes back over that spot (`recheck_*`). Default 0.3.
    /// Measured in 1000-flight campaigns (seed 1, uniform prior; recheck at 1.5 cm/s): 91.0 %
    /// success without the recheck, 92.5 % at 0.1 N (false alarms), 95.0 % at 0.15 N, 95.8 % at
    /// 0.2 N, 95.5 % at 0.3 N, 94.9 % at 0.4 N, 93.6 % at 0.6 N; with 1 cm/s rechecks 96.3 % at
    /// 0.2 N and 96.2 % at 0.3 N, kept for its margin over the force estimate's noise.
    pub near_miss_drop: f64,
    /// Reference speed of the recheck passes, m/s. Default 0.01: the closed-loop swath is 0.9 mm
    /// each side at 1.5 cm/s against 0.7 mm at the search's 2.5 cm/s, wider still slower (1000
    /// flights at a 0.4 N drop: 94.9 % at 1.5 cm/s, 95.6 % at 1 cm/s).
    pub recheck_speed: f64,
    /// Length of each recheck pass, centred on where the near miss was felt, m. Default 4 mm
    /// (6 mm: 95.4 % against 94.9 %, at a 0.4 N drop and 1.5 cm/s).
    pub recheck_length: f64,
    /// Offset of the two recheck passes to either side of the track, m. Default 0.4 mm: with the
    /// 0.9 mm swath at `recheck_speed` they cover 1.3 mm each side of the track, beyond the
    /// bore's 1 mm radius (0.5 mm: 94.7 % against 94.9 %, at a 0.4 N drop and 1.5 cm/s).
    pub recheck_offset: f64,
}

impl Default for CoverageParams {
    fn default() -> Self {
        Self {
            speed: 0.025,
            capture_radius: 0.001,
            sink_time: 0.038,
            catch_depth: REFERENCE_CATCH_DEPTH,
            track_margin: 3e-4,
            detection_probability: 0.9,
            max_cover_speed: 0.045,
            track_step: 3e-4,
            confirm_distance: 0.002,
            pitch_factor: 0.9,
            spiral_start: 0.003,
            centre_rays: 3,
            centre_speed: 0.02,
            max_turn_rate: 3.0,
            leg_length: 0.004,
            headings: 24,
            turn_cost: 0.15,
            max_lead: 0.004,
            stop_inset: 0.0085,
            near_miss_drop: 0.3,
            recheck_speed: 0.01,
            recheck_length: 0.004,
            recheck_offset: 0.0004,
        }
    }
}

/// The hole clearance the coverage search's speeds and recheck offset were measured at, m
/// (Sec. VI-A: about 1 mm; the campaigns in the doc comments of [`CoverageParams`]).
pub const REFERENCE_CLEARANCE: f64 = 0.001;

/// The catch depth the coverage search's speeds and `sink_time` were measured at, m (the default
/// world's `wall.catch_depth`, 0.3 mm).
pub const REFERENCE_CATCH_DEPTH: f64 = 3e-4;

impl CoverageParams {
    /// The parameters flown for the hole's clearance `capture_radius` and the tip's
    /// `catch_depth` (mission inputs, read off the drawings). The speeds (`speed`,
    /// `centre_speed`, `recheck_speed`, `max_cover_speed`), `sink_time` and `recheck_offset`
    /// are measured at [`REFERENCE_CLEARANCE`] and [`REFERENCE_CATCH_DEPTH`].
    ///
    /// A deeper catch takes longer to sink into: `sink_time` is scaled by `sqrt(h / h_ref)`
    /// (the fall under a constant push, `sqrt(2 h m / F)`). The capture model's swath rate
    /// `2 w(v) v`, `w(v) = sqrt(c^2 - (v t_sink / 2)^2)` ([`Self::half_width`]), is largest at
    /// `v* = sqrt(2) c / t_sink`, where `w = c / sqrt(2)`: 3.7 cm/s at the reference, above the
    /// measured 2.5 cm/s, which the lateral loop's tracking and the stick-slip hold (`speed`'s
    /// doc comment). A tighter hole or a deeper catch brings `v*` down: the speeds are scaled by
    /// `s = min(1, v* / speed)` ([`Self::speed_scale`]), so the search flies the measured
    /// speeds, or the capture model's fastest coverage where that is slower (at 0.4 mm 1.49
    /// cm/s, at 0.55 mm 2.05 cm/s; at a 0.55 mm catch and 1 mm the measured 2.5 cm/s, `v*` 2.75
    /// cm/s). Measured against the law before it, `s = (c / c_ref) / sqrt(h / h_ref)` (which
    /// kept the reference's swath as a fraction of the clearance, and covered the plate with the
    /// square of the clearance: 0.5 mm at 1.25 cm/s), 200 flights each, the clearance drawn
    /// uniformly over a range (`wall.hole_clearance`, the mission's `capture_radius` set to it;
    /// seed 4001; the 120 s limit), success with the old law's speeds times 1 / 1.25 / 1.5 /
    /// 1.75: 0.4-0.5 mm 21.6 / 27.0 / 28.8 / 21.6 %, 0.5-0.6 mm 42.7 / 53.9 / 55.1 / 48.3 %;
    /// times 1 / 1.25 / 1.5: 0.6-0.7 mm 62.2 / 77.5 / 80.2 %, 0.7-0.8 mm 86.5 / 94.4 / 93.3 %;
    /// times 1 / 1.2: 0.8-0.9 mm 91.9 / 97.3 %; a 0.55 mm catch at 1 mm (seed 11) 94.5 % at
    /// the old law's 1.85 cm/s, 98.5 % at 2.5 cm/s. `v*` is 1.49 times the old law's speed,
    /// the best of the factors in every range. The old law was measured before the set-downs
    /// after a near miss (`SetDownParams`): since they catch the hole, the sliding pass has to
    /// feel the bore (a near miss) more than catch it, and feels more plate per second faster.
    /// `recheck_offset` is a place on the plate, not a speed: it scales with the clearance
    /// alone ([`Self::clearance_scale`]). For a wider hole or a shallower catch the speeds stay
    /// as measured.
    pub fn for_clearance(&self) -> Self {
        let depth = self.depth_scale();
        let sink_time = self.sink_time * depth;
        let s = self.speed_scale();
        let c = self.clearance_scale();
        Self {
            speed: self.speed * s,
            centre_speed: self.centre_speed * s,
            recheck_speed: self.recheck_speed * s,
            max_cover_speed: self.max_cover_speed * s,
            recheck_offset: self.recheck_offset * c,
            sink_time,
            ..*self
        }
    }

    /// The clearance over [`REFERENCE_CLEARANCE`], at most 1 (1 for a value that is not a
    /// positive clearance): the scale of `recheck_offset` in [`Self::for_clearance`].
    pub fn clearance_scale(&self) -> f64 {
        let s = (self.capture_radius / REFERENCE_CLEARANCE).min(1.0);
        if s > 0.0 { s } else { 1.0 }
    }

    /// `sqrt(catch_depth / REFERENCE_CATCH_DEPTH)`: the scale of `sink_time` (1 for a value
    /// that is not a positive depth).
    fn depth_scale(&self) -> f64 {
        let r = self.catch_depth / REFERENCE_CATCH_DEPTH;
        if r > 0.0 && r.is_finite() {
            libm::sqrt(r)
        } else {
            1.0
        }
    }

    /// The scale of the speeds in [`Self::for_clearance`]: `v* / speed`, at most 1, with the
    /// capture model's fastest coverage `v* = sqrt(2) c / (sink_time sqrt(h / h_ref))`; `(c /
    /// c_ref) / sqrt(h / h_ref)` where `speed` is above the reference's `v*` (a configured speed
    /// beyond the fastest coverage keeps the old law). 1 at the reference clearance and depth and
    /// beyond them.
    pub fn speed_scale(&self) -> f64 {
        let c = self.capture_radius / REFERENCE_CLEARANCE;
        let c = if c > 0.0 { c } else { 1.0 };
        let fastest =
            core::f64::consts::SQRT_2 * REFERENCE_CLEARANCE / (self.sink_time * self.speed);
        let k = if fastest > 1.0 { fastest } else { 1.0 };
        (c * k / self.depth_scale()).min(1.0)
    }

    /// Swath half-width of a stretch driven at `speed` by the capture model, m (0: covers
    /// nothing).
    pub fn half_width(&self, speed: f64) -> f64 {
        if !(speed <= self.max_cover_speed) {
            return 0.0;
        }
        let half_chord = 0.5 * speed * self.sink_time;
        let c2 = self.capture_radius * self.capture_radius - half_chord * half_chord;
        if c2 <= 0.0 {
            return 0.0;
        }
        libm::sqrt(c2)
    }

    /// Whether the values can be flown (for [`crate::OnboardParams::validate`]).
    pub fn check(&self) -> Result<(), &'static str> {
        let pos = |x: f64| x.is_finite() && x > 0.0;
        if !(pos(self.speed) && self.speed <= 0.2) {
            return Err("search.coverage.speed");
        }
        if !(pos(self.capture_radius) && self.capture_radius < 0.01) {
            return Err("search.coverage.capture_radius");
        }
        if !(self.sink_time.is_finite() && self.sink_time >= 0.0) {
            return Err("search.coverage.sink_time");
        }
        if !(pos(self.catch_depth) && self.catch_depth < 0.01) {
            return Err("search.coverage.catch_depth");
        }
        if !(self.track_margin.is_finite() && self.track_margin >= 0.0) {
            return Err("search.coverage.track_margin");
        }
        if !(self.detection_probability > 0.0 && self.detection_probability <= 1.0) {
            return Err("search.coverage.detection_probability");
        }
        if !pos(self.max_cover_speed) {
            return Err("search.coverage.max_cover_speed");
        }
        if !(pos(self.track_step) && self.track_step < 0.01) {
            return Err("search.coverage.track_step");
        }
        if !(self.confirm_distance.is_finite() && self.confirm_distance >= 0.0) {
            return Err("search.coverage.confirm_distance");
        }
        if !(pos(self.pitch_factor) && self.pitch_factor <= 2.0) {
            return Err("search.coverage.pitch_factor");
        }
        if !(self.spiral_start.is_finite() && (0.0..0.05).contains(&self.spiral_start)) {
            return Err("search.coverage.spiral_start");
        }
        if !(pos(self.centre_speed) && self.centre_speed <= 0.2) {
            return Err("search.coverage.centre_speed");
        }
        if self.centre_rays > 12 {
            return Err("search.coverage.centre_rays");
        }
        if !pos(self.max_turn_rate) {
            return Err("search.coverage.max_turn_rate");
        }
        if !(pos(self.leg_length) && self.leg_length < 0.1) {
            return Err("search.coverage.leg_length");
        }
        if self.headings < 4 || self.headings > 64 {
            return Err("search.coverage.headings");
        }
        if !(self.turn_cost.is_finite() && self.turn_cost >= 0.0) {
            return Err("search.coverage.turn_cost");
        }
        if !pos(self.max_lead) {
            return Err("search.coverage.max_lead");
        }
        if !(self.stop_inset.is_finite() && self.stop_inset >= 0.0) {
            return Err("search.coverage.stop_inset");
        }
        if !(self.near_miss_drop.is_finite() && (0.0..=10.0).contains(&self.near_miss_drop)) {
            return Err("search.coverage.near_miss_drop");
        }
        if !(pos(self.recheck_speed) && self.recheck_speed <= 0.2) {
            return Err("search.coverage.recheck_speed");
        }
        if !(pos(self.recheck_length) && self.recheck_length < 0.05) {
            return Err("search.coverage.recheck_length");
        }
        if !(self.recheck_offset.is_finite() && (0.0..0.005).contains(&self.recheck_offset)) {
            return Err("search.coverage.recheck_offset");
        }
        Ok(())
    }
}

/// The probability map over the hole's position, in H (y, z).
#[derive(Clone, Debug)]
pub struct CoverageMap {
    origin: [f64; 2],
    cell: f64,
    n: [usize; 2],
    q: [f32; GRID * GRID],
    prior_total: f64,
    lo: [f64; 2],
    hi: [f64; 2],
    /// Each planning block's [`CoverageMap::block`], kept until a sweep touches the block (the
    /// planner reads every block at every plan of the gap filling; a sweep changes a few).
    blocks: [(f64, [f64; 2]); BLOCKS * BLOCKS],
    block_fresh: [bool; BLOCKS * BLOCKS],
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

fn norm(a: [f64; 2]) -> f64 {
    libm::hypot(a[0], a[1])
}

fn wrap_pi(a: f64) -> f64 {
    let t = core::f64::consts::TAU;
    let mut x = libm::fmod(a + core::f64::consts::PI, t);
    if x < 0.0 {
        x += t;
    }
    x - core::f64::consts::PI
}

impl CoverageMap {
    /// The prior on a grid over its extent, within `stops` (where the tip's centre can go, H).
    pub fn new(prior: &HolePrior, stops: PlateBounds) -> Self {
        let e = prior.extent();
        let lo = [(-e).max(stops.y_min), (-e).max(stops.z_min)];
        let hi = [e.min(stops.y_max), e.min(stops.z_max)];
        let w = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-6);
        let cell = w / GRID as f64;
        let n = [
            (libm::ceil((hi[0] - lo[0]).max(0.0) / cell) as usize).clamp(1, GRID),
            (libm::ceil((hi[1] - lo[1]).max(0.0) / cell) as usize).clamp(1, GRID),
        ];
        let mut m = Self {
            origin: lo,
            cell,
            n,
            q: [0.0; GRID * GRID],
            prior_total: 0.0,
            lo,
            hi,
            blocks: [(0.0, [0.0; 2]); BLOCKS * BLOCKS],
            block_fresh: [false; BLOCKS * BLOCKS],
        };
        let mut total = 0.0;
        for j in 0..n[1] {
            for i in 0..n[0] {
                let c = m.centre(i, j);
                let inside = c[0] <= hi[0] && c[1] <= hi[1];
                let v = if inside {
                    prior.density(c) * cell * cell
                } else {
                    0.0
                };
                m.q[j * GRID + i] = v as f32;
                total += v;
            }
        }
        m.prior_total = total;
        m
    }

    /// Centre of cell (i, j) in H, m.
    pub fn centre(&self, i: usize, j: usize) -> [f64; 2] {
        [
            self.origin[0] + (i as f64 + 0.5) * self.cell,
            self.origin[1] + (j as f64 + 0.5) * self.cell,
        ]
    }

    /// Cell size, m.
    pub fn cell(&self) -> f64 {
        self.cell
    }

    /// Cells in use along y and z.
    pub fn size(&self) -> [usize; 2] {
        self.n
    }

    /// Lower corner of cell (0, 0) in H, m.
    pub fn origin(&self) -> [f64; 2] {
        self.origin
    }

    /// The box the map covers (prior extent within the hard stops): (low, high) corners in H, m.
    pub fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        (self.lo, self.hi)
    }

    /// Probability that the hole is in cell (i, j) and has not been passed.
    pub fn mass(&self, i: usize, j: usize) -> f64 {
        if i < self.n[0] && j < self.n[1] {
            self.q[j * GRID + i] as f64
        } else {
            0.0
        }
    }

    /// The map's prior mass (the part of the prior inside the map: 1 less the tail beyond it).
    pub fn prior_total(&self) -> f64 {
        self.prior_total
    }

    /// Probability that the hole is on the map and not yet passed (sum of the cells).
    pub fn remaining(&self) -> f64 {
        let mut s = 0.0;
        for j in 0..self.n[1] {
            for i in 0..self.n[0] {
                s += self.q[j * GRID + i] as f64;
            }
        }
        s
    }

    /// Cell index range [lo, hi) of the box around segment a-b widened by `w`.
    fn range(&self, a: [f64; 2], b: [f64; 2], w: f64) -> ([usize; 2], [usize; 2]) {
        let mut lo = [0usize; 2];
        let mut hi = [0usize; 2];
        for k in 0..2 {
            let mn = a[k].min(b[k]) - w - self.origin[k];
            let mx = a[k].max(b[k]) + w - self.origin[k];
            lo[k] = (libm::floor(mn / self.cell).max(0.0) as usize).min(self.n[k]);
            hi[k] = ((libm::floor(mx / self.cell) + 1.0).max(0.0) as usize).min(self.n[k]);
        }
        (lo, hi)
    }

    /// Whether `c` lies in the swath of segment a-b (direction `u`, length `len`) of half-width `w`:
    /// projected inside [0, len) and within `w` of the line.
    fn in_swath(c: [f64; 2], a: [f64; 2], u: [f64; 2], len: f64, w: f64) -> bool {
        let d = sub(c, a);
        let t = d[0] * u[0] + d[1] * u[1];
        let n = d[0] * u[1] - d[1] * u[0];
        (0.0..len).contains(&t) && n.abs() < w
    }

    /// Negative evidence of a stretch a-b passed with swath half-width `w`: every cell within
    /// `w - margin` of it is multiplied by `1 - p_detect`, cells out to `w + margin` by less.
    pub fn sweep(&mut self, a: [f64; 2], b: [f64; 2], w: f64, margin: f64, p_detect: f64) {
        let len = norm(sub(b, a));
        if !(len > 0.0 && w > 0.0) {
            return;
        }
        let u = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
        let pd = p_detect.clamp(0.0, 1.0);
        let m = margin.max(0.0);
        let outer = w + m;
        let (lo, hi) = self.range(a, b, outer);
        if lo[0] < hi[0] && lo[1] < hi[1] {
            for bj in lo[1] / BLOCK..=(hi[1] - 1) / BLOCK {
                for bi in lo[0] / BLOCK..=(hi[0] - 1) / BLOCK {
                    self.block_fresh[bj * BLOCKS + bi] = false;
                }
            }
        }
        for j in lo[1]..hi[1] {
            for i in lo[0]..hi[0] {
                let d = sub(self.centre(i, j), a);
                let t = d[0] * u[0] + d[1] * u[1];
                let off = (d[0] * u[1] - d[1] * u[0]).abs();
                if !(0.0..len).contains(&t) || off >= outer {
                    continue;
                }
                // Credit falls off across the band where the estimate's error blurs the edge.
                let frac = if m > 0.0 {
                    ((outer - off) / (2.0 * m)).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                self.q[j * GRID + i] *= (1.0 - pd * frac) as f32;
            }
        }
    }

    /// Mass in the swath of a-b (half-width `w`), leaving out cells in the swath of any of
    /// `exclude` (legs planned but not yet on the map).
    fn swath_mass(&self, a: [f64; 2], b: [f64; 2], w: f64, exclude: &[[[f64; 2]; 2]]) -> f64 {
        let len = norm(sub(b, a));
        if !(len > 0.0 && w > 0.0) {
            return 0.0;
        }
        let u = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
        // Each excluded leg with its box widened by the swath (and 1 nm for rounding): a cell
        // centre outside it is farther than `w` from the leg, outside its swath.
        let mut ex = [([0.0; 2], [0.0; 2], 0.0, [0.0; 4]); RECENT];
        let n_ex = exclude.len().min(RECENT);
        let reach = w + 1e-9;
        for (e, leg) in ex.iter_mut().zip(exclude.iter()) {
            let l = norm(sub(leg[1], leg[0]));
            let ue = if l > 0.0 {
                [(leg[1][0] - leg[0][0]) / l, (leg[1][1] - leg[0][1]) / l]
            } else {
                [0.0, 0.0]
            };
            let bbox = [
                leg[0][0].min(leg[1][0]) - reach,
                leg[0][0].max(leg[1][0]) + reach,
                leg[0][1].min(leg[1][1]) - reach,
                leg[0][1].max(leg[1][1]) + reach,
            ];
            *e = (leg[0], ue, l, bbox);
        }
        let (lo, hi) = self.range(a, b, w);
        let mut s = 0.0;
        for j in lo[1]..hi[1] {
            for i in lo[0]..hi[0] {
                let c = self.centre(i, j);
                if !Self::in_swath(c, a, u, len, w) {
                    continue;
                }
                let excluded = ex[..n_ex].iter().any(|(a0, u0, l0, b)| {
                    c[0] >= b[0]
                        && c[0] <= b[1]
                        && c[1] >= b[2]
                        && c[1] <= b[3]
                        && Self::in_swath(c, *a0, *u0, *l0, w)
                });
                if !excluded {
                    s += self.q[j * GRID + i] as f64;
                }
            }
        }
        s
    }

    /// [`CoverageMap::block`], from the blocks kept since the last sweep that touched it.
    fn block_kept(&mut self, bi: usize, bj: usize) -> (f64, [f64; 2]) {
        let k = bj * BLOCKS + bi;
        if !self.block_fresh[k] {
            self.blocks[k] = self.block(bi, bj);
            self.block_fresh[k] = true;
        }
        self.blocks[k]
    }

    /// Mean mass per cell of block (bi, bj) and the centre of its densest cell.
    fn block(&self, bi: usize, bj: usize) -> (f64, [f64; 2]) {
        let (i0, j0) = (bi * BLOCK, bj * BLOCK);
        let (i1, j1) = ((i0 + BLOCK).min(self.n[0]), (j0 + BLOCK).min(self.n[1]));
        let mut s = 0.0;
        let mut best = (0.0f32, i0, j0);
        for j in j0..j1 {
            for i in i0..i1 {
                let v = self.q[j * GRID + i];
                s += v as f64;
                if v > best.0 {
                    best = (v, i, j);
                }
            }
        }
        let cells = ((i1 - i0) * (j1 - j0)).max(1) as f64;
        (s / cells, self.centre(best.1, best.2))
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct Stretch {
    a: [f64; 2],
    b: [f64; 2],
    w: f64,
    s_end: f64,
}

/// The coverage search: map, track bookkeeping and the planned reference.
#[derive(Clone, Debug)]
pub struct CoverageSearch {
    params: CoverageParams,
    map: CoverageMap,
    pending: [Stretch; PENDING],
    pending_head: usize,
    pending_len: usize,
    last: Option<[f64; 2]>,
    seg_vmax: f64,
    arclength: f64,
    started: bool,
    p_ref: [f64; 2],
    dir: [f64; 2],
    heading: f64,
    leg_left: f64,
    legs: u32,
    recent: [[[f64; 2]; 2]; RECENT],
    recent_len: usize,
    recent_head: usize,
    prior: HolePrior,
    spiral_theta: f64,
    spiral_done: bool,
    centre_step: u32,
    centre_next: [f64; 2],
    force_level: f64,
    felt_s: f64,
    recheck: [[f64; 2]; 4],
    recheck_len: usize,
    recheck_next: usize,
    checked: [[f64; 2]; CHECKED],
    checked_len: usize,
    checked_head: usize,
    rechecks: u32,
    set_downs: bool,
    near_miss: Option<([f64; 2], [f64; 2])>,
    last_v: [f64; 2],
}

impl CoverageSearch {
    /// A search over `prior`, on a plate whose edges are at `plate` (H): the map stops
    /// `stop_inset` inside them, where the border stops the tip.
    pub fn new(params: CoverageParams, prior: &HolePrior, plate: PlateBounds) -> Self {
        let params = params.for_clearance();
        let k = params.stop_inset;
        let stops = PlateBounds {
            y_min: plate.y_min + k,
            y_max: plate.y_max - k,
            z_min: plate.z_min + k,
            z_max: plate.z_max - k,
        };
        Self {
            params,
            map: CoverageMap::new(prior, stops),
            pending: [Stretch::default(); PENDING],
            pending_head: 0,
            pending_len: 0,
            last: None,
            seg_vmax: 0.0,
            arclength: 0.0,
            started: false,
            p_ref: [0.0; 2],
            dir: [1.0, 0.0],
            heading: 0.0,
            leg_left: 0.0,
            legs: 0,
            recent: [[[0.0; 2]; 2]; RECENT],
            recent_len: 0,
            recent_head: 0,
            prior: *prior,
            spiral_theta: core::f64::consts::PI,
            spiral_done: false,
            centre_step: 0,
            centre_next: [0.0; 2],
            force_level: 0.0,
            felt_s: 0.0,
            recheck: [[0.0; 2]; 4],
            recheck_len: 0,
            recheck_next: 0,
            checked: [[0.0; 2]; CHECKED],
            checked_len: 0,
            checked_head: 0,
            rechecks: 0,
            set_downs: false,
            near_miss: None,
            last_v: [0.0; 2],
        }
    }

    /// The near-miss detector: `f_normal` is the estimated normal contact force (N, positive
    /// pushing the vehicle off the wall), `p` the estimated tip (H, y z), `sliding` whether the
    /// tip slides in the search. A drop of `near_miss_drop` below the force's recent level, felt
    /// while sliding on the spiral or the gap filling (not on the centre star, not during a
    /// recheck, not within the bore's diameter of a place already rechecked), queues the
    /// recheck: two slow passes `recheck_offset` to either side of the track through `p`,
    /// `recheck_length` long, after which the search goes on as planned.
    pub fn feel(&mut self, dt: f64, f_normal: f64, p: [f64; 2], sliding: bool) {
        if !(sliding && f_normal.is_finite() && p[0].is_finite() && p[1].is_finite()) {
            self.felt_s = 0.0;
            return;
        }
        if self.felt_s <= 0.0 {
            self.force_level = f_normal;
        }
        self.felt_s += dt;
        let drop = self.force_level - f_normal;
        self.force_level += (dt / NEAR_MISS_LEVEL_S).min(1.0) * (f_normal - self.force_level);
        let pr = &self.params;
        if pr.near_miss_drop <= 0.0
            || drop <= pr.near_miss_drop
            || self.felt_s < NEAR_MISS_SETTLE_S
            || self.rechecking()
            || self.in_centre_star()
            || !self.started
        {
            return;
        }
        let near = 2.0 * pr.capture_radius;
        if self.checked[..self.checked_len]
            .iter()
            .any(|c| norm(sub(*c, p)) < near)
        {
            return;
        }
        self.checked[self.checked_head] = p;
        self.checked_head = (self.checked_head + 1) % CHECKED;
        self.checked_len = (self.checked_len + 1).min(CHECKED);
        if self.set_downs {
            // Handed to the set-downs (`mission::setdown`), along the tip's own travel.
            let nv = norm(self.last_v);
            let u = if nv > 1e-6 {
                [self.last_v[0] / nv, self.last_v[1] / nv]
            } else {
                self.dir
            };
            self.near_miss = Some((p, u));
            self.rechecks = self.rechecks.wrapping_add(1);
            return;
        }
        let u = self.dir;
        let n = [-u[1], u[0]];
        let (h, o) = (0.5 * pr.recheck_length, pr.recheck_offset);
        let at = |along: f64, side: f64| {
            [
                p[0] + u[0] * along + n[0] * side,
                p[1] + u[1] * along + n[1] * side,
            ]
        };
        let legs = [at(h, o), at(-h, o), at(-h, -o), at(h, -o)];
        self.recheck = legs.map(|q| self.clamp_to_map(q));
        self.recheck_len = 4;
        self.recheck_next = 0;
        // Leave the present leg now.
        self.leg_left = 0.0;
        self.rechecks = self.rechecks.wrapping_add(1);
    }

    /// Set the near-miss drop (the calibration's, `crate::calibration`), N; 0 turns the recheck
    /// off; a negative or non-finite value is ignored.
    pub fn set_near_miss_drop(&mut self, drop: f64) {
        if drop.is_finite() && drop >= 0.0 {
            self.params.near_miss_drop = drop;
        }
    }

    /// Set the largest lead of the reference over the tip (the calibration's, from the leash
    /// it sizes for the measured stiction), m; a non-positive or non-finite value is ignored.
    pub fn set_max_lead(&mut self, lead: f64) {
        if lead.is_finite() && lead > 0.0 {
            self.params.max_lead = lead;
        }
    }

    /// Answer near misses with set-downs (`mission::setdown`, taken with
    /// [`Self::take_near_miss`]) instead of the sliding recheck.
    pub fn set_set_downs(&mut self, on: bool) {
        self.set_downs = on;
        self.near_miss = None;
    }

    /// Whether a near miss was felt and not yet taken, for the set-downs: where (H, y z) and the
    /// tip's direction of travel there (a unit vector).
    pub fn near_miss_pending(&self) -> bool {
        self.near_miss.is_some()
    }

    /// The near miss felt and not yet taken (see [`Self::near_miss_pending`]).
    pub fn take_near_miss(&mut self) -> Option<([f64; 2], [f64; 2])> {
        self.near_miss.take()
    }

    /// Whether the reference is on a recheck after a near miss.
    pub fn rechecking(&self) -> bool {
        self.recheck_len > 0
    }

    /// Near misses rechecked so far.
    pub fn rechecks(&self) -> u32 {
        self.rechecks
    }

    /// Parameters.
    pub fn params(&self) -> &CoverageParams {
        &self.params
    }

    /// The probability map.
    pub fn map(&self) -> &CoverageMap {
        &self.map
    }

    /// Legs planned so far.
    pub fn legs(&self) -> u32 {
        self.legs
    }

    /// Feed one estimate of the TCP (H, y-z position and velocity). `sliding`: the tip is in
    /// sliding contact in the search (pressed on the plate, not in a hole test). When it is not,
    /// the stretches not yet confirmed are dropped: the tip may have been caught in them.
    pub fn observe(&mut self, p: [f64; 2], v: [f64; 2], sliding: bool) {
        let finite = p[0].is_finite() && p[1].is_finite() && v[0].is_finite() && v[1].is_finite();
        if !(sliding && finite) {
            self.last = None;
            self.pending_len = 0;
            return;
        }
        let speed = norm(v);
        self.last_v = v;
        let Some(last) = self.last else {
            self.last = Some(p);
            self.seg_vmax = speed;
            return;
        };
        self.seg_vmax = self.seg_vmax.max(speed);
        let d = norm(sub(p, last));
        if d < self.params.track_step {
            return;
        }
        self.arclength += d;
        let w = self.params.half_width(self.seg_vmax);
        if self.pending_len == PENDING {
            self.confirm_oldest();
        }
        let idx = (self.pending_head + self.pending_len) % PENDING;
        self.pending[idx] = Stretch {
            a: last,
            b: p,
            w,
            s_end: self.arclength,
        };
        self.pending_len += 1;
        self.last = Some(p);
        self.seg_vmax = speed;
        while self.pending_len > 0
            && self.arclength - self.pending[self.pending_head].s_end
                >= self.params.confirm_distance
        {
            self.confirm_oldest();
        }
    }

    fn confirm_oldest(&mut self) {
        let s = self.pending[self.pending_head];
        self.map.sweep(
            s.a,
            s.b,
            s.w,
            self.params.track_margin,
            self.params.detection_probability,
        );
        self.pending_head = (self.pending_head + 1) % PENDING;
        self.pending_len -= 1;
    }

    fn recent_legs(&self) -> ([[[f64; 2]; 2]; RECENT], usize) {
        (self.recent, self.recent_len)
    }

    /// The reference point for the next control period of `dt` s, with the estimated tip at
    /// `p_tcp` (H, y-z).
    pub fn next(&mut self, dt: f64, p_tcp: [f64; 2]) -> PatternPoint {
        if !self.started {
            self.started = true;
            let (lo, hi) = self.map.bounds();
            self.p_ref = [
                p_tcp[0].clamp(lo[0], hi[0].max(lo[0])),
                p_tcp[1].clamp(lo[1], hi[1].max(lo[1])),
            ];
            if !(self.p_ref[0].is_finite() && self.p_ref[1].is_finite()) {
                self.p_ref = [0.0, 0.0];
            }
            self.leg_left = 0.0;
        }
        let lead = norm(sub(self.p_ref, p_tcp));
        let mut v = self.params.speed;
        if self.rechecking() {
            v = self.params.recheck_speed;
        } else if self.in_centre_star() {
            v = self.params.centre_speed;
        } else if !self.spiral_done {
            let r = norm(self.p_ref).max(self.params.spiral_start);
            v = v.min(self.params.max_turn_rate * r);
        }
        if lead > self.params.max_lead {
            v = 0.0;
        }
        let mut step = v * dt;
        // At most two plans per period (a leg is much longer than one period's step).
        for _ in 0..2 {
            if self.leg_left <= 1e-9 {
                self.plan();
            }
            let s = step.min(self.leg_left);
            self.p_ref[0] += self.dir[0] * s;
            self.p_ref[1] += self.dir[1] * s;
            self.leg_left -= s;
            step -= s;
            if step <= 1e-12 {
                break;
            }
        }
        PatternPoint {
            p: self.p_ref,
            v: [self.dir[0] * v, self.dir[1] * v],
            pass: self.legs,
        }
    }

    /// Length of the ray from `p` along `u` that stays in the map's box, m.
    fn ray_in_box(&self, p: [f64; 2], u: [f64; 2]) -> f64 {
        let (lo, hi) = self.map.bounds();
        let mut t = f64::INFINITY;
        for k in 0..2 {
            if u[k] > 1e-12 {
                t = t.min((hi[k] - p[k]) / u[k]);
            } else if u[k] < -1e-12 {
                t = t.min((lo[k] - p[k]) / u[k]);
            }
        }
        t.max(0.0)
    }

    /// Whether the planner has finished the spiral and fills the gaps left on the map.
    pub fn filling_gaps(&self) -> bool {
        self.spiral_done
    }

    /// Whether the reference is on the centre star (before the spiral).
    pub fn in_centre_star(&self) -> bool {
        // The star's legs are the first ones planned: on it while every leg so far was one of
        // them (and before the first plan, when it has legs to plan).
        self.legs == self.centre_step && (self.centre_step > 0 || self.star_pending())
    }

    /// Whether legs of the centre star are still to be planned.
    fn star_pending(&self) -> bool {
        self.centre_step < 2 * self.params.centre_rays && self.params.spiral_start > 0.0
    }

    /// The next end point of the centre star: each diameter is entered at its end nearer the
    /// reference and driven through the centre to the other end.
    fn centre_leg(&mut self) -> [f64; 2] {
        let step = self.centre_step;
        self.centre_step += 1;
        if step % 2 == 1 {
            return self.centre_next;
        }
        let n = self.params.centre_rays.max(1);
        let r = self.params.spiral_start;
        let a = core::f64::consts::PI * (step / 2) as f64 / n as f64;
        let e = [r * libm::cos(a), r * libm::sin(a)];
        let (e1, e2) = (self.clamp_to_map(e), self.clamp_to_map([-e[0], -e[1]]));
        if norm(sub(e2, self.p_ref)) < norm(sub(e1, self.p_ref)) - 1e-9 {
            self.centre_next = e1;
            e2
        } else {
            self.centre_next = e2;
            e1
        }
    }

    fn clamp_to_map(&self, q: [f64; 2]) -> [f64; 2] {
        let (lo, hi) = self.map.bounds();
        [
            q[0].clamp(lo[0], hi[0].max(lo[0])),
            q[1].clamp(lo[1], hi[1].max(lo[1])),
        ]
    }

    /// The next stretch of the spiral worth sweeping (its swath still holds more than a quarter
    /// of the prior's mass there), skipping stretches already searched or off the map. Returns
    /// the end of the next leg, or `None` once the spiral has passed the prior's extent.
    fn spiral_leg(&mut self) -> Option<[f64; 2]> {
        let p = self.params;
        let w = p.half_width(p.speed);
        let b = 2.0 * w * p.pitch_factor / core::f64::consts::TAU;
        if !(b > 0.0) {
            return None;
        }
        let r_end = self.prior.spiral_extent() + 0.5 * core::f64::consts::TAU * b;
        let at = |th: f64| [b * th * libm::cos(th), b * th * libm::sin(th)];
        // Start `spiral_start` out: tighter turns make a sliding tip look blocked to the hole
        // detector; the disc inside is left to the gap filling.
        let mut theta = self.spiral_theta.max(p.spiral_start / b);
        for _ in 0..400 {
            let r = b * theta;
            if r > r_end {
                return None;
            }
            let dtheta = (p.leg_length / libm::hypot(r, b)).min(0.6);
            let a = self.clamp_to_map(at(theta));
            let e = self.clamp_to_map(at(theta + dtheta));
            let len = norm(sub(e, a));
            let mid = [0.5 * (a[0] + e[0]), 0.5 * (a[1] + e[1])];
            let fresh = self.prior.density(mid) * 2.0 * w * len;
            // Judged on the map alone (not on the legs still unconfirmed, which the previous turn
            // overlaps near the centre), with room for the cells' sampling of a 2-cell swath.
            let mass = self.map.swath_mass(a, e, w, &[]);
            if fresh > 0.0 && mass > fresh / 4.0 {
                if norm(sub(self.p_ref, a)) > 0.5 * p.leg_length {
                    // Off the spiral (the start, or after skipping): go to the stretch first.
                    self.spiral_theta = theta;
                    return Some(a);
                }
                self.spiral_theta = theta + dtheta;
                return Some(e);
            }
            theta += dtheta;
        }
        self.spiral_theta = theta;
        Some(self.clamp_to_map(at(theta)))
    }

    fn set_leg(&mut self, end: [f64; 2]) {
        let p0 = self.p_ref;
        let d = sub(end, p0);
        let len = norm(d);
        if len > 1e-9 {
            self.dir = [d[0] / len, d[1] / len];
            self.heading = libm::atan2(d[1], d[0]);
        }
        self.leg_left = len.max(1e-6);
        self.legs = self.legs.wrapping_add(1);
        self.recent[self.recent_head] = [p0, end];
        self.recent_head = (self.recent_head + 1) % RECENT;
        self.recent_len = (self.recent_len + 1).min(RECENT);
    }

    fn plan(&mut self) {
        if self.recheck_next < self.recheck_len {
            let end = self.recheck[self.recheck_next];
            self.recheck_next += 1;
            self.set_leg(end);
            return;
        }
        // The recheck's last leg is done (or there was none): on as planned.
        self.recheck_len = 0;
        self.recheck_next = 0;
        if self.star_pending() {
            let end = self.centre_leg();
            self.set_leg(end);
            return;
        }
        if !self.spiral_done {
            if let Some(end) = self.spiral_leg() {
                self.set_leg(end);
                return;
            }
            self.spiral_done = true;
        }
        let p = &self.params;
        let v = p.speed;
        let w = p.half_width(v);
        let pd = p.detection_probability;
        let (recent, n_recent) = self.recent_legs();
        let exclude = &recent[..n_recent];
        let p0 = self.p_ref;
        // Best (score, end point, heading).
        let mut best: Option<(f64, [f64; 2], f64)> = None;
        let n = p.headings.max(1);
        for k in 0..n {
            let h = self.heading + core::f64::consts::TAU * k as f64 / n as f64;
            let u = [libm::cos(h), libm::sin(h)];
            let len = p.leg_length.min(self.ray_in_box(p0, u));
            if len < 0.25 * p.leg_length {
                continue;
            }
            let end = [p0[0] + u[0] * len, p0[1] + u[1] * len];
            let gain = pd * self.map.swath_mass(p0, end, w, exclude);
            let turn = wrap_pi(h - self.heading).abs();
            let score = gain / (len / v + p.turn_cost * turn);
            if best.is_none_or(|b| score > b.0) {
                best = Some((score, end, h));
            }
        }
        // Transits: to the densest cell of each block, scored by one fresh leg there.
        let cells_per_leg = 2.0 * w * p.leg_length / (self.map.cell * self.map.cell);
        let nb = [self.map.n[0].div_ceil(BLOCK), self.map.n[1].div_ceil(BLOCK)];
        for bj in 0..nb[1] {
            for bi in 0..nb[0] {
                let (mean, c) = self.map.block_kept(bi, bj);
                if mean <= 0.0 {
                    continue;
                }
                let d = sub(c, p0);
                let dist = norm(d);
                if dist < p.leg_length {
                    continue;
                }
                let gain = pd * mean * cells_per_leg;
                let travel = (dist + p.leg_length) / v;
                // The turn only adds time (and rounding is monotonic): a transit that does not
                // beat the best without it cannot beat it with it, so its heading is not needed.
                if let Some(b) = best
                    && !(gain / travel > b.0)
                {
                    continue;
                }
                let h = libm::atan2(d[1], d[0]);
                let turn = wrap_pi(h - self.heading).abs();
                let score = gain / (travel + p.turn_cost * turn);
                if best.is_none_or(|b| score > b.0) {
                    best = Some((score, c, h));
                }
            }
        }
        let end = match best {
            Some((_, end, _)) => end,
            // Nothing left on the map: hold still (the search time limit ends the search).
            None => p0,
        };
        self.set_leg(end);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plate() -> PlateBounds {
        PlateBounds {
            y_min: -0.1,
            y_max: 0.1,
            z_min: -0.1,
            z_max: 0.1,
        }
    }

    fn search() -> CoverageSearch {
        CoverageSearch::new(CoverageParams::default(), &HolePrior::default(), plate())
    }

    /// Drive the track along a straight line at `speed` for `len` m, 250 Hz, then slide on.
    fn slide(s: &mut CoverageSearch, from: [f64; 2], speed: f64, len: f64) {
        let dt = 1.0 / 250.0;
        let steps = (len / (speed * dt)) as usize;
        for k in 0..=steps {
            let p = [from[0] + k as f64 * speed * dt, from[1]];
            s.observe(p, [speed, 0.0], true);
        }
    }

    fn mass_near(s: &CoverageSearch, p: [f64; 2]) -> f64 {
        let m = s.map();
        let i = ((p[0] - m.origin()[0]) / m.cell()) as usize;
        let j = ((p[1] - m.origin()[1]) / m.cell()) as usize;
        m.mass(i, j)
    }

    /// The swath mass with legs left out is, bit for bit, the sum over every cell of the map in
    /// the swath and in none of the left-out legs' swaths (the boxes only skip cells that are
    /// not).
    #[test]
    fn swath_mass_leaves_out_exactly_the_excluded_swaths() {
        let mut s = search();
        for k in 0..30 {
            let a = [-0.01 + 0.0007 * k as f64, 0.002 * (k % 5) as f64 - 0.004];
            s.map
                .sweep(a, [a[0] + 0.003, a[1] + 0.001], 8e-4, 3e-4, 0.9);
        }
        let m = &s.map;
        let legs = [
            [[0.0, 0.0], [0.004, 0.0]],
            [[0.004, 0.0], [0.004, 0.004]],
            [[0.001, -0.002], [0.001, 0.003]],
            [[0.002, 0.002], [0.002, 0.002]],
        ];
        let w = 8e-4;
        for (a, b) in [
            ([0.0, 0.0], [0.004, 0.0]),
            ([0.002, -0.002], [0.002, 0.003]),
            ([0.003, 0.001], [-0.001, 0.002]),
        ] {
            let dir = |p: [f64; 2], q: [f64; 2]| {
                let l = norm(sub(q, p));
                let u = if l > 0.0 {
                    [(q[0] - p[0]) / l, (q[1] - p[1]) / l]
                } else {
                    [0.0, 0.0]
                };
                (u, l)
            };
            let (u, len) = dir(a, b);
            let (lo, hi) = m.range(a, b, w);
            let mut expect = 0.0;
            for j in lo[1]..hi[1] {
                for i in lo[0]..hi[0] {
                    let c = m.centre(i, j);
                    let out = legs.iter().any(|l| {
                        let (ul, ll) = dir(l[0], l[1]);
                        CoverageMap::in_swath(c, l[0], ul, ll, w)
                    });
                    if CoverageMap::in_swath(c, a, u, len, w) && !out {
                        expect += m.q[j * GRID + i] as f64;
                    }
                }
            }
            let got = m.swath_mass(a, b, w, &legs);
            assert_eq!(got.to_bits(), expect.to_bits(), "{a:?}-{b:?}");
            assert!(got < m.swath_mass(a, b, w, &[]));
        }
    }

    /// The parameters as flown: at the reference clearance and catch depth the configured
    /// ones, bit for bit; for a deeper catch the sink takes `sqrt(h / h_ref)` longer; a
    /// tighter hole or a deeper catch slows the speeds to the capture model's fastest coverage
    /// `v*` where that is below the measured speed, whose swath is `c / sqrt(2)` each side; a
    /// wider hole or a shallower catch keeps the measured speeds.
    #[test]
    fn the_flown_speeds_follow_the_clearance_and_the_catch_depth() {
        let p = CoverageParams::default();
        assert_eq!(p.for_clearance(), p);
        for (c, h) in [
            (0.001, 0.00055),
            (0.0004, 0.0003),
            (0.00055, 0.0003),
            (0.0006, 0.0006),
            (0.0008, 0.0002),
            (0.0015, 0.0001),
        ] {
            let q = CoverageParams {
                capture_radius: c,
                catch_depth: h,
                ..p
            };
            let f = q.for_clearance();
            let depth = libm::sqrt(h / REFERENCE_CATCH_DEPTH);
            assert!((f.sink_time - p.sink_time * depth).abs() < 1e-15, "{c} {h}");
            let v_star = core::f64::consts::SQRT_2 * c / f.sink_time;
            let s = (v_star / p.speed).min(1.0);
            assert!((f.speed - p.speed * s).abs() < 1e-15, "{c} {h}");
            assert!((f.recheck_speed - p.recheck_speed * s).abs() < 1e-15);
            assert!((f.centre_speed - p.centre_speed * s).abs() < 1e-15);
            assert!(
                (f.recheck_offset - p.recheck_offset * (c / REFERENCE_CLEARANCE).min(1.0)).abs()
                    < 1e-15
            );
            let w = f.half_width(f.speed);
            if s < 1.0 {
                // The fastest coverage: the swath rate 2 w v is largest there.
                assert!(
                    (w - c / core::f64::consts::SQRT_2).abs() < 1e-12,
                    "{c} {h}: {w}"
                );
                for k in [0.9, 1.1] {
                    let v = f.speed * k;
                    assert!(f.half_width(v) * v < w * f.speed, "{c} {h} {k}");
                }
            } else {
                assert!(
                    f.speed == p.speed && w >= c / core::f64::consts::SQRT_2,
                    "{c} {h}"
                );
            }
        }
        // At 0.4 mm 1.49 cm/s, at 0.55 mm 2.05 cm/s; a 0.55 mm catch at 1 mm keeps 2.5 cm/s.
        let at = |c: f64, h: f64| {
            CoverageParams {
                capture_radius: c,
                catch_depth: h,
                ..p
            }
            .for_clearance()
            .speed
        };
        assert!((at(0.0004, 0.0003) - 0.014886).abs() < 1e-5);
        assert!((at(0.00055, 0.0003) - 0.020468).abs() < 1e-5);
        assert_eq!(at(0.001, 0.00055), p.speed);
        // A speed configured beyond the reference's fastest coverage keeps the old law.
        let fast = CoverageParams {
            speed: 0.04,
            max_cover_speed: 0.06,
            capture_radius: 0.0005,
            ..p
        };
        assert!((fast.for_clearance().speed - 0.02).abs() < 1e-15);
        let bad = CoverageParams {
            catch_depth: f64::NAN,
            ..p
        };
        assert_eq!(bad.check(), Err("search.coverage.catch_depth"));
    }

    /// The blocks kept for the planner are the blocks of the map as it is, sweep after sweep.
    #[test]
    fn kept_blocks_follow_the_sweeps() {
        let mut s = search();
        let nb = [s.map.n[0].div_ceil(BLOCK), s.map.n[1].div_ceil(BLOCK)];
        let check = |s: &mut CoverageSearch| {
            for bj in 0..nb[1] {
                for bi in 0..nb[0] {
                    let fresh = s.map.block(bi, bj);
                    let kept = s.map.block_kept(bi, bj);
                    assert_eq!(kept.0.to_bits(), fresh.0.to_bits());
                    assert_eq!(kept.1, fresh.1);
                }
            }
        };
        check(&mut s);
        for k in 0..40 {
            let a = [-0.02 + 0.001 * k as f64, 0.003 * (k % 7) as f64 - 0.01];
            let b = [a[0] + 0.004, a[1] - 0.002];
            s.map.sweep(a, b, 8e-4, 3e-4, 0.9);
            if k % 5 == 0 {
                check(&mut s);
            }
        }
        check(&mut s);
    }

    #[test]
    fn the_map_starts_as_the_prior() {
        let s = search();
        assert!(
            (s.map().remaining() - 1.0).abs() < 0.01,
            "{}",
            s.map().remaining()
        );
        assert!((s.map().prior_total() - s.map().remaining()).abs() < 1e-6);
    }

    #[test]
    fn a_slow_pass_covers_its_swath_and_nothing_beyond() {
        let mut s = search();
        let before_on = mass_near(&s, [0.0, 0.0]);
        let before_off = mass_near(&s, [0.0, 0.002]);
        slide(&mut s, [-0.01, 0.0], 0.02, 0.02);
        let on = mass_near(&s, [0.0, 0.0]);
        let off = mass_near(&s, [0.0, 0.002]);
        let p = CoverageParams::default();
        assert!((on - before_on * (1.0 - p.detection_probability)).abs() < 1e-9);
        assert_eq!(off, before_off, "2 mm off the track is beyond the swath");
        // The last confirm_distance of the track is not yet credited: the tip might be caught there.
        assert_eq!(mass_near(&s, [0.0099, 0.0]), before_on);
    }

    #[test]
    fn a_stick_slip_burst_covers_nothing() {
        let mut s = search();
        let before = s.map().remaining();
        // A burst at 6 cm/s, then the tip slides on slowly well beyond it.
        slide(&mut s, [-0.01, 0.0], 0.06, 0.01);
        let after_burst = s.map().remaining();
        assert!(after_burst >= before - 1e-3, "a burst must not count");
        let far = mass_near(&s, [-0.005, 0.0]);
        assert!((far - mass_near(&search(), [-0.005, 0.0])).abs() < 1e-12);
    }

    #[test]
    fn a_pass_still_pending_when_the_search_stops_is_not_credited() {
        let mut s = search();
        let before = mass_near(&s, [0.0, 0.0]);
        slide(&mut s, [-0.001, 0.0], 0.02, 0.0015);
        // A hole test starts: the tip may have been caught here.
        s.observe([0.0005, 0.0], [0.0, 0.0], false);
        slide(&mut s, [0.02, 0.0], 0.02, 0.005);
        assert_eq!(mass_near(&s, [0.0, 0.0]), before);
    }

    #[test]
    fn hard_stops_bound_the_map() {
        // Expected hole 1 cm from the plate's right edge: the map ends 8.5 mm inside the edge.
        let plate = PlateBounds {
            y_min: -0.19,
            y_max: 0.01,
            z_min: -0.1,
            z_max: 0.1,
        };
        let s = CoverageSearch::new(CoverageParams::default(), &HolePrior::default(), plate);
        let (_, hi) = s.map().bounds();
        assert!((hi[0] - 0.0015).abs() < 1e-12);
        // What the stops cut off is not on the map.
        assert!(s.map().prior_total() < 0.6);
    }

    /// The centre star drives its diameters through the expected position before the spiral, at
    /// full speed, and covers the disc inside the spiral's start.
    #[test]
    fn the_centre_star_covers_the_centre_first() {
        let p = CoverageParams {
            centre_rays: 3,
            ..CoverageParams::default()
        };
        let mut s = CoverageSearch::new(p, &HolePrior::default(), plate());
        let dt = 1.0 / 250.0;
        let mut tip = [0.0, 0.0];
        let before = mass_near(&s, [0.0, 0.0]);
        let mut t = 0.0;
        let mut legs = 0;
        let mut was_star = true;
        let mut t_star = None;
        while t < 10.0 {
            let r = s.next(dt, tip);
            let star = s.in_centre_star();
            if star {
                // The star's own speed (no slowing near the centre).
                assert!((norm(r.v) - p.centre_speed).abs() < 1e-12, "{:?}", r.v);
                let rr = norm(r.p);
                assert!(rr <= p.spiral_start + 1e-9, "{rr}");
            } else if was_star {
                t_star = Some(t);
                legs = s.legs();
            }
            was_star = star;
            tip = r.p;
            s.observe(tip, r.v, true);
            t += dt;
        }
        let t_star = t_star.expect("the star ends");
        // Three 6 mm diameters, two 3 mm chords and the 3 mm way out: 27 mm, 2.7 s at 1 cm/s.
        assert!(t_star < 3.0, "{t_star}");
        // Six legs of the star, then the first of the spiral.
        assert_eq!(legs, 7);
        let after = mass_near(&s, [0.0, 0.0]);
        assert!(after < before * 0.2, "{after} vs {before}");
        // Every cell within 1.2 mm of the centre was passed.
        let m = s.map();
        for j in 0..m.size()[1] {
            for i in 0..m.size()[0] {
                let c = m.centre(i, j);
                if norm(c) < 0.0012 {
                    let prior = HolePrior::default().density(c) * m.cell() * m.cell();
                    assert!(m.mass(i, j) < 0.5 * prior, "cell at {c:?} not searched");
                }
            }
        }
    }

    /// One step of [`fly_feeling`]: the tip, the reference speed, whether rechecking.
    type Felt = ([f64; 2], f64, bool);

    /// Fly the search with the tip on the reference for `t_end` s, feeling `force(t, tip)` as
    /// the normal force; returns the tip at each step with whether the search was rechecking.
    fn fly_feeling(
        s: &mut CoverageSearch,
        t_end: f64,
        force: impl Fn(f64, [f64; 2]) -> f64,
    ) -> ([f64; 2], std::vec::Vec<Felt>) {
        let dt = 1.0 / 250.0;
        let mut tip = [0.0, 0.0];
        let mut out = std::vec::Vec::new();
        let mut t = 0.0;
        while t < t_end {
            let r = s.next(dt, tip);
            tip = r.p;
            s.observe(tip, r.v, true);
            s.feel(dt, force(t, tip), tip, true);
            out.push((tip, norm(r.v), s.rechecking()));
            t += dt;
        }
        (tip, out)
    }

    /// A dip of the normal force while the tip slides on the spiral (a near miss: the tip
    /// crossed the bore and was not caught) sends the search back over that spot: slow passes
    /// to either side of the track there, then on as planned. The same spot is not rechecked
    /// twice, and a steady force never triggers it.
    #[test]
    fn a_near_miss_is_rechecked_once_slowly_on_both_sides_of_the_track() {
        let p = CoverageParams::default();
        // Steady force: no recheck in 20 s.
        let mut s = search();
        let _ = fly_feeling(&mut s, 20.0, |_, _| 2.5);
        assert_eq!(s.rechecks(), 0);
        // A 40 ms dip of 0.6 N at 8 s (past the centre star, on the spiral).
        let dip = |t: f64, _: [f64; 2]| if (8.0..8.04).contains(&t) { 1.9 } else { 2.5 };
        let mut s = search();
        let (_, track) = fly_feeling(&mut s, 20.0, dip);
        assert_eq!(s.rechecks(), 1);
        assert!(!s.rechecking(), "the recheck ends");
        let k0 = track.iter().position(|x| x.2).expect("a recheck");
        let felt = track[k0].0;
        let k1 = k0 + track[k0..].iter().position(|x| !x.2).expect("it ends");
        // Slow, and near the spot: within half the pass length plus the offset (and the
        // reference's way back from where it had got to).
        let reach = 0.5 * p.recheck_length + p.recheck_offset + p.max_lead;
        for (q, v, _) in &track[k0 + 1..k1] {
            assert!((v - p.recheck_speed).abs() < 1e-9, "{v}");
            assert!(norm(sub(*q, felt)) < reach, "{q:?} from {felt:?}");
        }
        // Both sides of the track were passed, `recheck_offset` off it.
        let u = {
            let a = track[k0.saturating_sub(25)].0;
            let d = sub(felt, a);
            [d[0] / norm(d), d[1] / norm(d)]
        };
        let side = |q: [f64; 2]| {
            let d = sub(q, felt);
            u[0] * d[1] - u[1] * d[0]
        };
        let sides: std::vec::Vec<f64> = track[k0..k1].iter().map(|x| side(x.0)).collect();
        let (lo, hi) = sides
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        assert!(
            lo < -0.8 * p.recheck_offset && hi > 0.8 * p.recheck_offset,
            "{lo} {hi}"
        );
        // A second dip at the same place does nothing; the recheck's own passes over it neither.
        let mut s2 = search();
        let again = |t: f64, q: [f64; 2]| {
            if (8.0..8.04).contains(&t) || (t > 8.1 && norm(sub(q, felt)) < 2e-4) {
                1.9
            } else {
                2.5
            }
        };
        let _ = fly_feeling(&mut s2, 20.0, again);
        assert_eq!(s2.rechecks(), 1);
        // Off: no recheck.
        let mut off = CoverageSearch::new(
            CoverageParams {
                near_miss_drop: 0.0,
                ..p
            },
            &HolePrior::default(),
            plate(),
        );
        let _ = fly_feeling(&mut off, 20.0, dip);
        assert_eq!(off.rechecks(), 0);
        // Not on the centre star (the first second).
        let mut star = search();
        let early = |t: f64, _: [f64; 2]| if (0.9..0.94).contains(&t) { 1.9 } else { 2.5 };
        let _ = fly_feeling(&mut star, 5.0, early);
        assert_eq!(star.rechecks(), 0);
    }

    /// With the tip on the reference (ideal tracking), the planner clears the uniform prior
    /// nearly as fast as the swath allows.
    #[test]
    fn ideal_tracking_clears_the_prior_near_the_swath_rate() {
        let mut s = search();
        let p = CoverageParams::default();
        let dt = 1.0 / 250.0;
        let mut tip = [0.0, 0.0];
        let mut t = 0.0;
        let mut t_half = None;
        while t < 200.0 {
            let r = s.next(dt, tip);
            tip = r.p;
            s.observe(tip, r.v, true);
            t += dt;
            if t_half.is_none() && s.map().remaining() < 0.5 * (1.0 - p.detection_probability) + 0.5
            {
                t_half = Some(t);
            }
        }
        let w = p.half_width(p.speed);
        let ideal = 0.5 * core::f64::consts::PI * 0.03 * 0.03 / (2.0 * w * p.speed);
        let t_half = t_half.expect("half the prior searched");
        std::println!(
            "half searched after {t_half:.1} s (ideal {ideal:.1} s), remaining after 200 s {:.3}",
            s.map().remaining()
        );
        assert!(t_half < 1.3 * ideal, "{t_half} vs {ideal}");
    }
}
