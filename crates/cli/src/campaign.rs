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
use std::time::Instant;

/// Most flights one campaign may fly, refused above (exit code 2): the rows stream to disk, but the
/// summary's medians keep each flight's result without its transitions (a few hundred bytes), so
/// 10^6 flights need some hundreds of MB. Split larger experiments over seeds.
pub const MAX_FLIGHTS: u64 = 1_000_000;

/// Flights flown together before their rows are written, in flight order.
const CHUNK: usize = 256;

/// Exit code of a campaign interrupted by SIGINT (128 + 2, as a shell reports it).
pub const EXIT_INTERRUPTED: u8 = 130;

/// Rows written in flight order: the resumed rows (sorted) merged with the new ones, which
/// arrive in increasing flight order.
struct RowMerger<W: Write> {
    out: csv::Writer<W>,
    done: std::iter::Peekable<std::vec::IntoIter<(u64, Vec<String>)>>,
}

impl<W: Write> RowMerger<W> {
    fn new(out: W, done: Vec<(u64, Vec<String>)>) -> Self {
        let mut out = csv::Writer::from_writer(out);
        let _ = out.write_record(header());
        Self {
            out,
            done: done.into_iter().peekable(),
        }
    }

    fn push(&mut self, i: u64, row: &[String]) {
        while let Some((_, r)) = self.done.next_if(|(j, _)| *j < i) {
            let _ = self.out.write_record(&r);
        }
        let _ = self.out.write_record(row);
    }

    fn finish(mut self) -> std::io::Result<()> {
        for (_, r) in self.done.by_ref() {
            self.out.write_record(&r)?;
        }
        self.out.flush()?;
        let inner = self.out.into_inner().map_err(|e| e.into_error())?;
        drop(inner);
        Ok(())
    }
}

/// Name of a scenario in directory names.
fn scenario_name(k: ScenarioKind) -> &'static str {
    match k {
        ScenarioKind::Standard => "standard",
        ScenarioKind::Corner => "corner",
    }
}

