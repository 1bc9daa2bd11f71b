//! World randomization: the `[randomize]` table of a scenario names world (truth) parameters by
//! their dotted config path, each with a distribution, and every flight draws its own world from
//! its seed.
//!
//! ```toml
//! [randomize]
//! wall.mu_kinetic = { uniform = [0.05, 0.4] }
//! wall.mu_static_ratio = { uniform = [1.0, 1.5] }
//! wall.stiffness = { log_uniform = [5e3, 2e5] }
//! imu.accel_noise = { log_uniform = [0.05, 0.4] }
//! uncertainty.scale = { uniform = [0.0, 2.0] }
//! ```
//!
//! (TOML reads `wall.mu_kinetic = ...` under `[randomize]` as the nested table
//! `randomize.wall.mu_kinetic`; a quoted key `"wall.mu_kinetic"` or a `[randomize.wall]` table
//! means the same.)
//!
//! - `uniform = [lo, hi]`: uniform over `[lo, hi]`; `log_uniform = [lo, hi]` (`0 < lo`): uniform in
//!   `ln x` over `[ln lo, ln hi]`, for a parameter whose plausible values span decades (a
//!   stiffness, a noise). `lo == hi` fixes the value.
//! - Each parameter is drawn from its own random stream of the flight's seed, chosen by the
//!   parameter's NAME (an FNV-1a hash of it), not by its place in the table: adding or removing a
//!   randomized parameter never changes another's draw, and none of the flight's other streams
//!   (the hole, the sensors, the model error, the faults) is touched. An empty table draws nothing
//!   and the flight is the unrandomized one, bit for bit.
//! - Only world parameters can be randomized ([`parameters`]: the wall, the screw, the servo, the
//!   IMU, the motion capture, the body drag, the motion-capture packet loss and the model-error
//!   spreads of `[uncertainty]`); a field of the onboard software's tables (`[vehicle]`,
//!   `[contact]`, `[search]`, ...) is what the vehicle believes or is set to, and is refused.
//! - Two derived parameters. `wall.mu_static_ratio` is mu_s / mu_k (>= 1), so that mu_s >= mu_k
//!   in every draw: `wall.mu_static` cannot be randomized itself, and when `wall.mu_kinetic` is
//!   drawn without a ratio, mu_s keeps the base configuration's ratio (0.18 / 0.15 = 1.2 by
//!   default). `uncertainty.scale` multiplies every `[uncertainty]` spread (after any spread drawn
//!   itself): 0 flies the onboard model, 2 twice the default model error.
//! - A range is checked when the configuration is read: finite, `lo <= hi`, `lo > 0` for
//!   `log_uniform`, and the configuration with the parameter at either end (the others at their
//!   base values), and with every two parameters at any two ends of their ranges, must be valid
//!   (every constraint between world fields involves two of them). Each flight's drawn configuration is validated again before it flies
//!   ([`Randomize::draw`]); campaigns check every flight's draw before flying any.

use crate::config::SimConfig;
use crate::world::rng_for;
use aeroscrew_onboard::ParamError;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The distribution of one randomized parameter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Dist {
    /// Uniform over `[lo, hi]`.
    Uniform([f64; 2]),
    /// Uniform in the logarithm over `[lo, hi]`, `0 < lo`.
    LogUniform([f64; 2]),
}

impl Dist {
    /// `[lo, hi]`.
    pub fn range(&self) -> [f64; 2] {
        match *self {
            Dist::Uniform(r) | Dist::LogUniform(r) => r,
        }
    }

    /// Whether the draw is uniform in the logarithm.
    pub fn is_log(&self) -> bool {
        matches!(self, Dist::LogUniform(_))
    }

