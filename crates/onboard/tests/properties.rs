//! Properties of the onboard software under any sensor input.
//!
//! Whatever the IMU, the motion capture and the servo report (finite but extreme values, time
//! stamps that repeat, jump or run backwards, missing samples, NaN and infinities), over many
//! steps:
//! - every rotor command is finite and inside `[speed_min, speed_max]` of the geometry;
//! - the contact and hole confidences in the telemetry stay finite;
//! - every transition an output reports is allowed by `MissionState::allowed`, leaves the state
//!   the previous step ended in and enters the state the output reports;
//! - nothing panics (a panic fails the proptest case).
//!
//! Two kinds of sequences are fed to the autopilot: fully random steps (which mostly keep it in
//! free flight, the estimator resetting), and a vehicle held still in front of the wall with
//! noise, into which glitches are injected; held still, the vehicle looks to the detectors as if
//! stopped by the wall and runs through every mission state (checked by
//! `held_vehicle_visits_every_state`), so the glitches hit every state.
//!
//! Units with cheap direct properties: `Allocator::allocate`, `SlidingExtrema`, the contact and
//! hole detectors, the search pattern.

use aeroscrew_onboard::control::{Allocator, RotorGeometry};
use aeroscrew_onboard::detection::contact::ContactInput;
use aeroscrew_onboard::detection::hole::HoleInput;
use aeroscrew_onboard::detection::{
    ContactDetector, ContactParams, HoleDetector, HoleParams, SlidingExtrema,
};
use aeroscrew_onboard::math::{Quat, Vec3};
use aeroscrew_onboard::mission::search::{PatternKind, PlateBounds};
use aeroscrew_onboard::mission::{SearchParams, SearchPattern};
use aeroscrew_onboard::params::Rate;
use aeroscrew_onboard::{
    Autopilot, ImuSample, Inputs, MissionState, MocapSample, OnboardParams, Outputs, ServoFeedback,
};
use nalgebra::{Quaternion, Vector6};
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

const GRAVITY: f64 = 9.81;

/// `cases` cases; failures are not written to a regressions file beside the sources (the
/// minimal failing input is printed).
fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        failure_persistence: None,
        ..ProptestConfig::with_cases(cases)
    }
}

// ---------------------------------------------------------------------------------------------
// Value generators.

/// Any finite f64 (normal, subnormal, zero, both signs), uniform over the exponent range.
fn any_finite() -> prop::num::f64::Any {
    prop::num::f64::POSITIVE
        | prop::num::f64::NEGATIVE
        | prop::num::f64::NORMAL
        | prop::num::f64::SUBNORMAL
        | prop::num::f64::ZERO
}

/// Finite values, weighted towards the plausible, with the extremes well represented.
fn finite() -> BoxedStrategy<f64> {
    prop_oneof![
        4 => -20.0..20.0f64,
        2 => -1e6..1e6f64,
        2 => any_finite(),
        1 => prop::sample::select(vec![
            0.0,
            -0.0,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            1e300,
            -1e300,
            1.34e154,
            -1.34e154,
            f64::EPSILON,
        ]),
    ]
    .boxed()
}

/// Any f64: the finite values above, NaN and both infinities.
fn any_value() -> BoxedStrategy<f64> {
    prop_oneof![
        6 => finite(),
        1 => prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -f64::NAN]),
        1 => prop::num::f64::ANY,
    ]
    .boxed()
}

fn values(non_finite: bool) -> BoxedStrategy<f64> {
    if non_finite { any_value() } else { finite() }
}

fn vec3_of(v: &BoxedStrategy<f64>) -> impl Strategy<Value = [f64; 3]> + use<> {
    prop::array::uniform3(v.clone())
}

// ---------------------------------------------------------------------------------------------
// The checks made after every step.

struct Checker {
    prev: MissionState,
    lo: f64,
    hi: f64,
    visited: [bool; 6],
    pairs: Vec<(MissionState, MissionState)>,
}

