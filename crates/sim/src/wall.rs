//! The workshop wall: a vertical plane with a square plate, raised borders, a hole with an M20
//! thread, and the screw. All contact acts at the TCP (the screw tip, or the empty socket once
//! the screw is left in the wall).
//!
//! Plate frame P: origin at the plate centre on its surface, x out of the wall, y and z in the
//! plate. Contact models, all compliant (spring-damper) and evaluated once per simulator step:
//! - surface: normal spring-damper; tangential Coulomb friction with stiction through a stick
//!   anchor (a bristle spring while stuck, kinetic friction while slipping), so the tip sticks
//!   until the push exceeds mu_s N and then slips at mu_k N: the stick-slip of the paper's Fig. 9.
//!   A slipping tip sticks again when it slows below `stick_speed` or its sliding reverses within
//!   a step (kinetic friction stops a tip; it never drives it back);
//! - raised borders: a lateral spring-damper that stops the tip centre `tip_radius` inside the
//!   plate edge (the hard stops of Fig. 10);
//! - hole: a bore of radius `tip_radius + clearance`. Over the bore there is no support, so a
//!   pushed tip sinks; once its flat face is `catch_depth` below the level at which the surface
//!   last carried it, the bore wall holds it laterally (it is "caught"). A tip crossing the bore
//!   faster than it sinks reaches the far rim before that and is carried over it by the surface:
//!   it passes the hole. The capture is geometric: the penalty overlap of a pushed tip (F / k,
//!   0.32 mm at 16 N) is compression of the contact, which the far rim carries exactly as the
//!   plate before the bore did, so only the depth the tip has *sunk* since it lost support counts
//!   (before, any push above ~15 N compressed the plate past the catch depth and caught the tip
//!   at any speed). The bore ends at `lead_in_depth`, where the thread starts;
//! - thread: turning the screw at the thread start engages it; then the screw's depth follows
//!   its rotation by the pitch, the running torque is `run_torque`, and when the head seats after
//!   `thread_length` the torque rises with `seat_stiffness` (the tightening torque is reached a few
//!   degrees later). The socket slides off the head when pulled back by more than `socket_depth`,
//!   and the screw stays in the wall;
//! - the socket and the tool: every lateral constraint at the tip (bore wall, borders, thread)
//!   acts through the tool's lateral compliance (`ScrewParams::tool_lateral_stiffness`, the
//!   carbon shaft bending) in series with its own stiffness. The thread engages only within its
//!   alignment tolerance ([`ScrewParams::lateral_tolerance`], [`ScrewParams::alignment_tolerance`]);
//!   beyond it the screw cross-threads and jams within a quarter turn. Engaged, the chamfers of
//!   bolt and hole draw the bolt's axis onto the hole's over the first pitch of advance (no snap:
//!   before, the socket was set on the hole axis at once, 73-75 N laterally), the head's play in
//!   the socket is free, and a screw axis tilted against the hole's beyond the socket's tilt play
//!   bends the tool: a moment on the vehicle, and thread friction from the flank loads of the
//!   lateral force and of that moment over the engaged length, which can stall the servo (jam).

use aeroscrew_onboard::math::{Mat3, Vec3};
use serde::{Deserialize, Serialize};

/// `x.tanh()`, without the libm call for a shaft at rest (`tanh(+-0) = +-0`, signs kept).
fn tanh(x: f64) -> f64 {
    if x == 0.0 { x } else { x.tanh() }
}

/// Wall, plate, hole and screw parameters (truth). Defaults: the paper's plate (20 cm square,
/// mu ~ 0.15, +-1 mm capture, M20 thread) and realistic values where it gives none.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WallParams {
    /// x of the wall surface in W, m. Default 0 (where the mission believes it, unless changed).
    pub x: f64,
    /// Tilt of the wall about W z (yaw) and about W y (pitch), degrees. Default (0, 0).
    pub tilt_deg: [f64; 2],
    /// Plate centre (y, z) in W, m. Default (0, 1.5).
    pub plate_center: [f64; 2],
    /// Half width of the square plate, m. Sec. VI-A: 20 cm square, 0.1.
    pub plate_half_size: f64,
    /// Height of the raised border, m. Default 5 mm.
    pub border_height: f64,
    /// Normal contact stiffness, N/m. Default 5e4 (plastic tip on a plate on a force sensor:
    /// 0.04 mm at 2 N).
    pub stiffness: f64,
    /// Normal contact damping, N s/m. Default 150.
    pub damping: f64,
    /// Stiffness of the bore wall, the borders and the thread laterally, N/m. Default 1e5.
    pub lateral_stiffness: f64,
    /// Damping of the bore wall and borders, N s/m. Default 60.
    pub lateral_damping: f64,
    /// Tangential stiffness of the stuck contact (bristle), N/m. Default 1e4.
    pub stick_stiffness: f64,
    /// Tangential damping of the stuck contact, N s/m. Default 20.
    pub stick_damping: f64,
    /// Static friction coefficient. Default 0.18 (Sec. VI-A gives mu ~ 0.15 for sliding).
    pub mu_static: f64,
    /// Kinetic friction coefficient. Sec. VI-A: 0.15.
    pub mu_kinetic: f64,
    /// Sliding speed below which a slipping contact sticks again, m/s. Default 0.5 mm/s. A
    /// contact whose sliding reverses from one step to the next sticks as well: it passed
    /// through rest within the step.
    pub stick_speed: f64,
    /// Radius of the flat screw tip, m. Default 8.5 mm (M20 core).
    pub tip_radius: f64,
    /// Radial clearance between tip and bore: the tip enters within this of the axis, m.
    /// Sec. VI-A: about +-1 mm.
    pub hole_clearance: f64,
    /// Depth below the surface at which the bore wall catches the tip, m. Default 0.3 mm (the
    /// tip's edge radius).
    pub catch_depth: f64,
    /// Depth of the unthreaded lead-in where the thread starts, m. Default 3 mm.
    pub lead_in_depth: f64,
    /// Spread of the plate's true position along its normal (W x) against the mission's belief,
    /// drawn per flight uniformly within +-spread and added to `x`, m; 0 turns it off
    /// (`configs/ideal-world.toml`). Default 3 mm: a plate located by motion-capture markers on it (a Vive-class tracker reads
    /// absolute positions to a few mm over a room) or by a tape measure from reference marks
    /// (+-2-3 mm).
    pub pose_error_x_m: f64,
    /// Spread of the plate's true position along the wall, horizontally (W y), added to
    /// `plate_center[0]`, m. Default 3 mm, as `pose_error_x_m`.
    pub pose_error_y_m: f64,
    /// Spread of the plate's true position along the wall, vertically (W z), added to
    /// `plate_center[1]`, m. Default 3 mm, as `pose_error_x_m`.
    pub pose_error_z_m: f64,
    /// Spread of the plate's true tilt about each in-plane axis (yaw about W z, pitch about W y)
    /// against the belief, added to `tilt_deg`, degrees. Default 0.5: three
    /// markers 20 cm apart located to +-1-2 mm give the plate's normal to about half a degree; a
    /// spirit level against the plate does as well.
    pub pose_error_tilt_deg: f64,
}

