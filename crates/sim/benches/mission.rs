//! Whole missions and campaign throughput: `cargo bench -p aeroscrew-sim --bench mission`.

use aeroscrew_sim::campaign::{Scenario, run};
use aeroscrew_sim::{FlightSpec, SimConfig, fly};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use std::time::Duration;

fn mission(c: &mut Criterion) {
    let spec = FlightSpec {
        config: SimConfig::default(),
        seed: 1,
        hole: Some([0.0, 0.0]),
        start: None,
        record: false,
    };
    let r = fly(&spec);
    // Elements = simulated milliseconds: criterion's element rate is simulated ms per second.
    let sim_ms = (r.mission_time_s * 1e3).round() as u64;
    eprintln!(
        "mission --hole 0,0: {} in {:.3} s simulated",
        r.outcome.as_str(),
        r.mission_time_s
    );
    let mut g = c.benchmark_group("mission");
    g.sample_size(20).measurement_time(Duration::from_secs(8));
    g.throughput(Throughput::Elements(sim_ms));
    g.bench_function("fly_hole_0_0", |b| {
        b.iter(|| black_box(fly(black_box(&spec))))
    });
    // `aeroscrew fly --seed 1` in this process (the hole that seed draws): the README's timing
    // mission without the process start and the output (`--bench process` times those too).
    let seed_1 = FlightSpec {
        hole: None,
        ..spec.clone()
    };
    let r = fly(&seed_1);
    eprintln!(
        "mission --seed 1: {} in {:.3} s simulated",
        r.outcome.as_str(),
        r.mission_time_s
    );
    g.throughput(Throughput::Elements((r.mission_time_s * 1e3).round() as u64));
    g.bench_function("fly_seed_1", |b| {
        b.iter(|| black_box(fly(black_box(&seed_1))))
    });
    g.finish();
}

fn campaign(c: &mut Criterion) {
    let cfg = SimConfig::default();
    let flights = 16;
    let mut g = c.benchmark_group("campaign");
    g.sample_size(10).measurement_time(Duration::from_secs(15));
    // Elements = flights: criterion's element rate is flights per second (all cores, rayon).
    g.throughput(Throughput::Elements(flights));
    g.bench_function("16_flights_standard", |b| {
        b.iter(|| black_box(run(&cfg, Scenario::Standard, 1, 0..flights, &|| {})))
    });
    g.finish();
}

criterion_group!(benches, mission, campaign);
criterion_main!(benches);
