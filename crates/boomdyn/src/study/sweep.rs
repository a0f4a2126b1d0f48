//! Parameter studies: many runs of one scenario with some fields varied, in parallel.
//!
//! A sweep file names a base scenario (a preset or a scenario file), the fields to vary (dotted
//! paths of the scenario file with 1-based indices, e.g. `platform.mass`, `initial.theta[1]`,
//! `booms[2].bending_stiffness`) and a sampling: `grid` (every combination), `list` (the i-th
//! value of every parameter together) or `latin-hypercube` (`count` cases, stratified in every
//! parameter). Every case runs the flexible model and the rigid one and yields one row of
//! inputs and metrics; a failed case is recorded with its error and the study goes on. Finished
//! cases are appended to a journal as they complete, so an interrupted study resumes where it
//! stopped; the final table is written completely or not at all.

use super::presets::preset;
use super::run::{run, RunOutcome, SetUp};
use super::scenario::{Scenario, ScenarioError};
use crate::analysis::checks::CheckName;
use crate::analysis::compare;
use crate::solve::SolveError;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use serde::Deserialize;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Why a sweep could not run.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The sweep file is malformed.
    #[error("sweep {origin}: {message}")]
    Parse {
        /// File.
        origin: String,
        /// What is wrong.
        message: String,
    },
    /// The base scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
}

/// How cases are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Sampling {
    /// Every combination of the parameters' values.
    Grid,
    /// Case i takes the i-th value of every parameter (equal lengths).
    List,
    /// `count` cases, each parameter's range cut in `count` strata, one sample per stratum,
    /// strata paired at random.
    LatinHypercube,
}

/// One varied field.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Parameter {
    /// Dotted path in the scenario file, 1-based indices: `platform.mass`, `initial.theta[1]`.
    pub field: String,
    /// Values (grid, list).
    #[serde(default)]
    pub values: Vec<f64>,
    /// Range [low, high] (latin-hypercube; for grid with `points`).
    #[serde(default, deserialize_with = "super::scenario::two_numbers")]
    pub range: Option<[f64; 2]>,
    /// Points over `range` for a grid.
    #[serde(default)]
    pub points: Option<usize>,
}

/// Where the base scenario comes from.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Base {
    /// A preset name.
    #[serde(default)]
    pub preset: Option<String>,
    /// A scenario file, relative to the sweep file.
    #[serde(default)]
    pub file: Option<PathBuf>,
}

/// A sweep definition.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sweep {
    /// Base scenario.
    pub base: Base,
    /// Sampling.
    pub sampling: Sampling,
    /// Cases for latin-hypercube.
    #[serde(default)]
    pub count: Option<usize>,
    /// Seed of the latin-hypercube pairing.
    #[serde(default)]
    pub seed: u64,
    /// The varied fields.
    pub parameters: Vec<Parameter>,
}

/// One case: the values of the parameters.
pub type Case = Vec<f64>;

/// The most cases one sweep definition may draw (they are all drawn up front): 10 million,
/// about a gigabyte of case values and journal rows, and months of runs on one machine.
pub const MAX_CASES: usize = 10_000_000;

/// The part of a study's cases that one process runs: shard `index` of `count` (from 1) takes
/// the cases whose 0-based number is congruent to `index - 1` modulo `count`, so that shards
/// of any size cover every case exactly once and each gets cases from all over the study.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// Which shard, from 1.
    pub index: usize,
    /// How many shards.
    pub count: usize,
}

/// Why a shard specification is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("shard {given:?}: expected I/N with 1 <= I <= N, e.g. 2/8")]
pub struct ShardError {
    /// The text given.
    pub given: String,
}

impl Shard {
    /// The whole study: shard 1 of 1.
    pub const WHOLE: Shard = Shard { index: 1, count: 1 };

    /// Whether case `i` (from 0) belongs to this shard.
    pub fn contains(&self, i: usize) -> bool {
        i % self.count == self.index - 1
    }

    /// Whether this is the whole study.
    pub fn is_whole(&self) -> bool {
        self.count == 1
    }
}

impl std::str::FromStr for Shard {
    type Err = ShardError;

