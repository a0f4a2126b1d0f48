//! A boom's modal basis: the family's dynamic modes, then optional static-correction modes.
//!
//! A cylinder loads a boom at a point, and the deflection under a point load needs many sine
//! modes (its coefficients fall only as 1/p^4). A static-correction mode is the static
//! deflection w_a of the boom, supported as its dynamic modes are, under a unit force normal to
//! the chord at a load point a (a cylinder attachment on the boom; the tip too when the family
//! lets it deflect), with the dynamic modes kept removed:
//!
//!   r_a = w_a - sum_p c_pa phi_p,   c = M_dd^-1 M_da,   M_xy = int rho x y dx,
//!
//! so that r_a is mass-orthogonal to every dynamic mode. The residuals of one boom are then made
//! orthogonal to each other by the eigenvectors of (K_c, M_c), K_xy = int EI x'' y'' dx:
//! psi_i = sum_a C_ai r_a with C^T M_c C = I, C^T K_c C = diag(omega_i^2). For the exact beam
//! functions of a uniform boom (sines, clamped-free) mass orthogonality to a mode implies
//! stiffness orthogonality (integration by parts, EI phi'''' = rho omega^2 phi, the boundary
//! terms vanish for these supports), so the boom's reduced M and K are diagonal and omega_i is
//! the natural frequency of correction mode i on the boom alone. The free-free family's modes
//! are shifted to keep the base on its pin and are no eigenfunctions: there the correction
//! modes are stiffness-coupled to the dynamic ones and omega_i is only their Rayleigh quotient.
//! Each psi_i is scaled to a largest |psi_i| of 1, positive where it is largest.
//!
//! Unit-load deflections (EI = 1; the scale drops out in the normalization), b = l - a:
//! - simply supported (sines): w = b x (l^2 - b^2 - x^2) / 6l for x <= a, and the mirror image
//!   a u (l^2 - a^2 - u^2) / 6l with u = l - x beyond;
//! - clamped at the base (clamped-free): w = x^2 (3a - x) / 6 for x <= a, a^2 (3x - a) / 6 beyond;
//! - free (free-free, pinned only at the base joint: a mechanism, so by inertia relief): the
//!   force is balanced by rigid-body inertia loads rho (c0 + c1 x) with c0 l + c1 l^2 / 2 = 1 and
//!   c0 l^2 / 2 + c1 l^3 / 3 = a, which leaves w'' = H(x - a)(x - a) - c0 x^2 / 2 - c1 x^3 / 6 and
//!   w = H(x - a)(x - a)^3 / 6 - c0 x^4 / 24 - c1 x^5 / 120 (zero deflection and slope at the
//!   base; theta takes the rotation).
//!
//! The shapes have a kink in w''' at each load point, so every integral over the boom is a
//! composite Gauss rule split there.

use super::mode::{ModeFamily, ModeValue};
use super::quadrature::gauss_legendre;
use nalgebra::{DMatrix, SymmetricEigen};

/// A shape that is zero everywhere.
const ZERO: ModeValue = ModeValue {
    value: 0.0,
    slope: 0.0,
    curvature: 0.0,
};

/// v += w s, value, slope and curvature alike.
fn add_scaled(v: &mut ModeValue, w: f64, s: ModeValue) {
    v.value += w * s.value;
    v.slope += w * s.slope;
    v.curvature += w * s.curvature;
}

/// How the boom is supported for its static-correction shapes (from its mode family).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Support {
    /// Pinned at both ends (sines).
    SimplySupported,
    /// Clamped at the base (clamped-free).
    Clamped,
    /// Free, balanced by inertia relief (free-free).
    InertiaRelief,
}

/// The static deflection under a unit normal force at `at` (m), EI = 1.
#[derive(Debug, Clone, Copy, PartialEq)]
struct UnitLoad {
    support: Support,
    at: f64,
    length: f64,
}