impl WallParams {
    /// The same wall with the plate exactly where the mission believes it: every pose-error
    /// spread (`pose_error_*`) 0, as in `configs/ideal-world.toml`.
    pub fn without_pose_error(self) -> Self {
        Self {
            pose_error_x_m: 0.0,
            pose_error_y_m: 0.0,
            pose_error_z_m: 0.0,
            pose_error_tilt_deg: 0.0,
            ..self
        }
    }
}

impl Default for WallParams {
    fn default() -> Self {
        Self {
            x: 0.0,
            tilt_deg: [0.0, 0.0],
            plate_center: [0.0, 1.5],
            plate_half_size: 0.1,
            border_height: 0.005,
            stiffness: 5e4,
            damping: 150.0,
            lateral_stiffness: 1e5,
            lateral_damping: 60.0,
            stick_stiffness: 1e4,
            stick_damping: 20.0,
            mu_static: 0.18,
            mu_kinetic: 0.15,
            stick_speed: 5e-4,
            tip_radius: 0.0085,
            hole_clearance: 0.001,
            catch_depth: 3e-4,
            lead_in_depth: 0.003,
            pose_error_x_m: 0.003,
            pose_error_y_m: 0.003,
            pose_error_z_m: 0.003,
            pose_error_tilt_deg: 0.5,
        }
    }
}

/// One flight's plate-pose error: the true plate against where the mission believes it
/// (`mission.wall_x`, `mission.plate_center`, an untilted wall), beyond the fixed offsets of
/// `wall.x`, `wall.plate_center` and `wall.tilt_deg`. Drawn uniformly within +-spread of
/// `wall.pose_error_*` (bounded, as [`crate::truth::Uncertainty`]'s errors are: a plate located
/// worse than its tolerance is located again), five draws in a fixed order whatever the spreads.
///
/// The hole is drilled in the plate: it moves with it. A hole at (y, z) from the plate centre
/// (`--hole`, or drawn from the onboard prior around `mission.expected_hole`) is at (y, z) of the
/// true plate; the onboard prior stays where the user believes the hole is, on the believed
/// plate. The borders (the hard stops) are where the true plate puts them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PlateError {
    /// Along the normal (W x), m.
    pub x_m: f64,
    /// Along the wall, horizontally (W y), m.
    pub y_m: f64,
    /// Along the wall, vertically (W z), m.
    pub z_m: f64,
    /// Yaw about W z, degrees (in the sense of `wall.tilt_deg[0]`).
    pub yaw_deg: f64,
    /// Pitch about W y, degrees (in the sense of `wall.tilt_deg[1]`).
    pub pitch_deg: f64,
}

/// Number of plate-error values (CSV columns).
pub const PLATE_ERROR_VALUES: usize = 5;

impl PlateError {
    /// Draw one flight's plate error with the spreads of `w`.
    pub fn draw(w: &WallParams, rng: &mut impl rand::Rng) -> Self {
        let mut within = |spread: f64| {
            // Always draw, so that a zero spread does not shift the draws after it.
            let u: f64 = rng.random();
            if spread == 0.0 {
                0.0
            } else {
                spread * (2.0 * u - 1.0)
            }
        };
        Self {
            x_m: within(w.pose_error_x_m),
            y_m: within(w.pose_error_y_m),
            z_m: within(w.pose_error_z_m),
            yaw_deg: within(w.pose_error_tilt_deg),
            pitch_deg: within(w.pose_error_tilt_deg),
        }
    }

    /// The true wall: `w` with this error added to its position and tilt.
    pub fn apply(&self, w: &WallParams) -> WallParams {
        WallParams {
            x: w.x + self.x_m,
            plate_center: [w.plate_center[0] + self.y_m, w.plate_center[1] + self.z_m],
            tilt_deg: [w.tilt_deg[0] + self.yaw_deg, w.tilt_deg[1] + self.pitch_deg],
            ..*w
        }
    }

    /// Column names of [`Self::values`] in `flights.csv`.
    pub fn columns() -> [&'static str; PLATE_ERROR_VALUES] {
        [
            "err_plate_x_m",
            "err_plate_y_m",
            "err_plate_z_m",
            "err_plate_yaw_deg",
            "err_plate_pitch_deg",
        ]
    }

