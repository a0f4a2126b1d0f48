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
use crate::analysis::statics::statics_equivalent;
use crate::control::{Actuation, Reference, ReferenceError, Shaper, ShaperError};
use crate::dynamics::hydraulics::{self, HydraulicState, RestState, RestStateError};
use crate::dynamics::{DynamicsError, Workspace};
use crate::model::{Arm, Drive, Formulation, Model, ModelError};
use crate::simulation::{ArmSystem, SimulationError, StateLayout};
use serde::Serialize;

/// Modes with a damping ratio below this are shaped (see [`PreparedRun::final_modes`]).
pub const LIGHTLY_DAMPED: f64 = 0.2;

/// A real eigenvalue above this (1/s) counts as a divergence of the closed loop: well above
/// the rounding (macheps times the norm of the Jacobian) on the exactly zero ones.
const UNSTABLE_RATE: f64 = 1e-6;

/// Why a case could not be set up. Cylinders are numbered from 1, as in the scenario file.
#[derive(Debug, thiserror::Error)]
pub enum CaseError {
    /// The arm is invalid.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The equilibrium or the modal analysis failed.
    #[error(transparent)]
    Analysis(#[from] AnalysisError),
    /// The system could not be assembled for the solver.
    #[error(transparent)]
    Simulation(#[from] SimulationError),
    /// A hydraulic cylinder starts outside its stroke.
    #[error("cylinders[{cylinder}].drive: the initial length {length:.4} m is outside the stroke ({closed} m to {open} m): expected closed_length <= length <= closed_length + stroke")]
    InitialStroke {
        /// Cylinder number.
        cylinder: usize,
        /// Its initial length (m).
        length: f64,
        /// Closed length (m).
        closed: f64,
        /// Fully open length (m).
        open: f64,
    },
    /// A hydraulic cylinder cannot carry its initial force at rest.
    #[error("cylinders[{cylinder}].drive: {source}")]
    RestState {
        /// Cylinder number.
        cylinder: usize,
        /// Why.
        source: RestStateError,
    },
    /// A cylinder's plan gives no reference.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// A reference leaves the stroke of its hydraulic cylinder.
    #[error("manoeuvre.cylinders[{cylinder}]: the reference ends at {end:.4} m, outside the stroke of cylinder {cylinder} ({closed} m to {open} m): expected a smaller move or a longer stroke")]
    ReferenceOutOfStroke {
        /// Cylinder number.
        cylinder: usize,
        /// Final reference length (m).
        end: f64,
        /// Closed length (m).
        closed: f64,
        /// Fully open length (m).
        open: f64,
    },
    /// The final pose of a shaped manoeuvre is not fixed by its driven cylinders.
    #[error("control.shaper: the final pose needs one driven cylinder per boom ({driven} driven for {booms} booms)")]
    ShaperPoseUndetermined {
        /// Driven cylinders.
        driven: usize,
        /// Booms.
        booms: usize,
    },
    /// The driven cylinders' Jacobian is singular at the final pose.
    #[error("control.shaper: the driven cylinders do not fix the pose")]
    ShaperPoseSingular,
    /// Newton found no pose with the final cylinder lengths.
    #[error("control.shaper: no pose has the final cylinder lengths of the manoeuvre")]
    ShaperPoseNotFound,
    /// The closed loop diverges without oscillating at the final pose.
    #[error("control.shaper: the closed loop is unstable at the final pose (it diverges at {rate:.3e} /s without oscillating): a shaped reference cannot help; expected other position gains or drives")]
    DivergentClosedLoop {
        /// Largest real part (1/s).
        rate: f64,
    },
    /// A mode of the closed loop has negative damping at the final pose.
    #[error("control.shaper: the closed loop is unstable at the final pose (a {frequency_hz:.3} Hz mode with damping ratio {:.2} %): a shaped reference cannot help; expected a lower cylinders[..].drive.position_gain or control.active_damping", 100.0 * damping_ratio)]
    UnstableMode {
        /// Frequency (Hz).
        frequency_hz: f64,
        /// Damping ratio (negative).
        damping_ratio: f64,
    },
    /// No shaper for a mode.
    #[error("control.shaper: {0}")]
    Shaper(#[from] ShaperError),
    /// No lightly damped oscillatory mode at the final pose.
    #[error("control.shaper: the final pose has no oscillatory mode to shape")]
    NoModeToShape,
    /// The commanded poses are not fixed by the driven cylinders.
    #[error("control.compensation: the commanded pose needs one driven cylinder per boom ({driven} driven for {booms} booms)")]
    CompensationUndetermined {
        /// Driven cylinders.
        driven: usize,
        /// Booms.
        booms: usize,
    },
    /// A boom whose mode family lets its tip leave the chord: the compensation places the
    /// platform through the chord angles.
    #[error("control.compensation: boom {boom} has mode_family = \"{family}\", whose tip deflects: the compensation places the platform through the chord angles and needs booms whose tips stay on their chords (\"pinned-pinned-sine\", with or without correction modes)")]
    CompensationTipDeflects {
        /// Boom number, 1-based.
        boom: usize,
        /// Its family's name.
        family: &'static str,
    },
    /// No rigid pose has the references' lengths at a knot.
    #[error(
        "control.compensation: no pose of the rigid arm has the reference lengths of t = {time} s"
    )]
    CompensationPose {
        /// The knot (s).
        time: f64,
    },
    /// The static equilibrium at the commanded pose does not put the platform on the command.
    #[error("control.compensation: the static equilibrium at the commanded pose of t = {time} s misses the platform by {miss:e} m")]
    CompensationPlatform {
        /// The knot (s).
        time: f64,
        /// Distance from the commanded point (m).
        miss: f64,
    },
    /// A run of the learning failed.
    #[error("control.compensation = \"dynamic\": learning run {iteration} failed: {reason}")]
    CompensationRun {
        /// The iteration, from 0 (the static references).
        iteration: usize,
        /// Why.
        reason: String,
    },
}

/// Which drives a case uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Drives {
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

/// The static start of one hydraulic cylinder, for summary.json (`run.hydraulic_start`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HydraulicStart {
    /// Cylinder number, from 1.
    pub cylinder: usize,
    /// The spool position that holds the arm at rest (in [-1, 1]).
    pub holding_spool: f64,
    /// Piston-side pressure p_A at t = 0 (Pa, gauge).
    pub pressure_a: f64,
    /// Rod-side pressure p_B at t = 0 (Pa, gauge).
    pub pressure_b: f64,
}

