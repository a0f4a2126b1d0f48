//! The compiled model: flat, immutable tables built once from an [`Arm`].
//!
//! Coordinates z = [theta_1 .. theta_N, q_11 .. q_1n1, q_21 .., ..., q_Nn_N] (absolute chord angles
//! first, then the modal coordinates boom by boom, as the seed's z = [theta q]).

use super::{finite, non_negative, positive, Short};

use super::{Arm, Attachment, Drive, Formulation, ModeBasis, ModeValue, ModelError, PassiveLaw};
use nalgebra::DMatrix;

/// A boom laid out for the equations of motion.
#[derive(Debug, Clone)]
pub(crate) struct CompiledBoom {
    /// Chord length (m).
    pub(crate) length: f64,
    /// Bending stiffness EI (N m^2).
    pub(crate) bending_stiffness: f64,
    /// Number of modes in this model (0 when rigid): dynamic and correction modes.
    pub(crate) modes: usize,
    /// Index of theta_k in z.
    pub(crate) theta_index: usize,
    /// Index of q_k1 in z.
    pub(crate) mode_offset: usize,
    /// Offset in [`Model::mode_table`] of the mode values at the tip (x = l).
    pub(crate) tip_modes: usize,
    /// Modal stiffness K_k (n_k x n_k, N/m): EI int phi_p'' phi_q'' dx (the seed's N block).
    pub(crate) stiffness_matrix: DMatrix<f64>,
    /// Modal damping coefficients 2 zeta sqrt(k_p m_p) (N s/m), one per mode.
    pub(crate) modal_damping: Vec<f64>,
    /// The mode shapes: the family's dynamic modes, then any correction modes.
    pub(crate) basis: ModeBasis,
}

/// A mass element of the kinetic energy: a quadrature point of a boom or the platform.
#[derive(Debug, Clone, Copy)]
pub(crate) struct MassPoint {
    /// Boom the point belongs to.
    pub(crate) boom: usize,
    /// Chord abscissa (m).
    pub(crate) abscissa: f64,
    /// Mass carried (kg): rho_k times the quadrature weight, or the platform mass.
    pub(crate) mass: f64,
    /// Offset in [`Model::mode_table`] of phi_p(abscissa), p = 1..n_k.
    pub(crate) modes: usize,
}

/// A point of a boom's centre line whose tangent angle enters the equations (a point mass's
/// rotary inertia, one side of a joint spring): psi = theta + atan(sum_p slopes_p q_p) in
/// `full`, theta + sum_p slopes_p q_p in `paper` (see `dynamics::equations`).
#[derive(Debug, Clone)]
pub(crate) struct TangentPoint {
    /// Boom, 0-based.
    pub(crate) boom: usize,
    /// phi_p'(x), p = 1..n_k (1/m).
    pub(crate) slopes: Vec<f64>,
}

/// The rotary inertia of a point mass about its own centre.
#[derive(Debug, Clone)]
pub(crate) struct CompiledInertia {
    /// Where it turns with the centre line.
    pub(crate) at: TangentPoint,
    /// Moment of inertia (kg m^2).
    pub(crate) inertia: f64,
}

/// A compiled joint spring and damper: r = psi(outer) - psi(inner), inner absent for joint 1.
#[derive(Debug, Clone)]
pub(crate) struct CompiledJoint {
    /// Joint index k, 0-based: boom k's base.
    pub(crate) joint: usize,
    /// Tangent at the base of boom k.
    pub(crate) outer: TangentPoint,
    /// Tangent at the tip of boom k-1 (None at the turret).
    pub(crate) inner: Option<TangentPoint>,
    /// N m/rad.
    pub(crate) stiffness: f64,
    /// N m s/rad.
    pub(crate) damping: f64,
    /// Relaxed relative rotation (rad).
    pub(crate) reference_angle: f64,
}

/// One end of a compiled cylinder.
#[derive(Debug, Clone, Copy)]
pub(crate) enum CylinderEnd {
    /// Fixed point (m).
    Ground([f64; 2]),
    /// A point of a boom.
    Boom {
        /// Boom index, 0-based.
        boom: usize,
        /// Chord abscissa (m).
        abscissa: f64,
        /// Offset in [`Model::mode_table`] of the mode values there.
        modes: usize,
    },
}