    /// All values, in the order of [`Self::columns`].
    pub fn values(&self) -> [f64; PLATE_ERROR_VALUES] {
        [self.x_m, self.y_m, self.z_m, self.yaw_deg, self.pitch_deg]
    }
}

/// The screw and thread (truth).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScrewParams {
    /// Thread pitch, m. M20 coarse: 2.5 mm.
    pub pitch: f64,
    /// Thread length before the head seats, m. Default 12 mm (4.8 turns).
    pub thread_length: f64,
    /// Running torque of the plastic thread under the 2 N push, N m. Default 0.08.
    pub run_torque: f64,
    /// Torque rise per radian once the head seats, N m/rad. Default 3.
    pub seat_stiffness: f64,
    /// Depth of the hexagon socket on the head, m. Default 8 mm.
    pub socket_depth: f64,
    /// Fraction of the thread length at which the thread jams (cross-threaded); none by default.
    pub jam_at: Option<f64>,
    /// Major (nominal) diameter of the thread, m. M20: 20 mm.
    pub major_diameter: f64,
    /// Lateral stiffness of the tool at the tip (socket and shaft bending), N/m. Not in the
    /// paper; default 6e3: a carbon tube 18 x 1.5 mm (E ~ 70 GPa) free for 0.45 m beyond the
    /// servo, a cantilever of 3EI/L^3 = 6.2e3 N/m.
    pub tool_lateral_stiffness: f64,
    /// Bending stiffness of the tool at the tip: moment per radian of tilt of the socket against
    /// a bolt held by the thread, N m/rad. Default 400 (EI/L of the same tube).
    pub tool_bending_stiffness: f64,
    /// Damping of that bending, N m s/rad. Default 1 (carbon tube, light structural damping).
    pub tool_bending_damping: f64,
    /// Radial play of the hexagon head in the socket, m. Default 0.1 mm (a socket insert on a
    /// standard head).
    pub socket_play: f64,
    /// Tilt play of the head in the socket, degrees. Default 0.7 (0.1 mm over the 8 mm depth).
    pub socket_tilt_play_deg: f64,
    /// Friction coefficient of the thread flanks. Default 0.15 (machined plastic, Sec. VI-A's
    /// sliding value).
    pub thread_friction: f64,
}

impl ScrewParams {
    /// Largest offset of the bolt axis from the hole axis at which the thread still engages, m:
    /// the flank depth H1 = 5/8 * (sqrt(3)/2) P = 0.541 P of the ISO metric profile (1.35 mm for
    /// M20x2.5). Within it the chamfered first thread of the bolt lands on the countersunk
    /// first thread of the hole and is drawn onto the axis; beyond it, it lands on the crest.
    pub fn lateral_tolerance(&self) -> f64 {
        0.625 * 0.75_f64.sqrt() * self.pitch
    }

    /// Largest tilt of the screw axis against the hole axis at which the thread engages, rad:
    /// tilted by theta, the bolt's first thread meets the hole's d tan(theta) higher on one side
    /// of the diameter d than on the other; beyond half a pitch the crest on the high side drops
    /// into the wrong groove (cross-threading): theta_max = atan(P / (2 d)) = 3.6 deg for M20x2.5.
    pub fn alignment_tolerance(&self) -> f64 {
        (self.pitch / (2.0 * self.major_diameter)).atan()
    }

    /// Pitch radius of the thread, m (d2 = d - 0.6495 P): where the flank friction acts.
    pub fn pitch_radius(&self) -> f64 {
        0.5 * (self.major_diameter - 0.6495 * self.pitch)
    }
}

impl Default for ScrewParams {
    fn default() -> Self {
        Self {
            pitch: 0.0025,
            thread_length: 0.012,
            run_torque: 0.08,
            seat_stiffness: 3.0,
            socket_depth: 0.008,
            jam_at: None,
            major_diameter: 0.02,
            tool_lateral_stiffness: 6e3,
            tool_bending_stiffness: 400.0,
            tool_bending_damping: 1.0,
            socket_play: 1e-4,
            socket_tilt_play_deg: 0.7,
            thread_friction: 0.15,
        }
    }
}

/// What the contact does this step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactForces {
    /// Force on the vehicle at the TCP, W, N.
    pub force_w: Vec3,
    /// Load torque on the screwdriver shaft (opposing its rotation), N m.
    pub shaft_torque: f64,
    /// Normal force (push on the wall), N.
    pub normal: f64,
    /// Normal TCP speed into the wall at this step, m/s (positive: towards the wall).
    pub approach_speed: f64,
    /// Moment on the vehicle from the bent tool (screw held by the thread), W, N m.
    pub moment_w: Vec3,
}

/// Where the screw is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScrewPhase {
    /// In the socket, not in the thread.
    Carried,
    /// In the socket and in the thread.
    Threaded,
    /// Left in the wall.
    Released,
}

