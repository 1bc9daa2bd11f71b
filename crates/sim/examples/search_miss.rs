//! Why a search missed its hole: flies the flights of a campaign again (by their flight seeds,
//! as the campaign drew them) and prints, per flight, where the hole lay against the map the
//! search kept and how close the true tip came to it:
//!
//! `cargo run --release -p aeroscrew-sim --example search_miss -- FLIGHTS.csv [CONFIG.toml] [REASON]`
//!
//! For each row of FLIGHTS.csv whose `reason` is REASON (default `search_timeout`; `all` for
//! every row) the flight is flown again with CONFIG.toml (default: the default configuration;
//! give the campaign's). Columns: the hole's distance from the expected position in the
//! estimated frame (where the map must hold it: the true hole moved by the estimated tip's
//! offset from the true tip), whether that is outside the map's prior extent, the closest the true
//! tip came to the hole while sliding and its speed there, how many separate passes came within
//! 0.8 mm, the map's remaining credit at the hole (the cell's mass over its prior mass: 1 never
//! passed, 0.1 passed once), the map's remaining total, and when the gap filling began.
use aeroscrew_onboard::MissionState;
use aeroscrew_sim::SimConfig;
use aeroscrew_sim::flight::Flight;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let Some(csv) = a.get(1) else {
        eprintln!("usage: search_miss FLIGHTS.csv [CONFIG.toml] [REASON]");
        std::process::exit(2);
    };
    let cfg = match a.get(2).filter(|p| p.as_str() != "-") {
        Some(p) => SimConfig::from_file(std::path::Path::new(p)).unwrap_or_else(|e| {
            eprintln!("error: {e}");
            std::process::exit(2)
        }),
        None => SimConfig::default(),
    };
    let want = a.get(3).cloned().unwrap_or_else(|| "search_timeout".into());
    let text = std::fs::read_to_string(csv).expect("readable CSV");
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).expect("column");
    let (c_seed, c_reason, c_out) = (col("seed"), col("reason"), col("outcome"));
    println!(
        "{:>20} {:>7} {:>7} {:>3} {:>7} {:>7} {:>6} {:>6} {:>6} {:>6} {:>8}",
        "seed",
        "r_mm",
        "r_est",
        "out",
        "min_mm",
        "v_cm/s",
        "passes",
        "credit",
        "remain",
        "t_gaps",
        "end"
    );
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let reason = if f[c_reason].is_empty() {
            f[c_out]
        } else {
            f[c_reason]
        };
        if want != "all" && reason != want {
            continue;
        }
        let seed: u64 = f[c_seed].parse().expect("a seed");
        one(&cfg, seed, reason);
    }
}

fn one(cfg: &SimConfig, seed: u64, reason: &str) {
    let spec = aeroscrew_sim::FlightSpec {
        config: cfg.clone(),
        seed,
        hole: None,
        start: None,
        record: false,
    };
    let mut f = match Flight::new(&spec) {
        Ok(f) => f,
        Err(_) => return,
    };
    let hole0 = aeroscrew_sim::flight::drawn_hole(cfg, seed);
    let mut min_d = f64::INFINITY;
    let mut v_at_min = 0.0;
    let mut passes = 0;
    let mut near = false;
    let mut off = [0.0; 2];
    let mut n_off = 0.0;
    let mut t_gaps = None;
    let mut credit = f64::NAN;
    let mut remain = f64::NAN;
    let mut prev_tip: Option<([f64; 2], f64)> = None;
    let mut r_est = f64::NAN;
    while f.tick() {
        if !f.control_due() || f.state() != MissionState::SearchPattern {
            continue;
        }
        let w = f.world();
        let tip = w.wall.to_plate(&w.p_wt());
        let hole = w.wall.to_plate(&w.wall.hole_w());
        let tm = f.autopilot().telemetry();
        let t = f.t();
        let dy = hole.y - tip.y;
        let dz = hole.z - tip.z;
        let d = dy.hypot(dz);
        let v = match prev_tip {
            Some((p, t0)) if t > t0 => (tip.y - p[0]).hypot(tip.z - p[1]) / (t - t0),
            _ => 0.0,
        };
        prev_tip = Some(([tip.y, tip.z], t));
        let touching = tip.x.abs() < 2e-3;
        if touching {
            if d < min_d {
                min_d = d;
                v_at_min = v;
            }
            if d < 8e-4 && !near {
                passes += 1;
            }
            near = d < 8e-4;
            off[0] += tm.p_ht.y - tip.y;
            off[1] += tm.p_ht.z - tip.z;
            n_off += 1.0;
        }
        let cov = f.autopilot().coverage();
        if t_gaps.is_none() && cov.filling_gaps() {
            t_gaps = Some(t);
        }
        if n_off > 0.0 {
            let he = [hole.y + off[0] / n_off, hole.z + off[1] / n_off];
            r_est = he[0].hypot(he[1]);
            let m = cov.map();
            let o = m.origin();
            let i = ((he[0] - o[0]) / m.cell()).floor();
            let j = ((he[1] - o[1]) / m.cell()).floor();
            if i >= 0.0 && j >= 0.0 {
                let (i, j) = (i as usize, j as usize);
                let p0 = cfg.search.prior.density(m.centre(i, j)) * m.cell() * m.cell();
                credit = if p0 > 0.0 { m.mass(i, j) / p0 } else { 0.0 };
            } else {
                credit = 0.0;
            }
            remain = m.remaining();
        }
    }
    let r_true = hole0[0].hypot(hole0[1]);
    println!(
        "{:>20} {:>7.2} {:>7.2} {:>3} {:>7.2} {:>7.2} {:>6} {:>6.2} {:>6.3} {:>6} {:>8}",
        seed,
        r_true * 1e3,
        r_est * 1e3,
        if r_est > 0.03 { "out" } else { "" },
        min_d * 1e3,
        v_at_min * 1e2,
        passes,
        credit,
        remain,
        t_gaps.map_or("-".into(), |t| format!("{t:.0}")),
        reason
    );
}
