//! The vectorised Gymnasium environment's Rust core (`aeroscrew_sim::env::VecEpisodes`, what
//! `aeroscrew.gym.HoleSearchVecEnv` steps): `cargo bench -p aeroscrew-sim --bench env`.
//!
//! Guards the figure of docs/gymnasium.md's throughput table for `HoleSearchVecEnv`, N = 64 on
//! 2 threads, in env steps per second (criterion's element rate, one element = one world's env
//! step): 332,701 env steps/s when it was measured through Python
//! (`crates/py/bench/throughput.py --seconds 5 --repeats 5`; 142,753 before the hole detector's
//! depth veto), at 1.6 of the 2 cores busy. This bench times the core without Python (no NumPy
//! conversion, no `info` dict), so it reads higher: the gap between the two is the Python
//! wrapper's serial part. Same load as throughput.py: 64 worlds, the fixed action (0.5, 0.2) as
//! float32, episodes reset when they end (`AutoresetMode.NEXT_STEP`, the reset counted in the
//! time as there); the mission seeds are 0..64 and then counting on (throughput.py's are drawn
//! by NumPy from `reset(seed=0)`).

use aeroscrew_sim::SimConfig;
use aeroscrew_sim::env::{Episode, Search, StepOut, VecEpisodes};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::time::Duration;

/// Worlds stepped together, as throughput.py's default `--num-envs`.
const N: usize = 64;
/// Threads of the rayon pool, as on the 2-core machine docs/gymnasium.md measures on.
const THREADS: usize = 2;

/// The vector environment under throughput.py's load, stepped one vector step at a time.
struct Load {
    eps: VecEpisodes,
    actions: Vec<[f64; 2]>,
    resets: Vec<Option<u64>>,
    out: Vec<StepOut>,
    next_seed: u64,
}

impl Load {
    fn new() -> Self {
        let ep = Episode::new(SimConfig::default(), 0.05, Search::Agent);
        let mut eps = VecEpisodes::new(ep, N);
        let seeds: Vec<Option<u64>> = (0..N as u64).map(Some).collect();
        let mut first = vec![Default::default(); N];
        eps.reset(&seeds, &mut first)
            .expect("every world reaches the search");
        // throughput.py's action: np.array([0.5, 0.2], dtype=np.float32), as float64.
        let action = [0.5f32 as f64, 0.2f32 as f64];
        let mut load = Self {
            eps,
            actions: vec![action; N],
            resets: vec![None; N],
            out: vec![StepOut::default(); N],
            next_seed: N as u64,
        };
        for _ in 0..50 {
            load.step(); // throughput.py's warm-up
        }
        load
    }

    /// One vector step: every world's env step, or its reset where its episode ended at the
    /// last one.
    fn step(&mut self) {
        self.eps
            .step(&self.actions, &self.resets, &mut self.out)
            .expect("a step");
        for (r, o) in self.resets.iter_mut().zip(&self.out) {
            *r = (o.terminated || o.truncated).then(|| {
                self.next_seed += 1;
                self.next_seed
            });
        }
    }
}

fn vec_env(c: &mut Criterion) {
    // Rayon's global pool, as the Python package steps on (one thread per core there), pinned to
    // 2 threads as the figure it guards was measured with; the vector step is called from a
    // thread outside the pool, as from Python's.
    rayon::ThreadPoolBuilder::new()
        .num_threads(THREADS)
        .build_global()
        .expect("the global thread pool, not built yet");
    let mut load = Load::new();
    let mut g = c.benchmark_group("vec_env");
    g.sample_size(20).measurement_time(Duration::from_secs(10));
    // Elements = env steps: criterion's element rate is env steps per second.
    g.throughput(Throughput::Elements(N as u64));
    g.bench_function("step_64_worlds_2_threads", |b| b.iter(|| load.step()));
    g.finish();
}

criterion_group!(benches, vec_env);
criterion_main!(benches);
