//! `aeroscrew fly`.

use crate::args::FlyArgs;
use crate::scenario::{EXIT_BAD_INPUT, check_draws, load_flight};
use aeroscrew_sim::{FlightResult, FlightSpec, Outcome, SimConfig, fly};
use std::process::ExitCode;

/// The JSON object of one flight.
pub fn flight_json(r: &FlightResult) -> serde_json::Value {
    serde_json::to_value(r).expect("flight result serialises")
}

/// Run `fly`.
pub fn run(a: &FlyArgs) -> ExitCode {
    let (cfg, fault) = match load_flight(&a.scenario, a.hole) {
        Ok(f) => f,
        Err(code) => return code,
    };
    if let Err(code) = check_draws(&cfg, [(0, a.seed)].into_iter()) {
        return code;
    }
    let mut spec = FlightSpec {
        config: cfg,
        seed: a.seed,
        hole: a.hole,
        start: None,
        // Recording costs memory and time, so only when something will read the log.
        record: a.plots.is_some() || a.log.is_some(),
    };
    if let Some(f) = fault {
        f.apply(&mut spec);
    }
    let r = fly(&spec);
    if a.json {
        println!("{}", flight_json(&r));
    } else {
        print_report(&r, &spec.config);
    }
    if let Err(code) = write_recordings(a, &spec, &r) {
        return code;
    }
    if r.outcome == Outcome::Success {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

/// `--log` and `--plots`: the files are announced on stderr, so that stdout stays the report or
/// the one JSON object; a file that cannot be written is an error, exit code 2.
fn write_recordings(a: &FlyArgs, spec: &FlightSpec, r: &FlightResult) -> Result<(), ExitCode> {
    if let Some(path) = &a.log {
        crate::mcap_log::write(path, r, &spec.config).map_err(|e| {
            match path.ancestors().skip(1).find(|p| p.is_file()) {
                Some(file) => eprintln!(
                    "error: cannot write `{}`: `{}` is a file, not a directory",
                    path.display(),
                    file.display()
                ),
                None => eprintln!("error: cannot write `{}`: {e}", path.display()),
            }
            ExitCode::from(EXIT_BAD_INPUT)
        })?;
        eprintln!("wrote {}", path.display());
    }
    if let Some(dir) = &a.plots {
        let written = crate::figures::flight_figures(dir, spec, r).map_err(|e| {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_BAD_INPUT)
        })?;
        for p in written {
            eprintln!("wrote {}", p.display());
        }
    }
    Ok(())
}

fn print_report(r: &FlightResult, cfg: &SimConfig) {
    println!(
        "aeroscrew fly: seed {}, hole at ({:+.4}, {:+.4}) m, expected ({:+.4}, {:+.4}) m, offset ({:+.4}, {:+.4}) m",
        r.seed,
        r.hole_m[0],
        r.hole_m[1],
        r.expected_m[0],
        r.expected_m[1],
        r.hole_offset_m[0],
        r.hole_offset_m[1]
    );
    if !r.world.is_empty() {
        let w: Vec<String> = r.world.iter().map(|(k, v)| format!("{k} = {v}")).collect();
        println!("world drawn: {}", w.join(", "));
    }
    println!("{:>9}  {:<20} {:<20} why", "t [s]", "from", "to");
    for t in &r.transitions {
        println!("{:>9.3}  {:<20} {:<20} {}", t.t, t.from, t.to, t.reason);
    }
    println!();
    println!(
        "outcome            {}{}",
        r.outcome.as_str(),
        r.reason
            .as_ref()
            .map(|s| format!(" ({s})"))
            .unwrap_or_default()
    );
    println!("screwed in         {}", r.screwed_in);
    println!("free flight at end {}", r.free_flight_at_end);
    println!("mission time       {:.2} s", r.mission_time_s);
    match r.search_time_s {
        Some(s) => println!("hole search time   {s:.2} s (paper: 9 s median over 30 flights)"),
        None => println!("hole search time   - (hole test never entered)"),
    }
    println!(
        "hole tests         {} ({} failed)",
        r.hole_tests, r.hole_tests_failed
    );
    println!(
        "peak screw torque  {:.3} N m (paper: about 0.5 N m)",
        r.peak_screw_torque_nm
    );
    if let Some(e) = r.contact_force_rms_error_n {
        let (search, first) = (cfg.mission.search_contact_force, cfg.mission.contact_force);
        if search == first {
            println!("contact force RMS error while searching {e:.3} N (desired {search} N)");
        } else {
            println!(
                "contact force RMS error while searching {e:.3} N (desired {search} N, {first} N until the depth veto is armed)"
            );
        }
    }
    if let Some(y) = r.yaw_error_after_detach_deg {
        println!("true yaw error after detaching {y:.2} deg (largest |yaw| in 3 s)");
    }
}
