//! Static hold forces: the cylinder preloads f0 that hold the rigid arm at rest in a pose.
//!
//! At rest (z' = 0, z'' = 0) the angle equations of the rigid model read
//!   f_theta(pose; f0) = Q_g,theta + J_theta^T F = 0,  F_j = f0_j - c_j (y_j - y_free,j)
//! (eqs. 11-13 with theta'' = 0, the cylinder law of eq. 10 at rest). The preloads of the
//! cylinders marked "hold" are the unknowns; the other cylinders keep their given preloads and
//! every spring keeps its free length, so their forces move to the right-hand side. With as many
//! hold cylinders as booms this is a square linear system, solved with the model's own gravity
//! load and cylinder Jacobians: nothing is typed in by hand. A joint that no cylinder spans is a
//! free pin: the angle of the boom behind it is an unknown instead, and the link hangs in its
//! own (stable) equilibrium, found by Newton with the joint springs of the arm.

use crate::dynamics::{DriveInputs, Workspace};
use crate::model::{Arm, Attachment, Drive, Formulation, Model, ModelError};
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
#[cfg(test)]
pub fn hold_preloads(arm: &Arm, pose: &[f64]) -> Result<Vec<f64>, ModelError> {
    hold_preloads_for(arm, pose, &vec![true; arm.cylinders.len()])
}

/// Preloads f0 (N), one per cylinder, that hold the rigid `arm` at rest at `pose` (rad): the
/// cylinders with `hold[j]` get the solved preload, the others keep the preload in `arm`.
/// Requires as many hold cylinders as booms whose joint a cylinder spans, and a pose where they
/// can hold the arm; free joints hang in their equilibrium ([`held_pose`]).
#[cfg(test)]
pub fn hold_preloads_for(arm: &Arm, pose: &[f64], hold: &[bool]) -> Result<Vec<f64>, ModelError> {
    held_pose(arm, pose, hold).map(|(_, preloads)| preloads)
}

/// Whether some cylinder spans joint k (0-based; it joins boom k to what is inside it): one end
/// on the ground or a boom inside k, the other on boom k or beyond. A joint that no cylinder
/// spans is a free pin.
pub fn joint_is_driven(arm: &Arm, k: usize) -> bool {
    // The body an end sits on: 0 for the ground, boom b + 1 otherwise.
    let body = |a: Attachment| match a {
        Attachment::Ground { .. } => 0,
        Attachment::Boom { boom, .. } => boom + 1,
    };
    arm.cylinders.iter().any(|c| {
        let (a, b) = (body(c.base), body(c.rod));
        a.min(b) <= k && a.max(b) > k
    })
}

