//! Trace of the set-downs of one flight: `setdown_trace SEED [CONFIG.toml]`.
use aeroscrew_onboard::MissionState;
use aeroscrew_sim::SimConfig;
use aeroscrew_sim::flight::Flight;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let seed: u64 = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(1);
    let cfg = match a.get(2) {
        Some(p) => SimConfig::from_file(std::path::Path::new(p)).expect("config"),
        None => SimConfig::default(),
    };
    let spec = aeroscrew_sim::FlightSpec {
        config: cfg.clone(),
        seed,
        hole: std::env::var("HOLE").ok().map(|h| {
            let v: Vec<f64> = h.split(',').map(|x| x.parse().expect("HOLE=y,z")).collect();
            [v[0], v[1]]
        }),
        start: None,
        record: false,
    };
    let mut f = Flight::new(&spec).expect("flight");
    let mut last = String::new();
    let mut state = MissionState::TrajectoryTracking;
    while f.tick() {
        if !f.control_due() {
            continue;
        }
        if f.state() != state {
            state = f.state();
            println!("{:.3} state {}", f.t(), state.as_str());
        }
        let ap = f.autopilot();
        let sd = ap.set_down();
        let ph = sd.phase().as_str().to_string();
        let all = std::env::var("ALL").is_ok()
            && matches!(
                f.state(),
                MissionState::SearchPattern | MissionState::Contact
            );
        if ph == "idle" && last == "idle" && !all {
            continue;
        }
        let w = f.world();
        let tip = w.wall.to_plate(&w.p_wt());
        let hole = w.wall.to_plate(&w.wall.hole_w());
        let tm = ap.telemetry();
        let h = [hole.y + tm.p_ht.y - tip.y, hole.z + tm.p_ht.z - tip.z];
        println!(
            "{:.3} {ph:6} est x {:+.2} y {:+.2} z {:+.2} | des x {:+.2} | true x {:+.2} | hole_est {:+.2} {:+.2} rel {:+.2} {:+.2} | fx {:+.2} c {} wall {:+.2} conf {:.2} above {:.2}",
            f.t(),
            tm.p_ht.x * 1e3,
            tm.p_ht.y * 1e3,
            tm.p_ht.z * 1e3,
            tm.p_ht_des.x * 1e3,
            tip.x * 1e3,
            h[0] * 1e3,
            h[1] * 1e3,
            (h[0] - tm.p_ht.y) * 1e3,
            (h[1] - tm.p_ht.z) * 1e3,
            tm.f_contact_w.x,
            tm.contact.in_contact as u8,
            tm.hole.wall_x * 1e3,
            tm.hole.confidence,
            tm.hole.above_time,
        );
        last = ph;
    }
    println!("end {:?}", f.autopilot().state());
}
