//! Scenario files (TOML): every parameter of one run, validated before anything runs.
//!
//! A scenario holds the arm (booms, cylinders, platform, gravity), the formulation, the initial
//! state, the time span and the solver settings. [`Scenario::validate`] checks it; inside the
//! crate `Scenario::prepare` turns it into a `PreparedRun`: the [`Arm`] with its hold preloads
//! solved, x(0), the output grid and the solver settings. Field names in errors are those of
//! the file, with 1-based indices.

use super::fields;
use crate::analysis::checks::{CheckLimits, StabilitySpec};
use crate::analysis::statics::held_pose;
use crate::control::{ControlSettings, Manoeuvre};
use crate::dynamics::Workspace;
use crate::model::{
    Arm, Attachment, Boom, Cylinder, Drive, Formulation, JointLaw, Model, ModelError, PassiveLaw,
    Platform, PointMass,
};
use crate::solve::{OutputGrid, SolverSettings};
use serde::de::{self, Deserializer, Visitor};
use serde::{Deserialize, Serialize, Serializer};

/// Why a scenario was refused.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario {path}: {source}")]
    Read {
        /// File path.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The TOML is malformed, a field is missing or unknown, or a value has the wrong type.
    #[error("scenario {origin}: {message}")]
    Parse {
        /// File path or preset name.
        origin: String,
        /// The parser's message, with line and column.
        message: String,
    },
    /// A value is not physically meaningful.
    #[error("scenario {origin}: {source}")]
    Invalid {
        /// File path or preset name.
        origin: String,
        /// What is wrong.
        source: ModelError,
    },
    /// A time or solver setting is outside its range.
    #[error("scenario {origin}: {source}")]
    Settings {
        /// File path or preset name.
        origin: String,
        /// Which setting, its value and what is allowed.
        source: SettingsError,
    },
    /// A cylinder's plan in the manoeuvre gives no reference.
    #[error("scenario {origin}: {source}")]
    Manoeuvre {
        /// File path or preset name.
        origin: String,
        /// What is wrong.
        source: crate::control::ReferenceError,
    },
    /// The scenario is valid but cannot be set up (no equilibrium, no pose for the shaper).
    #[error("scenario {origin}: {source}")]
    Setup {
        /// File path or preset name.
        origin: String,
        /// What failed.
        source: super::case::CaseError,
    },
    /// The equations of motion cannot be evaluated at the initial state (the mass matrix is not
    /// positive definite, a force is not finite): an input far beyond physical sizes, most
    /// likely the one named.
    #[error("scenario {origin}: the equations of motion cannot be evaluated at the initial state ({reason}): the most extreme input, the likely cause, is {field} = {}; expected masses, lengths, stiffnesses and forces of a real machine", crate::model::Short(*value))]
    InitialState {
        /// File path or preset name.
        origin: String,
        /// What failed in the equations.
        reason: crate::dynamics::DynamicsError,
        /// The likely culprit: the number of the arm whose decimal exponent is largest in
        /// magnitude (`platform.mass`, `booms[2].bending_stiffness`, ...).
        field: String,
        /// Its value.
        value: f64,
    },
    /// The scenario cannot be written as TOML.
    #[error("scenario {name:?} cannot be written as TOML: {message}")]
    Serialize {
        /// The scenario's name.
        name: String,
        /// The serializer's message.
        message: String,
    },
    /// No preset of that name.
    #[error("unknown preset \"{name}\": expected one of {expected}")]
    UnknownPreset {
        /// Name given.
        name: String,
        /// The names available.
        expected: String,
    },
}

/// A time or solver setting outside its range; `expected` is the field table's text
/// ([`super::fields`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SettingsError {
    /// `time.t_end`, `time.dt_out` or `solver.max_wall_time`.
    #[error("{field} = {}: expected {expected}", crate::model::Short(*value))]
    Time {
        /// Field path.
        field: &'static str,
        /// The value given (s).
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
    /// `solver.rtol` or `solver.atol`.
    #[error("{field} = {}: expected {expected}", crate::model::Short(*value))]
    Tolerance {
        /// Field path.
        field: &'static str,
        /// The value given.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
    /// The samples would not fit the memory limit.
    #[error("time.dt_out = {}: {samples} samples of {channels} channels would need about {gigabytes:.1} GB for the results and their CSV, over the limit of {limit_gib} GiB: raise time.dt_out to {dt_min:.2e} s or more, or shorten time.t_end", crate::model::Short(*dt_out))]
    Memory {
        /// The interval given (s).
        dt_out: f64,
        /// Samples over the run.
        samples: usize,
        /// Channels of the run.
        channels: usize,
        /// The estimate (GB, 1e9 bytes).
        gigabytes: f64,
        /// The limit (GiB).
        limit_gib: usize,
        /// The smallest interval that fits (s).
        dt_min: f64,
    },
    /// `solver.max_steps`.
    #[error("solver.max_steps = {value}: expected {expected}")]
    MaxSteps {
        /// The value given.
        value: usize,
        /// What is allowed.
        expected: &'static str,
    },
}

impl SettingsError {
    /// Check the time span and the solver settings against their ranges in the field table.
    pub fn check(time: &TimeSpec, solver: &SolverSettings) -> Result<(), SettingsError> {
        let time_err = |field: &'static str, value: f64| SettingsError::Time {
            field,
            value,
            expected: fields::expected(field),
        };
        let tol_err = |field: &'static str, value: f64| SettingsError::Tolerance {
            field,
            value,
            expected: fields::expected(field),
        };
        if !admitted("time.t_end", time.t_end) {
            return Err(time_err("time.t_end", time.t_end));
        }
        let dt = time.dt_out;
        if !(dt.is_finite() && dt > 0.0 && dt <= time.t_end && time.t_end / dt <= 1e8) {
            return Err(time_err("time.dt_out", dt));
        }
        let rtol = solver.rtol;
        if !(rtol.is_finite() && rtol > 0.0 && rtol < 1.0) {
            return Err(tol_err("solver.rtol", rtol));
        }
        if !admitted("solver.atol", solver.atol) {
            return Err(tol_err("solver.atol", solver.atol));
        }
        if let Some(w) = solver.max_wall_time {
            if !admitted("solver.max_wall_time", w) {
                return Err(time_err("solver.max_wall_time", w));
            }
        }
        if solver.max_steps == 0 {
            return Err(SettingsError::MaxSteps {
                value: 0,
                expected: fields::expected("solver.max_steps"),
            });
        }
        Ok(())
    }
}

