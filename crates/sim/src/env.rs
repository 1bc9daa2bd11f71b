//! The hole-search episode of the Gymnasium environment (`aeroscrew.gym`, crates/py): one mission
//! of the simulator in which an agent commands, every control period of Search Pattern, the
//! TCP's lateral reference velocity in the plate's frame (the onboard software's external search
//! velocity, `Autopilot::set_search_velocity`); approach, contact, the hole test, screwing and
//! detaching stay the onboard software's. [`Episode`] is one episode; [`VecEpisodes`] steps N of
//! them in parallel with rayon (the core of `HoleSearchVecEnv`). The Python bindings are a thin
//! wrapper around these; `cargo bench -p aeroscrew-sim --bench env` times the vector step.
//! docs/gymnasium.md is the environment's card: what every observation, reward and end means.
//!
//! The reward and the episode's end come from the simulator's truth (is the screw in the wall?),
//! privileged information the onboard software never has; the observation is only what the
//! onboard software knows.

use crate::campaign::flight_seed;
use crate::flight::Flight;
use crate::{FlightSpec, SimConfig};
use aeroscrew_onboard::MissionState;
use aeroscrew_onboard::math::v3;
use aeroscrew_onboard::mission::fsm::Reason;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

/// Length of an observation: estimated TCP y, z in H (m); their rates (m/s); estimated contact
/// force in W (x, y, z, N); alpha_h; time in the search (s).
pub const OBS: usize = 9;

/// Missions tried at a reset before giving up on reaching Search Pattern (a hole found at first
/// contact skips the search; with the default prior that is rare).
const RESET_TRIES: u64 = 64;

/// Who commands the search velocity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Search {
    /// The agent's action, every control period of Search Pattern.
    Agent,
    /// The onboard software's own search (`search.pattern`); the action is ignored.
    Builtin,
}

impl Search {
    /// `"agent"` or `"builtin"`; anything else is refused with what each means.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "agent" => Ok(Self::Agent),
            "builtin" => Ok(Self::Builtin),
            _ => Err(format!(
                "`search` must be \"agent\" (the action commands the search velocity) or \
                 \"builtin\" (the onboard software's own search), got {s:?}"
            )),
        }
    }
}

/// How a step left the episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum End {
    /// Not over: the search goes on.
    Running,
    /// The screw is fully in the wall, released by the tool (the true outcome).
    ScrewedIn,
    /// The mission can no longer put the screw in: it aborted, crashed, or the screwing ended
    /// without the screw in.
    Failed,
    /// A time limit: the search's (`mission.search_time_limit_s`) or the simulator's mission
    /// time limit (`sim.time_limit_s`).
    Truncated,
}

/// The `info` of one reset or step; every reset and step carries every field.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Info {
    /// Mission state after the step.
    pub state: MissionState,
    /// The screw is fully in the wall (only ever at the episode's last step; simulator truth).
    pub is_success: bool,
    /// Why the episode ended: the onboard transition's reason (`search_timeout`, `tightened`,
    /// `jammed`, `screwing_timeout`, `contact_lost_repeatedly`, `estimator_lost`), `crashed` or
    /// `mission_time_limit`; empty while it goes on.
    pub end_reason: &'static str,
    /// Hole tests started since the reset.
    pub hole_tests: u32,
    /// Hole tests passed since the reset (screwing started; where there was no hole, the
    /// onboard software finds out while screwing and resumes the search).
    pub hole_tests_passed: u32,
    /// The seed the reset was given.
    pub mission_seed: u64,
    /// The seed of the simulated flight (`aeroscrew fly --seed` flies the same world).
    pub flight_seed: u64,
    /// The lateral reference velocity the onboard software applied in the step's first control
    /// period, over `v_max`, each component clamped to [-1, 1] (the built-in search's command
    /// in `search="builtin"`).
    pub applied_action: [f64; 2],
}

impl Info {
    /// The info of an episode's first step in Search Pattern.
    fn start(mission_seed: u64, flight_seed: u64) -> Self {
        Self {
            state: MissionState::SearchPattern,
            is_success: false,
            end_reason: "",
            hole_tests: 0,
            hole_tests_passed: 0,
            mission_seed,
            flight_seed,
            applied_action: [0.0; 2],
        }
    }
}

