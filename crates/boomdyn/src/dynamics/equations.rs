//! Assembly of the equations of motion M(z) z'' = f(z, z', t) (seed eq. 12-14).
//!
//! Mass matrix, over all mass points (boom quadrature points and the platform, eq. 7):
//!   M = sum_points m W^T W  +  sum_cylinders m_y J^T J.
//! Right-hand side:
//!   f = sum_points m W^T g_vec  -  c(z, z')  -  K q  +  J^T F*,
//! where g_vec = (0, -g), K is block-diagonal with EI int phi'' phi'' (eq. 9's strain energy,
//! the seed's N), and F* = f0 - c (y - y_free) - d y' - m_y J' z' is the cylinder force without
//! the piston's inertia (eq. 10 with resisting signs, Q = J^T F of eq. 11).
//!
//! Velocity terms c(z, z') = M' z' - 1/2 d(z'^T M z')/dz:
//! - `full`: W is the exact Jacobian, so c = sum m W^T a_bias (the Lagrange equations of
//!   T = 1/2 sum m |R'|^2 in d'Alembert form).
//! - `paper`: M = sum m W0^T W0 with W0 = W(theta, q = 0); with u = W0 z' and
//!   W0' z' = -sum_j s_j th_j' e_j, c_i = sum m [ (W0'_i . u) + (W0_i . W0' z') - (dW0/dz_i z') . u ].
//!   Gravity acts on the rigid positions only, so it loads the angles alone.
//!
//! Cylinders always use the exact y, J and J' z' of their attachment points (model.md).
//! Structural damping adds -2 zeta sqrt(k_p m_p) q'_p per mode.
//!
//! Two implementations of the same sums: [`Model::assemble_by_points`] evaluates them point by
//! point as written above (the reference); [`Model::assemble`] condenses them into the inertia
//! invariants C_ab = sum m s_a s_b and mu_a = sum m s_a ([`crate::model::invariants`]), so that
//! the paper's velocity terms become c_a = -th'_a P_a + Q_a + [a angle m] sum_{b on m} z'_b P_b
//! with P_a = sum_c C_ac sin(th_a - th_c) z'_c, Q_a = sum_c C_ac sin(th_a - th_c) th'_c z'_c
//! (the Christoffel symbols of M0_ab = C_ab cos(th_a - th_b)), and every evaluation costs O(n^2).
//! A test checks that both agree to rounding.

use super::kinematics::{Jacobian, Tangent};
use super::scalar::{dot, dot_f64, sum, Check, Scalar};
use super::size::{with_size, Dynamic, Size};
use super::{CylinderState, DriveInputs, DynamicsError, Workspace};
use crate::model::{CompiledJoint, CylinderEnd, Drive, Formulation, Model};
use nalgebra::DMatrix;

impl Model {
    /// Reference assembly of M and f by summing over every mass point (quadrature points and
    /// platform) with the point Jacobians of the kinematics module: slow (O(points n^2)), kept
    /// as the independent check of [`Model::assemble`], which condenses the same sums into
    /// inertia invariants. For arms with passive cylinders only.
    #[cfg(test)]
    pub(crate) fn assemble_by_points(&self, z: &[f64], zdot: &[f64], ws: &mut Workspace) {
        let nz = self.coordinates();
        debug_assert_eq!(z.len(), nz);
        debug_assert_eq!(zdot.len(), nz);
        self.update_frames(z, zdot, ws);
        ws.mass.fill(0.0);
        ws.force.fill(0.0);
        let g = [0.0, -self.gravity];
        let frozen = self.formulation == Formulation::Paper;
        let kind = if frozen {
            Jacobian::Frozen
        } else {
            Jacobian::Exact
        };
        let mut jac = std::mem::take(&mut ws.jacobian_a);
        for point in &self.mass_points {
            let motion = self.point_motion(
                Dynamic(self.coordinates()),
                point.boom,
                point.abscissa,
                point.modes,
                z,
                zdot,
                ws,
                kind,
                &mut jac,
            );
            let m = point.mass;
            // Only the columns of booms 0..=point.boom are nonzero.
            let last = &self.booms[point.boom];
            let active = |i: usize| i <= point.boom || i < last.mode_offset + last.modes;
            for i in (0..nz).filter(|&i| active(i)) {
                for j in (i..nz).filter(|&j| active(j)) {
                    ws.mass[(i, j)] += m * dot(jac[i], jac[j]);
                }
            }
            if frozen {
                for b in &self.booms[..=point.boom] {
                    ws.force[b.theta_index] += m * dot(jac[b.theta_index], g);
                }
                self.add_frozen_velocity_terms(
                    point.boom,
                    point.abscissa,
                    point.modes,
                    m,
                    zdot,
                    ws,
                );
            } else {
                let load = [
                    g[0] - motion.bias_acceleration[0],
                    g[1] - motion.bias_acceleration[1],
                ];
                for i in 0..nz {
                    ws.force[i] += m * dot(jac[i], load);
                }
            }
        }
        ws.jacobian_a = jac;
        self.add_strain_and_cylinders(Dynamic(nz), z, zdot, DriveInputs::passive(), ws);
    }