    /// Name as in the TOML table (`uniform`, `log_uniform`).
    pub fn kind(&self) -> &'static str {
        match self {
            Dist::Uniform(_) => "uniform",
            Dist::LogUniform(_) => "log_uniform",
        }
    }

    /// The value at `u` in [0, 1] of the way from `lo` to `hi` (in the logarithm for
    /// `log_uniform`), within `[lo, hi]`.
    pub fn at(&self, u: f64) -> f64 {
        let [lo, hi] = self.range();
        if lo == hi {
            return lo;
        }
        let x = match self {
            Dist::Uniform(_) => lo + (hi - lo) * u,
            Dist::LogUniform(_) => (lo.ln() + (hi.ln() - lo.ln()) * u).exp(),
        };
        x.clamp(lo, hi)
    }

    /// One draw.
    pub fn sample(&self, rng: &mut impl Rng) -> f64 {
        let u: f64 = rng.random();
        self.at(u)
    }

    fn check(&self) -> Result<(), String> {
        let [lo, hi] = self.range();
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(format!("the range [{lo}, {hi}] must be two finite numbers"));
        }
        if lo > hi {
            return Err(format!(
                "the range [{lo}, {hi}] is empty: expected [lo, hi] with lo <= hi"
            ));
        }
        if self.is_log() && !(lo > 0.0) {
            return Err(format!(
                "a log_uniform range needs lo > 0, got [{lo}, {hi}] (use uniform for a range that reaches 0)"
            ));
        }
        Ok(())
    }
}

/// The derived parameter mu_s / mu_k.
pub const MU_STATIC_RATIO: &str = "wall.mu_static_ratio";
/// The derived parameter scaling every `[uncertainty]` spread.
pub const UNCERTAINTY_SCALE: &str = "uncertainty.scale";

macro_rules! world_fields {
    ($($t:ident . $f:ident),* $(,)?) => {
        /// The plain world parameters that can be randomized, by dotted name (besides the two
        /// derived ones, [`MU_STATIC_RATIO`] and [`UNCERTAINTY_SCALE`]).
        pub const FIELDS: &[&str] = &[$(concat!(stringify!($t), ".", stringify!($f))),*];

        fn field_mut<'a>(c: &'a mut SimConfig, name: &str) -> Option<&'a mut f64> {
            $(if name == concat!(stringify!($t), ".", stringify!($f)) {
                return Some(&mut c.$t.$f);
            })*
            None
        }
    };
}

world_fields!(
    wall.x,
    wall.border_height,
    wall.stiffness,
    wall.damping,
    wall.lateral_stiffness,
    wall.lateral_damping,
    wall.stick_stiffness,
    wall.stick_damping,
    wall.mu_kinetic,
    wall.stick_speed,
    wall.tip_radius,
    wall.hole_clearance,
    wall.catch_depth,
    wall.lead_in_depth,
    wall.pose_error_x_m,
    wall.pose_error_y_m,
    wall.pose_error_z_m,
    wall.pose_error_tilt_deg,
    screw.run_torque,
    screw.seat_stiffness,
    screw.tool_lateral_stiffness,
    screw.tool_bending_stiffness,
    screw.tool_bending_damping,
    screw.socket_play,
    screw.socket_tilt_play_deg,
    screw.thread_friction,
    servo.inertia,
    servo.viscous,
    servo.velocity_gain,
    servo.torque_constant,
    servo.current_noise,
    imu.latency_s,
    imu.accel_noise,
    imu.gyro_noise,
    imu.accel_bias_sigma,
    imu.gyro_bias_sigma,
    imu.vibration_accel,
    imu.vibration_blade_pass,
    mocap.latency_s,
    mocap.position_noise,
    mocap.attitude_noise,
    uncertainty.mass_rel,
    uncertainty.inertia_rel,
    uncertainty.com_offset_m,
    uncertainty.tcp_offset_m,
    uncertainty.thrust_coefficient_rel,
    uncertainty.drag_coefficient_rel,
    uncertainty.rotor_time_constant_rel,
    uncertainty.rotor_tilt_deg,
    uncertainty.imu_misalignment_deg,
    uncertainty.servo_torque_constant_rel,
    sim.body_drag,
    faults.mocap_packet_loss,
);

