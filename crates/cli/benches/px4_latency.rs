//! Sensor-in to actuator-out latency of `aeroscrew px4` on loopback, its control-period jitter at
//! 250 Hz and its CPU use (a benchmark, not a test):
//!
//! ```sh
//! cargo bench -p aeroscrew --bench px4_latency                       # 60 s, idle machine
//! AEROSCREW_BENCH_LOAD=campaign cargo bench -p aeroscrew --bench px4_latency   # a campaign beside it
//! AEROSCREW_BENCH_LOAD=campaign AEROSCREW_BENCH_RT=80 cargo bench -p aeroscrew --bench px4_latency
//! ```
//!
//! A peer in this process (ros2-client) plays PX4 and the motion capture: `sensor_combined` at
//! 250 Hz, poses at 100 Hz, `vehicle_status_v1` armed in offboard. The runtime runs as its own
//! process (`aeroscrew px4 --no-servo`). Latency: from publishing an IMU sample to receiving the
//! `actuator_motors` whose `timestamp_sample` names it. Jitter: how much the interval between
//! two commands differs from the interval between the two samples they answer. CPU: the
//! runtime's user + system time over the measurement, from /proc. The runtime's own share
//! (arrival of the sample in its process to the command handed to DDS) is the `latency_*_us` it
//! reports when it stops.
//!
//! The same run then measures the floor of the wire: an echo process on the same DDS stack
//! (this bench, re-executed) that answers every `sensor_combined` at once with an
//! `actuator_motors`, with no control at all.
//!
//! `AEROSCREW_BENCH_CPU=K` keeps the peer, the runtime (`--cpu K`) and the echo on CPU K and the
//! campaign off it (`taskset`), as a ground computer keeps a core for its control.
//!
//! `AEROSCREW_BENCH_RT=PRIO` runs the peer (standing in for PX4, which has a computer of its
//! own) and the echo under `SCHED_FIFO` PRIO and the runtime with `--realtime PRIO`; the
//! campaign keeps the default policy. All processes run in a network namespace of their own
//! (`unshare -n`, root), the bench re-executing itself there.

use aeroscrew_px4::dds::{Dds, qos_best_effort, qos_reliable};
use aeroscrew_px4::msgs::{
    ActuatorMotors, Header, Point, Pose, PoseStamped, Quaternion, SensorCombined, Time,
    VehicleStatus, topics,
};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const N: usize = 1 << 16;

