//! Design checks of a run: the platform's speed, acceleration and tilt and the residual
//! vibration against configurable limits, and the stability of the machine on its outriggers.
//! A failed check is a finding of the run, not an error.
//!
//! Platform: the peak |dP_y/dt| and |dP_x/dt| (from the model's kinematics, [`SampleLoads`]), the
//! peak |a_P| of the run, the tilt (a levelled platform: the levelling error of the elastic
//! slope at the tip, max |atan v_N'(l_N)|; otherwise the change of the tip's tangent angle
//! th_N + atan v_N'(l_N) from t = 0), and the residual measures of [`MotionMetrics`] (when the
//! run ends after the motion, so that there is a residual window).
//!
//! Stability (in the plane of the arm): the chassis has a mass m_c at C and two tipping lines,
//! points T = (x_T, y_g) of the ground line at the edges of the outrigger footprint. About
//! each, the moment of everything on the machine (counterclockwise positive) is
//!   M_T = M_O + (O - T) x F_O + (C - T) x (0, -m_c g) + M_wind + M_manual,
//! with F_O and M_O the force and moment about O the arm and its grounded cylinders put on the
//! chassis ([`SampleLoads::chassis_force`]: the weight and d'Alembert inertia of the arm), a wind of dynamic pressure q = 1/2 rho v^2 on the platform (q A_p at P) and on each
//! boom (q w |dY_k| at the middle of its chord, dY_k its vertical extent), horizontal and
//! towards the tipping line, and the manual force, horizontal and outward (the sign of P_x)
//! at a height h above P. The restoring moment is +M_T about the line at the larger X
//! (tipping there turns the machine clockwise) and -M_T about the other; the margin is its
//! smallest value over the run and both lines, and the check asks it to stay >= 0. Wind and
//! manual force are loads added to the simulated motion; they do not change it.

use super::loads::{
    EnvelopeBuilder, LoadEnvelope, LoadSampler, SampleLoads, Tracker, DEFAULT_SECTIONS,
};
use super::metrics::MotionMetrics;
use crate::model::{BoomSection, Model};
use crate::simulation::Results;
use serde::{Deserialize, Serialize};

/// Limits of the platform checks (defaults: docs/checks.md says which come from EN 280-1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckLimits {
    /// Largest vertical platform speed (m/s).
    #[serde(default = "defaults::speed_vertical")]
    pub platform_speed_vertical: f64,
    /// Largest horizontal platform speed (m/s).
    #[serde(default = "defaults::speed_horizontal")]
    pub platform_speed_horizontal: f64,
    /// Largest platform acceleration over the run (m/s^2).
    #[serde(default = "defaults::acceleration")]
    pub platform_acceleration: f64,
    /// Largest platform tilt (rad).
    #[serde(default = "defaults::tilt")]
    pub platform_tilt: f64,
    /// Whether the platform is levelled to the chord of the last boom (the tilt is then the
    /// elastic slope at the tip), or fixed to the tip.
    #[serde(default = "defaults::levelled")]
    pub platform_levelled: bool,
    /// Largest detrended residual peak-to-peak platform vibration after the motion (m).
    #[serde(default = "defaults::residual_peak_to_peak")]
    pub residual_peak_to_peak: f64,
    /// Largest residual platform acceleration after the motion (m/s^2).
    #[serde(default = "defaults::residual_acceleration")]
    pub residual_peak_acceleration: f64,
}

/// The default limits and stability loads.
pub mod defaults {
    /// EN 280-1: raising and lowering of the platform, 0.4 m/s.
    pub const SPEED_VERTICAL: f64 = 0.4;
    /// EN 280-1: slewing, 0.7 m/s at the platform's outer edge (the planar model has no slewing;
    /// the horizontal limit takes that figure).
    pub const SPEED_HORIZONTAL: f64 = 0.7;
    /// Not from the standard: 2 m/s^2, about 0.2 g, a project default.
    pub const ACCELERATION: f64 = 2.0;
    /// EN 280-1: the platform floor within 5 degrees of the horizontal.
    pub const TILT: f64 = 5.0 * std::f64::consts::PI / 180.0;
    /// Not from the standard: 50 mm detrended peak to peak after the motion, a project default.
    pub const RESIDUAL_PEAK_TO_PEAK: f64 = 0.05;
    /// Not from the standard: 1 m/s^2 after the motion, a project default.
    pub const RESIDUAL_ACCELERATION: f64 = 1.0;
    /// EN 280-1: wind speed for MEWPs used outdoors, 12.5 m/s.
    pub const WIND_SPEED: f64 = 12.5;
    /// Air density (kg/m^3) with which 12.5 m/s gives about 100 N/m^2.
    pub const AIR_DENSITY: f64 = 1.25;
    /// EN 280-1: manual force of one person, 200 N.
    pub const MANUAL_FORCE: f64 = 200.0;
    /// EN 280-1: the manual force acts 1.1 m above the platform floor.
    pub const MANUAL_FORCE_HEIGHT: f64 = 1.1;

