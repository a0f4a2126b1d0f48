//! Floating-frame kinematics of the chain (seed eqs. 1-6, model.md "Kinematics").
//!
//! A point at abscissa x of boom k is
//!   R_k(x) = sum_{j<k} (l_j e_j + v_j(l_j) n_j) + x e_k + v_k(x) n_k,
//! with e_j = (cos th_j, sin th_j), n_j = (-sin th_j, cos th_j) and v_j = sum_p q_jp phi_p.
//! Its Jacobian W = dR/dz has the columns
//!   dR/dth_j = a_j n_j - b_j e_j,  dR/dq_jp = phi_p n_j,
//! where (a_j, b_j) = (l_j, v_j(l_j)) for the booms below and (x, v_k(x)) for boom k, and the
//! velocity-dependent part of the acceleration (R'' with z'' = 0) is
//!   a_bias = sum_j [ -th_j'^2 (a_j e_j + b_j n_j) - 2 th_j' b_j' e_j ].
//! The frozen Jacobian W0 of the `paper` formulation is W at q = 0: dR/dth_j = a_j n_j.
//!
//! A body fixed to the centre line (a point mass's rotary inertia, a joint spring's side) turns
//! with its tangent, psi = th_k + atan(v_k'(x)) exactly, th_k + v_k'(x) in `paper` ([`Tangent`]).

use super::scalar::{sum, Scalar};
use super::size::Size;
use super::Workspace;
use crate::model::{CylinderEnd, Formulation, Model, TangentPoint};

/// Position, velocity and bias acceleration of one point; its Jacobian is in the buffer given.
#[derive(Debug, Clone, Copy)]
pub struct PointMotion<T = f64> {
    /// R (m).
    pub position: [T; 2],
    /// dR/dt (m/s).
    pub velocity: [T; 2],
    /// d2R/dt2 with z'' = 0 (m/s^2); only filled by exact kinematics.
    pub bias_acceleration: [T; 2],
    /// The part of R without deflection, sum l_j e_j + x e_k (m): where gravity acts in `paper`.
    pub rigid_position: [T; 2],
}

impl<T: Scalar> Default for PointMotion<T> {
    fn default() -> Self {
        let zero = [T::zero(); 2];
        PointMotion {
            position: zero,
            velocity: zero,
            bias_acceleration: zero,
            rigid_position: zero,
        }
    }
}

/// Which Jacobian to build.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Jacobian {
    /// Exact W(z).
    Exact,
    /// W(theta, q = 0), the `paper` formulation's frozen kinematics.
    #[cfg(test)]
    Frozen,
}

/// sum_p phi_p q_p: a deflection (m) or its rate (m/s) from mode values and modal coordinates.
#[inline]
fn modal_sum<T: Scalar>(phi: &[f64], q: &[T]) -> T {
    sum(phi.iter().zip(q).map(|(&p, &q)| q * p))
}

/// The tangent angle of a boom's centre line at a [`TangentPoint`] and its derivatives:
/// psi = theta + atan(s) (`full`) or theta + s (`paper`, and rigid booms where s = 0), with the
/// slope s = sum_p phi_p'(x) q_p. Then psi' = w . z' with w_theta = 1, w_(q_p) = weight phi_p',
/// and psi'' = w . z'' + bias.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Tangent<T> {
    /// psi (rad).
    pub(crate) angle: T,
    /// psi' (rad/s).
    pub(crate) rate: T,
    /// 1 / (1 + s^2) in `full`, 1 in `paper`: the factor of phi_p' in w.
    pub(crate) weight: T,
    /// w' . z' = -2 s s'^2 / (1 + s^2)^2 in `full`, 0 in `paper` (rad/s^2).
    pub(crate) bias: T,
}

