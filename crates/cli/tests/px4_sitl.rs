//! Real PX4 in the loop: PX4 SITL built from PX4's own sources at the v1.17 branch point and the
//! eProsima Micro XRCE-DDS Agent v2.4.2 (`../shared/px4-sitl` beside the repository, or
//! `AEROSCREW_PX4_SITL`), each test in a network namespace of its own with its own PX4 instance
//! number (PX4's `/tmp/px4_lock-N` and `/tmp/px4-sock-N` are not isolated by a namespace).
//!
//! Without the package, `unshare` or the Python peers these tests say plainly that they did not
//! run, and fail under `AEROSCREW_REQUIRE_PEERS=1` (.ci/run).

mod common_px4;

use common_px4::{NetNs, Run, not_run};
use serde_json::Value;
use std::path::PathBuf;
use std::sync::Mutex;

/// One PX4 at a time: each is a few threads at 250 Hz beside the runtime and the simulator.
static SERIAL: Mutex<()> = Mutex::new(());

fn peers_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../px4/peers")
}

/// The PX4 SITL package: `AEROSCREW_PX4_SITL`, else `../shared/px4-sitl` beside the repository.
fn px4_sitl(test: &str) -> Option<PathBuf> {
    let dir = std::env::var_os("AEROSCREW_PX4_SITL")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/px4-sitl")
        });
    let ok = [
        "run-sitl",
        "run-agent",
        "bin/px4",
        "agent/bin/MicroXRCEAgent",
    ]
    .iter()
    .all(|f| dir.join(f).is_file());
    if !ok {
        not_run(
            test,
            &format!(
                "needs PX4 SITL and the Micro XRCE-DDS Agent at {} (../shared/px4-sitl, or set AEROSCREW_PX4_SITL)",
                dir.display()
            ),
        );
        return None;
    }
    Some(dir.canonicalize().unwrap_or(dir))
}