    /// Assemble M(z) into `ws.mass` and f(z, z') into `ws.force`, and the cylinder states into
    /// `ws.cylinders`, from the inertia invariants C and mu ([`crate::model::invariants`]):
    ///   M_ab = C_ab n_a.n_b - [b angle j] (C q)_a;j n_a.e_j - [a angle i] (C q)_b;i e_i.n_b
    ///          + [a, b angles i, j] q_i^T C_ij q_j e_i.e_j          (`full`; `paper` keeps the first term)
    /// with n_a the normal of the boom of coordinate a. Allocation-free, O(n^2). Time does not
    /// enter the passive model.
    /// `inputs` holds the chamber pressures of the hydraulic cylinders.
    pub(crate) fn assemble<T: Scalar>(
        &self,
        z: &[T],
        zdot: &[T],
        inputs: DriveInputs<'_, T>,
        ws: &mut Workspace<T>,
    ) {
        with_size!(self.coordinates(), size => self.assemble_sized(size, z, zdot, inputs, ws))
    }

    /// [`Model::assemble`] for `size` coordinates (see [`super::size`]). Matrices are indexed
    /// through their column-major slices, [a + nz b], so that a fixed size removes the checks.
    fn assemble_sized<T: Scalar, S: Size>(
        &self,
        size: S,
        z: &[T],
        zdot: &[T],
        inputs: DriveInputs<'_, T>,
        ws: &mut Workspace<T>,
    ) {
        let nz = size.get();
        let nb = self.boom_count();
        debug_assert_eq!(self.coordinates(), nz);
        debug_assert_eq!(z.len(), nz);
        debug_assert_eq!(zdot.len(), nz);
        let (z, zdot) = (&z[..nz], &zdot[..nz]);
        self.update_frames(z, zdot, ws);
        let inv = &self.invariants;
        let c = &inv.coupling.as_slice()[..nz * nz];
        let (boom_of, is_angle) = (&inv.boom_of[..nz], &inv.is_angle[..nz]);
        let (e, n) = (&ws.e, &ws.n);
        let g = [0.0, -self.gravity];
        // Unit-vector products of every boom k with the boom of every coordinate b, at
        // [k nz + b]: flat tables, so that the loops over coordinates below index nothing
        // through boom_of. e_k . e_j is n_k . n_j (n is e turned by 90 degrees), to the bit:
        // s s + c c and c c + s s round alike, so the `full` mass matrix uses nn for it.
        let paper = self.formulation == Formulation::Paper;
        let (nn, en) = (&mut ws.nn[..nb * nz], &mut ws.en[..nb * nz]);
        for k in 0..nb {
            for b in 0..nz {
                let j = boom_of[b];
                nn[k * nz + b] = dot(n[k], n[j]);
                en[k * nz + b] = dot(e[k], n[j]);
            }
        }
        let mass = &mut ws.mass.as_mut_slice()[..nz * nz];
        for a in 0..nz {
            let nn = &nn[boom_of[a] * nz..][..nz];
            for b in a..nz {
                mass[a + nz * b] = nn[b] * c[a + nz * b];
            }
        }
        let force = &mut ws.force.as_mut_slice()[..nz];
        force.fill(T::zero());
        if paper {
            // Gravity on the rigid positions: angles only.
            for (k, b) in self.booms.iter().enumerate() {
                let a = b.theta_index;
                force[a] = dot_f64(n[k], g) * inv.moments[a];
            }
            // c_a = -th'_a P_a + Q_a + [a = angle m] sum_{b on boom m} z'_b P_b, with
            // P_a = sum_c C_ac sin(th_a - th_c) z'_c and Q_a = sum_c C_ac sin(th_a - th_c) th'_c z'_c.
            // sin(th_a - th_c) = e_k . n_j and th'_c depend on the booms k of a and j of c
            // alone, so both sums go over the booms j: with S_aj = sum_{c on j} C_ac z'_c,
            //   P_a = sum_j (e_k . n_j) S_aj,   Q_a = sum_j th'_j (e_k . n_j) S_aj,
            // where the boom k itself adds nothing (e_k . n_k = 0) and is skipped. The sums
            // start at -0, which the first term replaces exactly.
            let scratch_p = &mut ws.scratch_p[..nz];
            for a in 0..nz {
                let k = boom_of[a];
                let en = &en[k * nz..][..nz];
                let (mut p, mut q) = (T::from(-0.0), T::from(-0.0));
                for (j, bj) in self.booms.iter().enumerate() {
                    if j == k {
                        continue;
                    }
                    let th = bj.theta_index;
                    let mut s = zdot[th] * c[a + nz * th];
                    for r in bj.mode_offset..bj.mode_offset + bj.modes {
                        s += zdot[r] * c[a + nz * r];
                    }
                    let t = en[th] * s;
                    p += t;
                    q += t * ws.theta_rate[j];
                }
                scratch_p[a] = p;
                force[a] -= -ws.theta_rate[k] * p + q;
            }
            for b in &self.booms {
                let m = b.theta_index;
                let mut extra = zdot[m] * scratch_p[m];
                for r in b.mode_offset..b.mode_offset + b.modes {
                    extra += zdot[r] * scratch_p[r];
                }
                force[m] -= extra;
            }
        } else {
            // (C q)_a;j for every coordinate a and boom j.
            for a in 0..nz {
                for (j, bj) in self.booms.iter().enumerate() {
                    let r = bj.mode_offset..bj.mode_offset + bj.modes;
                    ws.cq[(a, j)] = sum(r.map(|r| z[r] * c[a + nz * r]));
                }
            }
            for a in 0..nz {
                let ba = boom_of[a];
                for b in a..nz {
                    let bb = boom_of[b];
                    // e_j . n_j is exactly +0 for a finite angle, so the terms of a coordinate
                    // on the boom j of the other are skipped, and so is an m to which nothing
                    // was added: +0 - 0 and M_ab + 0 keep the bits (M_ab is not -0).
                    let (mut m, mut touched) = (T::zero(), false);
                    if is_angle[b] && ba != bb {
                        m -= ws.cq[(a, bb)] * en[bb * nz + a];
                        touched = true;
                    }
                    if is_angle[a] {
                        if bb != ba {
                            m -= ws.cq[(b, ba)] * en[ba * nz + b];
                            touched = true;
                        }
                        if is_angle[b] {
                            let bi = &self.booms[ba];
                            let qq = sum((0..bi.modes)
                                .map(|p| z[bi.mode_offset + p] * ws.cq[(bi.mode_offset + p, bb)]));
                            m += qq * nn[ba * nz + b];
                            touched = true;
                        }
                    }
                    if touched {
                        mass[a + nz * b] += m;
                    }
                }
            }
            // Bias accelerations per column: alpha_d = -w^2 e (angle), -w^2 q n - 2 w q' e (mode).
            let alpha = &mut ws.alpha[..nz];
            for d in 0..nz {
                let j = boom_of[d];
                let w = ws.theta_rate[j];
                alpha[d] = if is_angle[d] {
                    [-w * w * e[j][0], -w * w * e[j][1]]
                } else {
                    let (q, qd) = (z[d], zdot[d]);
                    [
                        -w * w * q * n[j][0] - w * 2.0 * qd * e[j][0],
                        -w * w * q * n[j][1] - w * 2.0 * qd * e[j][1],
                    ]
                };
            }
            // sum_d C_ad alpha_d as a vector per coordinate.
            let column_bias = &mut ws.column_bias[..nz];
            for a in 0..nz {
                let mut v = [T::zero(); 2];
                for d in 0..nz {
                    let k = c[a + nz * d];
                    v[0] += alpha[d][0] * k;
                    v[1] += alpha[d][1] * k;
                }
                column_bias[a] = v;
            }
            for a in 0..nz {
                let ba = boom_of[a];
                // f_a = sum_points m W_a . (g - a_bias) with W_a = s_a n - [angle] b e.
                let mut f = dot_f64(n[ba], g) * inv.moments[a] - dot(n[ba], column_bias[a]);
                if is_angle[a] {
                    let bi = &self.booms[ba];
                    for p in 0..bi.modes {
                        let r = bi.mode_offset + p;
                        f -= z[r]
                            * (dot_f64(e[ba], g) * inv.moments[r] - dot(e[ba], column_bias[r]));
                    }
                }
                force[a] = f;
            }
        }
        self.add_strain_and_cylinders(size, z, zdot, inputs, ws);
    }

