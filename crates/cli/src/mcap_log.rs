//! `fly --log FILE.mcap`: every signal of the figures, and the vehicle pose (estimated and true),
//! at the control rate, as an MCAP file that Foxglove and PlotJuggler open.
//!
//! Messages are JSON (message encoding `json`), each channel described by a JSON Schema (schema
//! encoding `jsonschema`). Log and publish times are nanoseconds from the flight start (onboard
//! time 0). Every control-rate topic carries one message per control period from the
//! estimator's first motion-capture fix (one mocap latency, 10 ms by default, after the start: the
//! periods before it have no onboard signals, see [`crate::signals::fresh`]) to the end of the
//! mission; `/transitions` one per state transition; `/pattern` one, at time 0. The poses use
//! Foxglove's `foxglove.PoseInFrame`, so its 3D panel shows them without a converter.
//!
//! Numbers are written as 32-bit floats (about 7 significant digits, far below every signal's
//! noise): with zstd chunks a file takes about 9 MB per simulated minute, and the shortest
//! decimals of 64-bit floats would take half as much again.

use crate::output::temp_path;
use crate::signals::{fresh, state_index};
use aeroscrew_onboard::math::Vec3;
use aeroscrew_sim::flight::{FlightLog, LogSample};
use aeroscrew_sim::{FlightResult, SimConfig};
use mcap::records::MessageHeader;
use serde::Serialize;
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::Path;

/// A 3-vector as `{x, y, z}`.
#[derive(Serialize)]
struct V3 {
    x: f32,
    y: f32,
    z: f32,
}

impl From<&Vec3> for V3 {
    fn from(v: &Vec3) -> Self {
        V3 {
            x: v.x as f32,
            y: v.y as f32,
            z: v.z as f32,
        }
    }
}

/// Foxglove's `{sec, nsec}` time.
#[derive(Serialize)]
struct Time {
    sec: u32,
    nsec: u32,
}

#[derive(Serialize)]
struct Quaternion {
    x: f32,
    y: f32,
    z: f32,
    w: f32,
}

#[derive(Serialize)]
struct Pose {
    position: V3,
    orientation: Quaternion,
}

/// `foxglove.PoseInFrame`.
#[derive(Serialize)]
struct PoseInFrame {
    timestamp: Time,
    frame_id: &'static str,
    pose: Pose,
}

#[derive(Serialize)]
struct StateMsg {
    state: &'static str,
    index: u8,
    search_pass: u32,
    set_down: &'static str,
}

#[derive(Serialize)]
struct TcpMsg {
    p_ht: V3,
    p_ht_des: V3,
    p_ht_ref: V3,
}

#[derive(Serialize)]
struct WrenchMsg {
    f_ext: V3,
    f_des: Option<f32>,
    tau_ext_b: V3,
    tau_cmd_b: V3,
    f_cmd_w: V3,
    f_coup: V3,
}

#[derive(Serialize)]
struct AttitudeMsg {
    error: V3,
    yaw_error_deg: f32,
}

#[derive(Serialize)]
struct ContactMsg {
    dp_perp: f32,
    envelope: f32,
    force: f32,
    confidence: f32,
    threshold: f32,
    in_contact: bool,
    contact_time: f32,
}

#[derive(Serialize)]
struct HoleMsg {
    envelope: f32,
    wall_distance: Option<f32>,
    confidence: f32,
    threshold: f32,
    above_time: f32,
    in_hole: bool,
    wall_x: f32,
}

#[derive(Serialize)]
struct TruthMsg {
    p_tcp_plate: V3,
    contact_force_w: V3,
    normal_force: f32,
    screw_torque: f32,
    servo_angle: f32,
    in_hole: bool,
    yaw_deg: f32,
}

#[derive(Serialize)]
struct RotorsMsg {
    cmd: [f32; 6],
    truth: [f32; 6],
}

