//! Find crashed flights of a campaign and replay one (debugging aid):
//! `cargo run --release -p aeroscrew-sim --example find_crash -- N CONFIG.toml [FLIGHT]`.
use aeroscrew_sim::SimConfig;
use aeroscrew_sim::campaign::{Scenario, flight_spec};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: u64 = a[1].parse().unwrap();
    let cfg = SimConfig::from_file(std::path::Path::new(&a[2])).unwrap();
    let only: Option<u64> = a.get(3).and_then(|s| s.parse().ok());
    for i in 0..n {
        if only.is_some_and(|o| o != i) {
            continue;
        }
        let mut spec = flight_spec(&cfg, Scenario::Standard, 1, i);
        spec.record = only.is_some();
        let r = aeroscrew_sim::fly(&spec);
        if r.outcome == aeroscrew_sim::Outcome::Crashed {
            println!(
                "flight {i} seed {} hole {:?} {:?} t={}",
                spec.seed, r.hole_m, r.reason, r.mission_time_s
            );
        }
        if let Some(log) = &r.log {
            for s in log
                .samples
                .iter()
                .filter(|s| {
                    s.onboard.t
                        > r.mission_time_s
                            - std::env::var("BACK")
                                .ok()
                                .and_then(|v| v.parse().ok())
                                .unwrap_or(1.5)
                })
                .step_by(5)
            {
                let o = &s.onboard;
                let t = &s.truth;
                println!(
                    "{:.3} {:<15} tcp=({:+.5},{:+.5},{:+.5}) ref=({:+.5},{:+.5}) N={:.2} hole={} fc=({:+.2},{:+.2},{:+.2}) est_err={:.1}mm ac={:.2} ah={:.2}",
                    o.t,
                    s.state.as_str(),
                    t.p_tcp_plate.x,
                    t.p_tcp_plate.y,
                    t.p_tcp_plate.z,
                    o.p_ht_ref.y,
                    o.p_ht_ref.z,
                    t.normal_force,
                    t.in_hole,
                    t.contact_force_w.x,
                    t.contact_force_w.y,
                    t.contact_force_w.z,
                    (o.p_wb - t.p_wb).norm() * 1e3,
                    o.contact.confidence,
                    o.hole.confidence
                );
            }
        }
    }
}