    /// Add -K q and the cylinder forces J^T F* to `ws.force`, the piston masses m_y J^T J to
    /// `ws.mass`, and mirror the upper triangle of `ws.mass`.
    fn add_strain_and_cylinders<T: Scalar, S: Size>(
        &self,
        size: S,
        z: &[T],
        zdot: &[T],
        inputs: DriveInputs<'_, T>,
        ws: &mut Workspace<T>,
    ) {
        let nz = size.get();
        let (z, zdot) = (&z[..nz], &zdot[..nz]);
        for b in &self.booms {
            let r = b.mode_offset..b.mode_offset + b.modes;
            for p in 0..b.modes {
                let kq = sum((0..b.modes).map(|q| z[r.start + q] * b.stiffness_matrix[(p, q)]));
                // An undamped mode adds no damping term: kq + q' 0 is kq, up to the sign of
                // an exactly zero kq.
                let damping = b.modal_damping[p];
                let resisting = if damping == 0.0 {
                    kq
                } else {
                    kq + zdot[r.start + p] * damping
                };
                ws.force.as_mut_slice()[r.start + p] -= resisting;
            }
        }
        for (index, cylinder) in self.cylinders.iter().enumerate() {
            self.update_cylinder_state(size, index, z, zdot, ws);
            let state = &ws.cylinders[index];
            let law = &cylinder.law;
            let drive_force = match &cylinder.drive {
                Drive::Passive {} => {
                    // f0 plus the offset a master may add; exactly f0 without one.
                    let preload = match inputs.force_offsets.get(index) {
                        Some(&offset) if offset != 0.0 => law.preload + offset,
                        _ => law.preload,
                    };
                    T::from(preload)
                        - (state.length - law.free_length) * law.stiffness
                        - state.rate * law.damping
                }
                // The constraint force is added by `accelerations`.
                Drive::Stroke {} => T::zero(),
                Drive::Hydraulic(h) => {
                    let [pa, pb] = inputs.chamber_pressures[index];
                    super::hydraulics::drive_force(h, pa, pb, state.length, state.rate)
                }
            };
            let force = drive_force - state.bias_acceleration * law.piston_mass;
            let jacobian = &state.jacobian[..nz];
            let mass = &mut ws.mass.as_mut_slice()[..nz * nz];
            let f = &mut ws.force.as_mut_slice()[..nz];
            // The piston's mass couples only the coordinates that move it: adding the zero
            // products of the others would change no (nonzero) entry of M.
            let moves = cylinder.moved_by(&self.invariants.boom_of[..nz]);
            for i in 0..nz {
                let ji = jacobian[i];
                if moves(i) && !ji.is_exact_zero() {
                    f[i] += ji * force;
                    for j in i..nz {
                        if moves(j) {
                            mass[i + nz * j] += ji * law.piston_mass * jacobian[j];
                        }
                    }
                }
            }
            let state = &mut ws.cylinders[index];
            state.drive_force = drive_force;
            state.force_without_inertia = force;
        }
        self.add_inertias_and_joints(size, z, zdot, ws);
        let mass = &mut ws.mass.as_mut_slice()[..nz * nz];
        for i in 0..nz {
            for j in 0..i {
                mass[i + nz * j] = mass[j + nz * i];
            }
        }
    }

