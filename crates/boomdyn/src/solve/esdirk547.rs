//! ESDIRK5(4)7L[2]SA: a fifth-order, L-stable, stiffly accurate singly diagonally implicit
//! Runge-Kutta method with an explicit first stage and an embedded fourth-order method
//! (Kennedy & Carpenter, "Diagonally implicit Runge-Kutta methods for ordinary differential
//! equations. A review", NASA/TM-2016-219173, table 25; SUNDIALS `ARKODE_ESDIRK547L2SA_7_4_5`),
//! run by diffsol's SDIRK solver.
//!
//! Why: on lightly damped booms (1-5 % modal damping) the stiff method steps over the decayed
//! high modes, and the third-order ESDIRK34 then needs many steps for tight errors; a fifth
//! order needs far fewer (measured in `docs/solver.md`).
//!
//! The tableau (a, b, c, embedded b^) is the published one, with all the digits SUNDIALS
//! carries. The tableau as SUNDIALS carries it has no dense-output coefficients, so a
//! continuous extension of order 4 is derived here from the tableau: weights b_i(theta) = sum_{k=1..4} beta_ik theta^k with, for each of
//! the eight rooted trees t of order <= 4,
//!   sum_i b_i(theta) Phi_i(t) = theta^|t| / gamma(t)      (Hairer, Norsett, Wanner II.6),
//! and b_i(1) = b_i, so that the interpolant meets the step's end, and b_1(theta) = b_2(theta),
//! so that it stays bounded on stiff components (see [`derive_dense_output`]). The conditions are
//! linear in beta and consistent (b satisfies them at theta = 1); of the solutions the one of
//! least norm is taken (SVD). The interpolant y0 + h sum_i b_i(theta) k_i then has local error
//! O(h^5), where diffsol's fallback (cubic Hermite) has O(h^4).

// The coefficients keep the 17 digits SUNDIALS prints, so that they can be checked against it
// digit by digit; they parse to the same doubles as clippy's shorter forms.
#![allow(clippy::excessive_precision)]

use diffsol::{Tableau, TableauMat, TableauVec};
use nalgebra::{DMatrix, DVector};
use std::sync::OnceLock;

/// Number of stages.
const STAGES: usize = 7;
/// Degree of the continuous extension's weight polynomials (its order).
const DENSE_ORDER: usize = 4;
/// The diagonal gamma.
const GAMMA: f64 = 0.184;

/// The stage coefficients a_ij, row by row (lower triangle, diagonal gamma, a_11 = 0).
const A: [[f64; STAGES]; STAGES] = [
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [GAMMA, GAMMA, 0.0, 0.0, 0.0, 0.0, 0.0],
    [
        -0.038107647738324729,
        -0.038107647738324743,
        GAMMA,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        0.021677664958778542,
        0.0216776649587785,
        0.29264467008244299,
        GAMMA,
        0.0,
        0.0,
        0.0,
    ],
    [
        -0.85104626617351575,
        -0.85104626617351564,
        1.7533038157326979,
        0.41794699347257747,
        GAMMA,
        0.0,
        0.0,
    ],
    [
        -5.0356161217492197,
        -5.0356161217492197,
        8.9713052937951279,
        0.31505839963851934,
        1.6408685500647917,
        GAMMA,
        0.0,
    ],
    [
        -0.075998114543861517,
        -0.075998114543861378,
        0.42427748359919076,
        0.27546898147535387,
        0.32051077889797169,
        -0.052261014884793552,
        GAMMA,
    ],
];

/// The abscissae c_i.
const C: [f64; STAGES] = [
    0.0,
    0.36799999999999999,
    0.10778470452335051,
    0.52000000000000002,
    0.6531582768582439,
    1.04,
    1.0,
];

/// The embedded fourth-order weights b^_i.
const B_EMBEDDED: [f64; STAGES] = [
    -0.108049345454303,
    -0.10804934545430295,
    0.48372757888653789,
    0.23595105756244605,
    0.37538336433425512,
    -0.032306662513724778,
    0.15334335263909166,
];

