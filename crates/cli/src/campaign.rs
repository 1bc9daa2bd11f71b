//! `aeroscrew campaign`: many missions on all cores, one CSV row per flight, a summary.

use crate::args::{CampaignArgs, ScenarioKind};
use crate::output::write_atomic;
use crate::scenario::{EXIT_BAD_INPUT, fault_of, load_config};
use aeroscrew_sim::FlightResult;
use aeroscrew_sim::campaign::{Scenario, Summary, run, summarise};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::{BufRead, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::time::Instant;

/// Columns of `flights.csv`.
pub const HEADER: [&str; 17] = [
    "flight",
    "seed",
    "hole_offset_y_m",
    "hole_offset_z_m",
    "outcome",
    "reason",
    "search_time_s",
    "mission_time_s",
    "hole_tests",
    "hole_tests_failed",
    "hard_stop_rejections",
    "false_screwing_starts",
    "longest_hole_test_s",
    "peak_torque_nm",
    "contact_force_rms_error_n",
    "yaw_error_after_detach_deg",
    "screwed_in",
];

/// Columns after [`HEADER`]: the onboard estimates against the truth, the contact forces, then
/// the flight's model error (`err_*`, one column per drawn parameter).
pub const FIDELITY_COLUMNS: [&str; 8] = [
    "wrench_error_free_flight_n",
    "contact_force_estimate_error_n",
    "false_contact_detections",
    "false_hole_detections",
    "peak_contact_force_n",
    "first_touch_peak_force_n",
    "approach_time_s",
    "peak_lateral_tip_force_n",
];

/// All columns of `flights.csv`.
pub fn header() -> Vec<String> {
    let mut h: Vec<String> = HEADER.iter().map(|s| s.to_string()).collect();
    h.extend(FIDELITY_COLUMNS.iter().map(|s| s.to_string()));
    h.extend(aeroscrew_sim::truth::ModelError::columns());
    h
}

fn opt(x: Option<f64>) -> String {
    x.map(|v| v.to_string()).unwrap_or_default()
}

/// One CSV row (deterministic formatting: Rust's shortest round-trip floats).
pub fn row(i: u64, r: &FlightResult) -> Vec<String> {
    vec![
        i.to_string(),
        r.seed.to_string(),
        r.hole_offset_m[0].to_string(),
        r.hole_offset_m[1].to_string(),
        r.outcome.as_str().to_string(),
        r.reason.clone().unwrap_or_default(),
        opt(r.search_time_s),
        r.mission_time_s.to_string(),
        r.hole_tests.to_string(),
        r.hole_tests_failed.to_string(),
        r.hard_stop_rejections.to_string(),
        r.false_screwing_starts.to_string(),
        r.longest_hole_test_s.to_string(),
        r.peak_screw_torque_nm.to_string(),
        opt(r.contact_force_rms_error_n),
        opt(r.yaw_error_after_detach_deg),
        r.screwed_in.to_string(),
        opt(r.wrench_error_free_flight_n),
        opt(r.contact_force_estimate_error_n),
        r.false_contact_detections.to_string(),
        r.false_hole_detections.to_string(),
        r.peak_contact_force_n.to_string(),
        r.first_touch_peak_force_n.to_string(),
        opt(r.approach_time_s),
        opt(r.peak_lateral_tip_force_n),
    ]
    .into_iter()
    .chain(r.model_error.values().iter().map(|v| v.to_string()))
    .collect()
}

fn csv_bytes(rows: &[Vec<String>]) -> Vec<u8> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header()).expect("in-memory csv");
    for r in rows {
        w.write_record(r).expect("in-memory csv");
    }
    w.into_inner().expect("in-memory csv")
}

/// Rows of a partial file from an interrupted run: (flight index, row). Torn last lines are
/// dropped (they are flown again).
fn read_partial(path: &Path) -> Vec<(u64, Vec<String>)> {
    let Ok(f) = std::fs::File::open(path) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for line in std::io::BufReader::new(f).lines() {
        let Ok(line) = line else { break };
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(false)
            .from_reader(line.as_bytes());
        if let Some(Ok(rec)) = rdr.records().next()
            && rec.len() == header().len()
            && let Ok(i) = rec[0].parse::<u64>()
        {
            out.push((i, rec.iter().map(str::to_string).collect()));
        }
    }
    out
}

/// Print an error and return exit code 2.
fn refuse(msg: &str) -> ExitCode {
    eprintln!("error: {msg}");
    ExitCode::from(EXIT_BAD_INPUT)
}

