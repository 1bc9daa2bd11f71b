//! The simulated world of `flight::fly` (`aeroscrew_sim::world::World`), stepped from outside so
//! that the benches can time one physics step and snapshot the onboard software mid-mission.
#![allow(dead_code)]

use aeroscrew_onboard::control::allocation::ROTORS;
use aeroscrew_onboard::mission::fsm::MissionEnd;
use aeroscrew_onboard::{Autopilot, Inputs, MissionState, ServoCommand};
use aeroscrew_sim::SimConfig;
pub use aeroscrew_sim::world::World;

/// The world and the onboard software flown together (closed loop), as in `fly`.
#[derive(Clone)]
pub struct Flight {
    pub world: World,
    pub autopilot: Autopilot,
    pub rotor_cmd: [f64; ROTORS],
    pub servo_cmd: ServoCommand,
    /// The mission's end, once the autopilot has reported one.
    pub end: Option<MissionEnd>,
    /// The world steps of the configuration's time limit.
    pub max_steps: u64,
}

impl Flight {
    pub fn new(cfg: &SimConfig, seed: u64, hole: [f64; 2]) -> Self {
        let world = World::new(cfg, seed, hole, cfg.mission.expected_hole);
        let autopilot = Autopilot::new(cfg.onboard_params()).expect("valid default parameters");
        let rotor_cmd = world.rotors.speeds;
        let max_steps = (cfg.sim.time_limit_s / world.dt).ceil() as u64;
        Self {
            world,
            autopilot,
            rotor_cmd,
            servo_cmd: ServoCommand::default(),
            end: None,
            max_steps,
        }
    }

    /// One world step, with the onboard step when one is due; the inputs it was given.
    pub fn step(&mut self) -> Option<Inputs> {
        let inputs = self.world.sense();
        if let Some(inp) = inputs {
            let out = self.autopilot.step(&inp);
            self.rotor_cmd = out.rotor_speeds;
            self.servo_cmd = out.servo;
            self.end = self.end.or(out.end);
        }
        self.world.physics(&self.rotor_cmd, &self.servo_cmd);
        inputs
    }

    /// Step until the mission ends or the time limit, `each` called after every step with the
    /// flight and the inputs the step gave the onboard software.
    pub fn fly_to_end(&mut self, mut each: impl FnMut(&Self, Option<Inputs>)) {
        while self.world.step < self.max_steps && self.end.is_none() {
            let inputs = self.step();
            each(self, inputs);
        }
    }

    /// Fly until `after` s past the first entry into `state` (panics if it never comes).
    pub fn fly_into(&mut self, state: MissionState, after: f64) {
        let mut entered = None;
        loop {
            self.step();
            let t = self.world.t();
            if entered.is_none() && self.autopilot.state() == state {
                entered = Some(t);
            }
            if let Some(t0) = entered
                && t - t0 >= after
            {
                return;
            }
            assert!(t < 120.0, "never reached {state:?}");
        }
    }
}

/// A flight snapshot mid-search (in contact, the search pattern running) with the next
/// `seconds` of onboard inputs recorded, and the rotor commands the autopilot returned for them.
pub struct MidSearch {
    pub flight: Flight,
    pub inputs: Vec<Inputs>,
    pub rotor_cmds: Vec<[f64; ROTORS]>,
}

pub fn mid_search(seconds: f64) -> MidSearch {
    // A hole 2.5 cm from the expected one: the search runs for several seconds. The star
    // (`configs/star.toml`, the default before the coverage search), so that the figures compare
    // with the earlier ones; `step.rs` measures the coverage search on its own.
    let mut cfg = SimConfig::default();
    cfg.search.pattern = aeroscrew_onboard::mission::search::PatternKind::Star;
    mid_search_in(&cfg, [0.025, 0.0], 1.0, seconds)
}

/// As [`mid_search`], with `cfg`, the hole at `hole`, recorded from `after` s into the search.
pub fn mid_search_in(cfg: &SimConfig, hole: [f64; 2], after: f64, seconds: f64) -> MidSearch {
    let mut flight = Flight::new(cfg, 1, hole);
    flight.fly_into(MissionState::SearchPattern, after);
    let snapshot = flight.clone();
    let mut inputs = Vec::new();
    let mut rotor_cmds = Vec::new();
    let steps = (seconds / flight.world.dt).round() as usize;
    let mut left = None;
    for _ in 0..steps {
        if let Some(inp) = flight.step() {
            inputs.push(inp);
        }
        rotor_cmds.push(flight.rotor_cmd);
        if left.is_none() && flight.autopilot.state() != MissionState::SearchPattern {
            left = Some((flight.world.t(), flight.autopilot.state()));
        }
    }
    assert_eq!(
        left, None,
        "the recorded stretch must stay in the search (hole {hole:?}, from {after} s)"
    );
    MidSearch {
        flight: snapshot,
        inputs,
        rotor_cmds,
    }
}

/// Every onboard input of a whole mission, flown closed loop as `aeroscrew fly --seed SEED`
/// flies it (the hole that seed draws), and the autopilot as it was before the first step.
pub struct WholeMission {
    pub start: Autopilot,
    pub inputs: Vec<Inputs>,
    /// Simulated seconds from take-off to the mission's end.
    pub mission_s: f64,
    /// The autopilot after the mission's last step.
    pub last: Autopilot,
}

pub fn whole_mission(cfg: &SimConfig, seed: u64) -> WholeMission {
    whole_mission_at(cfg, seed, aeroscrew_sim::flight::drawn_hole(cfg, seed))
}

/// As [`whole_mission`], with the hole at `hole`.
pub fn whole_mission_at(cfg: &SimConfig, seed: u64, hole: [f64; 2]) -> WholeMission {
    let mut flight = Flight::new(cfg, seed, hole);
    let start = flight.autopilot.clone();
    let mut inputs = Vec::new();
    flight.fly_to_end(|_, inp| inputs.extend(inp));
    WholeMission {
        start,
        inputs,
        mission_s: flight.world.t(),
        last: flight.autopilot,
    }
}