    /// Add the point masses' rotary inertias and the joint springs and dampers (upper triangle
    /// of `ws.mass`, and `ws.force`). With the tangent angle psi = w(z) . z' of
    /// [`Model::tangent`], a rotary inertia J has T = 1/2 J psi'^2, so M += J w w^T and, because
    /// dw_a/dz_b is symmetric (w depends on z through the slope s alone), its Lagrange terms
    /// reduce to f -= J w (w' . z'). A joint with relative rotation r = psi_out - psi_in adds
    /// the moment tau = -k (r - r0) - d r' through dr/dz = w_out - w_in.
    fn add_inertias_and_joints<T: Scalar, S: Size>(
        &self,
        size: S,
        z: &[T],
        zdot: &[T],
        ws: &mut Workspace<T>,
    ) {
        let nz = size.get();
        let mass = &mut ws.mass.as_mut_slice()[..nz * nz];
        let force = &mut ws.force.as_mut_slice()[..nz];
        for i in &self.inertias {
            let t = self.tangent(&i.at, z, zdot);
            let b = &self.booms[i.at.boom];
            let j = i.inertia;
            let (th, q0) = (b.theta_index, b.mode_offset);
            mass[th + nz * th] += T::from(j);
            force[th] -= t.bias * j;
            for (p, &sp) in i.at.slopes.iter().enumerate() {
                let wp = t.weight * sp;
                mass[th + nz * (q0 + p)] += wp * j;
                force[q0 + p] -= wp * t.bias * j;
                for (r, &sr) in i.at.slopes.iter().enumerate().skip(p) {
                    mass[(q0 + p) + nz * (q0 + r)] += wp * t.weight * sr * j;
                }
            }
        }
        for joint in &self.joints {
            let (outer, inner, _, _, tau) = self.joint_state(joint, z, zdot);
            let sides = std::iter::once((&joint.outer, outer, 1.0))
                .chain(joint.inner.as_ref().zip(inner).map(|(p, t)| (p, t, -1.0)));
            for (point, t, sign) in sides {
                let b = &self.booms[point.boom];
                force[b.theta_index] += tau * sign;
                for (p, &sp) in point.slopes.iter().enumerate() {
                    force[b.mode_offset + p] += tau * t.weight * (sp * sign);
                }
            }
        }
    }

    /// The tangents at both sides of `joint`, its relative rotation r = psi_out - psi_in (rad),
    /// its rate (rad/s) and the moment tau = -k (r - r0) - d r' on the outer boom (N m).
    #[allow(clippy::type_complexity)] // one joint's whole state, read by two callers
    fn joint_state<T: Scalar>(
        &self,
        joint: &CompiledJoint,
        z: &[T],
        zdot: &[T],
    ) -> (Tangent<T>, Option<Tangent<T>>, T, T, T) {
        let outer = self.tangent(&joint.outer, z, zdot);
        let inner = joint.inner.as_ref().map(|p| self.tangent(p, z, zdot));
        let (mut r, mut rate) = (outer.angle, outer.rate);
        if let Some(t) = &inner {
            r -= t.angle;
            rate -= t.rate;
        }
        let tau = -(r - joint.reference_angle) * joint.stiffness - rate * joint.damping;
        (outer, inner, r, rate, tau)
    }