/// Counts of one fault's flights.
#[derive(serde::Serialize)]
struct FaultRow {
    flights: usize,
    success: usize,
    aborted: usize,
    crashed: usize,
    timeout: usize,
    /// Count per reason of the flights that did not succeed.
    reasons: std::collections::BTreeMap<String, usize>,
    /// The defined behaviour.
    expected: String,
}

/// `campaign --faults all` / `--fault NAME`: every fault (or one) over `--flights` seeds.
fn run_faults(
    a: &CampaignArgs,
    cfg: &aeroscrew_sim::SimConfig,
    faults: Vec<&'static aeroscrew_sim::faults::Fault>,
) -> ExitCode {
    use aeroscrew_sim::Outcome;
    use aeroscrew_sim::campaign::run_with;
    use aeroscrew_sim::faults::Expected;
    let t0 = Instant::now();
    let total = a.flights * faults.len() as u64;
    let bar = if std::io::stdout().is_terminal() && !a.json {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    let mut table = std::collections::BTreeMap::new();
    for f in &faults {
        let res = run_with(
            cfg,
            Scenario::Standard,
            a.seed,
            0..a.flights,
            &|s| f.apply(s),
            &|| bar.inc(1),
        );
        let count = |o: Outcome| res.iter().filter(|(_, r)| r.outcome == o).count();
        let mut reasons = std::collections::BTreeMap::new();
        for (_, r) in &res {
            if let Some(why) = &r.reason {
                *reasons
                    .entry(format!("{}: {why}", r.outcome.as_str()))
                    .or_insert(0) += 1;
            }
        }
        let expected = match f.expected {
            Expected::Recovers => "recovers".to_string(),
            Expected::Aborts(why) => format!("aborts: {why}"),
        };
        table.insert(
            f.name,
            FaultRow {
                flights: res.len(),
                success: count(Outcome::Success),
                aborted: count(Outcome::Aborted),
                crashed: count(Outcome::Crashed),
                timeout: count(Outcome::Timeout),
                reasons,
                expected,
            },
        );
    }
    bar.finish_and_clear();
    let elapsed = t0.elapsed().as_secs_f64();
    let obj = serde_json::json!({ "flights_per_fault": a.flights, "seed": a.seed, "faults": table, "elapsed_s": elapsed });
    let dir = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/faults-{}", a.seed)));
    if let Err(e) = write_atomic(
        &dir.join("faults.json"),
        serde_json::to_string_pretty(&obj).expect("json").as_bytes(),
    ) {
        return refuse(&format!(
            "cannot write `{}`: {e}",
            dir.join("faults.json").display()
        ));
    }
    if a.json {
        println!("{obj}");
    } else {
        println!(
            "| fault | defined behaviour | flights | success | aborted (reasons) | crashed | timeout |"
        );
        println!("|---|---|---|---|---|---|---|");
        for (name, r) in &table {
            let why: Vec<String> = r
                .reasons
                .iter()
                .filter(|(k, _)| k.starts_with("aborted"))
                .map(|(k, v)| format!("{v} {}", k.trim_start_matches("aborted: ")))
                .collect();
            println!(
                "| {name} | {} | {} | {} | {} ({}) | {} | {} |",
                r.expected,
                r.flights,
                r.success,
                r.aborted,
                why.join(", "),
                r.crashed,
                r.timeout
            );
        }
        println!(
            "\n{total} flights in {elapsed:.1} s; written to {}",
            dir.join("faults.json").display()
        );
    }
    ExitCode::SUCCESS
}

/// Run `campaign`.
pub fn run_cmd(a: &CampaignArgs) -> ExitCode {
    if a.flights == 0 {
        return refuse("`--flights` must be at least 1");
    }
    let cfg = match load_config(&a.scenario) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let fault = match fault_of(&a.scenario) {
        Ok(f) => f,
        Err(code) => return code,
    };
    match a.faults.as_deref() {
        Some("all") => {
            return run_faults(a, &cfg, aeroscrew_sim::faults::CATALOGUE.iter().collect());
        }
        Some(other) => {
            return refuse(&format!(
                "`--faults {other}`: the only value is `all` (use `--fault NAME` for one)"
            ));
        }
        None => {}
    }
    if let Some(f) = fault {
        return run_faults(a, &cfg, vec![f]);
    }
    let scenario = match a.kind {
        ScenarioKind::Standard => Scenario::Standard,
        ScenarioKind::Corner => Scenario::Corner,
    };
    let dir = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/campaign-{}", a.seed)));
    if let Err(e) = std::fs::create_dir_all(&dir) {
        return refuse(&format!("cannot create `{}`: {e}", dir.display()));
    }
    let csv_path = dir.join("flights.csv");
    let partial_path = dir.join("flights.csv.partial");
    let mut done: Vec<(u64, Vec<String>)> = if a.resume {
        read_partial(&partial_path)
    } else {
        Vec::new()
    };
    done.retain(|(i, _)| *i < a.flights);
    done.sort_by_key(|(i, _)| *i);
    done.dedup_by_key(|(i, _)| *i);
    let done_set: std::collections::HashSet<u64> = done.iter().map(|(i, _)| *i).collect();
    let todo: Vec<u64> = (0..a.flights).filter(|i| !done_set.contains(i)).collect();

    // Rewrite the partial file with the kept rows, then append as flights finish.
    let partial = match std::fs::File::create(&partial_path) {
        Ok(mut f) => {
            for (_, r) in &done {
                let _ = f.write_all(&csv_line(r));
            }
            Mutex::new(f)
        }
        Err(e) => return refuse(&format!("cannot write `{}`: {e}", partial_path.display())),
    };

    let bar = if std::io::stdout().is_terminal() && !a.json {
        let b = ProgressBar::new(a.flights);
        b.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} flights {per_sec} eta {eta}")
                .expect("template"),
        );
        b.set_position(done.len() as u64);
        b
    } else {
        ProgressBar::hidden()
    };
    let pool = match rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads.unwrap_or(0))
        .build()
    {
        Ok(p) => p,
        Err(e) => return refuse(&format!("cannot start threads: {e}")),
    };
    let t0 = Instant::now();
    let mut new: Vec<(u64, FlightResult)> = Vec::with_capacity(todo.len());
    pool.install(|| {
        use rayon::prelude::*;
        new = todo
            .par_iter()
            .map(|&i| {
                let r = run(&cfg, scenario, a.seed, i..i + 1, &|| {})
                    .pop()
                    .expect("one flight")
                    .1;
                if let Ok(mut f) = partial.lock() {
                    let _ = f.write_all(&csv_line(&row(i, &r)));
                }
                bar.inc(1);
                (i, r)
            })
            .collect();
    });
    let elapsed = t0.elapsed().as_secs_f64();
    bar.finish_and_clear();

    let mut rows: Vec<(u64, Vec<String>)> = done.clone();
    rows.extend(new.iter().map(|(i, r)| (*i, row(*i, r))));
    rows.sort_by_key(|(i, _)| *i);
    let rows: Vec<Vec<String>> = rows.into_iter().map(|(_, r)| r).collect();
    if let Err(e) = write_atomic(&csv_path, &csv_bytes(&rows)) {
        return refuse(&format!("cannot write `{}`: {e}", csv_path.display()));
    }
    let _ = std::fs::remove_file(&partial_path);

    // The summary covers this run's flights plus those resumed from the partial file.
    let mut results: Vec<FlightResult> = new.into_iter().map(|(_, r)| r).collect();
    let resumed = done.len();
    if resumed > 0 {
        // Resumed rows are re-read from the CSV columns the summary needs.
        results.extend(done.iter().map(|(_, r)| result_from_row(r)));
    }
    let mut s = summarise(&results);
    let flown = todo.len() as f64;
    s.flights_per_second = if elapsed > 0.0 { flown / elapsed } else { 0.0 };
    let sim_seconds: f64 = results
        .iter()
        .take(todo.len())
        .map(|r| r.mission_time_s)
        .sum();
    s.realtime_factor = if elapsed > 0.0 {
        sim_seconds / elapsed
    } else {
        0.0
    };
    let summary_json = serde_json::to_string_pretty(&s).expect("summary serialises");
    if let Err(e) = write_atomic(&dir.join("summary.json"), summary_json.as_bytes()) {
        return refuse(&format!(
            "cannot write `{}`: {e}",
            dir.join("summary.json").display()
        ));
    }
    if a.json {
        println!("{}", serde_json::to_string(&s).expect("summary serialises"));
    } else {
        print_summary(&s, &csv_path, resumed, elapsed);
    }
    ExitCode::SUCCESS
}

