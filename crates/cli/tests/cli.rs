//! The `aeroscrew` binary as a user meets it: bad input is refused with exit code 2 and a message
//! naming the field and what is allowed (never a panic), `fly --json` prints exactly one JSON
//! object with the documented fields, and a campaign's rows do not depend on the thread count.

use aeroscrew_onboard::MissionState;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

fn aeroscrew(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_aeroscrew"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A directory under the system temp dir, unique to this process and call, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        static N: AtomicUsize = AtomicUsize::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or(0);
        let dir = std::env::temp_dir().join(format!(
            "aeroscrew-cli-{tag}-{}-{}-{nanos}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).expect("temp dir");
        Self(dir)
    }

    fn path(&self) -> &Path {
        &self.0
    }

    fn file(&self, name: &str, contents: &str) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, contents).expect("write temp file");
        p
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Exit code 2, every `needles` in stderr, no panic, nothing on stdout.
fn assert_refused(out: &Output, what: &str, needles: &[&str]) {
    let err = text(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{what}: exit status {:?}, stderr:\n{err}",
        out.status
    );
    assert!(!err.contains("panicked"), "{what}: panicked:\n{err}");
    for n in needles {
        assert!(
            err.contains(n),
            "{what}: stderr does not mention `{n}`:\n{err}"
        );
    }
    assert!(
        out.stdout.is_empty(),
        "{what}: refused but printed on stdout:\n{}",
        text(&out.stdout)
    );
}

/// `fly` with a configuration file holding `contents`.
fn fly_with_config(contents: &str) -> (Output, String) {
    let dir = TempDir::new("config");
    let path = dir.file("bad.toml", contents);
    let p = path.to_str().unwrap().to_string();
    (aeroscrew(&["fly", "--config", &p, "--hole", "0,0"]), p)
}

#[test]
fn config_with_an_unknown_field_is_refused_by_name() {
    let (out, file) = fly_with_config("[vehicle]\nmas = 5.0\n");
    // The unknown name, and the fields that are allowed there.
    assert_refused(
        &out,
        "unknown field",
        &[&file, "unknown field", "mas", "expected one of", "`mass`"],
    );
}

#[test]
fn config_with_a_wrong_type_is_refused_by_name() {
    let (out, file) = fly_with_config("[vehicle]\nmass = \"heavy\"\n");
    assert_refused(
        &out,
        "wrong type",
        &[&file, "`vehicle.mass`", "invalid type", "expected a number"],
    );
}

#[test]
fn config_with_a_negative_mass_or_nan_is_refused_by_name() {
    for value in ["-5.0", "nan", "inf"] {
        let (out, file) = fly_with_config(&format!("[vehicle]\nmass = {value}\n"));
        assert_refused(
            &out,
            &format!("mass = {value}"),
            &[&file, "vehicle.mass", "finite number > 0"],
        );
    }
}

#[test]
fn config_with_a_threshold_outside_its_range_is_refused_by_name() {
    let (out, file) = fly_with_config("[contact]\nthreshold = 1.5\n");
    assert_refused(
        &out,
        "threshold",
        &[&file, "contact.threshold", "in (0, 1)"],
    );
}

#[test]
fn search_pattern_larger_than_the_plate_is_refused_by_name() {
    let (out, file) = fly_with_config("[search]\ndiameter = 0.5\n");
    assert_refused(&out, "diameter", &[&file, "search.diameter", "plate width"]);
}

#[test]
fn missing_config_file_is_refused() {
    let dir = TempDir::new("missing");
    let path = dir.path().join("does-not-exist.toml");
    let p = path.to_str().unwrap();
    let out = aeroscrew(&["fly", "--config", p]);
    assert_refused(&out, "missing file", &[p, "cannot read"]);
}

#[test]
fn malformed_hole_on_the_command_line_is_refused() {
    let out = aeroscrew(&["fly", "--hole", "1,2,3"]);
    assert_refused(&out, "--hole 1,2,3", &["--hole", "two numbers Y,Z"]);
    let out = aeroscrew(&["fly", "--hole", "a,b"]);
    assert_refused(&out, "--hole a,b", &["--hole", "`a` is not a number"]);
    let out = aeroscrew(&["fly", "--hole", "5,5"]);
    assert_refused(&out, "--hole 5,5", &["--hole", "on the plate"]);
}

/// `px4` refuses contradicting or impossible parameters with exit 2 before it joins the bus.
#[test]
fn px4_refuses_bad_parameters_before_it_starts() {
    let out = aeroscrew(&["px4", "--servo", "/dev/null", "--no-servo"]);
    assert_refused(
        &out,
        "--servo with --no-servo",
        &["--no-servo", "contradict"],
    );
    let out = aeroscrew(&["px4"]);
    assert_refused(&out, "no servo", &["--servo PORT", "--no-servo"]);
    let out = aeroscrew(&["px4", "--no-servo", "--imu-timeout", "0"]);
    assert_refused(&out, "--imu-timeout 0", &["--imu-timeout"]);
    for p in ["0", "100"] {
        let out = aeroscrew(&["px4", "--no-servo", "--realtime", p]);
        assert_refused(
            &out,
            &format!("--realtime {p}"),
            &["--realtime", "outside 1..=99"],
        );
    }
    let out = aeroscrew(&["px4", "--no-servo", "--cpu", "100000"]);
    assert_refused(&out, "--cpu 100000", &["--cpu 100000", "does not exist"]);
}

#[test]
fn malformed_prior_is_refused_with_what_is_allowed() {
    for (cmd, prior, needle) in [
        (
            "fly",
            "paper",
            "expected uniform:R or gaussian:SIGMA in metres, got `paper`",
        ),
        ("fly", "uniform:x", "`x` is not a number (metres)"),
        ("campaign", "disc:0.01", "unknown prior `disc`"),
        ("campaign", "gaussian:0", "`0` must be a length in (0, 1) m"),
    ] {
        let out = aeroscrew(&[cmd, "--prior", prior]);
        assert_refused(
            &out,
            &format!("{cmd} --prior {prior}"),
            &["--prior", needle],
        );
    }
}

#[test]
fn campaign_of_zero_flights_is_refused() {
    let dir = TempDir::new("zero");
    let out = aeroscrew(&[
        "campaign",
        "--flights",
        "0",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_refused(&out, "--flights 0", &["--flights", "at least 1"]);
}

/// stdout must be exactly one JSON object.
fn one_json_object(out: &Output, what: &str) -> serde_json::Map<String, Value> {
    let stdout = text(&out.stdout);
    let values: Vec<Value> = serde_json::Deserializer::from_str(&stdout)
        .into_iter::<Value>()
        .collect::<Result<_, _>>()
        .unwrap_or_else(|e| panic!("{what}: stdout is not JSON ({e}):\n{stdout}"));
    assert_eq!(
        values.len(),
        1,
        "{what}: stdout holds {} values",
        values.len()
    );
    match values.into_iter().next().unwrap() {
        Value::Object(m) => m,
        v => panic!("{what}: stdout is not an object: {v}"),
    }
}

fn number(m: &serde_json::Map<String, Value>, k: &str) -> f64 {
    m.get(k)
        .and_then(Value::as_f64)
        .unwrap_or_else(|| panic!("`{k}` is not a number: {:?}", m.get(k)))
}

fn number_or_null(m: &serde_json::Map<String, Value>, k: &str) -> Option<f64> {
    match m.get(k) {
        Some(Value::Null) => None,
        Some(v) if v.is_number() => v.as_f64(),
        v => panic!("`{k}` is neither a number nor null: {v:?}"),
    }
}

fn count(m: &serde_json::Map<String, Value>, k: &str) -> u64 {
    m.get(k)
        .and_then(Value::as_u64)
        .unwrap_or_else(|| panic!("`{k}` is not a count: {:?}", m.get(k)))
}

fn flag(m: &serde_json::Map<String, Value>, k: &str) -> bool {
    m.get(k)
        .and_then(Value::as_bool)
        .unwrap_or_else(|| panic!("`{k}` is not a boolean: {:?}", m.get(k)))
}

fn state(name: &str) -> MissionState {
    MissionState::ALL
        .into_iter()
        .find(|s| s.as_str() == name)
        .unwrap_or_else(|| panic!("unknown state name `{name}`"))
}

/// Check one `fly --json` object; returns the outcome.
fn check_flight_json(
    out: &Output,
    what: &str,
    seed: u64,
) -> (serde_json::Map<String, Value>, String) {
    let err = text(&out.stderr);
    assert!(!err.contains("panicked"), "{what}: panicked:\n{err}");
    let m = one_json_object(out, what);
    let outcome = m
        .get("outcome")
        .and_then(Value::as_str)
        .unwrap_or_else(|| panic!("{what}: no outcome"))
        .to_string();
    assert!(
        ["success", "aborted", "crashed", "timeout"].contains(&outcome.as_str()),
        "{what}: outcome `{outcome}`"
    );
    flag(&m, "screwed_in");
    flag(&m, "free_flight_at_end");
    let search = number_or_null(&m, "search_time_s");
    let mission = number(&m, "mission_time_s");
    assert!(
        mission > 0.0 && mission.is_finite(),
        "{what}: mission time {mission}"
    );
    if let Some(s) = search {
        assert!(
            s >= 0.0 && s <= mission,
            "{what}: search time {s} of {mission}"
        );
    }
    let tests = count(&m, "hole_tests");
    assert!(count(&m, "hole_tests_failed") <= tests);
    assert!(number(&m, "peak_screw_torque_nm") >= 0.0);
    number_or_null(&m, "contact_force_rms_error_n");
    assert_eq!(count(&m, "seed"), seed, "{what}");
    let offset = m
        .get("hole_offset_m")
        .and_then(Value::as_array)
        .unwrap_or_else(|| panic!("{what}: no hole_offset_m"));
    assert_eq!(offset.len(), 2, "{what}: hole_offset_m {offset:?}");
    assert!(
        offset
            .iter()
            .all(|x| x.as_f64().is_some_and(f64::is_finite))
    );
    // Transitions: a chain from trajectory_tracking along allowed edges, in time order.
    let transitions = m
        .get("transitions")
        .and_then(Value::as_array)
        .unwrap_or_else(|| panic!("{what}: no transitions"));
    let mut at = MissionState::TrajectoryTracking;
    let mut t_prev = 0.0;
    for tr in transitions {
        let t = tr.get("t").and_then(Value::as_f64).expect("transition t");
        let from = state(tr.get("from").and_then(Value::as_str).expect("from"));
        let to = state(tr.get("to").and_then(Value::as_str).expect("to"));
        assert_eq!(from, at, "{what}: {tr}");
        assert!(MissionState::allowed(from, to), "{what}: {tr}");
        assert!(t >= t_prev && t <= mission, "{what}: {tr} at {t_prev}");
        at = to;
        t_prev = t;
    }
    // Exit code 0 exactly when the mission succeeded; 1 otherwise (2 is for refused input).
    let code = out.status.code();
    if outcome == "success" {
        assert_eq!(code, Some(0), "{what}: success but {:?}\n{err}", out.status);
    } else {
        assert_eq!(
            code,
            Some(1),
            "{what}: {outcome} but {:?}\n{err}",
            out.status
        );
    }
    (m, outcome)
}

#[test]
fn fly_json_of_a_successful_flight() {
    let out = aeroscrew(&["fly", "--hole", "0,0", "--json", "--seed", "3"]);
    let (m, outcome) = check_flight_json(&out, "fly --hole 0,0", 3);
    assert_eq!(outcome, "success", "{m:?}");
    assert!(flag(&m, "screwed_in") && flag(&m, "free_flight_at_end"));
    assert!(number_or_null(&m, "search_time_s").is_some());
    let states: Vec<&str> = m["transitions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["to"].as_str().unwrap())
        .collect();
    for s in ["contact", "hole_test", "screwing", "detaching"] {
        assert!(states.contains(&s), "never entered {s}: {states:?}");
    }
    assert_eq!(states.last(), Some(&"trajectory_tracking"));
}

#[test]
fn fly_json_reports_the_hole_offset_from_the_expected_position() {
    let out = aeroscrew(&[
        "fly",
        "--hole",
        "0.01,0",
        "--expected",
        "0.002,-0.001",
        "--json",
    ]);
    let (m, _) = check_flight_json(&out, "fly --hole 0.01,0 --expected 0.002,-0.001", 1);
    let offset: Vec<f64> = m["hole_offset_m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let want = [0.01 - 0.002, 0.0 - (-0.001)];
    assert!(
        (offset[0] - want[0]).abs() < 1e-12 && (offset[1] - want[1]).abs() < 1e-12,
        "hole_offset_m {offset:?}, want {want:?}"
    );
}

#[test]
fn campaign_rows_do_not_depend_on_the_thread_count() {
    let d1 = TempDir::new("campaign-a");
    let d2 = TempDir::new("campaign-b");
    let out1 = aeroscrew(&[
        "campaign",
        "--flights",
        "4",
        "--seed",
        "9",
        "--out",
        d1.path().to_str().unwrap(),
        "--json",
    ]);
    let out2 = aeroscrew(&[
        "campaign",
        "--flights",
        "4",
        "--seed",
        "9",
        "--threads",
        "1",
        "--out",
        d2.path().to_str().unwrap(),
    ]);
    for (o, what) in [(&out1, "campaign"), (&out2, "campaign --threads 1")] {
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{what}: {:?}\n{err}", o.status);
        assert!(!err.contains("panicked"), "{what}:\n{err}");
    }
    let csv1 = std::fs::read(d1.path().join("flights.csv")).expect("flights.csv");
    let csv2 = std::fs::read(d2.path().join("flights.csv")).expect("flights.csv");
    assert_eq!(
        text(&csv1),
        text(&csv2),
        "flights.csv differs between the default thread count and --threads 1"
    );
    let csv = text(&csv1);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 5, "header and four rows:\n{csv}");
    for (i, l) in lines[1..].iter().enumerate() {
        assert!(l.starts_with(&format!("{i},")), "row {i}: {l}");
    }

    let s = one_json_object(&out1, "campaign --json");
    assert_eq!(count(&s, "flights"), 4);
    let rate = number(&s, "success_rate");
    assert!((0.0..=1.0).contains(&rate), "success_rate {rate}");
    let outcomes = s["outcomes"].as_object().expect("outcomes is an object");
    let mut total = 0;
    for (k, v) in outcomes {
        assert!(
            ["success", "aborted", "crashed", "timeout"].contains(&k.as_str()),
            "outcome `{k}`"
        );
        total += v.as_u64().expect("outcome count");
    }
    assert_eq!(total, 4, "outcomes {outcomes:?}");
    let successes = outcomes.get("success").and_then(Value::as_u64).unwrap_or(0);
    assert!((rate - successes as f64 / 4.0).abs() < 1e-12);
    let median = number_or_null(&s, "median_search_time_s");
    let p90 = number_or_null(&s, "p90_search_time_s");
    if let (Some(m), Some(p)) = (median, p90) {
        assert!(p >= m, "p90 {p} below median {m}");
    }
    count(&s, "false_screwing_starts");
    assert!(number(&s, "flights_per_second") > 0.0);
    // The coverage bound of the default prior (uniform over the 6 cm disc) from the wall model.
    let bm = number(&s, "coverage_bound_median_s");
    let bp = number(&s, "coverage_bound_p90_s");
    assert!(bm > 1.0 && bp > bm, "bound median {bm}, p90 {bp}");
    // The same summary is written beside the rows.
    let written: Value = serde_json::from_slice(
        &std::fs::read(d1.path().join("summary.json")).expect("summary.json"),
    )
    .expect("summary.json is JSON");
    assert_eq!(written["flights"], s["flights"]);
    assert_eq!(written["outcomes"], s["outcomes"]);
}
