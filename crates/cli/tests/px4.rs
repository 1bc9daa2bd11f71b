//! `aeroscrew px4` against `aeroscrew vehicle` over DDS, two processes, each test in a network
//! namespace of its own (`unshare -n`, loopback up with multicast on): DDS discovery needs
//! multicast, which this machine's loopback lacks, and no traffic leaves the namespace.
//!
//! Without `unshare` (not root) these tests cannot run: each says so on stderr and passes as
//! NOT RUN, unless `AEROSCREW_REQUIRE_PEERS=1` (set by .ci/run), where that is a failure.

mod common_px4;

use common_px4::{NetNs, Run};
use serde_json::Value;
use std::sync::Mutex;

/// One two-process flight at a time: each runs DDS at 1 kHz in four threads, and two at once on
/// two cores would starve the runtime's 20 ms IMU watchdog.
static SERIAL: Mutex<()> = Mutex::new(());

/// The runtime's IMU watchdog in these tests: 0.5 s of wall-clock silence rather than the
/// default 20 ms (5 periods at 250 Hz). The stand-in runs in lockstep, so the flight in simulated
/// time does not depend on the machine's load, but the watchdog counts real time: on this shared
/// two-core machine a process is descheduled for 20-30 ms now and then, and with four `yes`
/// processes and two cargo builds beside the tests the two-process mission stopped at the 0.1 s
/// these tests used before ("IMU silent for 102 ms"). The runtime reports the longest gap it saw
/// (`imu_silence_max_ms`, in px4.err of a failing test's dump). What the watchdog does does not
/// depend on its limit: the stale-IMU test, whose stream stops for good, proves it fires.
const WATCHDOG: &str = "--imu-timeout 0.5";

fn json(s: &str) -> Value {
    let line = s
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .unwrap_or("null");
    serde_json::from_str(line).unwrap_or(Value::Null)
}

/// A two-process flight: the stand-in in lockstep (each IMU sample's step waits for its command,
/// as PX4's SITL does), so the control in simulated time does not depend on the machine's load.
fn flight(ns: &NetNs, vehicle_args: &str, px4_args: &str) -> Run {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    ns.run(&format!(
        r#"
"$BIN" vehicle --json --speed 4 --lockstep --servo-link "$DIR/servo" --wait-timeout 30 {vehicle_args} > "$DIR/vehicle.out" 2> "$DIR/vehicle.err" &
V=$!
i=0; while [ ! -e "$DIR/servo" ] && [ $i -lt 200 ]; do sleep 0.05; i=$((i+1)); done
"$BIN" px4 --servo "$DIR/servo" --wait-timeout 30 {px4_args} > "$DIR/px4.out" 2> "$DIR/px4.err"
echo $? > "$DIR/px4.rc"
wait $V
echo $? > "$DIR/vehicle.rc"
"#
    ))
}

#[test]
fn two_process_mission_succeeds_with_the_screw_in() {
    let Some(ns) = NetNs::new("two_process_mission_succeeds_with_the_screw_in") else {
        return;
    };
    // The hole drawn from the mission's own prior (the default seed 1: 26.3 mm in y and 8.7 mm
    // in z from the expected position, as `aeroscrew fly --seed 1` draws it), found by the
    // coverage search over the wire as in the simulator (56 s of search there).
    let r = flight(&ns, "--seed 1", WATCHDOG);
    let v = json(&r.file("vehicle.out"));
    assert_eq!(v["outcome"], "success", "{}", r.dump());
    assert_eq!(v["screwed_in"], true, "{}", r.dump());
    assert_eq!(v["free_flight_at_end"], true);
    assert_eq!(v["false_screwing_starts"], 0);
    assert_eq!(r.code("px4.rc"), 0, "{}", r.dump());
    assert_eq!(v["vehicle"]["offboard_end"], "mission_end");
    assert_eq!(v["vehicle"]["invalid_motor_entries"], 0);
    assert_eq!(v["vehicle"]["servo_torque_on_at_end"], false);
    assert_eq!(v["vehicle"]["servo_turned"], true);
    let states: Vec<&str> = v["transitions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["to"].as_str().unwrap())
        .collect();
    assert!(
        states.contains(&"screwing") && states.contains(&"detaching"),
        "{states:?}"
    );
    let lo = v["vehicle"]["control_min"].as_f64().unwrap();
    let hi = v["vehicle"]["control_max"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&lo) && (0.0..=1.0).contains(&hi));
}