impl Checker {
    fn new(ap: &Autopilot) -> Self {
        let g = ap.params().vehicle.rotors;
        Self {
            prev: ap.state(),
            lo: g.speed_min,
            hi: g.speed_max,
            visited: [false; 6],
            pairs: Vec::new(),
        }
    }

    fn check(&mut self, step: usize, ap: &Autopilot, out: &Outputs) -> Result<(), TestCaseError> {
        for (i, &w) in out.rotor_speeds.iter().enumerate() {
            prop_assert!(
                w.is_finite() && w >= self.lo && w <= self.hi,
                "step {}: rotor {} command {} outside [{}, {}] (state {:?}, all {:?})",
                step,
                i,
                w,
                self.lo,
                self.hi,
                out.state,
                out.rotor_speeds
            );
        }
        prop_assert!(
            out.servo.velocity.is_finite() && out.servo.current_limit.is_finite(),
            "step {step}: servo command {:?}",
            out.servo
        );
        let tel = ap.telemetry();
        prop_assert!(
            tel.contact.confidence.is_finite(),
            "step {step}: contact confidence {:?}",
            tel.contact
        );
        prop_assert!(
            tel.hole.confidence.is_finite(),
            "step {step}: hole confidence {:?}",
            tel.hole
        );
        match out.transition {
            Some(tr) => {
                prop_assert_eq!(tr.from, self.prev, "step {}: {:?}", step, tr);
                prop_assert!(
                    MissionState::allowed(tr.from, tr.to),
                    "step {step}: transition not allowed: {tr:?}"
                );
                prop_assert_eq!(tr.to, out.state, "step {}: {:?}", step, tr);
                if !self.pairs.contains(&(tr.from, tr.to)) {
                    self.pairs.push((tr.from, tr.to));
                }
            }
            None => prop_assert_eq!(out.state, self.prev, "step {}: no transition", step),
        }
        prop_assert_eq!(out.state, ap.state());
        self.prev = out.state;
        let k = MissionState::ALL
            .iter()
            .position(|&s| s == out.state)
            .unwrap();
        self.visited[k] = true;
        Ok(())
    }
}

/// The onboard software at `rate_hz`, with the paper's time-based hole test: the scenarios here
/// hold or push the vehicle from outside, so its wrench estimate never shows the lateral reaction
/// the default (friction-proof) test waits for, and that test rightly never passes; the paper's
/// passes when its circle ends, which lets the state machine reach Screwing and what follows.
fn autopilot(rate_hz: f64) -> Autopilot {
    let mut params = OnboardParams {
        rate_hz: Rate(rate_hz),
        ..OnboardParams::default()
    };
    params.mission.hole_test = aeroscrew_onboard::mission::HoleTestKind::Paper;
    Autopilot::new(params).expect("valid parameters")
}

// ---------------------------------------------------------------------------------------------
// Fully random steps.

#[derive(Clone, Debug)]
enum Attitude {
    /// Roll, pitch, yaw, rad (any value: wild attitudes, and NaN quaternions when non-finite).
    Euler([f64; 3]),
    /// Raw coordinates (w, x, y, z), normalised as a driver would.
    Raw([f64; 4]),
}

impl Attitude {
    fn quat(&self) -> Quat {
        match *self {
            Attitude::Euler([r, p, y]) => Quat::from_euler_angles(r, p, y),
            Attitude::Raw([w, x, y, z]) => Quat::new_normalize(Quaternion::new(w, x, y, z)),
        }
    }
}

#[derive(Clone, Debug)]
struct WildStep {
    /// Advance of the onboard clock (0: a repeated stamp; negative: backwards).
    dt: f64,
    /// IMU: stamp offset from the clock, specific force, rate.
    imu: Option<(f64, [f64; 3], [f64; 3])>,
    /// Motion capture: age of the capture stamp, position, attitude.
    mocap: Option<(f64, [f64; 3], Attitude)>,
    /// Servo current and position.
    servo: [f64; 2],
}