/// Whether `value` is allowed for `field` by its [`fields::Allowed`] range (a field whose range
/// is checked in code admits everything here).
fn admitted(field: &str, value: f64) -> bool {
    fields::lookup(field)
        .and_then(|f| f.allowed.admits(value))
        .unwrap_or(true)
}

/// `value` checked against the range of `field` (a path of the file, indices from 1) in the
/// field table, with the table's "expected ..." text.
fn in_range(field: String, value: f64) -> Result<(), ModelError> {
    if admitted(&field, value) {
        Ok(())
    } else {
        let expected = fields::expected(&field);
        Err(ModelError::OutOfRange {
            field,
            value,
            expected,
        })
    }
}

/// A parser message with its quoted source line cut to a window of [`EXCERPT`] characters around
/// the caret (with an ellipsis where it is cut), so that a long line (a 50 MB one-line file)
/// is not echoed whole.
fn short_excerpt(message: &str) -> String {
    let lines: Vec<&str> = message.lines().collect();
    // The caret line: " | " and then spaces up to '^'.
    let caret = lines
        .iter()
        .find_map(|l| l.split_once('|').and_then(|(_, r)| r.find('^')));
    let Some(column) = caret else {
        return lines
            .iter()
            .map(|l| cut(l, 0))
            .collect::<Vec<_>>()
            .join("\n");
    };
    let start = column.saturating_sub(EXCERPT / 2);
    lines
        .iter()
        .map(|l| match l.split_once('|') {
            // Every gutter line (source and caret) moves by the same start, so that the caret
            // stays under the error.
            Some((gutter, rest)) if start > 0 || rest.chars().count() > EXCERPT => {
                format!("{gutter}|{}", cut(rest, start))
            }
            _ => cut(l, 0),
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The characters of an excerpt line shown around the caret.
const EXCERPT: usize = 100;

/// `EXCERPT` characters of `line` from character `start`, with an ellipsis for what is cut.
fn cut(line: &str, start: usize) -> String {
    let n = line.chars().count();
    if n <= EXCERPT && start == 0 {
        return line.to_string();
    }
    let body: String = line.chars().skip(start).take(EXCERPT).collect();
    let head = if start > 0 { "…" } else { "" };
    let tail = if start + EXCERPT < n { "…" } else { "" };
    format!("{head}{body}{tail}")
}

/// The largest initial angle |theta_k| (rad): two turns.
const MAX_ANGLE: f64 = 4.0 * std::f64::consts::PI;

/// The largest initial deflection as a share of its boom's length: beyond it the linear beam
/// (small deflections, no foreshortening) describes nothing real.
const MAX_DEFLECTION: f64 = 0.1;

/// An optional pair [a, b] that is exactly two numbers: serde's fixed-size arrays read the first
/// two entries of a longer array and drop the rest, which would run `ground = [x, y, z]` with z
/// silently ignored.
pub(crate) fn two_numbers<'de, D: Deserializer<'de>>(d: D) -> Result<Option<[f64; 2]>, D::Error> {
    match Option::<Vec<f64>>::deserialize(d)? {
        None => Ok(None),
        Some(v) if v.len() == 2 => Ok(Some([v[0], v[1]])),
        Some(v) => Err(de::Error::invalid_length(v.len(), &"exactly two numbers")),
    }
}

/// The preload f0 of a cylinder: a force, or `"hold"` for the static hold force of the rigid arm
/// at the initial pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Preload {
    /// Solve f0 from the rigid statics at the initial pose.
    Hold,
    /// A given force (N).
    Force(f64),
}

impl Serialize for Preload {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Preload::Hold => s.serialize_str("hold"),
            Preload::Force(f) => s.serialize_f64(*f),
        }
    }
}

impl<'de> Deserialize<'de> for Preload {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Preload;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a force in N or the string \"hold\"")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Preload, E> {
                Ok(Preload::Force(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Preload, E> {
                Ok(Preload::Force(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Preload, E> {
                Ok(Preload::Force(v as f64))
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Preload, E> {
                if v == "hold" {
                    Ok(Preload::Hold)
                } else {
                    Err(E::invalid_value(de::Unexpected::Str(v), &self))
                }
            }
        }
        d.deserialize_any(V)
    }
}

/// Where a cylinder end sits: `{ ground = [x, y] }` (m) or `{ boom = k, at = x }` (k from 1, x in m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct AttachmentSpec {
    /// Fixed point in the inertial frame (m).
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "two_numbers"
    )]
    pub ground: Option<[f64; 2]>,
    /// Boom number, from 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boom: Option<usize>,
    /// Abscissa along that boom's chord (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at: Option<f64>,
}

/// A point mass of the scenario: `{ boom = k, at = x, mass = m, inertia = J }` (k from 1; m,
/// kg, kg m^2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointMassSpec {
    /// Boom number, from 1.
    pub boom: usize,
    /// Abscissa from the boom's base joint (m).
    pub at: f64,
    /// Mass (kg).
    pub mass: f64,
    /// Moment of inertia about its own centre (kg m^2).
    #[serde(default)]
    pub inertia: f64,
}