    pub(super) fn speed_vertical() -> f64 {
        SPEED_VERTICAL
    }
    pub(super) fn speed_horizontal() -> f64 {
        SPEED_HORIZONTAL
    }
    pub(super) fn acceleration() -> f64 {
        ACCELERATION
    }
    pub(super) fn tilt() -> f64 {
        TILT
    }
    pub(super) fn levelled() -> bool {
        true
    }
    pub(super) fn residual_peak_to_peak() -> f64 {
        RESIDUAL_PEAK_TO_PEAK
    }
    pub(super) fn residual_acceleration() -> f64 {
        RESIDUAL_ACCELERATION
    }
    pub(super) fn wind_speed() -> f64 {
        WIND_SPEED
    }
    pub(super) fn air_density() -> f64 {
        AIR_DENSITY
    }
    pub(super) fn manual_force() -> f64 {
        MANUAL_FORCE
    }
    pub(super) fn manual_force_height() -> f64 {
        MANUAL_FORCE_HEIGHT
    }
}

impl Default for CheckLimits {
    fn default() -> Self {
        CheckLimits {
            platform_speed_vertical: defaults::SPEED_VERTICAL,
            platform_speed_horizontal: defaults::SPEED_HORIZONTAL,
            platform_acceleration: defaults::ACCELERATION,
            platform_tilt: defaults::TILT,
            platform_levelled: true,
            residual_peak_to_peak: defaults::RESIDUAL_PEAK_TO_PEAK,
            residual_peak_acceleration: defaults::RESIDUAL_ACCELERATION,
        }
    }
}

/// The chassis and the loads of the stability check.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StabilitySpec {
    /// Mass of the chassis with turret and outriggers, without the arm (kg).
    pub chassis_mass: f64,
    /// Its centre of gravity [x, y] in the plane of the arm (m).
    pub chassis_centre_of_gravity: [f64; 2],
    /// X of the two tipping lines, the edges of the outrigger footprint (m), smaller first.
    pub tipping_lines: [f64; 2],
    /// Y of the ground the outriggers stand on (m).
    pub ground_level: f64,
    /// Wind speed (m/s).
    #[serde(default = "defaults::wind_speed")]
    pub wind_speed: f64,
    /// Air density (kg/m^3).
    #[serde(default = "defaults::air_density")]
    pub air_density: f64,
    /// Drag area of the platform with its people, c_d A (m^2).
    pub platform_drag_area: f64,
    /// Drag width of every boom, c_d times its width across the plane (m).
    pub boom_drag_width: f64,
    /// Manual force on the platform, horizontal and outward (N).
    #[serde(default = "defaults::manual_force")]
    pub manual_force: f64,
    /// Height of the manual force above the platform point (m).
    #[serde(default = "defaults::manual_force_height")]
    pub manual_force_height: f64,
}

/// What a check checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CheckName {
    /// Peak |dP_y/dt| (m/s).
    PlatformSpeedVertical,
    /// Peak |dP_x/dt| (m/s).
    PlatformSpeedHorizontal,
    /// Peak |a_P| (m/s^2).
    PlatformAcceleration,
    /// Peak tilt (rad).
    PlatformTilt,
    /// Detrended residual peak to peak (m).
    ResidualPeakToPeak,
    /// Residual peak acceleration (m/s^2).
    ResidualPeakAcceleration,
    /// Smallest restoring moment about a tipping line (N m).
    StabilityMargin,
}

impl CheckName {
    /// The name in files and tables.
    pub fn as_str(self) -> &'static str {
        match self {
            CheckName::PlatformSpeedVertical => "platform_speed_vertical",
            CheckName::PlatformSpeedHorizontal => "platform_speed_horizontal",
            CheckName::PlatformAcceleration => "platform_acceleration",
            CheckName::PlatformTilt => "platform_tilt",
            CheckName::ResidualPeakToPeak => "residual_peak_to_peak",
            CheckName::ResidualPeakAcceleration => "residual_peak_acceleration",
            CheckName::StabilityMargin => "stability_margin",
        }
    }
}

/// One check: a value of the run against its limit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Check {
    /// What is checked.
    pub name: CheckName,
    /// The run's value.
    pub value: f64,
    /// The limit.
    pub limit: f64,
    /// Unit of both.
    pub unit: &'static str,
    /// Whether the value is within the limit (a margin: value >= limit; otherwise value <= limit).
    pub passed: bool,
    /// When the value occurs (s), where it is a peak or a minimum.
    pub time_s: Option<f64>,
}