#[derive(Serialize)]
struct TransitionMsg {
    from: &'static str,
    to: &'static str,
    reason: &'static str,
}

#[derive(Serialize)]
struct PatternMsg {
    y: Vec<f32>,
    z: Vec<f32>,
    hole_h: [f32; 2],
    stops_h: [f32; 4],
}

fn num(description: &str) -> Value {
    json!({ "type": "number", "description": description })
}

fn nullable_num(description: &str) -> Value {
    json!({ "type": ["number", "null"], "description": description })
}

fn boolean(description: &str) -> Value {
    json!({ "type": "boolean", "description": description })
}

fn string(description: &str) -> Value {
    json!({ "type": "string", "description": description })
}

fn vec3(description: &str) -> Value {
    json!({
        "type": "object",
        "description": description,
        "properties": { "x": num("x"), "y": num("y"), "z": num("z") },
        "required": ["x", "y", "z"],
    })
}

fn numbers(description: &str) -> Value {
    json!({ "type": "array", "items": { "type": "number" }, "description": description })
}

fn object(title: &str, props: &[(&str, Value)]) -> Value {
    let properties: serde_json::Map<String, Value> = props
        .iter()
        .map(|(k, v)| (k.to_string(), v.clone()))
        .collect();
    let required: Vec<&str> = props.iter().map(|(k, _)| *k).collect();
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
        "required": required,
    })
}

fn pose_schema() -> Value {
    object(
        "foxglove.PoseInFrame",
        &[
            (
                "timestamp",
                json!({
                    "type": "object",
                    "properties": {
                        "sec": { "type": "integer", "minimum": 0 },
                        "nsec": { "type": "integer", "minimum": 0 },
                    },
                }),
            ),
            ("frame_id", string("frame of the pose")),
            (
                "pose",
                json!({
                    "type": "object",
                    "properties": {
                        "position": vec3("p_WB, m"),
                        "orientation": {
                            "type": "object",
                            "description": "q_WB",
                            "properties": {
                                "x": { "type": "number" },
                                "y": { "type": "number" },
                                "z": { "type": "number" },
                                "w": { "type": "number" },
                            },
                        },
                    },
                }),
            ),
        ],
    )
}

