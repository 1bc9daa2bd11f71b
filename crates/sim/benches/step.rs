//! One onboard control step and one simulator physics step, mid-search (in contact with the
//! plate, friction and the search pattern active): `cargo bench -p aeroscrew-sim --bench step`.

mod common;

use aeroscrew_onboard::ServoCommand;
use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

/// Every input of a recorded stretch replayed into a clone of the autopilot: the mean cost of a
/// step (throughput in steps).
fn mean_step(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    rec: &common::MidSearch,
) {
    g.throughput(Throughput::Elements(rec.inputs.len() as u64));
    g.bench_function(name, |b| {
        b.iter_batched_ref(
            || rec.flight.autopilot.clone(),
            |ap| {
                for inp in &rec.inputs {
                    black_box(ap.step(black_box(inp)));
                }
            },
            BatchSize::SmallInput,
        )
    });
}

fn onboard(c: &mut Criterion) {
    let rec = common::mid_search(1.0);
    let mut g = c.benchmark_group("autopilot_step");
    // Every input of one recorded second (250 steps: IMU in each, motion capture in 100 of them),
    // replayed into a clone of the autopilot: the mean cost of a step.
    mean_step(&mut g, "search_1s_250_steps", &rec);
    // One step with both an IMU sample and a motion-capture pose (the most expensive kind).
    let k = rec
        .inputs
        .iter()
        .position(|i| i.imu.is_some() && i.mocap.is_some())
        .expect("a step with IMU and mocap");
    let mut before = rec.flight.autopilot.clone();
    for inp in &rec.inputs[..k] {
        before.step(inp);
    }
    let inp = rec.inputs[k];
    g.throughput(Throughput::Elements(1));
    g.bench_function("search_step_imu_and_mocap", |b| {
        b.iter_batched_ref(
            || before.clone(),
            |ap| black_box(ap.step(black_box(&inp))),
            BatchSize::SmallInput,
        )
    });
    let inp_imu = rec.inputs[k + 1];
    assert!(inp_imu.mocap.is_none() && inp_imu.imu.is_some());
    let mut after = before.clone();
    after.step(&inp);
    g.bench_function("search_step_imu_only", |b| {
        b.iter_batched_ref(
            || after.clone(),
            |ap| black_box(ap.step(black_box(&inp_imu))),
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

/// The same mean step with the coverage search (the default): on its spiral 3 s into the search
/// (past the centre star), and filling gaps 100 s in (the planner then scores legs and transits
/// over the whole map), with the hole beyond the prior's disc so that the search goes on.
fn onboard_coverage(c: &mut Criterion) {
    let mut cfg = aeroscrew_sim::SimConfig::default();
    cfg.search.pattern = aeroscrew_onboard::mission::search::PatternKind::Coverage;
    // The onboard step is timed in the phase it names, whatever the world: with the rotor
    // vibration on (the default), a false hole detection started a hole test 11.8 s into this
    // flight, inside the spiral's recorded second, with the hole 4.5 cm away. So the phases are
    // recorded in the world of configs/ideal-world.toml (no vibration, the plate where the
    // mission believes it); the onboard step's cost does not depend on them.
    cfg.imu.vibration_accel = 0.0;
    cfg.wall = cfg.wall.without_pose_error();
    let mut g = c.benchmark_group("autopilot_step_coverage");
    for (name, hole, after) in [
        ("spiral_1s_250_steps", [0.025, 0.0], 3.0),
        ("gap_filling_1s_250_steps", [0.045, 0.0], 100.0),
    ] {
        let rec = common::mid_search_in(&cfg, hole, after, 1.0);
        assert_eq!(
            rec.flight.autopilot.coverage().filling_gaps(),
            after > 3.0,
            "{name}: the planner is not in the phase named"
        );
        assert!(
            !rec.flight.autopilot.coverage().in_centre_star(),
            "{name}: still on the centre star"
        );
        mean_step(&mut g, name, &rec);
    }
    g.finish();
}

/// The mean onboard step over a whole default mission (take-off to landing, every input that
/// `aeroscrew fly --seed 1` gives the autopilot, replayed into a fresh copy of it): the figure the
/// target of 1.0 us is set on. `step_times 1 5` measured 2.1 us before the onboard step's
/// savings and 1.79 us after their second round (9,839 callgrind instructions a step).
fn onboard_whole_mission(c: &mut Criterion) {
    let rec = common::whole_mission(&aeroscrew_sim::SimConfig::default(), 1);
    eprintln!(
        "whole mission, seed 1: {} onboard steps, {:.3} s simulated",
        rec.inputs.len(),
        rec.mission_s
    );
    let mut g = c.benchmark_group("autopilot_step_mission");
    g.sample_size(20)
        .measurement_time(std::time::Duration::from_secs(10));
    g.throughput(Throughput::Elements(rec.inputs.len() as u64));
    g.bench_function("whole_mission_seed_1", |b| {
        b.iter_batched_ref(
            || rec.start.clone(),
            |ap| {
                for inp in &rec.inputs {
                    black_box(ap.step(black_box(inp)));
                }
            },
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

fn physics(c: &mut Criterion) {
    // The star stretch of `common::mid_search`, with the rotor vibration of the default world.
    let mut cfg = aeroscrew_sim::SimConfig::default();
    cfg.search.pattern = aeroscrew_onboard::mission::search::PatternKind::Star;
    cfg.imu.vibration_accel = 2.0;
    let rec = common::mid_search_in(&cfg, [0.025, 0.0], 1.0, 1.0);
    let mut g = c.benchmark_group("physics_step");
    // 1000 steps of 1 ms (rigid body, rotors, wall contact with friction, servo, IMU and motion
    // capture sampling) under the rotor commands the autopilot gave over that second.
    g.throughput(Throughput::Elements(rec.rotor_cmds.len() as u64));
    let servo = ServoCommand::default();
    // The same stretch without the rotor vibration on the IMU (what the physics step cost before
    // issue 19), beside it in the same run.
    let mut quiet = rec.flight.world.clone();
    quiet.imu_mut().vibration = None;
    for (name, world) in [
        ("search_1s_1000_steps", &rec.flight.world),
        ("search_1s_1000_steps_no_vibration", &quiet),
    ] {
        g.bench_function(name, |b| {
            b.iter_batched_ref(
                || world.clone(),
                |w| {
                    for cmd in &rec.rotor_cmds {
                        black_box(w.sense());
                        w.physics(black_box(cmd), &servo);
                    }
                },
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

criterion_group!(
    benches,
    onboard,
    onboard_coverage,
    onboard_whole_mission,
    physics
);
criterion_main!(benches);
