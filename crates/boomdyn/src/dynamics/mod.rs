//! Equations of motion of the boom chain: M(z) z'' = f(z, z', t) (seed eqs. 7-14).
//!
//! The operations here are the whole physics; everything else (hold forces, simulation,
//! metrics) is built from them:
//! - [`Model::assemble`]: mass matrix and right-hand side ([`equations`]),
//! - [`Model::accelerations`]: z'' and the cylinder forces,
//! - [`Model::energy`]: kinetic, gravitational, strain and cylinder energy,
//! - [`Model::platform_position`], [`Model::cylinder_states`]: outputs.

pub mod equations;
pub mod hydraulics;
pub mod kinematics;
pub(crate) mod program;
pub mod scalar;
pub mod size;

use crate::model::{Formulation, Model};
use kinematics::Jacobian;
use nalgebra::{DMatrix, DVector};
pub use scalar::Scalar;

/// Why z'' could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DynamicsError {
    /// Cholesky failed: M(z) is singular or indefinite at this state.
    #[error("mass matrix is not positive definite")]
    MassMatrixNotPositiveDefinite,
    /// The stroke constraints are dependent (two servos on one degree of freedom, say).
    #[error("the stroke constraints are singular: two stroke drives fix the same motion")]
    SingularConstraints,
    /// The state or the accelerations hold NaN or infinity.
    #[error("non-finite state or acceleration")]
    NonFinite,
}

/// Kinematics and forces of one cylinder at the current state.
#[derive(Debug, Clone, PartialEq)]
pub struct CylinderState<T = f64> {
    /// Length y (m).
    pub length: T,
    /// dy/dt (m/s).
    pub rate: T,
    /// d2y/dt2 (m/s^2), after [`Model::accelerations`].
    pub acceleration: T,
    /// J = dy/dz, one entry per coordinate.
    pub jacobian: Vec<T>,
    /// J' z' (m/s^2): the part of y'' that does not depend on z''.
    pub bias_acceleration: T,
    /// The drive's force on the arm without the piston inertia (N): f0 - c (y - y_free) - d y'
    /// (passive), the pressure, friction and end-stop force (hydraulic), or the constraint
    /// force (stroke, after [`Model::accelerations`]).
    pub drive_force: T,
    /// drive_force - m_y J' z' (N); without the constraint force for stroke drives.
    pub force_without_inertia: T,
    /// F = f0 - c (y - y_free) - d y' - m_y y'' (N), pushing positive, after accelerations.
    pub force: T,
}

impl<T: Scalar> Default for CylinderState<T> {
    fn default() -> Self {
        let zero = T::zero();
        CylinderState {
            length: zero,
            rate: zero,
            acceleration: zero,
            jacobian: Vec::new(),
            bias_acceleration: zero,
            drive_force: zero,
            force_without_inertia: zero,
            force: zero,
        }
    }
}

/// What the drives feed into the equations at one instant, indexed by cylinder: the chamber
/// pressures of the hydraulic cylinders (read by [`Model::assemble`]) and the references of the
/// stroke-driven ones (read by [`Model::accelerations`]). Entries of other drives are not read;
/// a model with a hydraulic or stroke cylinder needs an entry up to it (an index past the end
/// is a bug and panics, rather than a silent zero).
#[derive(Debug, Clone, Copy)]
pub struct DriveInputs<'a, T = f64> {
    /// (p_A, p_B) of each cylinder (Pa).
    pub chamber_pressures: &'a [[T; 2]],
    /// (y_ref, y_ref', y_ref'') of each cylinder (m, m/s, m/s^2).
    pub stroke_references: &'a [[f64; 3]],
    /// Force added to the preload f0 of each passive cylinder (N); none when empty.
    pub force_offsets: &'a [f64],
}

impl<T> DriveInputs<'_, T> {
    /// No inputs, for a model whose cylinders are all passive.
    pub fn passive() -> Self {
        DriveInputs {
            chamber_pressures: &[],
            stroke_references: &[],
            force_offsets: &[],
        }
    }
}

/// Owned [`DriveInputs`] with an entry for every cylinder.
#[derive(Debug, Clone)]
pub struct DriveInputBuffers<T = f64> {
    /// (p_A, p_B) of each cylinder (Pa).
    pub chamber_pressures: Vec<[T; 2]>,
    /// (y_ref, y_ref', y_ref'') of each cylinder (m, m/s, m/s^2).
    pub stroke_references: Vec<[f64; 3]>,
    /// Force added to the preload f0 of each passive cylinder (N).
    pub force_offsets: Vec<f64>,
}

