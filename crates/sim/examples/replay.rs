//! Replay body-frame wrench sequences through this simulator's own rigid-body and wall code, for
//! cross-checks against other simulators (`tools/crosscheck/compare.py`):
//! `cargo run --release -p aeroscrew-sim --example replay -- INPUT.json` (or `-` for stdin).
//!
//! Input (JSON):
//! ```json
//! {
//!   "dt": 0.001,
//!   "mass": 5.25, "inertia": [0.18, 0.18, 0.32],
//!   "cases": [{
//!     "name": "free_flight", "duration": 5.0, "gravity": true,
//!     "p0": [0, 0, 1], "v0": [0, 0, 0], "q0": [1, 0, 0, 0], "omega0": [0, 0, 0],
//!     "wrench": [{"t": 0.0, "force_b": [0, 0, 51.5], "torque_b": [0.01, 0, 0]}],
//!     "record_every": 10,
//!     "wall": {"params": {}, "hole": [0.08, 0.08], "p_bt": [-0.65, 0, 0]},
//!     "timing_repeats": 20
//!   }],
//!   "mission_timing": {"hole": [0, 0], "seed": 1, "repeats": 5}
//! }
//! ```
//! `wrench` is piecewise constant: each entry holds from its `t` until the next one's. The
//! optional `wall` puts the crate's [`Wall`] in the world (its `params` are [`WallParams`], the
//! defaults where left out) with the contact point `p_bt` in the body frame: the TCP of the
//! vehicle, or any point for a point contact. Omit it for free flight. `omega0` is in the body
//! frame, `q0` is q_WB as (w, x, y, z).
//!
//! Output (JSON on stdout): per case the samples `t`, `p`, `q` (w, x, y, z), `v`, `omega`, and with
//! a wall `normal` (N), `friction` (the tangential contact force in W, N) and `tcp` (the contact
//! point in W); and, with `timing_repeats` > 0, `ns_per_step`: the median over that many
//! unrecorded repeats of the case of the wall-clock time of one step (wall contact and rigid body).
//! The optional `mission_timing` flies the default mission (`fly`, the hole given) `repeats` times
//! on one thread and reports the median wall-clock time, also per simulated second.