impl Default for Info {
    /// The info of an episode not started yet (as [`Episode::new`] leaves it).
    fn default() -> Self {
        Self::start(0, 0)
    }
}

/// What one step returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOut {
    /// Observation after the step.
    pub obs: [f64; OBS],
    /// The search time the step spent over the search time limit (capped so that a whole
    /// episode costs at most 1), negated; +1 when the screw went in, -1 when the mission failed.
    pub reward: f64,
    /// The mission ended: the screw is in, or the mission failed.
    pub terminated: bool,
    /// A time limit ended the episode.
    pub truncated: bool,
    /// The step's info.
    pub info: Info,
}

impl Default for StepOut {
    /// A step of an episode not started yet: zeros and the default [`Info`].
    fn default() -> Self {
        Self {
            obs: [0.0; OBS],
            reward: 0.0,
            terminated: false,
            truncated: false,
            info: Info::default(),
        }
    }
}

/// Run the flight for one control period (the onboard step and the physics steps up to the
/// next); false when it ended.
fn run_period(f: &mut Flight) -> bool {
    if !f.tick() {
        return false;
    }
    while !f.control_due() {
        if !f.tick() {
            return false;
        }
    }
    true
}

/// The TCP's lateral reference in H (y, z), m.
fn reference(f: &Flight) -> [f64; 2] {
    let p = f.autopilot().telemetry().p_ht_ref;
    [p.y, p.z]
}

/// One episode: the search of one mission.
#[derive(Clone)]
pub struct Episode {
    cfg: SimConfig,
    v_max: f64,
    search: Search,
    flight: Option<Flight>,
    /// Transitions of the flight already looked at.
    seen: usize,
    dt: f64,
    /// `mission.search_time_limit_s`, s.
    limit: f64,
    /// The screwing has ended (the reason): the screw's fate is known once the tool has let go.
    finishing: Option<&'static str>,
    info: Info,
    obs: [f64; OBS],
    /// The world parameters the episode's mission drew (`[randomize]`), by dotted name.
    world: crate::randomize::WorldDraw,
}

impl Episode {
    /// An episode of `cfg` with the action scaled to `v_max` m/s, the search commanded by
    /// `search`.
    pub fn new(cfg: SimConfig, v_max: f64, search: Search) -> Self {
        let dt = 1.0 / cfg.onboard.rate_hz.0;
        let limit = cfg.mission.search_time_limit_s;
        Self {
            cfg,
            v_max,
            search,
            flight: None,
            seen: 0,
            dt,
            limit,
            finishing: None,
            info: Info::start(0, 0),
            obs: [0.0; OBS],
            world: Default::default(),
        }
    }

    /// The configuration of the episodes.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// Control period, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The world parameters the episode of the last reset drew (`[randomize]`), by dotted name.
    pub fn world(&self) -> &crate::randomize::WorldDraw {
        &self.world
    }

    /// The info of the last reset or step.
    pub fn info(&self) -> Info {
        self.info
    }

    /// The observation space's bounds (low, high), derived in docs/gymnasium.md: the estimates
    /// (TCP position and rate, contact force) have no finite bound; alpha_h of Eq. (21) is a
    /// weighted mean of two indicators clamped to [-1, 1]; the search time stops growing at the
    /// limit, except through a hole test that started just before it (at most
    /// `mission.hole_test_limit_s`), plus the two control periods in which the guards see it.
    pub fn bounds(&self) -> ([f64; OBS], [f64; OBS]) {
        let mut low = [f64::NEG_INFINITY; OBS];
        let mut high = [f64::INFINITY; OBS];
        (low[7], high[7]) = (-1.0, 1.0);
        (low[8], high[8]) = (
            0.0,
            self.limit + self.cfg.mission.hole_test_limit_s + 2.0 * self.dt,
        );
        (low, high)
    }

