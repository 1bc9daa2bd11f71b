//! Sensor-in to actuator-out latency of `aeroscrew px4` on loopback, its control-period jitter at
//! 250 Hz and its CPU use (a benchmark, not a test):
//!
//! ```sh
//! cargo bench -p aeroscrew --bench px4_latency                       # 60 s, idle machine
//! AEROSCREW_BENCH_LOAD=campaign cargo bench -p aeroscrew --bench px4_latency   # a campaign beside it
//! ```
//!
//! A peer in this process (ros2-client) plays PX4 and the motion capture: `sensor_combined` at
//! 250 Hz, poses at 100 Hz, `vehicle_status_v1` armed in offboard. The runtime runs as its own
//! process (`aeroscrew px4 --no-servo`). Latency: from publishing an IMU sample to receiving the
//! `actuator_motors` whose `timestamp_sample` names it. Jitter: how much the interval between
//! two commands differs from the interval between the two samples they answer. CPU: the
//! runtime's user + system time over the measurement, from /proc. Both processes run in a
//! network namespace of their own (`unshare -n`, root), the bench re-executing itself there.

use aeroscrew_px4::dds::{Dds, qos_best_effort, qos_reliable};
use aeroscrew_px4::msgs::{
    ActuatorMotors, Header, Point, Pose, PoseStamped, Quaternion, SensorCombined, Time,
    VehicleStatus, topics,
};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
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

fn main() {
    if std::env::args().any(|a| a == "--list") {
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
    let bin = env!("CARGO_BIN_EXE_aeroscrew");
    let tmp = std::env::temp_dir().join(format!("px4-latency-{}", std::process::id()));
    let load = (std::env::var("AEROSCREW_BENCH_LOAD").as_deref() == Ok("campaign")).then(|| {
        Command::new(bin)
            .args([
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
    let mut rt = Command::new(bin)
        // The watchdog at 0.5 s: this measures latency, and on a shared machine a stall of the
        // peer past the default 20 ms would end the run (the watchdog is tested in tests/px4.rs).
        .args(["px4", "--no-servo", "--imu-timeout", "0.5"])
        .stderr(Stdio::null())
        .spawn()
        .expect("runtime");

    let mut dds = Dds::new(0, "latency_peer").expect("dds");
    let be = qos_best_effort();
    let imu = dds
        .publisher::<SensorCombined>(
            topics::SENSOR_COMBINED,
            "px4_msgs/msg/SensorCombined",
            be.clone(),
        )
        .unwrap();
    let status = dds
        .publisher::<VehicleStatus>(
            "/fmu/out/vehicle_status_v1",
            "px4_msgs/msg/VehicleStatus",
            be.clone(),
        )
        .unwrap();
    let pose = dds
        .publisher::<PoseStamped>(
            topics::DEFAULT_MOCAP,
            "geometry_msgs/msg/PoseStamped",
            qos_reliable(1),
        )
        .unwrap();
    let motors = dds
        .subscription::<ActuatorMotors>(topics::ACTUATOR_MOTORS, "px4_msgs/msg/ActuatorMotors", be)
        .unwrap();
    let sent: Arc<Mutex<Vec<Option<Instant>>>> = Arc::new(Mutex::new(vec![None; N]));
    let got: Arc<Mutex<Vec<(u64, Instant)>>> = Arc::new(Mutex::new(Vec::with_capacity(N)));
    let done = Arc::new(AtomicBool::new(false));
    {
        let got = got.clone();
        let done = done.clone();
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
                    if done.load(Ordering::Relaxed) {
                        return;
                    }
                }
            })
        });
    }
    let boot = 10_000_000u64;
    let start = Instant::now();
    let warmup = 3.0;
    let total = warmup + seconds;
    let mut cpu0 = None;
    let mut k: u64 = 0;
    loop {
        let t = k as f64 * 0.004;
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
            cpu0 = cpu_ticks(rt.id()).map(|c| (c, Instant::now()));
        }
        let ts = boot + k * 4000;
        if k.is_multiple_of(25) {
            let _ = status.publish(VehicleStatus {
                timestamp: ts,
                arming_state: VehicleStatus::ARMING_STATE_ARMED,
                nav_state: VehicleStatus::NAVIGATION_STATE_OFFBOARD,
                vehicle_type: VehicleStatus::VEHICLE_TYPE_ROTARY_WING,
                ..VehicleStatus::default()
            });
        }
        if k.is_multiple_of(4) {
            let _ = pose.publish(PoseStamped {
                header: Header {
                    stamp: Time::from_secs(t),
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
        let now = Instant::now();
        sent.lock().unwrap()[(k as usize) % N] = Some(now);
        let _ = imu.publish(SensorCombined {
            timestamp: ts,
            accelerometer_m_s2: [0.0, 0.0, -9.81],
            gyro_integral_dt: 4000,
            accelerometer_integral_dt: 4000,
            ..SensorCombined::default()
        });
        k += 1;
    }
    let cpu1 = cpu_ticks(rt.id()).map(|c| (c, Instant::now()));
    done.store(true, Ordering::Relaxed);
    let _ = Command::new("kill")
        .args(["-INT", &rt.id().to_string()])
        .status();
    let _ = rt.wait();
    if let Some(mut l) = load {
        let _ = l.kill();
        let _ = l.wait();
        let _ = std::fs::remove_dir_all(&tmp);
    }
    let sent = sent.lock().unwrap();
    let got = got.lock().unwrap();
    let first = boot + (warmup / 0.004) as u64 * 4000;
    let mut lat = Vec::new();
    let mut pairs = Vec::new();
    for &(ts, at) in got.iter() {
        if ts < first {
            continue;
        }
        let k = ((ts - boot) / 4000) as usize;
        if let Some(s) = sent[k % N] {
            lat.push(at.duration_since(s).as_secs_f64() * 1e3);
            pairs.push((s, at));
        }
    }
    let mut jit: Vec<f64> = pairs
        .windows(2)
        .map(|w| {
            let din = w[1].0.duration_since(w[0].0).as_secs_f64();
            let dout = w[1].1.duration_since(w[0].1).as_secs_f64();
            (dout - din).abs() * 1e3
        })
        .collect();
    let expected = (seconds / 0.004) as usize;
    let max = lat.iter().cloned().fold(f64::NAN, f64::max);
    let cpu = match (cpu0, cpu1) {
        (Some((c0, t0)), Some((c1, t1))) => {
            let hz = 100.0; // USER_HZ on Linux
            100.0 * (c1 - c0) as f64 / hz / t1.duration_since(t0).as_secs_f64()
        }
        _ => f64::NAN,
    };
    println!(
        "px4_latency: {seconds:.0} s at 250 Hz{}: {} of {} commands; latency p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms; jitter p99 {:.3} ms; runtime CPU {:.1} % of one core",
        if std::env::var("AEROSCREW_BENCH_LOAD").as_deref() == Ok("campaign") {
            ", campaign beside it"
        } else {
            ""
        },
        lat.len(),
        expected,
        pct(&mut lat.clone(), 0.5),
        pct(&mut lat, 0.99),
        max,
        pct(&mut jit, 0.99),
        cpu
    );
}