impl UnitLoad {
    fn evaluate(&self, x: f64) -> ModeValue {
        let (a, l) = (self.at, self.length);
        let b = l - a;
        match self.support {
            Support::SimplySupported => {
                if x <= a {
                    ModeValue {
                        value: b * x * (l * l - b * b - x * x) / (6.0 * l),
                        slope: b * (l * l - b * b - 3.0 * x * x) / (6.0 * l),
                        curvature: -b * x / l,
                    }
                } else {
                    let u = l - x;
                    ModeValue {
                        value: a * u * (l * l - a * a - u * u) / (6.0 * l),
                        slope: -a * (l * l - a * a - 3.0 * u * u) / (6.0 * l),
                        curvature: -a * u / l,
                    }
                }
            }
            Support::Clamped => {
                if x <= a {
                    ModeValue {
                        value: x * x * (3.0 * a - x) / 6.0,
                        slope: a * x - 0.5 * x * x,
                        curvature: a - x,
                    }
                } else {
                    ModeValue {
                        value: a * a * (3.0 * x - a) / 6.0,
                        slope: 0.5 * a * a,
                        curvature: 0.0,
                    }
                }
            }
            Support::InertiaRelief => {
                let c1 = 12.0 * (a - 0.5 * l) / (l * l * l);
                let c0 = (1.0 - 0.5 * c1 * l * l) / l;
                let d = (x - a).max(0.0);
                ModeValue {
                    value: d * d * d / 6.0 - c0 * x.powi(4) / 24.0 - c1 * x.powi(5) / 120.0,
                    slope: d * d / 2.0 - c0 * x.powi(3) / 6.0 - c1 * x.powi(4) / 24.0,
                    curvature: d - c0 * x * x / 2.0 - c1 * x * x * x / 6.0,
                }
            }
        }
    }

    /// Whether the deflection vanishes identically (a load on a support).
    fn vanishes(support: Support, at: f64, length: f64) -> bool {
        let tol = 1e-9 * length;
        match support {
            Support::SimplySupported => at <= tol || at >= length - tol,
            Support::Clamped => at <= tol,
            Support::InertiaRelief => false,
        }
    }
}

/// The modes of one boom: `dynamic` modes of `family`, then the correction modes.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ModeBasis {
    family: ModeFamily,
    length: f64,
    dynamic: usize,
    loads: Vec<UnitLoad>,
    /// weights[i][a]: the share of unit-load shape a in correction mode i.
    weights: Vec<Vec<f64>>,
    /// projections[i][p]: the share of dynamic mode p removed from correction mode i.
    projections: Vec<Vec<f64>>,
    /// Natural frequency of each correction mode on the boom alone (rad/s).
    frequencies: Vec<f64>,
    /// 0, the load points in order, l: where the composite quadrature is split.
    breaks: Vec<f64>,
}

impl ModeBasis {
    /// `dynamic` modes of `family` only (no correction modes).
    pub(crate) fn dynamic(family: ModeFamily, length: f64, dynamic: usize) -> ModeBasis {
        ModeBasis {
            family,
            length,
            dynamic,
            loads: Vec::new(),
            weights: Vec::new(),
            projections: Vec::new(),
            frequencies: Vec::new(),
            breaks: vec![0.0, length],
        }
    }

