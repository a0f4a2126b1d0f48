//! Static equilibrium, linearization and natural modes.
//!
//! At a static equilibrium z0 (f(z0, 0) = 0) the equations M(z) z'' = f(z, z') linearize to
//!   M0 dz'' + C dz' + K dz = 0,   M0 = M(z0),  K = -df/dz,  C = -df/dz'  at (z0, 0);
//! the derivatives of M multiply z'' = 0 and drop out, and the velocity terms are quadratic in
//! z'. K is the Hessian of the potential (strain energy, gravity, cylinder preloads and springs:
//! the seed's eq. 9 and eq. 10 at rest), so it is symmetric; it is formed by central differences
//! of the assembled f, so nothing is derived twice by hand. A locked cylinder adds its
//! oil-column spring k_lock J^T J. The natural modes solve K phi = w^2 M0 phi, computed as the
//! symmetric problem (L^-1 K L^-T) psi = w^2 psi with M0 = L L^T, phi = L^-T psi. Damping ratios
//! are the modal projections zeta = phi^T C phi / (2 w) of mass-normalized shapes (exact for
//! proportional damping, first order in light damping).

use crate::dynamics::{DriveInputs, Workspace};
use crate::model::{Arm, Formulation, Model, ModelError};
use nalgebra::{DMatrix, DVector};
use num_dual::Dual64;
use serde::Serialize;

/// Why an analysis failed.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    /// The arm is invalid.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// Newton's method did not find the static equilibrium.
    #[error("static equilibrium not found at the pose after {iterations} Newton iterations (residual {residual:e})")]
    NoEquilibrium {
        /// Iterations made.
        iterations: usize,
        /// Largest remaining generalized force (N or N m).
        residual: f64,
    },
    /// The mass matrix is not positive definite at the pose.
    #[error("mass matrix is not positive definite at the pose")]
    MassMatrix,
    /// A coordinate list that does not fit the model.
    #[error("coordinate {index} does not exist: the model has {count} coordinates")]
    NoSuchCoordinate {
        /// The index given.
        index: usize,
        /// How many there are.
        count: usize,
    },
}

/// How cylinders enter the linearization.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum CylinderModel {
    /// Held by their valves: each an axial spring of its oil-column stiffness.
    #[default]
    Locked,
    /// As modelled by the passive law (preload, c, d): with the seed's tiny c the angles have
    /// almost no restoring stiffness and the pose is unstable.
    Passive,
}

impl std::str::FromStr for CylinderModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "locked" => Ok(CylinderModel::Locked),
            "passive" => Ok(CylinderModel::Passive),
            other => Err(format!(
                "cylinders = \"{other}\": expected \"locked\" or \"passive\""
            )),
        }
    }
}

/// A static equilibrium with the angles fixed at a pose.
#[derive(Debug, Clone, Serialize)]
pub struct Equilibrium {
    /// z0: the pose and the static modal coordinates (rad, m).
    pub z: Vec<f64>,
    /// Cylinder preloads f0 that hold it (N).
    pub preloads: Vec<f64>,
    /// Newton iterations used.
    pub iterations: usize,
    /// Largest remaining generalized force |f(z0, 0)| (N or N m).
    pub residual: f64,
}