impl<T: Scalar> DriveInputBuffers<T> {
    /// Zero pressures and references for every cylinder of `model`: for what does not depend on
    /// the drive forces (the mass matrix, the energy of the arm), or to be filled in.
    pub fn unloaded(model: &Model) -> Self {
        DriveInputBuffers {
            chamber_pressures: vec![[T::zero(); 2]; model.cylinders.len()],
            stroke_references: vec![[0.0; 3]; model.cylinders.len()],
            force_offsets: vec![0.0; model.cylinders.len()],
        }
    }

    /// The inputs as read by the equations.
    pub fn inputs(&self) -> DriveInputs<'_, T> {
        DriveInputs {
            chamber_pressures: &self.chamber_pressures,
            stroke_references: &self.stroke_references,
            force_offsets: &self.force_offsets,
        }
    }
}

/// Energy split of the current state (J).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Energy {
    /// 1/2 z'^T M z' with this formulation's M (pistons included).
    pub kinetic: f64,
    /// Gravitational potential (datum Y = 0): on the exact positions in `full`, on the rigid
    /// positions in `paper` (eq. 9).
    pub gravity: f64,
    /// Strain energy 1/2 sum EI int (v'')^2 dx.
    pub strain: f64,
    /// Cylinder potential -f0 (y - y_free) + c/2 (y - y_free)^2.
    pub cylinders: f64,
    /// Joint springs 1/2 k (r - r0)^2.
    pub joints: f64,
}

impl Energy {
    /// Sum of all parts (J).
    pub fn total(&self) -> f64 {
        self.kinetic + self.gravity + self.strain + self.cylinders + self.joints
    }
}

/// Scratch space reused by every evaluation, so that the right-hand side does not allocate;
/// over f64 for values, over [`num_dual::Dual64`] for exact Jacobian-vector products.
#[derive(Debug, Clone)]
pub struct Workspace<T: Scalar = f64> {
    pub(crate) e: Vec<[T; 2]>,
    pub(crate) n: Vec<[T; 2]>,
    pub(crate) theta_rate: Vec<T>,
    pub(crate) tip_deflection: Vec<T>,
    pub(crate) tip_deflection_rate: Vec<T>,
    pub(crate) jacobian_a: Vec<[T; 2]>,
    pub(crate) jacobian_b: Vec<[T; 2]>,
    /// M(z) after [`Model::assemble`].
    pub mass: DMatrix<T>,
    /// f(z, z') after [`Model::assemble`].
    pub force: DVector<T>,
    pub(crate) factor: DMatrix<T>,
    /// n_k . n_j (= e_k . e_j) and e_k . n_j of boom k and the boom j of coordinate b, at
    /// [k nz + b].
    pub(crate) nn: Vec<T>,
    pub(crate) en: Vec<T>,
    pub(crate) cq: DMatrix<T>,
    pub(crate) alpha: Vec<[T; 2]>,
    pub(crate) column_bias: Vec<[T; 2]>,
    pub(crate) scratch_p: Vec<T>,
    pub(crate) zero_rates: Vec<T>,
    /// Cylinder states after [`Model::assemble`] (forces after [`Model::accelerations`]).
    pub cylinders: Vec<CylinderState<T>>,
    pub(crate) constraint_columns: Vec<Vec<T>>,
    pub(crate) schur: DMatrix<T>,
    pub(crate) multipliers: Vec<T>,
}

impl Workspace {
    /// Scratch space sized for `model`.
    pub fn new(model: &Model) -> Workspace {
        Workspace::for_scalar(model)
    }
}

impl<T: Scalar> Workspace<T> {
    /// Scratch space of number type `T` sized for `model`.
    pub fn for_scalar(model: &Model) -> Workspace<T> {
        let nb = model.boom_count();
        let nz = model.coordinates();
        let strokes = model
            .cylinders
            .iter()
            .filter(|c| c.drive.is_stroke())
            .count();
        let (zero, one) = (T::zero(), T::one());
        Workspace {
            e: vec![[one, zero]; nb],
            n: vec![[zero, one]; nb],
            theta_rate: vec![zero; nb],
            tip_deflection: vec![zero; nb],
            tip_deflection_rate: vec![zero; nb],
            jacobian_a: vec![[zero; 2]; nz],
            jacobian_b: vec![[zero; 2]; nz],
            mass: DMatrix::zeros(nz, nz),
            force: DVector::zeros(nz),
            factor: DMatrix::zeros(nz, nz),
            nn: vec![zero; nb * nz],
            en: vec![zero; nb * nz],
            cq: DMatrix::zeros(nz, nb),
            alpha: vec![[zero; 2]; nz],
            column_bias: vec![[zero; 2]; nz],
            scratch_p: vec![zero; nz],
            zero_rates: vec![zero; nz],
            cylinders: vec![
                CylinderState {
                    jacobian: vec![zero; nz],
                    ..Default::default()
                };
                model.cylinders.len()
            ],
            constraint_columns: vec![vec![zero; nz]; strokes],
            schur: DMatrix::zeros(strokes, strokes),
            multipliers: vec![zero; strokes],
        }
    }
}

