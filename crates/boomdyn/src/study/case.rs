//! From a prepared scenario to a case ready to integrate in one formulation: the compiled model,
//! its actuation (references, shaper, active damping) and x(0) = [z, z', w].
//!
//! - Equilibrium start: with `initial.at_equilibrium` each formulation starts from its own static
//!   equilibrium at the initial pose ([`static_equilibrium`]: deflected booms, the cylinder forces
//!   that hold them), so that the manoeuvre alone excites vibration.
//! - Hydraulic pressures at t = 0 carry the initial cylinder force F0:
//!   p_A A_A - p_B A_B = F0 with the given rod-side pressure (or the mirror image for F0 < 0).
//! - Input shaping is tuned at the manoeuvre's final pose (where the residual vibration lives):
//!   with hydraulic drives by the oscillatory modes of the whole closed loop linearized at rest
//!   there (the position loop shifts the frequency and damping of the oil-column modes), else by
//!   the modal analysis with every cylinder locked (ideal servos as a near-rigid spring). One shaper per shaped mode, convolved. The tuning always uses the
//!   scenario's own formulation, so the flexible run and its rigid, ideally tracked twin follow
//!   the same shaped references.

use super::scenario::PreparedRun;
use crate::analysis::modal::{
    closed_loop_modes, modal_analysis, static_equilibrium, AnalysisError, ClosedLoop,
    CylinderModel, OscillatoryMode,
};
use crate::control::{Actuation, Reference, Shaper, HYDRAULIC_STATES, PRESSURE_SCALE};
use crate::dynamics::hydraulics;
use crate::dynamics::Workspace;
use crate::model::{Arm, Drive, Formulation, Model, ModelError};
use crate::simulation::ArmSystem;
use serde::Serialize;

/// Axial stiffness that stands in for an ideal stroke servo in the locked modal analysis (N/m):
/// four orders above an oil column, so it changes the low frequencies by < 1e-4.
const SERVO_STIFFNESS: f64 = 1e11;

/// Modes with a damping ratio below this are shaped (see [`PreparedRun::final_modes`]).
pub const LIGHTLY_DAMPED: f64 = 0.2;

/// A real eigenvalue above this (1/s) counts as a divergence of the closed loop: well above
/// the rounding (macheps times the norm of the Jacobian) on the exactly zero ones.
const UNSTABLE_RATE: f64 = 1e-6;

/// Why a case could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum CaseError {
    /// The arm is invalid.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The equilibrium or the modal analysis failed.
    #[error(transparent)]
    Analysis(#[from] AnalysisError),
    /// The manoeuvre cannot be set up.
    #[error("{0}")]
    Manoeuvre(String),
}

/// Which drives a case uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Drives {
    /// As the scenario gives them.
    AsGiven,
    /// Every driven cylinder as an ideal stroke servo: the ideally tracked reference motion.
    Ideal,
}

/// How the shaper was tuned.
#[derive(Debug, Clone, Serialize)]
pub struct ShaperTuning {
    /// "zv", "zvd" or "ei".
    pub kind: &'static str,
    /// Final pose of the manoeuvre where the modes were computed (rad).
    pub pose: Vec<f64>,
    /// Frequencies of the shaped modes (Hz).
    pub frequencies_hz: Vec<f64>,
    /// Their damping ratios.
    pub damping_ratios: Vec<f64>,
    /// Impulse times (s).
    pub times: Vec<f64>,
    /// Impulse amplitudes.
    pub amplitudes: Vec<f64>,
    /// How much longer the shaped motion takes (s).
    pub duration_s: f64,
}

/// A case ready to integrate.
#[derive(Debug, Clone)]
pub struct Case {
    /// The compiled model.
    pub model: Model,
    /// Its actuation.
    pub actuation: Actuation,
    /// x(0) = [z, z', w].
    pub x0: Vec<f64>,
    /// Cylinder forces at t = 0 (N).
    pub initial_forces: Vec<f64>,
    /// The shaper's tuning, if shaping is on.
    pub tuning: Option<ShaperTuning>,
}