impl Model {
    /// The tangent angle at `point` for (z, z'), in this model's formulation.
    pub(crate) fn tangent<T: Scalar>(
        &self,
        point: &TangentPoint,
        z: &[T],
        zdot: &[T],
    ) -> Tangent<T> {
        let b = &self.booms[point.boom];
        let q = &z[b.mode_offset..b.mode_offset + b.modes];
        let qd = &zdot[b.mode_offset..b.mode_offset + b.modes];
        let (theta, theta_rate) = (z[b.theta_index], zdot[b.theta_index]);
        if b.modes == 0 {
            return Tangent {
                angle: theta,
                rate: theta_rate,
                weight: T::one(),
                bias: T::zero(),
            };
        }
        let s = modal_sum(&point.slopes, q);
        let sd = modal_sum(&point.slopes, qd);
        if self.formulation == Formulation::Paper {
            Tangent {
                angle: theta + s,
                rate: theta_rate + sd,
                weight: T::one(),
                bias: T::zero(),
            }
        } else {
            let weight = (s * s + 1.0).recip();
            Tangent {
                angle: theta + s.atan(),
                rate: theta_rate + weight * sd,
                weight,
                bias: -(s * sd * sd * weight * weight * 2.0),
            }
        }
    }

    /// Fill the per-boom frames of `ws` (e_k, n_k, th_k', tip deflections and their rates).
    pub(crate) fn update_frames<T: Scalar>(&self, z: &[T], zdot: &[T], ws: &mut Workspace<T>) {
        for (k, b) in self.booms.iter().enumerate() {
            let (s, c) = z[b.theta_index].sin_cos();
            ws.e[k] = [c, s];
            ws.n[k] = [-s, c];
            ws.theta_rate[k] = zdot[b.theta_index];
            let phi = self.modes_at(k, b.tip_modes);
            let q = &z[b.mode_offset..b.mode_offset + b.modes];
            let qd = &zdot[b.mode_offset..b.mode_offset + b.modes];
            ws.tip_deflection[k] = modal_sum(phi, q);
            ws.tip_deflection_rate[k] = modal_sum(phi, qd);
        }
    }

    /// Kinematics of the point at `abscissa` (m) of boom `boom` with mode values at table offset
    /// `modes`; writes dR/dz into `jacobian` (its first `size` entries, one per coordinate). Frames
    /// must be current.
    #[allow(clippy::too_many_arguments)] // the inner loop of the assembly: plain arguments, no packing
    pub(crate) fn point_motion<T: Scalar, S: Size>(
        &self,
        size: S,
        boom: usize,
        abscissa: f64,
        modes: usize,
        z: &[T],
        zdot: &[T],
        ws: &Workspace<T>,
        kind: Jacobian,
        jacobian: &mut [[T; 2]],
    ) -> PointMotion<T> {
        jacobian[..size.get()].fill([T::zero(); 2]);
        // The sums over the segments start at -0, which the first segment replaces exactly;
        // the velocity starts at +0, so that a point at rest reports +0, not -0.
        let start = [T::from(-0.0); 2];
        let mut m = PointMotion {
            position: start,
            velocity: [T::zero(); 2],
            bias_acceleration: start,
            rigid_position: start,
        };
        for j in 0..=boom {
            let b = &self.booms[j];
            let (e, n, w) = (ws.e[j], ws.n[j], ws.theta_rate[j]);
            let (a, phi, defl, rate) = if j < boom {
                (
                    b.length,
                    self.modes_at(j, b.tip_modes),
                    ws.tip_deflection[j],
                    ws.tip_deflection_rate[j],
                )
            } else {
                let phi = self.modes_at(j, modes);
                let q = &z[b.mode_offset..b.mode_offset + b.modes];
                let qd = &zdot[b.mode_offset..b.mode_offset + b.modes];
                (abscissa, phi, modal_sum(phi, q), modal_sum(phi, qd))
            };
            // The segment r = a e + defl n, and its turn by 90 degrees n a - defl e, which is
            // (-r_y, r_x) to the bit (c a - defl s and -(s a + defl c) round alike), so that
            // the velocity w (n a - defl e) + rate n takes one product per component and the
            // Jacobian column of the angle is that turn.
            let r = [e[0] * a + defl * n[0], e[1] * a + defl * n[1]];
            m.velocity[0] += rate * n[0] - w * r[1];
            m.velocity[1] += w * r[0] + rate * n[1];
            for i in 0..2 {
                m.position[i] += r[i];
                m.rigid_position[i] += e[i] * a;
                m.bias_acceleration[i] += -w * w * r[i] - w * 2.0 * rate * e[i];
            }
            jacobian[b.theta_index] = match kind {
                Jacobian::Exact => [-r[1], r[0]],
                #[cfg(test)]
                Jacobian::Frozen => [n[0] * a, n[1] * a],
            };
            for (p, &ph) in phi.iter().enumerate() {
                jacobian[b.mode_offset + p] = [n[0] * ph, n[1] * ph];
            }
        }
        m
    }
}

