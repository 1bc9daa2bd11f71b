//! The hole-search environment: one mission of the simulator in which an agent commands, every
//! control period of Search Pattern, the TCP's lateral reference velocity in the plate's frame
//! (the onboard software's external search velocity, `Autopilot::set_search_velocity`); approach,
//! contact, the hole test, screwing and detaching stay the onboard software's. `aeroscrew.gym`
//! wraps [`HoleSearch`] as a `gymnasium.Env` and [`HoleSearchVec`] as a `gymnasium.vector.VectorEnv`
//! (N worlds stepped in parallel with rayon, NumPy arrays in and out). docs/gymnasium.md is the
//! environment's card: what every observation, reward and end means.
//!
//! The reward and the episode's end come from the simulator's truth (is the screw in the wall?),
//! privileged information the onboard software never has; the observation is only what the
//! onboard software knows.

use aeroscrew_onboard::MissionState;
use aeroscrew_onboard::math::v3;
use aeroscrew_onboard::mission::fsm::Reason;
use aeroscrew_sim::campaign::flight_seed;
use aeroscrew_sim::flight::Flight;
use aeroscrew_sim::{FlightSpec, SimConfig};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray2};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;
use std::path::PathBuf;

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
    fn parse(s: &str) -> PyResult<Self> {
        match s {
            "agent" => Ok(Self::Agent),
            "builtin" => Ok(Self::Builtin),
            _ => Err(PyValueError::new_err(format!(
                "`search` must be \"agent\" (the action commands the search velocity) or \
                 \"builtin\" (the onboard software's own search), got {s:?}"
            ))),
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
    world: aeroscrew_sim::randomize::WorldDraw,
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

/// The configuration of the episodes: the file or dict, the prior, the true hole's
/// distribution and the randomized world, as `aeroscrew.fly` takes them.
struct EnvConfig<'a> {
    path: Option<PathBuf>,
    json: Option<&'a str>,
    prior: Option<&'a str>,
    hole_dist: Option<&'a str>,
    randomize_path: Option<PathBuf>,
    randomize_json: Option<&'a str>,
}

fn config(c: EnvConfig<'_>) -> PyResult<SimConfig> {
    super::config_of(
        c.path,
        c.json,
        super::Overrides {
            prior: c.prior,
            hole_dist: c.hole_dist,
            randomize_path: c.randomize_path,
            randomize_json: c.randomize_json,
            ..Default::default()
        },
    )
}

/// The hole prior the episodes' holes are drawn from: (kind, radius m, sigma m).
fn prior_tuple(cfg: &SimConfig) -> (&'static str, f64, f64) {
    use aeroscrew_onboard::mission::PriorKind;
    let p = cfg.search.prior;
    let kind = match p.kind {
        PriorKind::Uniform => "uniform",
        PriorKind::Gaussian => "gaussian",
    };
    (kind, p.radius, p.sigma)
}

fn check_v_max(v_max: f64) -> PyResult<()> {
    if v_max.is_finite() && v_max > 0.0 && v_max <= aeroscrew_onboard::MAX_SEARCH_VELOCITY {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "`v_max` must be a speed in (0, {}] m/s (the onboard software's bound)",
            aeroscrew_onboard::MAX_SEARCH_VELOCITY
        )))
    }
}

/// The coverage bound of the episodes' world and the true hole's distribution, as a dict:
/// `median_s`, `p90_s` (the bound's search time), `found_within_limit` (the most any search
/// could find within the search time limit), `rate_m2_s` (the fastest coverage); `None` when
/// `[randomize]` draws a wall or screw parameter (each episode then has its own bound).
fn bound_dict<'py>(py: Python<'py>, cfg: &SimConfig) -> PyResult<Option<Bound<'py, PyDict>>> {
    let Some(b) = aeroscrew_sim::campaign::bound_for(cfg) else {
        return Ok(None);
    };
    let d = PyDict::new(py);
    d.set_item("median_s", b.median_s)?;
    d.set_item("p90_s", b.p90_s)?;
    d.set_item("found_within_limit", b.cdf(cfg.mission.search_time_limit_s))?;
    d.set_item("rate_m2_s", b.rate_m2_s)?;
    Ok(Some(d))
}

