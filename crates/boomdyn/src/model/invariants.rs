//! Inertia invariants: the mass distribution condensed once into constant tables, so that the
//! mass matrix and the forces cost O(n^2) per evaluation instead of a sum over quadrature points.
//!
//! Every column a of the point Jacobian W = dR/dz (kinematics module) has a scalar coefficient
//! s_a(point) along the normal n of its boom beta(a): s = l_j or x for an angle, phi_p at the
//! segment's abscissa for a mode. The `full` formulation adds -b_i e_i to the angle columns,
//! with b_i = sum_p q_ip s_(i,p). Therefore all mass integrals reduce to
//!   C_ab = sum_points m s_a s_b   and   mu_a = sum_points m s_a,
//! computed here by the same Gauss quadrature as the reference assembly (exact for the sine
//! modes up to rounding).

use super::compiled::{CompiledBoom, MassPoint};
use nalgebra::DMatrix;

/// Constant tables of one compiled model.
#[derive(Debug, Clone)]
pub struct Invariants {
    /// C_ab = sum m s_a s_b (kg m^2, kg m, kg); symmetric to the bit (each pair a <= b summed
    /// once and mirrored).
    pub coupling: DMatrix<f64>,
    /// mu_a = sum m s_a (kg m, kg).
    pub moments: Vec<f64>,
    /// Boom of each coordinate.
    pub boom_of: Vec<usize>,
    /// Whether each coordinate is an angle.
    pub is_angle: Vec<bool>,
}

impl Invariants {
    /// Condense the mass points. `modes(point)` gives the mode values at the point.
    pub(crate) fn new(
        booms: &[CompiledBoom],
        points: &[MassPoint],
        mode_table: &[f64],
        coordinates: usize,
    ) -> Invariants {
        let mut boom_of = vec![0; coordinates];
        let mut is_angle = vec![false; coordinates];
        for (k, b) in booms.iter().enumerate() {
            boom_of[b.theta_index] = k;
            is_angle[b.theta_index] = true;
            for p in 0..b.modes {
                boom_of[b.mode_offset + p] = k;
            }
        }
        let mut coupling = DMatrix::zeros(coordinates, coordinates);
        let mut moments = vec![0.0; coordinates];
        let mut s = vec![0.0; coordinates];
        for point in points {
            s.fill(0.0);
            for (j, b) in booms.iter().enumerate().take(point.boom + 1) {
                let (a, offset) = if j < point.boom {
                    (b.length, b.tip_modes)
                } else {
                    (point.abscissa, point.modes)
                };
                s[b.theta_index] = a;
                for p in 0..b.modes {
                    s[b.mode_offset + p] = mode_table[offset + p];
                }
            }
            for a in 0..coordinates {
                if s[a] == 0.0 {
                    continue;
                }
                moments[a] += point.mass * s[a];
                for b in a..coordinates {
                    coupling[(a, b)] += point.mass * s[a] * s[b];
                }
            }
        }
        // C_ba = C_ab to the bit: summed for b >= a only. Summed on their own, m s_a s_b and
        // m s_b s_a round differently, so that some pairs came out equal and others an ulp
        // apart depending on the masses; the programs of the cases of a sweep then differed in
        // how many distinct constants they hold, and cases that differ only in their data
        // could not share machine code ([`crate::dynamics::program`]).
        for a in 0..coordinates {
            for b in 0..a {
                coupling[(a, b)] = coupling[(b, a)];
            }
        }
        Invariants {
            coupling,
            moments,
            boom_of,
            is_angle,
        }
    }
}