impl Case {
    /// Integrate this case over `grid` with `settings`; `progress(t)` at every sample.
    pub fn simulate(
        &self,
        grid: crate::solve::OutputGrid,
        settings: &crate::solve::SolverSettings,
        progress: &mut dyn FnMut(f64),
    ) -> crate::simulation::RunResult {
        crate::simulation::simulate_driven(
            &self.model,
            self.actuation.clone(),
            &self.x0,
            grid,
            settings,
            progress,
        )
    }
}

/// The arm with every cylinder as a passive preload of its current force (no spring), for the
/// statics; the locked stiffness of hydraulic drives is their oil column at `lengths` (m).
fn statics_equivalent(arm: &Arm, lengths: Option<&[f64]>) -> Arm {
    let mut arm = arm.clone();
    for (j, c) in arm.cylinders.iter_mut().enumerate() {
        match c.drive {
            Drive::Passive {} => {}
            Drive::Stroke {} => {
                c.law.stiffness = 0.0;
                c.law.damping = 0.0;
                c.locked_stiffness = SERVO_STIFFNESS;
            }
            Drive::Hydraulic(h) => {
                c.law.stiffness = 0.0;
                c.law.damping = h.viscous_friction;
                if let Some(y) = lengths {
                    c.locked_stiffness = h.oil_column_stiffness(y[j]);
                }
            }
        }
        c.drive = Drive::Passive {};
    }
    arm
}

/// Initial chamber pressures (p_A, p_B) (Pa) that carry `force` (N) at `length` (m).
pub fn initial_pressures(h: &crate::model::HydraulicCylinder, force: f64, length: f64) -> [f64; 2] {
    let f = force - hydraulics::end_stop_force(h, length, 0.0);
    if f >= 0.0 {
        let pb = h.rod_pressure;
        [(f + pb * h.rod_side_area) / h.piston_area, pb]
    } else {
        let pa = h.rod_pressure;
        [pa, (pa * h.piston_area - f) / h.rod_side_area]
    }
}

/// The rest state of a hydraulic cylinder carrying `force` (N) at `length` (m): chamber
/// pressures (Pa) and spool position with p_A' = p_B' = 0 at y' = 0 and
/// p_A A_A - p_B A_B + F_stop = F.
///
/// With leakage C_L the valve must feed, through one land, the flow that leaks across the
/// piston, and drain it through the other: K_v |x| r(p_S - p_high) = C_L |p_A - p_B| =
/// K_v |x| r(p_low - p_T), so p_A + p_B = p_S + p_T (the valve's null pressure), which with the
/// force balance gives p_A = (F - F_stop + (p_S + p_T) A_B) / (A_A + A_B) and then x. This is
/// where the simulated pressures settle under position control. The controller holds that
/// opening with a steady error e = x / K_p, so the reference starts at y + e. Without leakage,
/// or without position feedback (then the leakage makes the cylinder creep, and nothing is at
/// rest), the closed spool with the pressures of [`initial_pressures`] is the start.
/// `field` names the drive in errors.
pub fn hydraulic_rest_state(
    h: &crate::model::HydraulicCylinder,
    force: f64,
    length: f64,
    field: &str,
) -> Result<RestState, CaseError> {
    let limit = h.supply_pressure.min(h.relief_pressure);
    let check = |p: [f64; 2]| {
        match [("piston side", p[0]), ("rod side", p[1])]
        .into_iter()
        .find(|(_, p)| *p > limit || *p < h.tank_pressure)
    {
        Some((name, p)) => Err(CaseError::Manoeuvre(format!(
            "{field}: holding {force:.0} N needs {:.1} bar on the {name}, outside the {:.1} to {:.1} bar that tank, supply and relief allow: expected a larger piston_area or a higher supply_pressure",
            p / 1e5,
            h.tank_pressure / 1e5,
            limit / 1e5
        ))),
        None => Ok(()),
    }
    };
    if h.leakage == 0.0 || h.position_gain == 0.0 {
        let pressures = initial_pressures(h, force, length);
        check(pressures)?;
        return Ok(RestState {
            pressures,
            spool: 0.0,
            position_error: 0.0,
        });
    }
    let stop = hydraulics::end_stop_force(h, length, 0.0);
    let null = h.supply_pressure + h.tank_pressure;
    let pa = (force - stop + null * h.rod_side_area) / (h.piston_area + h.rod_side_area);
    let pb = null - pa;
    check([pa, pb])?;
    let kv = hydraulics::flow_coefficient(h);
    let r = |dp| hydraulics::orifice_root(dp, h.regularization_pressure);
    let leak = h.leakage * (pa - pb);
    let spool = if pa >= pb {
        leak / (kv * r(h.supply_pressure - pa))
    } else {
        leak / (kv * r(h.supply_pressure - pb))
    };
    if spool.is_nan() || spool.abs() >= 1.0 {
        return Err(CaseError::Manoeuvre(format!(
            "{field}: the valve cannot feed the leakage of {leak:.3e} m^3/s at rest: expected a smaller leakage or a larger rated_flow"
        )));
    }
    Ok(RestState {
        pressures: [pa, pb],
        spool,
        position_error: spool / h.position_gain,
    })
}