/// A compiled cylinder.
#[derive(Debug, Clone)]
pub(crate) struct CompiledCylinder {
    /// Barrel end and rod end.
    pub(crate) ends: [CylinderEnd; 2],
    /// Force law.
    pub(crate) law: PassiveLaw,
    /// Oil-column stiffness when locked (N/m).
    pub(crate) locked_stiffness: f64,
    /// How it is driven.
    pub(crate) drive: Drive,
}

impl CompiledCylinder {
    /// Whether coordinate i (on boom `boom_of[i]`) moves this cylinder: whether an end is on
    /// its boom or on one beyond it. The Jacobian dy/dz of the other coordinates is a
    /// structural zero (their columns of both ends' point Jacobians are zero). The outermost
    /// end is found once, so that the test per coordinate is one comparison.
    pub(crate) fn moved_by<'b>(&self, boom_of: &'b [usize]) -> impl Fn(usize) -> bool + 'b {
        let outermost = self
            .ends
            .iter()
            .filter_map(|e| match *e {
                CylinderEnd::Boom { boom, .. } => Some(boom),
                CylinderEnd::Ground(_) => None,
            })
            .max();
        move |i| outermost.is_some_and(|o| boom_of[i] <= o)
    }
}

/// What one boom's modes are: the family's dynamic modes, then its correction modes.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BoomBasis {
    /// Boom number, 1-based.
    pub boom: usize,
    /// Family of the dynamic modes.
    pub family: super::ModeFamily,
    /// Number of dynamic modes (coordinates q_k1..q_kn).
    pub dynamic_modes: usize,
    /// Natural frequency of each correction mode on the boom alone, supported as its family is
    /// (Hz), lowest first; its coordinates follow the dynamic ones.
    pub correction_frequencies_hz: Vec<f64>,
}

impl BoomBasis {
    /// One line: "boom 1: 2 pinned-pinned-sine modes + 2 correction modes (412.3, 1630.0 Hz
    /// on the boom alone)".
    pub fn describe(&self) -> String {
        let mut s = format!(
            "boom {}: {} {} mode{}",
            self.boom,
            self.dynamic_modes,
            self.family.name(),
            if self.dynamic_modes == 1 { "" } else { "s" }
        );
        if !self.correction_frequencies_hz.is_empty() {
            let f: Vec<String> = self
                .correction_frequencies_hz
                .iter()
                .map(|f| format!("{f:.1}"))
                .collect();
            s += &format!(
                " + {} correction mode{} ({} Hz on the boom alone)",
                f.len(),
                if f.len() == 1 { "" } else { "s" },
                f.join(", ")
            );
        }
        s
    }
}

/// The compiled, immutable model of one arm and one formulation.
#[derive(Debug, Clone)]
pub struct Model {
    /// Equations assembled.
    pub(crate) formulation: Formulation,
    /// g (m/s^2) along -Y.
    pub(crate) gravity: f64,
    /// Booms in chain order.
    pub(crate) booms: Vec<CompiledBoom>,
    /// Kinetic-energy mass points: every boom's quadrature points, the point masses, then the
    /// platform (always last).
    pub(crate) mass_points: Vec<MassPoint>,
    /// Cylinders.
    pub(crate) cylinders: Vec<CompiledCylinder>,
    /// Rotary inertias of the point masses that have one.
    pub(crate) inertias: Vec<CompiledInertia>,
    /// Joint springs and dampers.
    pub(crate) joints: Vec<CompiledJoint>,
    /// Flat table of mode values phi_p(x) referenced by offsets.
    pub(crate) mode_table: Vec<f64>,
    /// The arm this model was compiled from (with the formulation's mode counts).
    pub(crate) arm: Arm,
    /// Mass distribution condensed into constant tables.
    pub(crate) invariants: super::invariants::Invariants,
    coordinates: usize,
}