    /// The relative rotation r (rad) and its rate (rad/s) of every joint with a spring or
    /// damper, and the moment tau (N m) it applies to the outer boom, at (z, z').
    pub(crate) fn joint_moments<T: Scalar>(&self, z: &[T], zdot: &[T]) -> Vec<(usize, T, T, T)> {
        self.joints
            .iter()
            .map(|joint| {
                let (_, _, r, rate, tau) = self.joint_state(joint, z, zdot);
                (joint.joint, r, rate, tau)
            })
            .collect()
    }

    /// Subtract the `paper` formulation's velocity terms of one mass point from `ws.force`.
    #[cfg(test)]
    fn add_frozen_velocity_terms(
        &self,
        boom: usize,
        abscissa: f64,
        modes: usize,
        m: f64,
        zdot: &[f64],
        ws: &mut Workspace,
    ) {
        // sigma_j = a_j th_j' + b_j' (the n_j-component of u = W0 z').
        let segment = |j: usize| {
            let b = &self.booms[j];
            if j < boom {
                (
                    b.length,
                    self.modes_at(j, b.tip_modes),
                    ws.tip_deflection_rate[j],
                )
            } else {
                let phi = self.modes_at(j, modes);
                let qd = &zdot[b.mode_offset..b.mode_offset + b.modes];
                (abscissa, phi, phi.iter().zip(qd).map(|(p, q)| p * q).sum())
            }
        };
        let mut u = [0.0; 2];
        let mut w0dot_zdot = [0.0; 2];
        for j in 0..=boom {
            let (a, _, rate) = segment(j);
            let sigma = a * ws.theta_rate[j] + rate;
            for i in 0..2 {
                u[i] += sigma * ws.n[j][i];
                w0dot_zdot[i] -= sigma * ws.theta_rate[j] * ws.e[j][i];
            }
        }
        for j in 0..=boom {
            let (a, phi, rate) = segment(j);
            let b = &self.booms[j];
            let w = ws.theta_rate[j];
            let eu = dot(ws.e[j], u);
            let na = dot(ws.n[j], w0dot_zdot);
            let sigma = a * w + rate;
            // Column th_j: s = a; the last term is -(dW0/dth_j z') . u = sigma_j e_j . u.
            let c_theta = -a * w * eu + a * na + sigma * eu;
            ws.force[b.theta_index] -= m * c_theta;
            for (p, &ph) in phi.iter().enumerate() {
                ws.force[b.mode_offset + p] -= m * (-ph * w * eu + ph * na);
            }
        }
    }

    /// Exact length, rate, Jacobian and bias acceleration of cylinder `index` (frames current),
    /// also written into `ws.cylinders[index]`; the copy returned allocates its Jacobian, so
    /// this is for set-up and outputs, not the right-hand side.
    pub(crate) fn cylinder_state<T: Scalar>(
        &self,
        index: usize,
        z: &[T],
        zdot: &[T],
        ws: &mut Workspace<T>,
    ) -> CylinderState<T> {
        self.update_cylinder_state(Dynamic(self.coordinates()), index, z, zdot, ws);
        ws.cylinders[index].clone()
    }

    /// The kinematics of [`Model::cylinder_state`] for `size` coordinates, written in place into
    /// `ws.cylinders[index]` (its forces are left as they were).
    fn update_cylinder_state<T: Scalar, S: Size>(
        &self,
        size: S,
        index: usize,
        z: &[T],
        zdot: &[T],
        ws: &mut Workspace<T>,
    ) {
        let nz = size.get();
        let mut ja = std::mem::take(&mut ws.jacobian_a);
        let mut jb = std::mem::take(&mut ws.jacobian_b);
        let end = |e: CylinderEnd, jac: &mut [[T; 2]]| match e {
            CylinderEnd::Ground(p) => {
                jac[..nz].fill([T::zero(); 2]);
                let p = [T::from(p[0]), T::from(p[1])];
                super::kinematics::PointMotion {
                    position: p,
                    rigid_position: p,
                    ..Default::default()
                }
            }
            CylinderEnd::Boom {
                boom,
                abscissa,
                modes,
            } => self.point_motion(
                size,
                boom,
                abscissa,
                modes,
                z,
                zdot,
                ws,
                Jacobian::Exact,
                jac,
            ),
        };
        let cyl = &self.cylinders[index];
        let base = end(cyl.ends[0], &mut ja);
        let rod = end(cyl.ends[1], &mut jb);
        let d = [
            rod.position[0] - base.position[0],
            rod.position[1] - base.position[1],
        ];
        let v = [
            rod.velocity[0] - base.velocity[0],
            rod.velocity[1] - base.velocity[1],
        ];
        let a = [
            rod.bias_acceleration[0] - base.bias_acceleration[0],
            rod.bias_acceleration[1] - base.bias_acceleration[1],
        ];
        let length = dot(d, d).sqrt();
        let axis = [d[0] / length, d[1] / length];
        let rate = dot(axis, v);
        let state = &mut ws.cylinders[index];
        state.jacobian.resize(nz, T::zero());
        let (jacobian, ja_, jb_) = (&mut state.jacobian[..nz], &ja[..nz], &jb[..nz]);
        for i in 0..nz {
            jacobian[i] = dot(axis, [jb_[i][0] - ja_[i][0], jb_[i][1] - ja_[i][1]]);
        }
        state.length = length;
        state.rate = rate;
        // y'' = J z'' + J' z', with J' z' = axis . a_rel + (|v_rel|^2 - y'^2) / y.
        state.bias_acceleration = dot(axis, a) + (dot(v, v) - rate * rate) / length;
        ws.jacobian_a = ja;
        ws.jacobian_b = jb;
    }