impl Model {
    /// Motion of the platform at (z, z'); its Jacobian W is left in `ws.jacobian_a`.
    fn platform_motion<T: Scalar>(
        &self,
        z: &[T],
        zdot: &[T],
        ws: &mut Workspace<T>,
    ) -> kinematics::PointMotion<T> {
        self.update_frames(z, zdot, ws);
        let p = self
            .mass_points
            .last()
            .expect("the platform is always a mass point");
        let mut jac = std::mem::take(&mut ws.jacobian_a);
        let m = self.point_motion(
            size::Dynamic(self.coordinates()),
            p.boom,
            p.abscissa,
            p.modes,
            z,
            zdot,
            ws,
            Jacobian::Exact,
            &mut jac,
        );
        ws.jacobian_a = jac;
        m
    }

    /// Position of the platform, the tip P of the last boom (m); eq. 6 for sine modes.
    pub(crate) fn platform_position(&self, z: &[f64], ws: &mut Workspace) -> [f64; 2] {
        // Positions do not depend on velocities: a zero z' from the workspace, no allocation
        // (it runs for every output sample whose accelerations failed).
        let zero = std::mem::take(&mut ws.zero_rates);
        let m = self.platform_motion(z, &zero, ws);
        ws.zero_rates = zero;
        m.position
    }

    /// Acceleration of the platform (m/s^2) for the state (z, z') and accelerations z'':
    /// W(z) z'' + the bias acceleration, with the exact kinematics.
    #[cfg(test)]
    pub(crate) fn platform_acceleration(
        &self,
        z: &[f64],
        zdot: &[f64],
        zddot: &[f64],
        ws: &mut Workspace,
    ) -> [f64; 2] {
        self.platform_position_and_acceleration(z, zdot, zddot, ws)
            .1
    }

    /// Position (m) and acceleration (m/s^2) of the platform from one evaluation of its
    /// kinematics: [`Model::platform_position`] and [`Model::platform_acceleration`] together,
    /// for the output samples.
    pub(crate) fn platform_position_and_acceleration<T: Scalar>(
        &self,
        z: &[T],
        zdot: &[T],
        zddot: &[T],
        ws: &mut Workspace<T>,
    ) -> ([T; 2], [T; 2]) {
        let m = self.platform_motion(z, zdot, ws);
        let mut a = m.bias_acceleration;
        for (w, &zdd) in ws.jacobian_a.iter().zip(zddot) {
            a[0] += w[0] * zdd;
            a[1] += w[1] * zdd;
        }
        (m.position, a)
    }

    /// Velocity of the platform (m/s) at (z, z').
    #[cfg(test)]
    pub(crate) fn platform_velocity(
        &self,
        z: &[f64],
        zdot: &[f64],
        ws: &mut Workspace,
    ) -> [f64; 2] {
        self.platform_motion(z, zdot, ws).velocity
    }

    /// Lengths, rates, Jacobians of all cylinders at (z, z') (forces without z'' effects).
    pub(crate) fn cylinder_states(
        &self,
        z: &[f64],
        zdot: &[f64],
        ws: &mut Workspace,
    ) -> Vec<CylinderState> {
        self.update_frames(z, zdot, ws);
        (0..self.cylinders.len())
            .map(|i| self.cylinder_state(i, z, zdot, ws))
            .collect()
    }

    /// Energy of the state (J), consistent with this formulation's Lagrangian, so that the
    /// `free` preset conserves [`Energy::total`].
    pub(crate) fn energy(&self, z: &[f64], zdot: &[f64], ws: &mut Workspace) -> Energy {
        // Only M(z) and the cylinder lengths are used: the drive forces do not enter.
        let unloaded = DriveInputBuffers::unloaded(self);
        self.assemble(z, zdot, unloaded.inputs(), ws);
        let nz = self.coordinates();
        let mut kinetic = 0.0;
        for i in 0..nz {
            for j in 0..nz {
                kinetic += 0.5 * zdot[i] * ws.mass[(i, j)] * zdot[j];
            }
        }
        let mut gravity = 0.0;
        let mut jac = std::mem::take(&mut ws.jacobian_a);
        for p in &self.mass_points {
            let m = self.point_motion(
                size::Dynamic(self.coordinates()),
                p.boom,
                p.abscissa,
                p.modes,
                z,
                zdot,
                ws,
                Jacobian::Exact,
                &mut jac,
            );
            let height = match self.formulation {
                Formulation::Paper => m.rigid_position[1],
                _ => m.position[1],
            };
            gravity += p.mass * self.gravity * height;
        }
        ws.jacobian_a = jac;
        let mut strain = 0.0;
        for b in &self.booms {
            let q = &z[b.mode_offset..b.mode_offset + b.modes];
            for p in 0..b.modes {
                for r in 0..b.modes {
                    strain += 0.5 * q[p] * b.stiffness_matrix[(p, r)] * q[r];
                }
            }
        }
        let cylinders = self
            .cylinders
            .iter()
            .zip(&ws.cylinders)
            .map(|(c, s)| {
                let dy = s.length - c.law.free_length;
                -c.law.preload * dy + 0.5 * c.law.stiffness * dy * dy
            })
            .sum();
        let zero = vec![0.0; zdot.len()];
        let joints = self
            .joint_moments(z, &zero)
            .iter()
            .zip(&self.joints)
            .map(|(&(_, r, _, _), j)| 0.5 * j.stiffness * (r - j.reference_angle).powi(2))
            .sum();
        Energy {
            kinetic,
            gravity,
            strain,
            cylinders,
            joints,
        }
    }
}

