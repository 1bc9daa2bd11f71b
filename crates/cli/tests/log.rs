//! `fly --log` and `fly --plots` end to end, through the built binary.
//!
//! The flight is the hole-at-the-centre mission (`--hole 0,0`): the tip drops into the hole on
//! the first ray, so the whole mission (approach, contact, search, hole test, screwing,
//! detaching, return) is flown in about 44 s of simulated time, well under a second of real time.
//! The onboard software runs at 250 Hz and the log records every control period from the first
//! one with an estimate (t0, one motion-capture latency in) to the end of the mission T
//! inclusive, so each control-rate topic holds `(T - t0) * 250 + 1` messages.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// The control rate of the default configuration, Hz.
const RATE_HZ: f64 = 250.0;

const SAMPLE_TOPICS: [&str; 11] = [
    "/state",
    "/tcp",
    "/wrench",
    "/attitude",
    "/contact",
    "/hole",
    "/pose",
    "/truth/pose",
    "/truth",
    "/rotors",
    "/calibration",
];

fn aeroscrew(args: &[&str], extra: &Path) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_aeroscrew"))
        .args(args)
        .arg(extra)
        .output()
        .expect("the binary runs");
    assert!(
        out.status.success(),
        "aeroscrew {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
fn log_holds_one_message_per_control_period_on_every_topic() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("f.mcap");
    let out = aeroscrew(&["fly", "--hole", "0,0", "--json", "--log"], &path);
    // stdout stays the one JSON object of `fly --json`.
    let flight: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(flight["outcome"], "success");
    let t_end = flight["mission_time_s"].as_f64().expect("mission time");
    let transitions = flight["transitions"].as_array().expect("transitions");

    let bytes = std::fs::read(&path).expect("the log exists");
    let mut count: BTreeMap<String, u64> = BTreeMap::new();
    let mut first_ns: BTreeMap<String, u64> = BTreeMap::new();
    let mut last_ns: BTreeMap<String, u64> = BTreeMap::new();
    let mut f_des_in_search = Vec::new();
    let mut state_at = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a readable message");
        let topic = m.channel.topic.clone();
        assert_eq!(m.channel.message_encoding, "json", "{topic}");
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema", "{topic}");
        let schema: serde_json::Value =
            serde_json::from_slice(&schema.data).expect("the schema is JSON");
        let msg: serde_json::Value = serde_json::from_slice(&m.data).expect("a JSON message");
        if topic == "/calibration" {
            // Every field the onboard calibration reports is described, and nothing else.
            let keys = |v: &serde_json::Value| -> Vec<String> {
                let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
                k.sort();
                k
            };
            assert_eq!(keys(&msg), keys(&schema["properties"]), "{topic}");
        }
        let n = count.entry(topic.clone()).or_default();
        *n += 1;
        assert_eq!(
            m.sequence as u64, *n,
            "{topic}: sequence numbers count up from 1"
        );
        first_ns.entry(topic.clone()).or_insert(m.log_time);
        let prev = last_ns.insert(topic.clone(), m.log_time).unwrap_or(0);
        assert!(m.log_time >= prev, "{topic}: time goes forward");
        match topic.as_str() {
            "/state" => {
                state_at.insert(m.log_time, msg["state"].as_str().unwrap().to_string());
            }
            "/wrench"
                if state_at.get(&m.log_time).map(String::as_str) == Some("search_pattern") =>
            {
                f_des_in_search.push(msg["f_des"].as_f64().expect("force control on"));
            }
            "/pose" | "/truth/pose" => {
                assert_eq!(msg["frame_id"], "world");
                let q = &msg["pose"]["orientation"];
                let norm: f64 = ["x", "y", "z", "w"]
                    .iter()
                    .map(|k| q[k].as_f64().unwrap().powi(2))
                    .sum();
                assert!(
                    (norm - 1.0).abs() < 1e-6,
                    "{topic}: a unit quaternion at {} ns: {q}",
                    m.log_time
                );
            }
            _ => {}
        }
    }

    // The log starts at the estimator's first motion-capture fix, one mocap latency (10 ms)
    // after the start, on the next control period (12 ms).
    let t_first = first_ns["/state"] as f64 * 1e-9;
    assert!((0.0..=0.02).contains(&t_first), "starts at {t_first} s");
    let periods = ((t_end - t_first) * RATE_HZ).round() as u64 + 1;
    for topic in SAMPLE_TOPICS {
        assert_eq!(
            first_ns[topic], first_ns["/state"],
            "{topic}: starts with the others"
        );
        assert_eq!(
            count.get(topic),
            Some(&periods),
            "{topic}: one message per period"
        );
        // Nanoseconds from the flight start: the last period is the mission's end.
        let end_ns = last_ns[topic] as f64;
        assert!(
            (end_ns - t_end * 1e9).abs() < 1e3,
            "{topic}: ends at {end_ns} ns"
        );
    }
    assert_eq!(count["/transitions"], transitions.len() as u64);
    assert_eq!(count["/pattern"], 1);
    assert_eq!(
        count.len(),
        SAMPLE_TOPICS.len() + 2,
        "no other topics: {count:?}"
    );
    // The force controller's setpoint while sliding on the plate: the paper's 2 N of Table I
    // (`mission.contact_force`) until the hole detector's depth veto is armed, then the search's
    // 4.5 N (`mission.search_contact_force`), as the onboard software tracked them.
    assert!(!f_des_in_search.is_empty());
    assert!(f_des_in_search.iter().all(|f| *f == 2.0 || *f == 4.5));
    assert_eq!(f_des_in_search.first(), Some(&2.0));
    // Once armed it stays: no 2 N after the first 4.5 N.
    if let Some(k) = f_des_in_search.iter().position(|f| *f == 4.5) {
        assert!(f_des_in_search[k..].iter().all(|f| *f == 4.5));
    }

    // The summary agrees, so tools that only read it (Foxglove's timeline) see the same.
    let summary = mcap::Summary::read(&bytes)
        .expect("a summary")
        .expect("a summary section");
    let stats = summary.stats.expect("statistics");
    let total: u64 = count.values().sum();
    assert_eq!(stats.message_count, total);
    assert_eq!(stats.message_end_time, (t_end * 1e9).round() as u64);
    // Written atomically: nothing but the log is left in the directory.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["f.mcap"]);
}

