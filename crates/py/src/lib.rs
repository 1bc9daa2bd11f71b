//! `aeroscrew._aeroscrew`: the Rust side of the `aeroscrew` Python package. The Python modules in
//! `python/aeroscrew` give it its documented signatures; everything here releases the GIL while
//! Rust runs, and the long calls (`fly`, `campaign`) return to Python every 50 ms to let Ctrl-C
//! interrupt them.

use aeroscrew_onboard::mission::HolePrior;
use aeroscrew_sim::campaign::{Scenario, bound_for, flight_seed, flight_spec, summarise};
use aeroscrew_sim::config::ConfigError;
use aeroscrew_sim::randomize::Randomize;
use aeroscrew_sim::records::{
    self, ColumnKind, Shard, ShardInfo, header, header_for, kind, row, summary_json,
};
use aeroscrew_sim::{FlightSpec, SimConfig, fly, setup};
use numpy::IntoPyArray;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{RecvTimeoutError, channel};
use std::time::{Duration, Instant};

mod env;

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Run `f` on a worker thread without the GIL; every 50 ms take the GIL back to run Python's signal
/// handlers (Ctrl-C raises KeyboardInterrupt here). On an exception `cancel` is set so that `f`
/// can stop early, and the exception is raised at once.
fn interruptible<T: Send + 'static>(
    py: Python<'_>,
    cancel: Arc<AtomicBool>,
    f: impl FnOnce() -> T + Send + 'static,
) -> PyResult<T> {
    let (tx, rx) = channel();
    std::thread::Builder::new()
        .name("aeroscrew".into())
        .spawn(move || {
            let _ = tx.send(f());
        })
        .map_err(|e| PyRuntimeError::new_err(format!("cannot start a thread: {e}")))?;
    let mut rx = rx;
    loop {
        let (r, got) = py.detach(move || {
            let got = rx.recv_timeout(Duration::from_millis(50));
            (rx, got)
        });
        rx = r;
        match got {
            Ok(v) => return Ok(v),
            Err(RecvTimeoutError::Timeout) => {
                if let Err(e) = py.check_signals() {
                    cancel.store(true, Ordering::Relaxed);
                    return Err(e);
                }
            }
            Err(RecvTimeoutError::Disconnected) => {
                return Err(PyRuntimeError::new_err(
                    "the simulation thread ended without a result (a bug: please report it)",
                ));
            }
        }
    }
}

/// The hole prior written as the command line's `--prior` takes it (`uniform:R`, `gaussian:SIGMA`),
/// parsed by the same parser; a wrong one is refused with its message.
fn prior_of(text: Option<&str>) -> PyResult<Option<HolePrior>> {
    text.map(|t| {
        HolePrior::parse(t)
            .map_err(|e| value_error(format!("invalid value '{t}' for `prior`: {e}")))
    })
    .transpose()
}

/// What a caller gives besides the configuration file or dict: the overrides of the command
/// line's `--expected`, `--prior`, `--hole-dist` and `--randomize`.
#[derive(Default)]
struct Overrides<'a> {
    expected: Option<[f64; 2]>,
    prior: Option<&'a str>,
    hole_dist: Option<&'a str>,
    randomize_path: Option<PathBuf>,
    randomize_json: Option<&'a str>,
}

/// The configuration from a TOML file or from JSON of the TOML's tables, with the overrides
/// (`prior` replaces `[search.prior]` and `hole_dist` `[world] hole_dist`, as `--prior` and
/// `--hole-dist` do; the randomize file's or dict's entries join `[randomize]`, as
/// `--randomize` does), validated; errors name the file and the dotted field as the command
/// line does.
fn config_of(path: Option<PathBuf>, json: Option<&str>, o: Overrides<'_>) -> PyResult<SimConfig> {
    let prior = prior_of(o.prior)?;
    let hole_dist = o
        .hole_dist
        .map(|t| {
            HolePrior::parse(t)
                .map_err(|e| value_error(format!("invalid value '{t}' for `hole_dist`: {e}")))
        })
        .transpose()?;
    let mut base = match (path, json) {
        (Some(p), _) => SimConfig::from_file(&p),
        (None, Some(j)) => setup::config_from_json(j, "<config dict>"),
        (None, None) => Ok(SimConfig::default()),
    }
    .map_err(|e: ConfigError| value_error(e))?;
    if let Some(p) = prior {
        // The shape from the argument; the position error stays the configuration's.
        base.search.prior = HolePrior {
            position_sigma: base.search.prior.position_sigma,
            ..p
        };
    }
    if let Some(d) = hole_dist {
        base.world.hole_dist = Some(d);
    }
    let mut cfg = setup::configure(base, o.expected, false).map_err(value_error)?;
    let extra = match (o.randomize_path, o.randomize_json) {
        (Some(p), _) => Some((
            SimConfig::randomize_from_file(&p).map_err(value_error)?,
            p.display().to_string(),
        )),
        (None, Some(j)) => Some((
            serde_json::from_str::<Randomize>(j)
                .map_err(|e| value_error(format!("<randomize dict>: {e}")))?,
            "<randomize dict>".to_string(),
        )),
        (None, None) => None,
    };
    if let Some((r, name)) = extra {
        cfg.randomize = cfg.randomize.merged(&r);
        cfg.check(&name).map_err(value_error)?;
    }
    Ok(cfg)
}