/// Quadrature order for a boom with `modes` sine modes: the kinetic energy integrand holds
/// products x sin(p pi x / l) sin(q pi x / l) with frequencies up to 2 n pi / l, which a
/// Gauss rule integrates to machine precision once it has a few more than n pi nodes.
fn quadrature_order(modes: usize) -> usize {
    4 * modes + 16
}

impl Model {
    /// Validate `arm` and compile it for `formulation`.
    ///
    /// `Formulation::Rigid` compiles every boom with zero modes.
    pub fn compile(arm: &Arm, formulation: Formulation) -> Result<Model, ModelError> {
        validate(arm)?;
        let mut arm = arm.clone();
        if formulation == Formulation::Rigid {
            for b in &mut arm.booms {
                b.modes = 0;
            }
        }
        let nb = arm.booms.len();
        let bases: Vec<ModeBasis> = arm
            .booms
            .iter()
            .enumerate()
            .map(|(k, b)| {
                if !b.correction_modes || formulation == Formulation::Rigid {
                    return ModeBasis::dynamic(b.mode_family, b.length, b.modes);
                }
                let mut points: Vec<f64> = arm
                    .cylinders
                    .iter()
                    .flat_map(|c| [c.base, c.rod])
                    .filter_map(|a| match a {
                        Attachment::Boom { boom, abscissa } if boom == k => Some(abscissa),
                        _ => None,
                    })
                    .collect();
                if !b.mode_family.pins_the_tip() {
                    points.push(b.length);
                }
                ModeBasis::with_corrections(
                    b.mode_family,
                    b.length,
                    b.modes,
                    &points,
                    b.mass / b.length,
                    b.bending_stiffness,
                )
            })
            .collect();
        let mut mode_table = Vec::new();
        let push_modes = |table: &mut Vec<f64>, b: usize, x: f64| -> usize {
            let off = table.len();
            for p in 0..bases[b].len() {
                table.push(bases[b].evaluate(p, x).value);
            }
            off
        };
        let mut booms = Vec::with_capacity(nb);
        let mut mass_points = Vec::new();
        let mut mode_offset = nb;
        for (k, (b, basis)) in arm.booms.iter().zip(&bases).enumerate() {
            let rho = b.mass / b.length;
            let modes = basis.len();
            let rule = basis.quadrature(quadrature_order(b.modes));
            let mut stiffness = DMatrix::<f64>::zeros(modes, modes);
            let mut modal_mass = vec![0.0; modes];
            for &(x, w) in &rule {
                let offset = push_modes(&mut mode_table, k, x);
                mass_points.push(MassPoint {
                    boom: k,
                    abscissa: x,
                    mass: rho * w,
                    modes: offset,
                });
                let shapes: Vec<_> = (0..modes).map(|p| basis.evaluate(p, x)).collect();
                for p in 0..modes {
                    modal_mass[p] += rho * w * shapes[p].value * shapes[p].value;
                    for q in 0..modes {
                        stiffness[(p, q)] +=
                            w * b.bending_stiffness * shapes[p].curvature * shapes[q].curvature;
                    }
                }
            }
            let tip_modes = push_modes(&mut mode_table, k, b.length);
            let modal_damping = (0..modes)
                .map(|p| 2.0 * b.damping_ratio * (stiffness[(p, p)] * modal_mass[p]).sqrt())
                .collect();
            booms.push(CompiledBoom {
                length: b.length,
                bending_stiffness: b.bending_stiffness,
                modes,
                theta_index: k,
                mode_offset,
                tip_modes,
                stiffness_matrix: stiffness,
                modal_damping,
                basis: basis.clone(),
            });
            mode_offset += modes;
        }
        for pm in &arm.point_masses {
            let offset = push_modes(&mut mode_table, pm.boom, pm.abscissa);
            mass_points.push(MassPoint {
                boom: pm.boom,
                abscissa: pm.abscissa,
                mass: pm.mass,
                modes: offset,
            });
        }
        let tangent = |boom: usize, x: f64| TangentPoint {
            boom,
            slopes: (0..bases[boom].len())
                .map(|p| bases[boom].evaluate(p, x).slope)
                .collect(),
        };
        let inertias: Vec<CompiledInertia> = arm
            .point_masses
            .iter()
            .filter(|pm| pm.inertia > 0.0)
            .map(|pm| CompiledInertia {
                at: tangent(pm.boom, pm.abscissa),
                inertia: pm.inertia,
            })
            .collect();
        let joints = arm
            .joints
            .iter()
            .map(|j| CompiledJoint {
                joint: j.joint,
                outer: tangent(j.joint, 0.0),
                inner: (j.joint > 0).then(|| tangent(j.joint - 1, arm.booms[j.joint - 1].length)),
                stiffness: j.stiffness,
                damping: j.damping,
                reference_angle: j.reference_angle,
            })
            .collect();
        let last = nb - 1;
        mass_points.push(MassPoint {
            boom: last,
            abscissa: arm.booms[last].length,
            mass: arm.platform.mass,
            modes: booms[last].tip_modes,
        });
        let cylinders = arm
            .cylinders
            .iter()
            .map(|c| {
                let end = |a: Attachment, table: &mut Vec<f64>| match a {
                    Attachment::Ground { x, y } => CylinderEnd::Ground([x, y]),
                    Attachment::Boom { boom, abscissa } => CylinderEnd::Boom {
                        boom,
                        abscissa,
                        modes: push_modes(table, boom, abscissa),
                    },
                };
                CompiledCylinder {
                    ends: [end(c.base, &mut mode_table), end(c.rod, &mut mode_table)],
                    law: c.law,
                    locked_stiffness: c.locked_stiffness,
                    drive: c.drive.clone(),
                }
            })
            .collect();
        let invariants =
            super::invariants::Invariants::new(&booms, &mass_points, &mode_table, mode_offset);
        if arm.booms.iter().any(|b| b.mass == 0.0) {
            check_inertia(&arm, &booms, &invariants, &inertias)?;
        }
        Ok(Model {
            invariants,
            formulation,
            gravity: arm.gravity,
            booms,
            mass_points,
            cylinders,
            inertias,
            joints,
            mode_table,
            coordinates: mode_offset,
            arm,
        })
    }

