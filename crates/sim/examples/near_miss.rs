//! Where the hole lies when the coverage search feels a near miss: flies flights `SEED0..SEED1`
//! and, each time the near-miss detector fires, prints the hole's position relative to the
//! estimated tip in the estimated frame (the true hole moved by the estimated tip's offset from
//! the true tip), along the tip's direction of travel and across it, with the true tip's speed.
//! At the end it counts the true passes over the bore (the true tip's centre within the
//! clearance of the axis while touching the plate) and how many of them were followed within
//! 0.3 s by a near miss.
//!
//! `cargo run --release -p aeroscrew-sim --example near_miss -- SEED0 SEED1 [CONFIG.toml]`
use aeroscrew_onboard::MissionState;
use aeroscrew_sim::SimConfig;
use aeroscrew_sim::flight::Flight;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let s0: u64 = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(1);
    let s1: u64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(s0 + 20);
    let cfg = match a.get(3) {
        Some(p) => SimConfig::from_file(std::path::Path::new(p)).unwrap_or_else(|e| {
            eprintln!("error: {e}");
            std::process::exit(2)
        }),
        None => SimConfig::default(),
    };
    let c = cfg.wall.hole_clearance;
    let (mut n_pass, mut n_felt_pass, mut n_felt) = (0, 0, 0);
    let mut classes: Vec<(f64, f64, bool, bool)> = Vec::new();
    println!("seed t along_mm across_mm v_cm/s dist_mm");
    for seed in s0..s1 {
        let spec = aeroscrew_sim::FlightSpec {
            config: cfg.clone(),
            seed,
            hole: None,
            start: None,
            record: false,
        };
        let Ok(mut f) = Flight::new(&spec) else {
            continue;
        };
        let mut hist: std::collections::VecDeque<[f64; 2]> = Default::default();
        let mut rechecks = 0;
        let mut over = false;
        // The pass under way: its closest approach, the true speed there, when it ended.
        let mut pass: Option<(f64, f64, f64, bool)> = None;
        let mut judged: Option<(f64, f64, f64, bool, bool)> = None;
        let mut pass_t: Option<f64> = None;
        let mut prev: Option<([f64; 2], f64)> = None;
        while f.tick() {
            if !f.control_due() {
                continue;
            }
            if f.state() != MissionState::SearchPattern {
                hist.clear();
                continue;
            }
            let w = f.world();
            let tip = w.wall.to_plate(&w.p_wt());
            let hole = w.wall.to_plate(&w.wall.hole_w());
            let tm = f.autopilot().telemetry();
            let t = f.t();
            let est = [tm.p_ht.y, tm.p_ht.z];
            hist.push_back(est);
            if hist.len() > 10 {
                hist.pop_front();
            }
            let v_true = match prev {
                Some((p, t0)) if t > t0 => (tip.y - p[0]).hypot(tip.z - p[1]) / (t - t0),
                _ => 0.0,
            };
            prev = Some(([tip.y, tip.z], t));
            let rho = (hole.y - tip.y).hypot(hole.z - tip.z);
            let touching = tip.x < 3e-4 && tip.x > -2e-3 && !f.autopilot().set_down().active();
            let now_over = touching && rho < c;
            if now_over && !over {
                n_pass += 1;
                pass_t = Some(t);
                if let Some((rmin, v, _, caught, felt)) = judged.take() {
                    classes.push((rmin, v, caught, felt));
                }
                pass = Some((rho, v_true, t, false));
            }
            if now_over
                && let Some(p) = pass.as_mut()
                && rho < p.0
            {
                p.0 = rho;
                p.1 = v_true;
            }
            if !now_over
                && over
                && let Some((rmin, v, _, felt)) = pass.take()
            {
                judged = Some((rmin, v, t, false, felt));
            }
            if let Some(j) = judged.as_mut() {
                if w.wall.in_hole {
                    j.3 = true;
                }
                if t - j.2 > 0.6 {
                    classes.push((j.0, j.1, j.3, j.4));
                    judged = None;
                }
            }
            over = now_over;
            let r = f.autopilot().coverage().rechecks();
            if r != rechecks {
                rechecks = r;
                n_felt += 1;
                if let Some(j) = judged.as_mut() {
                    j.4 = true;
                }
                if let Some(p) = pass.as_mut() {
                    p.3 = true;
                }
                if pass_t.is_some_and(|t0| t - t0 < 0.3) {
                    n_felt_pass += 1;
                    pass_t = None;
                }
                let h = [hole.y + est[0] - tip.y, hole.z + est[1] - tip.z];
                let rel = [h[0] - est[0], h[1] - est[1]];
                let d0 = hist.front().copied().unwrap_or(est);
                let du = [est[0] - d0[0], est[1] - d0[1]];
                let n = du[0].hypot(du[1]).max(1e-9);
                let u = [du[0] / n, du[1] / n];
                let along = rel[0] * u[0] + rel[1] * u[1];
                let across = -rel[0] * u[1] + rel[1] * u[0];
                println!(
                    "{seed} {t:.2} {:.2} {:.2} {:.2} {:.2}",
                    along * 1e3,
                    across * 1e3,
                    v_true * 1e2,
                    rel[0].hypot(rel[1]) * 1e3
                );
            }
        }
    }
    // Passes by their closest approach (in clearances) and speed: caught while sliding, felt
    // as a near miss (and not caught), or neither.
    println!("# rho/c   v_cm/s   passes caught felt neither");
    for (r0, r1) in [(0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.0)] {
        for (v0, v1) in [(0.0, 2.0), (2.0, 4.0), (4.0, 100.0)] {
            let sel: Vec<_> = classes
                .iter()
                .filter(|k| k.0 / c >= r0 && k.0 / c < r1 && k.1 * 100.0 >= v0 && k.1 * 100.0 < v1)
                .collect();
            let caught = sel.iter().filter(|k| k.2).count();
            let felt = sel.iter().filter(|k| !k.2 && k.3).count();
            println!(
                "# {r0:.2}-{r1:.2} {v0:>3}-{v1:<3} {:>6} {caught:>6} {felt:>4} {:>7}",
                sel.len(),
                sel.len() - caught - felt
            );
        }
    }
    println!(
        "# passes over the bore {n_pass}, followed by a near miss {n_felt_pass}, near misses {n_felt}"
    );
}