/// Channels: topic, schema name, schema.
fn channels() -> Vec<(&'static str, &'static str, Value)> {
    vec![
        (
            "/state",
            "aeroscrew.State",
            object(
                "aeroscrew.State",
                &[
                    ("state", string("mission state (Fig. 4)")),
                    (
                        "index",
                        json!({ "type": "integer", "description": "0 trajectory tracking, 1 contact, 2 search pattern, 3 hole test, 4 screwing, 5 detaching" }),
                    ),
                    (
                        "search_pass",
                        json!({ "type": "integer", "description": "search pattern pass" }),
                    ),
                    (
                        "set_down",
                        string(
                            "phase of the set-downs after a near miss: idle, check, lift, move, lower, dwell",
                        ),
                    ),
                ],
            ),
        ),
        (
            "/tcp",
            "aeroscrew.Tcp",
            object(
                "aeroscrew.Tcp",
                &[
                    ("p_ht", vec3("estimated TCP in H, m")),
                    (
                        "p_ht_des",
                        vec3("desired TCP in H (after the admittance filter), m"),
                    ),
                    (
                        "p_ht_ref",
                        vec3("reference TCP in H (before the admittance filter), m"),
                    ),
                ],
            ),
        ),
        (
            "/wrench",
            "aeroscrew.Wrench",
            object(
                "aeroscrew.Wrench",
                &[
                    (
                        "f_ext",
                        vec3("estimated external force in H (axes of W), N"),
                    ),
                    (
                        "f_des",
                        nullable_num(
                            "desired contact force H f_x, N; null in free flight (force control off)",
                        ),
                    ),
                    ("tau_ext_b", vec3("estimated external torque in B, N m")),
                    ("tau_cmd_b", vec3("commanded torque in B, N m")),
                    ("f_cmd_w", vec3("commanded force in W, N")),
                    ("f_coup", vec3("wrench coupling force (13), N")),
                ],
            ),
        ),
        (
            "/attitude",
            "aeroscrew.Attitude",
            object(
                "aeroscrew.Attitude",
                &[
                    (
                        "error",
                        vec3("attitude error (5) in B, rad; z is the yaw error"),
                    ),
                    ("yaw_error_deg", num("yaw error, deg")),
                ],
            ),
        ),
        (
            "/contact",
            "aeroscrew.Contact",
            object(
                "aeroscrew.Contact",
                &[
                    ("dp_perp", num("normal position error indicator (14)")),
                    ("envelope", num("normal envelope indicator (15)")),
                    ("force", num("force indicator (16)")),
                    ("confidence", num("contact confidence alpha_c (17)")),
                    ("threshold", num("alpha_c threshold (18)")),
                    ("in_contact", boolean("debounced contact decision")),
                    ("contact_time", num("time in contact, s")),
                ],
            ),
        ),
        (
            "/hole",
            "aeroscrew.Hole",
            object(
                "aeroscrew.Hole",
                &[
                    ("envelope", num("lateral envelope indicator (19)")),
                    (
                        "wall_distance",
                        nullable_num("wall distance indicator (20); null while invalid"),
                    ),
                    ("confidence", num("in-hole confidence alpha_h (21)")),
                    ("threshold", num("alpha_h threshold")),
                    (
                        "above_time",
                        num("time alpha_h has been above the threshold, s"),
                    ),
                    ("in_hole", boolean("in-hole decision")),
                    ("wall_x", num("estimated wall position H p_wall,x, m")),
                ],
            ),
        ),
        ("/pose", "foxglove.PoseInFrame", pose_schema()),
        ("/truth/pose", "foxglove.PoseInFrame", pose_schema()),
        (
            "/truth",
            "aeroscrew.Truth",
            object(
                "aeroscrew.Truth",
                &[
                    (
                        "p_tcp_plate",
                        vec3("true TCP in plate coordinates (x out of the wall), m"),
                    ),
                    (
                        "contact_force_w",
                        vec3("true contact force on the vehicle at the TCP, W, N"),
                    ),
                    (
                        "normal_force",
                        num("true normal contact force (the paper's force sensor), N"),
                    ),
                    ("screw_torque", num("screw load torque, N m")),
                    ("servo_angle", num("servo angle, rad")),
                    ("in_hole", boolean("tip in the hole")),
                    ("yaw_deg", num("true yaw of the body, deg")),
                ],
            ),
        ),
        (
            "/rotors",
            "aeroscrew.Rotors",
            object(
                "aeroscrew.Rotors",
                &[
                    ("cmd", numbers("commanded rotor speeds, rad/s")),
                    ("truth", numbers("true rotor speeds, rad/s")),
                ],
            ),
        ),
        (
            "/calibration",
            "aeroscrew.Calibration",
            calibration_schema(),
        ),
        (
            "/transitions",
            "aeroscrew.Transition",
            object(
                "aeroscrew.Transition",
                &[
                    ("from", string("state left")),
                    ("to", string("state entered")),
                    ("reason", string("why")),
                ],
            ),
        ),
        (
            "/pattern",
            "aeroscrew.Pattern",
            object(
                "aeroscrew.Pattern",
                &[
                    ("y", numbers("desired search pattern y in H, m")),
                    ("z", numbers("desired search pattern z in H, m")),
                    ("hole_h", numbers("true hole (y, z) in H, m")),
                    (
                        "stops_h",
                        numbers(
                            "hard stops (y_min, y_max, z_min, z_max) of the tip centre in H, m",
                        ),
                    ),
                ],
            ),
        ),
    ]
}

