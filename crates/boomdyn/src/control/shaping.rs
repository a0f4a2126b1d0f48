//! Input shapers (impulse sequences) that cancel the residual vibration of a lightly damped
//! mode, and their residual-vibration measure.
//!
//! For a mode of natural frequency `f` (Hz) and damping ratio `z`: `w = 2 pi f` (rad/s),
//! `wd = w sqrt(1 - z^2)`, damped period `Td = 2 pi / wd` (s), `K = exp(-z pi / sqrt(1 - z^2))`.
//!
//! * ZV (Singer & Seering 1990): amplitudes `[1, K] / (1 + K)` at `[0, Td/2]`.
//! * ZVD: amplitudes `[1, 2K, K^2] / (1 + K)^2` at `[0, Td/2, Td]`.
//! * EI for a tolerance `V = 0.05`: Singhose, Seering & Singer (1997) fits in `(V, z)` (same
//!   coefficients as Klipper's `shaper_defs.py`), used for `0 <= z <= 0.3`, where they meet the
//!   EI constraints (V = Vtol at the design, zeros either side) to within 2e-3 in V:
//!   `A1 = 0.24968 + 0.24961 V + (0.80008 + 1.23328 V) z + (0.49599 + 3.17316 V) z^2`,
//!   `A3 = 0.25149 + 0.21474 V + (-0.83249 + 1.41498 V) z + (0.85181 - 4.90094 V) z^2`,
//!   `A2 = 1 - A1 - A3`,
//!   `t2 = (0.4999 + (0.46159 + 8.57843 V) V z + (4.26169 - 108.644 V) V z^2 +
//!   (1.75601 + 336.989 V) V z^3) Td`, `t3 = Td`.
//!   At `z = 0` they give `[(1+V)/4, (1-V)/2, (1+V)/4]` at `[0, T/2, T]` to within 6.1e-4; that
//!   exact undamped EI has `V(w) = |(1-V)/2 + (1+V)/2 cos(w T / 2)|`: exactly `V` at the design
//!   frequency (a hump, zero slope) and zero at the two frequencies around it.
//! * Residual vibration (vibration left after the last impulse `tN`, relative to one unit
//!   impulse): `V = exp(-z w tN) sqrt(C^2 + S^2)`, `C = sum A_i e^{z w t_i} cos(wd t_i)`,
//!   `S = sum A_i e^{z w t_i} sin(wd t_i)`.
//! * Convolution of shapers `(A_i, t_i)`, `(B_j, s_j)`: impulses `A_i B_j` at `t_i + s_j`.

use std::f64::consts::PI;

/// Singhose's EI fits (module doc) at `EI_VIBRATION_TOLERANCE`: amplitudes and `t2 / Td`.
fn ei_fit(z: f64) -> ([f64; 3], f64) {
    let (v, z2) = (EI_VIBRATION_TOLERANCE, z * z);
    let a1 = 0.24968 + 0.24961 * v + (0.80008 + 1.23328 * v) * z + (0.49599 + 3.17316 * v) * z2;
    let a3 = 0.25149 + 0.21474 * v + (-0.83249 + 1.41498 * v) * z + (0.85181 - 4.90094 * v) * z2;
    let dt = (0.46159 + 8.57843 * v) + (4.26169 - 108.644 * v) * z + (1.75601 + 336.989 * v) * z2;
    ([a1, 1.0 - a1 - a3, a3], 0.4999 + dt * v * z)
}

/// Vibration tolerance of the EI shaper (ratio): 5 % residual vibration allowed at the hump.
pub const EI_VIBRATION_TOLERANCE: f64 = 0.05;

/// Largest damping ratio covered by the EI curve fits; above it they degrade (at z = 0.7 they
/// give a negative amplitude and V > 6 %), so [`Shaper::new`] refuses it.
pub const EI_MAX_DAMPING_RATIO: f64 = 0.3;