/// Refuse a flight (`i`, seed) whose drawn world cannot be flown, before any flies.
fn check_draws(cfg: &SimConfig, seeds: impl Iterator<Item = (u64, u64)>) -> PyResult<()> {
    if cfg.randomize.is_empty() {
        return Ok(());
    }
    for (i, seed) in seeds {
        cfg.randomize.draw(cfg, seed).map_err(|e| {
            value_error(format!(
                "flight {i} (seed {seed}) draws a world that cannot be flown: {e}; narrow the [randomize] ranges"
            ))
        })?;
    }
    Ok(())
}

fn finite(name: &str, p: Option<[f64; 2]>) -> PyResult<Option<[f64; 2]>> {
    match p {
        Some(v) if !v.iter().all(|x| x.is_finite()) => Err(value_error(format!(
            "`{name}` must be two finite numbers (y, z) in metres"
        ))),
        _ => Ok(p),
    }
}

/// Fly one mission; returns the JSON object `fly --json` prints.
#[pyfunction]
#[pyo3(signature = (seed, hole=None, expected=None, config_path=None, config_json=None, fault=None, prior=None, hole_dist=None, randomize_path=None, randomize_json=None))]
#[allow(clippy::too_many_arguments)]
fn fly_json(
    py: Python<'_>,
    seed: u64,
    hole: Option<[f64; 2]>,
    expected: Option<[f64; 2]>,
    config_path: Option<PathBuf>,
    config_json: Option<String>,
    fault: Option<String>,
    prior: Option<String>,
    hole_dist: Option<String>,
    randomize_path: Option<PathBuf>,
    randomize_json: Option<String>,
) -> PyResult<String> {
    let hole = finite("hole", hole)?;
    let expected = finite("expected", expected)?;
    let cfg = config_of(
        config_path,
        config_json.as_deref(),
        Overrides {
            expected,
            prior: prior.as_deref(),
            hole_dist: hole_dist.as_deref(),
            randomize_path,
            randomize_json: randomize_json.as_deref(),
        },
    )?;
    setup::check_hole(&cfg, hole).map_err(value_error)?;
    check_draws(&cfg, [(0, seed)].into_iter())?;
    let fault = fault
        .map(|n| setup::fault(&n))
        .transpose()
        .map_err(value_error)?;
    let mut spec = FlightSpec {
        config: cfg,
        seed,
        hole,
        start: None,
        record: false,
    };
    if let Some(f) = fault {
        f.apply(&mut spec);
    }
    interruptible(py, Arc::new(AtomicBool::new(false)), move || {
        records::flight_json(&fly(&spec))
    })
}

fn scenario_of(name: &str) -> PyResult<Scenario> {
    match name {
        "standard" => Ok(Scenario::Standard),
        "corner" => Ok(Scenario::Corner),
        other => Err(value_error(format!(
            "`scenario` is `{other}`; allowed: standard, corner"
        ))),
    }
}