#[test]
fn two_process_corner_scenario_aborts_without_screwing() {
    let Some(ns) = NetNs::new("two_process_corner_scenario_aborts_without_screwing") else {
        return;
    };
    // Fig. 10: the search starts in a corner against two hard stops, the hole 6 cm away; a short
    // search limit keeps the run short.
    std::fs::write(
        ns.dir().join("corner.toml"),
        "[mission]\nsearch_time_limit_s = 20.0\n",
    )
    .unwrap();
    let r = flight(
        &ns,
        "--seed 2 --expected 0.085,0.085 --hole 0.02,0.02 --config \"$DIR/corner.toml\"",
        &format!("--expected 0.085,0.085 --config \"$DIR/corner.toml\" {WATCHDOG}"),
    );
    let v = json(&r.file("vehicle.out"));
    assert_eq!(v["outcome"], "aborted", "{}", r.dump());
    assert_eq!(v["screwed_in"], false);
    assert_eq!(v["false_screwing_starts"], 0, "{}", r.dump());
    assert_eq!(v["vehicle"]["servo_turned"], false, "{}", r.dump());
    assert_eq!(r.code("px4.rc"), 1, "{}", r.dump());
    assert_eq!(v["vehicle"]["servo_torque_on_at_end"], false);
}

#[test]
fn stale_imu_stops_streaming_and_px4_failsafe_takes_over() {
    let Some(ns) = NetNs::new("stale_imu_stops_streaming_and_px4_failsafe_takes_over") else {
        return;
    };
    // The watchdog must fire before the stand-in's offboard-loss failsafe (1 s of simulated
    // time without a heartbeat: 0.25 s of wall time at speed 4, less if lockstep does not wait),
    // so this test keeps 0.1 s: at the 0.5 s of the others the stand-in switched first (exit 4).
    // A stall that trips it early ends the same way, with the IMU silent.
    let r = flight(
        &ns,
        "--seed 1 --hole 0.003,0.0 --imu-stop-at 3",
        "--imu-timeout 0.1",
    );
    let v = json(&r.file("vehicle.out"));
    assert_eq!(r.code("px4.rc"), 3, "{}", r.dump());
    assert!(r.file("px4.err").contains("IMU silent"), "{}", r.dump());
    assert_eq!(
        v["vehicle"]["offboard_end"],
        "failsafe_offboard_loss",
        "{}",
        r.dump()
    );
    assert_eq!(v["vehicle"]["servo_torque_on_at_end"], false);
    assert_ne!(v["outcome"], "crashed", "{}", r.dump());
}

#[test]
fn stale_mocap_aborts_then_stops_streaming() {
    let Some(ns) = NetNs::new("stale_mocap_aborts_then_stops_streaming") else {
        return;
    };
    // Runtime limits shorter than the onboard's own 1 s (simulated) mocap timeout at speed 4.
    let r = flight(
        &ns,
        "--seed 1 --hole 0.003,0.0 --mocap-stop-at 3",
        &format!("--mocap-timeout 0.1 --estimate-timeout 0.3 {WATCHDOG}"),
    );
    let v = json(&r.file("vehicle.out"));
    assert_eq!(r.code("px4.rc"), 3, "{}", r.dump());
    let err = r.file("px4.err");
    assert!(
        err.contains("no motion capture for") && err.contains("mission aborted"),
        "{}",
        r.dump()
    );
    assert!(err.contains("the estimate cannot recover"), "{}", r.dump());
    assert_eq!(
        v["vehicle"]["offboard_end"],
        "failsafe_offboard_loss",
        "{}",
        r.dump()
    );
    assert_eq!(v["vehicle"]["servo_torque_on_at_end"], false);
}