/// Impulse times closer than this fraction of the total duration are merged by
/// [`Shaper::convolve`]: far above the round-off of a sum of two times, far below any
/// meaningful spacing.
const MERGE_RELATIVE: f64 = 1e-9;

/// Which classic shaper to build.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShaperKind {
    /// Zero Vibration: 2 impulses over Td/2; cancels the mode exactly, sensitive to errors.
    Zv,
    /// Zero Vibration and Derivative: 3 impulses over Td; flat (zero slope) at the design.
    Zvd,
    /// Extra-Insensitive (5 % tolerance): 3 impulses over Td; widest band with V <= 5 %.
    Ei,
}

/// A sequence of impulses (amplitudes sum to 1, times ascending from 0, s).
#[derive(Debug, Clone, PartialEq)]
pub struct Shaper {
    /// Impulse amplitudes (dimensionless), summing to 1 so the shaped move keeps its length.
    pub amplitudes: Vec<f64>,
    /// Impulse times (s), ascending, the first one 0.
    pub times: Vec<f64>,
}

/// Why no shaper can be made for a mode.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ShaperError {
    /// The frequency is not finite and positive.
    #[error("frequency = {} Hz must be finite and > 0", crate::model::Short(*value))]
    Frequency {
        /// The value given (Hz).
        value: f64,
    },
    /// The damping ratio is not in [0, 1).
    #[error("damping_ratio = {} must be in [0, 1)", crate::model::Short(*value))]
    DampingRatio {
        /// The value given.
        value: f64,
    },
    /// The damping ratio is beyond the range of the EI shaper's curve fit.
    #[error(
        "damping_ratio = {value} is outside the EI curve-fit range [0, {EI_MAX_DAMPING_RATIO}]"
    )]
    OutsideEiFit {
        /// The value given.
        value: f64,
    },
}

impl Shaper {
    /// Shaper of `kind` for a mode of natural frequency `frequency` (Hz, > 0) and damping ratio
    /// `damping_ratio` (0 <= zeta < 1; EI: <= [`EI_MAX_DAMPING_RATIO`]), per the module formulas.
    /// The error names a bad frequency or damping ratio with its value.
    pub fn new(
        kind: ShaperKind,
        frequency: f64,
        damping_ratio: f64,
    ) -> Result<Shaper, ShaperError> {
        let z = damping_ratio;
        if !(frequency > 0.0 && frequency.is_finite()) {
            return Err(ShaperError::Frequency { value: frequency });
        }
        if !(0.0..1.0).contains(&z) {
            return Err(ShaperError::DampingRatio { value: z });
        }
        let df = (1.0 - z * z).sqrt();
        let k = (-z * PI / df).exp();
        let td = 1.0 / (frequency * df);
        let (amplitudes, times) = match kind {
            ShaperKind::Zv => (vec![1.0 / (1.0 + k), k / (1.0 + k)], vec![0.0, td / 2.0]),
            ShaperKind::Zvd => {
                let n = (1.0 + k) * (1.0 + k);
                let amplitudes = vec![1.0 / n, 2.0 * k / n, k * k / n];
                (amplitudes, vec![0.0, td / 2.0, td])
            }
            ShaperKind::Ei => {
                if z > EI_MAX_DAMPING_RATIO {
                    return Err(ShaperError::OutsideEiFit { value: z });
                }
                let (a, t2) = ei_fit(z);
                (a.to_vec(), vec![0.0, t2 * td, td])
            }
        };
        Ok(Shaper { amplitudes, times })
    }