use aeroscrew_onboard::math::{Mat3, Quat, Vec3};
use aeroscrew_sim::rigid_body::{MassProperties, RigidBody};
use aeroscrew_sim::wall::{ScrewParams, Wall, WallParams};
use aeroscrew_sim::{FlightSpec, SimConfig, fly};
use serde::{Deserialize, Serialize};
use std::io::Read;
use std::time::Instant;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Input {
    dt: f64,
    mass: f64,
    inertia: [f64; 3],
    #[serde(default)]
    cases: Vec<Case>,
    /// Also time whole missions (`fly`, default configuration) for speed comparisons.
    #[serde(default)]
    mission_timing: Option<MissionTiming>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MissionTiming {
    /// True hole from the plate centre (y, z), m.
    hole: [f64; 2],
    #[serde(default = "one_u64")]
    seed: u64,
    #[serde(default = "one")]
    repeats: usize,
}

#[derive(Serialize)]
struct MissionTimingResult {
    hole: [f64; 2],
    seed: u64,
    repeats: usize,
    outcome: &'static str,
    mission_time_s: f64,
    /// Median wall-clock time of one whole mission, s.
    wall_s: f64,
    /// The same per simulated second.
    wall_s_per_sim_s: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Case {
    name: String,
    duration: f64,
    #[serde(default = "yes")]
    gravity: bool,
    #[serde(default)]
    p0: [f64; 3],
    #[serde(default)]
    v0: [f64; 3],
    #[serde(default = "identity")]
    q0: [f64; 4],
    #[serde(default)]
    omega0: [f64; 3],
    wrench: Vec<WrenchSegment>,
    #[serde(default = "one")]
    record_every: usize,
    #[serde(default)]
    wall: Option<WallSpec>,
    #[serde(default)]
    timing_repeats: usize,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
struct WrenchSegment {
    t: f64,
    #[serde(default)]
    force_b: [f64; 3],
    #[serde(default)]
    torque_b: [f64; 3],
}

#[derive(Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
struct WallSpec {
    #[serde(default)]
    params: WallParams,
    #[serde(default)]
    hole: [f64; 2],
    p_bt: [f64; 3],
}

fn yes() -> bool {
    true
}
fn one() -> usize {
    1
}
fn one_u64() -> u64 {
    1
}
fn identity() -> [f64; 4] {
    [1.0, 0.0, 0.0, 0.0]
}

#[derive(Serialize, Default)]
struct Trajectory {
    name: String,
    dt: f64,
    steps: usize,
    t: Vec<f64>,
    p: Vec<[f64; 3]>,
    q: Vec<[f64; 4]>,
    v: Vec<[f64; 3]>,
    omega: Vec<[f64; 3]>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    normal: Vec<f64>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    friction: Vec<[f64; 3]>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    tcp: Vec<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    ns_per_step: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    timing_repeats: Option<usize>,
}

#[derive(Serialize)]
struct Output {
    simulator: &'static str,
    integrator: &'static str,
    cases: Vec<Trajectory>,
    #[serde(skip_serializing_if = "Option::is_none")]
    mission_timing: Option<MissionTimingResult>,
}

fn a3(v: &Vec3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// The wrench segment in force at step `k` (the one with the largest start time not after the
/// step's start), found by a cursor that only moves forward.
fn segment_at(wrench: &[WrenchSegment], cursor: &mut usize, t: f64) -> WrenchSegment {
    while *cursor + 1 < wrench.len() && wrench[*cursor + 1].t <= t + 1e-12 {
        *cursor += 1;
    }
    wrench[*cursor]
}

/// Run one case; record every `record_every` steps when `record` (else only time it).
fn run(case: &Case, dt: f64, mp: &MassProperties, record: bool) -> Trajectory {
    let steps = (case.duration / dt).round() as usize;
    let q0 = Quat::from_quaternion(nalgebra::Quaternion::new(
        case.q0[0], case.q0[1], case.q0[2], case.q0[3],
    ));
    let mut body = RigidBody {
        p: Vec3::from(case.p0),
        v: Vec3::from(case.v0),
        q: q0,
        omega: Vec3::from(case.omega0),
        a: Vec3::zeros(),
        drift: Vec3::zeros(),
    };
    let mut wall = case
        .wall
        .map(|w| Wall::new(w.params, ScrewParams::default(), w.hole));
    let p_bt = case.wall.map_or(Vec3::zeros(), |w| Vec3::from(w.p_bt));
    let mut out = Trajectory {
        name: case.name.clone(),
        dt,
        steps,
        ..Trajectory::default()
    };
    let mut cursor = 0;
    let every = case.record_every.max(1);
    let record_sample =
        |out: &mut Trajectory, k: usize, body: &RigidBody, c: Option<(f64, Vec3, Vec3)>| {
            out.t.push(k as f64 * dt);
            out.p.push(a3(&body.p));
            out.q.push([body.q.w, body.q.i, body.q.j, body.q.k]);
            out.v.push(a3(&body.v));
            out.omega.push(a3(&body.omega));
            if let Some((n, f, tcp)) = c {
                out.normal.push(n);
                out.friction.push(a3(&f));
                out.tcp.push(a3(&tcp));
            }
        };
    let mut last_contact = wall
        .as_ref()
        .map(|_| (0.0, Vec3::zeros(), body.p + body.rotation() * p_bt));
    if record {
        record_sample(&mut out, 0, &body, last_contact);
    }
    for k in 0..steps {
        let t = k as f64 * dt;
        let seg = segment_at(&case.wrench, &mut cursor, t);
        let r_wb: Mat3 = body.rotation();
        let mut f_w = r_wb * Vec3::from(seg.force_b);
        let mut tau_b = Vec3::from(seg.torque_b);
        if let Some(w) = wall.as_mut() {
            let p_wt = body.p + r_wb * p_bt;
            let v_wt = body.v + r_wb * body.omega.cross(&p_bt);
            let c = w.step(dt, &p_wt, &v_wt, 0.0, 0.0);
            f_w += c.force_w;
            tau_b += p_bt.cross(&(r_wb.transpose() * c.force_w));
            last_contact = Some((c.normal, plate_tangential(w, &c.force_w), p_wt));
        }
        body.step(dt, mp, &f_w, &tau_b, case.gravity);
        if record && (k + 1) % every == 0 {
            let c = last_contact.map(|(n, f, _)| (n, f, body.p + body.rotation() * p_bt));
            record_sample(&mut out, k + 1, &body, c);
        }
    }
    // Keep the optimiser from dropping an unrecorded run.
    std::hint::black_box(&body);
    out
}

/// The part of a W force tangential to the plate.
fn plate_tangential(w: &Wall, f_w: &Vec3) -> Vec3 {
    // `to_plate` is R_WP^T (p - p_WP): on differences it rotates W vectors into the plate frame.
    let origin = w.to_plate(&Vec3::zeros());
    let normal_of = |v: &Vec3| w.to_plate(v).x - origin.x;
    // The plate normal in W, R_WP e_x, has the components (R_WP^T e_i) . e_x.
    let n_w = Vec3::new(
        normal_of(&Vec3::x()),
        normal_of(&Vec3::y()),
        normal_of(&Vec3::z()),
    );
    f_w - n_w * normal_of(f_w)
}

/// Fly the mission `repeats` times on this thread; the median wall-clock time.
fn time_missions(m: &MissionTiming) -> MissionTimingResult {
    let spec = FlightSpec {
        config: SimConfig::default(),
        seed: m.seed,
        hole: Some(m.hole),
        start: None,
        record: false,
    };
    let mut walls = Vec::new();
    let mut last = None;
    for _ in 0..m.repeats.max(1) {
        let t0 = Instant::now();
        let r = fly(std::hint::black_box(&spec));
        walls.push(t0.elapsed().as_secs_f64());
        last = Some(r);
    }
    walls.sort_by(f64::total_cmp);
    let r = last.expect("at least one flight");
    let wall_s = walls[walls.len() / 2];
    MissionTimingResult {
        hole: m.hole,
        seed: m.seed,
        repeats: walls.len(),
        outcome: r.outcome.as_str(),
        mission_time_s: r.mission_time_s,
        wall_s,
        wall_s_per_sim_s: wall_s / r.mission_time_s.max(1e-9),
    }
}

fn main() {
    let path = std::env::args().nth(1).unwrap_or_else(|| {
        eprintln!("usage: replay INPUT.json   (or - for stdin)");
        std::process::exit(2);
    });
    let text = if path == "-" {
        let mut s = String::new();
        std::io::stdin().read_to_string(&mut s).expect("read stdin");
        s
    } else {
        std::fs::read_to_string(&path).unwrap_or_else(|e| {
            eprintln!("{path}: {e}");
            std::process::exit(2);
        })
    };
    let input: Input = serde_json::from_str(&text).unwrap_or_else(|e| {
        eprintln!("{path}: {e}");
        std::process::exit(2);
    });
    let dt_ok = input.dt.is_finite() && input.dt > 0.0;
    if !dt_ok || input.cases.iter().any(|c| c.wrench.is_empty()) {
        eprintln!("{path}: dt must be positive and every case needs at least one wrench segment");
        std::process::exit(2);
    }
    let mp = MassProperties::new(input.mass, Mat3::from_diagonal(&Vec3::from(input.inertia)));
    let mut cases = Vec::new();
    for case in &input.cases {
        let mut traj = run(case, input.dt, &mp, true);
        if case.timing_repeats > 0 {
            let mut per_step: Vec<f64> = (0..case.timing_repeats)
                .map(|_| {
                    let t0 = Instant::now();
                    let r = run(case, input.dt, &mp, false);
                    let el = t0.elapsed().as_secs_f64();
                    std::hint::black_box(r);
                    el * 1e9 / traj.steps.max(1) as f64
                })
                .collect();
            per_step.sort_by(f64::total_cmp);
            traj.ns_per_step = Some(per_step[per_step.len() / 2]);
            traj.timing_repeats = Some(case.timing_repeats);
        }
        cases.push(traj);
    }
    let mission_timing = input.mission_timing.as_ref().map(time_missions);
    let out = Output {
        simulator: "aeroscrew-sim",
        integrator: "semi-implicit Euler (translation), kick + implicit-midpoint drift (rotation)",
        cases,
        mission_timing,
    };
    println!("{}", serde_json::to_string(&out).expect("serialise"));
}