/// Find the static equilibrium of `arm` in `formulation` with the boom angles at `pose` (rad):
/// the modal coordinates q and the cylinder preloads f0 such that f(z0, 0) = 0. Needs one
/// cylinder per boom. Returns the arm with those preloads and the equilibrium.
pub fn static_equilibrium(
    arm: &Arm,
    formulation: Formulation,
    pose: &[f64],
) -> Result<(Arm, Equilibrium), AnalysisError> {
    let (pose, rigid) = super::statics::held_pose(arm, pose, &vec![true; arm.cylinders.len()])?;
    let pose = &pose[..];
    // Free joints: their angles are unknowns beside the modal coordinates.
    let free: Vec<usize> = (0..arm.booms.len())
        .filter(|&k| !super::statics::joint_is_driven(arm, k))
        .collect();
    let mut arm = arm.clone();
    for (c, f0) in arm.cylinders.iter_mut().zip(&rigid) {
        c.law.preload = *f0;
    }
    let model = Model::compile(&arm, formulation)?;
    let nb = model.boom_count();
    let nz = model.coordinates();
    let mut z = vec![0.0; nz];
    z[..nb].copy_from_slice(pose);
    let zero = vec![0.0; nz];
    let mut ws = Workspace::new(&model);
    let mut preloads = rigid;
    // Residual with the preloads of this iterate: f is linear in f0 through J^T f0.
    let residual = |model: &Model, z: &[f64], f0: &[f64], base: &[f64], ws: &mut Workspace| {
        model.assemble(z, &zero, DriveInputs::passive(), ws);
        let mut r: Vec<f64> = ws.force.iter().copied().collect();
        for (j, s) in ws.cylinders.iter().enumerate() {
            for i in 0..nz {
                r[i] += s.jacobian[i] * (f0[j] - base[j]);
            }
        }
        r
    };
    let base = preloads.clone();
    let scale = {
        model.assemble(&z, &zero, DriveInputs::passive(), &mut ws);
        let g: f64 = ws
            .force
            .iter()
            .take(nb)
            .map(|v| v.abs())
            .fold(0.0, f64::max);
        g.max(1.0)
    };
    let mut iterations = 0;
    loop {
        let r = residual(&model, &z, &preloads, &base, &mut ws);
        let norm = r.iter().map(|v| v.abs()).fold(0.0, f64::max);
        if norm <= 1e-10 * scale || iterations >= 30 {
            if norm > 1e-6 * scale {
                return Err(AnalysisError::NoEquilibrium {
                    iterations,
                    residual: norm,
                });
            }
            for (c, f0) in arm.cylinders.iter_mut().zip(&preloads) {
                c.law.preload = *f0;
            }
            return Ok((
                arm,
                Equilibrium {
                    z,
                    preloads,
                    iterations,
                    residual: norm,
                },
            ));
        }
        // Unknowns: the free angles and q (columns by central differences) and f0 (columns
        // J_j exactly).
        let differenced: Vec<usize> = free.iter().copied().chain(nb..nz).collect();
        let unknowns = differenced.len() + preloads.len();
        let mut jac = DMatrix::zeros(nz, unknowns);
        for (col, &i) in differenced.iter().enumerate() {
            let h = 1e-7;
            let mut zp = z.clone();
            zp[i] += h;
            let rp = residual(&model, &zp, &preloads, &base, &mut ws);
            zp[i] -= 2.0 * h;
            let rm = residual(&model, &zp, &preloads, &base, &mut ws);
            for k in 0..nz {
                jac[(k, col)] = (rp[k] - rm[k]) / (2.0 * h);
            }
        }
        model.assemble(&z, &zero, DriveInputs::passive(), &mut ws);
        for (j, s) in ws.cylinders.iter().enumerate() {
            for k in 0..nz {
                jac[(k, differenced.len() + j)] = s.jacobian[k];
            }
        }
        let step =
            jac.lu()
                .solve(&(-DVector::from_vec(r)))
                .ok_or(AnalysisError::NoEquilibrium {
                    iterations,
                    residual: norm,
                })?;
        for (col, &i) in differenced.iter().enumerate() {
            z[i] += step[col];
        }
        for (j, f0) in preloads.iter_mut().enumerate() {
            *f0 += step[differenced.len() + j];
        }
        iterations += 1;
    }
}

/// The linearized equations M0 dz'' + C dz' + K dz = 0 at a state.
#[derive(Debug, Clone)]
pub(crate) struct Linearization {
    /// Coordinate names.
    pub names: Vec<String>,
    /// M0 = M(z0).
    pub mass: DMatrix<f64>,
    /// K = -df/dz, symmetrized (N/m, N m/rad, N/rad).
    pub stiffness: DMatrix<f64>,
    /// C = -df/dz'.
    pub damping: DMatrix<f64>,
    /// Largest |K - K^T| / max |K| before symmetrization: a check that z0 is an equilibrium of
    /// a conservative system (K is exact, by automatic differentiation, so rounding alone
    /// leaves 1e-15 or less there).
    pub asymmetry: f64,
}