    /// Number of generalized coordinates, N + sum n_k.
    pub fn coordinates(&self) -> usize {
        self.coordinates
    }

    /// Number of booms N.
    pub(crate) fn boom_count(&self) -> usize {
        self.booms.len()
    }

    /// Mode `p` (0-based; the dynamic modes, then the correction modes) of boom `boom` at
    /// abscissa `x` (m).
    pub(crate) fn mode_shape(&self, boom: usize, p: usize, x: f64) -> ModeValue {
        self.booms[boom].basis.evaluate(p, x)
    }

    /// Each boom's modal basis: family, dynamic modes and correction modes with their
    /// frequencies on the boom alone.
    pub fn bases(&self) -> Vec<BoomBasis> {
        self.booms
            .iter()
            .enumerate()
            .map(|(k, b)| BoomBasis {
                boom: k + 1,
                family: b.basis.family(),
                dynamic_modes: b.basis.dynamic_modes(),
                correction_frequencies_hz: b
                    .basis
                    .correction_frequencies()
                    .iter()
                    .map(|w| w / (2.0 * std::f64::consts::PI))
                    .collect(),
            })
            .collect()
    }

    /// Mode values phi_p at a table offset for boom `boom`.
    #[inline]
    pub(crate) fn modes_at(&self, boom: usize, offset: usize) -> &[f64] {
        &self.mode_table[offset..offset + self.booms[boom].modes]
    }

    /// Names of the coordinates in z order: `theta1`, ..., `q1_1`, ...
    pub fn coordinate_names(&self) -> Vec<String> {
        let mut names: Vec<String> = (1..=self.booms.len())
            .map(|k| format!("theta{k}"))
            .collect();
        for (k, b) in self.booms.iter().enumerate() {
            for p in 1..=b.modes {
                names.push(format!("q{}_{}", k + 1, p));
            }
        }
        names
    }
}