/// Every parameter that can be randomized: [`FIELDS`] and the two derived ones.
pub fn parameters() -> impl Iterator<Item = &'static str> {
    FIELDS
        .iter()
        .copied()
        .chain([MU_STATIC_RATIO, UNCERTAINTY_SCALE])
}

/// Tables of the onboard software's parameters: what the vehicle believes or is set to.
const ONBOARD_TABLES: [&str; 11] = [
    "onboard",
    "vehicle",
    "control",
    "admittance",
    "wrench",
    "ekf",
    "contact",
    "hole",
    "search",
    "manipulator",
    "mission",
];

/// A `[randomize]` entry that cannot be drawn.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("`randomize.{entry}`: {message}")]
pub struct RandomizeError {
    /// The entry's dotted name (without `randomize.`).
    pub entry: String,
    /// What is wrong and what is allowed.
    pub message: String,
}

/// The `[randomize]` table: a distribution per world parameter, by dotted name.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Randomize {
    entries: BTreeMap<String, Dist>,
}

/// One flight's drawn world: each randomized parameter's value, by dotted name.
pub type WorldDraw = BTreeMap<String, f64>;

/// The random stream of `seed` that parameter `name` is drawn from: FNV-1a of the name, in the
/// upper quarter of the stream space (the simulator's other streams are small numbers).
pub fn stream_of(name: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    (3 << 62) | (h >> 2)
}

impl Randomize {
    /// No parameter randomized.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The entries, sorted by name.
    pub fn entries(&self) -> &BTreeMap<String, Dist> {
        &self.entries
    }

    /// Randomize `name` with `dist` (replacing an entry of that name); checked by
    /// [`Randomize::check`], not here.
    pub fn insert(&mut self, name: &str, dist: Dist) {
        self.entries.insert(name.to_string(), dist);
    }

    /// The entries of `other` added, an entry of both taking `other`'s distribution.
    pub fn merged(&self, other: &Randomize) -> Randomize {
        let mut entries = self.entries.clone();
        entries.extend(other.entries.iter().map(|(k, v)| (k.clone(), *v)));
        Randomize { entries }
    }

    /// The names of the randomized parameters, sorted: the `flights.csv` columns of the draw.
    pub fn names(&self) -> Vec<String> {
        self.entries.keys().cloned().collect()
    }

    /// Why `name` cannot be randomized, if it cannot.
    fn refuse_name(name: &str) -> Option<String> {
        if parameters().any(|p| p == name) {
            return None;
        }
        let table = name.split('.').next().unwrap_or("");
        Some(if name == "wall.mu_static" {
            format!(
                "mu_s is not drawn itself, so that mu_s >= mu_k in every draw: randomize `{MU_STATIC_RATIO}` (mu_s / mu_k, at least 1) and `wall.mu_kinetic`"
            )
        } else if ONBOARD_TABLES.contains(&table) {
            format!(
                "`{name}` is an onboard parameter (what the onboard software believes or is set to); only world (truth) parameters can be randomized (the `[wall]`, `[screw]`, `[servo]`, `[imu]`, `[mocap]` and `[uncertainty]` tables' numbers, `sim.body_drag`, `faults.mocap_packet_loss`, `{MU_STATIC_RATIO}`, `{UNCERTAINTY_SCALE}`)"
            )
        } else {
            format!(
                "`{name}` is not a world parameter that can be randomized (a scalar of the world's tables); allowed: {}",
                parameters().collect::<Vec<_>>().join(", ")
            )
        })
    }