/// Linearize `model` about (z0, z' = 0); cylinders as `cylinders`.
pub fn linearize(model: &Model, z0: &[f64], cylinders: CylinderModel) -> Linearization {
    let nz = model.coordinates();
    let mut ws = Workspace::new(model);
    let zero = vec![0.0; nz];
    let mass = model.mass_matrix(z0, &mut ws);
    let mut stiffness = DMatrix::zeros(nz, nz);
    let mut damping = DMatrix::zeros(nz, nz);
    // Exact columns -df/dz_i and -df/dz'_i by forward-mode automatic differentiation: one
    // assembly on dual numbers seeded with the unit direction e_i in z, and one in z'.
    let mut dual = Workspace::<Dual64>::for_scalar(model);
    let mut z = z0.iter().map(|&v| Dual64::from_re(v)).collect::<Vec<_>>();
    let mut zdot = vec![Dual64::from_re(0.0); nz];
    for i in 0..nz {
        z[i].eps = 1.0;
        model.assemble(&z, &zdot, DriveInputs::passive(), &mut dual);
        z[i].eps = 0.0;
        for k in 0..nz {
            stiffness[(k, i)] = -dual.force[k].eps;
        }
        zdot[i].eps = 1.0;
        model.assemble(&z, &zdot, DriveInputs::passive(), &mut dual);
        zdot[i].eps = 0.0;
        for k in 0..nz {
            damping[(k, i)] = -dual.force[k].eps;
        }
    }
    let scale = stiffness.amax().max(f64::MIN_POSITIVE);
    let asymmetry = (&stiffness - stiffness.transpose()).amax() / scale;
    let mut stiffness = (&stiffness + stiffness.transpose()) * 0.5;
    let damping = (&damping + damping.transpose()) * 0.5;
    if cylinders == CylinderModel::Locked {
        let states = model.cylinder_states(z0, &zero, &mut ws);
        for (c, s) in model.cylinders.iter().zip(&states) {
            let j = DVector::from_column_slice(&s.jacobian);
            stiffness += c.locked_stiffness * &j * j.transpose();
        }
    }
    Linearization {
        names: model.coordinate_names(),
        mass,
        stiffness,
        damping,
        asymmetry,
    }
}

/// One natural mode.
#[derive(Debug, Clone, Serialize)]
pub struct NaturalMode {
    /// w^2 (1/s^2); negative for a direction in which the pose is unstable.
    pub eigenvalue: f64,
    /// Natural frequency sqrt(w^2) / 2 pi (Hz); `None` when unstable.
    pub frequency_hz: Option<f64>,
    /// Growth rate sqrt(-w^2) (1/s) of an unstable direction.
    pub growth_rate: Option<f64>,
    /// Modal damping ratio phi^T C phi / (2 w).
    pub damping_ratio: f64,
    /// Mass-normalized shape (phi^T M0 phi = 1), one entry per coordinate of the analysis.
    pub shape: Vec<f64>,
    /// Coordinates with the largest shares of the modal kinetic energy, largest first, with
    /// their shares (0..1).
    pub dominant: Vec<(String, f64)>,
}