/// Refuse an arm whose massless links leave the mass matrix singular: M(theta, q = 0) at a
/// generic pose (relative angles 0.7 rad apart, no two booms parallel) must be positive
/// definite. With q = 0 both formulations give M_ab = C_ab cos(theta_a - theta_b) plus the rotary
/// inertias (the piston masses, which only add, are left out, so this is conservative). A
/// matrix singular at a generic pose is singular almost everywhere: a link without mass of its
/// own and without mass beyond its joint, or more massless links than the point masses beyond
/// them can move. The boom named is the one whose angle pivot fails first.
fn check_inertia(
    arm: &Arm,
    booms: &[CompiledBoom],
    invariants: &super::invariants::Invariants,
    inertias: &[CompiledInertia],
) -> Result<(), ModelError> {
    let nz = invariants.moments.len();
    let angle = |k: usize| 0.3 + 0.7 * k as f64;
    let mut m = DMatrix::<f64>::zeros(nz, nz);
    for a in 0..nz {
        for b in 0..nz {
            let (ka, kb) = (invariants.boom_of[a], invariants.boom_of[b]);
            m[(a, b)] = invariants.coupling[(a, b)] * (angle(ka) - angle(kb)).cos();
        }
    }
    for i in inertias {
        let b = &booms[i.at.boom];
        let mut w = vec![0.0; nz];
        w[b.theta_index] = 1.0;
        for (p, s) in i.at.slopes.iter().enumerate() {
            w[b.mode_offset + p] = *s;
        }
        for a in 0..nz {
            for c in 0..nz {
                m[(a, c)] += i.inertia * w[a] * w[c];
            }
        }
    }
    // Pivots of the angles in chain order: the first that vanishes (relative to the largest
    // diagonal entry) names the boom.
    let scale = (0..nz).map(|a| m[(a, a)]).fold(0.0, f64::max);
    let mut pivots = m.clone();
    for k in 0..nz {
        let d = pivots[(k, k)];
        if d.is_nan() || d <= 1e-12 * scale {
            let boom = invariants.boom_of[k];
            return Err(ModelError::Invalid {
                field: format!("booms[{}].mass", boom + 1),
                message: format!(
                    "with mass = {} kg the mass matrix is singular: the angle of boom {} has no \
                     inertia left once the booms inside it are accounted for (a massless rigid \
                     link needs mass beyond its joint that it moves: a point mass, the platform \
                     or an outboard boom, and no more massless links than those masses can \
                     carry); give the link mass or add a [[point_masses]] entry on it",
                    Short(arm.booms[boom].mass),
                    boom + 1
                ),
            });
        }
        for i in k + 1..nz {
            let f = pivots[(i, k)] / d;
            for j in k..nz {
                pivots[(i, j)] -= f * pivots[(k, j)];
            }
        }
    }
    Ok(())
}

/// The most Ritz modes a boom may have: beyond it the quadrature and the mass matrix grow
/// without a gain in accuracy that the convergence study could show.
pub const MAX_MODES: usize = 64;

/// Check a boom's mode count (named `field` in the error) before anything is sized by it.
pub(crate) fn mode_count(field: String, modes: usize) -> Result<(), ModelError> {
    if modes > MAX_MODES {
        return Err(ModelError::OutOfRange {
            field,
            value: modes as f64,
            expected: "an integer from 0 to 64",
        });
    }
    Ok(())
}