    /// Check every entry against `base` (the configuration it randomizes): a parameter that can
    /// be randomized, a proper range, and valid configurations at the range's ends.
    pub fn check(&self, base: &SimConfig) -> Result<(), RandomizeError> {
        let err = |entry: &str, message: String| RandomizeError {
            entry: entry.to_string(),
            message,
        };
        for (name, dist) in &self.entries {
            if let Some(m) = Self::refuse_name(name) {
                return Err(err(name, m));
            }
            dist.check().map_err(|m| err(name, m))?;
            let [lo, hi] = dist.range();
            if name == MU_STATIC_RATIO && !(lo >= 1.0 && hi <= 10.0) {
                return Err(err(
                    name,
                    format!("mu_s / mu_k must be within [1, 10] (mu_s >= mu_k), got [{lo}, {hi}]"),
                ));
            }
            if name == UNCERTAINTY_SCALE && !(lo >= 0.0) {
                return Err(err(
                    name,
                    format!("a scale on the spreads must be >= 0, got [{lo}, {hi}]"),
                ));
            }
            for (end, x) in [("lower", lo), ("upper", hi)] {
                let mut one = WorldDraw::new();
                one.insert(name.clone(), x);
                let mut cfg = base.clone();
                self.apply(&mut cfg, &one, base);
                cfg.validate().map_err(|e| {
                    err(
                        name,
                        format!(
                            "the range's {end} end {x} gives a world that cannot be flown: {e}"
                        ),
                    )
                })?;
            }
        }
        // Every constraint between fields of the world (mu_s >= mu_k, the catch depth above the
        // lead-in, the socket's play below the clearance, a spread times the scale) involves two
        // of them and is monotone in each: the four corners of every pair find any violation.
        let names: Vec<(&String, [f64; 2])> =
            self.entries.iter().map(|(n, d)| (n, d.range())).collect();
        let end = |k: usize| if k == 0 { "lower" } else { "upper" };
        for (i, (a, ra)) in names.iter().enumerate() {
            for (b, rb) in &names[i + 1..] {
                for (ka, kb) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                    let mut two = WorldDraw::new();
                    two.insert((*a).clone(), ra[ka]);
                    two.insert((*b).clone(), rb[kb]);
                    let mut cfg = base.clone();
                    self.apply(&mut cfg, &two, base);
                    cfg.validate().map_err(|e| {
                        err(
                            a,
                            format!(
                                "together with `randomize.{b}`, the world cannot be flown with `{a}` at its {} end {} and `{b}` at its {} end {}: {e}",
                                end(ka),
                                ra[ka],
                                end(kb),
                                rb[kb]
                            ),
                        )
                    })?;
                }
            }
        }
        Ok(())
    }

    /// Set the drawn `values` in `cfg` (whose randomized fields still hold `base`'s values), then
    /// the derived parameters.
    fn apply(&self, cfg: &mut SimConfig, values: &WorldDraw, base: &SimConfig) {
        for (name, &v) in values {
            if let Some(f) = field_mut(cfg, name) {
                *f = v;
            }
        }
        let ratio = values.get(MU_STATIC_RATIO).copied();
        if ratio.is_some() || values.contains_key("wall.mu_kinetic") {
            let (mu_s, mu_k) = (base.wall.mu_static, base.wall.mu_kinetic);
            cfg.wall.mu_static = match ratio {
                Some(r) => cfg.wall.mu_kinetic * r,
                // The base configuration's ratio (mu_s at least mu_k if mu_k was 0).
                None if mu_k > 0.0 => cfg.wall.mu_kinetic * (mu_s / mu_k),
                None => mu_s.max(cfg.wall.mu_kinetic),
            };
        }
        // The hole's clearance is on its drawing: the mission's input follows the hole drawn,
        // as a user reads it off the drawing of the hole being screwed into
        // (`search.coverage.capture_radius`, which the search's speeds follow).
        if let Some(&c) = values.get("wall.hole_clearance") {
            cfg.search.coverage.capture_radius = c;
        }
        // So is the depth the tip must sink to be caught (the screw tip's edge radius, on the
        // screw's drawing: `search.coverage.catch_depth`, which the search's speeds follow too).
        if let Some(&h) = values.get("wall.catch_depth") {
            cfg.search.coverage.catch_depth = h;
        }
        if let Some(&s) = values.get(UNCERTAINTY_SCALE) {
            let u = &mut cfg.uncertainty;
            for x in [
                &mut u.mass_rel,
                &mut u.inertia_rel,
                &mut u.com_offset_m,
                &mut u.tcp_offset_m,
                &mut u.thrust_coefficient_rel,
                &mut u.drag_coefficient_rel,
                &mut u.rotor_time_constant_rel,
                &mut u.rotor_tilt_deg,
                &mut u.imu_misalignment_deg,
                &mut u.servo_torque_constant_rel,
            ] {
                *x *= s;
            }
        }
    }

    /// The values flight `seed` draws, each from its own stream.
    pub fn values(&self, seed: u64) -> WorldDraw {
        self.entries
            .iter()
            .map(|(name, d)| (name.clone(), d.sample(&mut rng_for(seed, stream_of(name)))))
            .collect()
    }

    /// The world flight `seed` flies: `base` with the drawn values (and no `[randomize]` table
    /// left), validated, and the values. An empty table gives `base` itself.
    pub fn draw(&self, base: &SimConfig, seed: u64) -> Result<(SimConfig, WorldDraw), ParamError> {
        let mut cfg = base.clone();
        if self.is_empty() {
            return Ok((cfg, WorldDraw::new()));
        }
        cfg.randomize = Randomize::default();
        let values = self.values(seed);
        self.apply(&mut cfg, &values, base);
        cfg.validate()?;
        Ok((cfg, values))
    }

    /// `base` with the parameter `name` set to `value` (the others at their base values), as a
    /// flight that drew `value` for it alone would fly; `None` if `name` is not randomized here.
    pub fn with_value(&self, base: &SimConfig, name: &str, value: f64) -> Option<SimConfig> {
        self.entries.get(name)?;
        let mut cfg = base.clone();
        cfg.randomize = Randomize::default();
        let mut one = WorldDraw::new();
        one.insert(name.to_string(), value);
        self.apply(&mut cfg, &one, base);
        Some(cfg)
    }
}