impl Model {
    /// Points along boom `boom` at `samples` >= 2 equally spaced abscissae, deflection included
    /// (m): for drawings of the arm and for deflection metrics.
    pub(crate) fn boom_shape(&self, z: &[f64], boom: usize, samples: usize) -> Vec<[f64; 2]> {
        let mut base = [0.0, 0.0];
        for (j, b) in self.booms.iter().enumerate().take(boom + 1) {
            let (s, c) = z[b.theta_index].sin_cos();
            let (e, n) = ([c, s], [-s, c]);
            let deflection = |x: f64| -> f64 {
                (0..b.modes)
                    .map(|p| z[b.mode_offset + p] * self.mode_shape(j, p, x).value)
                    .sum()
            };
            if j == boom {
                return (0..samples.max(2))
                    .map(|i| {
                        let x = b.length * i as f64 / (samples.max(2) - 1) as f64;
                        let v = deflection(x);
                        [base[0] + x * e[0] + v * n[0], base[1] + x * e[1] + v * n[1]]
                    })
                    .collect();
            }
            let v = deflection(b.length);
            base = [
                base[0] + b.length * e[0] + v * n[0],
                base[1] + b.length * e[1] + v * n[1],
            ];
        }
        Vec::new()
    }

    /// Largest bending moment |EI v_k''(x)| from the modes over all booms (N m), sampled at 64
    /// equal intervals per boom and at every cylinder attachment (where point loads put the
    /// peaks).
    pub(crate) fn max_bending_moment(&self, z: &[f64]) -> f64 {
        let mut max: f64 = 0.0;
        for (k, b) in self.booms.iter().enumerate() {
            let attachments = self
                .cylinders
                .iter()
                .flat_map(|c| c.ends)
                .filter_map(|e| match e {
                    CylinderEnd::Boom { boom, abscissa, .. } if boom == k => Some(abscissa),
                    _ => None,
                });
            for x in (0..=64)
                .map(|i| b.length * i as f64 / 64.0)
                .chain(attachments)
            {
                let curvature: f64 = (0..b.modes)
                    .map(|p| z[b.mode_offset + p] * self.mode_shape(k, p, x).curvature)
                    .sum();
                max = max.max((b.bending_stiffness * curvature).abs());
            }
        }
        max
    }

    /// Largest deflection |v_k(x)| over all booms, sampled at 64 points per boom (m).
    pub(crate) fn max_deflection(&self, z: &[f64]) -> f64 {
        (0..self.booms.len())
            .map(|k| self.boom_max_deflection(z, k))
            .fold(0.0, f64::max)
    }

    /// Largest deflection |v_k(x)| of boom `k`, sampled at 64 points (m).
    pub(crate) fn boom_max_deflection(&self, z: &[f64], k: usize) -> f64 {
        let b = &self.booms[k];
        let mut max: f64 = 0.0;
        for i in 0..=64 {
            let x = b.length * i as f64 / 64.0;
            let v: f64 = (0..b.modes)
                .map(|p| z[b.mode_offset + p] * self.mode_shape(k, p, x).value)
                .sum();
            if v.is_nan() {
                return f64::NAN;
            }
            max = max.max(v.abs());
        }
        max
    }
}