/// Wall and screw state.
#[derive(Clone, Debug)]
pub struct Wall {
    /// Parameters.
    pub params: WallParams,
    /// Screw parameters.
    pub screw: ScrewParams,
    r_wp: Mat3,
    /// The hole's axis into the wall in W, `r_wp * -x` (fixed with the plate: `misalignment`
    /// does not multiply it out at every step of the screwing).
    hole_axis_w: Vec3,
    p_wp: Vec3,
    hole: [f64; 2],
    anchor: Option<[f64; 2]>,
    sticking: bool,
    /// The sliding direction (y, z) of the last slipping step, unit.
    slip_dir: Option<[f64; 2]>,
    /// Tip caught in the bore (hole).
    pub in_hole: bool,
    /// Screw phase.
    pub phase: ScrewPhase,
    theta0: f64,
    /// Screw advance in the thread, m.
    pub advance: f64,
    /// Highest shaft load torque seen, N m.
    pub peak_torque: f64,
    /// Whether the head has seated.
    pub seated: bool,
    /// Whether the tip has ever been caught in the hole.
    pub ever_in_hole: bool,
    /// After release, whether the empty socket has come out in front of the surface (before
    /// that it is around the screw head, below the surface, and touches nothing).
    clear_after_release: bool,
    /// Plate coordinate x of the tip face when the surface last carried it, m (<= 0: the
    /// compression of the contact; 0 once the tip has left the surface). Capture depth counts
    /// from here.
    support_x: f64,
    /// Offset (y, z) of the bolt's axis from the hole's when the thread engaged, m.
    engage_offset: [f64; 2],
    /// The thread engaged outside its alignment tolerance: it jams within a quarter turn.
    pub cross_threaded: bool,
    /// The tool's axis (from the socket into the screw, B's -x) in W: set before each step, or
    /// by [`Wall::step_with_body`] in each step that reads it.
    pub tool_axis_w: Vec3,
    /// The vehicle's angular velocity in W, rad/s: as [`Wall::tool_axis_w`].
    pub omega_w: Vec3,
}

impl Wall {
    /// A wall with the hole at `hole` (y, z) from the plate centre, m.
    pub fn new(params: WallParams, screw: ScrewParams, hole: [f64; 2]) -> Self {
        let yaw = params.tilt_deg[0].to_radians();
        let pitch = params.tilt_deg[1].to_radians();
        let r_wp = *(nalgebra::Rotation3::from_axis_angle(&Vec3::z_axis(), yaw)
            * nalgebra::Rotation3::from_axis_angle(&Vec3::y_axis(), pitch))
        .matrix();
        let p_wp = Vec3::new(params.x, params.plate_center[0], params.plate_center[1]);
        Self {
            params,
            screw,
            r_wp,
            hole_axis_w: r_wp * -Vec3::x(),
            p_wp,
            hole,
            anchor: None,
            sticking: true,
            slip_dir: None,
            in_hole: false,
            phase: ScrewPhase::Carried,
            theta0: 0.0,
            advance: 0.0,
            peak_torque: 0.0,
            seated: false,
            ever_in_hole: false,
            clear_after_release: false,
            support_x: 0.0,
            engage_offset: [0.0, 0.0],
            cross_threaded: false,
            tool_axis_w: -Vec3::x(),
            omega_w: Vec3::zeros(),
        }
    }

    /// Tilt of the tool's axis against the hole's (into the wall), rad, and the unit axis (W)
    /// about which the tool would turn to align (zero when aligned).
    pub fn misalignment(&self) -> (f64, Vec3) {
        let h = self.hole_axis_w;
        let a = self.tool_axis_w.normalize();
        let c = a.cross(&h);
        let s = c.norm();
        let angle = s.atan2(a.dot(&h));
        if s > 1e-12 {
            (angle, c / s)
        } else {
            (angle, Vec3::zeros())
        }
    }

    /// A point of W in plate coordinates.
    pub fn to_plate(&self, p_w: &Vec3) -> Vec3 {
        self.r_wp.transpose() * (p_w - self.p_wp)
    }

    /// A direction (or force) of W in plate axes.
    pub fn to_plate_dir(&self, d_w: &Vec3) -> Vec3 {
        self.r_wp.transpose() * d_w
    }

    /// The hole in W (on the surface).
    pub fn hole_w(&self) -> Vec3 {
        self.p_wp + self.r_wp * Vec3::new(0.0, self.hole[0], self.hole[1])
    }

    /// Screw fully in: threaded to its head and released in the wall.
    pub fn screwed_in(&self) -> bool {
        self.seated && self.phase == ScrewPhase::Released
    }

    /// Contact forces for the TCP at `p_w` moving at `v_w`, with the shaft at angle `theta` (rad)
    /// turning at `theta_dot` (rad/s, positive: screwing in), the tool's axis and the vehicle's
    /// angular velocity as [`Wall::tool_axis_w`] and [`Wall::omega_w`] hold them.
    pub fn step(
        &mut self,
        _dt: f64,
        p_w: &Vec3,
        v_w: &Vec3,
        theta: f64,
        theta_dot: f64,
    ) -> ContactForces {
        self.contact(p_w, v_w, theta, theta_dot, None)
    }

    /// [`Wall::step`] for a vehicle of attitude `r_wb` (R_WB) turning at `omega_b` (B, rad/s):
    /// [`Wall::tool_axis_w`] and [`Wall::omega_w`] are set from them (`r_wb * -x`, `r_wb *
    /// omega_b`) only in a step that reads them, with the tip in the bore or the screw in the
    /// thread; in the other steps they keep the values of the last step that did.
    #[allow(clippy::too_many_arguments)]
    pub fn step_with_body(
        &mut self,
        _dt: f64,
        p_w: &Vec3,
        v_w: &Vec3,
        theta: f64,
        theta_dot: f64,
        r_wb: &Mat3,
        omega_b: &Vec3,
    ) -> ContactForces {
        self.contact(p_w, v_w, theta, theta_dot, Some((r_wb, omega_b)))
    }

    /// Sets the tool's frame from the body's, when there is one to set it from.
    fn set_tool_frame(&mut self, body: Option<(&Mat3, &Vec3)>) {
        if let Some((r_wb, omega_b)) = body {
            self.tool_axis_w = r_wb * -Vec3::x();
            self.omega_w = r_wb * omega_b;
        }
    }

