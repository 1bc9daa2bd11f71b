//! Corner-campaign statistics while tuning: `cargo run --release -p aeroscrew-sim --example corner_stats -- N`.
use aeroscrew_sim::SimConfig;
use aeroscrew_sim::campaign::{Scenario, run, summarise};

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(50);
    let res: Vec<_> = run(&SimConfig::default(), Scenario::Corner, 1, 0..n, &|| {})
        .into_iter()
        .map(|x| x.1)
        .collect();
    println!("{:#?}", summarise(&res));
}