/// The step's info as the tuple `aeroscrew.gym` makes a dict of: (state, is_success,
/// end_reason, hole_tests, hole_tests_passed, mission_seed, flight_seed, applied_action).
type InfoTuple = (
    &'static str,
    bool,
    &'static str,
    u32,
    u32,
    u64,
    u64,
    [f64; 2],
);

fn info_tuple(i: &Info) -> InfoTuple {
    (
        i.state.as_str(),
        i.is_success,
        i.end_reason,
        i.hole_tests,
        i.hole_tests_passed,
        i.mission_seed,
        i.flight_seed,
        i.applied_action,
    )
}

/// What `HoleSearch.step` returns: (observation, reward, terminated, truncated, info).
type StepTuple<'py> = (Bound<'py, PyArray1<f64>>, f64, bool, bool, InfoTuple);

/// One hole-search episode at a time (the state of `aeroscrew.gym.HoleSearchEnv`).
#[pyclass(module = "aeroscrew._aeroscrew")]
pub struct HoleSearch {
    ep: Episode,
}

#[pymethods]
impl HoleSearch {
    #[new]
    #[pyo3(signature = (v_max, config_path=None, config_json=None, prior=None, hole_dist=None, randomize_path=None, randomize_json=None, search="agent"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        v_max: f64,
        config_path: Option<PathBuf>,
        config_json: Option<String>,
        prior: Option<String>,
        hole_dist: Option<String>,
        randomize_path: Option<PathBuf>,
        randomize_json: Option<String>,
        search: &str,
    ) -> PyResult<Self> {
        check_v_max(v_max)?;
        let search = Search::parse(search)?;
        let cfg = config(EnvConfig {
            path: config_path,
            json: config_json.as_deref(),
            prior: prior.as_deref(),
            hole_dist: hole_dist.as_deref(),
            randomize_path,
            randomize_json: randomize_json.as_deref(),
        })?;
        Ok(Self {
            ep: Episode::new(cfg, v_max, search),
        })
    }

    /// The world parameters the episode of the last reset drew (`[randomize]`), by dotted name.
    #[getter]
    fn world(&self) -> std::collections::BTreeMap<String, f64> {
        self.ep.world.clone()
    }

    /// The hole prior of the episodes: (kind, radius m, sigma m).
    #[getter]
    fn prior(&self) -> (&'static str, f64, f64) {
        prior_tuple(&self.ep.cfg)
    }

    /// Control period, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.ep.dt
    }

    /// The observation space's (low, high).
    #[getter]
    fn bounds(&self) -> ([f64; OBS], [f64; OBS]) {
        self.ep.bounds()
    }

    /// The coverage bound of the episodes' world and prior (`None` with a randomized wall).
    fn coverage_bound<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        bound_dict(py, &self.ep.cfg)
    }

    /// Start the episode of `mission_seed`; returns (observation, info).
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        mission_seed: u64,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, InfoTuple)> {
        let (obs, info) = py
            .detach(|| self.ep.reset(mission_seed))
            .map_err(PyRuntimeError::new_err)?;
        Ok((obs.to_vec().into_pyarray(py), info_tuple(&info)))
    }

    /// One step; returns (observation, reward, terminated, truncated, info).
    fn step<'py>(&mut self, py: Python<'py>, vy: f64, vz: f64) -> PyResult<StepTuple<'py>> {
        let out = py
            .detach(|| self.ep.step([vy, vz]))
            .map_err(PyRuntimeError::new_err)?;
        Ok((
            out.obs.to_vec().into_pyarray(py),
            out.reward,
            out.terminated,
            out.truncated,
            info_tuple(&out.info),
        ))
    }
}

/// N hole-search episodes stepped together in parallel (the state of
/// `aeroscrew.gym.HoleSearchVecEnv`, which decides when and with which seed each one resets).
#[pyclass(module = "aeroscrew._aeroscrew")]
pub struct HoleSearchVec {
    eps: Vec<Episode>,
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

/// The vector form's info, column by column: state (index into `MissionState::ALL`),
/// is_success, end_reason (index into [`END_REASONS`]), hole_tests, hole_tests_passed,
/// mission_seed, flight_seed, applied_action (N, 2).
type VecInfo<'py> = (
    Bound<'py, PyArray1<u8>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<u8>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<u64>>,
    Bound<'py, PyArray2<f64>>,
);

type VecOut<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    VecInfo<'py>,
);