impl Serialize for Randomize {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.entries.serialize(s)
    }
}

/// Walk a `[randomize]` value: a leaf is a table with the single key `uniform` or `log_uniform`;
/// any other table holds more of the dotted path. (A TOML value, not JSON: it keeps a NaN or an
/// infinity to be refused by name.)
fn collect(prefix: &str, v: &toml::Value, out: &mut BTreeMap<String, Dist>) -> Result<(), String> {
    let shape =
        "expected a distribution such as { uniform = [lo, hi] } or { log_uniform = [lo, hi] }";
    let Some(map) = v.as_table() else {
        return Err(if prefix.is_empty() {
            "`randomize` must be a table of world parameters".to_string()
        } else {
            format!("`randomize.{prefix}`: {shape}")
        });
    };
    let is_leaf = map.len() == 1 && map.keys().all(|k| k == "uniform" || k == "log_uniform");
    if is_leaf && !prefix.is_empty() {
        let d: Dist = v.clone().try_into().map_err(|e| {
            format!(
                "`randomize.{prefix}`: {shape}: {}",
                e.to_string().trim_end()
            )
        })?;
        if out.insert(prefix.to_string(), d).is_some() {
            return Err(format!("`randomize.{prefix}` is given twice"));
        }
        return Ok(());
    }
    if map.is_empty() && !prefix.is_empty() {
        return Err(format!("`randomize.{prefix}`: {shape}"));
    }
    for (k, sub) in map {
        if k.is_empty() || k.split('.').any(str::is_empty) {
            return Err(format!("`randomize`: `{k}` is not a dotted field name"));
        }
        let name = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        collect(&name, sub, out)?;
    }
    Ok(())
}

impl<'de> Deserialize<'de> for Randomize {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = toml::Value::deserialize(d)?;
        let mut entries = BTreeMap::new();
        collect("", &v, &mut entries).map_err(serde::de::Error::custom)?;
        Ok(Randomize { entries })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<SimConfig, String> {
        SimConfig::from_toml(text, "r.toml").map_err(|e| e.to_string())
    }

