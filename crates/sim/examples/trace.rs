//! Print a flight's log as CSV (for debugging and quick plots): `cargo run --release -p aeroscrew-sim --example trace -- HOLE_Y HOLE_Z [SEED] [EVERY]`.
use aeroscrew_sim::{FlightSpec, SimConfig, fly};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let y: f64 = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(0.0);
    let z: f64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(0.0);
    let seed: u64 = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    let every: usize = a.get(4).and_then(|s| s.parse().ok()).unwrap_or(25);
    let r = fly(&FlightSpec {
        config: a
            .get(5)
            .map(|p| SimConfig::from_file(std::path::Path::new(p)).unwrap())
            .unwrap_or_default(),
        seed,
        hole: Some([y, z]),
        start: None,
        record: true,
    });
    println!(
        "t,state,tx,ty,tz,px_des,fx_est,fy_est,fz_est,normal,alpha_c,alpha_h,in_hole,torque,servo,yaw,tau_ext_z,est_err_mm,env,dw,wallx,ry,rz"
    );
    for s in r.log.as_ref().unwrap().samples.iter().step_by(every) {
        let o = &s.onboard;
        let tr = &s.truth;
        println!(
            "{:.3},{},{:.5},{:.5},{:.5},{:.5},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{},{:.3},{:.2},{:.4},{:.3},{:.2},{:.3},{:.3},{:.5},{:.5},{:.5}",
            o.t,
            s.state.as_str(),
            tr.p_tcp_plate.x,
            tr.p_tcp_plate.y,
            tr.p_tcp_plate.z,
            o.p_ht_des.x,
            o.f_ext_w.x,
            o.f_ext_w.y,
            o.f_ext_w.z,
            tr.normal_force,
            o.contact.confidence,
            o.hole.confidence,
            tr.in_hole,
            tr.screw_torque,
            tr.servo_angle,
            tr.yaw,
            o.tau_ext_b.z,
            (o.p_wb - tr.p_wb).norm() * 1e3,
            o.hole.envelope,
            o.hole.wall_distance.unwrap_or(f64::NAN),
            o.hole.wall_x,
            o.p_ht_ref.y,
            o.p_ht_ref.z
        );
        print!("");
        let _ = (o.p_wb - tr.p_wb).norm();
    }
    eprintln!("{:?} {:?}", r.outcome, r.reason);
}