fn python(test: &str) -> Option<PathBuf> {
    let py = std::env::var_os("AEROSCREW_PEERS_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| peers_dir().join(".venv/bin/python"));
    let ok = std::process::Command::new(&py)
        .args(["-c", "import cyclonedds"])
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

/// The shell around a PX4 run: the agent, PX4 instance `instance` with airframe `airframe` (its
/// log in `px4.log`, its work directory in `$DIR/work`), `body` in between, then PX4 and the
/// agent stopped. `PX4_PARAM_*` in the environment set PX4's parameters at boot.
fn with_px4(pkg: &std::path::Path, instance: u32, airframe: u32, env: &str, body: &str) -> String {
    format!(
        r#"
PKG="{pkg}"
export PX4_UXRCE_DDS_NS="" PX4_PARAM_SDLOG_MODE=-1
{env}
"$PKG/run-agent" udp4 -p 8888 > "$DIR/agent.log" 2>&1 &
AG=$!
"$PKG/run-sitl" {instance} {airframe} "$DIR/work" > "$DIR/px4.log" 2>&1 &
PX=$!
{body}
"$DIR/work/.bin/px4-shutdown" --instance {instance} > /dev/null 2>&1 || kill -TERM $PX 2>/dev/null
i=0; while kill -0 $PX 2>/dev/null && [ $i -lt 50 ]; do sleep 0.1; i=$((i+1)); done
kill -KILL $PX 2>/dev/null
kill -TERM $AG 2>/dev/null
wait
"#,
        pkg = pkg.display()
    )
}

fn dump(r: &Run) -> String {
    let mut s = r.dump();
    for f in ["px4.log", "agent.log"] {
        let c = r.file(f);
        let tail: Vec<&str> = c.lines().rev().take(60).collect();
        s.push_str(&format!(
            "--- {f} (last 60 lines):\n{}\n",
            tail.into_iter().rev().collect::<Vec<_>>().join("\n")
        ));
    }
    s
}

/// Stock firmware: PX4's own SIH hexarotor (airframe 10044, its own physics, no aeroscrew
/// world), the real agent, a motion-capture pose and a pilot on `/fmu/in/vehicle_command` from
/// a Cyclone DDS peer. `aeroscrew px4` must start on the 100 Hz PX4 delivers (not refuse it),
/// stream `offboard_control_mode` before offboard and no `actuator_motors`, and once PX4 is
/// armed in offboard, one `actuator_motors` per delivered sample at that rate, which PX4 takes
/// (it stays in offboard, armed). The commands are the tilted hexacopter's, not SIH's flat one:
/// only the streams are checked, for two seconds of PX4 time.
#[test]
fn stock_px4_sih_streams_offboard_and_motors_at_the_delivered_rate() {
    let test = "stock_px4_sih_streams_offboard_and_motors_at_the_delivered_rate";
    let Some(pkg) = px4_sitl(test) else { return };
    let Some(py) = python(test) else { return };
    let Some(ns) = NetNs::new(test) else { return };
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let body = format!(
        r#"
"$BIN" px4 --no-servo --wait-timeout 60 --imu-timeout 0.5 > "$DIR/px4.out" 2> "$DIR/px4.err" &
P=$!
PYTHONPATH="{peers}" "{py}" "{peers}/sih_peer.py" --sysid 12 --timeout 90 > "$DIR/peer.out" 2> "$DIR/peer.err"
echo $? > "$DIR/peer.rc"
kill -TERM $P
wait $P
echo $? > "$DIR/px4.rc"
"#,
        peers = peers_dir().display(),
        py = py.display()
    );
    let r = ns.run(&with_px4(&pkg, 11, 10044, "", &body));
    let v = json(&r.file("peer.out"));
    let err = r.file("px4.err");
    // "the onboard software runs at N Hz": the rate PX4 delivers, not the configured 250.
    let runs_at: f64 = err
        .split("the onboard software runs at ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.0);
    assert!((95.0..=105.0).contains(&runs_at), "{}", dump(&r));
    assert!(!err.contains("refused:"), "{}", dump(&r));
    assert_eq!(v["armed"], true, "{}", dump(&r));
    assert_eq!(v["offboard"], true, "{}", dump(&r));
    assert_eq!(v["motors_before_offboard"], 0, "{}", dump(&r));
    let hz = |k: &str| v[k].as_f64().unwrap_or(0.0);
    assert!(
        (90.0..=110.0).contains(&hz("actuator_motors_hz")),
        "{}",
        dump(&r)
    );
    assert!(
        (90.0..=110.0).contains(&hz("offboard_control_mode_hz")),
        "{}",
        dump(&r)
    );
    // One command per delivered sample, and the samples are PX4's 8 and 12 ms.
    assert_eq!(v["distinct_samples_answered"], v["actuator_motors_n"]);
    let iv: Vec<i64> = v["sample_intervals_ms"]
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_i64).collect())
        .unwrap_or_default();
    assert!(iv.contains(&8) && iv.contains(&12), "{}", dump(&r));
    // The pilot's disarm ends offboard: the runtime stops on its own (exit 4).
    assert_eq!(r.code("px4.rc"), 4, "{}", dump(&r));
}

/// PX4 SITL (airframe 10016: `simulator_mavlink`, PX4's physics-engine interface) configured by
/// the parameter file `aeroscrew px4 --print-px4-params` prints, as `edit` leaves it in
/// `$DIR/params.txt` (set at boot through `PX4_PARAM_*`, with `UXRCE_DDS_SYNCT 0` so that DDS
/// time stamps are PX4's clock, the simulated time), `aeroscrew vehicle --sitl` as its physics
/// and pilot, and `aeroscrew px4` with the emulated servo.
fn sitl_flight(
    pkg: &std::path::Path,
    ns: &NetNs,
    instance: u32,
    edit: &str,
    vehicle_args: &str,
    px4_args: &str,
) -> Run {
    sitl_flight_with(pkg, ns, instance, edit, vehicle_args, px4_args, "")
}

/// [`sitl_flight`] with `during` run while the flight goes on (`$V` the vehicle's process, `$P`
/// the runtime's), before the script waits for the vehicle.
fn sitl_flight_with(
    pkg: &std::path::Path,
    ns: &NetNs,
    instance: u32,
    edit: &str,
    vehicle_args: &str,
    px4_args: &str,
    during: &str,
) -> Run {
    let env = format!(
        r#"
"$BIN" px4 --print-px4-params > "$DIR/shipped.txt" || exit 90
cp "$DIR/shipped.txt" "$DIR/params.txt"
{edit}
eval "$(grep -v '^#' "$DIR/params.txt" | awk 'NF==2 {{print "export PX4_PARAM_"$1"="$2}}')"
export PX4_PARAM_UXRCE_DDS_SYNCT=0
"#
    );
    let body = format!(
        r#"
"$BIN" vehicle --sitl 127.0.0.1:{sim} --pilot-link 127.0.0.1:{api} --json --servo-link "$DIR/servo" --wait-timeout 90 {vehicle_args} > "$DIR/vehicle.out" 2> "$DIR/vehicle.err" &
V=$!
i=0; while [ ! -e "$DIR/servo" ] && [ $i -lt 200 ]; do sleep 0.05; i=$((i+1)); done
"$BIN" px4 --servo "$DIR/servo" --wait-timeout 90 --imu-timeout 0.5 {px4_args} > "$DIR/px4.out" 2> "$DIR/px4.err" &
P=$!
{during}
wait $V
echo $? > "$DIR/vehicle.rc"
kill -TERM $P 2>/dev/null
wait $P
echo $? > "$DIR/px4.rc"
"#,
        sim = 4560 + instance,
        api = 14580 + instance,
    );
    ns.run(&with_px4(pkg, instance, 10016, &env, &body))
}

/// The shipped parameter file flies, through PX4's own controller and through the runtime: the
/// pilot (MAVLink on PX4's API link) takes off in position mode with PX4 flying the printed
/// `CA_ROTOR*` geometry, switches to offboard in a hover; `aeroscrew px4` flies the approach for
/// 4 s through PX4's mixer, every output PX4 sends to the motors being one of the runtime's
/// commands in the shipped motor order; EKF2, fusing the motion capture the runtime forwards as
/// external vision, stays valid and within 2 cm of the truth while offboard; the pilot switches
/// back to position mode and PX4 holds the vehicle, armed.
#[test]
fn px4_sitl_flies_the_shipped_parameter_file_through_the_runtime() {
    let test = "px4_sitl_flies_the_shipped_parameter_file_through_the_runtime";
    let Some(pkg) = px4_sitl(test) else { return };
    let Some(ns) = NetNs::new(test) else { return };
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let r = sitl_flight(&pkg, &ns, 12, "", "--seed 1 --leave-offboard-at 4", "");
    let v = json(&r.file("vehicle.out"));
    let s = &v["sitl"];
    assert_ne!(v["outcome"], "crashed", "{}", dump(&r));
    assert!(s["offboard_engaged_s"].is_number(), "{}", dump(&r));
    assert_eq!(s["offboard_end"], "pilot", "{}", dump(&r));
    let c = &s["commands"];
    let n = c["hil_controls_offboard"].as_u64().unwrap_or(0);
    // 4 s at the ~100 Hz PX4 forwards.
    assert!(n >= 300, "{}", dump(&r));
    // Every output of offboard is one of the runtime's commands, judged by PX4's clock (the
    // engine's `CommandReport`). Judged by the order in which outputs (TCP) and commands and
    // control modes (DDS) reached the engine, as this test did before, 1-9 of about 490 outputs
    // were unmatched in each of 8 flights with two `yes` processes beside them (0 in 12 flights
    // without): in 3 the output stamped with the very PX4 time of the switch to offboard, before
    // any command, equal to the allocator's output before it to 0.001 (PX4's step of the switch,
    // its allocator's last: not offboard); the other 37 were outputs whose command reached the
    // engine after them (the newest command known on their arrival was 12-204 ms older).
    let unmatched = serde_json::to_string_pretty(&c["unmatched_outputs"]).unwrap_or_default();
    assert_eq!(c["matched"].as_u64(), Some(n), "{unmatched}\n{}", dump(&r));
    assert_eq!(c["unmatched"], 0, "{unmatched}\n{}", dump(&r));
    assert!(
        c["runtime_commands"].as_u64().unwrap_or(0) <= n + 10,
        "{}",
        dump(&r)
    );
    assert!(c["lag_ms"][0].as_f64().is_some(), "{}", dump(&r));
    let e = &s["ekf"];
    assert_eq!(e["invalid"], 0, "{}", dump(&r));
    let err = e["max_error_offboard_m"].as_f64().unwrap_or(1.0);
    assert!(err < 0.02, "EKF2 {err} m from the truth: {}", dump(&r));
    assert!(e["samples"].as_u64().unwrap_or(0) > 300, "{}", dump(&r));
    // PX4's position mode holds it for the 2 s the flight goes on, armed.
    let h = &s["hold"];
    assert!(
        h["duration_s"].as_f64().unwrap_or(0.0) >= 1.9,
        "{}",
        dump(&r)
    );
    assert!(
        h["max_deviation_m"].as_f64().unwrap_or(1.0) < 0.3,
        "{}",
        dump(&r)
    );
    assert_eq!(s["px4_main_mode_at_end"], 3, "{}", dump(&r));
    assert_eq!(s["px4_armed_at_end"], true, "{}", dump(&r));
    assert_eq!(s["servo_torque_on_at_end"], false, "{}", dump(&r));
    // The runtime stops on its own when the pilot leaves offboard (exit 4).
    assert_eq!(r.code("px4.rc"), 4, "{}", dump(&r));
}

/// The parameter file decides how PX4 drives the vehicle: with motors 1 and 2 swapped in the
/// outputs (`PWM_MAIN_FUNC1 102`, `PWM_MAIN_FUNC2 101`), or the geometry of rotors 0 and 1
/// swapped in `CA_ROTOR*` (the outputs right), PX4's own controller cannot fly the vehicle: it
/// crashes in the take-off, before offboard. The shipped file flies (the test above).
#[test]
fn a_wrong_motor_order_or_geometry_in_the_parameter_file_crashes() {
    let test = "a_wrong_motor_order_or_geometry_in_the_parameter_file_crashes";
    let Some(pkg) = px4_sitl(test) else { return };
    let Some(ns) = NetNs::new(test) else { return };
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let order = r#"sed -e 's/^PWM_MAIN_FUNC1 101$/PWM_MAIN_FUNC1 102/' -e 's/^PWM_MAIN_FUNC2 102$/PWM_MAIN_FUNC2 101/' "$DIR/shipped.txt" > "$DIR/params.txt"
grep -q '^PWM_MAIN_FUNC1 102$' "$DIR/params.txt" || exit 91"#;
    let geometry = r#"sed -e 's/^CA_ROTOR0_/CA_ROTORX_/' -e 's/^CA_ROTOR1_/CA_ROTOR0_/' -e 's/^CA_ROTORX_/CA_ROTOR1_/' "$DIR/shipped.txt" > "$DIR/params.txt"
cmp -s "$DIR/shipped.txt" "$DIR/params.txt" && exit 91"#;
    for (what, edit) in [("motor order", order), ("geometry", geometry)] {
        let r = sitl_flight(&pkg, &ns, 13, edit, "--seed 1", "");
        assert_ne!(r.status.code(), Some(91), "{what}: the edit did not apply");
        let v = json(&r.file("vehicle.out"));
        let s = &v["sitl"];
        assert!(s["armed_s"].is_number(), "{what}: {}", dump(&r));
        assert_eq!(v["outcome"], "crashed", "{what}: {}", dump(&r));
        assert!(s["offboard_engaged_s"].is_null(), "{what}: {}", dump(&r));
    }
}

/// The configuration files of the whole mission's flight (written into `$DIR` by the flight's
/// script; why each, in the whole-mission test's comment): `world.toml` for the vehicle (no rotor
/// vibration), `px4.toml` for the runtime (PX4's lag).
const WHOLE_MISSION_FILES: &str = r#"printf '[imu]\nvibration_accel = 0.0\n' > "$DIR/world.toml"
printf '[vehicle]\nactuation_delay_s = 0.02\n' > "$DIR/px4.toml""#;

/// The whole mission through real PX4: stock PX4 v1.17 SITL (airframe 10016, the shipped
/// parameter file) as the autopilot, the real Agent, `aeroscrew vehicle --sitl` as its physics
/// and `aeroscrew px4` with the emulated servo; the pilot arms, takes off and switches to offboard
/// in a hover. The verdict, judged from the simulator's truth, is `success` with the screw in: the
/// approach, the search, the hole test, screwing and detaching all through PX4's DDS client and
/// mixer, every output PX4 sends in offboard one of the runtime's commands.
///
/// Two inputs, both stated: the runtime is told PX4's lag (`[vehicle] actuation_delay_s = 0.02`:
/// through this SITL and Agent PX4 takes a command 4 ms median, 8-28 ms at the 99th percentile
/// after its sample; `sitl.commands.px4_lag_ms`), so that its gains keep their phase margin; and
/// the simulated vehicle has no rotor vibration (`[imu] vibration_accel = 0`): with it, stock
/// PX4's 100 Hz delivery of its 250 Hz `sensor_combined` aliases the vibration into the loops
/// (docs/px4.md). Seed 1 (the first): it succeeds in the simulator at 100 Hz too. Through PX4
/// the timing of each run differs; measured in one run by hand (2026-12-22, load average about
/// 3): success, search 63 s, one hole test, 124 s of mission, 2.5 min of wall time.
#[test]
fn the_whole_mission_through_px4_sitl_screws_the_screw_in() {
    let test = "the_whole_mission_through_px4_sitl_screws_the_screw_in";
    let Some(pkg) = px4_sitl(test) else { return };
    let Some(ns) = NetNs::new(test) else { return };
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let r = sitl_flight(
        &pkg,
        &ns,
        14,
        WHOLE_MISSION_FILES,
        r#"--seed 1 --config "$DIR/world.toml""#,
        r#"--config "$DIR/px4.toml""#,
    );
    let v = json(&r.file("vehicle.out"));
    let s = &v["sitl"];
    assert!(s["offboard_engaged_s"].is_number(), "{}", dump(&r));
    assert_eq!(v["outcome"], "success", "{}", dump(&r));
    assert_eq!(v["screwed_in"], true, "{}", dump(&r));
    assert_eq!(s["servo_turned"], true, "{}", dump(&r));
    assert_eq!(s["servo_torque_on_at_end"], false, "{}", dump(&r));
    assert_eq!(s["offboard_end"], "mission_end", "{}", dump(&r));
    let c = &s["commands"];
    assert!(
        c["hil_controls_offboard"].as_u64().unwrap_or(0) > 3000,
        "{}",
        dump(&r)
    );
    assert_eq!(c["unmatched"], 0, "{}", dump(&r));
    assert_eq!(r.code("px4.rc"), 0, "{}", dump(&r));
}

/// Offboard loss (issue 21): the runtime killed (SIGKILL, a crash rather than an exit) in the
/// hole search of the whole mission's flight (as the test above: stock PX4 v1.17 SITL, the
/// shipped parameter file, `aeroscrew vehicle --sitl` as its physics, `aeroscrew px4` with the
/// emulated servo), the tip on the wall. Nothing of the runtime's acts after the kill: PX4's mixer
/// flies the last `actuator_motors` until `COM_OF_LOSS_T` (the shipped 0.2 s) runs out, then
/// PX4's commander, by its own logic, falls back to the mode `COM_OBL_RC_ACT` gives (the shipped
/// 0: position mode, nav state 2; in PX4's `Failsafe::checkModeFallback` a mode fallback, taken
/// at once, without `COM_FAIL_ACT_T`'s delay in Hold) and PX4's own controller flies the printed
/// `CA_ROTOR*` geometry on the pilot's centred sticks, from the printed `MPC_THR_HOVER`. Judged
/// from the simulator's truth: the vehicle stays within 0.20 m of where it was at the runtime's
/// last command for the 10 s that follow, does not crash, PX4 is in position mode and armed at
/// the end, and the servo's torque is off.
///
/// Position mode needs EKF2's position, and the runtime is the only source of the motion capture
/// that EKF2 fuses unless a bridge apart from it sends the poses too: here the physics engine is
/// that bridge (`--mocap-to-px4`; the runtime on `--px4-odometry off`, so that EKF2 gets each
/// pose once), as a motion-capture node apart from the runtime would be on the real vehicle.
///
/// What PX4 does (measured 2026-12-23, seed 1, killed 1 s of wall time into the search;
/// `sitl.runtime_loss`): it leaves offboard 0.27-0.31 s after the last command; on the frozen
/// command the body moves 6-8 mm; as PX4's controller takes over, the tip comes off the wall
/// (0.3-0.7 s after the kill) and the body drifts at most 4.2-5.5 cm (tilt under 1.2 deg) and
/// ends 2-3 cm from where it was (6 runs). The file's two settings are what make it hold: with
/// PX4's default `COM_OF_LOSS_T 1` the frozen command slid the tip along the wall 9-14 cm; in 7
/// runs the vehicle went 0.29-0.68 m away in 5, stayed within 0.20 m in 1, and once rotor 2
/// struck the wall before PX4 took over. With PX4's default `MPC_THR_HOVER 0.5` (this vehicle
/// hovers at 0.365; PX4 resets its position controller's integrators throughout offboard with
/// direct actuators, and its hover-thrust estimate was never published in this SITL) PX4 climbed
/// 0.2 m within 1 s of taking over, the tip struck the wall again (up to 11 N) and the vehicle
/// went 0.36 and 0.78 m out (2 runs; 0.47 m with PX4's velocity integral gains raised fivefold
/// and twofold instead); killed in free flight (in the approach, `COM_OF_LOSS_T 1`) it climbed
/// 0.38 m.
#[test]
fn the_runtime_killed_in_the_search_leaves_px4_holding_the_vehicle() {
    let test = "the_runtime_killed_in_the_search_leaves_px4_holding_the_vehicle";
    let Some(pkg) = px4_sitl(test) else { return };
    let Some(ns) = NetNs::new(test) else { return };
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // The runtime prints each transition of the mission to stderr: 1 s after it entered the
    // search, it is killed.
    let kill = r#"i=0
while ! grep -q -- '-> search_pattern' "$DIR/px4.err" 2>/dev/null && kill -0 $V 2>/dev/null && [ $i -lt 2400 ]; do sleep 0.05; i=$((i+1)); done
if grep -q -- '-> search_pattern' "$DIR/px4.err"; then sleep 1; kill -KILL $P && echo killed > "$DIR/killed"; fi"#;
    let r = sitl_flight_with(
        &pkg,
        &ns,
        15,
        WHOLE_MISSION_FILES,
        r#"--seed 1 --config "$DIR/world.toml" --mocap-to-px4 --after-offboard 11"#,
        r#"--config "$DIR/px4.toml" --px4-odometry off"#,
        kill,
    );
    let v = json(&r.file("vehicle.out"));
    let s = &v["sitl"];
    assert_eq!(r.file("killed").trim(), "killed", "{}", dump(&r));
    // Killed by SIGKILL (the shell's 128 + 9), in the search: the last transition it printed.
    assert_eq!(r.code("px4.rc"), 137, "{}", dump(&r));
    let err = r.file("px4.err");
    let last = err.lines().rev().find(|l| l.contains(" -> ")).unwrap_or("");
    assert!(last.contains("-> search_pattern"), "{last}\n{}", dump(&r));
    assert!(s["offboard_engaged_s"].is_number(), "{}", dump(&r));
    assert_ne!(v["outcome"], "crashed", "{}", dump(&r));
    // PX4 left offboard by its own logic, not the pilot's switch, at the file's COM_OF_LOSS_T
    // (and the commander's next check).
    assert_eq!(s["offboard_end"], "px4", "{}", dump(&r));
    let l = &s["runtime_loss"];
    // The figures, for the record (`--nocapture` shows them).
    eprintln!("{test}: outcome {}, runtime_loss {l}", v["outcome"]);
    let loss_t: f64 = r
        .file("shipped.txt")
        .lines()
        .find_map(|l| l.strip_prefix("COM_OF_LOSS_T "))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(f64::NAN);
    let after = l["offboard_ended_after_s"].as_f64().unwrap_or(0.0);
    assert!(
        after >= loss_t && after < loss_t + 0.5,
        "{after} s (COM_OF_LOSS_T {loss_t}): {}",
        dump(&r)
    );
    assert_eq!(l["px4_nav_states"][0], 2, "{}", dump(&r));
    // EKF2 kept its position on the bridge's motion capture.
    assert_eq!(s["ekf"]["invalid"], 0, "{}", dump(&r));
    // The hold: within 20 cm of where it was at the last command (the kill, to a control
    // period: the simulator takes each command as it comes), for 10 s.
    let held = l["duration_s"].as_f64().unwrap_or(0.0);
    let dev = l["max_deviation_m"].as_f64().unwrap_or(1.0);
    assert!(held >= 10.0, "held {held} s: {}", dump(&r));
    assert!(dev < 0.20, "{dev} m from the kill's position: {}", dump(&r));
    assert_eq!(s["px4_main_mode_at_end"], 3, "{}", dump(&r));
    assert_eq!(s["px4_armed_at_end"], true, "{}", dump(&r));
    assert_eq!(s["servo_torque_on_at_end"], false, "{}", dump(&r));
}