    #[test]
    fn the_three_spellings_of_an_entry_are_one_entry() {
        let want: Vec<(String, Dist)> =
            vec![("wall.mu_kinetic".to_string(), Dist::Uniform([0.05, 0.4]))];
        for text in [
            "[randomize]\nwall.mu_kinetic = { uniform = [0.05, 0.4] }\n",
            "[randomize]\n\"wall.mu_kinetic\" = { uniform = [0.05, 0.4] }\n",
            "[randomize.wall]\nmu_kinetic = { uniform = [0.05, 0.4] }\n",
        ] {
            let cfg = parse(text).unwrap();
            let got: Vec<(String, Dist)> = cfg
                .randomize
                .entries()
                .iter()
                .map(|(k, v)| (k.clone(), *v))
                .collect();
            assert_eq!(got, want, "{text}");
        }
    }

    #[test]
    fn bad_entries_are_refused_with_the_dotted_field() {
        for (text, needles) in [
            (
                "wall.mu_kinetic = { uniform = [0.4, 0.05] }",
                &["randomize.wall.mu_kinetic", "lo <= hi"][..],
            ),
            (
                "wall.stiffness = { log_uniform = [0.0, 2e5] }",
                &["randomize.wall.stiffness", "lo > 0"],
            ),
            (
                "wall.stiffness = { uniform = [nan, 2e5] }",
                &["randomize.wall.stiffness", "finite"],
            ),
            (
                "wall.stiffness = { uniform = [1e3, inf] }",
                &["randomize.wall.stiffness", "finite"],
            ),
            (
                "wall.mu_kinetic = { uniform = [0.05, 3.0] }",
                &[
                    "randomize.wall.mu_kinetic",
                    "upper end 3",
                    "wall.mu_kinetic",
                ],
            ),
            (
                "wall.hole_clearance = { uniform = [0.0, 0.001] }",
                &[
                    "randomize.wall.hole_clearance",
                    "lower end 0",
                    "wall.hole_clearance",
                ],
            ),
            (
                "wall.mu_kinetic = { normal = [0.1, 0.2] }",
                &["randomize.wall.mu_kinetic", "uniform"],
            ),
            (
                "wall.mu_kinetic = { uniform = [0.1] }",
                &["randomize.wall.mu_kinetic", "uniform"],
            ),
            (
                "wall.mu_kinetic = 0.2",
                &["randomize.wall.mu_kinetic", "uniform"],
            ),
            (
                "wall.mu_kinetc = { uniform = [0.1, 0.2] }",
                &["randomize.wall.mu_kinetc", "not a world parameter"],
            ),
            (
                "vehicle.mass = { uniform = [5.0, 5.5] }",
                &["randomize.vehicle.mass", "onboard parameter"],
            ),
            (
                "contact.threshold = { uniform = [0.1, 0.2] }",
                &["randomize.contact.threshold", "onboard parameter"],
            ),
            (
                "wall.mu_static = { uniform = [0.1, 0.2] }",
                &["randomize.wall.mu_static", "mu_static_ratio"],
            ),
            (
                "wall.mu_static_ratio = { uniform = [0.8, 1.2] }",
                &["randomize.wall.mu_static_ratio", "[1, 10]"],
            ),
            (
                "uncertainty.scale = { uniform = [-1.0, 1.0] }",
                &["randomize.uncertainty.scale", ">= 0"],
            ),
            (
                "sim.dt = { uniform = [1e-4, 1e-3] }",
                &["randomize.sim.dt", "not a world parameter"],
            ),
        ] {
            let e = parse(&format!("[randomize]\n{text}\n")).unwrap_err();
            for n in needles {
                assert!(e.contains(n), "{text}: `{n}` not in: {e}");
            }
        }
    }