/// A hydraulic cylinder at rest (see [`hydraulic_rest_state`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestState {
    /// (p_A, p_B) (Pa).
    pub pressures: [f64; 2],
    /// Spool position.
    pub spool: f64,
    /// y_ref - y that the controller holds the spool open with (m).
    pub position_error: f64,
}

/// The rest state of every hydraulic cylinder of `arm` (None for other drives) at the cylinder
/// states `states`, carrying the forces in `arm`'s preloads; checks the initial strokes.
fn rest_states(
    arm: &Arm,
    states: &[crate::dynamics::CylinderState],
) -> Result<Vec<Option<RestState>>, CaseError> {
    arm.cylinders
        .iter()
        .zip(states)
        .enumerate()
        .map(|(j, (c, s))| match &c.drive {
            Drive::Hydraulic(h) => {
                let field = format!("cylinders[{}].drive", j + 1);
                let (lo, hi) = (h.closed_length, h.closed_length + h.stroke);
                if !(lo..=hi).contains(&s.length) {
                    return Err(CaseError::Manoeuvre(format!(
                        "{field}: the initial length {:.4} m is outside the stroke ({lo} m to {hi} m): expected closed_length <= length <= closed_length + stroke",
                        s.length
                    )));
                }
                hydraulic_rest_state(h, c.law.preload, s.length, &field).map(Some)
            }
            _ => Ok(None),
        })
        .collect()
}

/// The static equilibrium of `arm` in `formulation` with the angles at `pose` (rad): puts the
/// cylinder forces that hold it into `arm`'s preloads and returns z.
fn held_at(arm: &mut Arm, formulation: Formulation, pose: &[f64]) -> Result<Vec<f64>, CaseError> {
    let (held, eq) = static_equilibrium(&statics_equivalent(arm, None), formulation, pose)?;
    for (c, h) in arm.cylinders.iter_mut().zip(&held.cylinders) {
        c.law.preload = h.law.preload;
    }
    Ok(eq.z)
}

/// x = [z, z', w] with every hydraulic cylinder's states at its rest state `rest`.
fn state_vector(
    model: &Model,
    actuation: &Actuation,
    rest: &[Option<RestState>],
    z: &[f64],
    zdot: &[f64],
) -> Vec<f64> {
    let nz = model.coordinates();
    let mut x = z.to_vec();
    x.extend_from_slice(zdot);
    x.resize(2 * nz + actuation.states(), 0.0);
    for (j, c) in model.cylinders.iter().enumerate() {
        if let (Drive::Hydraulic(h), Some(o), Some(r)) =
            (&c.drive, actuation.hydraulic_offsets[j], rest[j])
        {
            let w = &mut x[2 * nz + o..2 * nz + o + HYDRAULIC_STATES];
            w[0] = r.pressures[0] / PRESSURE_SCALE;
            w[1] = r.pressures[1] / PRESSURE_SCALE;
            w[2] = r.spool;
            w[3] = actuation.damping_signal(j, h, r.pressures, z);
        }
    }
    x
}

