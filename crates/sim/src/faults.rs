//! The fault catalogue: what can go wrong on a real vehicle pushing a screw into a wall, each with
//! the behaviour the mission must show. Faults are injected through the scenario config (the
//! `[faults]` table, the wall and screw tables), so any of them can also be set by hand.

use crate::config::SimConfig;
use crate::flight::FlightSpec;

/// When a transient fault starts, s: during the contact phase of a default mission (contact is
/// made at about 4.5 s and the search starts at about 5.5 s).
pub const FAULT_TIME_S: f64 = 8.0;

/// What a fault must lead to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Expected {
    /// The mission recovers; with a findable hole it succeeds.
    Recovers,
    /// The mission detaches, returns home and ends `aborted` with this reason.
    Aborts(&'static str),
}

/// One fault.
#[derive(Clone, Copy, Debug)]
pub struct Fault {
    /// Name on the command line.
    pub name: &'static str,
    /// What it is.
    pub description: &'static str,
    /// Defined behaviour.
    pub expected: Expected,
    apply: fn(&mut FlightSpec),
}

impl Fault {
    /// Inject the fault into a flight.
    pub fn apply(&self, spec: &mut FlightSpec) {
        (self.apply)(spec)
    }
}

fn cfg(spec: &mut FlightSpec) -> &mut SimConfig {
    &mut spec.config
}

/// Every fault of the catalogue.
pub const CATALOGUE: [Fault; 14] = [
    Fault {
        name: "mocap_gap_0.1s",
        description: "motion capture silent for 0.1 s during contact",
        expected: Expected::Recovers,
        apply: |s| cfg(s).faults.mocap_gaps = vec![[FAULT_TIME_S, 0.1]],
    },
    Fault {
        name: "mocap_gap_0.5s",
        description: "motion capture silent for 0.5 s during contact",
        expected: Expected::Recovers,
        apply: |s| cfg(s).faults.mocap_gaps = vec![[FAULT_TIME_S, 0.5]],
    },
    Fault {
        name: "mocap_gap_2s",
        description: "motion capture silent for 2 s during contact: beyond the 1 s estimator timeout",
        expected: Expected::Aborts("estimator_lost"),
        apply: |s| cfg(s).faults.mocap_gaps = vec![[FAULT_TIME_S, 2.0]],
    },
    Fault {
        name: "mocap_loss_10pct",
        description: "10 % of motion-capture poses lost at random",
        expected: Expected::Recovers,
        apply: |s| cfg(s).faults.mocap_packet_loss = 0.1,
    },
    Fault {
        name: "imu_noise_x3",
        description: "IMU noise three times the default",
        expected: Expected::Recovers,
        apply: |s| cfg(s).faults.imu_noise_scale = Some(3.0),
    },
    Fault {
        name: "accel_bias_step",
        description: "accelerometer bias steps by (0.3, -0.2, 0.2) m/s^2 during contact",
        expected: Expected::Recovers,
        apply: |s| cfg(s).faults.accel_bias_step = Some([FAULT_TIME_S, 0.3, -0.2, 0.2]),
    },
    Fault {
        name: "gust",
        description: "a 1.5 s raised-cosine gust peaking at (2, 3, -2) N during contact",
        expected: Expected::Recovers,
        apply: |s| cfg(s).faults.gust = Some([FAULT_TIME_S, 1.5, 2.0, 3.0, -2.0]),
    },
    Fault {
        name: "steady_wind",
        description: "a steady wind force of (1.5, 1.0, 0) N on the body",
        expected: Expected::Recovers,
        apply: |s| cfg(s).faults.wind = [1.5, 1.0, 0.0],
    },
    Fault {
        name: "wall_nearer_1cm",
        description: "the wall 1 cm nearer than the mission believes",
        expected: Expected::Recovers,
        apply: |s| cfg(s).wall.x = 0.01,
    },
    Fault {
        name: "wall_farther_1cm",
        description: "the wall 1 cm farther than the mission believes",
        expected: Expected::Recovers,
        apply: |s| cfg(s).wall.x = -0.01,
    },
    Fault {
        name: "wall_tilted_3deg",
        // The mission believes the wall flat. It measures the plate's tilt while sliding and
        // turns the screw onto it only up to `calibration.plate_tilt_max_deg`, 3 deg: at this
        // tilt the fit's noise decides, and mostly the screw stays level. 3 deg against the hole
        // is inside the thread's 3.6 deg tolerance, so the thread engages, but the tool bent by
        // the 2.3 deg beyond the socket's play loads the flanks until the servo stalls.
        description: "the wall tilted by 3 deg about the vertical: the level screw axis binds",
        expected: Expected::Aborts("jammed"),
        apply: |s| cfg(s).wall.tilt_deg = [3.0, 0.0],
    },
    Fault {
        name: "hole_outside_pattern",
        description: "the true hole 6 cm from the expected position, outside the search pattern",
        expected: Expected::Aborts("search_timeout"),
        apply: |s| {
            let e = s.config.mission.expected_hole;
            s.hole = Some([e[0] + 0.06, e[1]]);
        },
    },
    Fault {
        name: "screw_jam",
        description: "the screw cross-threads and jams half-way: the torque rises before the head seats",
        expected: Expected::Aborts("jammed"),
        apply: |s| cfg(s).screw.jam_at = Some(0.5),
    },
    Fault {
        name: "rotor_80pct",
        description: "rotor 0 gives 80 % of its thrust",
        expected: Expected::Recovers,
        apply: |s| cfg(s).faults.rotor_thrust_scale = Some([0.8, 1.0, 1.0, 1.0, 1.0, 1.0]),
    },
];

/// The fault called `name`.
pub fn by_name(name: &str) -> Option<&'static Fault> {
    CATALOGUE.iter().find(|f| f.name == name)
}

/// All names, for error messages.
pub fn names() -> Vec<&'static str> {
    CATALOGUE.iter().map(|f| f.name).collect()
}
