//! Quick campaign statistics while tuning: `cargo run --release -p aeroscrew-sim --example stats -- N [SEED] [CONFIG.toml]`.
use aeroscrew_sim::SimConfig;
use aeroscrew_sim::campaign::{Scenario, run, summarise};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: u64 = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(100);
    let seed: u64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let cfg = a
        .get(3)
        .map(|p| SimConfig::from_file(std::path::Path::new(p)).unwrap())
        .unwrap_or_default();
    let t0 = std::time::Instant::now();
    let res: Vec<_> = run(&cfg, Scenario::Standard, seed, 0..n, &|| {})
        .into_iter()
        .map(|x| x.1)
        .collect();
    let s = summarise(&res);
    println!("{}", serde_json_like(&s));
    eprintln!("{:.2} s", t0.elapsed().as_secs_f64());
}

fn serde_json_like(s: &aeroscrew_sim::campaign::Summary) -> String {
    format!("{s:#?}")
}
