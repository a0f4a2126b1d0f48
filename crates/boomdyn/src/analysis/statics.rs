//! Static hold forces: the cylinder preloads f0 that hold the rigid arm at rest in a pose.
//!
//! At rest (z' = 0, z'' = 0) the angle equations of the rigid model read
//!   f_theta(pose; f0) = Q_g,theta + J_theta^T F = 0,  F_j = f0_j - c_j (y_j - y_free,j)
//! (eqs. 11-13 with theta'' = 0, the cylinder law of eq. 10 at rest). The preloads of the
//! cylinders marked "hold" are the unknowns; the other cylinders keep their given preloads and
//! every spring keeps its free length, so their forces move to the right-hand side. With as many
//! hold cylinders as booms this is a square linear system, solved with the model's own gravity
//! load and cylinder Jacobians: nothing is typed in by hand.

use crate::dynamics::{DriveInputs, Workspace};
use crate::model::{Arm, Drive, Formulation, Model, ModelError};
use nalgebra::{DMatrix, DVector};

/// Axial stiffness that stands in for an ideal stroke servo in the locked modal analysis (N/m):
/// four orders above an oil column, so it changes the low frequencies by < 1e-4.
const SERVO_STIFFNESS: f64 = 1e11;

/// The arm with every cylinder as a passive preload of its current force (no spring), for the
/// statics; the locked stiffness of hydraulic drives is their oil column at `lengths` (m).
pub fn statics_equivalent(arm: &Arm, lengths: Option<&[f64]>) -> Arm {
    let mut arm = arm.clone();
    for (j, c) in arm.cylinders.iter_mut().enumerate() {
        match &c.drive {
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
                    // The pressures of the rest state that carries the preload, for a
                    // pressure-dependent bulk modulus (those of the rod-pressure start when
                    // there is none; a constant modulus does not look at them).
                    let pressures = crate::dynamics::hydraulics::rest_state(h, c.law.preload, y[j])
                        .map(|r| r.pressures)
                        .unwrap_or_else(|_| {
                            crate::dynamics::hydraulics::initial_pressures(h, c.law.preload, y[j])
                        });
                    c.locked_stiffness = h.oil_column_stiffness(y[j], pressures);
                }
            }
        }
        c.drive = Drive::Passive {};
    }
    arm
}

/// Preloads f0 (N), one per cylinder, that hold the rigid `arm` at rest at the angles `pose`
/// (rad), solving for every cylinder. Requires as many cylinders as booms.
pub fn hold_preloads(arm: &Arm, pose: &[f64]) -> Result<Vec<f64>, ModelError> {
    hold_preloads_for(arm, pose, &vec![true; arm.cylinders.len()])
}