/// Natural modes of `lin`, lowest first. With `coordinates`, only those coordinates move (the
/// others are locked at z0), e.g. the modal coordinates of one boom with its angle held.
pub fn natural_modes(
    lin: &Linearization,
    coordinates: Option<&[usize]>,
) -> Result<Vec<NaturalMode>, AnalysisError> {
    let n = lin.mass.nrows();
    let free: Vec<usize> = match coordinates {
        Some(c) => {
            if let Some(&bad) = c.iter().find(|&&i| i >= n) {
                return Err(AnalysisError::NoSuchCoordinate {
                    index: bad,
                    count: n,
                });
            }
            c.to_vec()
        }
        None => (0..n).collect(),
    };
    let m = lin.mass.select_rows(&free).select_columns(&free);
    let k = lin.stiffness.select_rows(&free).select_columns(&free);
    let c = lin.damping.select_rows(&free).select_columns(&free);
    let chol = m.clone().cholesky().ok_or(AnalysisError::MassMatrix)?;
    let l = chol.l();
    let l_inv = l.clone().try_inverse().ok_or(AnalysisError::MassMatrix)?;
    let a = &l_inv * &k * l_inv.transpose();
    let a = (&a + a.transpose()) * 0.5;
    let eig = a.symmetric_eigen();
    let mut order: Vec<usize> = (0..free.len()).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let mut modes = Vec::with_capacity(order.len());
    for i in order {
        let lambda = eig.eigenvalues[i];
        let phi = l_inv.transpose() * eig.eigenvectors.column(i);
        // Sign convention: the largest component positive.
        let big = phi
            .iter()
            .copied()
            .fold(0.0f64, |a, b| if b.abs() > a.abs() { b } else { a });
        let phi = if big < 0.0 { -phi } else { phi };
        let omega = lambda.abs().sqrt();
        let modal_damping = (phi.transpose() * &c * &phi)[(0, 0)];
        let mphi = &m * &phi;
        let total: f64 = (0..phi.len()).map(|r| (phi[r] * mphi[r]).abs()).sum();
        let mut shares: Vec<(String, f64)> = (0..phi.len())
            .map(|r| (lin.names[free[r]].clone(), (phi[r] * mphi[r]).abs() / total))
            .collect();
        shares.sort_by(|a, b| b.1.total_cmp(&a.1));
        shares.truncate(3);
        shares.retain(|s| s.1 >= 0.05);
        let mut shape = vec![0.0; n];
        for (r, &idx) in free.iter().enumerate() {
            shape[idx] = phi[r];
        }
        modes.push(NaturalMode {
            eigenvalue: lambda,
            frequency_hz: (lambda > 0.0).then(|| omega / (2.0 * std::f64::consts::PI)),
            growth_rate: (lambda < 0.0).then_some(omega),
            damping_ratio: if omega > 0.0 {
                modal_damping / (2.0 * omega)
            } else {
                0.0
            },
            shape,
            dominant: shares,
        });
    }
    Ok(modes)
}

/// The whole modal analysis of a pose: the arm held there, its linearization and its modes.
#[derive(Debug, Clone)]
pub struct ModalAnalysis {
    /// The model compiled with the equilibrium preloads.
    pub(crate) model: Model,
    /// The static equilibrium.
    pub equilibrium: Equilibrium,
    /// The linearization about it.
    pub(crate) linearization: Linearization,
    /// Natural modes, lowest first.
    pub modes: Vec<NaturalMode>,
}

impl ModalAnalysis {
    /// The modal basis of each boom (correction modes and their frequencies included).
    pub fn bases(&self) -> Vec<crate::model::BoomBasis> {
        self.model.bases()
    }

    /// Names of the coordinates the mode shapes are given in (`theta{k}`, `q{k}_{p}`).
    pub fn coordinate_names(&self) -> &[String] {
        &self.linearization.names
    }

    /// Largest |K - K^T| / max |K| of the linearized stiffness before symmetrization: a check
    /// that the state is an equilibrium of a conservative system (rounding leaves 1e-15 or less).
    pub fn stiffness_asymmetry(&self) -> f64 {
        self.linearization.asymmetry
    }
}