/// A joint's rotational spring and damper: `{ joint = k, stiffness, damping }` (k from 1; joint
/// k joins boom k to what is inside it). The spring is relaxed at the initial relative angle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    /// Joint number, from 1.
    pub joint: usize,
    /// Rotational stiffness (N m/rad).
    #[serde(default)]
    pub stiffness: f64,
    /// Rotational viscous damping (N m s/rad).
    #[serde(default)]
    pub damping: f64,
}

/// A cylinder of the scenario: its two ends, its drive, and the seed's passive law (eq. 10).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CylinderSpec {
    /// Barrel end.
    pub base: AttachmentSpec,
    /// Rod end.
    pub rod: AttachmentSpec,
    /// f0 (N) or "hold"; for stroke and hydraulic drives the force at t = 0, which sets the
    /// initial chamber pressures.
    pub preload: Preload,
    /// c (N/m); passive drives only, required there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiffness: Option<f64>,
    /// d (N s/m); passive drives only, required there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping: Option<f64>,
    /// m_y (kg).
    pub piston_mass: f64,
    /// Length where the spring is relaxed (m); the initial length when omitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub free_length: Option<f64>,
    /// Oil-column stiffness when locked (N/m), for modal analysis with locked cylinders;
    /// [`crate::model::DEFAULT_LOCKED_STIFFNESS`] when omitted (hydraulic drives compute theirs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub locked_stiffness: Option<f64>,
    /// `{ kind = "passive" }` (default), `{ kind = "stroke" }` or `{ kind = "hydraulic", ... }`.
    #[serde(default, skip_serializing_if = "is_passive")]
    pub drive: Drive,
}

fn is_passive(d: &Drive) -> bool {
    d.is_passive()
}

/// Output time span.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeSpec {
    /// End time (s), > 0.
    pub t_end: f64,
    /// Output interval (s), 0 < dt_out <= t_end.
    pub dt_out: f64,
}

/// Initial state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSpec {
    /// Absolute chord angles theta_k (rad), one per boom.
    pub theta: Vec<f64>,
    /// Angular velocities (rad/s), one per boom.
    pub dtheta: Vec<f64>,
    /// Modal coordinates (m), one list per boom; zeros when omitted.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub q: Vec<Vec<f64>>,
    /// Modal velocities (m/s), one list per boom; zeros when omitted.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub dq: Vec<Vec<f64>>,
    /// Start each formulation from its own static equilibrium at `theta` (deflected booms,
    /// preloads that hold them), so that only the manoeuvre excites vibration; `q` and `dq`
    /// must then be omitted and `dtheta` be zero.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub at_equilibrium: bool,
}

/// A complete scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name (the preset's name, or free text).
    #[serde(default)]
    pub name: String,
    /// One line on what the scenario is for.
    #[serde(default)]
    pub description: String,
    /// Equations: "full", "paper" or "rigid".
    pub formulation: Formulation,
    /// g (m/s^2) along -Y.
    pub gravity: f64,
    /// Time span and sampling.
    pub time: TimeSpec,
    /// Solver settings.
    pub solver: SolverSettings,
    /// Platform.
    pub platform: Platform,
    /// Booms from the turret outwards.
    pub booms: Vec<Boom>,
    /// Cylinders.
    #[serde(default)]
    pub cylinders: Vec<CylinderSpec>,
    /// Point masses on the booms.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub point_masses: Vec<PointMassSpec>,
    /// Joint springs and dampers (only where wanted; a joint no cylinder spans is a free pin).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub joints: Vec<JointSpec>,
    /// Initial state.
    pub initial: InitialSpec,
    /// Reference motion of the driven cylinders, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub manoeuvre: Option<Manoeuvre>,
    /// Input shaping and active damping.
    #[serde(default, skip_serializing_if = "is_default_control")]
    pub control: ControlSettings,
    /// Limits of the design checks (EN 280-1 defaults where it gives a value).
    #[serde(default, skip_serializing_if = "is_default_checks")]
    pub checks: CheckLimits,
    /// The chassis and the loads of the stability check; none: no stability check.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stability: Option<StabilitySpec>,
}

fn is_default_checks(c: &CheckLimits) -> bool {
    *c == CheckLimits::default()
}

fn is_default_control(c: &ControlSettings) -> bool {
    *c == ControlSettings::default()
}

/// A validated scenario, ready to compile and run.
#[derive(Debug, Clone)]
pub(crate) struct PreparedRun {
    /// The arm with preloads and free lengths resolved.
    pub arm: Arm,
    /// Formulation asked for.
    pub formulation: Formulation,
    /// z(0) (rad, m).
    pub z0: Vec<f64>,
    /// z'(0) (rad/s, m/s).
    pub zdot0: Vec<f64>,
    /// Output grid.
    pub grid: OutputGrid,
    /// Solver settings.
    pub solver: SolverSettings,
    /// Start from each formulation's static equilibrium.
    pub at_equilibrium: bool,
    /// Reference motion of the driven cylinders (one plan per cylinder, holding when empty).
    pub manoeuvre: Manoeuvre,
    /// Input shaping and active damping.
    pub control: ControlSettings,
    /// Limits of the design checks.
    pub checks: CheckLimits,
    /// The stability check, if any.
    pub stability: Option<StabilitySpec>,
}