/// Check every parameter of `arm`; field names are those of the scenario file (1-based).
pub(crate) fn validate(arm: &Arm) -> Result<(), ModelError> {
    if arm.booms.is_empty() {
        return Err(ModelError::Invalid {
            field: "booms".into(),
            message: "no booms given: expected at least one [[booms]] table".into(),
        });
    }
    for (i, b) in arm.booms.iter().enumerate() {
        let f = |name: &str| format!("booms[{}].{name}", i + 1);
        positive(f("length"), b.length)?;
        if b.modes == 0 && !b.correction_modes {
            // A rigid link may be massless (its inertia from point masses and outboard booms);
            // `Model::compile` checks that the mass matrix stays positive definite.
            non_negative(f("mass"), b.mass)?;
        } else if !(b.mass.is_finite() && b.mass > 0.0) {
            return Err(ModelError::OutOfRange {
                field: f("mass"),
                value: b.mass,
                expected: "a finite number > 0 for an elastic boom (mass = 0 is allowed only \
                           for a rigid link: modes = 0, no correction modes)",
            });
        }
        positive(f("bending_stiffness"), b.bending_stiffness)?;
        non_negative(f("damping_ratio"), b.damping_ratio)?;
        mode_count(f("modes"), b.modes)?;
    }
    non_negative("platform.mass", arm.platform.mass)?;
    non_negative("gravity", arm.gravity)?;
    for (i, pm) in arm.point_masses.iter().enumerate() {
        let f = |name: &str| format!("point_masses[{}].{name}", i + 1);
        let Some(boom) = arm.booms.get(pm.boom) else {
            return Err(ModelError::NoSuchBoom {
                field: f("boom"),
                boom: pm.boom + 1,
                count: arm.booms.len(),
            });
        };
        if !(pm.abscissa.is_finite() && (0.0..=boom.length).contains(&pm.abscissa)) {
            return Err(ModelError::AttachmentOutsideBoom {
                field: f("at"),
                boom: pm.boom + 1,
                abscissa: pm.abscissa,
                length: boom.length,
            });
        }
        non_negative(f("mass"), pm.mass)?;
        non_negative(f("inertia"), pm.inertia)?;
    }
    for (i, j) in arm.joints.iter().enumerate() {
        let f = |name: &str| format!("joints[{}].{name}", i + 1);
        if j.joint >= arm.booms.len() {
            return Err(ModelError::NoSuchBoom {
                field: f("joint"),
                boom: j.joint + 1,
                count: arm.booms.len(),
            });
        }
        if arm.joints[..i].iter().any(|o| o.joint == j.joint) {
            return Err(ModelError::Invalid {
                field: f("joint"),
                message: format!(
                    "joint {} is given twice: expected one [[joints]] table per joint",
                    j.joint + 1
                ),
            });
        }
        non_negative(f("stiffness"), j.stiffness)?;
        non_negative(f("damping"), j.damping)?;
        finite(f("reference_angle"), j.reference_angle)?;
    }
    for (j, c) in arm.cylinders.iter().enumerate() {
        for (end, a) in [("base", c.base), ("rod", c.rod)] {
            match a {
                Attachment::Ground { x, y } => {
                    finite(format!("cylinders[{}].{end}.ground[1]", j + 1), x)?;
                    finite(format!("cylinders[{}].{end}.ground[2]", j + 1), y)?;
                }
                Attachment::Boom { boom, abscissa } => {
                    if boom >= arm.booms.len() {
                        return Err(ModelError::NoSuchBoom {
                            field: format!("cylinders[{}].{end}.boom", j + 1),
                            boom: boom + 1,
                            count: arm.booms.len(),
                        });
                    }
                    let length = arm.booms[boom].length;
                    if !(abscissa.is_finite() && (0.0..=length).contains(&abscissa)) {
                        return Err(ModelError::AttachmentOutsideBoom {
                            field: format!("cylinders[{}].{end}.at", j + 1),
                            boom: boom + 1,
                            abscissa,
                            length,
                        });
                    }
                }
            }
        }
        if matches!(
            (c.base, c.rod),
            (Attachment::Ground { .. }, Attachment::Ground { .. })
        ) {
            return Err(ModelError::Invalid {
                field: format!("cylinders[{}]", j + 1),
                message: "both ends are on the ground: expected at least one end on a boom".into(),
            });
        }
        let f = |name: &str| format!("cylinders[{}].{name}", j + 1);
        finite(f("preload"), c.law.preload)?;
        non_negative(f("stiffness"), c.law.stiffness)?;
        non_negative(f("damping"), c.law.damping)?;
        non_negative(f("piston_mass"), c.law.piston_mass)?;
        positive(f("free_length"), c.law.free_length)?;
        positive(f("locked_stiffness"), c.locked_stiffness)?;
        if let Drive::Hydraulic(h) = &c.drive {
            h.validate(&f("drive"))?;
        }
    }
    Ok(())
}
