//! Static hold forces: the cylinder preloads f0 that hold the rigid arm at rest in a pose.
//!
//! At rest (z' = 0, z'' = 0) and with the springs relaxed at the pose, the angle equations of the
//! rigid model read Q_g,theta + J_theta^T f0 = 0 (eqs. 11-13 with theta'' = 0): N equations for
//! the preloads of N cylinders. They are solved with the model's own gravity load and cylinder
//! Jacobians, so nothing is typed in by hand.

use crate::dynamics::Workspace;
use crate::model::{Arm, Formulation, Model, ModelError};
use nalgebra::{DMatrix, DVector};

/// Preloads f0 (N), one per cylinder, that hold the rigid `arm` at rest at the angles `pose`
/// (rad). Requires as many cylinders as booms and a pose where the cylinders can hold the arm.
pub fn hold_preloads(arm: &Arm, pose: &[f64]) -> Result<Vec<f64>, ModelError> {
    let nb = arm.booms.len();
    if pose.len() != nb {
        return Err(ModelError::WrongLength {
            field: "initial.theta".into(),
            found: pose.len(),
            expected: nb,
            why: "one angle per boom",
        });
    }
    if arm.cylinders.len() != nb {
        return Err(ModelError::HoldUnsolvable {
            reason: format!(
                "{} cylinders for {} booms: the hold preloads need one cylinder per boom",
                arm.cylinders.len(),
                nb
            ),
        });
    }
    let mut unloaded = arm.clone();
    for c in &mut unloaded.cylinders {
        c.law.preload = 0.0;
    }
    let model = Model::compile(&unloaded, Formulation::Rigid)?;
    let mut ws = Workspace::new(&model);
    let zdot = vec![0.0; nb];
    let states = model.cylinder_states(pose, &zdot, &mut ws);
    // Relax the springs at the pose so that only gravity and f0 remain.
    for (c, s) in unloaded.cylinders.iter_mut().zip(&states) {
        c.law.free_length = s.length;
    }
    let model = Model::compile(&unloaded, Formulation::Rigid)?;
    model.assemble(pose, &zdot, &mut ws);
    let gravity = DVector::from_column_slice(ws.force.as_slice());
    let mut jt = DMatrix::zeros(nb, nb);
    for (j, s) in ws.cylinders.iter().enumerate() {
        for i in 0..nb {
            jt[(i, j)] = s.jacobian[i];
        }
    }
    let lu = jt.lu();
    let preload = lu
        .solve(&(-gravity))
        .ok_or_else(|| ModelError::HoldUnsolvable {
            reason: "the cylinder Jacobian J_theta is singular at this pose".into(),
        })?;
    if preload.iter().any(|f| !f.is_finite()) {
        return Err(ModelError::HoldUnsolvable {
            reason: "the cylinder Jacobian J_theta is singular at this pose".into(),
        });
    }
    Ok(preload.iter().copied().collect())
}
