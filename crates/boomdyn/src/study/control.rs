//! The vibration-control study of a manoeuvre: the same motion uncontrolled, with each input
//! shaper, with active damping, and with the static and the dynamic deflection compensation
//! (each alone and with the best shaper: the one that cuts the residual peak acceleration
//! most), each against its own rigid, ideally tracked twin (which follows the uncompensated
//! references: the commanded path).

use super::case::ShaperTuning;
use super::run::{RunOutcome, SetUp};
use super::scenario::{Scenario, ScenarioError};
use crate::analysis::metrics::MotionMetrics;
use crate::analysis::modal::OscillatoryMode;
use crate::control::{ActiveDamping, Compensation, DampingSignal, ShaperChoice};
use crate::simulation::RunResult;
use serde::Serialize;

/// Active damping used by the study when the scenario has none: load-pressure feedback with a
/// gain of 5e-7 per N through a 0.3 s high pass, the best of a small grid on the luffing preset
/// (gains 5e-7..2e-6, high passes 0.1..1 s; see the README).
pub fn default_active_damping(cylinders: usize) -> ActiveDamping {
    ActiveDamping {
        signal: DampingSignal::Pressure,
        gains: vec![5e-7; cylinders],
        highpass_time: 0.3,
    }
}

/// One variant of the study.
#[derive(Debug, Clone, Serialize)]
pub struct StudyRow {
    /// "uncontrolled", "zv", "zvd", "ei", "active damping", "static compensation", "dynamic
    /// compensation", or a compensation with the best shaper ("static compensation + zvd").
    pub variant: String,
    /// Start of the first move (s).
    pub motion_start_s: f64,
    /// Motion time: from the first move to the end of the (shaped) references (s).
    pub motion_time_s: f64,
    /// Extra motion time against the uncontrolled motion (%).
    pub extra_time_percent: f64,
    /// Reduction of the residual peak-to-peak platform displacement against the uncontrolled
    /// motion (%).
    pub peak_to_peak_reduction_percent: f64,
    /// Reduction of the detrended (vibration only) peak-to-peak displacement (%).
    pub vibration_reduction_percent: f64,
    /// Reduction of the residual peak platform acceleration (%).
    pub acceleration_reduction_percent: f64,
    /// Reduction of the residual RMS platform acceleration (%).
    pub rms_acceleration_reduction_percent: f64,
    /// Everything measured.
    pub metrics: MotionMetrics,
    /// The shaper's tuning, if any.
    pub shaper: Option<ShaperTuning>,
    /// The lowest oscillatory modes of the closed loop at rest at the final pose (frequency,
    /// damping): what the shaper cancels and what active damping damps.
    pub closed_loop_modes: Vec<OscillatoryMode>,
    /// Solver failure, if any (the metrics cover the samples up to it).
    pub failure: Option<String>,
    /// The flexible run's samples.
    #[serde(skip)]
    pub run: Option<RunResult>,
}

