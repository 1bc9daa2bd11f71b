//! The hole-search environment's Python classes: thin wrappers of the simulator's episode core
//! (`aeroscrew_sim::env`: one mission of the simulator in which an agent commands, every control
//! period of Search Pattern, the TCP's lateral reference velocity in the plate's frame; approach,
//! contact, the hole test, screwing and detaching stay the onboard software's). `aeroscrew.gym`
//! wraps [`HoleSearch`] as a `gymnasium.Env` and [`HoleSearchVec`] as a `gymnasium.vector.VectorEnv`
//! (N worlds stepped in parallel with rayon, NumPy arrays in and out). docs/gymnasium.md is the
//! environment's card: what every observation, reward and end means.

use aeroscrew_onboard::MissionState;
use aeroscrew_sim::SimConfig;
use aeroscrew_sim::env::{END_REASONS, Episode, Info, OBS, Search, StepOut, VecEpisodes};
use numpy::ndarray::{Dimension, IntoDimension};
use numpy::{Element, PyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

fn search_of(s: &str) -> PyResult<Search> {
    Search::parse(s).map_err(PyValueError::new_err)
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
        let search = search_of(search)?;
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
        self.ep.world().clone()
    }

    /// The hole prior of the episodes: (kind, radius m, sigma m).
    #[getter]
    fn prior(&self) -> (&'static str, f64, f64) {
        prior_tuple(self.ep.config())
    }

    /// Control period, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.ep.dt()
    }

    /// The observation space's (low, high).
    #[getter]
    fn bounds(&self) -> ([f64; OBS], [f64; OBS]) {
        self.ep.bounds()
    }

    /// The coverage bound of the episodes' world and prior (`None` with a randomized wall).
    fn coverage_bound<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        bound_dict(py, self.ep.config())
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
        Ok((PyArray1::from_slice(py, &obs), info_tuple(&info)))
    }

    /// One step; returns (observation, reward, terminated, truncated, info).
    fn step<'py>(&mut self, py: Python<'py>, vy: f64, vz: f64) -> PyResult<StepTuple<'py>> {
        let out = py
            .detach(|| self.ep.step([vy, vz]))
            .map_err(PyRuntimeError::new_err)?;
        Ok((
            PyArray1::from_slice(py, &out.obs),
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
    eps: VecEpisodes,
    /// The last step's outputs, one per episode (kept to be written in place at the next).
    outs: Vec<StepOut>,
}

/// The vector form's info, column by column: state (index into `MissionState::ALL`),
/// is_success, end_reason (index into [`END_REASONS`]), hole_tests, hole_tests_passed,
/// mission_seed, flight_seed, applied_action (N, 2; float32, as `aeroscrew.gym` reports it).
type VecInfo<'py> = (
    Bound<'py, PyArray1<u8>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<u8>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<u64>>,
    Bound<'py, PyArray2<f32>>,
);

type VecOut<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    VecInfo<'py>,
);

/// A new NumPy array of shape `dims`, its elements (in C order) the values of `vals`, written
/// straight into the array's memory (no Rust vector in between, no copy).
fn filled<'py, T: Element, D: Dimension>(
    py: Python<'py>,
    dims: impl IntoDimension<Dim = D>,
    vals: impl IntoIterator<Item = T>,
) -> Bound<'py, PyArray<T, D>> {
    let dims = dims.into_dimension();
    let len = dims.size();
    // SAFETY: a new C-ordered array of `len` elements that nothing else sees yet; each of them
    // is written once below (the count is checked) before the array is returned. Only plain
    // numbers and bools are stored (no objects), so a panic part-way leaves nothing to drop.
    let a = unsafe { PyArray::<T, D>::new(py, dims, false) };
    let p = a.data();
    let mut k = 0;
    for v in vals {
        assert!(k < len, "more values than the array holds");
        unsafe { p.add(k).write(v) };
        k += 1;
    }
    assert_eq!(k, len, "fewer values than the array holds");
    a
}

/// One field of every info, as a NumPy array.
fn column<'py, T: Element>(
    py: Python<'py>,
    infos: &[&Info],
    f: impl Fn(&Info) -> T,
) -> Bound<'py, PyArray1<T>> {
    filled(py, infos.len(), infos.iter().map(|i| f(i)))
}

fn code<T: PartialEq>(all: &[T], x: &T) -> Option<u8> {
    all.iter().position(|a| a == x).map(|i| i as u8)
}