    /// Convolution of two shapers (for two modes): all pairwise products, times summed, merged
    /// and sorted. Cancels every mode either factor cancels; durations add.
    pub fn convolve(&self, other: &Shaper) -> Shaper {
        let mut pairs: Vec<(f64, f64)> = Vec::new();
        for (a, t) in self.amplitudes.iter().zip(&self.times) {
            for (b, s) in other.amplitudes.iter().zip(&other.times) {
                pairs.push((t + s, a * b));
            }
        }
        pairs.sort_by(|x, y| x.0.total_cmp(&y.0));
        let tol = MERGE_RELATIVE * pairs.last().map_or(0.0, |p| p.0.abs());
        let (mut amplitudes, mut times): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
        for (t, a) in pairs {
            match (times.last(), amplitudes.last_mut()) {
                (Some(&last), Some(sum)) if t - last <= tol => *sum += a,
                _ => {
                    times.push(t);
                    amplitudes.push(a);
                }
            }
        }
        Shaper { amplitudes, times }
    }

    /// Time of the last impulse (s): how much longer the shaped motion takes.
    pub fn duration(&self) -> f64 {
        self.times.last().copied().unwrap_or(0.0)
    }

    /// Residual vibration ratio V(f, zeta) of this shaper for a mode (Hz, ratio): the amplitude of
    /// vibration left after the impulses relative to a single unit impulse,
    /// V = exp(-zeta w tN) sqrt( (sum A_i e^{zeta w t_i} cos(wd t_i))^2 + (sum A_i e^{zeta w t_i} sin(wd t_i))^2 ).
    /// Expects frequency > 0 and 0 <= zeta < 1 (NaN otherwise).
    #[cfg(test)]
    pub fn residual_vibration(&self, frequency: f64, damping_ratio: f64) -> f64 {
        let w = 2.0 * PI * frequency;
        let wd = w * (1.0 - damping_ratio * damping_ratio).sqrt();
        let tn = self.duration();
        let (mut c, mut s) = (0.0, 0.0);
        for (a, t) in self.amplitudes.iter().zip(&self.times) {
            // exp(-z w tN) folded into each term: decays instead of overflowing for long shapers.
            let e = a * (-damping_ratio * w * (tn - t)).exp();
            c += e * (wd * t).cos();
            s += e * (wd * t).sin();
        }
        c.hypot(s)
    }

