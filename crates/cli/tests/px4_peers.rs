//! Independent peers, not built from this project's code: Eclipse Cyclone DDS (Python
//! `cyclonedds`, IDL written from px4_msgs) in front of `aeroscrew px4`, and ROBOTIS's
//! `dynamixel-sdk` against the emulated servo of `aeroscrew vehicle`. Each runs in a network
//! namespace of its own.
//!
//! The peers' Python comes from `crates/px4/peers/requirements.txt` in
//! `crates/px4/peers/.venv` (or `AEROSCREW_PEERS_PYTHON`); .ci/run makes it. Without it, or
//! without `unshare`, the tests say plainly that they did not run, and fail under
//! `AEROSCREW_REQUIRE_PEERS=1`.

mod common_px4;

use common_px4::{NetNs, not_run};
use serde_json::Value;
use std::path::PathBuf;
use std::sync::Mutex;

/// One peer run at a time (each is timing-sensitive on two cores).
static SERIAL: Mutex<()> = Mutex::new(());

fn peers_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../px4/peers")
}

fn python(test: &str) -> Option<PathBuf> {
    let py = std::env::var_os("AEROSCREW_PEERS_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| peers_dir().join(".venv/bin/python"));
    let ok = std::process::Command::new(&py)
        .args(["-c", "import cyclonedds, dynamixel_sdk"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        not_run(
            test,
            &format!(
                "needs the Python peers at {} (python3 -m venv crates/px4/peers/.venv && crates/px4/peers/.venv/bin/pip install -r crates/px4/peers/requirements.txt)",
                py.display()
            ),
        );
        return None;
    }
    Some(py)
}

fn json(s: &str) -> Value {
    let line = s
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .unwrap_or("null");
    serde_json::from_str(line).unwrap_or(Value::Null)
}

fn hover(test: &str, garbage: bool) {
    let Some(py) = python(test) else { return };
    let Some(ns) = NetNs::new(test) else { return };
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let flag = if garbage { "--garbage" } else { "" };
    // The IMU watchdog at 0.5 s rather than 20 ms: the Python peer's 250 Hz loop stalls for over
    // 100 ms now and then on this loaded 2-core machine (seen: the runtime stopped after 559 of
    // 1750 samples with a 0.1 s limit), and the garbage run sends 0.2 s of NaN samples, which
    // are refused and so count as silence. The watchdog is tested in tests/px4.rs.
    let r = ns.run(&format!(
        r#"
"$BIN" px4 --print-px4-params > "$DIR/params.txt" || exit 90
"$BIN" px4 --no-servo --wait-timeout 20 --imu-timeout 0.5 > "$DIR/px4.out" 2> "$DIR/px4.err" &
P=$!
PYTHONPATH="{peers}" "{py}" "{peers}/hover_peer.py" --params "$DIR/params.txt" {flag} > "$DIR/peer.out" 2> "$DIR/peer.err"
echo $? > "$DIR/peer.rc"
kill -TERM $P
wait $P
echo $? > "$DIR/px4.rc"
"#,
        peers = peers_dir().display(),
        py = py.display()
    ));
    let v = json(&r.file("peer.out"));
    assert_eq!(v["failures"], Value::Array(vec![]), "{}", r.dump());
    assert_eq!(r.code("peer.rc"), 0, "{}", r.dump());
    // The peer's IMU stops when it ends: the watchdog stops the runtime (3), unless the SIGTERM
    // sent then came first (128 + 15).
    let rc = r.code("px4.rc");
    assert!(
        rc == 143 || (rc == 3 && r.file("px4.err").contains("IMU silent")),
        "{}",
        r.dump()
    );
    assert!(!r.file("px4.err").contains("panicked"), "{}", r.dump());
    if garbage {
        let err = r.file("px4.err");
        let stats: Value = err
            .lines()
            .filter_map(|l| l.strip_prefix("aeroscrew px4: {"))
            .map(|l| serde_json::from_str(&format!("{{{l}")).unwrap())
            .next()
            .unwrap_or(Value::Null);
        assert!(
            stats["imu_refused"].as_u64().unwrap_or(0) >= 40,
            "{}",
            r.dump()
        );
        assert!(
            stats["mocap_refused"].as_u64().unwrap_or(0) >= 5,
            "{}",
            r.dump()
        );
    }
}

#[test]
fn cyclone_dds_peer_sees_a_level_hover_and_a_push_back_in_px4_frames() {
    hover(
        "cyclone_dds_peer_sees_a_level_hover_and_a_push_back_in_px4_frames",
        false,
    );
}

#[test]
fn cyclone_dds_peer_malformed_and_nan_messages_are_refused() {
    hover(
        "cyclone_dds_peer_malformed_and_nan_messages_are_refused",
        true,
    );
}

#[test]
fn dynamixel_sdk_reads_and_writes_the_emulated_servo() {
    let test = "dynamixel_sdk_reads_and_writes_the_emulated_servo";
    let Some(py) = python(test) else { return };
    let Some(ns) = NetNs::new(test) else { return };
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let r = ns.run(&format!(
        r#"
"$BIN" vehicle --servo-link "$DIR/servo" --servo-id 3 --wait-timeout 6 > "$DIR/vehicle.out" 2> "$DIR/vehicle.err" &
V=$!
i=0; while [ ! -e "$DIR/servo" ] && [ $i -lt 200 ]; do sleep 0.05; i=$((i+1)); done
"{py}" "{peers}/dxl_peer.py" "$DIR/servo" 3 > "$DIR/peer.out" 2> "$DIR/peer.err"
echo $? > "$DIR/peer.rc"
wait $V
"#,
        peers = peers_dir().display(),
        py = py.display()
    ));
    let v = json(&r.file("peer.out"));
    assert_eq!(v["failures"], Value::Array(vec![]), "{}", r.dump());
    assert_eq!(v["model"], 1120);
    assert_eq!(v["operating_mode"], 5);
    assert_eq!(r.code("peer.rc"), 0, "{}", r.dump());
}
