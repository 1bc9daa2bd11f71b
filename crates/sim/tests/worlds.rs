//! Randomized worlds (`[randomize]`) and the true hole apart from the onboard prior
//! (`[world] hole_dist`), on flights: the draws reach the world the vehicle flies in, leave every
//! other random draw of the flight where it was, and a flight flown again alone is the same.

use aeroscrew_sim::campaign::{Scenario, flight_spec};
use aeroscrew_sim::flight::drawn_hole;
use aeroscrew_sim::records::flight_json;
use aeroscrew_sim::{FlightSpec, SimConfig, fly};

/// A short flight (the approach and some search): enough to see the world, cheap to fly.
fn short(text: &str) -> SimConfig {
    SimConfig::from_toml(&format!("[sim]\ntime_limit_s = 12.0\n{text}"), "t.toml").unwrap()
}

fn spec(config: SimConfig, seed: u64) -> FlightSpec {
    FlightSpec {
        config,
        seed,
        hole: None,
        start: None,
        record: false,
    }
}

/// The flight's JSON without its `world`.
fn without_world(r: &aeroscrew_sim::FlightResult) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(&flight_json(r)).unwrap();
    v.as_object_mut().unwrap().remove("world");
    v
}

/// A randomization that draws each parameter's base value flies the unrandomized flight bit for
/// bit: drawing moves none of the flight's other random streams (hole, sensors, model error).
#[test]
fn drawing_the_base_values_flies_the_unrandomized_flight() {
    let plain = short("");
    let same = short(
        "[randomize]\nwall.mu_kinetic = { uniform = [0.15, 0.15] }\nimu.accel_noise = { log_uniform = [0.05, 0.05] }\nuncertainty.scale = { uniform = [1.0, 1.0] }\n",
    );
    for seed in [3, 11] {
        let a = fly(&spec(plain.clone(), seed));
        let b = fly(&spec(same.clone(), seed));
        assert_eq!(without_world(&a), without_world(&b), "seed {seed}");
        assert!(a.world.is_empty());
        assert_eq!(b.world.len(), 3);
        assert_eq!(b.world["wall.mu_kinetic"], 0.15);
    }
}

/// The drawn noise is the noise the IMU has: a world drawn noisier flies differently from the
/// base one, and exactly like a fixed configuration with the drawn value (the value in `world`
/// is the one flown).
#[test]
fn the_drawn_value_is_the_value_flown() {
    let cfg = short("[randomize]\nimu.accel_noise = { log_uniform = [0.1, 0.4] }\n");
    let seed = 5;
    let r = fly(&spec(cfg, seed));
    let x = r.world["imu.accel_noise"];
    assert!((0.1..=0.4).contains(&x), "{x}");
    let fixed = short(&format!("[imu]\naccel_noise = {x}\n"));
    let f = fly(&spec(fixed, seed));
    assert_eq!(without_world(&r), without_world(&f));
    let base = fly(&spec(short(""), seed));
    assert_ne!(without_world(&r), without_world(&base));
}

/// A campaign's flight `i` is `fly` with that flight's seed: the same world, the same flight.
#[test]
fn a_campaign_flight_flown_again_alone_is_the_same() {
    let cfg = short(
        "[randomize]\nwall.mu_kinetic = { uniform = [0.05, 0.4] }\nmocap.latency_s = { uniform = [0.003, 0.03] }\n",
    );
    let c = flight_spec(&cfg, Scenario::Standard, 8, 2);
    let in_campaign = fly(&c);
    let alone = fly(&spec(cfg, c.seed));
    assert_eq!(flight_json(&in_campaign), flight_json(&alone));
    assert_eq!(in_campaign.world.len(), 2);
}

/// Without `hole_dist` the truth is drawn from the prior; with it, from it, on the same stream,
/// while the onboard software keeps the prior it was given.
#[test]
fn the_true_hole_comes_from_hole_dist_and_the_belief_stays_the_prior() {
    let plain = SimConfig::default();
    let mut same = plain.clone();
    same.world.hole_dist = Some(plain.search.prior);
    let wide = SimConfig::from_toml(
        "[search.prior]\nkind = \"gaussian\"\nsigma = 0.005\n[world]\nhole_dist = \"uniform:0.05\"\n",
        "t.toml",
    )
    .unwrap();
    let mut from_prior = wide.clone();
    from_prior.world.hole_dist = None;
    let (mut beyond, n) = (0, 400);
    for seed in 0..n {
        assert_eq!(drawn_hole(&plain, seed), drawn_hole(&same, seed));
        let h = drawn_hole(&wide, seed);
        // Uniform over a 5 cm disc: 84 % of it lies beyond 2 cm, 4 sigma of the belief.
        if h[0].hypot(h[1]) > 0.02 {
            beyond += 1;
        }
        assert!(h[0].hypot(h[1]) <= 0.05 + 1e-12);
        let b = drawn_hole(&from_prior, seed);
        assert!(b[0].hypot(b[1]) < 0.05, "the prior's draw: {b:?}");
    }
    let frac = f64::from(beyond) / n as f64;
    assert!((frac - 0.84).abs() < 0.08, "{frac}");
    // The onboard software is configured from the prior alone.
    assert_eq!(wide.onboard_params().search.prior, wide.search.prior);
    let r = fly(&spec(
        SimConfig {
            sim: aeroscrew_sim::config::SimParams {
                time_limit_s: 1.0,
                ..Default::default()
            },
            ..wide.clone()
        },
        7,
    ));
    assert_eq!(r.hole_m, drawn_hole(&wide, 7));
}

/// A randomized world in which the vehicle once flew away (flight 577 of `robustness --flights
/// 1000 --seed 2002`; the seed below is that flight's): a set-down struck the plate with 30 N at
/// mu_k 0.35, the kinetic friction on the tool's light lateral inertia reversed the tip's slip
/// at every 1 ms step, and the IMU, which then took the body's acceleration at one physics step
/// in four, read the chatter's one phase as a steady 2 m/s^2. The estimator integrated it, the
/// motion capture's gate rejected the poses that disagreed, the filter re-anchored nine times
/// in 8 s and the vehicle flew away. With the slip sticking where it reverses and each IMU
/// sample the mean of its interval, the filter never has to re-anchor and the flight ends in
/// its own outcome.
#[test]
fn a_hard_strike_at_high_friction_does_not_alias_into_the_estimate() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/randomize.toml");
    let cfg = SimConfig::from_file(std::path::Path::new(path)).unwrap();
    let s = spec(cfg, 15_417_734_569_196_869_247);
    let mut f = aeroscrew_sim::flight::Flight::new(&s).unwrap();
    while f.tick() {}
    assert_eq!(f.autopilot().ekf().resets(), 0, "the estimator re-anchored");
    let r = f.result();
    assert_ne!(r.outcome.as_str(), "crashed", "{:?}", r.reason);
}