    /// Apply to a signal: sum_i A_i f(t - t_i), where f is constant before 0 (callers pass a
    /// closure returning e.g. value, rate, second rate); components are shaped independently.
    pub fn apply<F: Fn(f64) -> [f64; 3]>(&self, t: f64, f: F) -> [f64; 3] {
        let mut out = [0.0; 3];
        for (a, ti) in self.amplitudes.iter().zip(&self.times) {
            let y = f(t - ti);
            for (o, yk) in out.iter_mut().zip(y) {
                *o += a * yk;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KINDS: [ShaperKind; 3] = [ShaperKind::Zv, ShaperKind::Zvd, ShaperKind::Ei];

    fn sh(kind: ShaperKind, f: f64, z: f64) -> Shaper {
        Shaper::new(kind, f, z).unwrap()
    }

    /// (min, max) of V over 1001 frequencies `f * [a, b]`.
    fn v_range(sh: &Shaper, f: f64, z: f64, a: f64, b: f64) -> (f64, f64) {
        let v = (0..=1000).map(|i| sh.residual_vibration(f * (a + (b - a) * i as f64 / 1e3), z));
        v.fold((f64::INFINITY, 0.0), |(lo, hi), x| (lo.min(x), hi.max(x)))
    }

    /// Independent time-domain check: superpose the closed-form impulse responses
    /// h(t) = e^{-s t} sin(wd t) / wd of the mode, read the free-vibration amplitude after the
    /// last impulse, and divide by that of a unit impulse applied at tN.
    fn residual_time_domain(sh: &Shaper, f: f64, z: f64) -> f64 {
        let w = 2.0 * PI * f;
        let (sig, wd) = (z * w, w * (1.0 - z * z).sqrt());
        let t = sh.duration() + 0.37 / f; // any time after the last impulse
        let (mut x, mut xd) = (0.0, 0.0);
        for (a, ti) in sh.amplitudes.iter().zip(&sh.times) {
            let u = t - ti;
            let e = (-sig * u).exp();
            x += a * e * (wd * u).sin() / wd;
            xd += a * e * ((wd * u).cos() - sig * (wd * u).sin() / wd);
        }
        let envelope = x.hypot((xd + sig * x) / wd);
        envelope / ((-sig * (t - sh.duration())).exp() / wd)
    }

    /// Width (in units of the design frequency) of the contiguous band around it where
    /// V <= `threshold`, scanned on [0.5, 1.5] with step 1e-4.
    fn band_width(sh: &Shaper, f: f64, z: f64, threshold: f64) -> f64 {
        let ok = |i: i32| sh.residual_vibration(f * (1.0 + i as f64 * 1e-4), z) <= threshold;
        assert!(ok(0), "design point above threshold");
        let lo = (1..=5000).take_while(|&i| ok(-i)).count();
        let hi = (1..=5000).take_while(|&i| ok(i)).count();
        (lo + hi) as f64 * 1e-4
    }

    #[test]
    fn amplitudes_sum_to_one_and_times_ascend() {
        for kind in KINDS {
            for z in [0.0, 0.05, 0.2, 0.3] {
                let sh = sh(kind, 1.7, z);
                let sum: f64 = sh.amplitudes.iter().sum();
                assert!((sum - 1.0).abs() < 1e-12, "{kind:?} {z}: {sum}"); // 3 terms: round-off
                assert!(sh.times[0] == 0.0 && sh.times.windows(2).all(|p| p[0] < p[1]));
                assert!(sh.amplitudes.iter().all(|&a| a > 0.0), "{kind:?} {z}");
                let td = 1.0 / (1.7 * (1.0 - z * z).sqrt());
                let expect = if kind == ShaperKind::Zv { td / 2.0 } else { td };
                assert!((sh.duration() - expect).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn residual_formula_matches_time_domain_response() {
        let (amplitudes, times) = (vec![1.0], vec![0.0]);
        let single = Shaper { amplitudes, times };
        // A unit impulse leaves V = 1 by definition; 1e-12 is round-off of a few trig calls.
        assert!((single.residual_vibration(2.3, 0.1) - 1.0).abs() < 1e-12);
        for kind in KINDS {
            let sh = sh(kind, 1.3, 0.05);
            for (f, z) in [(1.3, 0.05), (1.0, 0.0), (1.9, 0.2), (0.6, 0.02)] {
                let (a, b) = (sh.residual_vibration(f, z), residual_time_domain(&sh, f, z));
                // Two different O(1) round-off paths (a few trig/exp calls each): 1e-12.
                assert!((a - b).abs() < 1e-12, "{kind:?} at {f} Hz, {z}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn zv_and_zvd_cancel_the_design_mode() {
        for kind in [ShaperKind::Zv, ShaperKind::Zvd] {
            for z in [0.0, 0.05] {
                let sh = sh(kind, 2.0, z);
                // Exact cancellation in exact arithmetic; what remains is round-off of O(1) terms.
                assert!(sh.residual_vibration(2.0, z) < 1e-12, "{kind:?} {z}");
                // ... and not elsewhere (so the test can fail): 20 % off gives > 5 %.
                assert!(sh.residual_vibration(2.4, z) > 0.05);
            }
        }
    }

    #[test]
    fn zvd_has_zero_slope_at_design_frequency() {
        // V >= 0 with a zero at the design, so the one-sided quotient (V(f(1+e)) - V(f)) / e
        // tends to |dV/dr|: ~pi/2 for ZV (simple zero), ~(pi^2/4) e -> 0 for ZVD (double zero).
        for z in [0.0, 0.05] {
            let zv = sh(ShaperKind::Zv, 2.0, z);
            let zvd = sh(ShaperKind::Zvd, 2.0, z);
            let slope = |sh: &Shaper, e: f64| {
                (sh.residual_vibration(2.0 * (1.0 + e), z) - sh.residual_vibration(2.0, z)) / e
            };
            let (s1, s2) = (slope(&zvd, 1e-4), slope(&zvd, 5e-5));
            assert!(s1 < 1e-3, "ZVD slope {s1}"); // pi^2/4 * 1e-4 = 2.5e-4, damping adds little
                                                  // Halving the step halves the quotient: it is O(e), i.e. dV/dw = 0 (10 % slack for
                                                  // the next-order term).
            assert!((s1 / s2 - 2.0).abs() < 0.2, "ratio {}", s1 / s2);
            assert!(slope(&zv, 1e-4) > 1.0, "ZV slope should be ~pi/2");
        }
    }

    #[test]
    fn ei_at_zero_damping_is_the_closed_form_ei() {
        let (v, f) = (EI_VIBRATION_TOLERANCE, 1.0);
        let amplitudes = vec![(1.0 + v) / 4.0, (1.0 - v) / 2.0, (1.0 + v) / 4.0];
        let exact = Shaper {
            amplitudes,
            times: vec![0.0, 0.5, 1.0],
        };
        let fit = sh(ShaperKind::Ei, f, 0.0);
        // Fit vs closed form: the published 5-digit fits miss by 3.4e-4 (A1), 2.7e-4 (A3), hence
        // 6.1e-4 (A2 = 1 - A1 - A3), and 1e-4 T (t2); bounds set just above those.
        let da = [0, 1, 2].map(|i| (fit.amplitudes[i] - exact.amplitudes[i]).abs());
        assert!(da[0] < 4e-4 && da[1] < 7e-4 && da[2] < 4e-4, "{da:?}");
        let dt2 = (fit.times[1] - 0.5).abs();
        assert!(dt2 < 1.1e-4 && (fit.times[2] - 1.0).abs() < 1e-15);
        for i in 0..=100 {
            let r = 0.5 + i as f64 / 100.0;
            // Analytic residual of the closed-form undamped EI (round-off only: 1e-12) ...
            let analytic = ((1.0 - v) / 2.0 + (1.0 + v) / 2.0 * (PI * r).cos()).abs();
            assert!((exact.residual_vibration(r * f, 0.0) - analytic).abs() < 1e-12);
            // ... and the fit within the triangle-inequality bound of its deviations:
            // |dZ| <= sum |dA_i| + A2 * w * |dt2|.
            let bound = da.iter().sum::<f64>() + fit.amplitudes[1] * 2.0 * PI * r * f * dt2;
            let got = fit.residual_vibration(r * f, 0.0);
            assert!((got - analytic).abs() <= bound + 1e-12, "r = {r}: {got}");
        }
        // So the EI leaves exactly V_tol at its design frequency (a hump, not a zero).
        assert!((exact.residual_vibration(f, 0.0) - v).abs() < 1e-12);
    }

    #[test]
    fn ei_damped_design_point_and_insensitivity() {
        // The fits reproduce the EI constraints to within 2.0e-3 in V over 0 <= z <= 0.3 (worst at
        // z = 0.3, V = 0.0480; checked on a dense grid while writing this); 3e-3 adds margin.
        let (fit_tol, vt, f) = (3e-3, EI_VIBRATION_TOLERANCE, 3.0);
        for z in [0.0, 0.02, 0.05, 0.1, 0.2, 0.3] {
            let ei = sh(ShaperKind::Ei, f, z);
            let vd = ei.residual_vibration(f, z);
            assert!((vd - vt).abs() < fit_tol, "z = {z}: V = {vd}");
            // The hump: V stays at or below V_tol (+ fit accuracy) within +-10 %, and dips to
            // ~0 on both sides (the two zero-vibration frequencies).
            let hump = v_range(&ei, f, z, 0.9, 1.1).1;
            assert!(hump <= vt + fit_tol, "z = {z}: hump {hump}");
            for (a, b) in [(0.7, 0.95), (1.05, 1.3)] {
                let dip = v_range(&ei, f, z, a, b).0;
                assert!(dip < fit_tol, "z = {z}: no zero in [{a}, {b}], min {dip}");
            }
            // Insensitivity: EI's band with V <= 5 % is ~1.35x ZVD's (0.40 vs 0.29 undamped).
            let zvd = sh(ShaperKind::Zvd, f, z);
            let th = vt + fit_tol;
            let (we, wz) = (band_width(&ei, f, z, th), band_width(&zvd, f, z, th));
            assert!(we > 1.25 * wz, "z = {z}: EI band {we} vs ZVD {wz}");
        }
    }

    #[test]
    fn convolution_cancels_both_modes() {
        let (f1, f2, z) = (1.1, 3.7, 0.04);
        let a = sh(ShaperKind::Zv, f1, z);
        let b = sh(ShaperKind::Zv, f2, z);
        let c = a.convolve(&b);
        assert!(c.amplitudes.len() == 4 && (c.amplitudes.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(c.times.windows(2).all(|p| p[0] < p[1]) && c.times[0] == 0.0);
        assert!((c.duration() - a.duration() - b.duration()).abs() < 1e-12);
        for f in [f1, f2] {
            assert!(c.residual_vibration(f, z) < 1e-12, "mode {f} Hz left");
        }
        // Merging: ZV * ZV of the same mode is ZVD (the 2K middle impulse is two merged ones).
        let zvd = sh(ShaperKind::Zvd, f1, z);
        let sq = a.convolve(&a);
        assert_eq!(sq.times.len(), 3);
        for i in 0..3 {
            assert!((sq.amplitudes[i] - zvd.amplitudes[i]).abs() < 1e-15);
            assert!((sq.times[i] - zvd.times[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn apply_to_a_step_gives_a_staircase() {
        let sh = sh(ShaperKind::Zvd, 2.0, 0.05);
        let step = |t: f64| [if t >= 0.0 { 1.0 } else { 0.0 }, 0.0, 0.0];
        assert_eq!(sh.apply(-0.01, step), [0.0; 3]);
        let mut level = 0.0;
        for (i, &ti) in sh.times.iter().enumerate() {
            level += sh.amplitudes[i];
            let next = sh.times.get(i + 1).copied().unwrap_or(ti + 1.0);
            for t in [ti + 1e-9, (ti + next) / 2.0, next - 1e-9] {
                let y = sh.apply(t, step);
                assert!((y[0] - level).abs() < 1e-15 && y[1] == 0.0, "{t}: {y:?}");
            }
        }
        assert!((level - 1.0).abs() < 1e-12);
        // Linearity on all three components: a ramp keeps its slope, delayed by sum A_i t_i.
        let delay: f64 = (0..3).map(|i| sh.amplitudes[i] * sh.times[i]).sum();
        let y = sh.apply(2.0, |t| [t.max(0.0), t.signum().max(0.0), 0.0]);
        assert!((y[0] - (2.0 - delay)).abs() < 1e-12 && (y[1] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn bad_parameters_are_refused() {
        for kind in KINDS {
            for f in [0.0, -1.0, f64::NAN, f64::INFINITY] {
                let e = Shaper::new(kind, f, 0.05).expect_err("bad frequency");
                assert!(matches!(e, ShaperError::Frequency { .. }));
                let e = e.to_string();
                assert!(e.contains("frequency") && e.contains(&f.to_string()));
            }
            for z in [1.0, 1.5, -0.01, f64::NAN] {
                let e = Shaper::new(kind, 2.0, z).expect_err("bad damping");
                assert!(matches!(e, ShaperError::DampingRatio { .. }));
                let e = e.to_string();
                assert!(e.contains("damping_ratio") && e.contains(&z.to_string()));
            }
        }
        let e = Shaper::new(ShaperKind::Ei, 2.0, 0.31).expect_err("outside EI fit");
        assert!(
            matches!(e, ShaperError::OutsideEiFit { value: 0.31 }),
            "{e}"
        );
        assert!(e.to_string().contains("0.31"), "{e}");
        assert!(Shaper::new(ShaperKind::Zvd, 2.0, 0.9).is_ok());
    }
}