impl PreparedRun {
    /// x(0) = [z(0), z'(0)] for a model of `formulation` (a rigid model drops the modal parts;
    /// correction modes start at rest, q = 0).
    pub fn initial_state(&self, model: &Model) -> Vec<f64> {
        let (mut z, zd) = model_layout(model, &self.arm.booms, &self.z0, &self.zdot0);
        z.extend(zd);
        z
    }
}

/// z and z' in the coordinates of `model` from values laid out by `booms` (the angles, then each
/// boom's `modes` dynamic modal values): a rigid model drops the modal parts, and correction
/// modes start at rest (q = 0).
pub(crate) fn model_layout(
    model: &Model,
    booms: &[Boom],
    z0: &[f64],
    zdot0: &[f64],
) -> (Vec<f64>, Vec<f64>) {
    let nb = booms.len();
    let mut z = z0[..nb].to_vec();
    let mut zd = zdot0[..nb].to_vec();
    let mut offset = nb;
    for (b, original) in model.booms.iter().zip(booms) {
        let dynamic = b.basis.dynamic_modes();
        z.extend_from_slice(&z0[offset..offset + dynamic]);
        zd.extend_from_slice(&zdot0[offset..offset + dynamic]);
        z.extend(std::iter::repeat_n(0.0, b.modes - dynamic));
        zd.extend(std::iter::repeat_n(0.0, b.modes - dynamic));
        offset += original.modes;
    }
    (z, zd)
}

fn invalid(origin: &str) -> impl Fn(ModelError) -> ScenarioError + '_ {
    move |source| ScenarioError::Invalid {
        origin: origin.to_string(),
        source,
    }
}