    /// Start the episode of `mission_seed`: a mission flown by the onboard software up to its
    /// first control period in Search Pattern (the flight seeds `flight_seed(mission_seed, k)`,
    /// k = 0, 1, ..., until one gets there).
    pub fn reset(&mut self, mission_seed: u64) -> Result<([f64; OBS], Info), String> {
        self.flight = None;
        for k in 0..RESET_TRIES {
            let seed = flight_seed(mission_seed, k);
            let spec = FlightSpec {
                config: self.cfg.clone(),
                seed,
                hole: None,
                start: None,
                record: false,
            };
            let mut f = Flight::new(&spec).map_err(|r| r.reason.unwrap_or_default())?;
            while run_period(&mut f) {
                if f.state() == MissionState::SearchPattern {
                    self.seen = f.transitions().len();
                    self.finishing = None;
                    self.info = Info::start(mission_seed, seed);
                    self.world = f.drawn_world().clone();
                    self.flight = Some(f);
                    self.obs = self.observe();
                    return Ok((self.obs, self.info));
                }
            }
        }
        Err(format!(
            "no mission of seed {mission_seed} reached Search Pattern in {RESET_TRIES} tries"
        ))
    }

    /// What the onboard software knows, as the observation (a non-finite estimate, which the
    /// onboard software treats as no estimate, reads 0).
    fn observe(&self) -> [f64; OBS] {
        let Some(f) = &self.flight else {
            return self.obs;
        };
        let a = f.autopilot();
        let tel = a.telemetry();
        let ekf = a.ekf();
        let p_bt = v3(a.params().vehicle.p_bt);
        let v_t = ekf.velocity() + ekf.rotation() * ekf.angular_velocity().cross(&p_bt);
        let o = [
            tel.p_ht.y,
            tel.p_ht.z,
            v_t.y,
            v_t.z,
            tel.f_contact_w.x,
            tel.f_contact_w.y,
            tel.f_contact_w.z,
            tel.hole.confidence,
            a.search_time(),
        ];
        o.map(|x| if x.is_finite() { x } else { 0.0 })
    }

    /// The last observation (of the last reset or step).
    pub fn last_obs(&self) -> [f64; OBS] {
        self.obs
    }

    /// The search time `t` counted against the limit: a whole episode costs at most 1.
    fn cost(&self, t: f64) -> f64 {
        t.clamp(0.0, self.limit) / self.limit
    }

    /// Command the search velocity `action` (each component in [-1, 1] of `v_max`; clamped, NaN
    /// taken as 0; ignored with the built-in search) for the next control period and run until
    /// the agent is asked again (the next period of Search Pattern) or the episode ends.
    pub fn step(&mut self, action: [f64; 2]) -> Result<StepOut, String> {
        let (dt, v_max) = (self.dt, self.v_max);
        let Some(f) = self.flight.as_mut() else {
            return Err("the episode is over: call reset()".into());
        };
        if self.search == Search::Agent {
            let v = action.map(|a| {
                if a.is_finite() {
                    a.clamp(-1.0, 1.0) * v_max
                } else {
                    0.0
                }
            });
            f.autopilot_mut().set_search_velocity(Some(v));
        }
        let t0 = f.autopilot().search_time();
        let p0 = reference(f);
        let mut applied = None;
        let (mut end, mut reason) = (End::Running, "");
        while end == End::Running {
            let alive = run_period(f);
            if applied.is_none() {
                let p1 = reference(f);
                applied = Some([0, 1].map(|k| {
                    let a = (p1[k] - p0[k]) / (dt * v_max);
                    if a.is_finite() {
                        a.clamp(-1.0, 1.0)
                    } else {
                        0.0
                    }
                }));
            }
            for tr in &f.transitions()[self.seen..] {
                if end != End::Running {
                    break;
                }
                if tr.to == MissionState::HoleTest.as_str() {
                    self.info.hole_tests += 1;
                } else if tr.to == MissionState::Screwing.as_str() {
                    self.info.hole_tests_passed += 1;
                }
                if tr.to == MissionState::Detaching.as_str() && self.finishing.is_none() {
                    if tr.reason == Reason::SearchTimeout.as_str() {
                        (end, reason) = (End::Truncated, tr.reason);
                    } else if tr.from == MissionState::Screwing.as_str() {
                        // Tightened, jammed, out of time or aborted while screwing: the screw's
                        // fate shows once the tool has let go of it.
                        self.finishing = Some(tr.reason);
                    } else {
                        (end, reason) = (End::Failed, tr.reason);
                    }
                } else if let Some(why) = self.finishing
                    && tr.from == MissionState::Detaching.as_str()
                {
                    // Detached: the tool is off the screw (or gave up pulling).
                    let ok = f.world().wall.screwed_in();
                    (end, reason) = (if ok { End::ScrewedIn } else { End::Failed }, why);
                }
            }
            self.seen = f.transitions().len();
            if end == End::Running
                && let Some(why) = self.finishing
                && f.world().wall.screwed_in()
            {
                (end, reason) = (End::ScrewedIn, why);
            }
            if end == End::Running && !alive {
                (end, reason) = if f.crash().is_some() {
                    (End::Failed, "crashed")
                } else {
                    (End::Truncated, "mission_time_limit")
                };
            }
            if self.finishing.is_none() && f.state() == MissionState::SearchPattern {
                break;
            }
        }
        let t1 = f.autopilot().search_time();
        let state = f.state();
        let bonus = match end {
            End::ScrewedIn => 1.0,
            End::Failed => -1.0,
            End::Running | End::Truncated => 0.0,
        };
        let reward = bonus - (self.cost(t1) - self.cost(t0));
        self.obs = self.observe();
        self.info.state = state;
        self.info.is_success = end == End::ScrewedIn;
        self.info.end_reason = reason;
        self.info.applied_action = applied.unwrap_or([0.0; 2]);
        if end != End::Running {
            self.flight = None;
        }
        Ok(StepOut {
            obs: self.obs,
            reward,
            terminated: matches!(end, End::ScrewedIn | End::Failed),
            truncated: end == End::Truncated,
            info: self.info,
        })
    }
}