/// One field of every info, as a NumPy array.
fn column<'py, T: numpy::Element>(
    py: Python<'py>,
    infos: &[Info],
    f: impl Fn(&Info) -> T,
) -> Bound<'py, PyArray1<T>> {
    infos.iter().map(f).collect::<Vec<_>>().into_pyarray(py)
}

fn code<T: PartialEq>(all: &[T], x: &T) -> Option<u8> {
    all.iter().position(|a| a == x).map(|i| i as u8)
}

fn vec_info<'py>(py: Python<'py>, infos: &[Info]) -> PyResult<VecInfo<'py>> {
    let applied: Vec<[f64; 2]> = infos.iter().map(|i| i.applied_action).collect();
    let applied = Array2::from_shape_vec((infos.len(), 2), applied.into_iter().flatten().collect())
        .expect("N rows of 2");
    let states = infos
        .iter()
        .map(|i| code(&MissionState::ALL, &i.state).expect("a state of ALL"))
        .collect::<Vec<_>>();
    let reasons = infos
        .iter()
        .map(|i| {
            code(&END_REASONS, &i.end_reason).ok_or_else(|| {
                PyRuntimeError::new_err(format!(
                    "end reason {:?} is not in END_REASONS (a bug: please report it)",
                    i.end_reason
                ))
            })
        })
        .collect::<PyResult<Vec<_>>>()?;
    Ok((
        states.into_pyarray(py),
        column(py, infos, |i| i.is_success),
        reasons.into_pyarray(py),
        column(py, infos, |i| i64::from(i.hole_tests)),
        column(py, infos, |i| i64::from(i.hole_tests_passed)),
        // Mission seeds are drawn below 2^63 (`aeroscrew.gym`); a larger one is refused at reset.
        column(py, infos, |i| i.mission_seed as i64),
        column(py, infos, |i| i.flight_seed),
        applied.into_pyarray(py),
    ))
}