/// The rest pose and hold preloads of the rigid `arm` near `pose` (rad). The unknowns are the
/// preloads of the cylinders with `hold[j]` and the angles of the booms behind free joints
/// (joints no cylinder spans, see [`joint_is_driven`]), one per boom in all; the other angles
/// stay as given (absolute). The residual f_theta(pose) + J_theta^T f0 = 0 is linear in f0
/// (columns J_j exactly) and solved for the free angles by Newton (columns by central
/// differences). A free link must hang stably: its own stiffness -d f_free / d theta_free with
/// the driven angles and the preloads fixed must be positive definite; if Newton from `pose`
/// finds an unstable balance (a link standing on its head), it starts again from the free links
/// hanging straight down.
pub fn held_pose(
    arm: &Arm,
    pose: &[f64],
    hold: &[bool],
) -> Result<(Vec<f64>, Vec<f64>), ModelError> {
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
    let free: Vec<usize> = (0..nb).filter(|&k| !joint_is_driven(arm, k)).collect();
    if held.len() + free.len() != nb {
        let joints = if free.is_empty() {
            String::new()
        } else {
            format!(
                " less the {} free joint{} ({}) that hang in their own equilibrium",
                free.len(),
                if free.len() == 1 { "" } else { "s" },
                numbers(&free)
            )
        };
        return Err(ModelError::HoldUnsolvable {
            reason: format!(
                "{} cylinders with preload = \"hold\" for {} booms{joints}: the hold preloads \
                 need exactly one per driven joint",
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
    let solve = |start: &[f64]| solve_rest(&model, start, &held, &free);
    let (pose, solved) = match solve(pose)? {
        Rest::Stable(p, f) => (p, f),
        Rest::Unstable(_) => {
            let mut hanging = pose.to_vec();
            for &k in &free {
                hanging[k] = -std::f64::consts::FRAC_PI_2;
            }
            match solve(&hanging)? {
                Rest::Stable(p, f) => (p, f),
                Rest::Unstable(p) => {
                    return Err(ModelError::HoldUnsolvable {
                        reason: format!(
                            "the free joint{} {} found only an unstable balance (at theta = {}): \
                             give the free links a pose near where they hang",
                            if free.len() == 1 { "" } else { "s" },
                            numbers(&free),
                            free.iter()
                                .map(|&k| format!("{:.4}", p[k]))
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    })
                }
            }
        }
    };
    let mut preloads: Vec<f64> = arm.cylinders.iter().map(|c| c.law.preload).collect();
    for (col, &j) in held.iter().enumerate() {
        preloads[j] = solved[col];
    }
    Ok((pose, preloads))
}

/// Joint numbers from 1, "2, 3", for messages.
fn numbers(joints: &[usize]) -> String {
    let n: Vec<String> = joints.iter().map(|k| (k + 1).to_string()).collect();
    n.join(", ")
}

/// What Newton found: a stable rest (pose, hold preloads) or an unstable one (pose).
enum Rest {
    Stable(Vec<f64>, Vec<f64>),
    Unstable(Vec<f64>),
}

/// Newton on (hold preloads, free angles) of [`held_pose`] from `start`.
fn solve_rest(
    model: &Model,
    start: &[f64],
    held: &[usize],
    free: &[usize],
) -> Result<Rest, ModelError> {
    let nb = start.len();
    let mut ws = Workspace::new(model);
    let zdot = vec![0.0; nb];
    // Everything but the unknown preloads: gravity, springs, joint springs, given preloads.
    let rest_force = |theta: &[f64], ws: &mut Workspace| -> Result<DVector<f64>, ModelError> {
        model.assemble(theta, &zdot, DriveInputs::passive(), ws);
        let f = DVector::from_column_slice(ws.force.as_slice());
        if f.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::HoldUnsolvable {
                reason: "the loads on the arm at this pose are not finite numbers: the masses, \
                         lengths and gravity are beyond any physical range"
                    .into(),
            });
        }
        Ok(f)
    };
    let singular = || ModelError::HoldUnsolvable {
        reason: "the Jacobian of the hold cylinders J_theta is singular at this pose".into(),
    };
    let mut theta = start.to_vec();
    let mut preloads = vec![0.0; held.len()];
    let h = 1e-7;
    for iteration in 0..60 {
        let rest = rest_force(&theta, &mut ws)?;
        let mut jt = DMatrix::zeros(nb, nb);
        for (col, &j) in held.iter().enumerate() {
            for i in 0..nb {
                jt[(i, col)] = ws.cylinders[j].jacobian[i];
            }
        }
        let residual = &rest + jt.columns(0, held.len()) * DVector::from_column_slice(&preloads);
        let scale = rest.amax().max(1.0);
        // The free columns: d(rest + J f0)/d theta_k by central differences.
        let mut stiffness = DMatrix::zeros(nb, free.len());
        for (c, &k) in free.iter().enumerate() {
            let side = |sign: f64, ws: &mut Workspace| -> Result<DVector<f64>, ModelError> {
                let mut t = theta.clone();
                t[k] += sign * h;
                let r = rest_force(&t, ws)?;
                let mut r = r;
                for (col, &j) in held.iter().enumerate() {
                    for i in 0..nb {
                        r[i] += ws.cylinders[j].jacobian[i] * preloads[col];
                    }
                }
                Ok(r)
            };
            let d = (side(1.0, &mut ws)? - side(-1.0, &mut ws)?) / (2.0 * h);
            stiffness.set_column(c, &d);
            jt.set_column(held.len() + c, &d);
        }
        if free.is_empty() || residual.amax() <= 1e-11 * scale {
            if free.is_empty() {
                // Linear in the preloads: one solve.
                let solved = jt.lu().solve(&(-rest)).ok_or_else(singular)?;
                if solved.iter().any(|f| !f.is_finite()) {
                    return Err(singular());
                }
                return Ok(Rest::Stable(theta, solved.iter().copied().collect()));
            }
            let own = DMatrix::from_fn(free.len(), free.len(), |r, c| -stiffness[(free[r], c)]);
            let stable = own.symmetric_eigenvalues().min() > 0.0;
            return Ok(if stable {
                Rest::Stable(theta, preloads)
            } else {
                Rest::Unstable(theta)
            });
        }
        let step = jt.lu().solve(&(-&residual)).ok_or_else(singular)?;
        if step.iter().any(|v| !v.is_finite()) {
            return Err(singular());
        }
        // The preloads enter linearly: take them; limit the angle steps to 0.5 rad.
        let largest = free
            .iter()
            .enumerate()
            .map(|(c, _)| step[held.len() + c].abs())
            .fold(0.0, f64::max);
        let damp = if largest > 0.5 { 0.5 / largest } else { 1.0 };
        for (col, p) in preloads.iter_mut().enumerate() {
            *p += step[col];
        }
        for (c, &k) in free.iter().enumerate() {
            theta[k] += damp * step[held.len() + c];
        }
        if iteration == 59 {
            break;
        }
    }
    Err(ModelError::HoldUnsolvable {
        reason: format!(
            "Newton found no rest pose of the free joint{} {} in 60 iterations",
            if free.len() == 1 { "" } else { "s" },
            numbers(free)
        ),
    })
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
                assert!(f0
                    .unwrap_err()
                    .to_string()
                    .contains("exactly one per driven joint"));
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