    #[test]
    fn ranges_valid_alone_but_not_together_are_refused() {
        // Each end alone keeps socket_play (0.1 mm) below the clearance; together they do not.
        let e = parse(
            "[randomize]\nwall.hole_clearance = { uniform = [0.0002, 0.0015] }\nscrew.socket_play = { uniform = [0.0, 0.0003] }\n",
        );
        let e = e.unwrap_err();
        assert!(
            e.contains("screw.socket_play") && e.contains("together"),
            "{e}"
        );
    }

    /// The hole's clearance and the tip's catch depth are on the drawings: a world that draws
    /// them hands the mission the drawn values as its inputs, and nothing else of the wall.
    #[test]
    fn the_drawn_clearance_and_catch_depth_are_the_missions_inputs() {
        let a = parse(
            "[randomize]\nwall.hole_clearance = { uniform = [0.0004, 0.0015] }\nwall.catch_depth = { uniform = [0.0001, 0.0006] }\nwall.mu_kinetic = { uniform = [0.05, 0.4] }\n",
        )
        .unwrap();
        for seed in 0..20 {
            let (c, v) = a.randomize.draw(&a, seed).unwrap();
            assert_eq!(c.wall.hole_clearance, v["wall.hole_clearance"]);
            assert_eq!(c.search.coverage.capture_radius, v["wall.hole_clearance"]);
            assert_eq!(c.wall.catch_depth, v["wall.catch_depth"]);
            assert_eq!(c.search.coverage.catch_depth, v["wall.catch_depth"]);
            // The friction is measured in flight, never handed over.
            assert_eq!(c.onboard_params().search, {
                let mut s = a.search;
                s.coverage.capture_radius = v["wall.hole_clearance"];
                s.coverage.catch_depth = v["wall.catch_depth"];
                s
            });
        }
    }

    #[test]
    fn draws_come_from_the_name_not_the_table() {
        let a = parse("[randomize]\nwall.mu_kinetic = { uniform = [0.05, 0.4] }\n").unwrap();
        let b = parse(
            "[randomize]\nimu.accel_noise = { log_uniform = [0.05, 0.4] }\nwall.mu_kinetic = { uniform = [0.05, 0.4] }\nmocap.latency_s = { uniform = [0.0, 0.03] }\n",
        )
        .unwrap();
        for seed in 0..50 {
            let (ca, va) = a.randomize.draw(&a, seed).unwrap();
            let (cb, vb) = b.randomize.draw(&b, seed).unwrap();
            assert_eq!(va["wall.mu_kinetic"], vb["wall.mu_kinetic"]);
            assert_eq!(ca.wall.mu_kinetic, va["wall.mu_kinetic"]);
            assert_eq!(cb.imu.accel_noise, vb["imu.accel_noise"]);
            assert_eq!(cb.mocap.latency_s, vb["mocap.latency_s"]);
            // Reproducible, and the base's other fields untouched.
            assert_eq!(a.randomize.values(seed), va);
            assert_eq!(ca.imu, a.imu);
            assert!(ca.randomize.is_empty());
        }
        let v: Vec<f64> = (0..50)
            .map(|s| a.randomize.values(s)["wall.mu_kinetic"])
            .collect();
        assert!(v.iter().all(|x| (0.05..=0.4).contains(x)));
        assert!(v.windows(2).any(|w| w[0] != w[1]), "the draws vary");
    }

    #[test]
    fn draws_fill_their_range_uniformly_or_in_the_logarithm() {
        let n = 4000;
        for (d, mid) in [
            (Dist::Uniform([1.0, 3.0]), 2.0),
            (Dist::LogUniform([1.0, 100.0]), 10.0),
        ] {
            let below = (0..n)
                .filter(|&s| d.sample(&mut rng_for(s, stream_of("x"))) < mid)
                .count();
            // Half below the (geometric) middle, within 4 sigma of a binomial.
            let frac = below as f64 / n as f64;
            assert!(
                (frac - 0.5).abs() < 4.0 * (0.25 / n as f64).sqrt(),
                "{d:?}: {frac}"
            );
        }
        assert_eq!(Dist::LogUniform([2.0, 2.0]).at(0.7), 2.0);
        assert_eq!(Dist::Uniform([0.0, 1.0]).at(1.0), 1.0);
    }

