//! Normalized point-to-point motion profiles `s(tau)` on `tau in [0, 1]`, with `s(0) = 0`,
//! `s(1) = 1`, and helpers to scale them to a real move.
//!
//! Formulas implemented (primes are derivatives with respect to `tau`):
//!
//! * Quintic: `s = 10 tau^3 - 15 tau^4 + 6 tau^5`, `s' = 30 tau^2 (1 - tau)^2`,
//!   `s'' = 60 tau (1 - tau) (1 - 2 tau)`, `s''' = 60 - 360 tau + 360 tau^2`.
//!   Peaks: `|s'| = 15/8` at `tau = 1/2`, `|s''| = 10/sqrt(3)` at `tau = 1/2 -+ 1/(2 sqrt 3)`,
//!   `|s'''| = 60` at both ends.
//! * Trapezoidal (7-phase S-curve), with `ta = acceleration_time`, `tj = jerk_time`:
//!   peak velocity `v = 1/(1 - ta)`, peak acceleration `A = v/(ta - tj)`, jerk `J = A/tj`.
//!   Acceleration phase: jerk `+J` on `[0, tj]`, constant `A` on `[tj, ta - tj]`, jerk `-J` on
//!   `[ta - tj, ta]`; it covers `v ta / 2` by point symmetry of its velocity ramp. Cruise at `v`
//!   on `[ta, 1 - ta]`. Deceleration mirrored: `s(tau) = 1 - s(1 - tau)`, so
//!   `s'(tau) = s'(1 - tau)` and `s''(tau) = -s''(1 - tau)`.
//! * Scaling to a move of amplitude `h` over duration `T` (s) starting at `t0` (s):
//!   `x(t) = h s(tau)`, `x' = h s'/T`, `x'' = h s''/T^2` with `tau = (t - t0)/T`.

/// Shape of a normalized rest-to-rest motion profile: `"quintic"` or
/// `{ trapezoidal = { acceleration_time = 0.25, jerk_time = 0.1 } }` in a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// s = 10 tau^3 - 15 tau^4 + 6 tau^5: zero velocity and acceleration at both ends.
    #[default]
    Quintic,
    /// Trapezoidal velocity with limited jerk (7-phase S-curve), symmetric: each of the
    /// acceleration and deceleration phases lasts `acceleration_time` (fraction of the duration,
    /// 0 < acceleration_time <= 0.5), and inside it the acceleration ramps up and down
    /// linearly over `jerk_time` each (0 < jerk_time <= acceleration_time / 2).
    Trapezoidal {
        /// Duration of the acceleration (and of the deceleration) phase, fraction of the move.
        acceleration_time: f64,
        /// Duration of each linear acceleration ramp, fraction of the move.
        jerk_time: f64,
    },
}

/// Position, velocity, acceleration of the normalized profile (or of a scaled move, in the
/// move's unit, unit/s and unit/s^2).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ProfileSample {
    /// s (normalized) or value (move unit).
    pub position: f64,
    /// ds/dtau (normalized) or rate (unit/s).
    pub velocity: f64,
    /// d2s/dtau2 (normalized) or second rate (unit/s^2).
    pub acceleration: f64,
}

/// Build a sample from `(s, s', s'')`.
fn pva(position: f64, velocity: f64, acceleration: f64) -> ProfileSample {
    ProfileSample {
        position,
        velocity,
        acceleration,
    }
}

/// S-curve constants `(v, A, J)`: peak velocity, peak acceleration and jerk (normalized).
fn s_curve_constants(ta: f64, tj: f64) -> (f64, f64, f64) {
    let v = 1.0 / (1.0 - ta);
    let a = v / (ta - tj);
    (v, a, a / tj)
}

/// First half of the S-curve (`tau <= 1/2`): acceleration phase then cruise.
fn s_curve_first_half(ta: f64, tj: f64, tau: f64) -> ProfileSample {
    let (v, a, j) = s_curve_constants(ta, tj);
    let (v1, s1) = (a * tj / 2.0, a * tj * tj / 6.0); // state at the end of the jerk-up ramp
    let u2 = ta - 2.0 * tj; // length of the constant-acceleration phase
    let (v2, s2) = (v1 + a * u2, s1 + v1 * u2 + a * u2 * u2 / 2.0);
    if tau < tj {
        pva(j * tau.powi(3) / 6.0, j * tau * tau / 2.0, j * tau)
    } else if tau < ta - tj {
        let u = tau - tj;
        pva(s1 + v1 * u + a * u * u / 2.0, v1 + a * u, a)
    } else if tau < ta {
        let u = tau - (ta - tj);
        let s = s2 + v2 * u + a * u * u / 2.0 - j * u.powi(3) / 6.0;
        pva(s, v2 + a * u - j * u * u / 2.0, a - j * u)
    } else {
        pva(v * ta / 2.0 + v * (tau - ta), v, 0.0)
    }
}

