//! The `aeroscrew` process as a user runs it, timed whole (start-up, the configuration, the
//! flights, the output): `cargo bench -p aeroscrew --bench process`.
//!
//! - `process/fly_seed_1`: `aeroscrew fly --seed 1`, the README's timing command. Criterion's
//!   element rate is simulated milliseconds per second of wall clock, so 1,000 elem/s is real
//!   time; the target is 1,500 x (1.5 M elem/s). Measured with `perf stat -r 10`: 0.130 s (843 x)
//!   before the onboard step's first savings, 0.094 s (1146 x) after the second.
//! - `process/campaign_200_flights_2_threads`: `aeroscrew campaign --flights 200 --seed 1
//!   --threads 2`, the element rate in flights per second. The target is 30 flights/s on 2 cores
//!   (for 1000 flights, which is too long a sample for criterion; 200 flights amortise the start
//!   the same way to within about 1 %). `campaign --flights 1000 --threads 2` measured 24.8
//!   flights/s before the onboard step's savings and 29.6 after. The progress bar is drawn only
//!   to a terminal, so it is hidden here; on a terminal it redraws at most 20 times a second.
//!
//! The binary is the one cargo builds for this bench (the `bench` profile: release).

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

const BIN: &str = env!("CARGO_BIN_EXE_aeroscrew");

/// Runs `aeroscrew ARGS` to completion, its stdout kept; panics (failing the bench) on an exit
/// code other than 0.
fn run(args: &[&str]) -> Vec<u8> {
    let out = Command::new(BIN)
        .args(args)
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()
        .expect("aeroscrew runs");
    assert!(out.status.success(), "aeroscrew {args:?}: {}", out.status);
    out.stdout
}

/// The simulated seconds of `fly --seed 1`, from its own JSON summary.
fn simulated_s() -> f64 {
    let json = run(&["fly", "--seed", "1", "--json"]);
    let summary: serde_json::Value = serde_json::from_slice(&json).expect("fly --json is JSON");
    summary["mission_time_s"]
        .as_f64()
        .expect("mission_time_s, a number, in fly --json")
}

fn process(c: &mut Criterion) {
    let sim_s = simulated_s();
    eprintln!("fly --seed 1: {sim_s:.3} s simulated");
    let mut g = c.benchmark_group("process");
    g.sample_size(20).measurement_time(Duration::from_secs(10));
    g.throughput(Throughput::Elements((sim_s * 1e3).round() as u64));
    g.bench_function("fly_seed_1", |b| b.iter(|| run(&["fly", "--seed", "1"])));

    let dir = tempfile::tempdir().expect("a temporary directory");
    let out = dir.path().join("campaign");
    let out = out.to_str().expect("a UTF-8 path");
    let flights = 200;
    g.sample_size(10).measurement_time(Duration::from_secs(60));
    g.throughput(Throughput::Elements(flights));
    g.bench_function("campaign_200_flights_2_threads", |b| {
        b.iter_batched(
            // A fresh directory each time (outside the timing), so that every sample flies
            // every flight.
            || {
                if Path::new(out).exists() {
                    std::fs::remove_dir_all(out).expect("remove the last campaign");
                }
            },
            |()| {
                run(&[
                    "campaign",
                    "--flights",
                    &flights.to_string(),
                    "--seed",
                    "1",
                    "--threads",
                    "2",
                    "--out",
                    out,
                ])
            },
            BatchSize::PerIteration,
        )
    });
    g.finish();
}

criterion_group!(benches, process);
criterion_main!(benches);