fn attitude(non_finite: bool) -> BoxedStrategy<Attitude> {
    let v = values(non_finite);
    let raw: BoxedStrategy<[f64; 4]> = if non_finite {
        prop::array::uniform4(v.clone()).boxed()
    } else {
        // A unit quaternion from finite coordinates that are not all (nearly) zero.
        (prop::array::uniform4(-1e3..1e3f64), 0usize..4, 0.01..1e3f64)
            .prop_map(|(mut c, i, big)| {
                c[i] = big;
                c
            })
            .boxed()
    };
    prop_oneof![
        vec3_of(&v).prop_map(Attitude::Euler),
        raw.prop_map(Attitude::Raw)
    ]
    .boxed()
}

fn wild_step(non_finite: bool) -> impl Strategy<Value = WildStep> {
    let v = values(non_finite);
    let dt = prop_oneof![
        6 => Just(0.004),
        1 => Just(0.0),
        1 => -0.1..0.1f64,
        1 => v.clone(),
    ];
    let offset = prop_oneof![3 => Just(0.0), 1 => -0.01..0.01f64, 1 => v.clone()];
    let age = prop_oneof![3 => 0.0..0.05f64, 1 => v.clone()];
    let accel = prop_oneof![
        2 => (-3.0..3.0f64, -3.0..3.0f64, 5.0..15.0f64).prop_map(|(x, y, z)| [x, y, z]),
        1 => vec3_of(&v),
    ];
    let imu = prop::option::weighted(0.8, (offset, accel, vec3_of(&v)));
    let position = prop_oneof![
        2 => (0.5..1.5f64, -0.3..0.3f64, 1.2..1.8f64).prop_map(|(x, y, z)| [x, y, z]),
        1 => vec3_of(&v),
    ];
    let mocap = prop::option::weighted(0.5, (age, position, attitude(non_finite)));
    (dt, imu, mocap, prop::array::uniform2(v)).prop_map(|(dt, imu, mocap, servo)| WildStep {
        dt,
        imu,
        mocap,
        servo,
    })
}

