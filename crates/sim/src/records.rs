//! What a flight and a campaign leave behind, shared by the command line and the Python package so
//! that both write and read the same bytes: the JSON of one flight, the columns of `flights.csv`,
//! shards of a campaign (`--shard K/N`) and joining them back into what one run gives.

use crate::campaign::{Scenario, Summary, summarise};
use crate::config::SimConfig;
use crate::flight::{FlightResult, Outcome};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The JSON object of one flight, as `fly --json` prints it (one line, keys sorted).
pub fn flight_json(r: &FlightResult) -> String {
    serde_json::to_value(r)
        .expect("a flight result serialises")
        .to_string()
}

/// The first columns of `flights.csv`, in order.
pub const HEADER: [&str; 17] = [
    "flight",
    "seed",
    "hole_offset_y_m",
    "hole_offset_z_m",
    "outcome",
    "reason",
    "search_time_s",
    "mission_time_s",
    "hole_tests",
    "hole_tests_failed",
    "hard_stop_rejections",
    "false_screwing_starts",
    "longest_hole_test_s",
    "peak_torque_nm",
    "contact_force_rms_error_n",
    "yaw_error_after_detach_deg",
    "screwed_in",
];

/// Columns after [`HEADER`]: the onboard estimates against the truth, the contact forces, then
/// the flight's model error (`err_*`, one column per drawn parameter), then
/// [`LAST_COLUMNS`].
pub const FIDELITY_COLUMNS: [&str; 8] = [
    "wrench_error_free_flight_n",
    "contact_force_estimate_error_n",
    "false_contact_detections",
    "false_hole_detections",
    "peak_contact_force_n",
    "first_touch_peak_force_n",
    "approach_time_s",
    "peak_lateral_tip_force_n",
];

/// The last columns: what a summary rebuilt from rows (`--resume`, `merge`) needs beyond the rest.
pub const LAST_COLUMNS: [&str; 1] = ["hole_tests_failed_in_hole"];

/// What a column holds (for typed arrays, e.g. NumPy's).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColumnKind {
    /// An unsigned integer (`flight`, `seed`, counts).
    Count,
    /// A number, empty when not defined (NaN in a typed array).
    Number,
    /// Text (empty when not defined).
    Text,
    /// `true` or `false`.
    Flag,
}

/// The kind of the column `name` of [`header`].
pub fn kind(name: &str) -> ColumnKind {
    match name {
        "outcome" | "reason" => ColumnKind::Text,
        "screwed_in" => ColumnKind::Flag,
        "flight"
        | "seed"
        | "hole_tests"
        | "hole_tests_failed"
        | "hard_stop_rejections"
        | "false_screwing_starts"
        | "false_contact_detections"
        | "false_hole_detections"
        | "hole_tests_failed_in_hole" => ColumnKind::Count,
        _ => ColumnKind::Number,
    }
}

/// The columns of `flights.csv` of an unrandomized campaign, in order.
pub fn header() -> Vec<String> {
    HEADER
        .iter()
        .chain(FIDELITY_COLUMNS.iter())
        .map(|s| s.to_string())
        .chain(crate::truth::ModelError::columns())
        .chain(
            crate::wall::PlateError::columns()
                .iter()
                .map(|s| s.to_string()),
        )
        .chain(LAST_COLUMNS.iter().map(|s| s.to_string()))
        .collect()
}

/// The columns of `flights.csv` for a campaign of `cfg`: [`header`], then one column per
/// randomized world parameter (`[randomize]`), named by its dotted path, sorted; the same as
/// [`header`] without randomization.
pub fn header_for(cfg: &SimConfig) -> Vec<String> {
    let mut h = header();
    h.extend(cfg.randomize.names());
    h
}

fn opt(x: Option<f64>) -> String {
    x.map(|v| v.to_string()).unwrap_or_default()
}