fn cpu_ticks(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// What answers the peer's samples.
#[derive(Clone, Copy, PartialEq)]
enum Target {
    Runtime,
    Echo,
}

/// The echo: every `sensor_combined` answered at once by an `actuator_motors` naming it.
fn echo() {
    let mut dds = Dds::new(0, "latency_echo").expect("dds");
    let imu = dds
        .subscription::<SensorCombined>(
            topics::SENSOR_COMBINED,
            "px4_msgs/msg/SensorCombined",
            qos_best_effort(),
        )
        .expect("subscription");
    let motors = dds
        .publisher::<ActuatorMotors>(
            topics::ACTUATOR_MOTORS,
            "px4_msgs/msg/ActuatorMotors",
            qos_reliable(1),
        )
        .expect("publisher");
    use futures::StreamExt;
    futures::executor::block_on(async {
        let s = imu.async_stream();
        futures::pin_mut!(s);
        while let Some(r) = s.next().await {
            if let Ok((m, _)) = r {
                let _ = motors.publish(ActuatorMotors {
                    timestamp: m.timestamp,
                    timestamp_sample: m.timestamp,
                    reversible_flags: 0,
                    control: [0.5; 12],
                });
            }
        }
    });
}

struct Peer {
    imu: aeroscrew_px4::dds::Publisher<SensorCombined>,
    status: aeroscrew_px4::dds::Publisher<VehicleStatus>,
    pose: aeroscrew_px4::dds::Publisher<PoseStamped>,
    got: Arc<Mutex<Vec<(u64, Instant)>>>,
    /// Samples published so far, over all targets (time stamps never repeat).
    k: u64,
    _dds: Dds,
}

const BOOT_US: u64 = 10_000_000;

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    if std::env::var_os("AEROSCREW_BENCH_ECHO").is_some() {
        echo();
        return;
    }
    if std::env::var_os("AEROSCREW_BENCH_IN_NETNS").is_none() {
        let me = std::env::current_exe().expect("own path");
        let st = Command::new("unshare")
            .args([
                "-n",
                "sh",
                "-c",
                "ip link set lo up && ip link set lo multicast on && exec \"$0\"",
            ])
            .arg(&me)
            .env("AEROSCREW_BENCH_IN_NETNS", "1")
            .env("ROS_DISTRO", "jazzy")
            .status();
        match st {
            Ok(s) if s.success() => return,
            Ok(s) => {
                eprintln!("px4_latency: failed ({s})");
                std::process::exit(1)
            }
            Err(e) => {
                eprintln!("px4_latency: NOT RUN: needs `unshare -n` (root): {e}");
                std::process::exit(1)
            }
        }
    }
    let seconds: f64 = std::env::var("AEROSCREW_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60.0);
    let rt: Option<i32> = std::env::var("AEROSCREW_BENCH_RT")
        .ok()
        .map(|s| s.parse().expect("AEROSCREW_BENCH_RT=PRIO (1-99)"));
    let bin = env!("CARGO_BIN_EXE_aeroscrew");
    let tmp = std::env::temp_dir().join(format!("px4-latency-{}", std::process::id()));
    let campaign = std::env::var("AEROSCREW_BENCH_LOAD").as_deref() == Ok("campaign");
    let cpu: Option<usize> = std::env::var("AEROSCREW_BENCH_CPU")
        .ok()
        .map(|s| s.parse().expect("AEROSCREW_BENCH_CPU=K"));
    let others = cpu.map(|k| {
        let n = std::thread::available_parallelism().map_or(2, |n| n.get());
        let list: Vec<String> = (0..n.max(2))
            .filter(|&c| c != k)
            .map(|c| c.to_string())
            .collect();
        list.join(",")
    });
    // The campaign first, so that it keeps the default policy when the peer turns real-time.
    let load = campaign.then(|| {
        let mut c = match &others {
            Some(list) => {
                let mut c = Command::new("taskset");
                c.args(["-c", list]).arg(bin);
                c
            }
            None => Command::new(bin),
        };
        c.args([
            "campaign",
            "--flights",
            "1000000",
            "--threads",
            "2",
            "--out",
        ])
        .arg(&tmp)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("campaign")
    });
    if let Some(k) = cpu {
        aeroscrew_px4::realtime::pin_to_cpu(k).expect("peer on its CPU");
    }
    if let Some(p) = rt {
        aeroscrew_px4::realtime::make_realtime(p).expect("real-time peer");
    }
    let mut what = String::new();
    if campaign {
        what += ", campaign beside it";
    }
    if let Some(p) = rt {
        what += &format!(", SCHED_FIFO {p}");
    }
    if let (Some(k), Some(list)) = (cpu, &others) {
        what += &format!(", on CPU {k} (campaign on {list})");
    }
    let mut k = 0;
    for target in [Target::Runtime, Target::Echo] {
        let mut peer = new_peer(k);
        let mut child = match target {
            Target::Runtime => {
                let mut c = Command::new(bin);
                // The watchdog at 0.5 s: this measures latency, and on a shared machine a stall
                // of the peer past the default 20 ms would end the run (the watchdog is tested
                // in tests/px4.rs).
                c.args(["px4", "--no-servo", "--imu-timeout", "0.5"]);
                if let Some(p) = rt {
                    c.args(["--realtime", &p.to_string()]);
                }
                if let Some(k) = cpu {
                    c.args(["--cpu", &k.to_string()]);
                }
                c
            }
            Target::Echo => {
                let mut c = Command::new(std::env::current_exe().expect("own path"));
                c.env("AEROSCREW_BENCH_ECHO", "1");
                c
            }
        }
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("target");
        let (lat, jit, received, expected, cpu) = measure(&mut peer, seconds, child.id());
        k = peer.k;
        // SIGINT, as a pilot's Ctrl-C: the runtime reports its figures as it stops.
        let _ = Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status();
        let t0 = Instant::now();
        while matches!(child.try_wait(), Ok(None)) && t0.elapsed() < Duration::from_secs(3) {
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = child.kill();
        let mut err = String::new();
        if let Some(mut e) = child.stderr.take() {
            use std::io::Read;
            let _ = e.read_to_string(&mut err);
        }
        let _ = child.wait();
        let own = match target {
            Target::Runtime => err
                .lines()
                .rev()
                .filter_map(|l| l.strip_prefix("aeroscrew px4: {"))
                .filter_map(|j| serde_json::from_str::<serde_json::Value>(&format!("{{{j}")).ok())
                .next()
                .map(|v| {
                    format!(
                        "; in the runtime p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
                        v["latency_p50_us"].as_f64().unwrap_or(f64::NAN) / 1e3,
                        v["latency_p99_us"].as_f64().unwrap_or(f64::NAN) / 1e3,
                        v["latency_max_us"].as_f64().unwrap_or(f64::NAN) / 1e3
                    )
                })
                .unwrap_or_else(|| "; the runtime reported no latency".into()),
            Target::Echo if received == 0 => format!("; the echo said: {}", err.trim()),
            Target::Echo => String::new(),
        };
        let (mut lat, mut jit) = (lat, jit);
        let max = lat.iter().cloned().fold(f64::NAN, f64::max);
        println!(
            "px4_latency: {} {seconds:.0} s at 250 Hz{what}: {received} of {expected} commands; latency p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms; jitter p99 {:.3} ms; CPU {:.1} % of one core{own}",
            match target {
                Target::Runtime => "runtime",
                Target::Echo => "echo (wire floor)",
            },
            pct(&mut lat.clone(), 0.5),
            pct(&mut lat, 0.99),
            max,
            pct(&mut jit, 0.99),
            cpu
        );
    }
    if let Some(mut l) = load {
        let _ = l.kill();
        let _ = l.wait();
        let _ = std::fs::remove_dir_all(&tmp);
    }
}

/// A peer of its own for each target. With one peer for both, the echo started after the runtime
/// had left received nothing at all in two of six runs here; a new participant on both sides
/// is also what a first contact with a vehicle is.
fn new_peer(k: u64) -> Peer {
    let mut dds = Dds::new(0, "latency_peer").expect("dds");
    let be = qos_best_effort();
    let motors = dds
        .subscription::<ActuatorMotors>(
            topics::ACTUATOR_MOTORS,
            "px4_msgs/msg/ActuatorMotors",
            be.clone(),
        )
        .unwrap();
    let got: Arc<Mutex<Vec<(u64, Instant)>>> = Arc::new(Mutex::new(Vec::with_capacity(N)));
    {
        let got = got.clone();
        std::thread::spawn(move || {
            use futures::StreamExt;
            futures::executor::block_on(async {
                let s = motors.async_stream();
                futures::pin_mut!(s);
                while let Some(r) = s.next().await {
                    let at = Instant::now();
                    if let Ok((m, _)) = r {
                        got.lock().unwrap().push((m.timestamp_sample, at));
                    }
                }
            })
        });
    }
    Peer {
        imu: dds
            .publisher(
                topics::SENSOR_COMBINED,
                "px4_msgs/msg/SensorCombined",
                be.clone(),
            )
            .unwrap(),
        status: dds
            .publisher(
                "/fmu/out/vehicle_status_v1",
                "px4_msgs/msg/VehicleStatus",
                be,
            )
            .unwrap(),
        pose: dds
            .publisher(
                topics::DEFAULT_MOCAP,
                "geometry_msgs/msg/PoseStamped",
                qos_reliable(1),
            )
            .unwrap(),
        got,
        k,
        _dds: dds,
    }
}

/// Stream for `seconds` after a 3 s warm-up; latencies (ms), jitters (ms), commands received,
/// commands expected and the target's CPU use (% of one core).
fn measure(peer: &mut Peer, seconds: f64, pid: u32) -> (Vec<f64>, Vec<f64>, usize, usize, f64) {
    peer.got.lock().unwrap().clear();
    let mut sent: Vec<Option<Instant>> = vec![None; N];
    let k0 = peer.k;
    let start = Instant::now();
    let warmup = 3.0;
    let total = warmup + seconds;
    let mut cpu0 = None;
    loop {
        let i = peer.k - k0;
        let t = i as f64 * 0.004;
        if t > total {
            break;
        }
        let due = start + Duration::from_secs_f64(t);
        // Sleep to within 0.3 ms, then spin: the peer's own jitter stays out of the figures.
        loop {
            let now = Instant::now();
            if now >= due {
                break;
            }
            let left = due - now;
            if left > Duration::from_micros(300) {
                std::thread::sleep(left - Duration::from_micros(300));
            } else {
                std::hint::spin_loop();
            }
        }
        if cpu0.is_none() && t >= warmup {
            cpu0 = cpu_ticks(pid).map(|c| (c, Instant::now()));
        }
        let ts = BOOT_US + peer.k * 4000;
        if i.is_multiple_of(25) {
            let _ = peer.status.publish(VehicleStatus {
                timestamp: ts,
                arming_state: VehicleStatus::ARMING_STATE_ARMED,
                nav_state: VehicleStatus::NAVIGATION_STATE_OFFBOARD,
                vehicle_type: VehicleStatus::VEHICLE_TYPE_ROTARY_WING,
                ..VehicleStatus::default()
            });
        }
        if i.is_multiple_of(4) {
            let _ = peer.pose.publish(PoseStamped {
                header: Header {
                    stamp: Time::from_secs((ts - BOOT_US) as f64 * 1e-6),
                    frame_id: "world".into(),
                },
                pose: Pose {
                    position: Point {
                        x: 1.15,
                        y: 0.0,
                        z: 1.5,
                    },
                    orientation: Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 1.0,
                        w: 0.0,
                    },
                },
            });
        }
        sent[(i as usize) % N] = Some(Instant::now());
        let _ = peer.imu.publish(SensorCombined {
            timestamp: ts,
            accelerometer_m_s2: [0.0, 0.0, -9.81],
            gyro_integral_dt: 4000,
            accelerometer_integral_dt: 4000,
            ..SensorCombined::default()
        });
        peer.k += 1;
    }
    let cpu1 = cpu_ticks(pid).map(|c| (c, Instant::now()));
    // The last answers still on the wire.
    std::thread::sleep(Duration::from_millis(50));
    let got = peer.got.lock().unwrap();
    let first = BOOT_US + (k0 + (warmup / 0.004) as u64) * 4000;
    let mut lat = Vec::new();
    let mut pairs = Vec::new();
    for &(ts, at) in got.iter() {
        if ts < first {
            continue;
        }
        let i = ((ts - BOOT_US) / 4000 - k0) as usize;
        if let Some(s) = sent[i % N] {
            lat.push(at.duration_since(s).as_secs_f64() * 1e3);
            pairs.push((s, at));
        }
    }
    let jit: Vec<f64> = pairs
        .windows(2)
        .map(|w| {
            let din = w[1].0.duration_since(w[0].0).as_secs_f64();
            let dout = w[1].1.duration_since(w[0].1).as_secs_f64();
            (dout - din).abs() * 1e3
        })
        .collect();
    let cpu = match (cpu0, cpu1) {
        (Some((c0, t0)), Some((c1, t1))) => {
            let hz = 100.0; // USER_HZ on Linux
            100.0 * (c1 - c0) as f64 / hz / t1.duration_since(t0).as_secs_f64()
        }
        _ => f64::NAN,
    };
    let received = lat.len();
    (lat, jit, received, (seconds / 0.004) as usize, cpu)
}