/// The rigid pose (rad) at which the driven cylinders have the lengths `lengths` (m), by Newton
/// from `guess`; needs one driven cylinder per boom.
fn pose_for_lengths(
    arm: &Arm,
    driven: &[usize],
    lengths: &[f64],
    guess: &[f64],
) -> Result<Vec<f64>, CaseError> {
    let nb = arm.booms.len();
    if driven.len() != nb {
        return Err(CaseError::Manoeuvre(format!(
            "control.shaper: the final pose needs one driven cylinder per boom ({} driven for {nb} booms)",
            driven.len()
        )));
    }
    let model = Model::compile(arm, Formulation::Rigid)?;
    let mut ws = Workspace::new(&model);
    let zero = vec![0.0; nb];
    let mut theta = guess.to_vec();
    for _ in 0..50 {
        let states = model.cylinder_states(&theta, &zero, &mut ws);
        let mut jac = nalgebra::DMatrix::zeros(nb, nb);
        let mut r = nalgebra::DVector::zeros(nb);
        for (row, &j) in driven.iter().enumerate() {
            r[row] = states[j].length - lengths[j];
            for k in 0..nb {
                jac[(row, k)] = states[j].jacobian[k];
            }
        }
        if r.amax() < 1e-12 {
            return Ok(theta);
        }
        let step = jac.lu().solve(&r).ok_or_else(|| {
            CaseError::Manoeuvre("control.shaper: the driven cylinders do not fix the pose".into())
        })?;
        for k in 0..nb {
            theta[k] -= step[k];
        }
    }
    Err(CaseError::Manoeuvre(
        "control.shaper: no pose has the final cylinder lengths of the manoeuvre".into(),
    ))
}

impl PreparedRun {
    /// The arm for static and modal analysis: every driven cylinder as a passive preload of its
    /// initial force without spring, locked as its oil column at the initial length (hydraulic)
    /// or as a near-rigid servo (stroke); passive cylinders as given. With only passive
    /// cylinders this is the arm itself.
    pub fn analysis_arm(&self) -> Arm {
        if self.arm.cylinders.iter().all(|c| c.drive.is_passive()) {
            return self.arm.clone();
        }
        let lengths = match Model::compile(&self.arm, Formulation::Full) {
            Ok(model) => {
                let mut ws = Workspace::new(&model);
                model
                    .cylinder_states(&self.z0, &self.zdot0, &mut ws)
                    .iter()
                    .map(|s| s.length)
                    .collect()
            }
            Err(_) => Vec::new(),
        };
        statics_equivalent(&self.arm, (!lengths.is_empty()).then_some(&lengths[..]))
    }

    /// Set up the case of `formulation` with `drives`.
    pub fn case(&self, formulation: Formulation, drives: Drives) -> Result<Case, CaseError> {
        let mut arm = self.arm.clone();
        if drives == Drives::Ideal {
            for c in &mut arm.cylinders {
                if !c.drive.is_passive() {
                    c.drive = Drive::Stroke {};
                }
            }
        }
        let nb = arm.booms.len();
        let theta0 = &self.z0[..nb];
        let equilibrium = if self.at_equilibrium {
            Some(held_at(&mut arm, formulation, theta0)?)
        } else {
            None
        };
        let model = Model::compile(&arm, formulation)?;
        let nz = model.coordinates();
        let (z0, zdot0) = match equilibrium {
            Some(z) => (z, vec![0.0; nz]),
            None => {
                let mut x = self.initial_state(&model);
                let zdot = x.split_off(nz);
                (x, zdot)
            }
        };
        let mut ws = Workspace::new(&model);
        let states = model.cylinder_states(&z0, &zdot0, &mut ws);
        let rest = rest_states(&arm, &states)?;
        let mut references = Vec::with_capacity(arm.cylinders.len());
        for (j, s) in states.iter().enumerate() {
            let field = format!("manoeuvre.cylinders[{}]", j + 1);
            let start = s.length + rest[j].map_or(0.0, |r| r.position_error);
            let r = match self.manoeuvre.cylinders.get(j) {
                Some(plan) => Reference::new(&arm, j, plan, start, theta0, &field)
                    .map_err(CaseError::Manoeuvre)?,
                None => Reference::hold(start),
            };
            if let Drive::Hydraulic(h) = &arm.cylinders[j].drive {
                let end = r.final_length();
                let (lo, hi) = (h.closed_length, h.closed_length + h.stroke);
                if !(lo..=hi).contains(&end) {
                    return Err(CaseError::Manoeuvre(format!(
                        "{field}: the reference ends at {end:.4} m, outside the stroke of cylinder {} ({lo} m to {hi} m): expected a smaller move or a longer stroke",
                        j + 1
                    )));
                }
            }
            references.push(r.with_stop(self.manoeuvre.stop_time));
        }
        let tuning = self.tune_shaper(&references)?;
        if let Some(t) = &tuning {
            let shaper = Shaper {
                amplitudes: t.amplitudes.clone(),
                times: t.times.clone(),
            };
            references = references
                .into_iter()
                .map(|r| r.with_shaper(Some(shaper.clone())))
                .collect();
        }
        let actuation = Actuation::new(&model, references, self.control.active_damping.clone());
        let x0 = state_vector(&model, &actuation, &rest, &z0, &zdot0);
        let initial_forces: Vec<f64> = arm.cylinders.iter().map(|c| c.law.preload).collect();
        Ok(Case {
            model,
            actuation,
            x0,
            initial_forces,
            tuning,
        })
    }