/// The static starts of the hydraulic cylinders among `rest` (one entry per cylinder).
fn hydraulic_starts(rest: &[Option<RestState>]) -> Vec<HydraulicStart> {
    rest.iter()
        .enumerate()
        .filter_map(|(j, r)| {
            r.map(|r| HydraulicStart {
                cylinder: j + 1,
                holding_spool: r.spool,
                pressure_a: r.pressures[0],
                pressure_b: r.pressures[1],
            })
        })
        .collect()
}

/// Actuation of `model` with `references`, the scenario's active damping and the holding
/// spools of the rest states `rest` (the base of open-loop commands).
fn actuation(
    model: &Model,
    references: Vec<Reference>,
    active_damping: Option<crate::control::ActiveDamping>,
    rest: &[Option<RestState>],
) -> Actuation {
    let mut actuation = Actuation::new(model, references, active_damping);
    actuation.holding_spools = rest.iter().map(|r| r.map_or(0.0, |r| r.spool)).collect();
    actuation
}

/// A case ready to integrate.
#[derive(Debug, Clone)]
pub(crate) struct Case {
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
    /// The static start of each hydraulic cylinder.
    pub hydraulic_start: Vec<HydraulicStart>,
}

impl Case {
    /// Why the equations of motion cannot be evaluated at x(0) and time `t`, if they cannot:
    /// the mass matrix not factorizable, the constraints singular, or a rate or cylinder force
    /// not finite. A run that failed this would record NaN at its first sample.
    pub fn initial_failure(&self, t: f64) -> Result<Option<DynamicsError>, CaseError> {
        let system = ArmSystem::driven(self.model.clone(), self.actuation.clone())?;
        system.layout().check(&self.x0)?;
        let mut scratch = system.scratch();
        let mut rates = vec![0.0; self.x0.len()];
        if let Err(e) = system.derivative(t, &self.x0, &mut scratch, &mut rates) {
            return Ok(Some(e));
        }
        let forces = scratch.workspace.cylinders.iter().map(|c| c.force);
        let finite = self
            .x0
            .iter()
            .chain(&rates)
            .copied()
            .chain(forces)
            .all(f64::is_finite);
        Ok((!finite).then_some(DynamicsError::NonFinite))
    }