#[test]
fn plots_writes_each_figure_as_png_and_svg() {
    let dir = tempfile::tempdir().expect("temp dir");
    let plots = dir.path().join("plots");
    let out = aeroscrew(&["fly", "--hole", "0,0", "--plots"], &plots);
    assert!(String::from_utf8_lossy(&out.stdout).contains("outcome            success"));
    for n in [6, 7, 8, 9, 10, 12] {
        let png = std::fs::read(plots.join(format!("fig{n}.png"))).expect("the PNG exists");
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "fig{n}.png is a PNG");
        // A blank canvas of this size compresses to a few kB; lines and text make it larger.
        assert!(
            png.len() > 20_000,
            "fig{n}.png has content: {} bytes",
            png.len()
        );
        let svg = std::fs::read_to_string(plots.join(format!("fig{n}.svg"))).expect("the SVG");
        assert!(svg.contains("<svg"), "fig{n}.svg is an SVG");
        assert!(svg.contains("<polyline"), "fig{n}.svg has lines");
        assert!(
            svg.contains("[s]") || svg.contains("in H [m]"),
            "fig{n}.svg has axes"
        );
    }
    // No temporary file is left behind.
    let mut names: Vec<String> = std::fs::read_dir(&plots)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    // Figs. 6-10 and 12 (the coverage map), each as PNG and SVG.
    assert_eq!(names.len(), 12, "{names:?}");
    assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
}