/// The restoring moment about one tipping line over the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TippingLine {
    /// X of the line (m).
    pub x_m: f64,
    /// The smallest restoring moment over the run (N m): > 0 keeps the machine on its
    /// outriggers.
    pub min_restoring_moment_n_m: f64,
    /// When (s).
    pub time_s: f64,
    /// The restoring moment at t = 0 without the arm's inertia, wind or manual force (N m).
    pub static_restoring_moment_n_m: f64,
}

/// The stability of the machine over the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stability {
    /// Dynamic pressure of the wind, 1/2 rho v^2 (Pa).
    pub wind_pressure_pa: f64,
    /// Both tipping lines, smaller X first.
    pub lines: Vec<TippingLine>,
}

/// The restoring moments (N m) about the two tipping lines of `spec` of the loads of one sample
/// `s` with gravity `gravity` (m/s^2): with the wind and the manual force when `loaded`, else
/// the weights and the arm's loads alone (see the module).
pub fn restoring_moments(
    s: &SampleLoads,
    spec: &StabilitySpec,
    gravity: f64,
    loaded: bool,
) -> [f64; 2] {
    let q = 0.5 * spec.air_density * spec.wind_speed * spec.wind_speed;
    let p = s.platform_position;
    let mut out = [0.0; 2];
    for (which, &x_t) in spec.tipping_lines.iter().enumerate() {
        // +1: the line at the larger X, where tipping turns the machine clockwise.
        let sense = if which == 1 { 1.0 } else { -1.0 };
        let t = [x_t, spec.ground_level];
        let c = spec.chassis_centre_of_gravity;
        let f = s.chassis_force;
        let mut m = s.chassis_moment + (-t[0]) * f[1] - (-t[1]) * f[0]
            + (c[0] - t[0]) * (-spec.chassis_mass * gravity);
        if loaded {
            // Horizontal loads towards the line: (r - T) x (F, 0) = -(y - y_T) F.
            m -= (p[1] - t[1]) * sense * q * spec.platform_drag_area;
            for (k, j) in s.joints.iter().enumerate() {
                let (a, b) = (j.position, s.joints.get(k + 1).map_or(p, |n| n.position));
                let force = q * spec.boom_drag_width * (b[1] - a[1]).abs();
                m -= (0.5 * (a[1] + b[1]) - t[1]) * sense * force;
            }
            let outward = if p[0] >= 0.0 { 1.0 } else { -1.0 };
            m -= (p[1] + spec.manual_force_height - t[1]) * outward * spec.manual_force;
        }
        out[which] = sense * m;
    }
    out
}

/// The smallest restoring moment about each tipping line, sample by sample.
struct StabilityBuilder {
    spec: StabilitySpec,
    gravity: f64,
    at_rest: [f64; 2],
    min: [(f64, f64); 2],
}

impl StabilityBuilder {
    fn add(&mut self, s: &SampleLoads) {
        let r = restoring_moments(s, &self.spec, self.gravity, true);
        for (m, v) in self.min.iter_mut().zip(r) {
            if v < m.0 || m.0.is_nan() && v.is_finite() {
                *m = (v, s.time);
            }
        }
    }

    fn finish(self) -> Stability {
        let spec = &self.spec;
        Stability {
            wind_pressure_pa: 0.5 * spec.air_density * spec.wind_speed * spec.wind_speed,
            lines: (0..2)
                .map(|i| TippingLine {
                    x_m: spec.tipping_lines[i],
                    min_restoring_moment_n_m: self.min[i].0,
                    time_s: self.min[i].1,
                    static_restoring_moment_n_m: self.at_rest[i],
                })
                .collect(),
        }
    }
}

/// Peak platform speeds and tilt, sample by sample.
#[derive(Default)]
struct PlatformPeaks {
    vertical: Tracker,
    horizontal: Tracker,
    tilt: Tracker,
    start_angle: Option<f64>,
}

impl PlatformPeaks {
    fn add(&mut self, s: &SampleLoads, levelled: bool) {
        self.vertical.see(s.platform_velocity[1], s.time, 0);
        self.horizontal.see(s.platform_velocity[0], s.time, 0);
        let start = *self.start_angle.get_or_insert(s.tip_tangent_angle);
        let tilt = if levelled {
            s.tip_elastic_slope
        } else {
            s.tip_tangent_angle - start
        };
        self.tilt.see(tilt, s.time, 0);
    }
}

/// What a run's design assessment gives: the load envelope, the stability, the checks.
#[derive(Debug, Clone, PartialEq)]
pub struct Assessment {
    /// The envelope of the internal loads.
    pub envelope: LoadEnvelope,
    /// The stability of the machine, with a `[stability]` table.
    pub stability: Option<Stability>,
    /// The checks against `limits`.
    pub checks: Vec<Check>,
}

