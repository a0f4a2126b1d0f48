//! Gauss-Legendre quadrature on an interval, used to integrate the kinetic energy density, the
//! gravity load and the strain energy along each boom.
//!
//! Written here rather than taken from a crate: it is a thirty-line Newton iteration on the
//! Legendre recurrence, computed once when a model is compiled, accurate to a few ulp for any
//! order, and it keeps the build free of a second linear-algebra stack (the `gauss-quad` crate
//! pulls its own nalgebra and computes nodes by an eigenvalue solve).

/// Nodes and weights of the `order`-point Gauss-Legendre rule mapped to [a, b].
///
/// Exact for polynomials of degree up to 2 order - 1.
pub fn gauss_legendre(order: usize, a: f64, b: f64) -> Vec<(f64, f64)> {
    assert!(order >= 1, "a quadrature rule needs at least one point");
    let n = order;
    let mut rule = vec![(0.0, 0.0); n];
    let half = 0.5 * (b - a);
    let mid = 0.5 * (b + a);
    for i in 0..n.div_ceil(2) {
        // Initial guess (Tricomi), then Newton on P_n.
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (p, d) = legendre_and_derivative(n, x);
            dp = d;
            let dx = p / d;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        let (_, d) = legendre_and_derivative(n, x);
        if d != 0.0 {
            dp = d;
        }
        let w = 2.0 / ((1.0 - x * x) * dp * dp);
        rule[i] = (mid - half * x, half * w);
        rule[n - 1 - i] = (mid + half * x, half * w);
    }
    rule
}

/// P_n(x) and P_n'(x) by the three-term recurrence.
fn legendre_and_derivative(n: usize, x: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, x);
    if n == 0 {
        return (1.0, 0.0);
    }
    for k in 2..=n {
        let kf = k as f64;
        let p2 = ((2.0 * kf - 1.0) * x * p1 - (kf - 1.0) * p0) / kf;
        p0 = p1;
        p1 = p2;
    }
    let nf = n as f64;
    let d = nf * (x * p1 - p0) / (x * x - 1.0);
    (p1, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrates_polynomials_of_degree_2n_minus_1_exactly() {
        for n in [1usize, 2, 5, 16, 40, 129] {
            let rule = gauss_legendre(n, 0.0, 7.5);
            for deg in [0usize, 1, 2 * n - 1] {
                let num: f64 = rule
                    .iter()
                    .map(|&(x, w)| w * (x / 7.5).powi(deg as i32))
                    .sum();
                let exact = 7.5 / (deg as f64 + 1.0);
                // Rounding only: the sum of n terms of size ~ 7.5/n loses ~ n ulp at most.
                assert!(
                    (num - exact).abs() < 1e-13 * exact.max(1.0),
                    "n = {n}, deg = {deg}: {num} vs {exact}"
                );
            }
        }
    }

    #[test]
    fn integrates_sine_products_of_the_mode_table() {
        // int_0^l sin(p pi x/l) sin(q pi x/l) dx = l/2 delta_pq, the modal mass of eq. 13's M.
        let l = 8.5;
        let rule = gauss_legendre(4 * 8 + 16, 0.0, l);
        for p in 1..=8 {
            for q in 1..=8 {
                let s: f64 = rule
                    .iter()
                    .map(|&(x, w)| {
                        w * (p as f64 * std::f64::consts::PI * x / l).sin()
                            * (q as f64 * std::f64::consts::PI * x / l).sin()
                    })
                    .sum();
                let exact = if p == q { l / 2.0 } else { 0.0 };
                assert!((s - exact).abs() < 1e-13, "p = {p}, q = {q}: {s}");
            }
        }
    }
}
