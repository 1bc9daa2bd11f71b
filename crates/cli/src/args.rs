//! Command-line arguments.

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// Autonomous aerial screwing with a fully actuated hexacopter, simulated.
#[derive(Parser, Debug)]
#[command(name = "aeroscrew", version, about)]
pub struct Cli {
    /// What to do (default: fly).
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Fly one mission: approach, contact, hole search, hole test, screwing, detaching, return.
    Fly(FlyArgs),
    /// Fly many independent missions on all cores (the paper's Sec. VI-C experiments at scale).
    Campaign(CampaignArgs),
    /// Draw the simulated counterparts of the paper's Figs. 6-11 as PNG and SVG.
    Figures(FiguresArgs),
    /// Join the directories of `campaign --shard K/N` runs into the files one run writes.
    Merge(MergeArgs),
    /// Fly a randomized campaign and report success, search time, rejected hole tests and
    /// screwing starts outside the hole in bins of each randomized world parameter.
    Robustness(RobustnessArgs),
    /// Fly the onboard software on a PX4 vehicle over ROS 2 (DDS): IMU and motion capture in,
    /// direct motor commands and the screwdriver out.
    Px4(crate::px4_cmds::Px4Args),
    /// The simulator as a stand-in PX4 vehicle on the same wire (DDS and an emulated servo).
    Vehicle(crate::px4_cmds::VehicleArgs),
    /// Print the configuration, every table and field with its value and its doc comment (unit,
    /// source): the defaults as a TOML file to start from, or the reference docs/configuration.md.
    Config(ConfigArgs),
}

/// `config` options.
#[derive(Args, Debug, Clone)]
pub struct ConfigArgs {
    /// The default configuration.
    #[arg(long, conflicts_with = "config", required_unless_present = "config")]
    pub defaults: bool,
    /// The configuration this TOML file gives (checked as `fly --config` checks it).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Print the Markdown reference (docs/configuration.md) instead of TOML.
    #[arg(long)]
    pub markdown: bool,
}

/// Which campaign experiment.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ScenarioKind {
    /// Hole offsets uniform over the 6 cm search pattern (Fig. 11).
    #[default]
    Standard,
    /// Fig. 10: the search starts in a random corner against two hard stops, the hole elsewhere.
    Corner,
}

/// `campaign` options.
#[derive(Args, Debug, Clone)]
pub struct CampaignArgs {
    /// Number of flights (1 to 1000000).
    #[arg(long, default_value_t = 100)]
    pub flights: u64,
    /// Master seed: flight i's seed is derived from it, so the same seed gives the same CSV.
    #[arg(long, default_value_t = 1, value_parser = parse_seed, allow_hyphen_values = true)]
    pub seed: u64,
    /// Output directory for flights.csv and summary.json (default
    /// `runs/campaign-<seed>-<scenario>-<hash of the configuration>`; printed at the end).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Experiment.
    #[arg(long = "scenario", value_enum, default_value_t = ScenarioKind::Standard)]
    pub kind: ScenarioKind,
    /// Worker threads (default: all cores). The results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Continue an interrupted campaign in the same directory without flying finished flights.
    #[arg(long)]
    pub resume: bool,
    /// Run every fault of the fault catalogue (`all`), `--flights` flights each, and print a table.
    #[arg(long, value_name = "all")]
    pub faults: Option<String>,
    /// Fly only shard K of N (flights i with i % N == K, 0 <= K < N) and write `shard.json`
    /// beside the rows, for `aeroscrew merge`; e.g. `--shard $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT`.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<aeroscrew_sim::records::Shard>,

    /// Scenario options.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
}

impl Default for Command {
    fn default() -> Self {
        Command::Fly(FlyArgs::default())
    }
}

/// Parse "Y,Z" in metres.
pub fn parse_point(s: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() == 1 && parts[0].parse::<f64>().is_err() {
        return Err(format!(
            "`{s}` is not a point: expected two numbers Y,Z in metres (e.g. 0.01,-0.02)"
        ));
    }
    if parts.len() != 2 {
        return Err(format!(
            "expected two numbers Y,Z in metres (e.g. 0.01,-0.02), got {} value(s) in `{s}`",
            parts.len()
        ));
    }
    let mut out = [0.0; 2];
    for (o, p) in out.iter_mut().zip(&parts) {
        let v: f64 = p
            .parse()
            .map_err(|_| format!("`{p}` is not a number (expected Y,Z in metres)"))?;
        if !v.is_finite() {
            return Err(format!("`{p}` is not a finite number"));
        }
        *o = v;
    }
    Ok(out)
}

/// Options shared by commands that build a flight.
#[derive(Args, Debug, Default, Clone)]
pub struct ScenarioArgs {
    /// Configuration file (TOML); every field optional, defaults from the paper.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Where the mission believes the hole is (the search-pattern centre), Y,Z in metres from the
    /// plate centre.
    #[arg(long, value_name = "Y,Z", value_parser = parse_point, allow_hyphen_values = true)]
    pub expected: Option<[f64; 2]>,
    /// Turn the wrench coupling (13) off.
    #[arg(long)]
    pub no_coupling: bool,
    /// Inject one fault of the catalogue (names in `--help`).
    #[arg(long, value_name = "NAME", help = fault_help())]
    pub fault: Option<String>,
    /// The hole prior of the mission definition, around the expected position: `uniform:R`
    /// (uniform over a disc of radius R m; default uniform:0.03, the 6 cm pattern) or
    /// `gaussian:SIGMA` (SIGMA m per axis). The search knows it; the true hole is drawn from it
    /// unless `--hole-dist` says otherwise.
    #[arg(long, value_name = "uniform:R|gaussian:SIGMA", value_parser = parse_prior)]
    pub prior: Option<aeroscrew_onboard::mission::HolePrior>,
    /// The distribution the true hole is drawn from around the expected position (the truth;
    /// `--prior` stays what the onboard software believes), as `--prior` writes one; replaces
    /// the configuration's `[world] hole_dist`. Default: the prior.
    #[arg(long, value_name = "uniform:R|gaussian:SIGMA", value_parser = parse_prior)]
    pub hole_dist: Option<aeroscrew_onboard::mission::HolePrior>,
    /// World parameters drawn per flight from its seed: a TOML file holding a `[randomize]`
    /// table (e.g. `wall.mu_kinetic = { uniform = [0.05, 0.4] }`). Its entries are added to
    /// those of the `--config` file's `[randomize]` table; a parameter in both takes this file's
    /// distribution.
    #[arg(long, value_name = "FILE.toml")]
    pub randomize: Option<PathBuf>,
}