    fn contact(
        &mut self,
        p_w: &Vec3,
        v_w: &Vec3,
        theta: f64,
        theta_dot: f64,
        body: Option<(&Mat3, &Vec3)>,
    ) -> ContactForces {
        let wp = self.params;
        let p = self.to_plate(p_w);
        let v = self.r_wp.transpose() * v_w;
        let (n, y, z) = (p.x, p.y, p.z);
        let mut f = Vec3::zeros();
        let mut shaft = 0.0;
        let dy = y - self.hole[0];
        let dz = z - self.hole[1];
        let rho = (dy * dy + dz * dz).sqrt();
        // A lateral constraint at the tip acts through the tool's compliance, in series.
        let k_tool = self.screw.tool_lateral_stiffness;
        // (Taken where a constraint acts: most steps have none.)
        let k_lat = || wp.lateral_stiffness * k_tool / (wp.lateral_stiffness + k_tool);
        let radial = |f: &mut Vec3, excess: f64| {
            if excess > 0.0 && rho > 1e-12 {
                let u = Vec3::new(0.0, dy / rho, dz / rho);
                let vr = v.dot(&u);
                let mag = (k_lat() * excess + wp.lateral_damping * vr).max(0.0);
                *f -= u * mag;
            }
        };
        let mut moment_w = Vec3::zeros();
        match self.phase {
            ScrewPhase::Threaded => {
                self.set_tool_frame(body);
                // The thread sets the screw's depth; the vehicle pushes on its head.
                let depth = wp.lead_in_depth + self.advance;
                let tip_n = -depth;
                if n < tip_n {
                    f.x += (wp.stiffness * (tip_n - n) - wp.damping * v.x).max(0.0);
                }
                let sp = self.screw;
                let turned = theta - self.theta0;
                let seat_angle = std::f64::consts::TAU * sp.thread_length / sp.pitch;
                let jam_angle = if self.cross_threaded {
                    Some(0.25 * std::f64::consts::TAU)
                } else {
                    sp.jam_at.map(|j| seat_angle * j.clamp(0.0, 1.0))
                };
                let stop = jam_angle.unwrap_or(seat_angle).min(seat_angle);
                self.advance = (turned.clamp(0.0, stop)) * sp.pitch / std::f64::consts::TAU;
                if turned >= seat_angle {
                    self.seated = true;
                }
                // The bolt's axis, drawn onto the hole's by the chamfers over the first pitch.
                let centring = (1.0 - self.advance / sp.pitch).max(0.0);
                let ey = dy - self.engage_offset[0] * centring;
                let ez = dz - self.engage_offset[1] * centring;
                let e = ey.hypot(ez);
                // The socket holds the head with its play, through the tool's compliance.
                let mut lateral = 0.0;
                if e > sp.socket_play {
                    let u = Vec3::new(0.0, ey / e, ez / e);
                    lateral =
                        (k_lat() * (e - sp.socket_play) + wp.lateral_damping * v.dot(&u)).max(0.0);
                    f -= u * lateral;
                }
                // A screw axis tilted against the hole's bends the tool beyond the socket's play.
                let (tilt, axis) = self.misalignment();
                let bend = tilt - sp.socket_tilt_play_deg.to_radians();
                let mut moment = 0.0;
                if bend > 0.0 {
                    let w_perp =
                        self.omega_w - self.tool_axis_w * self.omega_w.dot(&self.tool_axis_w);
                    moment_w = axis * (sp.tool_bending_stiffness * bend)
                        - w_perp * sp.tool_bending_damping;
                    moment = moment_w.norm();
                }
                if n > tip_n + sp.socket_depth {
                    self.phase = ScrewPhase::Released;
                    moment_w = Vec3::zeros();
                }
                // Flank friction: the lateral load, and the moment as a couple of flank loads
                // over the engaged length (at least one pitch).
                let engaged = (self.advance + sp.pitch).min(sp.thread_length);
                let binding =
                    sp.thread_friction * sp.pitch_radius() * (lateral + 2.0 * moment / engaged);
                shaft = (sp.run_torque + binding) * tanh(theta_dot / 0.05)
                    + sp.seat_stiffness * (turned - stop).max(0.0);
            }
            ScrewPhase::Carried | ScrewPhase::Released => {
                let over_bore = self.phase == ScrewPhase::Carried && rho <= wp.hole_clearance;
                if n > 0.0 {
                    self.support_x = 0.0;
                }
                if self.phase == ScrewPhase::Carried {
                    if self.in_hole && n > 0.0 {
                        self.in_hole = false;
                    } else if !self.in_hole && over_bore && n < self.support_x - wp.catch_depth {
                        self.in_hole = true;
                        self.ever_in_hole = true;
                    }
                } else {
                    self.in_hole = false;
                    if n > 0.0 {
                        self.clear_after_release = true;
                    }
                }
                let touches = self.phase == ScrewPhase::Carried || self.clear_after_release;
                let mut normal = 0.0;
                if self.in_hole {
                    self.set_tool_frame(body);
                    radial(&mut f, rho - wp.hole_clearance);
                    if n < -wp.lead_in_depth {
                        normal =
                            (wp.stiffness * (-wp.lead_in_depth - n) - wp.damping * v.x).max(0.0);
                        // At the thread start a turning screw catches the thread: within the
                        // alignment tolerance it starts true, beyond it it cross-threads.
                        if theta_dot > 0.05 {
                            self.phase = ScrewPhase::Threaded;
                            self.theta0 = theta;
                            self.advance = 0.0;
                            self.engage_offset = [dy, dz];
                            self.cross_threaded = rho > self.screw.lateral_tolerance()
                                || self.misalignment().0 > self.screw.alignment_tolerance();
                        }
                    }
                    shaft = 0.1 * normal * wp.tip_radius * tanh(theta_dot / 0.05);
                } else if touches && n < 0.0 && !over_bore {
                    normal = (wp.stiffness * (-n) - wp.damping * v.x).max(0.0);
                    self.support_x = n;
                }
                f.x += normal;
                if normal > 0.0 && !self.in_hole {
                    let t = self.friction(normal, y, z, v.y, v.z);
                    f.y += t[0];
                    f.z += t[1];
                    shaft += wp.mu_kinetic
                        * normal
                        * (2.0 / 3.0)
                        * wp.tip_radius
                        * tanh(theta_dot / 0.05);
                } else {
                    self.anchor = None;
                    self.slip_dir = None;
                }
                // Raised borders stop the tip centre tip_radius inside the plate edge.
                if touches && n < wp.border_height {
                    let lim = wp.plate_half_size - wp.tip_radius;
                    for (k, (q, vq)) in [(y, v.y), (z, v.z)].into_iter().enumerate() {
                        let excess = q.abs() - lim;
                        if excess > 0.0 && q.abs() < wp.plate_half_size + 0.05 {
                            let s = q.signum();
                            let mag = (k_lat() * excess + wp.lateral_damping * vq * s).max(0.0);
                            f[1 + k] -= s * mag;
                        }
                    }
                }
            }
        }
        self.peak_torque = self.peak_torque.max(shaft.abs());
        ContactForces {
            force_w: self.r_wp * f,
            shaft_torque: shaft,
            normal: f.x.max(0.0),
            approach_speed: -v.x,
            moment_w,
        }
    }