#[test]
fn leaving_offboard_stops_the_mission_and_the_servo() {
    let Some(ns) = NetNs::new("leaving_offboard_stops_the_mission_and_the_servo") else {
        return;
    };
    let r = flight(
        &ns,
        "--seed 1 --hole 0.003,0.0 --leave-offboard-at 3",
        WATCHDOG,
    );
    let v = json(&r.file("vehicle.out"));
    assert_eq!(r.code("px4.rc"), 4, "{}", r.dump());
    assert!(r.file("px4.err").contains("left offboard"), "{}", r.dump());
    assert_eq!(v["vehicle"]["offboard_end"], "pilot");
    assert_eq!(v["vehicle"]["servo_torque_on_at_end"], false);
}

#[test]
fn malformed_and_non_finite_messages_are_refused_without_panic() {
    let Some(ns) = NetNs::new("malformed_and_non_finite_messages_are_refused_without_panic") else {
        return;
    };
    // 0.2 s of NaN IMU samples, NaN poses and undecodable sensor_combined in the approach: the
    // runtime refuses them; a 0.2 s IMU gap is beyond the 20 ms watchdog, so widen it. The hole
    // is drawn from the mission's prior (seed 1), as in the flight above.
    let r = flight(&ns, "--seed 1 --garbage-at 2", "--imu-timeout 0.5");
    let v = json(&r.file("vehicle.out"));
    let err = r.file("px4.err");
    assert!(!err.contains("panicked"), "{}", r.dump());
    let stats: Value = err
        .lines()
        .filter_map(|l| l.strip_prefix("aeroscrew px4: {"))
        .map(|l| serde_json::from_str(&format!("{{{l}")).unwrap())
        .next()
        .unwrap_or(Value::Null);
    assert!(
        stats["imu_refused"].as_u64().unwrap_or(0) >= 10,
        "{}",
        r.dump()
    );
    assert!(
        stats["mocap_refused"].as_u64().unwrap_or(0) >= 5,
        "{}",
        r.dump()
    );
    assert_eq!(stats["commands_refused"], 0, "{}", r.dump());
    assert_eq!(v["outcome"], "success", "{}", r.dump());
}

#[test]
fn sigint_switches_the_servo_off_and_stops_streaming() {
    let Some(ns) = NetNs::new("sigint_switches_the_servo_off_and_stops_streaming") else {
        return;
    };
    // SIGINT while screwing: the runtime must leave the servo's torque off.
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let r = ns.run(&format!(
        r#"
"$BIN" vehicle --json --speed 4 --lockstep --servo-link "$DIR/servo" --seed 1 > "$DIR/vehicle.out" 2> "$DIR/vehicle.err" &
V=$!
i=0; while [ ! -e "$DIR/servo" ] && [ $i -lt 200 ]; do sleep 0.05; i=$((i+1)); done
"$BIN" px4 --servo "$DIR/servo" {WATCHDOG} > "$DIR/px4.out" 2> "$DIR/px4.err" &
P=$!
i=0; while ! grep -q "screwing " "$DIR/px4.err" && [ $i -lt 1200 ]; do sleep 0.1; i=$((i+1)); done
sleep 1
kill -INT $P
wait $P
echo $? > "$DIR/px4.rc"
wait $V
echo $? > "$DIR/vehicle.rc"
"#
    ));
    let v = json(&r.file("vehicle.out"));
    assert_eq!(r.code("px4.rc"), 130, "{}", r.dump());
    assert!(r.file("px4.err").contains("signal 2"), "{}", r.dump());
    assert_eq!(v["vehicle"]["servo_turned"], true, "{}", r.dump());
    assert_eq!(
        v["vehicle"]["servo_torque_on_at_end"],
        false,
        "{}",
        r.dump()
    );
    assert_eq!(
        v["vehicle"]["offboard_end"],
        "failsafe_offboard_loss",
        "{}",
        r.dump()
    );
}