/// The CSV row of flight `i` (deterministic formatting: Rust's shortest round-trip floats, so a
/// row read back gives the same numbers bit for bit): the columns of [`header`], then the drawn
/// world's values in name order (the columns [`header_for`] adds).
pub fn row(i: u64, r: &FlightResult) -> Vec<String> {
    vec![
        i.to_string(),
        r.seed.to_string(),
        r.hole_offset_m[0].to_string(),
        r.hole_offset_m[1].to_string(),
        r.outcome.as_str().to_string(),
        r.reason.clone().unwrap_or_default(),
        opt(r.search_time_s),
        r.mission_time_s.to_string(),
        r.hole_tests.to_string(),
        r.hole_tests_failed.to_string(),
        r.hard_stop_rejections.to_string(),
        r.false_screwing_starts.to_string(),
        r.longest_hole_test_s.to_string(),
        r.peak_screw_torque_nm.to_string(),
        opt(r.contact_force_rms_error_n),
        opt(r.yaw_error_after_detach_deg),
        r.screwed_in.to_string(),
        opt(r.wrench_error_free_flight_n),
        opt(r.contact_force_estimate_error_n),
        r.false_contact_detections.to_string(),
        r.false_hole_detections.to_string(),
        r.peak_contact_force_n.to_string(),
        r.first_touch_peak_force_n.to_string(),
        opt(r.approach_time_s),
        opt(r.peak_lateral_tip_force_n),
    ]
    .into_iter()
    .chain(r.model_error.values().iter().map(|v| v.to_string()))
    .chain(r.plate_error.values().iter().map(|v| v.to_string()))
    .chain([r.hole_tests_failed_in_hole.to_string()])
    .chain(r.world.values().map(|v| v.to_string()))
    .collect()
}

/// A result carrying everything the summary and the robustness report read, rebuilt from a CSV
/// row whose columns after [`header`]'s are the drawn world's `world` (the model error is not
/// rebuilt: neither reads it); `None` when the row does not have those columns or a value does
/// not parse.
pub fn result_from_row(r: &[String], world: &[String]) -> Option<FlightResult> {
    let n = header().len();
    if r.len() != n + world.len() {
        return None;
    }
    let mut drawn = crate::randomize::WorldDraw::new();
    for (name, cell) in world.iter().zip(&r[n..]) {
        drawn.insert(name.clone(), cell.parse::<f64>().ok()?);
    }
    let num = |k: usize| r[k].parse::<f64>().ok();
    let opt_num = |k: usize| -> Option<Option<f64>> {
        if r[k].is_empty() {
            Some(None)
        } else {
            num(k).map(Some)
        }
    };
    let count = |k: usize| r[k].parse::<u32>().ok();
    let outcome = Outcome::ALL.into_iter().find(|o| o.as_str() == r[4])?;
    Some(FlightResult {
        outcome,
        reason: (!r[5].is_empty()).then(|| r[5].clone()),
        screwed_in: r[16].parse().ok()?,
        free_flight_at_end: outcome == Outcome::Success,
        search_time_s: opt_num(6)?,
        mission_time_s: num(7)?,
        hole_tests: count(8)?,
        hole_tests_failed: count(9)?,
        hard_stop_rejections: count(10)?,
        hole_tests_failed_in_hole: count(n - 1)?,
        false_screwing_starts: count(11)?,
        longest_hole_test_s: num(12)?,
        peak_screw_torque_nm: num(13)?,
        contact_force_rms_error_n: opt_num(14)?,
        yaw_error_after_detach_deg: opt_num(15)?,
        wrench_error_free_flight_n: opt_num(17)?,
        contact_force_estimate_error_n: opt_num(18)?,
        false_contact_detections: count(19)?,
        false_hole_detections: count(20)?,
        peak_contact_force_n: num(21)?,
        first_touch_peak_force_n: num(22)?,
        approach_time_s: opt_num(23)?,
        peak_lateral_tip_force_n: opt_num(24)?,
        model_error: Default::default(),
        plate_error: Default::default(),
        world: drawn,
        calibration: None,
        seed: r[1].parse().ok()?,
        hole_offset_m: [num(2)?, num(3)?],
        hole_m: [0.0, 0.0],
        expected_m: [0.0, 0.0],
        transitions: Vec::new(),
        log: None,
    })
}