impl Scenario {
    /// Parse TOML text; `origin` names the source in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        toml::from_str(text).map_err(|e| ScenarioError::Parse {
            origin: origin.to_string(),
            message: short_excerpt(e.to_string().trim_end()),
        })
    }

    /// Parse a scenario from TOML text (the format of scenario files, see `boomdyn config`).
    pub fn from_toml_str(text: &str) -> Result<Scenario, ScenarioError> {
        Scenario::from_toml(text, "TOML text")
    }

    /// The scenario as TOML that [`Scenario::from_toml_str`] and `boomdyn run` read back to
    /// the same scenario (plain; `boomdyn config` prints it with a comment on every field).
    pub fn to_toml(&self) -> Result<String, ScenarioError> {
        toml::to_string(self).map_err(|e| ScenarioError::Serialize {
            name: self.name.clone(),
            message: e.to_string(),
        })
    }

    /// The number of the arm's description farthest from unit size on a log scale (the largest
    /// |log10 |v||, zeros left out): the likely cause when the equations fail at the initial
    /// state. The time, solver, checks and stability settings do not enter the equations and
    /// are not considered. Paths as in error messages, 1-based: `booms[2].mass`, `initial.q[1][2]`.
    pub(crate) fn extreme_input(&self) -> Option<(String, f64)> {
        fn walk(path: String, v: &toml::Value, best: &mut Option<(String, f64)>) {
            let number = match v {
                toml::Value::Float(x) => *x,
                toml::Value::Integer(i) => *i as f64,
                toml::Value::Table(t) => {
                    for (k, v) in t {
                        let sep = if path.is_empty() { "" } else { "." };
                        walk(format!("{path}{sep}{k}"), v, best);
                    }
                    return;
                }
                toml::Value::Array(a) => {
                    for (i, v) in a.iter().enumerate() {
                        walk(format!("{path}[{}]", i + 1), v, best);
                    }
                    return;
                }
                _ => return,
            };
            if number == 0.0 {
                return;
            }
            let size = |x: f64| match x.is_finite() {
                true => x.abs().log10().abs(),
                false => f64::INFINITY,
            };
            if best.as_ref().is_none_or(|(_, b)| size(number) > size(*b)) {
                *best = Some((path, number));
            }
        }
        let toml::Value::Table(mut table) = toml::Value::try_from(self).ok()? else {
            return None;
        };
        for settings in [
            "time",
            "solver",
            "checks",
            "stability",
            "name",
            "description",
        ] {
            table.remove(settings);
        }
        let mut best = None;
        walk(String::new(), &toml::Value::Table(table), &mut best);
        best
    }

    /// The scenario with `overrides` applied (those given replace the scenario's values).
    pub fn with(mut self, overrides: &Overrides) -> Scenario {
        overrides.apply(&mut self);
        self
    }

    /// Set every boom's mode count to `modes`, resizing given initial modal values with zeros
    /// (left as they are for a count beyond [`crate::model::MAX_MODES`], which validation
    /// refuses, and where cutting them would drop a nonzero value, which validation refuses as
    /// too many entries).
    pub fn set_modes(&mut self, modes: usize) {
        for b in &mut self.booms {
            b.modes = modes;
        }
        if modes > crate::model::MAX_MODES {
            return;
        }
        for list in [&mut self.initial.q, &mut self.initial.dq] {
            for v in list.iter_mut() {
                // Never drop a given nonzero value: the list is then left as it is and
                // validation says that it has more entries than modes.
                if v.iter().skip(modes).all(|x| *x == 0.0) {
                    v.resize(modes, 0.0);
                }
            }
        }
    }

    /// Check every field and that the case can be set up without running anything: the
    /// cylinder lengths and hold forces, the manoeuvre and control settings, and both runs of a
    /// case (the scenario's formulation with its drives, and the rigid, ideally tracked twin):
    /// equilibrium start, hydraulic rest states and strokes, shaper tuning. `origin` names the
    /// scenario in errors (a file path or a preset name).
    pub fn validate(&self, origin: &str) -> Result<(), ScenarioError> {
        super::run::SetUp::new(self, origin).map(|_| ())
    }

    /// Validate everything and resolve preloads and free lengths. `origin` names the source.
    pub(crate) fn prepare(&self, origin: &str) -> Result<PreparedRun, ScenarioError> {
        let err = invalid(origin);
        let nb = self.booms.len();
        let t = &self.time;
        SettingsError::check(t, &self.solver).map_err(|source| ScenarioError::Settings {
            origin: origin.to_string(),
            source,
        })?;
        let len = |field: &str, found: usize, expected: usize, why: &'static str| {
            if found == expected {
                Ok(())
            } else {
                Err(err(ModelError::WrongLength {
                    field: field.into(),
                    found,
                    expected,
                    why,
                }))
            }
        };
        // Mode counts size the state: checked before anything is allocated from them.
        for (i, b) in self.booms.iter().enumerate() {
            crate::model::mode_count(format!("booms[{}].modes", i + 1), b.modes).map_err(&err)?;
        }
        len(
            "initial.theta",
            self.initial.theta.len(),
            nb,
            "one angle per boom",
        )?;
        len(
            "initial.dtheta",
            self.initial.dtheta.len(),
            nb,
            "one angular velocity per boom",
        )?;
        for (i, v) in self.initial.theta.iter().enumerate() {
            // More than two turns is a typo or degrees, not a pose.
            if !(v.is_finite() && v.abs() <= MAX_ANGLE) {
                return Err(err(ModelError::OutOfRange {
                    field: format!("initial.theta[{}]", i + 1),
                    value: *v,
                    expected: fields::expected("initial.theta"),
                }));
            }
        }
        for (i, v) in self.initial.dtheta.iter().enumerate() {
            in_range(format!("initial.dtheta[{}]", i + 1), *v).map_err(&err)?;
        }
        let mut z0 = self.initial.theta.clone();
        let mut zdot0 = self.initial.dtheta.clone();
        for (name, list, out) in [
            ("q", &self.initial.q, &mut z0),
            ("dq", &self.initial.dq, &mut zdot0),
        ] {
            if !list.is_empty() {
                len(
                    &format!("initial.{name}"),
                    list.len(),
                    nb,
                    "one list per boom",
                )?;
            }
            for (k, b) in self.booms.iter().enumerate() {
                match list.get(k) {
                    Some(v) => {
                        len(
                            &format!("initial.{name}[{}]", k + 1),
                            v.len(),
                            b.modes,
                            "one value per mode of that boom",
                        )?;
                        for (p, x) in v.iter().enumerate() {
                            if !x.is_finite() {
                                return Err(err(ModelError::OutOfRange {
                                    field: format!("initial.{name}[{}][{}]", k + 1, p + 1),
                                    value: *x,
                                    expected: "a finite number",
                                }));
                            }
                        }
                        out.extend_from_slice(v);
                    }
                    None => out.extend(std::iter::repeat_n(0.0, b.modes)),
                }
            }
        }
        let mut cylinders = Vec::with_capacity(self.cylinders.len());
        for (j, c) in self.cylinders.iter().enumerate() {
            let attach = |end: &str, a: &AttachmentSpec| -> Result<Attachment, ScenarioError> {
                let field = format!("cylinders[{}].{end}", j + 1);
                match (a.ground, a.boom, a.at) {
                    (Some([x, y]), None, None) => Ok(Attachment::Ground { x, y }),
                    (None, Some(boom), Some(abscissa)) => {
                        if boom == 0 || boom > nb {
                            return Err(err(ModelError::NoSuchBoom {
                                field: format!("{field}.boom"),
                                boom,
                                count: nb,
                            }));
                        }
                        Ok(Attachment::Boom {
                            boom: boom - 1,
                            abscissa,
                        })
                    }
                    _ => Err(err(ModelError::Invalid {
                        field,
                        message: "expected either { ground = [x, y] } or { boom = k, at = x }"
                            .into(),
                    })),
                }
            };
            let preload = match c.preload {
                Preload::Force(f) => f,
                Preload::Hold => 0.0,
            };
            let field = |name: &str| format!("cylinders[{}].{name}", j + 1);
            let passive_only = |name: &str, v: Option<f64>| -> Result<f64, ScenarioError> {
                match (&c.drive, v) {
                    (Drive::Passive {}, Some(v)) => Ok(v),
                    (Drive::Passive {}, None) => Err(err(ModelError::Invalid {
                        field: field(name),
                        message: "missing: a passive cylinder needs stiffness and damping".into(),
                    })),
                    (_, None) => Ok(0.0),
                    (d, Some(_)) => Err(err(ModelError::Invalid {
                        field: field(name),
                        message: format!(
                            "only for passive drives: this cylinder has drive kind \"{}\"",
                            d.name()
                        ),
                    })),
                }
            };
            let stiffness = passive_only("stiffness", c.stiffness)?;
            let damping = passive_only("damping", c.damping)?;
            cylinders.push(Cylinder {
                base: attach("base", &c.base)?,
                rod: attach("rod", &c.rod)?,
                law: PassiveLaw {
                    preload,
                    stiffness,
                    damping,
                    piston_mass: c.piston_mass,
                    // Placeholder until the initial length is known; validated below.
                    free_length: c.free_length.unwrap_or(1.0),
                },
                locked_stiffness: c
                    .locked_stiffness
                    .unwrap_or(crate::model::DEFAULT_LOCKED_STIFFNESS),
                drive: c.drive.clone(),
            });
        }
        let number = |field: String, k: usize| {
            if k == 0 || k > nb {
                Err(err(ModelError::NoSuchBoom {
                    field,
                    boom: k,
                    count: nb,
                }))
            } else {
                Ok(k - 1)
            }
        };
        let mut point_masses = Vec::with_capacity(self.point_masses.len());
        for (i, p) in self.point_masses.iter().enumerate() {
            point_masses.push(PointMass {
                boom: number(format!("point_masses[{}].boom", i + 1), p.boom)?,
                abscissa: p.at,
                mass: p.mass,
                inertia: p.inertia,
            });
        }
        let mut joints = Vec::with_capacity(self.joints.len());
        for (i, j) in self.joints.iter().enumerate() {
            joints.push(JointLaw {
                joint: number(format!("joints[{}].joint", i + 1), j.joint)?,
                stiffness: j.stiffness,
                damping: j.damping,
                // Set from the initial state below.
                reference_angle: 0.0,
            });
        }
        let mut arm = Arm {
            booms: self.booms.clone(),
            cylinders,
            platform: self.platform,
            gravity: self.gravity,
            point_masses,
            joints,
        };
        crate::model::validate(&arm).map_err(&err)?;
        self.check_design().map_err(&err)?;
        // Initial cylinder lengths from the exact kinematics of the initial state.
        let model = Model::compile(&arm, Formulation::Full).map_err(&err)?;
        self.check_memory(&model)
            .map_err(|source| ScenarioError::Settings {
                origin: origin.to_string(),
                source,
            })?;
        let mut ws = Workspace::new(&model);
        let (z, zdot) = model_layout(&model, &arm.booms, &z0, &zdot0);
        for (k, b) in arm.booms.iter().enumerate() {
            let v = model.boom_max_deflection(&z, k);
            if v.is_nan() || v > MAX_DEFLECTION * b.length {
                return Err(err(ModelError::Invalid {
                    field: format!("initial.q[{}]", k + 1),
                    message: format!(
                        "a deflection of {} m on boom {} of {} m: expected at most {} % of the \
                         boom's length (the beam model is linear in the deflection)",
                        crate::model::Short(v),
                        k + 1,
                        crate::model::Short(b.length),
                        100.0 * MAX_DEFLECTION
                    ),
                }));
            }
        }
        // The joint springs are relaxed at the relative rotations of the initial state as given.
        for (law, (_, r, _, _)) in arm.joints.iter_mut().zip(model.joint_moments(&z, &zdot)) {
            law.reference_angle = r;
        }
        let hold: Vec<bool> = self
            .cylinders
            .iter()
            .map(|c| c.preload == Preload::Hold)
            .collect();
        let mut states = model.cylinder_states(&z, &zdot, &mut ws);
        // With free joints the hold moves the free links to where they hang, which moves the
        // cylinders beyond them: their initial lengths (and unset free lengths) follow the held
        // pose, until it stops moving (two passes unless a cylinder spring is stiff).
        for pass in 0.. {
            for (j, (c, s)) in arm.cylinders.iter_mut().zip(&states).enumerate() {
                if s.length.is_nan() || s.length <= 1e-9 {
                    return Err(err(ModelError::ZeroLengthCylinder {
                        cylinder: j + 1,
                        length: s.length,
                    }));
                }
                if self.cylinders[j].free_length.is_none() {
                    c.law.free_length = s.length;
                }
            }
            if !hold.contains(&true) {
                break;
            }
            let (pose, preloads) = held_pose(&arm, &z0[..nb], &hold).map_err(&err)?;
            for (c, f0) in arm.cylinders.iter_mut().zip(preloads) {
                c.law.preload = f0;
            }
            let moved = pose.iter().zip(&z0).any(|(a, b)| (a - b).abs() > 1e-12);
            if !moved || pass == 20 {
                break;
            }
            z0[..nb].copy_from_slice(&pose);
            let (z, zdot) = model_layout(&model, &arm.booms, &z0, &zdot0);
            states = model.cylinder_states(&z, &zdot, &mut ws);
        }
        let manoeuvre = self.manoeuvre.clone().unwrap_or_default();
        self.check_drives(&arm, &manoeuvre, &states, origin, &err)?;
        Ok(PreparedRun {
            arm,
            formulation: self.formulation,
            z0,
            zdot0,
            grid: OutputGrid {
                t_end: t.t_end,
                dt_out: t.dt_out,
            },
            solver: self.solver,
            at_equilibrium: self.initial.at_equilibrium,
            manoeuvre,
            control: self.control.clone(),
            checks: self.checks,
            stability: self.stability,
        })
    }

    /// Check the boom sections, the limits of the checks and the stability data against their
    /// ranges in the field table.
    fn check_design(&self) -> Result<(), ModelError> {
        for (k, b) in self.booms.iter().enumerate() {
            if let Some(section) = &b.section {
                let f = |name: &str| format!("booms[{}].section.{name}", k + 1);
                in_range(f("area"), section.area)?;
                in_range(f("section_modulus"), section.section_modulus)?;
            }
        }
        let c = &self.checks;
        for (name, v) in [
            ("platform_speed_vertical", c.platform_speed_vertical),
            ("platform_speed_horizontal", c.platform_speed_horizontal),
            ("platform_acceleration", c.platform_acceleration),
            ("platform_tilt", c.platform_tilt),
            ("residual_peak_to_peak", c.residual_peak_to_peak),
            ("residual_peak_acceleration", c.residual_peak_acceleration),
        ] {
            in_range(format!("checks.{name}"), v)?;
        }
        if let Some(s) = &self.stability {
            for (name, v) in [
                ("chassis_mass", s.chassis_mass),
                (
                    "chassis_centre_of_gravity[1]",
                    s.chassis_centre_of_gravity[0],
                ),
                (
                    "chassis_centre_of_gravity[2]",
                    s.chassis_centre_of_gravity[1],
                ),
                ("ground_level", s.ground_level),
                ("wind_speed", s.wind_speed),
                ("air_density", s.air_density),
                ("platform_drag_area", s.platform_drag_area),
                ("boom_drag_width", s.boom_drag_width),
                ("manual_force", s.manual_force),
                ("manual_force_height", s.manual_force_height),
            ] {
                in_range(format!("stability.{name}"), v)?;
            }
            let [rear, front] = s.tipping_lines;
            let expected = fields::expected("stability.tipping_lines");
            for (i, v) in [rear, front].into_iter().enumerate() {
                if !v.is_finite() || (i == 1 && v <= rear) {
                    return Err(ModelError::OutOfRange {
                        field: format!("stability.tipping_lines[{}]", i + 1),
                        value: v,
                        expected,
                    });
                }
            }
        }
        Ok(())
    }
}