fn csv_line(r: &[String]) -> Vec<u8> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.write_record(r).expect("in-memory csv");
    w.into_inner().expect("in-memory csv")
}

/// A result carrying what the summary reads, rebuilt from a CSV row of an earlier run.
fn result_from_row(r: &[String]) -> FlightResult {
    use aeroscrew_sim::Outcome;
    let f = |k: usize| r[k].parse::<f64>().ok();
    let u = |k: usize| r[k].parse::<u32>().unwrap_or(0);
    let outcome = Outcome::ALL
        .into_iter()
        .find(|o| o.as_str() == r[4])
        .unwrap_or(Outcome::Aborted);
    FlightResult {
        outcome,
        reason: (!r[5].is_empty()).then(|| r[5].clone()),
        screwed_in: r[16] == "true",
        free_flight_at_end: outcome == Outcome::Success,
        search_time_s: f(6),
        mission_time_s: f(7).unwrap_or(0.0),
        hole_tests: u(8),
        hole_tests_failed: u(9),
        hard_stop_rejections: u(10),
        hole_tests_failed_in_hole: 0,
        false_screwing_starts: u(11),
        longest_hole_test_s: f(12).unwrap_or(0.0),
        peak_screw_torque_nm: f(13).unwrap_or(0.0),
        contact_force_rms_error_n: f(14),
        yaw_error_after_detach_deg: f(15),
        wrench_error_free_flight_n: f(17),
        contact_force_estimate_error_n: f(18),
        false_contact_detections: u(19),
        false_hole_detections: u(20),
        peak_contact_force_n: f(21).unwrap_or(0.0),
        first_touch_peak_force_n: f(22).unwrap_or(0.0),
        approach_time_s: f(23),
        peak_lateral_tip_force_n: f(24),
        model_error: Default::default(),
        seed: r[1].parse().unwrap_or(0),
        hole_offset_m: [f(2).unwrap_or(0.0), f(3).unwrap_or(0.0)],
        hole_m: [0.0, 0.0],
        expected_m: [0.0, 0.0],
        transitions: Vec::new(),
        log: None,
    }
}