    /// `I/N`, e.g. `2/8`.
    fn from_str(text: &str) -> Result<Shard, ShardError> {
        let refuse = || ShardError {
            given: text.to_string(),
        };
        let (i, n) = text.split_once('/').ok_or_else(refuse)?;
        let index: usize = i.trim().parse().map_err(|_| refuse())?;
        let count: usize = n.trim().parse().map_err(|_| refuse())?;
        if index == 0 || index > count {
            return Err(refuse());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// A loaded sweep: its definition text (for the journal check), base scenario and cases.
#[derive(Debug, Clone)]
pub struct Study {
    /// The base scenario.
    pub base: Scenario,
    /// Parameter fields.
    pub fields: Vec<String>,
    /// Cases.
    pub cases: Vec<Case>,
    /// A fingerprint of the definition: the first 8 bytes of the SHA-256 of its text and of the
    /// resolved base scenario.
    pub fingerprint: u64,
}

/// The first 8 bytes of the SHA-256 of `text`, big-endian.
fn fingerprint(text: &str) -> u64 {
    let digest = Sha256::digest(text.as_bytes());
    u64::from_be_bytes(digest[..8].try_into().expect("a SHA-256 has 32 bytes"))
}

impl Study {
    /// Parse a sweep definition; `origin` names it in errors and `base_file` reads the scenario
    /// file that `base = { file = ... }` names.
    pub fn from_toml(
        text: &str,
        origin: &str,
        base_file: &dyn Fn(&Path) -> Result<Scenario, ScenarioError>,
    ) -> Result<Study, SweepError> {
        let err = |message: String| SweepError::Parse {
            origin: origin.to_string(),
            message,
        };
        let sweep: Sweep =
            toml::from_str(text).map_err(|e| err(e.to_string().trim_end().into()))?;
        let base = match (&sweep.base.preset, &sweep.base.file) {
            (Some(name), None) => preset(name)?,
            (None, Some(file)) => base_file(file)?,
            _ => {
                return Err(err(
                    "base: expected either preset = \"NAME\" or file = \"PATH\"".into(),
                ))
            }
        };
        if sweep.parameters.is_empty() {
            return Err(err(
                "parameters: expected at least one [[parameters]] table".into(),
            ));
        }
        let mut axes = Vec::new();
        for (i, p) in sweep.parameters.iter().enumerate() {
            let values = match (sweep.sampling, p.range, p.points) {
                (Sampling::LatinHypercube, Some(r), _) => vec![r[0], r[1]],
                (Sampling::LatinHypercube, None, _) => {
                    return Err(err(format!(
                        "parameters[{}].range: latin-hypercube needs range = [low, high]",
                        i + 1
                    )))
                }
                (Sampling::Grid, Some(r), Some(n)) if n >= 2 => (0..n)
                    .map(|k| r[0] + (r[1] - r[0]) * k as f64 / (n - 1) as f64)
                    .collect(),
                _ if !p.values.is_empty() => p.values.clone(),
                _ => {
                    return Err(err(format!(
                    "parameters[{}]: expected values = [...] (or range and points >= 2 for a grid)",
                    i + 1
                )))
                }
            };
            if let Some(v) = values.iter().find(|v| !v.is_finite()) {
                return Err(err(format!(
                    "parameters[{}] has the value {v}: expected finite numbers",
                    i + 1
                )));
            }
            // The field must exist in the base scenario.
            set_field(&base, &p.field, values[0])
                .map_err(|m| err(format!("parameters[{}].field: {m}", i + 1)))?;
            axes.push(values);
        }
        // Every case is drawn before any runs: bounded before anything is allocated.
        let count = match sweep.sampling {
            Sampling::Grid => axes
                .iter()
                .try_fold(1usize, |n, a| n.checked_mul(a.len()))
                .unwrap_or(usize::MAX),
            Sampling::List => axes[0].len(),
            Sampling::LatinHypercube => sweep.count.unwrap_or(0),
        };
        if count > MAX_CASES {
            let what = match sweep.sampling {
                Sampling::LatinHypercube => "count",
                _ => "parameters",
            };
            return Err(err(format!(
                "{what}: the study has {count} cases, more than the {MAX_CASES} one definition may draw: split it into several studies (different seeds or ranges)"
            )));
        }
        let cases: Vec<Case> = match sweep.sampling {
            Sampling::Grid => axes.iter().fold(vec![Vec::new()], |acc, axis| {
                acc.iter()
                    .flat_map(|prefix| {
                        axis.iter().map(move |v| {
                            let mut c = prefix.clone();
                            c.push(*v);
                            c
                        })
                    })
                    .collect()
            }),
            Sampling::List => {
                let n = axes[0].len();
                if let Some(i) = axes.iter().position(|a| a.len() != n) {
                    return Err(err(format!(
                        "parameters[{}].values has {} entries: a list sweep needs {n}, like parameters[1]",
                        i + 1,
                        axes[i].len()
                    )));
                }
                (0..n)
                    .map(|k| axes.iter().map(|a| a[k]).collect())
                    .collect()
            }
            Sampling::LatinHypercube => {
                let n = sweep
                    .count
                    .filter(|&n| n >= 1)
                    .ok_or_else(|| err("count: latin-hypercube needs count >= 1".into()))?;
                // A seeded generator of fixed algorithm: the same seed draws the same cases
                // (with the rand version of Cargo.lock).
                let mut rng = Xoshiro256PlusPlus::seed_from_u64(sweep.seed);
                let columns: Vec<Vec<f64>> = axes
                    .iter()
                    .map(|a| {
                        let mut strata: Vec<usize> = (0..n).collect();
                        strata.shuffle(&mut rng);
                        strata
                            .iter()
                            .map(|&s| {
                                let u = (s as f64 + rng.random::<f64>()) / n as f64;
                                a[0] + (a[1] - a[0]) * u
                            })
                            .collect()
                    })
                    .collect();
                (0..n)
                    .map(|k| columns.iter().map(|c| c[k]).collect())
                    .collect()
            }
        };
        // The sweep text and the resolved base scenario: editing either starts a new study.
        let fingerprint = fingerprint(&format!(
            "{text}\n{}",
            toml::to_string(&base).unwrap_or_default()
        ));
        Ok(Study {
            base,
            fields: sweep.parameters.iter().map(|p| p.field.clone()).collect(),
            cases,
            fingerprint,
        })
    }

    /// The scenario of case `i`.
    pub fn scenario(&self, i: usize) -> Result<Scenario, FieldError> {
        let case = self.cases.get(i).ok_or_else(|| FieldError::NoCase {
            case: i + 1,
            reason: format!("the study has {} cases", self.cases.len()),
        })?;
        if case.len() != self.fields.len() {
            return Err(FieldError::NoCase {
                case: i + 1,
                reason: format!("{} values for {} fields", case.len(), self.fields.len()),
            });
        }
        let mut s = self.base.clone();
        for (field, value) in self.fields.iter().zip(case) {
            s = set_field(&s, field, *value)?;
        }
        Ok(s)
    }
}

/// Why a field of the scenario cannot be set; `path` is the field as the sweep file names it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FieldError {
    /// An index that is not a number from 1.
    #[error("{path:?}: bad index in {part:?} (indices start at 1)")]
    BadIndex {
        /// The field.
        path: String,
        /// The part with the index.
        part: String,
    },
    /// No such field.
    #[error("{path:?}: the scenario has no field {key:?}")]
    NoField {
        /// The field.
        path: String,
        /// The key that is not there.
        key: String,
    },
    /// An index past the end of a list.
    #[error("{path:?}: {key} has {len} entries, no entry {index}")]
    NoEntry {
        /// The field.
        path: String,
        /// The list.
        key: String,
        /// Its length.
        len: usize,
        /// The index asked for, from 1.
        index: usize,
    },
    /// The field is not a number.
    #[error("{path:?} is {kind}, not a number")]
    NotANumber {
        /// The field.
        path: String,
        /// What it is ("string", "table", ...).
        kind: String,
    },
    /// The value is not allowed there (an integer field given a fraction, say).
    #[error("{path:?} = {}: {message}", crate::model::Short(*value))]
    Refused {
        /// The field.
        path: String,
        /// The value.
        value: f64,
        /// The scenario parser's message.
        message: String,
    },
    /// The scenario has no TOML form (cannot happen for a scenario read from TOML).
    #[error("the scenario cannot be written as TOML: {0}")]
    Unwritable(String),
    /// A case index past the cases, or a case with the wrong number of values.
    #[error("case {case} does not fit the study: {reason}")]
    NoCase {
        /// Case number, from 1.
        case: usize,
        /// What is wrong.
        reason: String,
    },
}

/// Why a case of a sweep has no metrics (its text goes into the case's row).
#[derive(Debug, thiserror::Error)]
pub enum CaseFailure {
    /// The case's parameters cannot be set.
    #[error(transparent)]
    Field(#[from] FieldError),
    /// The case's scenario is refused or cannot be set up.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The flexible run stopped early.
    #[error("{0}")]
    Solver(SolveError),
    /// The rigid twin stopped early.
    #[error("rigid run: {0}")]
    RigidSolver(SolveError),
    /// The case hit a bug (a panic, caught so that the study goes on); please report it.
    #[error("internal error (please report it): {0}")]
    Internal(String),
}

/// `scenario` with the field at `path` (dotted, 1-based indices) set to `value`.
pub fn set_field(scenario: &Scenario, path: &str, value: f64) -> Result<Scenario, FieldError> {
    let mut tree =
        toml::Value::try_from(scenario).map_err(|e| FieldError::Unwritable(e.to_string()))?;
    let mut node = &mut tree;
    for part in path.split('.') {
        let (key, index) = match part.split_once('[') {
            Some((k, rest)) => {
                let i: usize = rest
                    .strip_suffix(']')
                    .and_then(|n| n.parse().ok())
                    .filter(|&i| i >= 1)
                    .ok_or_else(|| FieldError::BadIndex {
                        path: path.to_string(),
                        part: part.to_string(),
                    })?;
                (k, Some(i))
            }
            None => (part, None),
        };
        node = node.get_mut(key).ok_or_else(|| FieldError::NoField {
            path: path.to_string(),
            key: key.to_string(),
        })?;
        if let Some(i) = index {
            let len = node.as_array().map_or(0, Vec::len);
            node = node.get_mut(i - 1).ok_or_else(|| FieldError::NoEntry {
                path: path.to_string(),
                key: key.to_string(),
                len,
                index: i,
            })?;
        }
    }
    *node = match node {
        toml::Value::Integer(_) if value.fract() == 0.0 => toml::Value::Integer(value as i64),
        toml::Value::Float(_) | toml::Value::Integer(_) => toml::Value::Float(value),
        other => {
            return Err(FieldError::NotANumber {
                path: path.to_string(),
                kind: other.type_str().to_string(),
            })
        }
    };
    tree.try_into()
        .map_err(|e: toml::de::Error| FieldError::Refused {
            path: path.to_string(),
            value,
            message: e.to_string(),
        })
}

/// The metrics of one case, or its error.
#[derive(Debug)]
pub struct CaseResult {
    /// Case index.
    pub index: usize,
    /// Parameter values.
    pub inputs: Vec<f64>,
    /// The metrics if the case ran, else why not.
    pub outcome: Result<CaseMetrics, CaseFailure>,
}

/// A value of the sweep table as its cell: `{}` formatting, an empty cell for a missing value.
trait Cell {
    fn cell(&self) -> String;
}

impl Cell for f64 {
    fn cell(&self) -> String {
        self.to_string()
    }
}

impl Cell for usize {
    fn cell(&self) -> String {
        self.to_string()
    }
}

impl Cell for Option<f64> {
    fn cell(&self) -> String {
        self.map(|v| v.to_string()).unwrap_or_default()
    }
}

/// Declares [`CaseMetrics`] from one line per metric: the field, whose name is the column name,
/// with its doc comment; the column names and the cells follow in field order.
macro_rules! case_metrics {
    ($($(#[doc = $doc:literal])+ $name:ident: $ty:ty,)+) => {
        /// The metrics of one case, one column of the sweep table each: the deviations from the
        /// rigid arm of `compare`, the motion metrics of `run` (against the rigid, ideally
        /// tracked twin; see [`crate::analysis::metrics::MotionMetrics`]), and the solver's
        /// work.
        #[derive(Debug, Clone, PartialEq)]
        pub struct CaseMetrics {
            $($(#[doc = $doc])+ pub $name: $ty,)+
        }

        impl CaseMetrics {
            /// The column names, in the order of the fields.
            pub const NAMES: &'static [&'static str] = &[$(stringify!($name)),+];

            /// The values as table cells (`{}` formatting, an empty cell for no value), in the
            /// order of [`Self::NAMES`].
            pub fn cells(&self) -> Vec<String> {
                vec![$(Cell::cell(&self.$name)),+]
            }
        }
    };
}

case_metrics! {
    /// Time reached by the flexible run (s): the end time, or earlier if it stopped.
    t_reached_s: f64,
    /// max |theta2_flex - theta2_rigid| (rad); theta1 for a single boom.
    max_theta2_deviation_rad: f64,
    /// max |px_flex - px_rigid| (m).
    max_px_deviation_m: f64,
    /// max |py_flex - py_rigid| (m).
    max_py_deviation_m: f64,
    /// max |q1_1| of the flexible run (m); 0 when boom 1 has no modes.
    max_q1_1_m: f64,
    /// max |P - P_ideal| over the run (m).
    platform_max_deviation_m: f64,
    /// RMS of |P - P_ideal| over the run (m).
    platform_rms_deviation_m: f64,
    /// Larger peak-to-peak range of px and py in the residual window (m).
    residual_peak_to_peak_m: f64,
    /// The same range without the quadratic trend of px and py (m).
    residual_vibration_peak_to_peak_m: f64,
    /// max |a_P| of the platform in the residual window (m/s^2).
    residual_peak_acceleration_m_s2: f64,
    /// RMS of |a_P| in the residual window (m/s^2).
    residual_rms_acceleration_m_s2: f64,
    /// Accepted steps of the flexible run (count).
    steps: usize,
    /// Right-hand-side evaluations of the flexible run (count).
    rhs_evaluations: usize,
    /// Exact Jacobian-vector products of the flexible run (count).
    jacobian_products: usize,
    /// Wall time of the flexible run's integration (s); for two cases run in lock step
    /// ([`run_case_pair`]), that of the pair, the same for both.
    wall_time_s: f64,
    /// Largest |M| along any boom by force summation (N m).
    max_moment_n_m: f64,
    /// Its dynamic factor: over the largest static |M| of the same boom.
    max_moment_dynamic_factor: f64,
    /// Largest force on any joint or cylinder pin (N).
    max_pin_force_n: f64,
    /// Peak vertical platform speed (m/s).
    platform_speed_vertical_m_s: f64,
    /// Peak horizontal platform speed (m/s).
    platform_speed_horizontal_m_s: f64,
    /// Peak platform acceleration over the run (m/s^2).
    platform_peak_acceleration_m_s2: f64,
    /// Peak platform tilt (rad).
    platform_tilt_rad: f64,
    /// Smallest restoring moment about a tipping line (N m); an empty cell without a
    /// `[stability]` table.
    stability_margin_n_m: Option<f64>,
    /// How many design checks failed (count; their values are the columns above and in the
    /// summary of a `boomdyn run` of the case).
    failed_checks: usize,
}

/// Run one case: the flexible model with the scenario's drives and its rigid, ideally tracked
/// twin (the rigid model itself when every cylinder is passive), metrics from their comparison.
pub fn run_case(study: &Study, index: usize) -> CaseResult {
    let attempt = || -> Result<CaseMetrics, CaseFailure> {
        let scenario = study.scenario(index)?;
        let outcome = run(
            &scenario,
            &format!("case {}", index + 1),
            &mut super::run::quiet,
        )?;
        case_metrics(&outcome)
    };
    case_result(study, index, attempt)
}

/// Run two cases at once (`SetUp::run_pair`: their flexible runs in lock step, in the two
/// lanes of one program): each result is the one [`run_case`] gives it. A case that cannot be
/// set up, or a panic, sends both to [`run_case`] one after the other.
pub fn run_case_pair(study: &Study, indices: [usize; 2]) -> [CaseResult; 2] {
    let attempt = || -> Option<[Result<CaseMetrics, CaseFailure>; 2]> {
        let set_up = |i: usize| {
            let scenario = study.scenario(i).ok()?;
            SetUp::new(&scenario, &format!("case {}", i + 1)).ok()
        };
        let (a, b) = (set_up(indices[0])?, set_up(indices[1])?);
        Some(SetUp::run_pair([a, b]).map(|outcome| case_metrics(&outcome?)))
    };
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(attempt)) {
        Ok(Some([a, b])) => [
            case_result(study, indices[0], || a),
            case_result(study, indices[1], || b),
        ],
        _ => indices.map(|i| run_case(study, i)),
    }
}

/// The sweep's columns of a case's outcome (or the failure of its flexible or rigid run).
fn case_metrics(outcome: &RunOutcome) -> Result<CaseMetrics, CaseFailure> {
    let (f, r) = (&outcome.run, &outcome.ideal);
    if let Some(e) = &f.failure {
        return Err(CaseFailure::Solver(e.clone()));
    }
    if let Some(e) = &r.failure {
        return Err(CaseFailure::RigidSolver(e.clone()));
    }
    let d = compare(&f.results, &r.results);
    let m = &outcome.metrics;
    let check = |name| outcome.check(name).map_or(f64::NAN, |c| c.value);
    let e = &outcome.envelope;
    let heaviest = e
        .booms
        .iter()
        .max_by(|a, b| a.moment_n_m.value.total_cmp(&b.moment_n_m.value));
    Ok(CaseMetrics {
        t_reached_s: f.results.t_reached(),
        max_theta2_deviation_rad: d.max_theta2,
        max_px_deviation_m: d.max_px,
        max_py_deviation_m: d.max_py,
        max_q1_1_m: d.max_q1_1,
        platform_max_deviation_m: m.platform_max_deviation_m,
        platform_rms_deviation_m: m.platform_rms_deviation_m,
        residual_peak_to_peak_m: m.residual_peak_to_peak_m,
        residual_vibration_peak_to_peak_m: m.residual_vibration_peak_to_peak_m,
        residual_peak_acceleration_m_s2: m.residual_peak_acceleration_m_s2,
        residual_rms_acceleration_m_s2: m.residual_rms_acceleration_m_s2,
        max_moment_n_m: heaviest.map_or(f64::NAN, |b| b.moment_n_m.value),
        max_moment_dynamic_factor: heaviest.map_or(f64::NAN, |b| b.moment_n_m.dynamic_factor),
        max_pin_force_n: e
            .pins
            .iter()
            .map(|p| p.force_n.value)
            .fold(f64::NAN, f64::max),
        platform_speed_vertical_m_s: check(CheckName::PlatformSpeedVertical),
        platform_speed_horizontal_m_s: check(CheckName::PlatformSpeedHorizontal),
        platform_peak_acceleration_m_s2: check(CheckName::PlatformAcceleration),
        platform_tilt_rad: check(CheckName::PlatformTilt),
        stability_margin_n_m: outcome.check(CheckName::StabilityMargin).map(|c| c.value),
        failed_checks: outcome.failed_checks().count(),
        steps: f.statistics.steps,
        rhs_evaluations: f.statistics.rhs_evaluations,
        jacobian_products: f.statistics.jacobian_products,
        wall_time_s: f.wall_time,
    })
}

/// The result of case `index` from `attempt`; a panic is that case's failure, recorded like
/// any other, never the study's end.
fn case_result(
    study: &Study,
    index: usize,
    attempt: impl FnOnce() -> Result<CaseMetrics, CaseFailure>,
) -> CaseResult {
    let outcome =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(attempt)).unwrap_or_else(|panic| {
            let message = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic without a message".into());
            Err(CaseFailure::Internal(message))
        });
    CaseResult {
        index,
        inputs: study.cases.get(index).cloned().unwrap_or_default(),
        outcome,
    }
}

/// Run the cases `indices` of `study` in parallel on all cores, calling `finished(result)` as
/// each completes (from the worker threads, in no particular order). With at least two cases
/// per core, each core runs them two at a time ([`run_case_pair`]): the same results, sooner.
pub fn run_cases<E: Send>(
    study: &Study,
    indices: &[usize],
    finished: &(dyn Fn(CaseResult) -> Result<(), E> + Sync),
) -> Result<(), E> {
    // Two cases at a time on each core, in lock step ([`run_case_pair`]), where there are
    // enough cases to keep every core busy with pairs.
    if indices.len() < 2 * rayon::current_num_threads() {
        return indices
            .par_iter()
            .try_for_each(|&i| finished(run_case(study, i)));
    }
    indices.par_chunks(2).try_for_each(|pair| match *pair {
        [a, b] => run_case_pair(study, [a, b])
            .into_iter()
            .try_for_each(finished),
        _ => pair.iter().try_for_each(|&i| finished(run_case(study, i))),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn no_file(path: &Path) -> Result<Scenario, ScenarioError> {
        panic!("no base file expected, got {}", path.display())
    }

    fn study(text: &str) -> Study {
        Study::from_toml(text, "test.toml", &no_file).unwrap()
    }

    #[test]
    fn grid_list_and_hypercube_draw_the_expected_cases() {
        let g = study("sampling = \"grid\"\nbase = { preset = \"hold\" }\n[[parameters]]\nfield = \"platform.mass\"\nvalues = [100, 200]\n[[parameters]]\nfield = \"initial.theta[2]\"\nrange = [0.4, 0.6]\npoints = 3\n");
        assert_eq!(g.cases.len(), 6);
        assert_eq!(g.cases[5], vec![200.0, 0.6]);
        let s = g.scenario(4).unwrap();
        assert_eq!(s.platform.mass, 200.0);
        assert!((s.initial.theta[1] - 0.5).abs() < 1e-15);
        let l = study("sampling = \"list\"\nbase = { preset = \"hold\" }\n[[parameters]]\nfield = \"booms[2].bending_stiffness\"\nvalues = [1e8, 2e8, 3e8]\n");
        assert_eq!(l.cases.len(), 3);
        assert_eq!(l.scenario(2).unwrap().booms[1].bending_stiffness, 3e8);
        let h = study("sampling = \"latin-hypercube\"\ncount = 10\nseed = 3\nbase = { preset = \"hold\" }\n[[parameters]]\nfield = \"platform.mass\"\nrange = [100, 200]\n[[parameters]]\nfield = \"initial.theta[1]\"\nrange = [2.0, 2.2]\n");
        assert_eq!(h.cases.len(), 10);
        // One sample in each tenth of every range.
        for (p, (lo, hi)) in [(0, (100.0, 200.0)), (1, (2.0, 2.2))] {
            let mut strata: Vec<usize> = h
                .cases
                .iter()
                .map(|c| (((c[p] - lo) / (hi - lo)) * 10.0) as usize)
                .collect();
            strata.sort();
            assert_eq!(strata, (0..10).collect::<Vec<_>>());
        }
    }

    /// A controller-gain study: the hydraulic drive's fields are sweep parameters, and every
    /// row carries the residual vibration, which depends on the gain.
    #[test]
    fn a_sweep_over_a_drive_gain_reports_the_residual_vibration() {
        let st = study("sampling = \"list\"\nbase = { preset = \"unfold\" }\n[[parameters]]\nfield = \"cylinders[2].drive.position_gain\"\nvalues = [2.0, 4.0]\n");
        assert_eq!(
            st.scenario(1).unwrap().cylinders[1].drive.name(),
            "hydraulic"
        );
        let rows: Vec<CaseMetrics> = (0..2).map(|i| run_case(&st, i).outcome.unwrap()).collect();
        assert!(rows.iter().all(|r| r.residual_peak_acceleration_m_s2 > 0.0
            && r.residual_peak_acceleration_m_s2.is_finite()));
        assert_ne!(
            rows[0].residual_peak_acceleration_m_s2, rows[1].residual_peak_acceleration_m_s2,
            "the gain changes the residual"
        );
        assert!(
            rows[1].platform_max_deviation_m < rows[0].platform_max_deviation_m,
            "a higher gain tracks better: {rows:?}"
        );
    }

    #[test]
    fn a_hypercube_seed_draws_the_same_cases_and_another_seed_others() {
        let text = |seed: u64| {
            format!("sampling = \"latin-hypercube\"\ncount = 8\nseed = {seed}\nbase = {{ preset = \"hold\" }}\n[[parameters]]\nfield = \"platform.mass\"\nrange = [100, 200]\n[[parameters]]\nfield = \"initial.theta[1]\"\nrange = [2.0, 2.2]\n")
        };
        let a = study(&text(7)).cases;
        assert_eq!(a, study(&text(7)).cases);
        assert_ne!(a, study(&text(8)).cases);
        assert!(a
            .iter()
            .all(|c| (100.0..200.0).contains(&c[0]) && (2.0..2.2).contains(&c[1])));
    }

    /// A mode count of 9.2e18 in one case (it once overflowed a capacity and killed the
    /// study) is that case's error row, naming the field; the other case runs.
    #[test]
    fn an_absurd_mode_count_fails_its_case_only_and_names_the_field() {
        let st = study("sampling = \"list\"\nbase = { preset = \"hold\" }\n[[parameters]]\nfield = \"booms[1].modes\"\nvalues = [1, 9.2e18]\n[[parameters]]\nfield = \"time.t_end\"\nvalues = [0.02, 0.02]\n");
        assert!(run_case(&st, 0).outcome.is_ok());
        let e = run_case(&st, 1).outcome.unwrap_err().to_string();
        assert!(e.contains("booms[1].modes"), "{e}");
        assert!(e.contains("0 to 64"), "{e}");
    }

    /// A hypercube of 1e12 cases or a grid of 1e11 points (once out-of-memory aborts) are
    /// refused before any case is drawn.
    #[test]
    fn studies_beyond_the_case_limit_are_refused_before_drawing() {
        let e = Study::from_toml("sampling = \"latin-hypercube\"\ncount = 1000000000000\nbase = { preset = \"hold\" }\n[[parameters]]\nfield = \"platform.mass\"\nrange = [100, 200]\n", "t", &no_file).unwrap_err().to_string();
        assert!(
            e.contains("count: the study has 1000000000000 cases, more than the 10000000"),
            "{e}"
        );
        let axis =
            "[[parameters]]\nfield = \"platform.mass\"\nrange = [100, 200]\npoints = 100000\n";
        let e = Study::from_toml(
            &format!(
                "sampling = \"grid\"\nbase = {{ preset = \"hold\" }}\n{axis}{}{axis}",
                axis.replace("platform.mass", "initial.theta[1]")
            ),
            "t",
            &no_file,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("parameters: the study has 1000000000000000 cases"),
            "{e}"
        );
    }

    #[test]
    fn shards_cover_every_case_once_and_bad_specifications_are_refused() {
        let shards: Vec<Shard> = ["1/3", "2/3", "3/3"]
            .iter()
            .map(|s| s.parse().unwrap())
            .collect();
        for i in 0..10 {
            assert_eq!(
                shards.iter().filter(|s| s.contains(i)).count(),
                1,
                "case {i}"
            );
        }
        assert!(shards[1].contains(4) && !shards[1].contains(5));
        assert_eq!(shards[2].to_string(), "3/3");
        assert!(Shard::WHOLE.contains(7) && Shard::WHOLE.is_whole());
        for bad in ["0/3", "4/3", "3", "a/b", "1/0", "-1/3", ""] {
            let e = bad.parse::<Shard>().unwrap_err().to_string();
            assert!(e.contains("expected I/N with 1 <= I <= N"), "{bad}: {e}");
            assert!(e.contains(&format!("{bad:?}")), "{bad}: {e}");
        }
    }

    #[test]
    fn the_metric_columns_are_the_fields_in_order() {
        assert_eq!(CaseMetrics::NAMES.len(), 24);
        assert_eq!(CaseMetrics::NAMES[0], "t_reached_s");
        assert_eq!(CaseMetrics::NAMES[11], "steps");
        assert_eq!(CaseMetrics::NAMES[14], "wall_time_s");
        assert_eq!(CaseMetrics::NAMES[15], "max_moment_n_m");
        assert_eq!(CaseMetrics::NAMES[23], "failed_checks");
        let m = CaseMetrics {
            t_reached_s: 0.1,
            max_theta2_deviation_rad: 1e-7,
            max_px_deviation_m: 0.0,
            max_py_deviation_m: -2.5,
            max_q1_1_m: f64::NAN,
            platform_max_deviation_m: 1.0,
            platform_rms_deviation_m: 2.0,
            residual_peak_to_peak_m: 3.0,
            residual_vibration_peak_to_peak_m: 4.0,
            residual_peak_acceleration_m_s2: 5.0,
            residual_rms_acceleration_m_s2: 6.0,
            max_moment_n_m: 7.0,
            max_moment_dynamic_factor: 1.5,
            max_pin_force_n: 8.0,
            platform_speed_vertical_m_s: 0.1,
            platform_speed_horizontal_m_s: 0.2,
            platform_peak_acceleration_m_s2: 0.3,
            platform_tilt_rad: 0.01,
            stability_margin_n_m: None,
            failed_checks: 2,
            steps: 12,
            rhs_evaluations: 340,
            jacobian_products: 0,
            wall_time_s: 0.25,
        };
        let cells = m.cells();
        assert_eq!(cells.len(), CaseMetrics::NAMES.len());
        assert_eq!(
            &cells[..5],
            ["0.1", "0.0000001", "0", "-2.5", "NaN"].map(String::from)
        );
        assert_eq!(&cells[11..15], ["12", "340", "0", "0.25"].map(String::from));
        assert_eq!(&cells[22..], ["", "2"].map(String::from));
    }

    #[test]
    fn the_fingerprint_is_the_start_of_the_sha256_and_follows_the_definition() {
        assert_eq!(fingerprint("abc"), 0xba7816bf8f01cfea);
        let text = "sampling = \"list\"\nbase = { preset = \"hold\" }\n[[parameters]]\nfield = \"platform.mass\"\nvalues = [100]\n";
        assert_eq!(study(text).fingerprint, study(text).fingerprint);
        assert_ne!(
            study(text).fingerprint,
            study(&text.replace("100", "101")).fingerprint
        );
    }

    #[test]
    fn unknown_fields_and_bad_indices_are_refused_naming_them() {
        let e = Study::from_toml("sampling = \"grid\"\nbase = { preset = \"hold\" }\n[[parameters]]\nfield = \"platform.weight\"\nvalues = [1]\n", "t", &no_file).unwrap_err().to_string();
        assert!(e.contains("no field \"weight\""), "{e}");
        let e = Study::from_toml("sampling = \"grid\"\nbase = { preset = \"hold\" }\n[[parameters]]\nfield = \"booms[3].mass\"\nvalues = [1]\n", "t", &no_file).unwrap_err().to_string();
        assert!(e.contains("booms has 2 entries, no entry 3"), "{e}");
    }
}
