//! Natural modes of a scenario's arm: at the static equilibrium of a pose, and the first
//! frequencies over a grid of poses; and the equations at one state, for independent checks.
//!
//! The arm analysed is the scenario's with every driven cylinder as a passive preload of its
//! initial force, locked as its oil column (hydraulic) or as a near-rigid servo (stroke)
//! (the statics equivalent of the arm).

use super::scenario::{Scenario, ScenarioError};
use crate::analysis::{
    frequency_map as map, modal_analysis, AnalysisError, CylinderModel, ModalAnalysis,
};
pub use crate::dynamics::{EnergyReport, Evaluation};
use crate::model::{Model, ModelError};

/// Why an analysis of a scenario cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum ModesError {
    /// The scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The arm cannot be compiled.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The equilibrium or the eigenvalue problem failed.
    #[error(transparent)]
    Analysis(#[from] AnalysisError),
    /// A pose needs one angle per boom.
    #[error("the pose has {found} angles: expected {expected} (one per boom, rad)")]
    Pose {
        /// Angles given.
        found: usize,
        /// Booms.
        expected: usize,
    },
    /// Holding a pose needs one cylinder per driven joint (a joint no cylinder spans is free).
    #[error("holding a pose needs one cylinder per boom whose joint is not free: the scenario has {cylinders} cylinders for {booms} booms with {free} free joints")]
    CylindersPerBoom {
        /// Cylinders of the scenario.
        cylinders: usize,
        /// Booms.
        booms: usize,
        /// Joints that no cylinder spans.
        free: usize,
    },
    /// A map over (theta1, theta2) needs two booms.
    #[error("a frequency map needs at least two booms: it varies theta1 and theta2")]
    TooFewBooms,
    /// The state does not have the model's coordinates.
    #[error("the state has {found} numbers: expected {expected} (z then z' for coordinates {coordinates})")]
    State {
        /// Numbers given.
        found: usize,
        /// 2 n.
        expected: usize,
        /// The coordinate names.
        coordinates: String,
    },
    /// A state entry is not finite.
    #[error("state entry {index} = {}: expected a finite number", crate::model::Short(*value))]
    NonFiniteState {
        /// Entry, from 1.
        index: usize,
        /// The value.
        value: f64,
    },
}

/// The scenario's prepared run with one cylinder per boom, its pose replaced by `pose` if
/// given.
fn held_scenario(
    scenario: &Scenario,
    origin: &str,
    pose: Option<&[f64]>,
) -> Result<(Scenario, super::scenario::PreparedRun), ModesError> {
    let mut scenario = scenario.clone();
    if let Some(p) = pose {
        if p.len() != scenario.booms.len() {
            return Err(ModesError::Pose {
                found: p.len(),
                expected: scenario.booms.len(),
            });
        }
        scenario.initial.theta = p.to_vec();
    }
    let prepared = scenario.prepare(origin)?;
    let arm = &prepared.arm;
    let free = (0..arm.booms.len())
        .filter(|&k| !crate::analysis::statics::joint_is_driven(arm, k))
        .count();
    if arm.cylinders.len() + free != arm.booms.len() {
        return Err(ModesError::CylindersPerBoom {
            cylinders: arm.cylinders.len(),
            booms: arm.booms.len(),
            free,
        });
    }
    Ok((scenario, prepared))
}

/// The natural modes of `scenario`'s arm at the static equilibrium of its initial pose (or of
/// `pose`, rad), with the cylinders `cylinders`, in the scenario's formulation.
pub fn modes(
    scenario: &Scenario,
    origin: &str,
    pose: Option<&[f64]>,
    cylinders: CylinderModel,
) -> Result<ModalAnalysis, ModesError> {
    let (scenario, prepared) = held_scenario(scenario, origin, pose)?;
    Ok(modal_analysis(
        &prepared.analysis_arm()?,
        prepared.formulation,
        &scenario.initial.theta,
        cylinders,
    )?)
}

/// The first two natural frequencies (Hz) over the poses theta1 x theta2 (rad), in parallel,
/// row-major with theta2 fastest; NaN where a pose has no stable equilibrium. The other boom
/// angles are those of the initial pose.
pub fn frequency_map(
    scenario: &Scenario,
    origin: &str,
    cylinders: CylinderModel,
    theta1: &[f64],
    theta2: &[f64],
) -> Result<(Vec<f64>, Vec<f64>), ModesError> {
    let (scenario, prepared) = held_scenario(scenario, origin, None)?;
    if prepared.arm.booms.len() < 2 {
        return Err(ModesError::TooFewBooms);
    }
    Ok(map(
        &prepared.analysis_arm()?,
        prepared.formulation,
        cylinders,
        theta1,
        theta2,
        &scenario.initial.theta,
    ))
}

/// M(z), f(z, z'), the cylinder lengths and Jacobians and the energy of `scenario`'s arm (its
/// analysis arm, see the module) at the state [z, z'] `state`, or at its initial state.
pub fn evaluate(
    scenario: &Scenario,
    origin: &str,
    state: Option<&[f64]>,
) -> Result<Evaluation, ModesError> {
    let prepared = scenario.prepare(origin)?;
    let model = Model::compile(&prepared.analysis_arm()?, prepared.formulation)?;
    let nz = model.coordinates();
    let x = match state {
        Some(x) if x.len() == 2 * nz => x.to_vec(),
        Some(x) => {
            return Err(ModesError::State {
                found: x.len(),
                expected: 2 * nz,
                coordinates: model.coordinate_names().join(", "),
            })
        }
        None => prepared.initial_state(&model),
    };
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        return Err(ModesError::NonFiniteState {
            index: i + 1,
            value: x[i],
        });
    }
    Ok(model.evaluate(&x[..nz], &x[nz..]))
}