/// A profile parameter out of its range.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ProfileError {
    /// The acceleration phase is not in (0, 0.5] of the move.
    #[error("acceleration_time = {} is outside the allowed range (0, 0.5]", crate::model::Short(*value))]
    AccelerationTime {
        /// The value given (fraction of the move).
        value: f64,
    },
    /// The jerk phase is not in (0, acceleration_time / 2].
    #[error("jerk_time = {} is outside the allowed range (0, acceleration_time/2 = {max}]", crate::model::Short(*value))]
    JerkTime {
        /// The value given (fraction of the move).
        value: f64,
        /// Half the acceleration time.
        max: f64,
    },
}

impl Profile {
    /// `(acceleration_time, jerk_time)` of an S-curve, `None` for the quintic.
    fn s_curve_params(&self) -> Option<(f64, f64)> {
        match *self {
            Profile::Quintic => None,
            Profile::Trapezoidal {
                acceleration_time: ta,
                jerk_time: tj,
            } => Some((ta, tj)),
        }
    }

    /// Check parameters; the error names the parameter, the value and the allowed range.
    pub fn validate(&self) -> Result<(), ProfileError> {
        let Some((ta, tj)) = self.s_curve_params() else {
            return Ok(());
        };
        // Written as negated ranges so that NaN is refused too.
        if !(ta > 0.0 && ta <= 0.5) {
            return Err(ProfileError::AccelerationTime { value: ta });
        }
        if !(tj > 0.0 && tj <= ta / 2.0) {
            return Err(ProfileError::JerkTime {
                value: tj,
                max: ta / 2.0,
            });
        }
        Ok(())
    }

    /// s, ds/dtau, d2s/dtau2 at tau (clamped to `[0, 1]`: constant 0 before, 1 after, with zero
    /// rates). Parameters are assumed valid (see [`Profile::validate`]).
    pub fn sample(&self, tau: f64) -> ProfileSample {
        if tau <= 0.0 {
            return ProfileSample::default();
        }
        if tau >= 1.0 {
            return pva(1.0, 0.0, 0.0);
        }
        match self.s_curve_params() {
            None => pva(
                tau.powi(3) * (10.0 - 15.0 * tau + 6.0 * tau * tau),
                30.0 * tau * tau * (1.0 - tau).powi(2),
                60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau),
            ),
            Some((ta, tj)) if tau <= 0.5 => s_curve_first_half(ta, tj, tau),
            Some((ta, tj)) => {
                let m = s_curve_first_half(ta, tj, 1.0 - tau);
                pva(1.0 - m.position, m.velocity, -m.acceleration)
            }
        }
    }

    /// Peak |ds/dtau| and peak |d2s/dtau2| and peak |d3s/dtau3| (closed form), to size a move
    /// against velocity, acceleration and jerk limits.
    pub fn peaks(&self) -> (f64, f64, f64) {
        let quintic = (15.0 / 8.0, 10.0 / 3.0_f64.sqrt(), 60.0);
        self.s_curve_params()
            .map_or(quintic, |(ta, tj)| s_curve_constants(ta, tj))
    }
}