    /// The shaper of the control settings, tuned at the final pose of the manoeuvre.
    fn tune_shaper(&self, references: &[Reference]) -> Result<Option<ShaperTuning>, CaseError> {
        let Some(kind) = self.control.shaper.kind() else {
            return Ok(None);
        };
        let (pose, spectrum) = self.final_modes(references)?;
        let modes = spectrum.modes;
        if spectrum.largest_real_part > UNSTABLE_RATE
            && modes.iter().all(|m| m.damping_ratio >= 0.0)
        {
            return Err(CaseError::Manoeuvre(format!(
                "control.shaper: the closed loop is unstable at the final pose (it diverges at {:.3e} /s without oscillating): a shaped reference cannot help; expected other position gains or drives",
                spectrum.largest_real_part
            )));
        }
        if let Some(m) = modes.iter().find(|m| m.damping_ratio < 0.0) {
            return Err(CaseError::Manoeuvre(format!(
                "control.shaper: the closed loop is unstable at the final pose (a {:.3} Hz mode with damping ratio {:.2} %): a shaped reference cannot help; expected a lower cylinders[..].drive.position_gain or control.active_damping",
                m.frequency_hz,
                100.0 * m.damping_ratio
            )));
        }
        let mut shaper: Option<Shaper> = None;
        let mut frequencies_hz = Vec::new();
        let mut damping_ratios = Vec::new();
        // Only lightly damped modes ring on after the motion; well damped ones (the slow
        // position-loop and filter modes) die out by themselves and are not worth the delay.
        for mode in modes
            .iter()
            .filter(|m| m.damping_ratio < LIGHTLY_DAMPED)
            .take(self.control.shaped_modes)
        {
            let zeta = mode.damping_ratio;
            let s = Shaper::new(kind, mode.frequency_hz, zeta).map_err(CaseError::Manoeuvre)?;
            shaper = Some(match shaper {
                None => s,
                Some(prev) => prev.convolve(&s),
            });
            frequencies_hz.push(mode.frequency_hz);
            damping_ratios.push(zeta);
        }
        let shaper = shaper.ok_or_else(|| {
            CaseError::Manoeuvre(
                "control.shaper: the final pose has no oscillatory mode to shape".into(),
            )
        })?;
        Ok(Some(ShaperTuning {
            kind: self.control.shaper.name(),
            pose,
            frequencies_hz,
            damping_ratios,
            duration_s: shaper.duration(),
            times: shaper.times,
            amplitudes: shaper.amplitudes,
        }))
    }