fn fmt_opt(x: Option<f64>, unit: &str) -> String {
    x.map(|v| format!("{v:.2} {unit}"))
        .unwrap_or_else(|| "-".into())
}

fn print_summary(s: &Summary, csv: &Path, resumed: usize, elapsed: f64) {
    println!(
        "flights            {} ({} resumed from an interrupted run)",
        s.flights, resumed
    );
    println!(
        "success rate       {:.1} % (paper: 86 % of 35 flights)",
        100.0 * s.success_rate
    );
    let o: Vec<String> = s.outcomes.iter().map(|(k, v)| format!("{k} {v}")).collect();
    println!("outcomes           {}", o.join(", "));
    for (k, v) in &s.reasons {
        println!("  {v:>6}  {k}");
    }
    println!(
        "hole search time   median {}, p90 {} (paper: 9 s median)",
        fmt_opt(s.median_search_time_s, "s"),
        fmt_opt(s.p90_search_time_s, "s")
    );
    println!(
        "hole tests         {} ({} failed, {} rejected a hard stop); longest {:.2} s",
        s.hole_tests, s.hole_tests_failed, s.hard_stop_rejections, s.longest_hole_test_s
    );
    println!("false screwing starts {}", s.false_screwing_starts);
    println!(
        "false detections   {} contact, {} hole",
        s.false_contact_detections, s.false_hole_detections
    );
    println!(
        "wrench estimate    free-flight error median {}, contact-force error median {}",
        fmt_opt(s.median_wrench_error_free_flight_n, "N"),
        fmt_opt(s.median_contact_force_estimate_error_n, "N")
    );
    println!(
        "contact force      first touch median {} (max {}), approach median {}",
        fmt_opt(s.median_first_touch_peak_force_n, "N"),
        fmt_opt(s.max_first_touch_peak_force_n, "N"),
        fmt_opt(s.median_approach_time_s, "s")
    );
    println!(
        "lateral tip force  while screwing median {} (max {})",
        fmt_opt(s.median_peak_lateral_tip_force_n, "N"),
        fmt_opt(s.max_peak_lateral_tip_force_n, "N")
    );
    println!(
        "peak screw torque  median {}",
        fmt_opt(s.median_peak_torque_nm, "N m")
    );
    println!(
        "yaw error after detaching  median {}",
        fmt_opt(s.median_yaw_error_after_detach_deg, "deg")
    );
    println!(
        "speed              {:.1} flights/s, {:.0}x real time, {:.2} s wall clock",
        s.flights_per_second, s.realtime_factor, elapsed
    );
    println!("rows               {}", csv.display());
}