/// `flights.csv` of an unrandomized campaign: the header and `rows`.
pub fn csv_bytes(rows: &[Vec<String>]) -> Vec<u8> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header()).expect("in-memory csv");
    for r in rows {
        w.write_record(r).expect("in-memory csv");
    }
    w.into_inner().expect("in-memory csv")
}

/// One CSV line without a header (for appending to a partial file).
pub fn csv_line(r: &[String]) -> Vec<u8> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.write_record(r).expect("in-memory csv");
    w.into_inner().expect("in-memory csv")
}

/// The temporary name used for `path` while it is written (beside it, so the rename is atomic).
pub fn temp_path(path: &Path) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(format!(".tmp{}", std::process::id()));
    path.with_file_name(name)
}

/// Write `bytes` to `path` atomically (a temporary file beside it, then a rename), creating the
/// parent directories: an interrupted run never leaves a half-written file under the final name.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = temp_path(path);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// One of `count` deterministic parts of a campaign: flight `i` belongs to shard `i % count`, so
/// every shard gets an even mix of the campaign (the flights' seeds do not depend on sharding).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, `0 <= index < count` (Slurm's `$SLURM_ARRAY_TASK_ID` with `--array=0-(N-1)`).
    pub index: u64,
    /// Number of shards, at least 1.
    pub count: u64,
}

impl Shard {
    /// The whole campaign as one shard.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Whether flight `i` is this shard's.
    pub fn contains(&self, i: u64) -> bool {
        i % self.count == self.index
    }

    /// This shard's flights of a campaign of `flights`.
    pub fn flights(&self, flights: u64) -> impl Iterator<Item = u64> + '_ {
        (self.index..flights).step_by(self.count as usize)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;

    /// `K/N` with `0 <= K < N`.
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || {
            format!("`{s}` is not a shard: expected K/N with whole numbers 0 <= K < N (e.g. 0/4)")
        };
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let index: u64 = k.trim().parse().map_err(|_| bad())?;
        let count: u64 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// `shard.json` beside a shard's `flights.csv`: what `merge` needs to check that shards belong to
/// one campaign and together make all of it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardInfo {
    /// Master seed of the campaign.
    pub seed: u64,
    /// Flights of the whole campaign.
    pub flights: u64,
    /// Experiment.
    pub scenario: Scenario,
    /// This shard.
    pub shard: Shard,
    /// Wall-clock time this shard's flights took, s.
    pub elapsed_s: f64,
    /// The configuration flown (every field), so shards of different configurations are refused.
    pub config: serde_json::Value,
}

impl ShardInfo {
    /// The record of a shard.
    pub fn new(
        seed: u64,
        flights: u64,
        scenario: Scenario,
        shard: Shard,
        elapsed_s: f64,
        config: &SimConfig,
    ) -> Self {
        Self {
            seed,
            flights,
            scenario,
            shard,
            elapsed_s,
            config: serde_json::to_value(config).expect("a config serialises"),
        }
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("shard info serialises")
    }
}

/// The summary as `summary.json` holds it.
pub fn summary_json(s: &Summary) -> String {
    serde_json::to_string_pretty(s).expect("summary serialises")
}

/// Summary of `results` with the wall-clock rates over `elapsed_s`.
pub fn summary_of(results: &[FlightResult], elapsed_s: f64) -> Summary {
    let mut s = summarise(results);
    let sim: f64 = results.iter().map(|r| r.mission_time_s).sum();
    if elapsed_s > 0.0 {
        s.flights_per_second = results.len() as f64 / elapsed_s;
        s.realtime_factor = sim / elapsed_s;
    }
    s
}

/// Open `flights.csv` at `path` for reading its rows, after checking its header is `want`
/// ([`header_for`] the campaign's configuration).
pub fn open_csv(
    path: &Path,
    want: &[String],
) -> Result<csv::StringRecordsIntoIter<std::fs::File>, String> {
    let mut rdr = csv::Reader::from_path(path)
        .map_err(|e| format!("cannot read `{}`: {e}", path.display()))?;
    let found = rdr
        .headers()
        .map_err(|e| format!("`{}`: {e}", path.display()))?
        .clone();
    if found.iter().ne(want.iter().map(String::as_str)) {
        return Err(format!(
            "`{}` does not have the columns of this version's flights.csv",
            path.display()
        ));
    }
    Ok(rdr.into_records())
}