/// Preloads f0 (N), one per cylinder, that hold the rigid `arm` at rest at `pose` (rad): the
/// cylinders with `hold[j]` get the solved preload, the others keep the preload in `arm`.
/// Requires as many hold cylinders as booms and a pose where they can hold the arm.
pub fn hold_preloads_for(arm: &Arm, pose: &[f64], hold: &[bool]) -> Result<Vec<f64>, ModelError> {
    let nb = arm.booms.len();
    if pose.len() != nb {
        return Err(ModelError::WrongLength {
            field: "initial.theta".into(),
            found: pose.len(),
            expected: nb,
            why: "one angle per boom",
        });
    }
    let held: Vec<usize> = (0..arm.cylinders.len())
        .filter(|&j| hold.get(j) == Some(&true))
        .collect();
    if held.len() != nb {
        return Err(ModelError::HoldUnsolvable {
            reason: format!(
                "{} cylinders with preload = \"hold\" for {} booms: the hold preloads need exactly one per boom",
                held.len(),
                nb
            ),
        });
    }
    // Every cylinder pushes with its preload at rest: the driven ones as preloads without a
    // spring (their solver states are set from these forces afterwards).
    let mut known = statics_equivalent(arm, None);
    for &j in &held {
        known.cylinders[j].law.preload = 0.0;
    }
    let model = Model::compile(&known, Formulation::Rigid)?;
    let mut ws = Workspace::new(&model);
    let zdot = vec![0.0; nb];
    // Everything but the unknown preloads: gravity, springs, the given preloads.
    model.assemble(pose, &zdot, DriveInputs::passive(), &mut ws);
    let rest = DVector::from_column_slice(ws.force.as_slice());
    let mut jt = DMatrix::zeros(nb, nb);
    for (col, &j) in held.iter().enumerate() {
        for i in 0..nb {
            jt[(i, col)] = ws.cylinders[j].jacobian[i];
        }
    }
    let singular = || ModelError::HoldUnsolvable {
        reason: "the Jacobian of the hold cylinders J_theta is singular at this pose".into(),
    };
    if rest.iter().any(|f| !f.is_finite()) {
        return Err(ModelError::HoldUnsolvable {
            reason: "the loads on the arm at this pose are not finite numbers: the masses, \
                     lengths and gravity are beyond any physical range"
                .into(),
        });
    }
    let solved = jt.lu().solve(&(-rest)).ok_or_else(singular)?;
    if solved.iter().any(|f| !f.is_finite()) {
        return Err(singular());
    }
    let mut preloads: Vec<f64> = arm.cylinders.iter().map(|c| c.law.preload).collect();
    for (col, &j) in held.iter().enumerate() {
        preloads[j] = solved[col];
    }
    Ok(preloads)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulation::simulate;
    use crate::solve::{OutputGrid, SolverSettings};

    /// A driven cylinder with a given preload pushes with it in the hold statics (its solver
    /// states are set from that force at the start): with the solved preloads of the two hold
    /// cylinders, every generalized force of the rigid arm at the pose balances to rounding when
    /// all three cylinders are written as plain preloads of the passive law (no spring), and the
    /// given force changes the solved ones.
    #[test]
    fn a_driven_cylinder_with_a_given_preload_counts_in_the_hold_statics() {
        use crate::model::{Attachment, Cylinder, HydraulicCylinder, PassiveLaw};
        let pose = [2.09, 0.52];
        let with_third = |preload: f64, drive: Drive| {
            let mut arm = Arm::seed(0, [0.0, 0.0]);
            arm.cylinders.push(Cylinder {
                base: Attachment::Ground { x: 0.6, y: -0.8 },
                rod: Attachment::Boom {
                    boom: 0,
                    abscissa: 3.0,
                },
                law: PassiveLaw {
                    preload,
                    stiffness: 0.0,
                    damping: 0.0,
                    piston_mass: 20.0,
                    free_length: 3.0,
                },
                locked_stiffness: 1.2e7,
                drive,
            });
            arm
        };
        let hydraulic = Drive::Hydraulic(HydraulicCylinder::typical(7.854e-3, 5.391e-3, 2.0, 1.0));
        let hold = [true, true, false];
        for drive in [Drive::Stroke {}, hydraulic] {
            let arm = with_third(8e3, drive.clone());
            let f0 = hold_preloads_for(&arm, &pose, &hold).unwrap();
            assert_eq!(f0[2], 8e3);
            let mut passive = with_third(8e3, Drive::Passive {});
            for (c, f) in passive.cylinders.iter_mut().zip(&f0) {
                c.law.preload = *f;
                c.law.stiffness = 0.0;
            }
            let model = Model::compile(&passive, Formulation::Rigid).unwrap();
            let mut ws = Workspace::new(&model);
            model.assemble(&pose, &[0.0; 2], DriveInputs::passive(), &mut ws);
            let scale = f0.iter().fold(0.0f64, |m, f| m.max(f.abs()));
            assert!(
                ws.force.iter().all(|f| f.abs() < 1e-9 * scale),
                "{drive:?}: residual {:?}",
                ws.force
            );
            let without = hold_preloads_for(&with_third(0.0, drive), &pose, &hold).unwrap();
            assert!((without[0] - f0[0]).abs() > 1.0, "{without:?} vs {f0:?}");
        }
    }

    /// The rigid arm stays at rest with the solved preloads, also with a stiff spring whose
    /// free length differs from the pose's length and with one cylinder's preload given.
    #[test]
    fn hold_keeps_the_rigid_arm_at_rest_with_springs_and_fixed_preloads() {
        let pose = [2.09, 0.52];
        for (stiffness, hold) in [
            (0.03, [true, true]),
            (1e5, [true, true]),
            (1e5, [true, false]),
        ] {
            let mut arm = Arm::seed(0, [0.0, 30e3]);
            for c in &mut arm.cylinders {
                c.law.stiffness = stiffness;
                c.law.free_length -= 0.2;
            }
            let f0 = hold_preloads_for(&arm, &pose[..], &hold);
            if hold == [true, false] {
                // One hold cylinder for two booms cannot hold the arm.
                assert!(f0.unwrap_err().to_string().contains("exactly one per boom"));
                continue;
            }
            let f0 = f0.unwrap();
            for (c, f) in arm.cylinders.iter_mut().zip(&f0) {
                c.law.preload = *f;
            }
            let model = Model::compile(&arm, Formulation::Rigid).unwrap();
            let grid = OutputGrid {
                t_end: 1.0,
                dt_out: 0.1,
            };
            let run = simulate(
                &model,
                &[2.09, 0.52, 0.0, 0.0],
                grid,
                &SolverSettings::default(),
                &mut crate::simulation::unobserved,
            )
            .unwrap();
            let moved = run.results.booms[0]
                .angle
                .iter()
                .map(|t| (t - 2.09).abs())
                .fold(0.0, f64::max);
            assert!(moved < 1e-10, "c = {stiffness}: theta1 moved by {moved}");
        }
    }
}