/// Default output directory `runs/<stem>-<hash>`: the hash (FNV-1a, 32 bits shown) is of the whole
/// configuration the flights are built from (file, `--expected`, `--no-coupling`) and `extra`,
/// so two campaigns that fly different flights never share a directory by default.
pub fn default_dir(stem: &str, cfg: &aeroscrew_sim::SimConfig, extra: &str) -> PathBuf {
    let text = serde_json::to_string(cfg).expect("config serialises") + extra;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    PathBuf::from(format!("runs/{stem}-{:08x}", (h >> 32) ^ (h & 0xffff_ffff)))
}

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
    let names: Vec<&str> = faults.iter().map(|f| f.name).collect();
    let dir = a.out.clone().unwrap_or_else(|| {
        let stem = if faults.len() == 1 {
            format!("faults-{}-{}", a.seed, names[0])
        } else {
            format!("faults-{}-all", a.seed)
        };
        default_dir(&stem, cfg, &names.join(","))
    });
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
    if a.flights > MAX_FLIGHTS {
        return refuse(&format!(
            "`--flights {}`: must be from 1 to {MAX_FLIGHTS} (the summary keeps a few hundred bytes per flight; split larger experiments over seeds)",
            a.flights
        ));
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
    let dir = a.out.clone().unwrap_or_else(|| {
        default_dir(
            &format!("campaign-{}-{}", a.seed, scenario_name(a.kind)),
            &cfg,
            "",
        )
    });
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
    drop(done_set);

    // The partial file: the kept rows, then each chunk's rows as it finishes. The final CSV is
    // written alongside under a temporary name, rows merged in flight order, and renamed at the
    // end: neither holds more than a chunk of rows in memory.
    let open = |p: &Path| {
        std::fs::File::create(p)
            .map(std::io::BufWriter::new)
            .map_err(|e| refuse(&format!("cannot write `{}`: {e}", p.display())))
    };
    let mut partial = match open(&partial_path) {
        Ok(f) => f,
        Err(code) => return code,
    };
    for (_, r) in &done {
        let _ = partial.write_all(&csv_line(r));
    }
    let _ = partial.flush();
    let csv_tmp = crate::output::temp_path(&csv_path);
    let mut merged = match open(&csv_tmp) {
        Ok(f) => RowMerger::new(f, done.iter().map(|(i, r)| (*i, r.clone())).collect()),
        Err(code) => return code,
    };

    let bar = if std::io::stdout().is_terminal() && !a.json {
        let b = ProgressBar::new(a.flights);
        b.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} flights {rate} eta {eta}")
                .expect("template")
                .with_key(
                    "rate",
                    |s: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                        let _ = write!(w, "{:.1} flights/s", s.per_sec());
                    },
                ),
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
    crate::interrupt::catch_sigint();
    let t0 = Instant::now();
    // What the summary reads of each flight: the result without its transitions.
    let mut results: Vec<FlightResult> = Vec::new();
    let mut flown = 0usize;
    for chunk in todo.chunks(CHUNK) {
        if crate::interrupt::interrupted() {
            break;
        }
        let rows: Vec<Option<(u64, FlightResult)>> = pool.install(|| {
            use rayon::prelude::*;
            chunk
                .par_iter()
                .map(|&i| {
                    // Flights not yet started when SIGINT arrives are left for --resume.
                    if crate::interrupt::interrupted() {
                        return None;
                    }
                    let r = run(&cfg, scenario, a.seed, i..i + 1, &|| {})
                        .pop()
                        .expect("one flight")
                        .1;
                    bar.inc(1);
                    Some((i, r))
                })
                .collect()
        });
        for (i, mut r) in rows.into_iter().flatten() {
            let line = row(i, &r);
            let _ = partial.write_all(&csv_line(&line));
            merged.push(i, &line);
            r.transitions = Vec::new();
            r.log = None;
            results.push(r);
            flown += 1;
        }
        let _ = partial.flush();
    }
    let elapsed = t0.elapsed().as_secs_f64();
    bar.finish_and_clear();
    if crate::interrupt::interrupted() {
        drop(merged);
        let _ = std::fs::remove_file(&csv_tmp);
        let _ = partial.flush();
        eprintln!(
            "interrupted: {} of {} flights written to {}; run the same command with --resume to continue",
            done.len() + flown,
            a.flights,
            partial_path.display()
        );
        return ExitCode::from(EXIT_INTERRUPTED);
    }
    drop(partial);
    if let Err(e) = merged
        .finish()
        .and_then(|()| std::fs::rename(&csv_tmp, &csv_path))
    {
        let _ = std::fs::remove_file(&csv_tmp);
        return refuse(&format!("cannot write `{}`: {e}", csv_path.display()));
    }
    let _ = std::fs::remove_file(&partial_path);

    // The summary covers this run's flights plus those resumed from the partial file.
    let resumed = done.len();
    if resumed > 0 {
        // Resumed rows are re-read from the CSV columns the summary needs.
        results.extend(done.iter().map(|(_, r)| result_from_row(r)));
    }
    let mut s = summarise(&results);
    s.flights_per_second = if elapsed > 0.0 {
        flown as f64 / elapsed
    } else {
        0.0
    };
    let sim_seconds: f64 = results.iter().take(flown).map(|r| r.mission_time_s).sum();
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
        let mut v = serde_json::to_value(&s).expect("summary serialises");
        v["out_dir"] = serde_json::Value::String(dir.display().to_string());
        println!("{v}");
    } else {
        print_summary(&s, a.kind, &dir, resumed, elapsed);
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

fn print_summary(s: &Summary, kind: ScenarioKind, dir: &Path, resumed: usize, elapsed: f64) {
    // The corner experiment (Fig. 10) is about rejecting hard stops, not the paper's success
    // rate or search time: its hole lies outside the pattern's reach.
    let corner = kind == ScenarioKind::Corner;
    println!(
        "flights            {} ({} resumed from an interrupted run)",
        s.flights, resumed
    );
    if corner {
        println!("success rate       {:.1} %", 100.0 * s.success_rate);
    } else {
        println!(
            "success rate       {:.1} % (paper: 86 % of 35 flights)",
            100.0 * s.success_rate
        );
    }
    let o: Vec<String> = s.outcomes.iter().map(|(k, v)| format!("{k} {v}")).collect();
    println!("outcomes           {}", o.join(", "));
    for (k, v) in &s.reasons {
        println!("  {v:>6}  {k}");
    }
    if corner {
        // A hole test at a hard stop ends a "search" without finding the hole: only flights
        // that screwed in found it.
        match s.median_search_time_success_s {
            Some(t) => {
                println!("hole search time   median {t:.2} s over the flights that found the hole")
            }
            None => println!("hole search time   - (no flight found the hole)"),
        }
    } else {
        println!(
            "hole search time   median {}, p90 {} over the flights that entered Hole Test (paper: 9 s median)",
            fmt_opt(s.median_search_time_s, "s"),
            fmt_opt(s.p90_search_time_s, "s")
        );
    }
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
        "true yaw after detaching  median {} of the largest |yaw| in 3 s, over the successful flights",
        fmt_opt(s.median_yaw_error_after_detach_success_deg, "deg")
    );
    println!(
        "speed              {:.1} flights/s, {:.0}x real time, {:.2} s wall clock",
        s.flights_per_second, s.realtime_factor, elapsed
    );
    println!("rows               {}", dir.join("flights.csv").display());
    println!("summary            {}", dir.join("summary.json").display());
}