/// The most memory the samples of one case may take (bytes): both runs' channels and the CSV
/// text of the run (2 GiB, within reach of a laptop; a finer record is a shorter run).
pub const MAX_RESULT_BYTES: usize = 2 << 30;

impl Scenario {
    /// Refuse an output grid whose samples would not fit [`MAX_RESULT_BYTES`]: per sample, 8
    /// bytes for every channel of the run (the columns of `model`'s results: the full
    /// formulation, an upper bound for the rigid one, and its accelerations) and of its rigid
    /// twin (the same without the modal coordinates and rates), and about 24 bytes of CSV text
    /// for every channel of the run. Checked before the samples are allocated.
    fn check_memory(&self, model: &Model) -> Result<(), SettingsError> {
        let channels = crate::simulation::Results::for_model(model, 0)
            .columns()
            .len();
        let twin = channels - 2 * (model.coordinates() - model.booms.len());
        // The accelerations z'' recorded beside the columns (for the internal loads, which are
        // computed and written sample by sample, never stored): one per coordinate, the twin's
        // angles alone.
        let accelerations = model.coordinates() + model.booms.len();
        let per_sample = 8 * (channels + twin + accelerations) + 24 * channels;
        let grid = OutputGrid {
            t_end: self.time.t_end,
            dt_out: self.time.dt_out,
        };
        let samples = grid.len();
        let bytes = samples as f64 * per_sample as f64;
        if bytes <= MAX_RESULT_BYTES as f64 {
            return Ok(());
        }
        Err(SettingsError::Memory {
            dt_out: self.time.dt_out,
            samples,
            channels,
            gigabytes: bytes / 1e9,
            limit_gib: MAX_RESULT_BYTES >> 30,
            dt_min: self.time.t_end * per_sample as f64 / MAX_RESULT_BYTES as f64,
        })
    }