/// The fifth-order weights b: the last row of a (stiffly accurate).
fn weights() -> [f64; STAGES] {
    A[STAGES - 1]
}

/// Matrix-vector product a v.
fn a_times(v: &[f64; STAGES]) -> [f64; STAGES] {
    std::array::from_fn(|i| (0..STAGES).map(|j| A[i][j] * v[j]).sum())
}

/// Elementwise product.
fn times(u: &[f64; STAGES], v: &[f64; STAGES]) -> [f64; STAGES] {
    std::array::from_fn(|i| u[i] * v[i])
}

/// The rooted trees of order 1 to 5 as (order |t|, density gamma(t), Phi(t) per stage), so that
/// a weight vector w has order p if sum_i w_i Phi_i(t) = 1 / gamma(t) for every |t| <= p.
fn trees() -> Vec<(usize, f64, [f64; STAGES])> {
    let e = [1.0; STAGES];
    let c = C;
    let c2 = times(&c, &c);
    let c3 = times(&c2, &c);
    let ac = a_times(&c);
    let ac2 = a_times(&c2);
    vec![
        (1, 1.0, e),
        (2, 2.0, c),
        (3, 3.0, c2),
        (3, 6.0, ac),
        (4, 4.0, c3),
        (4, 8.0, times(&c, &ac)),
        (4, 12.0, ac2),
        (4, 24.0, a_times(&ac)),
        (5, 5.0, times(&c3, &c)),
        (5, 10.0, times(&c2, &ac)),
        (5, 15.0, times(&c, &ac2)),
        (5, 30.0, times(&c, &a_times(&ac))),
        (5, 20.0, times(&ac, &ac)),
        (5, 20.0, a_times(&c3)),
        (5, 40.0, a_times(&times(&c, &ac))),
        (5, 60.0, a_times(&ac2)),
        (5, 120.0, a_times(&a_times(&ac))),
    ]
}

/// The continuous extension's coefficients beta_ik (stage i, power theta^(k+1)), derived once
/// per process (an SVD of a 43 x 28 system) and kept.
fn dense_output() -> &'static [[f64; DENSE_ORDER]; STAGES] {
    static BETA: OnceLock<[[f64; DENSE_ORDER]; STAGES]> = OnceLock::new();
    BETA.get_or_init(derive_dense_output)
}

/// The continuous extension's coefficients as the module comment says, and one more condition:
/// b_1(theta) = b_2(theta). As h lambda -> -inf the second stage tends to -y0 and the later
/// ones to 0 (a_31 = a_32, ...), so the interpolant of a stiff component stays bounded only if
/// the weights of the first two stages cancel, as b_1 = b_2 do at theta = 1.
fn derive_dense_output() -> [[f64; DENSE_ORDER]; STAGES] {
    let trees: Vec<_> = trees().into_iter().filter(|t| t.0 <= DENSE_ORDER).collect();
    // Unknown beta_ik at column i * DENSE_ORDER + k.
    let unknowns = STAGES * DENSE_ORDER;
    let rows = trees.len() * DENSE_ORDER + STAGES + DENSE_ORDER;
    let mut m = DMatrix::<f64>::zeros(rows, unknowns);
    let mut rhs = DVector::<f64>::zeros(rows);
    let mut row = 0;
    for k in 0..DENSE_ORDER {
        // The theta^(k+1) coefficient of sum_i b_i(theta) Phi_i(t).
        for (order, density, phi) in &trees {
            for i in 0..STAGES {
                m[(row, i * DENSE_ORDER + k)] = phi[i];
            }
            rhs[row] = if *order == k + 1 { 1.0 / density } else { 0.0 };
            row += 1;
        }
    }
    let b = weights();
    for i in 0..STAGES {
        for k in 0..DENSE_ORDER {
            m[(row, i * DENSE_ORDER + k)] = 1.0;
        }
        rhs[row] = b[i];
        row += 1;
    }
    for k in 0..DENSE_ORDER {
        m[(row, k)] = 1.0;
        m[(row, DENSE_ORDER + k)] = -1.0;
        row += 1;
    }
    let beta = m
        .svd(true, true)
        .solve(&rhs, 1e-12)
        .expect("both singular-vector sets were computed");
    std::array::from_fn(|i| std::array::from_fn(|k| beta[i * DENSE_ORDER + k]))
}