    /// M(z) of this formulation (piston masses included). Allocates; for tests and analysis.
    pub(crate) fn mass_matrix(&self, z: &[f64], ws: &mut Workspace) -> DMatrix<f64> {
        let zero = vec![0.0; self.coordinates()];
        let unloaded = super::DriveInputBuffers::unloaded(self);
        self.assemble(z, &zero, unloaded.inputs(), ws);
        ws.mass.clone()
    }

    /// Solve M(z) z'' = f(z, z') + sum_c J_c^T lambda_c for z'' into `out` (assembling first).
    ///
    /// Every stroke-driven cylinder c adds the rheonomic constraint y_c(z) = y_ref(t), imposed at
    /// acceleration level with Baumgarte stabilization at rate [`STROKE_STABILIZATION`] a:
    ///   J_c z'' = y_ref'' - J_c' z' - 2 a (y_c' - y_ref') - a^2 (y_c - y_ref),
    /// with the references from `inputs.stroke_references`. With M = U^T D U, z0'' = M^-1 f and
    /// W = M^-1 J^T the multipliers solve the Schur system (J W) lambda = rhs - J z0'' - J' z'
    /// and z'' = z0'' + W lambda; lambda_c is the force the servo applies (pushing positive).
    /// Also stores the cylinder forces F = F* - m_y J z'' in `ws.cylinders`.
    pub(crate) fn accelerations<T: Scalar>(
        &self,
        z: &[T],
        zdot: &[T],
        inputs: DriveInputs<'_, T>,
        ws: &mut Workspace<T>,
        out: &mut [T],
    ) -> Result<(), DynamicsError> {
        with_size!(self.coordinates(), size => {
            self.accelerations_sized(size, z, zdot, inputs, ws, out)
        })
    }

    /// [`Model::accelerations`] for `size` coordinates.
    fn accelerations_sized<T: Scalar, S: Size>(
        &self,
        size: S,
        z: &[T],
        zdot: &[T],
        inputs: DriveInputs<'_, T>,
        ws: &mut Workspace<T>,
        out: &mut [T],
    ) -> Result<(), DynamicsError> {
        let nz = size.get();
        debug_assert_eq!(out.len(), nz);
        let out = &mut out[..nz];
        self.assemble_sized(size, z, zdot, inputs, ws);
        let factor = &mut ws.factor.as_mut_slice()[..nz * nz];
        factor.copy_from_slice(&ws.mass.as_slice()[..nz * nz]);
        if !cholesky_in_place(size, factor) {
            return Err(DynamicsError::MassMatrixNotPositiveDefinite);
        }
        out.copy_from_slice(&ws.force.as_slice()[..nz]);
        cholesky_solve_in_place(size, &ws.factor.as_slice()[..nz * nz], out);
        // The workspace holds one multiplier per stroke drive (counted once, at its creation).
        let constrained = ws.multipliers.len();
        if constrained > 0 {
            self.add_stroke_constraints(constrained, inputs, ws, out)?;
        }
        if out.iter().any(|&a| !a.holds(a, Check::Finite)) {
            return Err(DynamicsError::NonFinite);
        }
        for (c, cylinder) in self.cylinders.iter().enumerate() {
            let moves = cylinder.moved_by(&self.invariants.boom_of[..nz]);
            let s = &mut ws.cylinders[c];
            // J z'' over the coordinates that move the cylinder: the other entries of J are
            // structural zeros, whose products change no sum but one that is zero.
            let jz = sum((0..nz)
                .filter(|&i| moves(i))
                .map(|i| s.jacobian[i] * out[i]));
            s.acceleration = jz + s.bias_acceleration;
            s.force = s.force_without_inertia - jz * cylinder.law.piston_mass;
        }
        Ok(())
    }