    /// Check the manoeuvre, the control settings and the equilibrium start against the arm.
    fn check_drives(
        &self,
        arm: &Arm,
        manoeuvre: &Manoeuvre,
        states: &[crate::dynamics::CylinderState],
        origin: &str,
        err: &impl Fn(ModelError) -> ScenarioError,
    ) -> Result<(), ScenarioError> {
        let invalid = |field: String, message: String| err(ModelError::Invalid { field, message });
        let nc = arm.cylinders.len();
        if manoeuvre.cylinders.len() > nc {
            return Err(err(ModelError::WrongLength {
                field: "manoeuvre.cylinders".into(),
                found: manoeuvre.cylinders.len(),
                expected: nc,
                why: "at most one plan per cylinder",
            }));
        }
        // The first cylinder driven by an open-loop command, which follows no reference.
        let commanded = arm
            .cylinders
            .iter()
            .position(|c| matches!(&c.drive, Drive::Hydraulic(h) if h.command.is_some()));
        for (j, plan) in manoeuvre.cylinders.iter().enumerate() {
            let field = format!("manoeuvre.cylinders[{}]", j + 1);
            if !plan.segments.is_empty() && arm.cylinders[j].drive.is_passive() {
                return Err(invalid(
                    field,
                    "cylinder has a passive drive, which cannot follow a reference: give it drive = { kind = \"stroke\" } or a hydraulic drive".into(),
                ));
            }
            if !plan.segments.is_empty()
                && matches!(&arm.cylinders[j].drive, Drive::Hydraulic(h) if h.command.is_some())
            {
                return Err(invalid(
                    field,
                    format!("cylinder {} is driven by its open-loop cylinders[{}].drive.command, which follows no reference: expected an empty plan for it, or a position controller instead of the command", j + 1, j + 1),
                ));
            }
            crate::control::Reference::new(
                arm,
                j,
                plan,
                states[j].length,
                &self.initial.theta,
                &field,
            )
            .map_err(|source| ScenarioError::Manoeuvre {
                origin: origin.to_string(),
                source,
            })?;
        }
        if let Some(t) = manoeuvre.stop_time {
            in_range("manoeuvre.stop_time".into(), t).map_err(err)?;
        }
        let control = &self.control;
        if let Some(j) = commanded {
            let field = if control.shaper != crate::control::ShaperChoice::None {
                Some("control.shaper")
            } else if !control.compensation.is_none() {
                Some("control.compensation")
            } else {
                None
            };
            if let Some(field) = field {
                return Err(invalid(
                    field.into(),
                    format!("shapes or compensates references, but cylinder {} is driven by an open-loop cylinders[{}].drive.command, which follows none: expected \"none\" with open-loop commands", j + 1, j + 1),
                ));
            }
        }
        if control.shaper != crate::control::ShaperChoice::None {
            if manoeuvre.cylinders.iter().all(|p| p.segments.is_empty()) {
                return Err(invalid(
                    "control.shaper".into(),
                    format!("= \"{}\" but there is no manoeuvre to shape: expected \"none\" or a [manoeuvre] table", control.shaper.name()),
                ));
            }
            if control.shaped_modes == 0 || control.shaped_modes > 4 {
                return Err(err(ModelError::OutOfRange {
                    field: "control.shaped_modes".into(),
                    value: control.shaped_modes as f64,
                    expected: fields::expected("control.shaped_modes"),
                }));
            }
        }
        if !control.compensation.is_none() {
            let driven = arm
                .cylinders
                .iter()
                .filter(|c| !c.drive.is_passive())
                .count();
            let booms = arm.booms.len();
            if driven != booms {
                return Err(invalid(
                    "control.compensation".into(),
                    format!("= \"{}\" with {driven} driven cylinders for {booms} booms: expected \"none\", or one stroke or hydraulic cylinder per boom (their references place the arm)", control.compensation.name()),
                ));
            }
        }
        if let Some(a) = &control.active_damping {
            if a.gains.len() != nc {
                return Err(err(ModelError::WrongLength {
                    field: "control.active_damping.gains".into(),
                    found: a.gains.len(),
                    expected: nc,
                    why: "one gain per cylinder",
                }));
            }
            for (j, g) in a.gains.iter().enumerate() {
                in_range(format!("control.active_damping.gains[{}]", j + 1), *g).map_err(err)?;
            }
            in_range(
                "control.active_damping.highpass_time".into(),
                a.highpass_time,
            )
            .map_err(err)?;
            if !arm
                .cylinders
                .iter()
                .any(|c| matches!(c.drive, Drive::Hydraulic(_)))
            {
                return Err(invalid(
                    "control.active_damping".into(),
                    "acts through the valves, but no cylinder has a hydraulic drive".into(),
                ));
            }
        }
        if self.initial.at_equilibrium {
            let moving = self.initial.dtheta.iter().any(|v| *v != 0.0);
            if moving || !self.initial.q.is_empty() || !self.initial.dq.is_empty() {
                return Err(invalid(
                    "initial.at_equilibrium".into(),
                    "starts at rest in the static deflection: expected dtheta = 0 and no q or dq"
                        .into(),
                ));
            }
        }
        Ok(())
    }
}