/// The method as a diffsol tableau. Its `order` is the embedded one, 4, diffsol's convention
/// (as for its Tsit45): the error estimate b - b^ is O(h^5) and the step-size controller takes
/// the exponent 1 / (order + 1).
pub fn tableau() -> Tableau<f64> {
    let a: Vec<f64> = (0..STAGES)
        .flat_map(|j| (0..STAGES).map(move |i| A[i][j]))
        .collect();
    let b = weights();
    let d: Vec<f64> = (0..STAGES).map(|i| b[i] - B_EMBEDDED[i]).collect();
    let beta = dense_output();
    let beta_column_major: Vec<f64> = (0..DENSE_ORDER)
        .flat_map(|k| beta.iter().map(move |row| row[k]))
        .collect();
    Tableau::new(
        TableauMat::from_slice(STAGES, STAGES, &a),
        TableauVec::from_slice(&b),
        TableauVec::from_slice(&C),
        TableauVec::from_slice(&d),
        4,
        Some(TableauMat::from_slice(
            STAGES,
            DENSE_ORDER,
            &beta_column_major,
        )),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// sum_i w_i Phi_i(t) - 1 / gamma(t), the defect of one order condition.
    fn defect(w: &[f64; STAGES], tree: &(usize, f64, [f64; STAGES])) -> f64 {
        (0..STAGES).map(|i| w[i] * tree.2[i]).sum::<f64>() - 1.0 / tree.1
    }

    /// The printed digits satisfy the 17 order conditions of order 5 (b) and the 8 of order
    /// 4 (b^), a = c row by row, and the stage order 2 of an [2] method, each to a few
    /// roundings of numbers of size up to 9: 1e-14. A mistyped digit would show far above.
    #[test]
    fn the_tableau_has_the_orders_it_claims() {
        let b = weights();
        for tree in trees() {
            assert!(defect(&b, &tree).abs() < 1e-14, "b, tree {tree:?}");
            if tree.0 <= 4 {
                assert!(
                    defect(&B_EMBEDDED, &tree).abs() < 1e-14,
                    "b^, tree {tree:?}"
                );
            }
        }
        // The embedded method is of order 4 only: some fifth-order condition fails.
        let worst = trees()
            .iter()
            .filter(|t| t.0 == 5)
            .map(|t| defect(&B_EMBEDDED, t).abs())
            .fold(0.0, f64::max);
        assert!(worst > 1e-4, "{worst}");
        let ac = a_times(&C);
        for i in 0..STAGES {
            let row: f64 = A[i].iter().sum();
            assert!((row - C[i]).abs() < 1e-14, "row {i}");
            assert!(
                (ac[i] - C[i] * C[i] / 2.0).abs() < 1e-14,
                "stage order, row {i}"
            );
        }
    }

    use nalgebra::Complex;

    /// The stability function of weights w: R(z) = 1 + z w^T (I - z A)^-1 e, the factor by
    /// which y' = lambda y, z = h lambda, is multiplied (w = b: one step; w = b(theta): the
    /// dense output at theta).
    fn stability(w: &[f64; STAGES], z: Complex<f64>) -> Complex<f64> {
        let one = Complex::new(1.0, 0.0);
        let m = DMatrix::from_fn(STAGES, STAGES, |i, j| {
            let d = if i == j { one } else { Complex::new(0.0, 0.0) };
            d - z * A[i][j]
        });
        let x = m
            .lu()
            .solve(&DVector::from_element(STAGES, one))
            .expect("I - z A is regular off the poles 1 / gamma");
        one + z * (0..STAGES).map(|i| x[i] * w[i]).sum::<Complex<f64>>()
    }

    /// The dense-output weights b_i(theta) as diffsol receives them: read back from the
    /// tableau's beta (transposed there: row k, column i is stage i's theta^(k+1) coefficient).
    fn dense_weights(theta: f64) -> [f64; STAGES] {
        let tableau = tableau();
        let beta_t = tableau.beta_t().expect("the tableau has a dense output");
        std::array::from_fn(|i| {
            (0..DENSE_ORDER)
                .map(|k| beta_t[(k, i)] * theta.powi(k as i32 + 1))
                .sum()
        })
    }

    /// L-stability: the stability function R(z) is bounded by 1 on the imaginary axis
    /// (A-stability, where lightly damped modes sit) and vanishes at infinity like 1 / z.
    #[test]
    fn the_method_is_l_stable() {
        let b = weights();
        let r = |z: Complex<f64>| stability(&b, z);
        for k in 0..=400 {
            let y = 10f64.powf(-3.0 + 9.0 * k as f64 / 400.0);
            let value = r(Complex::new(0.0, y)).norm();
            assert!(value <= 1.0 + 1e-12, "|R(i {y})| = {value}");
        }
        // R(z) = O(1/z): |R| falls a thousandfold per thousandfold z (|R(-1e3)| = 1.5e-2,
        // |R(-1e6)| = 1.6e-5); beyond 1e9 the rounding of 1 + z b^T (...) dominates.
        for x in [1e3, 1e6] {
            assert!(r(Complex::new(-x, 0.0)).norm() < 20.0 / x, "R(-{x})");
        }
        // And it is a fifth-order method: R(-1) = exp(-1) + O(1) / 720 (9.4e-6 off).
        assert!((r(Complex::new(-1.0, 0.0)).re - (-1f64).exp()).abs() < 1e-4);
    }

    /// The continuous extension, read back from the tableau diffsol gets, meets every order
    /// condition of order <= 4 at every theta and equals b at theta = 1; its weights vanish at
    /// theta = 0 by construction (no constant term).
    #[test]
    fn the_dense_output_has_order_four() {
        for theta in [0.1f64, 0.25, 0.5, 0.8, 1.0] {
            let w = dense_weights(theta);
            for tree in trees().iter().filter(|t| t.0 <= DENSE_ORDER) {
                let value: f64 = (0..STAGES).map(|i| w[i] * tree.2[i]).sum();
                let expected = theta.powi(tree.0 as i32) / tree.1;
                assert!(
                    (value - expected).abs() < 1e-13,
                    "theta {theta}, tree {tree:?}"
                );
            }
            if theta == 1.0 {
                for (wi, bi) in w.iter().zip(weights()) {
                    assert!((wi - bi).abs() < 1e-13);
                }
            }
        }
    }

    /// The dense output of a stiff or oscillatory component stays bounded: |R_theta(z)| for
    /// the weights b(theta), theta = 0.1 ... 0.9, out to |z| = 1e8. Measured: at most 1.017 on
    /// the negative real axis and 1.101 on the imaginary axis (where the exact factor has
    /// modulus 1, so a 10 % overshoot of an unresolved oscillation between step ends; bounds
    /// 1.1 and 1.2). Without the condition b_1(theta) = b_2(theta) it reached 2e7 (growing like
    /// 0.2 |z|), so a decayed high mode would reappear, amplified, in the samples.
    #[test]
    fn the_dense_output_is_bounded_on_stiff_components() {
        let (mut real_axis, mut imaginary_axis) = (0.0f64, 0.0f64);
        for t in 1..10 {
            let w = dense_weights(t as f64 / 10.0);
            for k in 0..=300 {
                let x = 10f64.powf(-2.0 + 10.0 * k as f64 / 300.0);
                real_axis = real_axis.max(stability(&w, Complex::new(-x, 0.0)).norm());
                imaginary_axis = imaginary_axis.max(stability(&w, Complex::new(0.0, x)).norm());
            }
        }
        assert!(
            real_axis < 1.1 && imaginary_axis < 1.2,
            "{real_axis} {imaginary_axis}"
        );
    }
}