    /// The stroke constraints of [`Model::accelerations`]: `out` holds M^-1 f on entry and z''
    /// on return; the multipliers go into the cylinder forces.
    fn add_stroke_constraints<T: Scalar>(
        &self,
        constrained: usize,
        inputs: DriveInputs<'_, T>,
        ws: &mut Workspace<T>,
        out: &mut [T],
    ) -> Result<(), DynamicsError> {
        let a = STROKE_STABILIZATION;
        let indices = (0..self.cylinders.len()).filter(|&c| self.cylinders[c].drive.is_stroke());
        for (k, c) in indices.clone().enumerate() {
            let column = &mut ws.constraint_columns[k];
            column.copy_from_slice(&ws.cylinders[c].jacobian);
            cholesky_solve_in_place(Dynamic(column.len()), ws.factor.as_slice(), column);
            let s = &ws.cylinders[c];
            let [y_ref, rate_ref, acc_ref] = inputs.stroke_references[c];
            let target = T::from(acc_ref)
                - (s.rate - rate_ref) * (2.0 * a)
                - (s.length - y_ref) * (a * a)
                - s.bias_acceleration;
            let free = sum(s.jacobian.iter().zip(out.iter()).map(|(&j, &x)| j * x));
            ws.multipliers[k] = target - free;
        }
        let schur = &mut ws.schur;
        for (row, r) in indices.clone().enumerate() {
            for col in 0..constrained {
                schur[(row, col)] = sum(ws.cylinders[r]
                    .jacobian
                    .iter()
                    .zip(&ws.constraint_columns[col])
                    .map(|(&j, &w)| j * w));
            }
        }
        if !cholesky_in_place(Dynamic(constrained), schur.as_mut_slice()) {
            return Err(DynamicsError::SingularConstraints);
        }
        cholesky_solve_in_place(Dynamic(constrained), schur.as_slice(), &mut ws.multipliers);
        for (k, c) in indices.enumerate() {
            let lambda = ws.multipliers[k];
            for (x, &w) in out.iter_mut().zip(&ws.constraint_columns[k]) {
                *x += lambda * w;
            }
            let s = &mut ws.cylinders[c];
            s.drive_force = lambda;
            s.force_without_inertia += lambda;
        }
        Ok(())
    }
}

/// Baumgarte stabilization rate a of the stroke constraints (1/s): a drift of the length from
/// its reference decays like (1 + a t) e^(-a t), 50 ms for a = 20 / s, far slower than the
/// step sizes, so the constraint stays at the solver's tolerance without making it stiffer.
pub const STROKE_STABILIZATION: f64 = 20.0;

/// Square-root-free Cholesky factor A = U^T D U (U unit upper triangular) in place, in the
/// upper triangle of the `size` x `size` column-major matrix `a` (so that every inner loop is a
/// contiguous dot product),
/// with 1 / D_j on the diagonal so that the solves multiply instead of divide. These systems are
/// small (n = 6 for the seed) and latency-bound: a square root and a division per column, and a
/// division per entry of the solves, sat on the critical path; now there is one division per
/// column. Reads only the upper triangle of A; the strict lower part is left untouched. Returns
/// false if A is not positive definite to working precision: some pivot D_j <= 16 n macheps
/// a_jj (on the real part), a few times the rounding of the factor, so that a singular matrix
/// that rounding leaves barely positive (two stroke drives fixing the same motion, say) is
/// refused rather than solved with huge multipliers; this refuses local condition numbers
/// above about 3e14 / n. Written out because
/// nalgebra's `Cholesky::new` takes its matrix by value (an allocation per right-hand side), and
/// generic so that dual numbers pass through it.
fn cholesky_in_place<T: Scalar, S: Size>(size: S, a: &mut [T]) -> bool {
    let n = size.get();
    let s = &mut a[..n * n];
    for j in 0..n {
        let (before, rest) = s.split_at_mut(j * n);
        let column = &mut rest[..n];
        // g_i = D_i U_ij = a_ij - sum_{k<i} U_ki g_k.
        // (Row 0 has no terms: a_0j - (-0) is a_0j, an entry of M that is not -0.)
        for i in 1..j {
            let ci = &before[i * n..i * n + n];
            let dot = sum(ci[..i].iter().zip(&column[..i]).map(|(&u, &g)| u * g));
            column[i] -= dot;
        }
        // D_j = a_jj - sum_k g_k^2 / D_k, and U_kj = g_k / D_k.
        let floor = column[j].abs() * (16.0 * n as f64 * f64::EPSILON);
        let mut d = column[j];
        for k in 0..j {
            let u = column[k] * before[k * n + k];
            d -= column[k] * u;
            column[k] = u;
        }
        if !d.holds(floor, Check::FiniteAbove) {
            return false;
        }
        column[j] = d.recip();
    }
    true
}