/// `/calibration`: what the onboard calibration stage has measured and chose
/// (`aeroscrew_onboard::calibration::Calibration`), one message per control period.
fn calibration_schema() -> Value {
    let n = |d: &str| nullable_num(d);
    object(
        "aeroscrew.Calibration",
        &[
            (
                "enabled",
                boolean("thresholds set from the measurements (else the configured ones)"),
            ),
            ("hover_s", num("hover measured, s")),
            (
                "accel_noise",
                n(
                    "accelerometer noise per sample and axis measured in hover (20 ms clusters), m/s^2",
                ),
            ),
            (
                "gyro_noise",
                n("gyroscope noise per sample and axis measured in hover (20 ms clusters), rad/s"),
            ),
            (
                "mocap_position_noise",
                n("motion-capture position noise per pose and axis measured in hover, m"),
            ),
            (
                "mocap_attitude_noise",
                n("motion-capture attitude noise per pose and axis measured in hover, rad"),
            ),
            (
                "estimator_noise_set",
                boolean("the estimator runs on the measured sensor noise (else the configured)"),
            ),
            (
                "hover_force_sigma_n",
                json!({ "type": ["array", "null"], "items": { "type": "number" }, "description": "spread of the estimated external force in hover about its free-flight part, W x y z, N" }),
            ),
            ("hover_alpha_c_mean", n("mean contact confidence in hover")),
            (
                "hover_alpha_c_sigma",
                n("spread of the contact confidence in hover"),
            ),
            ("plate_s", num("settled Contact measured, s")),
            (
                "plate_force_sigma_n",
                n("spread of the normal contact force, tip still, N"),
            ),
            (
                "plate_lateral_spread_m",
                n("extent of the still tip's estimated lateral position, m"),
            ),
            ("sliding_s", num("sliding measured, s")),
            (
                "sliding_force_sigma_n",
                n("spread of the sliding normal force about its 0.2 s level, N"),
            ),
            ("mu_kinetic", n("kinetic friction measured while sliding")),
            (
                "plate_tilt_deg",
                json!({ "type": ["array", "null"], "items": { "type": "number" }, "description": "the plate's tilt fitted through the sliding tip's depth, (atan b, atan c) of x = a + b y + c z in H, degrees; null until the samples spread enough" }),
            ),
            (
                "fling_m",
                n("the fling across the bore this plate gives, mu_k h m / m_eff, m"),
            ),
            (
                "fling_to_play",
                n(
                    "the fling over the bore's play (twice the clearance); at 1 or more no sliding pass is caught",
                ),
            ),
            (
                "mu_static",
                n("static friction: median of the recent break-away peaks"),
            ),
            (
                "breakaways",
                json!({ "type": "integer", "description": "break-away peaks measured" }),
            ),
            ("contact_threshold", num("contact threshold in use")),
            (
                "hole_envelope_m",
                num("hole detector's envelope eps_par,0 in use, m"),
            ),
            ("hole_window_s", num("hole detector's window in use, s")),
            ("near_miss_drop_n", num("near-miss drop in use, N")),
            (
                "mu_static_used",
                num("static friction the hole test and the leash are sized for"),
            ),
            (
                "hole_test_push_n",
                num("lateral push the hole test must reach in every direction, N"),
            ),
            ("leash_m", num("leash in use, m")),
            (
                "search_lead_m",
                num("largest lead of the coverage search's reference over the tip, m"),
            ),
        ],
    )
}