    #[test]
    fn static_friction_never_falls_below_kinetic() {
        let cfg = parse(
            "[randomize]\nwall.mu_kinetic = { uniform = [0.05, 0.4] }\nwall.mu_static_ratio = { uniform = [1.0, 1.6] }\n",
        )
        .unwrap();
        let alone = parse("[randomize]\nwall.mu_kinetic = { uniform = [0.05, 0.4] }\n").unwrap();
        for seed in 0..200 {
            let (c, v) = cfg.randomize.draw(&cfg, seed).unwrap();
            assert!(c.wall.mu_static >= c.wall.mu_kinetic);
            assert_eq!(c.wall.mu_static, v["wall.mu_kinetic"] * v[MU_STATIC_RATIO]);
            // Without a drawn ratio, the base's (0.18 / 0.15).
            let (c, _) = alone.randomize.draw(&alone, seed).unwrap();
            assert!((c.wall.mu_static / c.wall.mu_kinetic - 1.2).abs() < 1e-12);
        }
    }

    #[test]
    fn the_uncertainty_scale_multiplies_every_spread() {
        let cfg = parse(
            "[randomize]\nuncertainty.scale = { uniform = [0.0, 2.0] }\nuncertainty.mass_rel = { uniform = [0.01, 0.02] }\n",
        )
        .unwrap();
        let (c, v) = cfg.randomize.draw(&cfg, 3).unwrap();
        let s = v[UNCERTAINTY_SCALE];
        let base = cfg.uncertainty.fields();
        for ((name, got, _), (_, want, _)) in c.uncertainty.fields().iter().zip(base) {
            if *name == "uncertainty.mass_rel" {
                assert_eq!(*got, v["uncertainty.mass_rel"] * s);
            } else {
                assert_eq!(*got, want * s, "{name}");
            }
        }
    }

    #[test]
    fn every_listed_field_is_a_field_of_the_config() {
        let mut cfg = SimConfig::default();
        let json = serde_json::to_value(&cfg).unwrap();
        for name in FIELDS {
            let (t, f) = name.split_once('.').unwrap();
            assert!(json[t][f].is_number(), "{name}");
            assert!(!ONBOARD_TABLES.contains(&t), "{name}");
            *field_mut(&mut cfg, name).unwrap() = 0.123;
            let json = serde_json::to_value(&cfg).unwrap();
            assert_eq!(json[t][f], 0.123, "{name} sets its own field");
        }
    }

    #[test]
    fn streams_are_apart_from_the_simulators_own() {
        for name in parameters() {
            assert!(stream_of(name) >= 3 << 62);
        }
        assert_ne!(stream_of("wall.stiffness"), stream_of("wall.damping"));
    }

    #[test]
    fn the_table_reads_back_from_its_json() {
        let cfg = parse(
            "[randomize]\nwall.mu_kinetic = { uniform = [0.05, 0.4] }\nimu.accel_noise = { log_uniform = [0.05, 0.4] }\n",
        )
        .unwrap();
        let back: SimConfig = serde_json::from_value(serde_json::to_value(&cfg).unwrap()).unwrap();
        assert_eq!(back, cfg);
        let json =
            serde_json::json!({ "randomize": serde_json::to_value(&cfg.randomize).unwrap() });
        let again = crate::setup::config_from_json(&json.to_string(), "<dict>").unwrap();
        assert_eq!(again, cfg);
        // An unrandomized configuration serialises as before (no `randomize` key).
        let plain = serde_json::to_value(SimConfig::default()).unwrap();
        assert!(plain.get("randomize").is_none() && plain.get("world").is_none());
    }
}