/// Everything the run's design checks need, in one pass over the samples of `results` (a run
/// of `model`, with its `metrics`): the load envelope with the boom cross sections `sections`,
/// the stability on the machine of `stability`, and the checks against `limits`. Nothing is
/// stored per sample.
pub fn assess(
    model: &Model,
    results: &Results,
    metrics: &MotionMetrics,
    limits: &CheckLimits,
    stability: Option<&StabilitySpec>,
    sections: &[Option<BoomSection>],
) -> Assessment {
    let mut sampler = LoadSampler::new(model, DEFAULT_SECTIONS);
    let (mut envelope, mut balance) = (None, None);
    if !results.is_empty() {
        let rest = sampler.at_rest(results, 0).clone();
        balance = stability.map(|spec| StabilityBuilder {
            spec: *spec,
            gravity: model.gravity,
            at_rest: restoring_moments(&rest, spec, model.gravity, false),
            min: [(f64::NAN, f64::NAN); 2],
        });
        envelope = Some(EnvelopeBuilder::new(
            &sampler,
            DEFAULT_SECTIONS,
            rest,
            sections,
        ));
    }
    let mut peaks = PlatformPeaks::default();
    for i in 0..results.len() {
        let s = sampler.sample(results, i);
        if let Some(e) = &mut envelope {
            e.add(s);
        }
        if let Some(b) = &mut balance {
            b.add(s);
        }
        peaks.add(s, limits.platform_levelled);
    }
    let envelope = envelope.map_or_else(
        || {
            let empty = SampleLoads {
                joints: vec![Default::default(); model.boom_count()],
                cylinder_forces: vec![f64::NAN; model.cylinders.len()],
                sections: vec![[f64::NAN; 4]; sampler.sections().len()],
                ..Default::default()
            };
            EnvelopeBuilder::new(&sampler, DEFAULT_SECTIONS, empty, sections).finish()
        },
        EnvelopeBuilder::finish,
    );
    let stability = balance.map(StabilityBuilder::finish);
    let checks = checks(results, &peaks, metrics, limits, stability.as_ref());
    Assessment {
        envelope,
        stability,
        checks,
    }
}

/// The checks of a run: its `results`, the `peaks` of its platform and its `metrics`, against
/// `limits`, with the stability margin when there is a `stability` analysis.
fn checks(
    results: &Results,
    peaks: &PlatformPeaks,
    metrics: &MotionMetrics,
    limits: &CheckLimits,
    stability: Option<&Stability>,
) -> Vec<Check> {
    let below = |name, value: f64, limit: f64, unit, time_s| Check {
        name,
        value,
        limit,
        unit,
        passed: value <= limit,
        time_s,
    };
    let at = |t: &Tracker| Some(t.time);
    let mut out = vec![
        below(
            CheckName::PlatformSpeedVertical,
            peaks.vertical.value,
            limits.platform_speed_vertical,
            "m/s",
            at(&peaks.vertical),
        ),
        below(
            CheckName::PlatformSpeedHorizontal,
            peaks.horizontal.value,
            limits.platform_speed_horizontal,
            "m/s",
            at(&peaks.horizontal),
        ),
    ];
    let p = &results.platform;
    let mut acceleration = Tracker::default();
    for (i, (x, y)) in p.ax.iter().zip(&p.ay).enumerate() {
        acceleration.see_hypot(*x, *y, results.time[i], i);
    }
    out.push(below(
        CheckName::PlatformAcceleration,
        acceleration.value,
        limits.platform_acceleration,
        "m/s^2",
        at(&acceleration),
    ));
    out.push(below(
        CheckName::PlatformTilt,
        peaks.tilt.value,
        limits.platform_tilt,
        "rad",
        at(&peaks.tilt),
    ));
    // The residual measures need a residual window: a run that ends after the motion.
    let [start, end] = metrics.residual_window_s;
    if end > start {
        out.push(below(
            CheckName::ResidualPeakToPeak,
            metrics.residual_vibration_peak_to_peak_m,
            limits.residual_peak_to_peak,
            "m",
            None,
        ));
        out.push(below(
            CheckName::ResidualPeakAcceleration,
            metrics.residual_peak_acceleration_m_s2,
            limits.residual_peak_acceleration,
            "m/s^2",
            None,
        ));
    }
    if let Some(s) = stability {
        let worst = s.lines.iter().min_by(|a, b| {
            a.min_restoring_moment_n_m
                .total_cmp(&b.min_restoring_moment_n_m)
        });
        if let Some(line) = worst {
            out.push(Check {
                name: CheckName::StabilityMargin,
                value: line.min_restoring_moment_n_m,
                limit: 0.0,
                unit: "N m",
                passed: line.min_restoring_moment_n_m >= 0.0,
                time_s: Some(line.time_s),
            });
        }
    }
    out
}