    /// `dynamic` modes of `family` and one correction mode per independent unit-load shape at
    /// `load_points` (m from the base), for a uniform boom of line density `rho` (kg/m) and
    /// bending stiffness `ei` (N m^2). Load points on a support, repeated ones and shapes that
    /// the others already span add no mode.
    pub(crate) fn with_corrections(
        family: ModeFamily,
        length: f64,
        dynamic: usize,
        load_points: &[f64],
        rho: f64,
        ei: f64,
    ) -> ModeBasis {
        let support = match family {
            ModeFamily::PinnedPinnedSine => Support::SimplySupported,
            ModeFamily::ClampedFree => Support::Clamped,
            ModeFamily::FreeFree => Support::InertiaRelief,
        };
        let mut points: Vec<f64> = load_points
            .iter()
            .copied()
            .filter(|&a| !UnitLoad::vanishes(support, a, length))
            .collect();
        points.sort_by(f64::total_cmp);
        points.dedup_by(|a, b| (*a - *b).abs() <= 1e-9 * length);
        let mut basis = ModeBasis::dynamic(family, length, dynamic);
        basis.breaks = std::iter::once(0.0)
            .chain(points.iter().copied().filter(|&a| a > 0.0 && a < length))
            .chain(std::iter::once(length))
            .collect();
        basis.loads = points
            .iter()
            .map(|&at| UnitLoad {
                support,
                at,
                length,
            })
            .collect();
        let (n, m) = (dynamic, basis.loads.len());
        if m == 0 {
            return basis;
        }
        // Every integrand is a polynomial of degree <= 10 times at most two beam functions of
        // modes <= n on each piece: the rule of the equations' quadrature is exact to rounding.
        let rule = basis.quadrature(4 * n + 16);
        let phi = |p: usize, x: f64| family.evaluate(p + 1, x, length);
        let mut m_dd = DMatrix::<f64>::zeros(n, n);
        let mut m_da = DMatrix::<f64>::zeros(n, m);
        for &(x, w) in &rule {
            for p in 0..n {
                let fp = phi(p, x).value;
                for q in 0..n {
                    m_dd[(p, q)] += rho * w * fp * phi(q, x).value;
                }
                for (a, load) in basis.loads.iter().enumerate() {
                    m_da[(p, a)] += rho * w * fp * load.evaluate(x).value;
                }
            }
        }
        let c = if n == 0 {
            DMatrix::zeros(0, m)
        } else {
            // The family's modes are linearly independent: M_dd is positive definite.
            m_dd.cholesky()
                .expect("the dynamic modes of a family are independent")
                .solve(&m_da)
        };
        let residual = |a: usize, x: f64| -> ModeValue {
            let mut v = basis.loads[a].evaluate(x);
            for p in 0..n {
                add_scaled(&mut v, -c[(p, a)], phi(p, x));
            }
            v
        };
        let mut m_c = DMatrix::<f64>::zeros(m, m);
        let mut k_c = DMatrix::<f64>::zeros(m, m);
        for &(x, w) in &rule {
            let r: Vec<ModeValue> = (0..m).map(|a| residual(a, x)).collect();
            for a in 0..m {
                for b in 0..m {
                    m_c[(a, b)] += rho * w * r[a].value * r[b].value;
                    k_c[(a, b)] += ei * w * r[a].curvature * r[b].curvature;
                }
            }
        }
        // Mass-orthonormal coordinates of the residuals' span, dropping directions that the
        // other residuals (or the dynamic modes) already hold: M_c eigenvalues below 1e-10 of
        // the largest (a residual whose mass norm is 1e-5 of the largest in amplitude).
        let me = SymmetricEigen::new(m_c);
        let largest = me.eigenvalues.iter().copied().fold(0.0, f64::max);
        let kept: Vec<usize> = (0..m)
            .filter(|&i| me.eigenvalues[i] > 1e-10 * largest)
            .collect();
        let t = DMatrix::from_fn(m, kept.len(), |a, j| {
            me.eigenvectors[(a, kept[j])] / me.eigenvalues[kept[j]].sqrt()
        });
        let ke = SymmetricEigen::new(t.transpose() * k_c * &t);
        let mut order: Vec<usize> = (0..kept.len()).collect();
        order.sort_by(|&i, &j| ke.eigenvalues[i].total_cmp(&ke.eigenvalues[j]));
        for i in order {
            let coefficients: Vec<f64> = (0..m)
                .map(|a| {
                    (0..kept.len())
                        .map(|j| t[(a, j)] * ke.eigenvectors[(j, i)])
                        .sum()
                })
                .collect();
            // Scale to a largest |psi| of 1: the largest on a grid with the load points, refined
            // by Newton on psi' = 0 when it lies inside a piece.
            let shape = |x: f64| -> ModeValue {
                let mut v = ZERO;
                for (a, &w) in coefficients.iter().enumerate() {
                    add_scaled(&mut v, w, residual(a, x));
                }
                v
            };
            let step = length / 256.0;
            let at = (0..=256)
                .map(|s| step * s as f64)
                .chain(points.iter().copied())
                .max_by(|&x, &y| shape(x).value.abs().total_cmp(&shape(y).value.abs()))
                .unwrap_or(0.0);
            let piece = basis
                .breaks
                .windows(2)
                .find(|w| w[0] < at && at < w[1])
                .map(|w| (w[0], w[1]));
            let mut x = at;
            if let Some((lo, hi)) = piece {
                for _ in 0..20 {
                    let v = shape(x);
                    let next = x - v.slope / v.curvature;
                    if !(lo < next && next < hi && (next - at).abs() < step) {
                        break;
                    }
                    let done = (next - x).abs() < 1e-14 * length;
                    x = next;
                    if done {
                        break;
                    }
                }
            }
            let peak = [shape(at).value, shape(x).value]
                .into_iter()
                .fold(
                    0.0,
                    |best: f64, v| if v.abs() > best.abs() { v } else { best },
                );
            let scale = 1.0 / peak;
            basis
                .weights
                .push(coefficients.iter().map(|w| w * scale).collect());
            basis.projections.push(
                (0..n)
                    .map(|p| (0..m).map(|a| coefficients[a] * scale * c[(p, a)]).sum())
                    .collect(),
            );
            basis.frequencies.push(ke.eigenvalues[i].max(0.0).sqrt());
        }
        basis
    }