/// Everything the equations give at one state, for inspection and independent checks
/// (`boomdyn eval`, the SymPy validation).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Evaluation {
    /// The arm as compiled (preloads and free lengths resolved; 0-based boom indices).
    pub arm: crate::model::Arm,
    /// Formulation.
    pub formulation: crate::model::Formulation,
    /// Coordinate names in z order.
    pub coordinates: Vec<String>,
    /// z (rad, m).
    pub z: Vec<f64>,
    /// z' (rad/s, m/s).
    pub zdot: Vec<f64>,
    /// M(z), row by row (kg m^2, kg m, kg); piston masses included.
    pub mass_matrix: Vec<Vec<f64>>,
    /// f(z, z') (N m for angles, N for modal coordinates).
    pub force: Vec<f64>,
    /// z'' = M^-1 f, if M is positive definite.
    pub accelerations: Option<Vec<f64>>,
    /// Cylinder lengths (m).
    pub cylinder_lengths: Vec<f64>,
    /// Cylinder Jacobians J = dy/dz, one row per cylinder.
    pub cylinder_jacobians: Vec<Vec<f64>>,
    /// Cylinder rates dy/dt (m/s).
    pub cylinder_rates: Vec<f64>,
    /// J' z' of each cylinder (m/s^2).
    pub cylinder_bias_accelerations: Vec<f64>,
    /// Cylinder forces F with the piston inertia (N), if z'' exists.
    pub cylinder_forces: Option<Vec<f64>>,
    /// Platform position (m).
    pub platform: [f64; 2],
    /// Energy split (J).
    pub energy: EnergyReport,
}

/// The energy split of a state with its total, for reports (J).
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct EnergyReport {
    /// Kinetic (J).
    pub kinetic: f64,
    /// Gravitational (J).
    pub gravity: f64,
    /// Strain (J).
    pub strain: f64,
    /// Cylinder potential (J).
    pub cylinders: f64,
    /// Sum (J).
    pub total: f64,
}

impl Model {
    /// Evaluate everything at (z, z'). Allocates; not for inner loops.
    pub(crate) fn evaluate(&self, z: &[f64], zdot: &[f64]) -> Evaluation {
        let nz = self.coordinates();
        let mut ws = Workspace::new(self);
        let e = self.energy(z, zdot, &mut ws);
        let platform = self.platform_position(z, &mut ws);
        let unloaded = DriveInputBuffers::unloaded(self);
        self.assemble(z, zdot, unloaded.inputs(), &mut ws);
        let mass_matrix = (0..nz)
            .map(|i| (0..nz).map(|j| ws.mass[(i, j)]).collect())
            .collect();
        let force = ws.force.iter().copied().collect();
        let mut acc = vec![0.0; nz];
        let ok = self
            .accelerations(z, zdot, unloaded.inputs(), &mut ws, &mut acc)
            .is_ok();
        let c = &ws.cylinders;
        Evaluation {
            arm: self.arm.clone(),
            formulation: self.formulation,
            coordinates: self.coordinate_names(),
            z: z.to_vec(),
            zdot: zdot.to_vec(),
            mass_matrix,
            force,
            accelerations: ok.then_some(acc),
            cylinder_lengths: c.iter().map(|s| s.length).collect(),
            cylinder_jacobians: c.iter().map(|s| s.jacobian.clone()).collect(),
            cylinder_rates: c.iter().map(|s| s.rate).collect(),
            cylinder_bias_accelerations: c.iter().map(|s| s.bias_acceleration).collect(),
            cylinder_forces: ok.then(|| c.iter().map(|s| s.force).collect()),
            platform,
            energy: EnergyReport {
                kinetic: e.kinetic,
                gravity: e.gravity,
                strain: e.strain,
                cylinders: e.cylinders,
                total: e.total(),
            },
        }
    }
}