/// Read the `shard.json` of the shard directory `dir`.
fn read_shard_info(dir: &Path) -> Result<ShardInfo, String> {
    let info_path = dir.join("shard.json");
    let text = std::fs::read_to_string(&info_path).map_err(|e| {
        format!(
            "cannot read `{}` ({e}); is `{}` the output of `campaign --shard K/N`?",
            info_path.display(),
            dir.display()
        )
    })?;
    serde_json::from_str(&text).map_err(|e| format!("`{}`: {e}", info_path.display()))
}

/// Join the shard directories `dirs` (each with `flights.csv` and `shard.json` from
/// `campaign --shard K/N`, in any order) into `out/flights.csv` and `out/summary.json`. The CSV
/// is byte for byte the one a single run of the campaign writes, and the summary is too except
/// for the two wall-clock rates, which are over the shards' summed wall-clock time. Refused
/// (nothing written) when the shards are of different campaigns, one is missing or repeated, or
/// a flight is missing, repeated or malformed. The rows stream from the shards' files to the
/// output (flight `i` is the next row of shard `i % N`); only what the summary reads of each
/// flight is kept, as in a campaign.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Summary, String> {
    if dirs.is_empty() {
        return Err("nothing to merge: give the shard directories".into());
    }
    let infos = dirs
        .iter()
        .map(|d| read_shard_info(d))
        .collect::<Result<Vec<_>, _>>()?;
    let first = &infos[0];
    let mut by_index: Vec<Option<&Path>> = vec![None; first.shard.count as usize];
    let mut elapsed = 0.0;
    for (info, d) in infos.iter().zip(dirs) {
        let same = first.seed == info.seed
            && first.flights == info.flights
            && first.scenario == info.scenario
            && first.shard.count == info.shard.count
            && first.config == info.config;
        if !same {
            return Err(format!(
                "`{}` is a shard of another campaign (seed, flights, scenario, shard count or configuration differ from `{}`)",
                d.display(),
                dirs[0].display()
            ));
        }
        let slot = by_index
            .get_mut(info.shard.index as usize)
            .ok_or_else(|| format!("`{}`: shard {} is not valid", d.display(), info.shard))?;
        if slot.is_some() {
            return Err(format!(
                "shard {} is given twice (`{}`)",
                info.shard,
                d.display()
            ));
        }
        *slot = Some(d.as_path());
        elapsed += info.elapsed_s;
    }
    let missing: Vec<String> = (0..first.shard.count)
        .filter(|&k| by_index[k as usize].is_none())
        .map(|k| format!("{k}/{}", first.shard.count))
        .collect();
    if !missing.is_empty() {
        return Err(format!("shards missing: {}", missing.join(", ")));
    }
    let shard_dirs: Vec<&Path> = by_index.into_iter().flatten().collect();
    // The configuration the shards flew: its columns, and the coverage bound the single run
    // reports.
    let cfg = serde_json::from_value::<SimConfig>(first.config.clone()).map_err(|e| {
        format!(
            "`{}`: the shard's configuration cannot be read back: {e}",
            dirs[0].display()
        )
    })?;
    let columns = header_for(&cfg);
    let world = cfg.randomize.names();
    let mut readers = shard_dirs
        .iter()
        .map(|d| open_csv(&d.join("flights.csv"), &columns))
        .collect::<Result<Vec<_>, _>>()?;

    let csv_path = out.join("flights.csv");
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create `{}`: {e}", out.display()))?;
    let tmp = temp_path(&csv_path);
    let written = (|| {
        let file = std::fs::File::create(&tmp)
            .map_err(|e| format!("cannot write `{}`: {e}", csv_path.display()))?;
        let mut w = csv::Writer::from_writer(std::io::BufWriter::new(file));
        let io = |e: csv::Error| format!("cannot write `{}`: {e}", csv_path.display());
        w.write_record(&columns).map_err(io)?;
        let mut results = Vec::new();
        for i in 0..first.flights {
            let k = (i % first.shard.count) as usize;
            let d = shard_dirs[k].display();
            let rec = match readers[k].next() {
                Some(Ok(rec)) => rec,
                Some(Err(e)) => return Err(format!("`{d}`: {e}")),
                None => {
                    return Err(format!(
                        "`{d}`: flight {i} is missing (an interrupted shard? finish it with --resume)"
                    ));
                }
            };
            let r: Vec<String> = rec.iter().map(str::to_string).collect();
            if r.first().map(String::as_str) != Some(i.to_string().as_str()) {
                return Err(format!(
                    "`{d}`: flight {i} is missing or repeated (found flight `{}`)",
                    r.first().map(String::as_str).unwrap_or("")
                ));
            }
            let res = result_from_row(&r, &world)
                .ok_or_else(|| format!("`{d}`: flight {i}: a malformed row"))?;
            w.write_record(&r).map_err(io)?;
            results.push(res);
        }
        for (k, rdr) in readers.iter_mut().enumerate() {
            if rdr.next().is_some() {
                return Err(format!(
                    "`{}` holds more rows than shard {k}/{} of {} flights",
                    shard_dirs[k].display(),
                    first.shard.count,
                    first.flights
                ));
            }
        }
        let file = w
            .into_inner()
            .map_err(|e| format!("cannot write `{}`: {e}", csv_path.display()))?;
        file.into_inner()
            .map_err(|e| format!("cannot write `{}`: {}", csv_path.display(), e.error()))?
            .sync_all()
            .map_err(|e| format!("cannot write `{}`: {e}", csv_path.display()))?;
        Ok(results)
    })();
    let results = match written {
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    let mut summary = summary_of(&results, elapsed);
    // The coverage bound of the configuration the shards flew, as the single run reports it.
    if let Some(b) = crate::campaign::bound_for(&cfg) {
        summary.set_bound(&b);
    }
    let summary_path = out.join("summary.json");
    if let Err(e) = write_atomic(&summary_path, summary_json(&summary).as_bytes()) {
        let _ = std::fs::remove_file(&tmp);
        return Err(format!("cannot write `{}`: {e}", summary_path.display()));
    }
    std::fs::rename(&tmp, &csv_path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        format!("cannot write `{}`: {e}", csv_path.display())
    })?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_flights() {
        let n = 4;
        let mut all: Vec<u64> = (0..n)
            .flat_map(|k| Shard { index: k, count: n }.flights(11).collect::<Vec<_>>())
            .collect();
        all.sort();
        assert_eq!(all, (0..11).collect::<Vec<_>>());
        assert!(Shard { index: 1, count: 4 }.contains(5));
    }

    #[test]
    fn shard_parses_and_refuses() {
        assert_eq!("2/5".parse::<Shard>(), Ok(Shard { index: 2, count: 5 }));
        for bad in ["5/5", "1/0", "x/2", "3", "-1/2", ""] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn a_row_reads_back_to_the_same_row_but_the_model_error() {
        let spec = crate::campaign::flight_spec(&SimConfig::default(), Scenario::Standard, 3, 0);
        // A short flight is enough: the row's fields, not the mission, are under test.
        let mut spec = spec;
        spec.config.sim.time_limit_s = 2.0;
        let r = crate::flight::fly(&spec);
        let a = row(0, &r);
        let b = row(0, &result_from_row(&a, &[]).expect("parses"));
        // Every column the summary reads comes back bit for bit; the model error (`err_*`) is
        // not read back (no summary reads it; resume and merge copy rows verbatim).
        let summary_read = |r: &[String]| -> Vec<String> {
            header()
                .iter()
                .zip(r)
                .filter(|(h, _)| !h.starts_with("err_"))
                .map(|(_, v)| v.clone())
                .collect()
        };
        assert_eq!(summary_read(&a), summary_read(&b));
        assert!(header().iter().any(|h| h.starts_with("err_")));
        assert!(result_from_row(&a[1..], &[]).is_none());
        assert_eq!(a.len(), header().len());
    }
}