/// Every `end_reason` an episode can have, in the order of the codes the vector form returns
/// (`aeroscrew._aeroscrew.END_REASONS`): none, the onboard reasons of a transition to
/// Detaching, and the simulator's two.
pub const END_REASONS: [&str; 9] = [
    "",
    "tightened",
    "jammed",
    "screwing_timeout",
    "estimator_lost",
    "contact_lost_repeatedly",
    "search_timeout",
    "crashed",
    "mission_time_limit",
];

/// N episodes stepped together in parallel with rayon: the core of `HoleSearchVecEnv`, which
/// decides when and with which seed each one resets.
#[derive(Clone)]
pub struct VecEpisodes {
    eps: Vec<Episode>,
}

impl VecEpisodes {
    /// `n` copies of `ep` (none started: reset every one first).
    pub fn new(ep: Episode, n: usize) -> Self {
        Self { eps: vec![ep; n] }
    }

    /// The episodes.
    pub fn episodes(&self) -> &[Episode] {
        &self.eps
    }

    /// Number of episodes.
    pub fn len(&self) -> usize {
        self.eps.len()
    }

    /// No episodes.
    pub fn is_empty(&self) -> bool {
        self.eps.is_empty()
    }

    /// Reset episode i to mission seed `seeds[i]` where it is given (the others keep their
    /// episode, last observation and info); `out[i]` gets episode i's observation and info.
    /// `seeds` and `out` have one entry per episode.
    pub fn reset(
        &mut self,
        seeds: &[Option<u64>],
        out: &mut [([f64; OBS], Info)],
    ) -> Result<(), String> {
        assert!(seeds.len() == self.eps.len() && out.len() == self.eps.len());
        share(self.eps.iter_mut().zip(seeds).zip(out), |((e, s), o)| {
            *o = match s {
                Some(s) => e.reset(*s)?,
                None => (e.last_obs(), e.info),
            };
            Ok(())
        })
    }

    /// Step episode i with `actions[i]`, except where `resets[i]` gives a mission seed: that
    /// episode starts the episode of that seed instead (reward 0, neither terminated nor
    /// truncated: Gymnasium's `AutoresetMode.NEXT_STEP`). `out[i]` gets episode i's step.
    /// `actions`, `resets` and `out` have one entry per episode.
    pub fn step(
        &mut self,
        actions: &[[f64; 2]],
        resets: &[Option<u64>],
        out: &mut [StepOut],
    ) -> Result<(), String> {
        let n = self.eps.len();
        assert!(actions.len() == n && resets.len() == n && out.len() == n);
        let items = self.eps.iter_mut().zip(actions).zip(resets).zip(out);
        share(items, |(((e, act), reset), o)| {
            *o = match reset {
                Some(s) => {
                    let (obs, info) = e.reset(*s)?;
                    StepOut {
                        obs,
                        reward: 0.0,
                        terminated: false,
                        truncated: false,
                        info,
                    }
                }
                None => e.step(*act)?,
            };
            Ok(())
        })
    }
}