/// Topics written per control period, in the order of [`channels`].
pub const SAMPLE_TOPICS: [&str; 11] = [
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

fn nanos(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

fn stamp(t: f64) -> Time {
    let ns = nanos(t);
    Time {
        sec: (ns / 1_000_000_000) as u32,
        nsec: (ns % 1_000_000_000) as u32,
    }
}

fn pose(t: f64, p: &Vec3, q_wxyz: &[f64; 4]) -> PoseInFrame {
    PoseInFrame {
        timestamp: stamp(t),
        frame_id: "world",
        pose: Pose {
            position: p.into(),
            orientation: Quaternion {
                x: q_wxyz[1] as f32,
                y: q_wxyz[2] as f32,
                z: q_wxyz[3] as f32,
                w: q_wxyz[0] as f32,
            },
        },
    }
}

/// The messages of one sample, in the order of [`SAMPLE_TOPICS`].
fn sample_messages(s: &LogSample, cfg: &SimConfig) -> serde_json::Result<[Vec<u8>; 11]> {
    let o = &s.onboard;
    let tr = &s.truth;
    let t = o.t;
    Ok([
        serde_json::to_vec(&StateMsg {
            state: s.state.as_str(),
            index: state_index(s.state),
            search_pass: o.search_pass,
            set_down: o.set_down.as_str(),
        })?,
        serde_json::to_vec(&TcpMsg {
            p_ht: (&o.p_ht).into(),
            p_ht_des: (&o.p_ht_des).into(),
            p_ht_ref: (&o.p_ht_ref).into(),
        })?,
        serde_json::to_vec(&WrenchMsg {
            f_ext: (&o.f_ext_w).into(),
            f_des: o.f_des.map(|f| f as f32),
            tau_ext_b: (&o.tau_ext_b).into(),
            tau_cmd_b: (&o.tau_cmd_b).into(),
            f_cmd_w: (&o.f_cmd_w).into(),
            f_coup: (&o.f_coup).into(),
        })?,
        serde_json::to_vec(&AttitudeMsg {
            error: (&o.attitude_error).into(),
            yaw_error_deg: o.attitude_error.z.to_degrees() as f32,
        })?,
        serde_json::to_vec(&ContactMsg {
            dp_perp: o.contact.dp_perp as f32,
            envelope: o.contact.envelope as f32,
            force: o.contact.force as f32,
            confidence: o.contact.confidence as f32,
            threshold: o.calibration.contact_threshold as f32,
            in_contact: o.contact.in_contact,
            contact_time: o.contact.contact_time as f32,
        })?,
        serde_json::to_vec(&HoleMsg {
            envelope: o.hole.envelope as f32,
            wall_distance: o.hole.wall_distance.map(|d| d as f32),
            confidence: o.hole.confidence as f32,
            threshold: cfg.hole.threshold as f32,
            above_time: o.hole.above_time as f32,
            in_hole: o.hole.in_hole,
            wall_x: o.hole.wall_x as f32,
        })?,
        serde_json::to_vec(&pose(t, &o.p_wb, &o.q_wb))?,
        serde_json::to_vec(&pose(t, &tr.p_wb, &tr.q_wb))?,
        serde_json::to_vec(&TruthMsg {
            p_tcp_plate: (&tr.p_tcp_plate).into(),
            contact_force_w: (&tr.contact_force_w).into(),
            normal_force: tr.normal_force as f32,
            screw_torque: tr.screw_torque as f32,
            servo_angle: tr.servo_angle as f32,
            in_hole: tr.in_hole,
            yaw_deg: tr.yaw.to_degrees() as f32,
        })?,
        serde_json::to_vec(&RotorsMsg {
            cmd: o.rotor_speeds.map(|w| w as f32),
            truth: tr.rotor_speeds.map(|w| w as f32),
        })?,
        serde_json::to_vec(&o.calibration)?,
    ])
}

/// Compact JSON of a metadata value.
fn j<T: Serialize>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_default()
}

fn flight_metadata(r: &FlightResult, log: &FlightLog, cfg: &SimConfig) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert("seed".into(), r.seed.to_string());
    m.insert("outcome".into(), r.outcome.as_str().into());
    m.insert("reason".into(), r.reason.clone().unwrap_or_default());
    m.insert("hole_m".into(), j(&r.hole_m));
    m.insert("expected_m".into(), j(&r.expected_m));
    m.insert("hole_h".into(), j(&log.hole_h));
    m.insert("stops_h".into(), j(&log.stops_h));
    m.insert("p_wh".into(), j(&log.p_wh));
    m.insert("rate_hz".into(), cfg.onboard.rate_hz.0.to_string());
    m.insert("coupling".into(), cfg.onboard.coupling.0.to_string());
    m.insert("config".into(), j(cfg));
    m
}