    /// Integrate this case over `grid` with `settings`; `progress(t)` at every sample.
    pub fn simulate(
        &self,
        grid: crate::solve::OutputGrid,
        settings: &crate::solve::SolverSettings,
        progress: &mut dyn FnMut(f64) -> std::ops::ControlFlow<()>,
    ) -> Result<crate::simulation::RunResult, CaseError> {
        Ok(crate::simulation::simulate_driven(
            &self.model,
            self.actuation.clone(),
            &self.x0,
            grid,
            settings,
            progress,
        )?)
    }

    /// [`Case::simulate`] of two cases at once, in lock step where both integrate with DOP853
    /// (`simulation::simulate_driven_pair`): each result is the one it has alone.
    pub(crate) fn simulate_pair(
        cases: [&Case; 2],
        grids: [crate::solve::OutputGrid; 2],
        settings: [&crate::solve::SolverSettings; 2],
    ) -> [Result<crate::simulation::RunResult, CaseError>; 2] {
        let [a, b] = cases;
        crate::simulation::simulate_driven_pair([
            (&a.model, a.actuation.clone(), &a.x0, grids[0], settings[0]),
            (&b.model, b.actuation.clone(), &b.x0, grids[1], settings[1]),
        ])
        .map(|r| r.map_err(CaseError::from))
    }
}

/// The rest state of every hydraulic cylinder of `arm` (None for other drives) at the cylinder
/// states `states`, carrying the forces in `arm`'s preloads; checks the initial strokes.
pub(super) fn rest_states(
    arm: &Arm,
    states: &[crate::dynamics::CylinderState],
) -> Result<Vec<Option<RestState>>, CaseError> {
    arm.cylinders
        .iter()
        .zip(states)
        .enumerate()
        .map(|(j, (c, s))| match &c.drive {
            Drive::Hydraulic(h) => {
                let (closed, open) = (h.closed_length, h.closed_length + h.stroke);
                if !(closed..=open).contains(&s.length) {
                    return Err(CaseError::InitialStroke {
                        cylinder: j + 1,
                        length: s.length,
                        closed,
                        open,
                    });
                }
                hydraulics::rest_state(h, c.law.preload, s.length)
                    .map(Some)
                    .map_err(|source| CaseError::RestState {
                        cylinder: j + 1,
                        source,
                    })
            }
            _ => Ok(None),
        })
        .collect()
}

/// The static equilibrium of `arm` in `formulation` with the angles at `pose` (rad): puts the
/// cylinder forces that hold it into `arm`'s preloads and returns z.
pub(super) fn held_at(
    arm: &mut Arm,
    formulation: Formulation,
    pose: &[f64],
) -> Result<Vec<f64>, CaseError> {
    let (held, eq) = static_equilibrium(&statics_equivalent(arm, None), formulation, pose)?;
    for (c, h) in arm.cylinders.iter_mut().zip(&held.cylinders) {
        c.law.preload = h.law.preload;
    }
    Ok(eq.z)
}

/// x = [z, z', w] with every hydraulic cylinder's states at its rest state `rest`, the
/// high-pass state at the damping signal of that state (so the filter starts settled).
fn state_vector(
    model: &Model,
    actuation: &Actuation,
    rest: &[Option<RestState>],
    z: &[f64],
    zdot: &[f64],
) -> Vec<f64> {
    let states: Vec<Option<HydraulicState>> = model
        .cylinders
        .iter()
        .zip(rest)
        .enumerate()
        .map(|(j, (c, r))| match (&c.drive, r) {
            (Drive::Hydraulic(h), Some(r)) => Some(HydraulicState {
                pressures: r.pressures,
                spool: r.spool,
                filtered_signal: actuation.damping_signal(j, h, r.pressures, z),
            }),
            _ => None,
        })
        .collect();
    StateLayout::new(model).state_vector(z, zdot, &states)
}

/// The rigid pose (rad) at which the driven cylinders have the lengths `lengths` (m), by Newton
/// from `guess`; needs one driven cylinder per boom.
pub(crate) fn pose_for_lengths(
    arm: &Arm,
    driven: &[usize],
    lengths: &[f64],
    guess: &[f64],
) -> Result<Vec<f64>, CaseError> {
    let nb = arm.booms.len();
    if driven.len() != nb {
        return Err(CaseError::ShaperPoseUndetermined {
            driven: driven.len(),
            booms: nb,
        });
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
        let step = jac.lu().solve(&r).ok_or(CaseError::ShaperPoseSingular)?;
        for k in 0..nb {
            theta[k] -= step[k];
        }
    }
    Err(CaseError::ShaperPoseNotFound)
}