fn vec_info<'py>(py: Python<'py>, infos: &[&Info]) -> PyResult<VecInfo<'py>> {
    if let Some(i) = infos
        .iter()
        .find(|i| code(&END_REASONS, &i.end_reason).is_none())
    {
        return Err(PyRuntimeError::new_err(format!(
            "end reason {:?} is not in END_REASONS (a bug: please report it)",
            i.end_reason
        )));
    }
    Ok((
        column(py, infos, |i| {
            code(&MissionState::ALL, &i.state).expect("a state of ALL")
        }),
        column(py, infos, |i| i.is_success),
        column(py, infos, |i| {
            code(&END_REASONS, &i.end_reason).expect("checked above")
        }),
        column(py, infos, |i| i64::from(i.hole_tests)),
        column(py, infos, |i| i64::from(i.hole_tests_passed)),
        // Mission seeds are drawn below 2^63 (`aeroscrew.gym`); a larger one is refused at reset.
        column(py, infos, |i| i.mission_seed as i64),
        column(py, infos, |i| i.flight_seed),
        filled(
            py,
            (infos.len(), 2),
            infos
                .iter()
                .flat_map(|i| i.applied_action.map(|a| a as f32)),
        ),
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
        let search = search_of(search)?;
        let cfg = config(EnvConfig {
            path: config_path,
            json: config_json.as_deref(),
            prior: prior.as_deref(),
            hole_dist: hole_dist.as_deref(),
            randomize_path,
            randomize_json: randomize_json.as_deref(),
        })?;
        let ep = Episode::new(cfg, v_max, search);
        Ok(Self {
            eps: VecEpisodes::new(ep, n),
            outs: vec![StepOut::default(); n],
        })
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
        let mut outs = vec![([0.0; OBS], Info::default()); seeds.len()];
        py.detach(|| self.eps.reset(&seeds, &mut outs))
            .map_err(PyRuntimeError::new_err)?;
        let infos: Vec<&Info> = outs.iter().map(|o| &o.1).collect();
        let obs = filled(py, (outs.len(), OBS), outs.iter().flat_map(|o| o.0));
        Ok((obs, vec_info(py, &infos)?))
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
        let n = self.eps.len();
        let a = actions.as_array();
        if a.shape() != [n, 2] {
            return Err(PyValueError::new_err(format!(
                "actions of shape {:?}, expected ({n}, 2)",
                a.shape(),
            )));
        }
        self.check_len(resets.len(), "resets")?;
        check_seeds(&resets)?;
        let acts: Vec<[f64; 2]> = a.rows().into_iter().map(|r| [r[0], r[1]]).collect();
        let (eps, outs) = (&mut self.eps, &mut self.outs);
        py.detach(|| eps.step(&acts, &resets, outs))
            .map_err(PyRuntimeError::new_err)?;
        let outs = &self.outs;
        let infos: Vec<&Info> = outs.iter().map(|o| &o.info).collect();
        Ok((
            filled(py, (n, OBS), outs.iter().flat_map(|o| o.obs)),
            filled(py, n, outs.iter().map(|o| o.reward)),
            filled(py, n, outs.iter().map(|o| o.terminated)),
            filled(py, n, outs.iter().map(|o| o.truncated)),
            vec_info(py, &infos)?,
        ))
    }

    /// The hole prior of the episodes: (kind, radius m, sigma m).
    #[getter]
    fn prior(&self) -> (&'static str, f64, f64) {
        prior_tuple(self.first().config())
    }

    /// Control period, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.first().dt()
    }

    /// The single observation space's (low, high).
    #[getter]
    fn bounds(&self) -> ([f64; OBS], [f64; OBS]) {
        self.first().bounds()
    }

    /// The coverage bound of the episodes' world and prior (`None` with a randomized wall).
    fn coverage_bound<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        bound_dict(py, self.first().config())
    }

    /// The world parameters the current episode of sub-environment i drew (`[randomize]`), for
    /// each i in `which`.
    fn worlds(&self, which: Vec<usize>) -> Vec<std::collections::BTreeMap<String, f64>> {
        which
            .into_iter()
            .filter_map(|i| self.eps.episodes().get(i).map(|e| e.world().clone()))
            .collect()
    }

    /// The names of the randomized world parameters, sorted.
    #[getter]
    fn world_names(&self) -> Vec<String> {
        self.first().config().randomize.names()
    }

    /// Number of episodes.
    fn __len__(&self) -> usize {
        self.eps.len()
    }
}

impl HoleSearchVec {
    fn first(&self) -> &Episode {
        &self.eps.episodes()[0]
    }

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