fn to_io(e: mcap::McapError) -> std::io::Error {
    std::io::Error::other(e)
}

/// Write the recorded flight `r` (flown with `cfg`) to `path` atomically.
///
/// Fails with `InvalidInput` if the flight was flown without recording.
pub fn write(path: &Path, r: &FlightResult, cfg: &SimConfig) -> std::io::Result<()> {
    let Some(log) = r.log.as_ref() else {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "the flight was not recorded",
        ));
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = temp_path(path);
    let result = write_to(&tmp, r, log, cfg).and_then(|()| std::fs::rename(&tmp, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn write_to(tmp: &Path, r: &FlightResult, log: &FlightLog, cfg: &SimConfig) -> std::io::Result<()> {
    let file = std::fs::File::create(tmp)?;
    // zstd at its default level: higher levels save a tenth of the size at five times the time.
    let mut w = mcap::WriteOptions::new()
        .create(BufWriter::new(file))
        .map_err(to_io)?;
    let mut ids = BTreeMap::new();
    for (topic, schema_name, schema) in channels() {
        let schema_id = w
            .add_schema(schema_name, "jsonschema", schema.to_string().as_bytes())
            .map_err(to_io)?;
        let id = w
            .add_channel(schema_id, topic, "json", &BTreeMap::new())
            .map_err(to_io)?;
        ids.insert(topic, id);
    }
    w.write_metadata(&mcap::records::Metadata {
        name: "flight".into(),
        metadata: flight_metadata(r, log, cfg),
    })
    .map_err(to_io)?;

    let mut seq: BTreeMap<u16, u32> = BTreeMap::new();
    let mut put = |w: &mut mcap::Writer<_>, topic: &str, t: f64, data: &[u8]| {
        let channel_id = ids[topic];
        let s = seq.entry(channel_id).or_insert(0);
        *s += 1;
        let header = MessageHeader {
            channel_id,
            sequence: *s,
            log_time: nanos(t),
            publish_time: nanos(t),
        };
        w.write_to_known_channel(&header, data).map_err(to_io)
    };

    let pattern = PatternMsg {
        y: log.pattern.iter().map(|p| p[0] as f32).collect(),
        z: log.pattern.iter().map(|p| p[1] as f32).collect(),
        hole_h: log.hole_h.map(|v| v as f32),
        stops_h: log.stops_h.map(|v| v as f32),
    };
    put(&mut w, "/pattern", 0.0, &serde_json::to_vec(&pattern)?)?;
    let mut transitions = r.transitions.iter().peekable();
    for s in fresh(&log.samples) {
        // Transitions are stamped with the control period that took them, which is logged too.
        while let Some(tr) = transitions.next_if(|tr| tr.t <= s.onboard.t) {
            let msg = TransitionMsg {
                from: tr.from,
                to: tr.to,
                reason: tr.reason,
            };
            put(&mut w, "/transitions", tr.t, &serde_json::to_vec(&msg)?)?;
        }
        for (topic, data) in SAMPLE_TOPICS.iter().zip(sample_messages(s, cfg)?) {
            put(&mut w, topic, s.onboard.t, &data)?;
        }
    }
    for tr in transitions {
        let msg = TransitionMsg {
            from: tr.from,
            to: tr.to,
            reason: tr.reason,
        };
        put(&mut w, "/transitions", tr.t, &serde_json::to_vec(&msg)?)?;
    }
    w.finish().map_err(to_io)?;
    let mut buf = w.into_inner();
    buf.flush()?;
    buf.get_ref().sync_all()
}