/// Static equilibrium of `arm` at `pose` (rad), linearization there with `cylinders`, and the
/// natural modes of all coordinates.
pub fn modal_analysis(
    arm: &Arm,
    formulation: Formulation,
    pose: &[f64],
    cylinders: CylinderModel,
) -> Result<ModalAnalysis, AnalysisError> {
    let (held, equilibrium) = static_equilibrium(arm, formulation, pose)?;
    let model = Model::compile(&held, formulation)?;
    let linearization = linearize(&model, &equilibrium.z, cylinders);
    let modes = natural_modes(&linearization, None)?;
    Ok(ModalAnalysis {
        model,
        equilibrium,
        linearization,
        modes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Arm, Boom, ModeFamily, Platform};

    /// A single uniform boom with its angle held: the pinned-pinned beam, whose frequencies are
    /// (p pi / l)^2 sqrt(EI / rho) / (2 pi) exactly for the sine modes.
    /// Structural damping: the modal analysis finds back the damping ratio put into each mode.
    #[test]
    fn modal_damping_ratio_is_recovered_by_the_modal_analysis() {
        let arm = Arm {
            booms: vec![Boom {
                length: 8.5,
                mass: 550.0,
                bending_stiffness: 5e8,
                modes: 4,
                mode_family: ModeFamily::PinnedPinnedSine,
                damping_ratio: 0.02,
                correction_modes: false,
                section: None,
            }],
            cylinders: vec![],
            platform: Platform { mass: 0.0 },
            gravity: 0.0,
            point_masses: Vec::new(),
            joints: Vec::new(),
        };
        let model = Model::compile(&arm, Formulation::Full).unwrap();
        let lin = linearize(&model, &[0.0; 5], CylinderModel::Locked);
        let modes = natural_modes(&lin, Some(&[1, 2, 3, 4])).unwrap();
        for m in &modes {
            assert!((m.damping_ratio - 0.02).abs() < 1e-9, "{}", m.damping_ratio);
        }
    }

    #[test]
    fn single_boom_with_locked_angle_has_the_pinned_pinned_frequencies() {
        let (l, m, ei) = (7.5, 650.0, 6e8);
        let arm = Arm {
            booms: vec![Boom {
                length: l,
                mass: m,
                bending_stiffness: ei,
                modes: 8,
                mode_family: ModeFamily::PinnedPinnedSine,
                damping_ratio: 0.0,
                correction_modes: false,
                section: None,
            }],
            cylinders: vec![],
            platform: Platform { mass: 0.0 },
            gravity: 0.0,
            point_masses: Vec::new(),
            joints: Vec::new(),
        };
        for formulation in [Formulation::Full, Formulation::Paper] {
            let model = Model::compile(&arm, formulation).unwrap();
            let lin = linearize(&model, &[1.0; 9].map(|_| 0.0), CylinderModel::Locked);
            let q: Vec<usize> = (1..9).collect();
            let modes = natural_modes(&lin, Some(&q)).unwrap();
            for (p, mode) in modes.iter().enumerate() {
                let p = (p + 1) as f64;
                let exact = (p * std::f64::consts::PI / l).powi(2) * (ei / (m / l)).sqrt()
                    / (2.0 * std::f64::consts::PI);
                let f = mode.frequency_hz.unwrap();
                assert!(
                    ((f - exact) / exact).abs() < 1e-6,
                    "{formulation}, p = {p}: {f} vs {exact}"
                );
            }
        }
    }
}

/// A complex pair lambda = -zeta w +- i w sqrt(1 - zeta^2) of a first-order system.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OscillatoryMode {
    /// Undamped natural frequency |lambda| / 2 pi (Hz).
    pub frequency_hz: f64,
    /// Damping ratio -Re(lambda) / |lambda|; negative for a growing oscillation.
    pub damping_ratio: f64,
}

/// The spectrum of the whole driven system linearized at a state.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClosedLoop {
    /// Oscillatory modes (complex pairs), lowest frequency first.
    pub modes: Vec<OscillatoryMode>,
    /// Largest real part of all eigenvalues (1/s): > 0 means the state is unstable, with or
    /// without oscillation.
    pub largest_real_part: f64,
}

/// The modes of the whole driven system x' = g(t, x) (arm, oil columns, valves and
/// controllers) about the state `x` at time `t`: the eigenvalues of the Jacobian dg/dx, formed
/// column by column from the exact products J e_i of forward-mode automatic differentiation
/// ([`crate::simulation::ArmSystem::jacobian`]), exact to rounding.
pub fn closed_loop_modes(
    system: &crate::simulation::ArmSystem,
    t: f64,
    x: &[f64],
) -> Result<ClosedLoop, AnalysisError> {
    let jacobian = system.jacobian(t, x).ok_or(AnalysisError::MassMatrix)?;
    let eigenvalues = jacobian.complex_eigenvalues();
    let largest_real_part = eigenvalues
        .iter()
        .map(|l| l.re)
        .fold(f64::NEG_INFINITY, f64::max);
    let mut modes: Vec<OscillatoryMode> = eigenvalues
        .iter()
        .filter(|l| l.im > 0.0)
        .map(|l| {
            let w = l.norm();
            OscillatoryMode {
                frequency_hz: w / (2.0 * std::f64::consts::PI),
                damping_ratio: -l.re / w,
            }
        })
        .collect();
    modes.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
    Ok(ClosedLoop {
        modes,
        largest_real_part,
    })
}