/// Parse `uniform:R` or `gaussian:SIGMA` (metres): the onboard crate's parser, shared with the
/// Python package's `prior=`.
pub fn parse_prior(s: &str) -> Result<aeroscrew_onboard::mission::HolePrior, String> {
    aeroscrew_onboard::mission::HolePrior::parse(s).map_err(|e| e.to_string())
}

/// `fly` options.
#[derive(Args, Debug, Clone)]
pub struct FlyArgs {
    /// Seed of every random draw: same seed, same flight, bit for bit.
    #[arg(long, default_value_t = 1, value_parser = parse_seed, allow_hyphen_values = true)]
    pub seed: u64,
    /// True hole position, Y,Z in metres from the plate centre (default: drawn from the seed
    /// within the 6 cm pattern around the expected position).
    #[arg(long, value_name = "Y,Z", value_parser = parse_point, allow_hyphen_values = true)]
    pub hole: Option<[f64; 2]>,
    /// Scenario options.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Print exactly one JSON object on stdout instead of the text report.
    #[arg(long)]
    pub json: bool,
    /// Draw this flight's figures (Figs. 6-10 of the paper) into DIR as figN.png and figN.svg.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// Record every logged signal at the control rate as an MCAP file (JSON messages).
    #[arg(long, value_name = "FILE.mcap")]
    pub log: Option<PathBuf>,
}

impl Default for FlyArgs {
    /// The options of a bare `aeroscrew fly`: clap's defaults (seed 1), not the type's zeros.
    fn default() -> Self {
        use clap::FromArgMatches;
        let cmd = <FlyArgs as Args>::augment_args(clap::Command::new("fly"));
        FlyArgs::from_arg_matches(&cmd.get_matches_from(["fly"])).expect("fly's defaults parse")
    }
}

/// Parse a seed: a whole number from 0 to 2^64 - 1 (negative numbers are named as such, not
/// taken for an option).
pub fn parse_seed(s: &str) -> Result<u64, String> {
    s.trim().parse::<u64>().map_err(|_| {
        format!(
            "`{s}` is not a seed: a seed is a whole number from 0 to {}",
            u64::MAX
        )
    })
}

/// Help of `--fault`, with the catalogue's names.
fn fault_help() -> String {
    format!(
        "Inject one fault of the catalogue: {}",
        aeroscrew_sim::faults::names().join(", ")
    )
}

/// `figures` options.
#[derive(Args, Debug, Clone)]
pub struct FiguresArgs {
    /// Output directory for fig6.png ... fig11.svg.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Seed of the single flights (Figs. 6-10) and master seed of the Fig. 11 campaign.
    #[arg(long, default_value_t = 1, value_parser = parse_seed, allow_hyphen_values = true)]
    pub seed: u64,
    /// Flights of the Fig. 11 campaign (at least 1).
    #[arg(long, default_value_t = 200)]
    pub flights: u64,
    /// Configuration file (TOML); every field optional, defaults from the paper.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Draw only the robustness figure (success and screwing starts outside the hole against
    /// each randomized parameter) from the `robustness.json` of `aeroscrew robustness`; nothing
    /// is flown.
    #[arg(long, value_name = "robustness.json")]
    pub robustness: Option<PathBuf>,
}

/// `robustness` options: a campaign's (`--randomize` required), without its fault and shard
/// modes.
#[derive(Args, Debug, Clone)]
pub struct RobustnessArgs {
    /// Number of flights (1 to 1000000).
    #[arg(long, default_value_t = 1000)]
    pub flights: u64,
    /// Master seed, as for `campaign`.
    #[arg(long, default_value_t = 1, value_parser = parse_seed, allow_hyphen_values = true)]
    pub seed: u64,
    /// Output directory for flights.csv, summary.json and robustness.json (default
    /// `runs/robustness-<seed>-<scenario>-<hash of the configuration>`; printed at the end).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print the report as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Experiment.
    #[arg(long = "scenario", value_enum, default_value_t = ScenarioKind::Standard)]
    pub kind: ScenarioKind,
    /// Worker threads (default: all cores). The results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Continue an interrupted run in the same directory without flying finished flights.
    #[arg(long)]
    pub resume: bool,
    /// Bins per parameter (1 to 50): equal widths over the parameter's range (in the logarithm
    /// for a `log_uniform` one), so every bin expects the same number of flights.
    #[arg(long, default_value_t = 5)]
    pub bins: usize,
    /// Scenario options (`--randomize FILE.toml`, or a `--config` file with a `[randomize]`
    /// table, is required).
    #[command(flatten)]
    pub scenario: ScenarioArgs,
}

/// `merge` options.
#[derive(Args, Debug, Clone)]
pub struct MergeArgs {
    /// Shard directories (outputs of `campaign --shard K/N`), all N of them.
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Output directory for flights.csv and summary.json.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Print the merged summary as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}