    /// The final pose of the manoeuvre (rad) and the spectrum there (oscillatory modes lowest
    /// first, largest real part): with hydraulic drives that of the whole closed loop (arm, oil
    /// columns, valves, controllers, active damping) linearized at rest at the final references
    /// ([`closed_loop_modes`]), since the position loop shifts the frequency and damping of the
    /// oil-column modes; otherwise the locked modal analysis.
    pub fn final_modes(
        &self,
        references: &[Reference],
    ) -> Result<(Vec<f64>, ClosedLoop), CaseError> {
        let nb = self.arm.booms.len();
        let driven: Vec<usize> = (0..self.arm.cylinders.len())
            .filter(|&j| !self.arm.cylinders[j].drive.is_passive())
            .collect();
        let lengths: Vec<f64> = references.iter().map(Reference::final_length).collect();
        let pose = pose_for_lengths(&self.arm, &driven, &lengths, &self.z0[..nb])?;
        let hydraulic = self
            .arm
            .cylinders
            .iter()
            .any(|c| matches!(c.drive, Drive::Hydraulic(_)));
        if !hydraulic {
            let arm = statics_equivalent(&self.arm, Some(&lengths));
            let analysis = modal_analysis(&arm, self.formulation, &pose, CylinderModel::Locked)?;
            let modes = analysis
                .modes
                .iter()
                .filter_map(|m| {
                    m.frequency_hz.map(|f| OscillatoryMode {
                        frequency_hz: f,
                        damping_ratio: m.damping_ratio,
                    })
                })
                .collect();
            let largest_real_part = analysis
                .modes
                .iter()
                .filter_map(|m| m.growth_rate)
                .fold(f64::NEG_INFINITY, f64::max);
            return Ok((
                pose,
                ClosedLoop {
                    modes,
                    largest_real_part,
                },
            ));
        }
        let mut arm = self.arm.clone();
        let z = held_at(&mut arm, self.formulation, &pose)?;
        let model = Model::compile(&arm, self.formulation)?;
        let zero = vec![0.0; model.coordinates()];
        let mut ws = Workspace::new(&model);
        let states = model.cylinder_states(&z, &zero, &mut ws);
        let rest = rest_states(&arm, &states)?;
        let holds = states
            .iter()
            .zip(&rest)
            .map(|(s, r)| Reference::hold(s.length + r.map_or(0.0, |r| r.position_error)))
            .collect();
        let actuation = Actuation::new(&model, holds, self.control.active_damping.clone());
        let x = state_vector(&model, &actuation, &rest, &z, &zero);
        let system = ArmSystem::driven(model, actuation);
        Ok((pose, closed_loop_modes(&system, 0.0, &x)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::HydraulicCylinder;

    /// At the rest state nothing flows: both pressure rates vanish (to 1e-9 of the rate a
    /// rated flow would cause: rounding of the closed form), the force is carried, and the
    /// spool is open by just what feeds the leakage from the high-pressure chamber.
    #[test]
    fn the_hydraulic_rest_state_is_at_rest() {
        let mut h = HydraulicCylinder::typical(7.854e-3, 5.391e-3, 2.0, 1.0);
        h.tank_pressure = 3e5;
        for force in [4e4, -3e4] {
            let r = hydraulic_rest_state(&h, force, 2.4, "test").unwrap();
            let (dpa, dpb) =
                hydraulics::pressure_rates(&h, r.spool, r.pressures[0], r.pressures[1], 2.4, 0.0);
            let (va, vb) = h.volumes(2.4);
            let scale = h.bulk_modulus * h.rated_flow / va.min(vb);
            assert!(
                dpa.abs() < 1e-9 * scale && dpb.abs() < 1e-9 * scale,
                "{dpa} {dpb}"
            );
            let f = hydraulics::pressure_force(&h, r.pressures[0], r.pressures[1]);
            assert!((f - force).abs() < 1e-6 * force.abs(), "{f} vs {force}");
            // Leakage from the high side to the low side must be fed into the high side, and the
            // chambers sit symmetric about the valve's null pressure.
            let high_is_piston = r.pressures[0] > r.pressures[1];
            assert_eq!(r.spool > 0.0, high_is_piston, "{r:?}");
            let null = h.supply_pressure + h.tank_pressure;
            assert!((r.pressures[0] + r.pressures[1] - null).abs() < 1e-6 * null);
            assert!((r.position_error - r.spool / h.position_gain).abs() < 1e-15);
        }
        let mut weak = h;
        weak.piston_area = 1e-3;
        weak.rod_side_area = 5e-4;
        let e = hydraulic_rest_state(&weak, 4e4, 2.4, "cylinders[2].drive")
            .unwrap_err()
            .to_string();
        assert!(e.contains("cylinders[2].drive") && e.contains("bar"), "{e}");
    }
}