/// Run the study on `scenario` (which must have a manoeuvre); `progress(variant)` is called
/// before each variant. The compensation variants need one driven cylinder per boom and are
/// left out otherwise.
pub fn control_study(
    scenario: &Scenario,
    origin: &str,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<StudyRow>, ScenarioError> {
    let mut variants: Vec<(String, Scenario)> = Vec::new();
    for shaper in ShaperChoice::ALL {
        let mut s = scenario.clone();
        s.control.shaper = shaper;
        s.control.active_damping = None;
        s.control.compensation = Compensation::None;
        let name = match shaper {
            ShaperChoice::None => "uncontrolled".to_string(),
            other => other.name().to_string(),
        };
        variants.push((name, s));
    }
    let mut damped = scenario.clone();
    damped.control.shaper = ShaperChoice::None;
    damped.control.compensation = Compensation::None;
    damped.control.active_damping = Some(
        scenario
            .control
            .active_damping
            .clone()
            .unwrap_or_else(|| default_active_damping(scenario.cylinders.len())),
    );
    variants.push(("active damping".into(), damped));
    let mut rows: Vec<StudyRow> = Vec::new();
    for (name, s) in variants {
        rows.push(variant(name, &s, origin, progress)?);
    }
    // The shaper that cuts the residual peak acceleration most (the first of equals).
    let best = rows[1..=3]
        .iter()
        .zip(&ShaperChoice::ALL[1..])
        .fold(None::<(f64, ShaperChoice)>, |best, (r, &shaper)| {
            let a = r.metrics.residual_peak_acceleration_m_s2;
            match best {
                Some((b, _)) if b <= a => best,
                _ => Some((a, shaper)),
            }
        })
        .map(|(_, shaper)| shaper);
    // The compensations place the arm by its references: one driven cylinder per boom.
    // And booms whose tips stay on their chords.
    let driven = scenario.cylinders.iter().filter(|c| !c.drive.is_passive());
    let tips_fixed = !scenario.booms.iter().any(super::compensation::tip_deflects);
    let compensations = if driven.count() == scenario.booms.len() && tips_fixed {
        &[Compensation::Static, Compensation::Dynamic][..]
    } else {
        &[]
    };
    for &compensation in compensations {
        for shaper in std::iter::once(ShaperChoice::None).chain(best) {
            let mut s = scenario.clone();
            s.control.shaper = shaper;
            s.control.active_damping = None;
            s.control.compensation = compensation;
            let mut name = format!("{} compensation", compensation.name());
            if shaper != ShaperChoice::None {
                name = format!("{name} + {}", shaper.name());
            }
            rows.push(variant(name, &s, origin, progress)?);
        }
    }
    let base = (rows[0].motion_time_s, rows[0].metrics.clone());
    let less = |a: f64, b: f64| 100.0 * (1.0 - a / b);
    for r in &mut rows {
        let m = &r.metrics;
        r.extra_time_percent = 100.0 * (r.motion_time_s / base.0 - 1.0);
        r.peak_to_peak_reduction_percent =
            less(m.residual_peak_to_peak_m, base.1.residual_peak_to_peak_m);
        r.vibration_reduction_percent = less(
            m.residual_vibration_peak_to_peak_m,
            base.1.residual_vibration_peak_to_peak_m,
        );
        r.acceleration_reduction_percent = less(
            m.residual_peak_acceleration_m_s2,
            base.1.residual_peak_acceleration_m_s2,
        );
        r.rms_acceleration_reduction_percent = less(
            m.residual_rms_acceleration_m_s2,
            base.1.residual_rms_acceleration_m_s2,
        );
    }
    Ok(rows)
}

/// One variant of the study: `s` set up and run as `name`, its reductions still to be filled.
fn variant(
    name: String,
    s: &Scenario,
    origin: &str,
    progress: &mut dyn FnMut(&str),
) -> Result<StudyRow, ScenarioError> {
    progress(&name);
    let set_up = SetUp::new(s, origin)?;
    let motion_start_s = set_up.motion_start();
    let spectrum = set_up.final_modes()?;
    let closed_loop_modes = spectrum.modes.into_iter().take(3).collect();
    let RunOutcome {
        run,
        ideal,
        metrics,
        shaper,
        ..
    } = set_up.run(&mut super::run::quiet)?;
    Ok(StudyRow {
        variant: name,
        motion_start_s,
        motion_time_s: metrics.motion_end_s - motion_start_s,
        extra_time_percent: 0.0,
        peak_to_peak_reduction_percent: 0.0,
        vibration_reduction_percent: 0.0,
        acceleration_reduction_percent: 0.0,
        rms_acceleration_reduction_percent: 0.0,
        metrics,
        shaper,
        closed_loop_modes,
        failure: run
            .failure
            .as_ref()
            .or(ideal.failure.as_ref())
            .map(|e| e.to_string()),
        run: Some(run),
    })
}