/// Fly a campaign (or one shard of it); returns (summary JSON, rows as strings by column, the
/// shard record's JSON when sharded). Writes flights.csv, summary.json (and shard.json) into
/// `out` when given, as `campaign` does.
#[pyfunction]
#[pyo3(signature = (flights, seed, config_path=None, config_json=None, scenario="standard", threads=None, shard=None, out=None, prior=None, hole_dist=None, randomize_path=None, randomize_json=None))]
#[allow(clippy::too_many_arguments)]
fn campaign_rows<'py>(
    py: Python<'py>,
    flights: u64,
    seed: u64,
    config_path: Option<PathBuf>,
    config_json: Option<String>,
    scenario: &str,
    threads: Option<usize>,
    shard: Option<String>,
    out: Option<PathBuf>,
    prior: Option<String>,
    hole_dist: Option<String>,
    randomize_path: Option<PathBuf>,
    randomize_json: Option<String>,
) -> PyResult<(String, Bound<'py, PyDict>)> {
    if flights == 0 {
        return Err(value_error("`flights` must be at least 1"));
    }
    let scenario = scenario_of(scenario)?;
    let sharded = shard
        .as_deref()
        .map(str::parse::<Shard>)
        .transpose()
        .map_err(value_error)?;
    let cfg = config_of(
        config_path,
        config_json.as_deref(),
        Overrides {
            prior: prior.as_deref(),
            hole_dist: hole_dist.as_deref(),
            randomize_path,
            randomize_json: randomize_json.as_deref(),
            ..Overrides::default()
        },
    )?;
    if scenario == Scenario::Corner && cfg.world.hole_dist.is_some() {
        return Err(value_error(
            "`hole_dist` does not combine with scenario \"corner\", which draws its holes over the whole plate",
        ));
    }
    let part = sharded.unwrap_or(Shard::WHOLE);
    check_draws(
        &cfg,
        part.flights(flights).map(|i| (i, flight_seed(seed, i))),
    )?;
    if threads == Some(0) {
        return Err(value_error(
            "`threads` must be at least 1 (None: all cores)",
        ));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| PyRuntimeError::new_err(format!("cannot start threads: {e}")))?;
    let cancel = Arc::new(AtomicBool::new(false));
    let stop = cancel.clone();
    let cfg2 = cfg.clone();
    let (results, elapsed) = interruptible(py, cancel, move || {
        use rayon::prelude::*;
        let todo: Vec<u64> = part.flights(flights).collect();
        let t0 = Instant::now();
        let res: Vec<Option<(u64, aeroscrew_sim::FlightResult)>> = pool.install(|| {
            todo.par_iter()
                .map(|&i| {
                    (!stop.load(Ordering::Relaxed)).then(|| {
                        let mut r = fly(&flight_spec(&cfg2, scenario, seed, i));
                        // The summary does not read the transitions (as in the CLI).
                        r.transitions = Vec::new();
                        (i, r)
                    })
                })
                .collect()
        });
        (res, t0.elapsed().as_secs_f64())
    })?;
    let results: Vec<(u64, aeroscrew_sim::FlightResult)> = results.into_iter().flatten().collect();
    let (index, results): (Vec<u64>, Vec<aeroscrew_sim::FlightResult>) =
        results.into_iter().unzip();
    let flown = results.len();
    let sim_seconds: f64 = results.iter().map(|r| r.mission_time_s).sum();
    let mut s = summarise(&results);
    // The coverage bound of the configuration, as the CLI's summary reports it.
    if let Some(b) = bound_for(&cfg) {
        s.set_bound(&b);
    }
    if elapsed > 0.0 {
        s.flights_per_second = flown as f64 / elapsed;
        s.realtime_factor = sim_seconds / elapsed;
    }
    let summary = summary_json(&s);
    // Without the GIL: the rows a flight at a time into typed columns and, with `out`, into the
    // CSV file, so that no row is held as text longer than it takes to write it.
    let columns = header_for(&cfg);
    let cols = py
        .detach(|| -> Result<Vec<Column>, String> {
            let mut cols: Vec<Column> = columns.iter().map(|h| Column::new(kind(h))).collect();
            let mut csv = match &out {
                Some(dir) => Some(CsvOut::create(&dir.join("flights.csv"), &columns)?),
                None => None,
            };
            for (i, r) in index.iter().zip(&results) {
                let cells = row(*i, r);
                for ((c, cell), name) in cols.iter_mut().zip(&cells).zip(&columns) {
                    c.push(cell)
                        .map_err(|()| format!("column `{name}`: `{cell}` (a bug)"))?;
                }
                if let Some(w) = csv.as_mut() {
                    w.write(&cells)?;
                }
            }
            if let (Some(dir), Some(w)) = (&out, csv) {
                records::write_atomic(&dir.join("summary.json"), summary.as_bytes()).map_err(
                    |e| format!("cannot write `{}`: {e}", dir.join("summary.json").display()),
                )?;
                if let Some(sh) = sharded {
                    let info = ShardInfo::new(seed, flights, scenario, sh, elapsed, &cfg);
                    let p = dir.join("shard.json");
                    records::write_atomic(&p, info.to_json().as_bytes())
                        .map_err(|e| format!("cannot write `{}`: {e}", p.display()))?;
                }
                w.finish()?;
            }
            Ok(cols)
        })
        .map_err(PyErr::new::<pyo3::exceptions::PyOSError, _>)?;
    drop(results);
    let d = PyDict::new(py);
    for (name, c) in columns.iter().zip(cols) {
        match c {
            Column::Count(v) => d.set_item(name, v.into_pyarray(py))?,
            Column::Number(v) => d.set_item(name, v.into_pyarray(py))?,
            Column::Flag(v) => d.set_item(name, v.into_pyarray(py))?,
            Column::Text(v) => d.set_item(name, PyList::new(py, v)?)?,
        }
    }
    Ok((summary, d))
}