impl PreparedRun {
    /// The arm for static and modal analysis: every driven cylinder as a passive preload of its
    /// initial force without spring, locked as its oil column at the initial length (hydraulic)
    /// or as a near-rigid servo (stroke); passive cylinders as given. With only passive
    /// cylinders this is the arm itself.
    pub(crate) fn analysis_arm(&self) -> Result<Arm, ModelError> {
        if self.arm.cylinders.iter().all(|c| c.drive.is_passive()) {
            return Ok(self.arm.clone());
        }
        let model = Model::compile(&self.arm, Formulation::Full)?;
        let mut ws = Workspace::new(&model);
        let (z, zdot) =
            super::scenario::model_layout(&model, &self.arm.booms, &self.z0, &self.zdot0);
        let lengths: Vec<f64> = model
            .cylinder_states(&z, &zdot, &mut ws)
            .iter()
            .map(|s| s.length)
            .collect();
        Ok(statics_equivalent(&self.arm, Some(&lengths)))
    }

    /// Set up the case of `formulation` with `drives`; the references of the scenario's drives
    /// compensated as `control.compensation` asks (the ideal twin's never are: they are the
    /// command).
    pub(crate) fn case(&self, formulation: Formulation, drives: Drives) -> Result<Case, CaseError> {
        let case = self.uncompensated_case(formulation, drives)?;
        let compensation = self.control.compensation;
        if drives == Drives::Ideal || compensation.is_none() {
            return Ok(case);
        }
        let twin = self.uncompensated_case(Formulation::Rigid, Drives::Ideal)?;
        let corrections = self.corrections(
            compensation,
            formulation,
            &case.actuation.references,
            &twin.actuation.references,
            case.actuation.motion_end(),
        )?;
        Ok(match corrections {
            Some(c) => super::compensation::with_corrections(&case, c),
            None => case,
        })
    }

    /// Set up the case of `formulation` with `drives`, its references as the manoeuvre and the
    /// shaper give them.
    pub(crate) fn uncompensated_case(
        &self,
        formulation: Formulation,
        drives: Drives,
    ) -> Result<Case, CaseError> {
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
                Some(plan) => Reference::new(&arm, j, plan, start, theta0, &field)?,
                None => Reference::hold(start),
            };
            if let Drive::Hydraulic(h) = &arm.cylinders[j].drive {
                let end = r.final_length();
                let (closed, open) = (h.closed_length, h.closed_length + h.stroke);
                if !(closed..=open).contains(&end) {
                    return Err(CaseError::ReferenceOutOfStroke {
                        cylinder: j + 1,
                        end,
                        closed,
                        open,
                    });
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
        let actuation = actuation(
            &model,
            references,
            self.control.active_damping.clone(),
            &rest,
        );
        let x0 = state_vector(&model, &actuation, &rest, &z0, &zdot0);
        let initial_forces: Vec<f64> = arm.cylinders.iter().map(|c| c.law.preload).collect();
        Ok(Case {
            model,
            actuation,
            x0,
            initial_forces,
            tuning,
            hydraulic_start: hydraulic_starts(&rest),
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
            return Err(CaseError::DivergentClosedLoop {
                rate: spectrum.largest_real_part,
            });
        }
        if let Some(m) = modes.iter().find(|m| m.damping_ratio < 0.0) {
            return Err(CaseError::UnstableMode {
                frequency_hz: m.frequency_hz,
                damping_ratio: m.damping_ratio,
            });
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
            let s = Shaper::new(kind, mode.frequency_hz, zeta)?;
            shaper = Some(match shaper {
                None => s,
                Some(prev) => prev.convolve(&s),
            });
            frequencies_hz.push(mode.frequency_hz);
            damping_ratios.push(zeta);
        }
        let shaper = shaper.ok_or(CaseError::NoModeToShape)?;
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
    pub(crate) fn final_modes(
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
        let actuation = actuation(&model, holds, self.control.active_damping.clone(), &rest);
        let x = state_vector(&model, &actuation, &rest, &z, &zero);
        let system = ArmSystem::driven(model, actuation)?;
        Ok((pose, closed_loop_modes(&system, 0.0, &x)?))
    }
}