fn run_wild(rate_hz: f64, steps: &[WildStep]) -> Result<(), TestCaseError> {
    let mut ap = autopilot(rate_hz);
    let mut chk = Checker::new(&ap);
    let mut t = 0.0;
    for (k, s) in steps.iter().enumerate() {
        t += s.dt;
        let inp = Inputs {
            t,
            imu: s.imu.map(|(off, a, g)| ImuSample {
                t: t + off,
                accel_b: Vec3::from(a),
                gyro_b: Vec3::from(g),
            }),
            mocap: s.mocap.as_ref().map(|(age, p, q)| MocapSample {
                t_capture: t - age,
                p_wb: Vec3::from(*p),
                q_wb: q.quat(),
            }),
            servo: ServoFeedback {
                current: s.servo[0],
                position: s.servo[1],
            },
        };
        let out = ap.step(&inp);
        chk.check(k, &ap, &out)?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// A vehicle held still in front of the wall, with glitches.

/// splitmix64: the sensor noise of a scenario, reproducible from its seed.
struct Noise(u64);

impl Noise {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [-a, a].
    fn sym(&mut self, a: f64) -> f64 {
        let u = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        a * (2.0 * u - 1.0)
    }
    fn vec(&mut self, a: f64) -> Vec3 {
        Vec3::new(self.sym(a), self.sym(a), self.sym(a))
    }
}

#[derive(Clone, Debug)]
enum GlitchKind {
    NoImu,
    NoMocap,
    /// The clock stands still (every stamp repeated).
    FrozenClock,
    /// The clock jumps by this much once, then runs on from there.
    ClockJump(f64),
    /// IMU stamps off by this much.
    ImuStamp(f64),
    /// Capture stamps this much older.
    MocapAge(f64),
    Accel([f64; 3]),
    Gyro([f64; 3]),
    Pose([f64; 3]),
    Attitude(Attitude),
    Servo([f64; 2]),
}

#[derive(Clone, Debug)]
struct Glitch {
    at: usize,
    len: usize,
    kind: GlitchKind,
}

#[derive(Clone, Debug)]
struct Scenario {
    seed: u64,
    steps: usize,
    /// TCP position in H where the vehicle is held, m.
    hold: [f64; 3],
    /// Extra specific force along the wall normal, m/s^2.
    push: f64,
    /// Servo current, A (0.35 is above the tightening limit of the default manipulator).
    servo_current: f64,
    /// Screwdriver shaft rate, rad/s.
    servo_rate: f64,
    glitches: Vec<Glitch>,
}

fn glitch(non_finite: bool, steps: usize) -> impl Strategy<Value = Glitch> {
    let v = values(non_finite);
    let kind = prop_oneof![
        Just(GlitchKind::NoImu),
        Just(GlitchKind::NoMocap),
        Just(GlitchKind::FrozenClock),
        v.clone().prop_map(GlitchKind::ClockJump),
        prop_oneof![-1.0..1.0f64, v.clone()].prop_map(GlitchKind::ImuStamp),
        prop_oneof![-1.0..1.0f64, v.clone()].prop_map(GlitchKind::MocapAge),
        vec3_of(&v).prop_map(GlitchKind::Accel),
        vec3_of(&v).prop_map(GlitchKind::Gyro),
        vec3_of(&v).prop_map(GlitchKind::Pose),
        attitude(non_finite).prop_map(GlitchKind::Attitude),
        prop::array::uniform2(v).prop_map(GlitchKind::Servo),
    ];
    let len = prop_oneof![3 => 1usize..20, 1 => 20usize..400];
    (0..steps, len, kind).prop_map(|(at, len, kind)| Glitch { at, len, kind })
}

fn scenario(non_finite: bool, steps: usize) -> impl Strategy<Value = Scenario> {
    (
        any::<u64>(),
        prop_oneof![2 => Just(0.5), 1 => -0.02..0.6f64],
        prop::array::uniform2(-0.05..0.05f64),
        prop_oneof![Just(0.0), -3.0..3.0f64],
        prop_oneof![Just(0.35), Just(0.0), -1.0..1.0f64],
        prop_oneof![Just(0.0), Just(1.25), -3.0..3.0f64],
        prop::collection::vec(glitch(non_finite, steps), 0..8),
    )
        .prop_map(
            move |(seed, x, yz, push, servo_current, servo_rate, glitches)| Scenario {
                seed,
                steps,
                hold: [x, yz[0], yz[1]],
                push,
                servo_current,
                servo_rate,
                glitches,
            },
        )
}

struct Run {
    visited: [bool; 6],
    pairs: Vec<(MissionState, MissionState)>,
    ended: bool,
}

fn run_scenario(sc: &Scenario) -> Result<Run, TestCaseError> {
    let mut ap = autopilot(250.0);
    let mut chk = Checker::new(&ap);
    let dt = ap.dt();
    let p_bt = Vec3::from(ap.params().vehicle.p_bt);
    let p_wb = ap.p_wh() + Vec3::from(sc.hold) - p_bt;
    let mut noise = Noise(sc.seed);
    let mut t = 0.0;
    let mut ended = false;
    for k in 0..sc.steps {
        let active: Vec<&GlitchKind> = sc
            .glitches
            .iter()
            .filter(|g| k >= g.at && k < g.at + g.len)
            .map(|g| &g.kind)
            .collect();
        let frozen = active.iter().any(|g| matches!(g, GlitchKind::FrozenClock));
        if k > 0 && !frozen {
            t += dt;
        }
        for g in &sc.glitches {
            if let GlitchKind::ClockJump(j) = g.kind
                && g.at == k
            {
                t += j;
            }
        }
        let mut imu = Some(ImuSample {
            t,
            accel_b: Vec3::new(sc.push, 0.0, GRAVITY) + noise.vec(0.03),
            gyro_b: noise.vec(0.003),
        });
        // Motion capture at 100 Hz, 10 ms old.
        let mut mocap = ((k * 2) % 5 < 2).then(|| MocapSample {
            t_capture: t - 0.01,
            p_wb: p_wb + noise.vec(3e-4),
            q_wb: Quat::from_scaled_axis(noise.vec(1e-3)),
        });
        let mut servo = ServoFeedback {
            current: sc.servo_current + noise.sym(0.005),
            position: sc.servo_rate * t,
        };
        for g in &active {
            match g {
                GlitchKind::NoImu => imu = None,
                GlitchKind::NoMocap => mocap = None,
                GlitchKind::FrozenClock | GlitchKind::ClockJump(_) => {}
                GlitchKind::ImuStamp(d) => {
                    if let Some(s) = imu.as_mut() {
                        s.t += d;
                    }
                }
                GlitchKind::MocapAge(d) => {
                    if let Some(s) = mocap.as_mut() {
                        s.t_capture -= d;
                    }
                }
                GlitchKind::Accel(a) => {
                    if let Some(s) = imu.as_mut() {
                        s.accel_b = Vec3::from(*a);
                    }
                }
                GlitchKind::Gyro(a) => {
                    if let Some(s) = imu.as_mut() {
                        s.gyro_b = Vec3::from(*a);
                    }
                }
                GlitchKind::Pose(p) => {
                    if let Some(s) = mocap.as_mut() {
                        s.p_wb = Vec3::from(*p);
                    }
                }
                GlitchKind::Attitude(q) => {
                    if let Some(s) = mocap.as_mut() {
                        s.q_wb = q.quat();
                    }
                }
                GlitchKind::Servo([c, p]) => {
                    servo = ServoFeedback {
                        current: *c,
                        position: *p,
                    }
                }
            }
        }
        let out = ap.step(&Inputs {
            t,
            imu,
            mocap,
            servo,
        });
        chk.check(k, &ap, &out)?;
        if out.end.is_some() {
            ended = true;
        }
    }
    Ok(Run {
        visited: chk.visited,
        pairs: chk.pairs,
        ended,
    })
}

/// The held-still harness is worth its glitches only if it reaches the deep states.
#[test]
fn held_vehicle_visits_every_state() {
    use MissionState::*;
    let held = |servo_current, servo_rate| Scenario {
        seed: 7,
        steps: 4000,
        hold: [0.5, 0.0, 0.0],
        push: 0.0,
        servo_current,
        servo_rate,
        glitches: Vec::new(),
    };
    // The servo stalls at once: the screw "jams", the vehicle detaches and comes home.
    let run = run_scenario(&held(0.35, 0.0)).unwrap();
    assert!(run.visited.iter().all(|&v| v), "visited {:?}", run.visited);
    assert!(
        run.pairs.contains(&(Screwing, Detaching)),
        "{:?}",
        run.pairs
    );
    assert!(run.ended, "the jammed mission never came home");
    // The servo turns freely but the tip does not advance: back to the search.
    let run = run_scenario(&held(0.0, 1.25)).unwrap();
    assert!(
        run.pairs.contains(&(Screwing, SearchPattern)),
        "{:?}",
        run.pairs
    );
}

/// Found by the properties below: one IMU sample of -f64::MAX m/s^2 right after the first pose
/// left the estimate finite (a velocity of -7e305 m/s), the controller asked for a finite force
/// of ~2e307 N, and `J^-1 w` overflowed in the allocator: inf times a zero scale, NaN commands.
#[test]
fn huge_acceleration_after_the_first_pose_gives_bounded_commands() {
    let mut ap = autopilot(250.0);
    let mut chk = Checker::new(&ap);
    let p_wb = Vec3::new(1.15, 0.0, 1.5);
    for (k, accel_x) in [0.0, -f64::MAX, -f64::MAX, 0.0].into_iter().enumerate() {
        let t = k as f64 * 0.004;
        let out = ap.step(&Inputs {
            t,
            imu: Some(ImuSample {
                t,
                accel_b: Vec3::new(accel_x, 0.0, GRAVITY),
                gyro_b: Vec3::zeros(),
            }),
            mocap: (k == 0).then(|| MocapSample {
                t_capture: t,
                p_wb,
                q_wb: Quat::identity(),
            }),
            servo: ServoFeedback::default(),
        });
        chk.check(k, &ap, &out).unwrap();
    }
}

/// Found by `hole_detector_outputs_stay_bounded`: the wall estimate, documented NaN-free, became
/// -inf (then NaN) when two sliding samples were too far apart for `x - wall_x` to be finite.
#[test]
fn wall_estimate_stays_finite_between_extreme_samples() {
    let mut d = HoleDetector::new(HoleParams::default());
    for x in [1e300, -f64::MAX, 0.0] {
        let out = d.step(
            0.004,
            &HoleInput {
                p_tcp: [x, 0.0, 0.0],
                lateral_speed: 1.0,
                contact_time: None,
                learn_wall: true,
            },
        );
        assert!(out.wall_x.is_finite(), "{out:?}");
    }
}

// Whole-autopilot properties. Case counts keep the file under ~10 s in the optimised test
// profile; raise PROPTEST_CASES to search longer.
proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn finite_random_steps_give_bounded_commands_and_legal_transitions(
        rate in prop::sample::select(vec![50.0, 100.0, 250.0, 500.0]),
        steps in prop::collection::vec(wild_step(false), 1..400),
    ) {
        run_wild(rate, &steps)?;
    }

    #[test]
    fn non_finite_random_steps_give_bounded_commands_and_legal_transitions(
        rate in prop::sample::select(vec![50.0, 100.0, 250.0, 500.0]),
        steps in prop::collection::vec(wild_step(true), 1..400),
    ) {
        run_wild(rate, &steps)?;
    }
}

proptest! {
    #![proptest_config(config(96))]

    #[test]
    fn held_vehicle_with_finite_glitches_stays_bounded_and_legal(sc in scenario(false, 3000)) {
        run_scenario(&sc)?;
    }

    #[test]
    fn held_vehicle_with_non_finite_glitches_stays_bounded_and_legal(sc in scenario(true, 3000)) {
        run_scenario(&sc)?;
    }
}

// ---------------------------------------------------------------------------------------------
// Units.

fn geometry() -> impl Strategy<Value = RotorGeometry> {
    (
        0.1..2.0f64,
        1.5..59.0f64,
        -360.0..360.0f64,
        1e-6..1e-4f64,
        1e-3..0.1f64,
        0.0..500.0f64,
        1.0..3000.0f64,
    )
        .prop_map(
            |(arm_length, tilt_deg, first_azimuth_deg, kf, dtt, speed_min, span)| RotorGeometry {
                arm_length,
                tilt_deg,
                first_azimuth_deg,
                thrust_coefficient: kf,
                drag_to_thrust: dtt,
                speed_min,
                speed_max: speed_min + span,
            },
        )
}

fn wrench() -> impl Strategy<Value = [f64; 6]> {
    let v = prop_oneof![
        2 => -100.0..100.0f64,
        1 => any_value(),
    ];
    prop::array::uniform6(v)
}

proptest! {
    #![proptest_config(config(2000))]

    #[test]
    fn allocation_is_within_the_rotor_limits_for_any_wrench(
        g in prop_oneof![Just(RotorGeometry::default()), geometry()],
        w in wrench(),
    ) {
        let Some(a) = Allocator::new(g) else {
            return Err(TestCaseError::reject("singular geometry"));
        };
        let out = a.allocate(&Vector6::from(w));
        for &s in &out.speeds {
            prop_assert!(
                s.is_finite() && s >= g.speed_min && s <= g.speed_max,
                "wrench {:?}: speeds {:?} outside [{}, {}]",
                w,
                out.speeds,
                g.speed_min,
                g.speed_max
            );
        }
        prop_assert!(out.lateral_scale.is_finite() && (0.0..=1.0).contains(&out.lateral_scale));
        prop_assert!(out.torque_scale.is_finite() && (0.0..=1.0).contains(&out.torque_scale));
    }
}

proptest! {
    #![proptest_config(config(500))]

    #[test]
    fn sliding_extrema_match_brute_force_over_finite_samples(
        xs in prop::collection::vec(any_value(), 0..200),
        len in 0usize..80,
    ) {
        // One sample a second: a window of `window` seconds holds the last `window` samples; a
        // non-finite one is not kept but its second passes.
        const N: usize = 64;
        let window = len.clamp(1, N);
        let mut w = SlidingExtrema::<N>::new(window as f64);
        let mut pushed: Vec<Option<f64>> = Vec::new();
        for &x in &xs {
            w.push(x, 1.0);
            pushed.push(x.is_finite().then_some(x));
            prop_assert_eq!(w.full(), pushed.len() >= window);
            let tail: Vec<f64> = pushed[pushed.len().saturating_sub(window)..]
                .iter()
                .flatten()
                .copied()
                .collect();
            if tail.is_empty() {
                prop_assert_eq!((w.max(), w.min()), (0.0, 0.0));
            } else {
                let mx = tail.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let mn = tail.iter().copied().fold(f64::INFINITY, f64::min);
                prop_assert_eq!(w.max(), mx);
                prop_assert_eq!(w.min(), mn);
                prop_assert!(w.spread() >= 0.0);
            }
        }
    }

    #[test]
    fn contact_detector_outputs_stay_bounded(
        steps in prop::collection::vec(
            (prop::array::uniform4(any_value()), any::<bool>()),
            1..400,
        ),
        dt in prop_oneof![Just(0.004), 1e-4..0.02f64],
    ) {
        let mut d = ContactDetector::new(ContactParams::default());
        for ([p, p_des, v_des, f], use_pe) in steps {
            let out = d.step(
                dt,
                &ContactInput {
                    p_tcp_x: p,
                    p_tcp_des_x: p_des,
                    v_tcp_des_x: v_des,
                    f_x: f,
                    use_position_error: use_pe,
                },
            );
            prop_assert!(out.confidence.is_finite() && out.confidence.abs() <= 1.0, "{:?}", out);
            for x in [out.dp_perp, out.envelope, out.force] {
                prop_assert!(x.is_finite() && x.abs() <= 1.0, "{:?}", out);
            }
            prop_assert!(out.contact_time.is_finite() && out.contact_time >= 0.0, "{:?}", out);
            prop_assert!(out.in_contact || out.contact_time == 0.0, "{:?}", out);
        }
    }

    #[test]
    fn hole_detector_outputs_stay_bounded(
        steps in prop::collection::vec(
            (
                prop::array::uniform3(any_value()),
                any_value(),
                prop::option::of(any_value()),
                any::<bool>(),
            ),
            1..400,
        ),
    ) {
        let params = HoleParams::default();
        let mut d = HoleDetector::new(params);
        for (p, speed, contact_time, learn_wall) in steps {
            let out = d.step(
                0.004,
                &HoleInput {
                    p_tcp: p,
                    lateral_speed: speed,
                    contact_time,
                    learn_wall,
                },
            );
            prop_assert!(out.confidence.is_finite() && out.confidence.abs() <= 1.0, "{:?}", out);
            prop_assert!(out.envelope.is_finite() && out.envelope.abs() <= 1.0, "{:?}", out);
            prop_assert!(
                out.wall_distance.is_none_or(|x| x.is_finite() && x.abs() <= 1.0),
                "{:?}",
                out
            );
            prop_assert!(out.above_time.is_finite() && out.above_time >= 0.0, "{:?}", out);
            prop_assert!(out.wall_x.is_finite(), "wall estimate {:?} after {:?}", out, p);
            if out.in_hole {
                prop_assert!(contact_time.is_some_and(|t| t >= params.contact_hold_s));
                prop_assert!(out.above_time >= params.hold_s);
            }
        }
    }

    #[test]
    fn search_pattern_stays_on_the_plate(
        kind in prop_oneof![Just(PatternKind::Star), Just(PatternKind::Spiral), Just(PatternKind::Coverage)],
        s in prop_oneof![-1.0..10.0f64, 0.0..1e7f64],
        half in 0.01..0.2f64,
        centre in prop::array::uniform2(-1.0..1.0f64),
    ) {
        let b = PlateBounds {
            y_min: -half - centre[0] * half,
            y_max: half - centre[0] * half,
            z_min: -half - centre[1] * half,
            z_max: half - centre[1] * half,
        };
        let pat = SearchPattern::new(SearchParams { pattern: kind, ..SearchParams::default() }, b);
        let pt = pat.at(s);
        prop_assert!(pt.p.iter().chain(pt.v.iter()).all(|x| x.is_finite()), "{:?}", pt);
        prop_assert!(pt.p[0] >= b.y_min && pt.p[0] <= b.y_max, "{:?}", pt);
        prop_assert!(pt.p[1] >= b.z_min && pt.p[1] <= b.z_max, "{:?}", pt);
        prop_assert!(pt.v[0].hypot(pt.v[1]) <= SearchParams::default().speed * (1.0 + 1e-9));
    }
    #[test]
    fn coverage_search_reference_stays_on_its_map(
        tips in prop::collection::vec(
            (prop::array::uniform2(-0.2..0.2f64), prop::array::uniform2(-1.0..1.0f64), any::<bool>()),
            1..300,
        ),
        gaussian in any::<bool>(),
    ) {
        use aeroscrew_onboard::mission::{CoverageParams, CoverageSearch, HolePrior};
        let prior = if gaussian { HolePrior::gaussian(0.01) } else { HolePrior::default() };
        let b = PlateBounds { y_min: -0.1, y_max: 0.02, z_min: -0.1, z_max: 0.1 };
        let mut s = CoverageSearch::new(CoverageParams::default(), &prior, b);
        for (p, v, sliding) in tips {
            s.observe(p, v, sliding);
            let r = s.next(0.004, p);
            let (lo, hi) = s.map().bounds();
            prop_assert!(r.p.iter().chain(r.v.iter()).all(|x| x.is_finite()), "{:?}", r);
            prop_assert!(
                r.p[0] >= lo[0] - 1e-9 && r.p[0] <= hi[0] + 1e-9 && r.p[1] >= lo[1] - 1e-9 && r.p[1] <= hi[1] + 1e-9,
                "{:?} outside {:?}-{:?}", r, lo, hi
            );
            prop_assert!(s.map().remaining() <= s.map().prior_total() + 1e-6);
        }
    }
}

/// The control period comes from the onboard clock: PX4's stock 100 Hz stream of a 250 Hz IMU
/// (8 and 12 ms) steps 8 and 12 ms; a constant 250 Hz steps the nominal 4 ms even through the
/// rounding of the clock; a clock that stands still steps 0; a gap is capped.
#[test]
fn each_period_is_the_time_since_the_last_step() {
    let mut ap = autopilot(100.0);
    let step = |ap: &mut Autopilot, t: f64| {
        ap.step(&Inputs {
            t,
            imu: None,
            mocap: None,
            servo: ServoFeedback::default(),
        });
        ap.dt()
    };
    assert_eq!(step(&mut ap, 1.0), 0.01);
    assert!((step(&mut ap, 1.012) - 0.012).abs() < 1e-12);
    assert!((step(&mut ap, 1.020) - 0.008).abs() < 1e-12);
    assert_eq!(step(&mut ap, 1.020), 0.0);
    assert_eq!(step(&mut ap, 1.019), 0.0);
    assert_eq!(step(&mut ap, f64::NAN), 0.0);
    assert!((step(&mut ap, 2.0) - 4.0 * 0.01).abs() < 1e-12);
    let mut ap = autopilot(250.0);
    let mut t = 0.0;
    for _ in 0..1000 {
        assert_eq!(step(&mut ap, t), 0.004);
        t += 0.004;
    }
}