/// Solve U^T D U x = b in place with the `size` x `size` factor from [`cholesky_in_place`].
fn cholesky_solve_in_place<T: Scalar, S: Size>(size: S, u: &[T], b: &mut [T]) {
    let n = size.get();
    let s = &u[..n * n];
    let b = &mut b[..n];
    for i in 0..n {
        let ci = &s[i * n..i * n + n];
        let dot = sum(ci[..i].iter().zip(&b[..i]).map(|(&x, &y)| x * y));
        b[i] -= dot;
    }
    for i in 0..n {
        b[i] *= s[i * n + i];
    }
    for i in (0..n).rev() {
        let ci = &s[i * n..i * n + n];
        let x = b[i];
        for (bk, &u) in b[..i].iter_mut().zip(&ci[..i]) {
            *bk -= u * x;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Arm;
    use num_dual::Dual64;

    /// The fixed-size copies compute the same bits as the run-time size, for values and for
    /// dual numbers, in both formulations, with and without a stroke constraint, at every
    /// dispatched size from 2 to 12 coordinates (equal and unequal mode counts of the two
    /// booms): the dispatch changes speed, never results. Both sides run the same generic body,
    /// so this guards against size-dependent code; that the body does the arithmetic of the
    /// code before it is the recorded-values test in tests/equations.rs.
    #[test]
    fn fixed_and_dynamic_sizes_agree_bit_for_bit() {
        for nz in 2..=12 {
            let (first, second) = ((nz - 2) / 2, (nz - 1) / 2);
            for formulation in [Formulation::Paper, Formulation::Full] {
                for stroke in [false, true] {
                    let mut arm = Arm::seed(0, [2e4, 1e4]);
                    arm.booms[0].modes = first;
                    arm.booms[1].modes = second;
                    if stroke {
                        arm.cylinders[1].drive = crate::model::Drive::Stroke {};
                    }
                    let model = Model::compile(&arm, formulation).unwrap();
                    assert_eq!(model.coordinates(), nz);
                    let case = format!("{nz} coordinates, {formulation:?}, stroke {stroke}");
                    let mut z: Vec<f64> = (0..nz).map(|i| 1e-3 * (i as f64 - 2.5)).collect();
                    z[..2].copy_from_slice(&[2.09, 0.52]);
                    let zdot: Vec<f64> =
                        (0..nz).map(|i| 0.1 * ((i * 7 % 5) as f64 - 2.0)).collect();
                    let run = |dispatched: bool| {
                        let mut ws = Workspace::new(&model);
                        let references = [[0.0; 3], [3.1, 0.05, -0.2]];
                        let inputs = DriveInputs {
                            chamber_pressures: &[],
                            stroke_references: &references,
                            force_offsets: &[],
                        };
                        let mut out = vec![0.0; nz];
                        if dispatched {
                            model.accelerations(&z, &zdot, inputs, &mut ws, &mut out)
                        } else {
                            model.accelerations_sized(
                                Dynamic(nz),
                                &z,
                                &zdot,
                                inputs,
                                &mut ws,
                                &mut out,
                            )
                        }
                        .unwrap();
                        let bits: Vec<u64> = out.iter().map(|a| a.to_bits()).collect();
                        (bits, ws.mass.clone(), ws.cylinders.clone())
                    };
                    let (dispatched, dynamic) = (run(true), run(false));
                    assert!(
                        dispatched.0.iter().any(|&a| f64::from_bits(a) != 0.0),
                        "{case}"
                    );
                    assert_eq!(dispatched, dynamic, "{case}");
                    let dual = |dispatched: bool| {
                        let mut ws = Workspace::<Dual64>::for_scalar(&model);
                        let references = [[0.0; 3], [3.1, 0.05, -0.2]];
                        let inputs = DriveInputs {
                            chamber_pressures: &[],
                            stroke_references: &references,
                            force_offsets: &[],
                        };
                        let zd: Vec<Dual64> = z.iter().map(|&x| Dual64::new(x, 1.0)).collect();
                        let vd: Vec<Dual64> = zdot.iter().map(|&x| Dual64::new(x, -0.5)).collect();
                        let mut out = vec![Dual64::from_re(0.0); nz];
                        if dispatched {
                            model.accelerations(&zd, &vd, inputs, &mut ws, &mut out)
                        } else {
                            model.accelerations_sized(
                                Dynamic(nz),
                                &zd,
                                &vd,
                                inputs,
                                &mut ws,
                                &mut out,
                            )
                        }
                        .unwrap();
                        out.iter()
                            .map(|a| (a.re.to_bits(), a.eps.to_bits()))
                            .collect::<Vec<_>>()
                    };
                    assert_eq!(dual(true), dual(false), "{case}");
                }
            }
        }
    }

    /// The factor at the matrix's run-time size.
    fn factor(a: &mut DMatrix<f64>) -> bool {
        cholesky_in_place(Dynamic(a.nrows()), a.as_mut_slice())
    }

    #[test]
    fn cholesky_solves_a_known_system() {
        let a = DMatrix::from_row_slice(3, 3, &[4.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0]);
        let x = [1.0, -2.0, 0.5];
        let b: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|j| a[(i, j)] * x[j]).sum())
            .collect();
        // Only the upper triangle is read: garbage below the diagonal changes nothing.
        let mut l = a.clone();
        for (i, j) in [(1, 0), (2, 0), (2, 1)] {
            l[(i, j)] = f64::NAN;
        }
        assert!(factor(&mut l));
        let mut sol = b.clone();
        cholesky_solve_in_place(Dynamic(3), l.as_slice(), &mut sol);
        for i in 0..3 {
            assert!((sol[i] - x[i]).abs() < 1e-14);
        }
        let mut indefinite = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(!factor(&mut indefinite));
        // Singular to working precision (a pivot of 1e-15 against a diagonal of 1, below the
        // floor 16 n macheps = 7e-15) is refused; a pivot of 1e-12 is kept.
        let mut singular = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0 + 1e-15]);
        assert!(!factor(&mut singular));
        let mut ill = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0 + 1e-12]);
        assert!(factor(&mut ill));
        let mut nan = DMatrix::from_row_slice(2, 2, &[f64::NAN, 0.0, 0.0, 1.0]);
        assert!(!factor(&mut nan));
    }
}