impl PreparedRun {
    /// Set up `formulation` with the scenario's drives (`PreparedRun::case`) and simulate it
    /// from its initial state over the grid with the solver settings; `progress(t)` is called
    /// at every sample.
    pub fn simulate(
        &self,
        formulation: Formulation,
        progress: &mut dyn FnMut(f64) -> std::ops::ControlFlow<()>,
    ) -> Result<(Model, crate::simulation::RunResult), super::case::CaseError> {
        let case = self.case(formulation, super::case::Drives::AsGiven)?;
        let run = case.simulate(self.grid, &self.solver, progress)?;
        Ok((case.model, run))
    }
}

/// The settings a command line (`--modes`, `--t-end`, ...) or a script (`boomdyn.run(...,
/// t_end=2.0)`) overrides in a scenario; `None` keeps the scenario's own. Applied as given: the
/// scenario's validation checks the values.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    /// Equations: full, paper or rigid.
    pub formulation: Option<Formulation>,
    /// Ritz modes per boom, for every boom.
    pub modes: Option<usize>,
    /// Structural damping ratio of every mode of every boom (1).
    pub damping_ratio: Option<f64>,
    /// End time (s).
    pub t_end: Option<f64>,
    /// Output interval (s).
    pub dt_out: Option<f64>,
    /// Relative tolerance of the solver (1).
    pub rtol: Option<f64>,
    /// Absolute tolerance of the solver (units of the state).
    pub atol: Option<f64>,
    /// Integration method.
    pub method: Option<crate::solve::Method>,
    /// Input shaper of the manoeuvre.
    pub shaper: Option<crate::control::ShaperChoice>,
    /// Lowest modes the shaper cancels.
    pub shaped_modes: Option<usize>,
    /// Deflection compensation of the references.
    pub compensation: Option<crate::control::Compensation>,
    /// Wall-time limit of each integration (s).
    pub max_wall_time: Option<f64>,
}

impl Overrides {
    /// Replace the scenario's values by those given.
    pub fn apply(&self, s: &mut Scenario) {
        if let Some(f) = self.formulation {
            s.formulation = f;
        }
        if let Some(n) = self.modes {
            s.set_modes(n);
        }
        if let Some(z) = self.damping_ratio {
            for b in &mut s.booms {
                b.damping_ratio = z;
            }
        }
        if let Some(t) = self.t_end {
            s.time.t_end = t;
        }
        if let Some(dt) = self.dt_out {
            s.time.dt_out = dt;
        }
        if let Some(x) = self.rtol {
            s.solver.rtol = x;
        }
        if let Some(x) = self.atol {
            s.solver.atol = x;
        }
        if let Some(m) = self.method {
            s.solver.method = m;
        }
        if let Some(k) = self.shaper {
            s.control.shaper = k;
        }
        if let Some(n) = self.shaped_modes {
            s.control.shaped_modes = n;
        }
        if let Some(c) = self.compensation {
            s.control.compensation = c;
        }
        if let Some(w) = self.max_wall_time {
            s.solver.max_wall_time = Some(w);
        }
    }
}