/// One column of the rows: counts as uint64, numbers as float64 (NaN where the CSV cell is
/// empty), flags as bool, text as str; each value parsed from the CSV cell, so equal to it.
enum Column {
    Count(Vec<u64>),
    Number(Vec<f64>),
    Flag(Vec<bool>),
    Text(Vec<String>),
}

impl Column {
    fn new(k: ColumnKind) -> Self {
        match k {
            ColumnKind::Count => Column::Count(Vec::new()),
            ColumnKind::Number => Column::Number(Vec::new()),
            ColumnKind::Flag => Column::Flag(Vec::new()),
            ColumnKind::Text => Column::Text(Vec::new()),
        }
    }

    fn push(&mut self, cell: &str) -> Result<(), ()> {
        match self {
            Column::Count(v) => v.push(cell.parse().map_err(|_| ())?),
            Column::Number(v) if cell.is_empty() => v.push(f64::NAN),
            Column::Number(v) => v.push(cell.parse().map_err(|_| ())?),
            Column::Flag(v) => v.push(cell.parse().map_err(|_| ())?),
            Column::Text(v) => v.push(cell.to_string()),
        }
        Ok(())
    }
}

/// `flights.csv` written a row at a time under a temporary name and renamed at the end (as the
/// CLI writes it: atomically).
struct CsvOut {
    path: PathBuf,
    tmp: PathBuf,
    w: csv::Writer<std::io::BufWriter<std::fs::File>>,
}

impl CsvOut {
    fn create(path: &std::path::Path, columns: &[String]) -> Result<Self, String> {
        let err = |e: &dyn std::fmt::Display| format!("cannot write `{}`: {e}", path.display());
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| err(&e))?;
        }
        let tmp = records::temp_path(path);
        let f = std::fs::File::create(&tmp).map_err(|e| err(&e))?;
        let mut w = csv::Writer::from_writer(std::io::BufWriter::new(f));
        w.write_record(columns).map_err(|e| err(&e))?;
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            w,
        })
    }

    fn write(&mut self, cells: &[String]) -> Result<(), String> {
        self.w
            .write_record(cells)
            .map_err(|e| format!("cannot write `{}`: {e}", self.path.display()))
    }

    fn finish(self) -> Result<(), String> {
        let err =
            |e: &dyn std::fmt::Display| format!("cannot write `{}`: {e}", self.path.display());
        let done = (|| {
            let buf = self
                .w
                .into_inner()
                .map_err(|e| err(&e.error().to_string()))?;
            let f = buf.into_inner().map_err(|e| err(e.error()))?;
            f.sync_all().map_err(|e| err(&e))?;
            std::fs::rename(&self.tmp, &self.path).map_err(|e| err(&e))
        })();
        if done.is_err() {
            let _ = std::fs::remove_file(&self.tmp);
        }
        done
    }
}

/// Join shard directories into `out` (flights.csv, summary.json); returns the summary's JSON.
#[pyfunction]
fn merge_dirs(py: Python<'_>, dirs: Vec<PathBuf>, out: PathBuf) -> PyResult<String> {
    py.detach(|| records::merge(&dirs, &out))
        .map(|s| summary_json(&s))
        .map_err(value_error)
}

/// The names of the fault catalogue.
#[pyfunction]
fn fault_names() -> Vec<&'static str> {
    aeroscrew_sim::faults::names()
}

/// The Rust extension of the `aeroscrew` package.
#[pymodule]
fn _aeroscrew(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(fly_json, m)?)?;
    m.add_function(wrap_pyfunction!(campaign_rows, m)?)?;
    m.add_function(wrap_pyfunction!(merge_dirs, m)?)?;
    m.add_function(wrap_pyfunction!(fault_names, m)?)?;
    m.add("CSV_COLUMNS", header())?;
    env::register(m)?;
    Ok(())
}