    fn friction(&mut self, normal: f64, y: f64, z: f64, vy: f64, vz: f64) -> [f64; 2] {
        // Kinetic friction stops a sliding tip; it cannot drive it back. A tip that slid one
        // way in the last step and the other way now passed through rest within the step (the
        // explicit step's kinetic impulse overshot the little momentum left): it sticks where it
        // is. Without this, a hard push (mu_k N above ~10 N on the tool's light lateral inertia)
        // reversed the slip every step, the friction chattered at the step rate with a mean near
        // zero, and the tip never stuck.
        if let Some(u) = self.slip_dir
            && u[0] * vy + u[1] * vz < 0.0
        {
            self.sticking = true;
            self.slip_dir = None;
            self.anchor = Some([y, z]);
        }
        let wp = &self.params;
        let anchor = *self.anchor.get_or_insert([y, z]);
        let d = [y - anchor[0], z - anchor[1]];
        let trial = [
            -wp.stick_stiffness * d[0] - wp.stick_damping * vy,
            -wp.stick_stiffness * d[1] - wp.stick_damping * vz,
        ];
        let trial_mag = (trial[0] * trial[0] + trial[1] * trial[1]).sqrt();
        let speed = (vy * vy + vz * vz).sqrt();
        // A sticking tip has no slip direction (every path that sets `sticking` clears it).
        if self.sticking && trial_mag <= wp.mu_static * normal {
            return trial;
        }
        // Slipping: kinetic friction against the motion; the anchor trails the tip so that the
        // bristle spring holds exactly the kinetic force when the tip stops.
        self.sticking = false;
        let (uy, uz) = if speed > 1e-6 {
            (vy / speed, vz / speed)
        } else {
            let dm = (d[0] * d[0] + d[1] * d[1]).sqrt().max(1e-12);
            (d[0] / dm, d[1] / dm)
        };
        let fk = wp.mu_kinetic * normal;
        let stretch = fk / wp.stick_stiffness;
        self.anchor = Some([y - uy * stretch, z - uz * stretch]);
        if speed < wp.stick_speed {
            self.sticking = true;
            self.slip_dir = None;
        } else {
            self.slip_dir = Some([uy, uz]);
        }
        [-fk * uy, -fk * uz]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall() -> Wall {
        Wall::new(WallParams::default(), ScrewParams::default(), [0.0, 0.0])
    }

    #[test]
    fn pushed_tip_is_supported_and_friction_holds_below_stiction() {
        let mut w = wall();
        // Tip pressed 0.04 mm in, 3 cm from the hole, at rest: 2 N normal.
        let p = Vec3::new(-4e-5, 0.03, 1.5);
        let c = w.step(1e-3, &p, &Vec3::zeros(), 0.0, 0.0);
        assert!((c.normal - 2.0).abs() < 1e-9);
        // Pulled sideways by 0.2 mm: stuck (2 N spring < 0.36 N static limit? 1e4*2e-4 = 2 N > 0.36: slips).
        let c = w.step(
            1e-3,
            &Vec3::new(-4e-5, 0.03 + 2e-5, 1.5),
            &Vec3::zeros(),
            0.0,
            0.0,
        );
        assert!(
            (c.force_w.y + 0.2).abs() < 1e-9,
            "stuck force {:?}",
            c.force_w
        );
        let c = w.step(
            1e-3,
            &Vec3::new(-4e-5, 0.03 + 2e-4, 1.5),
            &Vec3::new(0.0, 0.01, 0.0),
            0.0,
            0.0,
        );
        assert!(
            (c.force_w.y + 0.15 * 2.0).abs() < 1e-9,
            "slipping force {:?}",
            c.force_w
        );
    }

    /// A tip that slides to rest under a hard push sticks; kinetic friction never drives it
    /// back. The lateral inertia at the tip is the tool's (the vehicle rotating about its
    /// centre of mass): about 0.5 kg. Pushed with 30 N (a set-down's strike) at mu_k 0.35, one
    /// 1 ms step of kinetic friction takes 21 mm/s off the tip: a tip sliding slower than that
    /// comes to rest within the step. Before the reversal rule this reversed the slip every step
    /// (the friction alternating +-10 N, its mean near zero), as in a randomized flight whose
    /// aliased IMU then flew the vehicle away.
    #[test]
    fn a_hard_pushed_tip_sliding_to_rest_sticks_instead_of_chattering() {
        let params = WallParams {
            mu_kinetic: 0.35,
            mu_static: 0.36,
            ..WallParams::default()
        };
        let mut w = Wall::new(params, ScrewParams::default(), [0.0, 0.0]);
        let (dt, mass, push) = (1e-3, 0.5, 30.0);
        let x = -push / params.stiffness;
        let (mut y, mut vy) = (0.03, 0.0);
        // Slide first (pulled sideways by more than mu_s N), then let go at 8 mm/s.
        // Chatter: the slip reversing at two steps in a row (the bristle spring's own
        // oscillation while stuck reverses every half period, about 11 ms).
        let mut chatter = 0;
        let (mut v1, mut v2): (f64, f64) = (0.0, 0.0);
        for k in 0..200 {
            let c = w.step(
                dt,
                &Vec3::new(x, y, 0.0),
                &Vec3::new(0.0, vy, 0.0),
                0.0,
                0.0,
            );
            let pull = if k < 20 { 12.0 } else { 0.0 };
            if k == 20 {
                vy = 0.008;
            }
            vy += (c.force_w.y + pull) / mass * dt;
            y += vy * dt;
            if k > 22 && vy * v1 < 0.0 && v1 * v2 < 0.0 {
                chatter += 1;
            }
            (v2, v1) = (v1, vy);
        }
        assert_eq!(chatter, 0, "the slip reversed at consecutive steps");
        assert!(vy.abs() < 1e-3, "the tip must be at rest, {vy} m/s");
        assert!(w.sticking, "the tip must be stuck");
    }

    /// Sweep a tip pushed on the plate with `push` N by a body of `mass` kg straight across the
    /// hole centre at `speed` m/s; returns whether it was caught.
    fn sweep(speed: f64, push: f64, mass: f64) -> bool {
        let mut w = wall();
        let dt = 1e-4;
        let (mut x, mut vx) = (-push / 5e4, 0.0);
        let mut y = -0.01;
        while y < 0.01 {
            let c = w.step(
                dt,
                &Vec3::new(x, y, 1.5),
                &Vec3::new(vx, speed, 0.0),
                0.0,
                0.0,
            );
            if w.in_hole {
                return true;
            }
            vx += (c.force_w.x - push) / mass * dt;
            x += vx * dt;
            y += speed * dt;
        }
        false
    }

    /// The hole is physical: a tip pushed at the 2 N contact force by the 5.25 kg vehicle drops
    /// into the +-1 mm bore when it crosses slowly, and passes over it when it crosses fast (it
    /// spends 2 mm / v over the bore and needs ~35 ms to sink the 0.3 mm catch depth).
    #[test]
    fn fast_sweep_passes_over_the_hole_and_slow_sweep_drops_in() {
        assert!(sweep(0.01, 2.0, 5.25), "1 cm/s must drop in");
        assert!(sweep(0.03, 2.0, 5.25), "3 cm/s must drop in");
        assert!(!sweep(0.10, 2.0, 5.25), "10 cm/s must pass over");
        // Pushing harder catches faster tips, by the acceleration it gives the sinking tip:
        // 20 N on 5.25 kg sinks the 0.3 mm in 12.5 ms, inside the 20 ms that a 10 cm/s
        // crossing spends over the 2 mm of the bore.
        assert!(sweep(0.10, 20.0, 5.25));
    }

    /// Capture is geometric, not plate compression: a tip pushed with 16 N (0.32 mm of contact
    /// compression, past the 0.3 mm catch depth) crossing at 0.5 m/s spends 4 ms over the bore
    /// and sinks 0.02 mm in that time; the far rim carries it on. (The old depth rule, `x <
    /// -catch_depth` from the uncompressed surface, caught it.) The same push crossing slowly
    /// still drops in.
    #[test]
    fn hard_fast_push_over_the_hole_does_not_catch() {
        assert!(!sweep(0.5, 16.0, 5.25), "16 N at 0.5 m/s must pass over");
        assert!(!sweep(0.3, 30.0, 5.25), "30 N at 0.3 m/s must pass over");
        assert!(sweep(0.01, 16.0, 5.25), "16 N at 1 cm/s must drop in");
    }

    /// The border stops the tip through the tool: 1 mm past the stop, the border (1e5 N/m) in
    /// series with the tool's bending (6e3 N/m) pushes back 5.66 N.
    #[test]
    fn border_blocks_the_tip() {
        let mut w = wall();
        let c = w.step(
            1e-3,
            &Vec3::new(-4e-5, 0.0925, 1.5),
            &Vec3::zeros(),
            0.0,
            0.0,
        );
        let k = 1e5 * 6e3 / (1e5 + 6e3);
        assert!((c.force_w.y + k * 1e-3).abs() < 1e-9, "{:?}", c.force_w);
    }

    /// Catch the tip in the bore at `offset` (y) and turn it into the thread with the tool
    /// tilted by `tilt_deg` about z; returns the wall and the contact of the engaging step.
    fn engage(offset: f64, tilt_deg: f64) -> (Wall, ContactForces) {
        let mut w = wall();
        w.tool_axis_w =
            nalgebra::Rotation3::from_axis_angle(&Vec3::z_axis(), tilt_deg.to_radians())
                * -Vec3::x();
        w.step(
            1e-3,
            &Vec3::new(-5e-4, offset, 1.5),
            &Vec3::zeros(),
            0.0,
            0.0,
        );
        assert!(w.in_hole);
        let c = w.step(
            1e-3,
            &Vec3::new(-0.00305, offset, 1.5),
            &Vec3::zeros(),
            0.0,
            1.0,
        );
        assert_eq!(w.phase, ScrewPhase::Threaded);
        (w, c)
    }

    /// The physical socket: a bolt caught 0.8 mm off the hole axis engages with no lateral snap
    /// (0 N where the old socket put 80 N), and the chamfers draw it onto the axis over the first
    /// pitch: a tool held still at 0.8 mm then carries (0.8 - 0.1 mm play) x 5.66 kN/m = 4 N,
    /// which the vehicle's soft lateral position loop (150 N/m) gives way to in flight.
    #[test]
    fn thread_engages_without_a_snap_and_draws_the_bolt_onto_the_axis() {
        let (mut w, c) = engage(8e-4, 0.0);
        assert!(!w.cross_threaded);
        assert!(c.force_w.y.hypot(c.force_w.z) < 1e-9, "{:?}", c.force_w);
        let tau = std::f64::consts::TAU;
        let c = w.step(
            1e-3,
            &Vec3::new(-0.0031, 8e-4, 1.5),
            &Vec3::zeros(),
            1.5 * tau,
            0.0,
        );
        let k = 1e5 * 6e3 / (1e5 + 6e3);
        assert!((c.force_w.y + k * 7e-4).abs() < 1e-6, "{:?}", c.force_w);
    }

    /// The alignment tolerance of M20x2.5: atan(2.5 / 40) = 3.58 deg and H1 = 1.353 mm. A tool
    /// tilted 2 deg engages, bends against the held bolt beyond the 0.7 deg socket play and
    /// costs thread torque; tilted 5 deg the screw cross-threads and jams within a quarter turn
    /// (the torque rises past the 0.5 N m tightening torque with 0.3 turn turned).
    #[test]
    fn misalignment_costs_torque_and_beyond_the_tolerance_jams() {
        let sp = ScrewParams::default();
        assert!((sp.alignment_tolerance().to_degrees() - 3.576).abs() < 1e-3);
        assert!((sp.lateral_tolerance() - 1.353e-3).abs() < 1e-6);
        let tau = std::f64::consts::TAU;
        let turning = |w: &mut Wall, turns: f64| {
            w.step(
                1e-3,
                &Vec3::new(-0.0031, 0.0, 1.5),
                &Vec3::zeros(),
                turns * tau,
                1.0,
            )
        };
        let (mut straight, _) = engage(0.0, 0.0);
        let (mut tilted, _) = engage(0.0, 2.0);
        assert!(!tilted.cross_threaded);
        let c0 = turning(&mut straight, 0.5);
        let c2 = turning(&mut tilted, 0.5);
        let run = sp.run_torque * (1.0f64 / 0.05).tanh();
        assert!((c0.shaft_torque - run).abs() < 1e-12);
        // 400 N m/rad x 1.3 deg = 9.1 N m of bending; the vehicle's attitude gives way in flight.
        let moment = 400.0 * (2.0f64 - 0.7).to_radians();
        assert!(
            (c2.moment_w.norm() - moment).abs() < 1e-9,
            "{:?}",
            c2.moment_w
        );
        assert!(
            c2.shaft_torque > c0.shaft_torque + 0.1,
            "{}",
            c2.shaft_torque
        );
        let (mut crossed, _) = engage(0.0, 5.0);
        assert!(crossed.cross_threaded);
        let c = turning(&mut crossed, 0.3);
        assert!(c.shaft_torque > 0.5, "{}", c.shaft_torque);
        assert!((crossed.advance - 0.25 * sp.pitch).abs() < 1e-12);
    }

    #[test]
    fn thread_advances_by_the_pitch_and_torque_rises_at_the_seat() {
        let mut w = wall();
        // Tip caught in the bore at the thread start.
        w.step(1e-3, &Vec3::new(-5e-4, 0.0, 1.5), &Vec3::zeros(), 0.0, 0.0);
        assert!(w.in_hole);
        w.step(
            1e-3,
            &Vec3::new(-0.00305, 0.0, 1.5),
            &Vec3::zeros(),
            0.0,
            1.0,
        );
        assert_eq!(w.phase, ScrewPhase::Threaded);
        let tau = std::f64::consts::TAU;
        w.step(
            1e-3,
            &Vec3::new(-0.0031, 0.0, 1.5),
            &Vec3::zeros(),
            2.0 * tau,
            1.0,
        );
        assert!((w.advance - 0.005).abs() < 1e-12);
        let c = w.step(
            1e-3,
            &Vec3::new(-0.0031, 0.0, 1.5),
            &Vec3::zeros(),
            4.8 * tau,
            0.0,
        );
        assert!((c.shaft_torque).abs() < 1e-3);
        let c = w.step(
            1e-3,
            &Vec3::new(-0.0031, 0.0, 1.5),
            &Vec3::zeros(),
            4.8 * tau + 0.15,
            0.0,
        );
        assert!((c.shaft_torque - 0.45).abs() < 1e-9);
        assert!(w.seated);
        // Pulling back past the socket depth leaves the screw in the wall.
        w.step(
            1e-3,
            &Vec3::new(0.0, 0.0, 1.5),
            &Vec3::zeros(),
            4.8 * tau,
            0.0,
        );
        assert!(w.screwed_in());
    }
}
