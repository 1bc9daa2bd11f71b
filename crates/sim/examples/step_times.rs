//! The cost of every onboard control step over a whole mission: its mean, percentiles and the
//! worst step (a flight computer has a deadline, not a mean).
//!
//! ```sh
//! cargo run --release --example step_times -- [SEED] [REPEATS] [Y,Z]
//! ```
//!
//! Flies the default mission of `SEED` (default 1) with the hole `aeroscrew fly --seed SEED`
//! draws, or at `Y,Z` m from the plate centre (`aeroscrew fly --hole`), closed loop, recording every input the onboard software receives, then replays those inputs
//! `REPEATS` times (default 5) into fresh copies of the autopilot, timing each step on the
//! monotonic clock. The replay is deterministic (the same inputs give the same steps), so each
//! step's cost is taken as its least over the repeats: a step the scheduler interrupted in one
//! repeat is timed again in the next. The worst step is reported both ways (the least over the
//! repeats, and the raw largest of any repeat, which on a shared machine includes preemption).
//! The clock's own cost (two reads) is measured and subtracted. Prints one JSON object.

#[path = "../benches/common/mod.rs"]
mod common;

use std::hint::black_box;
use std::time::Instant;

use aeroscrew_sim::SimConfig;
use aeroscrew_sim::flight::drawn_hole;

fn main() {
    let mut args = std::env::args().skip(1);
    let seed: u64 = args
        .next()
        .map_or(1, |s| s.parse().expect("SEED: an integer"));
    let repeats: usize = args
        .next()
        .map_or(5, |s| s.parse().expect("REPEATS: an integer"));
    let cfg = SimConfig::default();
    let hole = args.next().map_or_else(
        || drawn_hole(&cfg, seed),
        |s| {
            let v: Vec<f64> = s
                .split(',')
                .map(|x| x.parse().expect("Y,Z: two numbers"))
                .collect();
            assert_eq!(v.len(), 2, "Y,Z: two numbers");
            [v[0], v[1]]
        },
    );
    let common::WholeMission {
        start,
        inputs,
        mission_s,
        last: closed_loop,
    } = common::whole_mission_at(&cfg, seed, hole);

    // The clock's cost: the least of many back-to-back pairs of reads.
    let clock_ns = (0..10_000)
        .map(|_| {
            let t0 = Instant::now();
            let t1 = Instant::now();
            (t1 - t0).as_nanos() as f64
        })
        .fold(f64::INFINITY, f64::min);

    let n = inputs.len();
    let mut least = vec![f64::INFINITY; n];
    let mut raw_max: f64 = 0.0;
    let mut replay_means = Vec::new();
    // Per step: whether it planned a coverage leg, and in which phase (the last repeat's).
    let mut planned = vec![(false, false); n];
    for _ in 0..repeats.max(1) {
        let mut ap = start.clone();
        let t_all = Instant::now();
        for (k, inp) in inputs.iter().enumerate() {
            let legs = ap.coverage().legs();
            let t0 = Instant::now();
            black_box(ap.step(black_box(inp)));
            let dt = (t0.elapsed().as_nanos() as f64 - clock_ns).max(0.0);
            least[k] = least[k].min(dt);
            raw_max = raw_max.max(dt);
            planned[k] = (ap.coverage().legs() != legs, ap.coverage().filling_gaps());
        }
        replay_means.push(t_all.elapsed().as_nanos() as f64 / n as f64);
        assert_eq!(
            ap.telemetry().rotor_speeds,
            closed_loop.telemetry().rotor_speeds,
            "the replay is not deterministic"
        );
    }
    let mut sorted = least.clone();
    sorted.sort_by(f64::total_cmp);
    let pct = |p: f64| sorted[((p * (n - 1) as f64).round() as usize).min(n - 1)];
    let mean = least.iter().sum::<f64>() / n as f64;
    let worst_k = (0..n)
        .max_by(|&a, &b| least[a].total_cmp(&least[b]))
        .unwrap_or(0);
    let worst_t = inputs.get(worst_k).map_or(0.0, |i| i.t);
    let worst_mocap = inputs.get(worst_k).is_some_and(|i| i.mocap.is_some());
    let best_replay = replay_means.iter().copied().fold(f64::INFINITY, f64::min);
    // The five worst steps: when, and what they did.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| least[b].total_cmp(&least[a]));
    let worst: Vec<String> = order
        .iter()
        .take(5)
        .map(|&k| {
            format!(
                "{{\"t\": {:.3}, \"ns\": {:.0}, \"mocap\": {}, \"planned_leg\": {}, \"filling_gaps\": {}}}",
                inputs[k].t,
                least[k],
                inputs[k].mocap.is_some(),
                planned[k].0,
                planned[k].1
            )
        })
        .collect();
    // Mean over the steps that planned a coverage leg, and over the others.
    let (mut plan_sum, mut plan_n) = (0.0, 0usize);
    for (k, &(p, _)) in planned.iter().enumerate() {
        if p {
            plan_sum += least[k];
            plan_n += 1;
        }
    }
    println!(
        "{{\"seed\": {seed}, \"hole\": [{}, {}], \"mission_s\": {mission_s:.3}, \"steps\": {n}, \"repeats\": {repeats}, \
         \"clock_ns\": {clock_ns:.0}, \"mean_ns\": {mean:.0}, \"median_ns\": {:.0}, \
         \"p99_ns\": {:.0}, \"p999_ns\": {:.0}, \"max_ns\": {:.0}, \"max_at_s\": {worst_t:.3}, \
         \"max_with_mocap\": {worst_mocap}, \"raw_max_ns\": {raw_max:.0}, \
         \"replay_mean_ns\": {best_replay:.0}, \"planning_steps\": {plan_n}, \
         \"planning_mean_ns\": {:.0}, \"worst\": [{}]}}",
        hole[0],
        hole[1],
        pct(0.5),
        pct(0.99),
        pct(0.999),
        sorted[n - 1],
        plan_sum / plan_n.max(1) as f64,
        worst.join(", "),
    );
}