#[pymethods]
impl HoleSearchVec {
    #[new]
    #[pyo3(signature = (n, v_max, config_path=None, config_json=None, prior=None, hole_dist=None, randomize_path=None, randomize_json=None, search="agent"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        n: usize,
        v_max: f64,
        config_path: Option<PathBuf>,
        config_json: Option<String>,
        prior: Option<String>,
        hole_dist: Option<String>,
        randomize_path: Option<PathBuf>,
        randomize_json: Option<String>,
        search: &str,
    ) -> PyResult<Self> {
        if n == 0 {
            return Err(PyValueError::new_err("`num_envs` must be at least 1"));
        }
        check_v_max(v_max)?;
        let search = Search::parse(search)?;
        let cfg = config(EnvConfig {
            path: config_path,
            json: config_json.as_deref(),
            prior: prior.as_deref(),
            hole_dist: hole_dist.as_deref(),
            randomize_path,
            randomize_json: randomize_json.as_deref(),
        })?;
        let ep = Episode::new(cfg, v_max, search);
        Ok(Self { eps: vec![ep; n] })
    }

    /// Reset episode i to mission seed `seeds[i]` where it is given (the others keep their
    /// episode and last observation); returns the observations (N, 9) and the infos of all.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Vec<Option<u64>>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, VecInfo<'py>)> {
        self.check_len(seeds.len(), "seeds")?;
        check_seeds(&seeds)?;
        let outs: Result<Vec<([f64; OBS], Info)>, String> = py.detach(|| {
            self.eps
                .par_iter_mut()
                .zip(seeds)
                .map(|(e, s)| match s {
                    Some(s) => e.reset(s),
                    None => Ok((e.last_obs(), e.info)),
                })
                .collect()
        });
        let outs = outs.map_err(PyRuntimeError::new_err)?;
        let infos: Vec<Info> = outs.iter().map(|o| o.1).collect();
        let obs = array(outs.into_iter().map(|o| o.0).collect());
        Ok((obs.into_pyarray(py), vec_info(py, &infos)?))
    }

    /// Step every episode with its row of `actions` (shape (N, 2)), except those given a mission
    /// seed in `resets`, which start the episode of that seed instead (reward 0, neither
    /// terminated nor truncated: Gymnasium's `AutoresetMode.NEXT_STEP`); returns observations
    /// (N, 9), rewards, terminated, truncated and the infos.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f64>,
        resets: Vec<Option<u64>>,
    ) -> PyResult<VecOut<'py>> {
        let a = actions.as_array();
        if a.shape() != [self.eps.len(), 2] {
            return Err(PyValueError::new_err(format!(
                "actions of shape {:?}, expected ({}, 2)",
                a.shape(),
                self.eps.len()
            )));
        }
        self.check_len(resets.len(), "resets")?;
        check_seeds(&resets)?;
        let acts: Vec<[f64; 2]> = a.rows().into_iter().map(|r| [r[0], r[1]]).collect();
        let outs: Result<Vec<StepOut>, String> = py.detach(|| {
            self.eps
                .par_iter_mut()
                .zip(acts)
                .zip(resets)
                .map(|((e, act), reset)| match reset {
                    Some(s) => {
                        let (obs, info) = e.reset(s)?;
                        Ok(StepOut {
                            obs,
                            reward: 0.0,
                            terminated: false,
                            truncated: false,
                            info,
                        })
                    }
                    None => e.step(act),
                })
                .collect()
        });
        let outs = outs.map_err(PyRuntimeError::new_err)?;
        let rewards: Vec<f64> = outs.iter().map(|o| o.reward).collect();
        let term: Vec<bool> = outs.iter().map(|o| o.terminated).collect();
        let trunc: Vec<bool> = outs.iter().map(|o| o.truncated).collect();
        let infos: Vec<Info> = outs.iter().map(|o| o.info).collect();
        let obs = array(outs.into_iter().map(|o| o.obs).collect());
        Ok((
            obs.into_pyarray(py),
            rewards.into_pyarray(py),
            term.into_pyarray(py),
            trunc.into_pyarray(py),
            vec_info(py, &infos)?,
        ))
    }

    /// The hole prior of the episodes: (kind, radius m, sigma m).
    #[getter]
    fn prior(&self) -> (&'static str, f64, f64) {
        prior_tuple(&self.eps[0].cfg)
    }

    /// Control period, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.eps[0].dt
    }

    /// The single observation space's (low, high).
    #[getter]
    fn bounds(&self) -> ([f64; OBS], [f64; OBS]) {
        self.eps[0].bounds()
    }

    /// The coverage bound of the episodes' world and prior (`None` with a randomized wall).
    fn coverage_bound<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        bound_dict(py, &self.eps[0].cfg)
    }

    /// The world parameters the current episode of sub-environment i drew (`[randomize]`), for
    /// each i in `which`.
    fn worlds(&self, which: Vec<usize>) -> Vec<std::collections::BTreeMap<String, f64>> {
        which
            .into_iter()
            .filter_map(|i| self.eps.get(i).map(|e| e.world.clone()))
            .collect()
    }

    /// The names of the randomized world parameters, sorted.
    #[getter]
    fn world_names(&self) -> Vec<String> {
        self.eps[0].cfg.randomize.names()
    }

    /// Number of episodes.
    fn __len__(&self) -> usize {
        self.eps.len()
    }
}

impl HoleSearchVec {
    fn check_len(&self, n: usize, what: &str) -> PyResult<()> {
        if n == self.eps.len() {
            Ok(())
        } else {
            Err(PyValueError::new_err(format!(
                "{n} {what} for {} environments",
                self.eps.len()
            )))
        }
    }
}

/// The vector form reports mission seeds as int64 (as Gymnasium's `SyncVectorEnv` stores a
/// Python int): they must be below 2^63.
fn check_seeds(seeds: &[Option<u64>]) -> PyResult<()> {
    match seeds.iter().flatten().find(|&&s| s > i64::MAX as u64) {
        Some(s) => Err(PyValueError::new_err(format!(
            "mission seed {s} is not below 2^63"
        ))),
        None => Ok(()),
    }
}

fn array(rows: Vec<[f64; OBS]>) -> Array2<f64> {
    let n = rows.len();
    Array2::from_shape_vec((n, OBS), rows.into_iter().flatten().collect())
        .expect("N rows of OBS values")
}

/// Add the environment classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<HoleSearch>()?;
    m.add_class::<HoleSearchVec>()?;
    m.add("OBS_LEN", OBS)?;
    m.add(
        "STATE_NAMES",
        MissionState::ALL.map(MissionState::as_str).to_vec(),
    )?;
    m.add("END_REASONS", END_REASONS.to_vec())?;
    Ok(())
}