/// Run `f` on every item of `items`, on the calling thread and on (`rayon::current_num_threads()`
/// less one) helpers in rayon's pool, each taking the next item whenever it is free. The caller works
/// rather than waiting for the pool to pick the work up: a vector step called from Python starts
/// at once, while the helpers wake up, and no more threads run than the pool has. The error of
/// the lowest item that failed is returned; no item is started after a failure.
fn share<I>(items: I, f: impl Fn(I::Item) -> Result<(), String> + Sync) -> Result<(), String>
where
    I: Iterator + Send,
    I::Item: Send,
{
    let items = Mutex::new(items.enumerate());
    let failed: Mutex<Option<(usize, String)>> = Mutex::new(None);
    let stop = AtomicBool::new(false);
    let work = || {
        while !stop.load(Ordering::Relaxed) {
            let next = items.lock().unwrap_or_else(|p| p.into_inner()).next();
            let Some((k, item)) = next else { break };
            if let Err(e) = f(item) {
                stop.store(true, Ordering::Relaxed);
                let mut first = failed.lock().unwrap_or_else(|p| p.into_inner());
                if first.as_ref().is_none_or(|(j, _)| k < *j) {
                    *first = Some((k, e));
                }
            }
        }
    };
    let helpers = rayon::current_num_threads().saturating_sub(1);
    rayon::in_place_scope(|s| {
        for _ in 0..helpers {
            s.spawn(|_| work());
        }
        work();
    });
    match failed.into_inner().unwrap_or_else(|p| p.into_inner()) {
        Some((_, e)) => Err(e),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The vector form steps each episode exactly as the episode alone would, resets included,
    /// and reports a stepped-past episode's error.
    #[test]
    fn vec_episodes_equal_single_episodes() {
        let mut cfg = SimConfig::default();
        cfg.mission.search_time_limit_s = 0.2;
        let ep = Episode::new(cfg, 0.05, Search::Agent);
        let n = 3;
        let mut vec = VecEpisodes::new(ep.clone(), n);
        let mut singles = vec![ep; n];
        let seeds: Vec<Option<u64>> = (0..n as u64).map(|i| Some(7 + i)).collect();
        let mut first = vec![Default::default(); n];
        vec.reset(&seeds, &mut first).unwrap();
        for (i, e) in singles.iter_mut().enumerate() {
            assert_eq!(first[i], e.reset(7 + i as u64).unwrap());
        }
        let mut resets = vec![None; n];
        let mut out = vec![StepOut::default(); n];
        let mut ends = 0;
        for t in 0..150 {
            let actions: Vec<[f64; 2]> = (0..n)
                .map(|i| [((t + i) as f64 * 0.37).sin(), ((t * i) as f64 * 0.11).cos()])
                .collect();
            vec.step(&actions, &resets, &mut out).unwrap();
            for i in 0..n {
                let want = match resets[i] {
                    Some(s) => {
                        let (obs, info) = singles[i].reset(s).unwrap();
                        StepOut {
                            obs,
                            info,
                            ..Default::default()
                        }
                    }
                    None => singles[i].step(actions[i]).unwrap(),
                };
                assert_eq!(out[i], want, "episode {i}, step {t}");
                let over = want.terminated || want.truncated;
                ends += usize::from(over);
                resets[i] = over.then_some(100 + t as u64);
            }
        }
        assert!(ends > 0, "no episode ended: the resets were not tested");
        // Stepped on past an episode's end instead of resetting it: that episode's error.
        let mut stepped = Ok(());
        for _ in 0..200 {
            stepped = vec.step(&vec![[0.0; 2]; n], &vec![None; n], &mut out);
            if stepped.is_err() {
                break;
            }
        }
        assert_eq!(stepped, Err("the episode is over: call reset()".into()));
    }
}