    /// All modes: dynamic, then correction.
    pub(crate) fn len(&self) -> usize {
        self.dynamic + self.weights.len()
    }

    /// The number of dynamic (family) modes.
    pub(crate) fn dynamic_modes(&self) -> usize {
        self.dynamic
    }

    /// The family of the dynamic modes.
    pub(crate) fn family(&self) -> ModeFamily {
        self.family
    }

    /// Natural frequencies of the correction modes on the boom alone (rad/s), lowest first.
    pub(crate) fn correction_frequencies(&self) -> &[f64] {
        &self.frequencies
    }

    /// Mode `p` (0-based: dynamic modes first) at abscissa `x` (m).
    pub(crate) fn evaluate(&self, p: usize, x: f64) -> ModeValue {
        if p < self.dynamic {
            return self.family.evaluate(p + 1, x, self.length);
        }
        let i = p - self.dynamic;
        let mut v = ZERO;
        for (load, &w) in self.loads.iter().zip(&self.weights[i]) {
            add_scaled(&mut v, w, load.evaluate(x));
        }
        for (q, &c) in self.projections[i].iter().enumerate() {
            add_scaled(&mut v, -c, self.family.evaluate(q + 1, x, self.length));
        }
        v
    }

    /// A Gauss-Legendre rule of `order` points on each piece between load points: exact where
    /// the shapes are smooth. With no correction modes it is the plain rule on [0, l].
    pub(crate) fn quadrature(&self, order: usize) -> Vec<(f64, f64)> {
        self.breaks
            .windows(2)
            .flat_map(|w| gauss_legendre(order, w[0], w[1]))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A boom of the seed's size, in numbers that are not round.
    const L: f64 = 7.3;
    const RHO: f64 = 93.0;
    const EI: f64 = 4.1e7;

    fn moments(basis: &ModeBasis) -> (DMatrix<f64>, DMatrix<f64>) {
        let n = basis.len();
        let (mut m, mut k) = (DMatrix::zeros(n, n), DMatrix::zeros(n, n));
        for (x, w) in basis.quadrature(48) {
            let v: Vec<ModeValue> = (0..n).map(|p| basis.evaluate(p, x)).collect();
            for p in 0..n {
                for q in 0..n {
                    m[(p, q)] += RHO * w * v[p].value * v[q].value;
                    k[(p, q)] += EI * w * v[p].curvature * v[q].curvature;
                }
            }
        }
        (m, k)
    }

    #[test]
    fn a_pinned_pinned_correction_mode_is_the_residual_of_the_analytic_point_load_deflection() {
        // Simply supported beam, unit load at a (Roark, table 8.1 case 1e): the deflection is
        // P b x (l^2 - b^2 - x^2) / (6 EI l) left of the load. With no dynamic modes the single
        // correction mode is that deflection scaled to a peak of 1.
        let a = 2.1;
        let basis = ModeBasis::with_corrections(ModeFamily::PinnedPinnedSine, L, 0, &[a], RHO, EI);
        assert_eq!(basis.len(), 1);
        let b = L - a;
        let exact = |x: f64| {
            if x <= a {
                b * x * (L * L - b * b - x * x) / (6.0 * L)
            } else {
                a * (L - x) * (L * L - a * a - (L - x) * (L - x)) / (6.0 * L)
            }
        };
        // With a < l/2 the largest deflection lies on the longer side, where w' = 0 at
        // u = l - x = sqrt((l^2 - a^2) / 3).
        let xm = L - ((L * L - a * a) / 3.0).sqrt();
        let peak = exact(xm);
        for i in 0..=40 {
            let x = L * i as f64 / 40.0;
            let v = basis.evaluate(0, x).value;
            assert!((v - exact(x) / peak).abs() < 1e-12, "x = {x}: {v}");
        }
        // Its frequency is its Rayleigh quotient: EI int w''^2 / rho int w^2.
        let (m, k) = moments(&basis);
        let omega = basis.correction_frequencies()[0];
        assert!((omega * omega - k[(0, 0)] / m[(0, 0)]).abs() < 1e-9 * omega * omega);
        // Independently, from the sine series of the same deflection: w = sum c_p sin(p pi x/l)
        // with c_p ~ sin(p pi a/l) / p^4 and omega_p = p^2 omega_1, so the Rayleigh quotient is
        // omega_1^2 sum s_p^2 / p^4 / sum s_p^2 / p^8 (tail beyond p = 4000 below 1e-11).
        let omega1 = (PI_L).powi(2) * (EI / RHO).sqrt();
        let (mut num, mut den) = (0.0, 0.0);
        for p in 1..=4000 {
            let s = (p as f64 * PI_L * a).sin();
            let p4 = (p as f64).powi(4);
            num += s * s / p4;
            den += s * s / (p4 * p4);
        }
        let series = omega1 * (num / den).sqrt();
        assert!(
            (omega - series).abs() < 1e-9 * series,
            "{omega} vs {series}"
        );
    }

    const PI_L: f64 = std::f64::consts::PI / L;

    #[test]
    fn every_basis_is_mass_orthogonal_and_stiffness_diagonal() {
        for family in [ModeFamily::PinnedPinnedSine, ModeFamily::ClampedFree] {
            for dynamic in [0, 1, 2, 4] {
                let basis =
                    ModeBasis::with_corrections(family, L, dynamic, &[0.0, 1.3, 5.2, L], RHO, EI);
                let (m, k) = moments(&basis);
                let n = basis.len();
                assert!(n > dynamic, "{family:?}: corrections added");
                for p in 0..n {
                    for q in 0..n {
                        if p != q {
                            // Rounding of a sum of 48 x 5 terms of size m_pp.
                            let mo = m[(p, q)].abs() / (m[(p, p)] * m[(q, q)]).sqrt();
                            let ko = k[(p, q)].abs() / (k[(p, p)] * k[(q, q)]).sqrt();
                            assert!(mo < 1e-10, "{family:?} n = {dynamic}: M[{p},{q}] {mo}");
                            assert!(ko < 1e-8, "{family:?} n = {dynamic}: K[{p},{q}] {ko}");
                        }
                    }
                }
                for (i, w) in basis.correction_frequencies().iter().enumerate() {
                    let p = dynamic + i;
                    let rq = (k[(p, p)] / m[(p, p)]).sqrt();
                    assert!((w - rq).abs() < 1e-9 * rq, "{family:?}: {w} vs {rq}");
                }
            }
        }
    }

    #[test]
    fn the_basis_spans_the_static_deflection_under_each_attachment_load() {
        // Ritz with a basis that holds the exact solution returns it: the reduced static
        // problem K q = phi(a) under a unit load at each attachment gives the analytic
        // deflection at every attachment (Maxwell-Betti influence coefficients), to rounding.
        let points = [1.3, 5.2];
        for family in [ModeFamily::PinnedPinnedSine, ModeFamily::ClampedFree] {
            let basis = ModeBasis::with_corrections(family, L, 2, &points, RHO, EI);
            let (_, k) = moments(&basis);
            let n = basis.len();
            let support = if family == ModeFamily::ClampedFree {
                Support::Clamped
            } else {
                Support::SimplySupported
            };
            for &a in &points {
                let f = nalgebra::DVector::from_fn(n, |p, _| basis.evaluate(p, a).value);
                let q = k.clone().cholesky().unwrap().solve(&f);
                for &x in &points {
                    let v: f64 = (0..n).map(|p| q[p] * basis.evaluate(p, x).value).sum();
                    let exact = UnitLoad {
                        support,
                        at: a,
                        length: L,
                    }
                    .evaluate(x)
                    .value
                        / EI;
                    assert!(
                        (v - exact).abs() < 1e-9 * exact.abs(),
                        "{family:?} load at {a}, x = {x}: {v} vs {exact}"
                    );
                }
            }
        }
    }

    #[test]
    fn unit_load_shapes_solve_the_beam_equation_with_their_supports() {
        let h = 1e-5;
        for support in [
            Support::SimplySupported,
            Support::Clamped,
            Support::InertiaRelief,
        ] {
            let load = UnitLoad {
                support,
                at: 2.9,
                length: L,
            };
            // Slope and curvature against finite differences, away from the kink.
            for x in [0.7, 2.0, 4.4, 7.0] {
                let v = load.evaluate(x);
                let slope = (load.evaluate(x + h).value - load.evaluate(x - h).value) / (2.0 * h);
                let curv = (load.evaluate(x + h).slope - load.evaluate(x - h).slope) / (2.0 * h);
                assert!((v.slope - slope).abs() < 1e-7, "{support:?} x = {x}");
                assert!((v.curvature - curv).abs() < 1e-7, "{support:?} x = {x}");
            }
            // The shear (EI w''') jumps by the unit force at the load point.
            let shear = |x: f64| {
                (load.evaluate(x + h).curvature - load.evaluate(x - h).curvature) / (2.0 * h)
            };
            let jump = shear(2.9 + 1e-3) - shear(2.9 - 1e-3);
            // Across 2e-3 m the inertia-relief load |c0 + c1 x| <= 4 / l adds at most 1.1e-3.
            assert!((jump - 1.0).abs() < 2e-3, "{support:?}: jump {jump}");
            let (v0, vl) = (load.evaluate(0.0), load.evaluate(L));
            assert!(v0.value.abs() < 1e-15);
            match support {
                Support::SimplySupported => {
                    assert!(vl.value.abs() < 1e-12);
                    assert!(v0.curvature.abs() < 1e-15 && vl.curvature.abs() < 1e-12);
                }
                Support::Clamped => {
                    assert!(v0.slope.abs() < 1e-15 && vl.curvature.abs() < 1e-15);
                }
                Support::InertiaRelief => {
                    // Free ends: no moment at either end, none at the base by construction.
                    assert!(v0.curvature.abs() < 1e-15 && vl.curvature.abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn loads_on_supports_and_repeated_points_add_no_mode() {
        let b = ModeBasis::with_corrections(
            ModeFamily::PinnedPinnedSine,
            L,
            2,
            &[0.0, L, 3.0, 3.0],
            RHO,
            EI,
        );
        assert_eq!(b.len(), 3);
        let b = ModeBasis::with_corrections(ModeFamily::ClampedFree, L, 2, &[0.0, L], RHO, EI);
        assert_eq!(b.len(), 3, "the tip deflects in the clamped-free frame");
    }
}