/// A move of `amplitude` (any unit) over `duration` (s) starting at `start` (s):
/// returns (value, rate, second rate) = amplitude * (s, s'/T, s''/T^2) at time t.
/// A `duration` that is not > 0 gives a step of `amplitude` at `start` with zero rates.
pub fn scaled(
    profile: &Profile,
    start: f64,
    duration: f64,
    amplitude: f64,
    t: f64,
) -> ProfileSample {
    if duration.is_nan() || duration <= 0.0 {
        return pva(if t >= start { amplitude } else { 0.0 }, 0.0, 0.0);
    }
    let p = profile.sample((t - start) / duration);
    let (h, d) = (amplitude, duration);
    pva(
        h * p.position,
        h * p.velocity / d,
        h * p.acceleration / (d * d),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trap(acceleration_time: f64, jerk_time: f64) -> Profile {
        Profile::Trapezoidal {
            acceleration_time,
            jerk_time,
        }
    }

    // Generic, no cruise (ta = 0.5), no constant-acceleration phase (tj = ta/2), both, tiny tj.
    const TA: [f64; 5] = [0.3, 0.5, 0.2, 0.5, 0.25];
    const TJ: [f64; 5] = [0.1, 0.1, 0.1, 0.25, 0.01];

    fn all_profiles() -> Vec<Profile> {
        let mut v: Vec<Profile> = (0..5).map(|i| trap(TA[i], TJ[i])).collect();
        v.push(Profile::Quintic);
        v
    }

    #[test]
    fn endpoints_and_clamping() {
        for p in all_profiles() {
            p.validate().unwrap();
            // A few dozen flops on O(1) numbers: round-off is ~1e-15, 1e-12 leaves margin.
            let end = p.sample(1.0 - 1e-15).position;
            assert!((end - 1.0).abs() < 1e-12, "{p:?}: s(1) = {end}");
            assert!(p.sample(1e-15).position.abs() < 1e-12);
            // Exact mid-point by point symmetry s(1/2) = 1/2.
            assert!((p.sample(0.5).position - 0.5).abs() < 1e-12, "{p:?}");
            assert_eq!(
                [p.sample(-0.3), p.sample(1.7)],
                [pva(0.0, 0.0, 0.0), pva(1.0, 0.0, 0.0)]
            );
        }
    }

    #[test]
    fn s_curve_continuity_at_phase_boundaries() {
        for (ta, tj) in TA.into_iter().zip(TJ) {
            let p = trap(ta, tj);
            let (v, a, j) = p.peaks();
            let d = 1e-9;
            for b in [
                0.0,
                tj,
                ta - tj,
                ta,
                0.5,
                1.0 - ta,
                1.0 - ta + tj,
                1.0 - tj,
                1.0,
            ] {
                let (l, r) = (p.sample(b - d), p.sample(b + d));
                // Across 2d each quantity can change at most 2d times the bound on its
                // derivative (v, A, J); 1e-12 covers round-off. A jump of any real size fails.
                let ds = (l.position - r.position).abs();
                let dv = (l.velocity - r.velocity).abs();
                let da = (l.acceleration - r.acceleration).abs();
                assert!(ds <= 2.0 * d * v + 1e-12, "{p:?} s jumps {ds} at {b}");
                assert!(dv <= 2.0 * d * a + 1e-12, "{p:?} s' jumps {dv} at {b}");
                assert!(da <= 2.0 * d * j + 1e-12, "{p:?} s'' jumps {da} at {b}");
            }
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let h = 1e-4;
        for p in all_profiles() {
            let (_, _, j) = p.peaks();
            for i in 1..1000 {
                let tau = i as f64 / 1000.0;
                let (m, c, pl) = (p.sample(tau - h), p.sample(tau), p.sample(tau + h));
                let e1 = ((pl.position - m.position) / (2.0 * h) - c.velocity).abs();
                let d2 = (pl.position - 2.0 * c.position + m.position) / (h * h);
                let e2 = (d2 - c.acceleration).abs();
                // s'' is Lipschitz with constant J = peak |s'''|, so the central difference errors
                // are at most J h^2 / 6 (first) and J h / 3 (second); round-off adds ~eps/h and
                // 4 eps/h^2 (< 1e-7).
                assert!(e1 <= j * h * h / 6.0 + 1e-10, "{p:?} s' at {tau}: {e1}");
                assert!(e2 <= j * h / 3.0 + 1e-7, "{p:?} s'' at {tau}: {e2}");
            }
        }
    }

    #[test]
    fn quintic_closed_form() {
        for i in 0..=20 {
            let t = i as f64 / 20.0;
            let s = Profile::Quintic.sample(t);
            // Independent expansions of the polynomial and of its derivatives; terms up to 60 in
            // magnitude cancel, so allow ~100 ulp of 60.
            let pos = 10.0 * t.powi(3) - 15.0 * t.powi(4) + 6.0 * t.powi(5);
            let vel = 30.0 * t.powi(2) - 60.0 * t.powi(3) + 30.0 * t.powi(4);
            let acc = 60.0 * t - 180.0 * t.powi(2) + 120.0 * t.powi(3);
            assert!((s.position - pos).abs() < 1e-12);
            assert!((s.velocity - vel).abs() < 1e-12);
            assert!((s.acceleration - acc).abs() < 1e-12);
        }
    }

    #[test]
    fn velocity_integrates_to_one() {
        // Composite Simpson of s' over [0, 1] against the closed-form integral s(1) - s(0) = 1.
        // s' is piecewise polynomial of degree <= 4 with C1 joints: truncation is ~1e-16 overall;
        // 1e-10 covers round-off of 1e5 additions.
        let n = 100_000;
        let h = 1.0 / n as f64;
        for p in all_profiles() {
            let mut sum = p.sample(0.0).velocity + p.sample(1.0).velocity;
            for i in 1..n {
                sum += (2 + 2 * (i % 2)) as f64 * p.sample(i as f64 * h).velocity;
            }
            assert!((sum * h / 3.0 - 1.0).abs() < 1e-10, "{p:?}");
        }
    }

    #[test]
    fn peaks_match_dense_scan() {
        let n = 200_000;
        let h = 1.0 / n as f64;
        for p in all_profiles() {
            let (pv, pa, pj) = p.peaks();
            let (mut mv, mut ma, mut mj) = (0.0_f64, 0.0_f64, 0.0_f64);
            let mut prev = p.sample(0.0);
            for i in 1..=n {
                let s = p.sample(i as f64 * h);
                mv = mv.max(s.velocity.abs());
                ma = ma.max(s.acceleration.abs());
                mj = mj.max(((s.acceleration - prev.acceleration) / h).abs());
                prev = s;
            }
            // A grid point lies within h/2 of each peak, so the scan misses a peak by at most
            // h/2 times the slope there (<= peak of the next derivative). It never exceeds it.
            assert!(
                mv <= pv + 1e-12 && mv >= pv - pa * h,
                "{p:?} v {mv} vs {pv}"
            );
            assert!(
                ma <= pa + 1e-12 && ma >= pa - pj * h,
                "{p:?} a {ma} vs {pa}"
            );
            // The difference quotient of s'' over a step is the mean jerk over it: exactly J
            // inside an S-curve ramp (1e-6 relative covers round-off of O(A) differences / h),
            // within 360 h (|s''''| <= 360) for the quintic.
            let tol_j = pj * 1e-6 + 360.0 * h;
            assert!((mj - pj).abs() <= tol_j, "{p:?} j {mj} vs {pj}");
        }
    }

    #[test]
    fn scaled_move() {
        let p = trap(0.3, 0.1);
        let (t0, dur, amp) = (2.0, 4.0, -0.7);
        let x = |t: f64| scaled(&p, t0, dur, amp, t);
        assert_eq!(x(1.0).position, 0.0);
        assert!((x(6.0 - 1e-12).position - amp).abs() < 1e-12);
        assert_eq!(x(7.0).position, amp);
        let h = 1e-5;
        for i in 1..100 {
            let t = t0 + dur * i as f64 / 100.0;
            let (m, c, pl) = (x(t - h), x(t), x(t + h));
            // Truncation ~ |amp| J / T^3 h^2 (< 1e-10) for the rate, ~|amp| J / T^3 h for the
            // second rate (< 1e-5); round-off eps/h ~ 1e-11 and 4 eps/h^2 ~ 1e-5.
            assert!(((pl.position - m.position) / (2.0 * h) - c.velocity).abs() < 1e-8);
            let d2 = (pl.position - 2.0 * c.position + m.position) / (h * h);
            assert!((d2 - c.acceleration).abs() < 1e-4);
        }
        // Degenerate duration: a step.
        assert_eq!(scaled(&p, 1.0, 0.0, 3.0, 1.0).position, 3.0);
        assert_eq!(scaled(&p, 1.0, 0.0, 3.0, 0.9).position, 0.0);
    }

    #[test]
    fn validate_refuses_bad_values() {
        let nan = f64::NAN;
        for (ta, tj) in [
            (0.0, 0.0),
            (-0.1, 0.01),
            (0.51, 0.1),
            (nan, 0.1),
            (f64::INFINITY, 0.1),
        ] {
            let e = trap(ta, tj).validate().expect_err("must refuse");
            assert!(matches!(e, ProfileError::AccelerationTime { .. }), "{e}");
            let e = e.to_string();
            assert!(
                e.contains("acceleration_time") && e.contains(&format!("{ta}")),
                "{e}"
            );
        }
        for tj in [0.0, -0.01, 0.1500001, nan] {
            let e = trap(0.3, tj).validate().expect_err("must refuse");
            assert!(matches!(e, ProfileError::JerkTime { .. }), "{e}");
            let e = e.to_string();
            assert!(
                e.contains("jerk_time") && e.contains(&format!("{tj}")),
                "{e}"
            );
        }
        assert!(trap(0.5, 0.25).validate().is_ok() && Profile::Quintic.validate().is_ok());
    }
}
