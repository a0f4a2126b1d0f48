//! A valve-controlled differential cylinder: chamber pressures, valve flows, friction, end stops
//! and relief valves (the parameters are [`HydraulicCylinder`]).
//!
//! With stroke s = y - y_closed, chamber volumes V_A = V_A0 + A_A s, V_B = V_B0 + A_B (h - s),
//! the pressure build-up equations (oil of effective bulk modulus beta) read
//!   p_A' = beta / V_A (Q_A - A_A y' - Q_L - Q_RA),   p_B' = beta / V_B (Q_B + A_B y' + Q_L - Q_RB),
//! with the leakage Q_L = C_L (p_A - p_B) and the relief flows Q_R = K_R max(p - p_relief, 0).
//! The 4/3 critical-centre valve with spool position x in [-1, 1] meters
//!   Q_A = K_v [x+ r(p_S - p_A) - x- r(p_A - p_T)],   Q_B = K_v [x- r(p_S - p_B) - x+ r(p_B - p_T)],
//! with x+ = max(x, 0), x- = max(-x, 0), K_v = Q_N / sqrt(dp_N) and the regularized orifice root
//! r(dp) = dp / (dp^2 + dp_r^2)^(1/4), which is sign(dp) sqrt(|dp|) for |dp| >> dp_r and linear
//! through zero, so that the flow has a finite derivative for the implicit solvers.
//! The spool follows the command u with tau x' = u - x.
//! The force on the arm along the cylinder axis (pushing positive) is
//!   F = p_A A_A - p_B A_B - d_v y' - F_c tanh(y' / v_c) + F_stop(s, y'),
//! where F_stop is a one-sided contact spring-damper at s < 0 and s > h. The piston's inertia is
//! in the mass matrix, as for every drive.
//!
//! Each hydraulic cylinder owns [`STATES`] solver states, read and written only through
//! [`HydraulicState`]: p_A and p_B in MPa (scaled by [`PRESSURE_SCALE`] so that the solver's
//! tolerances treat them like the other states), the spool x and the high-pass state s_f of
//! the active-damping signal (T_hp s_f' = s - s_f). Its rest state ([`rest_state`]) is where
//! nothing flows and the pressures carry a given force.

use super::scalar::Scalar;
use crate::model::HydraulicCylinder;

impl HydraulicCylinder {
    /// Chamber volumes (V_A, V_B) at cylinder length `length` (m^3). Outside the stroke the
    /// volumes are those at the nearest end stop plus the (tiny) stop compression, kept positive.
    pub(crate) fn volumes<T: Scalar>(&self, length: T) -> (T, T) {
        let s = length - self.closed_length;
        let va = s * self.piston_area + self.dead_volume_piston;
        let vb = (-s + self.stroke) * self.rod_side_area + self.dead_volume_rod;
        (
            va.max_real(0.01 * self.dead_volume_piston),
            vb.max_real(0.01 * self.dead_volume_rod),
        )
    }

    /// Oil-column stiffness with both chambers closed, k = beta (A_A^2 / V_A + A_B^2 / V_B)
    /// (N/m), at cylinder length `length` (m).
    pub(crate) fn oil_column_stiffness(&self, length: f64) -> f64 {
        let (va, vb) = self.volumes(length);
        self.bulk_modulus * (self.piston_area.powi(2) / va + self.rod_side_area.powi(2) / vb)
    }
}

/// Solver states per hydraulic cylinder: p_A, p_B (MPa), spool, filtered damping signal.
pub const STATES: usize = 4;

/// Scale of the pressure states (Pa per state unit).
pub const PRESSURE_SCALE: f64 = 1e6;

/// The solver states of one hydraulic cylinder, in SI units: the typed view of its block of
/// [`STATES`] entries in the state vector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HydraulicState<T = f64> {
    /// (p_A, p_B) (Pa, gauge).
    pub pressures: [T; 2],
    /// Spool position x in [-1, 1].
    pub spool: T,
    /// High-pass state s_f of the active-damping signal (N or N m); 0 without active damping.
    pub filtered_signal: T,
}

impl<T: Scalar> HydraulicState<T> {
    /// Read from the cylinder's block `w` of the state vector.
    pub fn read(w: &[T]) -> Self {
        HydraulicState {
            pressures: [w[0] * PRESSURE_SCALE, w[1] * PRESSURE_SCALE],
            spool: w[2],
            filtered_signal: w[3],
        }
    }

    /// Write into the cylinder's block `w` of the state vector.
    pub fn write(&self, w: &mut [T]) {
        w[0] = self.pressures[0] / PRESSURE_SCALE;
        w[1] = self.pressures[1] / PRESSURE_SCALE;
        w[2] = self.spool;
        w[3] = self.filtered_signal;
    }

    /// The rates of the states into the block `dw`: the pressure build-up at cylinder `length`
    /// (m) and `rate` (m/s), the spool lag tau x' = u - x toward the valve command `command`,
    /// and the given rate `filter_rate` of the high-pass state (from the controller).
    pub fn write_rates(
        &self,
        c: &HydraulicCylinder,
        length: T,
        rate: T,
        command: T,
        filter_rate: T,
        dw: &mut [T],
    ) {
        let [pa, pb] = self.pressures;
        let (dpa, dpb) = pressure_rates(c, self.spool, pa, pb, length, rate);
        dw[0] = dpa / PRESSURE_SCALE;
        dw[1] = dpb / PRESSURE_SCALE;
        dw[2] = (command - self.spool) / c.valve_time_constant;
        dw[3] = filter_rate;
    }
}

/// Why a hydraulic cylinder has no rest state carrying the force asked for.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RestStateError {
    /// A chamber would need a pressure outside what tank, supply and relief allow.
    #[error("holding {force:.0} N needs {:.1} bar on the {chamber}, outside the {:.1} to {:.1} bar that tank, supply and relief allow: expected a larger piston_area or a higher supply_pressure", pressure / 1e5, tank / 1e5, limit / 1e5)]
    PressureOutOfRange {
        /// The force to carry (N).
        force: f64,
        /// "piston side" or "rod side".
        chamber: &'static str,
        /// The pressure it would need (Pa).
        pressure: f64,
        /// Tank pressure (Pa).
        tank: f64,
        /// The lower of supply and relief pressure (Pa).
        limit: f64,
    },
    /// The valve cannot open far enough to feed the leakage.
    #[error("the valve cannot feed the leakage of {leakage:.3e} m^3/s at rest: expected a smaller leakage or a larger rated_flow")]
    LeakageNotFed {
        /// The leakage flow (m^3/s).
        leakage: f64,
    },
}

/// A hydraulic cylinder at rest (see [`rest_state`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestState {
    /// (p_A, p_B) (Pa).
    pub pressures: [f64; 2],
    /// Spool position.
    pub spool: f64,
    /// y_ref - y that the controller holds the spool open with (m).
    pub position_error: f64,
}

/// Chamber pressures (p_A, p_B) (Pa) that carry `force` (N) at `length` (m) with the given
/// rod-side pressure: p_A A_A - p_B A_B + F_stop = F (or the mirror image for F < 0).
pub fn initial_pressures(h: &HydraulicCylinder, force: f64, length: f64) -> [f64; 2] {
    let f = force - end_stop_force(h, length, 0.0);
    if f >= 0.0 {
        let pb = h.rod_pressure;
        [(f + pb * h.rod_side_area) / h.piston_area, pb]
    } else {
        let pa = h.rod_pressure;
        [pa, (pa * h.piston_area - f) / h.rod_side_area]
    }
}

/// The rest state of a hydraulic cylinder carrying `force` (N) at `length` (m): chamber
/// pressures (Pa) and spool position with p_A' = p_B' = 0 at y' = 0 and
/// p_A A_A - p_B A_B + F_stop = F.
///
/// With leakage C_L the valve must feed, through one land, the flow that leaks across the
/// piston, and drain it through the other: K_v |x| r(p_S - p_high) = C_L |p_A - p_B| =
/// K_v |x| r(p_low - p_T), so p_A + p_B = p_S + p_T (the valve's null pressure), which with the
/// force balance gives p_A = (F - F_stop + (p_S + p_T) A_B) / (A_A + A_B) and then x. This is
/// where the simulated pressures settle under position control. The controller holds that
/// opening with a steady error e = x / K_p, so the reference starts at y + e. Without leakage,
/// or without position feedback (then the leakage makes the cylinder creep, and nothing is at
/// rest), the closed spool with the pressures of [`initial_pressures`] is the start.
pub fn rest_state(
    h: &HydraulicCylinder,
    force: f64,
    length: f64,
) -> Result<RestState, RestStateError> {
    let limit = h.supply_pressure.min(h.relief_pressure);
    let check = |p: [f64; 2]| match [("piston side", p[0]), ("rod side", p[1])]
        .into_iter()
        .find(|(_, p)| *p > limit || *p < h.tank_pressure)
    {
        Some((chamber, pressure)) => Err(RestStateError::PressureOutOfRange {
            force,
            chamber,
            pressure,
            tank: h.tank_pressure,
            limit,
        }),
        None => Ok(()),
    };
    if h.leakage == 0.0 || h.position_gain == 0.0 {
        let pressures = initial_pressures(h, force, length);
        check(pressures)?;
        return Ok(RestState {
            pressures,
            spool: 0.0,
            position_error: 0.0,
        });
    }
    let stop = end_stop_force(h, length, 0.0);
    let null = h.supply_pressure + h.tank_pressure;
    let pa = (force - stop + null * h.rod_side_area) / (h.piston_area + h.rod_side_area);
    let pb = null - pa;
    check([pa, pb])?;
    let kv = flow_coefficient(h);
    let r = |dp| orifice_root(dp, h.regularization_pressure);
    let leak = h.leakage * (pa - pb);
    let spool = if pa >= pb {
        leak / (kv * r(h.supply_pressure - pa))
    } else {
        leak / (kv * r(h.supply_pressure - pb))
    };
    if spool.is_nan() || spool.abs() >= 1.0 {
        return Err(RestStateError::LeakageNotFed { leakage: leak });
    }
    Ok(RestState {
        pressures: [pa, pb],
        spool,
        position_error: spool / h.position_gain,
    })
}

/// Thickness of the contact layer over which the end-stop damping fades in (m).
const STOP_DAMPING_DEPTH: f64 = 1e-4;

/// sign(dp) sqrt(|dp|), made linear for |dp| below `regularization` (sqrt(Pa)).
pub fn orifice_root<T: Scalar>(dp: T, regularization: f64) -> T {
    dp / (dp * dp + regularization * regularization).sqrt().sqrt()
}

/// Valve flow coefficient K_v = Q_N / sqrt(dp_N) (m^3 / (s sqrt(Pa))).
pub fn flow_coefficient(c: &HydraulicCylinder) -> f64 {
    c.rated_flow / c.rated_pressure_drop.sqrt()
}

/// Valve flows into chambers A and B (m^3/s) at spool position `spool` and pressures (Pa).
pub fn valve_flows<T: Scalar>(c: &HydraulicCylinder, spool: T, pa: T, pb: T) -> (T, T) {
    let kv = flow_coefficient(c);
    let r = |dp| orifice_root(dp, c.regularization_pressure);
    let (xp, xn) = (spool.max_real(0.0), (-spool).max_real(0.0));
    let (ps, pt) = (T::from(c.supply_pressure), c.tank_pressure);
    (
        (xp * r(ps - pa) - xn * r(pa - pt)) * kv,
        (xn * r(ps - pb) - xp * r(pb - pt)) * kv,
    )
}

/// Seal friction on the arm along the axis (N): viscous plus tanh-regularized Coulomb.
pub fn friction_force<T: Scalar>(c: &HydraulicCylinder, rate: T) -> T {
    -(rate * c.viscous_friction) - (rate / c.friction_velocity).tanh() * c.coulomb_friction
}

/// End-stop contact force (N, pushing positive): a spring with damping faded in over
/// 0.1 mm (`STOP_DAMPING_DEPTH`) of penetration, which can push but never pull.
pub fn end_stop_force<T: Scalar>(c: &HydraulicCylinder, length: T, rate: T) -> T {
    let s = length - c.closed_length;
    let contact = |depth: T, closing_rate: T| {
        let fade = depth / (depth + STOP_DAMPING_DEPTH);
        (depth * c.end_stop_stiffness + fade * c.end_stop_damping * closing_rate).max_real(0.0)
    };
    if s < 0.0 {
        contact(-s, -rate)
    } else if s > c.stroke {
        -contact(s - c.stroke, rate)
    } else {
        T::zero()
    }
}

/// p_A A_A - p_B A_B (N).
pub fn pressure_force<T: Scalar>(c: &HydraulicCylinder, pa: T, pb: T) -> T {
    pa * c.piston_area - pb * c.rod_side_area
}

/// The force the cylinder applies to the arm along its axis, without the piston's inertia (N).
pub fn drive_force<T: Scalar>(c: &HydraulicCylinder, pa: T, pb: T, length: T, rate: T) -> T {
    pressure_force(c, pa, pb) + friction_force(c, rate) + end_stop_force(c, length, rate)
}

/// Flows of one instant (m^3/s), for the pressure equations and for reports.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Flows<T = f64> {
    /// Valve flow into A.
    pub valve_piston: T,
    /// Valve flow into B.
    pub valve_rod: T,
    /// Leakage from A to B.
    pub leakage: T,
    /// Relief flow out of A.
    pub relief_piston: T,
    /// Relief flow out of B.
    pub relief_rod: T,
}

/// The flows at spool position `spool` and pressures `pa`, `pb` (Pa).
pub fn flows<T: Scalar>(c: &HydraulicCylinder, spool: T, pa: T, pb: T) -> Flows<T> {
    let (valve_piston, valve_rod) = valve_flows(c, spool, pa, pb);
    Flows {
        valve_piston,
        valve_rod,
        leakage: (pa - pb) * c.leakage,
        relief_piston: (pa - c.relief_pressure).max_real(0.0) * c.relief_gain,
        relief_rod: (pb - c.relief_pressure).max_real(0.0) * c.relief_gain,
    }
}

/// (p_A', p_B') (Pa/s) at spool position `spool`, pressures (Pa), length (m) and rate (m/s).
pub fn pressure_rates<T: Scalar>(
    c: &HydraulicCylinder,
    spool: T,
    pa: T,
    pb: T,
    length: T,
    rate: T,
) -> (T, T) {
    let (va, vb) = c.volumes(length);
    let q = flows(c, spool, pa, pb);
    let beta = T::from(c.bulk_modulus);
    (
        beta / va * (q.valve_piston - rate * c.piston_area - q.leakage - q.relief_piston),
        beta / vb * (q.valve_rod + rate * c.rod_side_area + q.leakage - q.relief_rod),
    )
}

#[cfg(test)]
/// Energy stored in a closed chamber compressed from (V0, p0) to V (J), for the energy balance:
/// E = -int_V0^V p dV' with p = p0 + beta ln(V0 / V') (what p' = -beta V' / V integrates to).
pub fn chamber_energy(beta: f64, v0: f64, p0: f64, v: f64) -> f64 {
    -(p0 * (v - v0) + beta * (v * (v0 / v).ln() + v - v0))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// At the rest state nothing flows: both pressure rates vanish (to 1e-9 of the rate a
    /// rated flow would cause: rounding of the closed form), the force is carried, and the
    /// spool is open by just what feeds the leakage from the high-pressure chamber.
    #[test]
    fn the_hydraulic_rest_state_is_at_rest() {
        let mut h = HydraulicCylinder::typical(7.854e-3, 5.391e-3, 2.0, 1.0);
        h.tank_pressure = 3e5;
        for force in [4e4, -3e4] {
            let r = rest_state(&h, force, 2.4).unwrap();
            let (dpa, dpb) = pressure_rates(&h, r.spool, r.pressures[0], r.pressures[1], 2.4, 0.0);
            let (va, vb) = h.volumes(2.4);
            let scale = h.bulk_modulus * h.rated_flow / va.min(vb);
            assert!(
                dpa.abs() < 1e-9 * scale && dpb.abs() < 1e-9 * scale,
                "{dpa} {dpb}"
            );
            let f = pressure_force(&h, r.pressures[0], r.pressures[1]);
            assert!((f - force).abs() < 1e-6 * force.abs(), "{f} vs {force}");
            // Leakage from the high side to the low side must be fed into the high side, and the
            // chambers sit symmetric about the valve's null pressure.
            let high_is_piston = r.pressures[0] > r.pressures[1];
            assert_eq!(r.spool > 0.0, high_is_piston, "{r:?}");
            let null = h.supply_pressure + h.tank_pressure;
            assert!((r.pressures[0] + r.pressures[1] - null).abs() < 1e-6 * null);
            assert!((r.position_error - r.spool / h.position_gain).abs() < 1e-15);
        }
        let mut weak = h;
        weak.piston_area = 1e-3;
        weak.rod_side_area = 5e-4;
        let e = rest_state(&weak, 4e4, 2.4).unwrap_err();
        assert!(
            matches!(
                e,
                RestStateError::PressureOutOfRange {
                    chamber: "piston side",
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("bar"), "{e}");
    }

    /// k = beta A^2 / V per chamber, checked against the force change of a small compression of
    /// the closed chambers by the exact closed-chamber law p = p0 + beta ln(V0 / V): the secant
    /// differs from the tangent by O(A h / V) ~ 2e-7 relative for h = 1e-7 m.
    #[test]
    fn oil_column_stiffness_is_the_closed_chamber_force_gradient() {
        let c = HydraulicCylinder::typical(7.854e-3, 5.391e-3, 2.0, 1.0);
        let y = 2.4;
        let h = 1e-7;
        let (va, vb) = c.volumes(y);
        let (va1, vb1) = c.volumes(y + h);
        let dpa = c.bulk_modulus * (va / va1).ln();
        let dpb = c.bulk_modulus * (vb / vb1).ln();
        let df = dpa * c.piston_area - dpb * c.rod_side_area;
        let k = c.oil_column_stiffness(y);
        assert!(((-df / h - k) / k).abs() < 1e-6, "{} vs {k}", -df / h);
        assert!(k > 1e7 && k < 5e7, "typical value {k} N/m");
    }

    use num_dual::Dual64;

    fn cylinder() -> HydraulicCylinder {
        HydraulicCylinder::typical(7.854e-3, 5.391e-3, 2.0, 1.0)
    }

    /// Relative difference of the dual derivative of `f` at `x` and its central difference
    /// with step 1e-6 (1 + |x|).
    fn derivative_error(f: impl Fn(Dual64) -> Dual64, x: f64) -> f64 {
        let exact = f(Dual64::new(x, 1.0)).eps;
        let h = 1e-6 * (1.0 + x.abs());
        let difference = (f(Dual64::from_re(x + h)).re - f(Dual64::from_re(x - h)).re) / (2.0 * h);
        assert!(
            exact.is_finite() && difference != 0.0,
            "{exact} {difference}"
        );
        (exact - difference).abs() / difference.abs()
    }

    /// Each branch of the hydraulics carries its own derivative through the dual numbers: the
    /// end stops below and above the stroke (penetration and damping), the relief valve open,
    /// the valve on both spool signs and in the pressure, the orifice root at zero drop, the
    /// regularized friction, the volumes and the pressure rates. The central difference is
    /// exact to h^2 f''' / 6 plus rounding, below 1e-6 relative at these points (the sharpest,
    /// friction at 1e-4 m/s against its 1e-3 m/s scale, has (h / v_c)^2 ~ 1e-6 (1 + |x|)^2).
    #[test]
    fn dual_derivatives_follow_every_branch() {
        let c = cylinder();
        let d = Dual64::from_re;
        let low = c.closed_length - 1e-3;
        let high = c.closed_length + c.stroke + 1e-3;
        type Case<'a> = (&'a str, Box<dyn Fn(Dual64) -> Dual64 + 'a>, f64);
        let cases: Vec<Case> = vec![
            (
                "stop below, length",
                Box::new(|y| end_stop_force(&c, y, d(-0.05))),
                low,
            ),
            (
                "stop below, rate",
                Box::new(|r| end_stop_force(&c, d(low), r)),
                -0.05,
            ),
            (
                "stop above, length",
                Box::new(|y| end_stop_force(&c, y, d(0.05))),
                high,
            ),
            (
                "stop above, rate",
                Box::new(|r| end_stop_force(&c, d(high), r)),
                0.05,
            ),
            (
                "relief open",
                Box::new(|p| flows(&c, d(0.0), p, d(0.0)).relief_piston),
                c.relief_pressure + 1e5,
            ),
            (
                "orifice at zero",
                Box::new(|p| orifice_root(p, c.regularization_pressure)),
                0.0,
            ),
            (
                "valve, spool +",
                Box::new(|x| valve_flows(&c, x, d(5e6), d(2e6)).0),
                0.3,
            ),
            (
                "valve, spool -",
                Box::new(|x| valve_flows(&c, x, d(5e6), d(2e6)).0),
                -0.3,
            ),
            (
                "valve, pressure",
                Box::new(|p| valve_flows(&c, d(0.3), p, d(2e6)).0),
                5e6,
            ),
            ("friction", Box::new(|r| friction_force(&c, r)), 1e-4),
            ("volume A", Box::new(|y| c.volumes(y).0), 2.5),
            ("volume B", Box::new(|y| c.volumes(y).1), 2.5),
            (
                "pressure rate",
                Box::new(|y| pressure_rates(&c, d(0.2), d(5e6), d(2e6), y, d(0.1)).0),
                2.5,
            ),
        ];
        for (label, f, x) in cases {
            let error = derivative_error(f, x);
            assert!(error < 1e-6, "{label}: {error:e}");
        }
    }

    /// The regularized root is odd, linear near zero and sqrt far away: relative error
    /// (dp_r / dp)^2 / 4 to first order, so < 3e-5 at dp = 100 dp_r.
    #[test]
    fn orifice_root_is_a_smooth_signed_square_root() {
        let r = 1e5;
        for dp in [1e7_f64, 3.5e6, -1e7] {
            let exact = dp.signum() * f64::abs(dp).sqrt();
            let rel = ((orifice_root(dp, r) - exact) / exact).abs();
            assert!(rel < 0.25 * (r / dp).powi(2) * 1.01, "dp = {dp}: {rel}");
        }
        assert_eq!(orifice_root(0.0, r), 0.0);
        let h = 1.0;
        let slope = (orifice_root(h, r) - orifice_root(-h, r)) / (2.0 * h);
        assert!((slope - 1.0 / r.sqrt()).abs() < 1e-9 / r.sqrt());
    }

    /// At full opening and the rated drop across the land the valve passes its rated flow
    /// (within the regularization error (dp_r / dp_N)^2 / 4 = 2.0e-4 at dp_N = 35 dp_r), and
    /// nothing when closed.
    #[test]
    fn valve_passes_rated_flow_at_rated_drop_and_nothing_closed() {
        let c = cylinder();
        let pa = c.supply_pressure - c.rated_pressure_drop;
        let bound = 0.25 * (c.regularization_pressure / c.rated_pressure_drop).powi(2) * 1.01;
        let (qa, _) = valve_flows(&c, 1.0, pa, 1e6);
        assert!(((qa - c.rated_flow) / c.rated_flow).abs() < bound, "{qa}");
        let pb = c.tank_pressure + c.rated_pressure_drop;
        let (_, qb) = valve_flows(&c, 1.0, 5e6, pb);
        assert!(((qb + c.rated_flow) / c.rated_flow).abs() < bound, "{qb}");
        assert_eq!(valve_flows(&c, 0.0, 5e6, 2e6), (0.0, 0.0));
        // Retracting: B fed from supply, A drained to tank.
        let (qa, qb) = valve_flows(&c, -0.5, 5e6, 2e6);
        assert!(qa < 0.0 && qb > 0.0);
    }

    /// A closed cylinder pushed in: both chambers follow p' = -beta V'/V; the analytic energy
    /// integral equals the trapezoidal sum of -p dV along the way (to the rule's O(h^2) error).
    #[test]
    fn chamber_energy_is_the_work_of_the_pressure() {
        let (beta, v0, p0) = (1e9, 4e-3, 5e6);
        let v1 = 3.9e-3;
        let n = 10_000;
        let mut work = 0.0;
        for i in 0..n {
            let a = v0 + (v1 - v0) * i as f64 / n as f64;
            let b = v0 + (v1 - v0) * (i + 1) as f64 / n as f64;
            let p = |v: f64| p0 + beta * (v0 / v).ln();
            work -= 0.5 * (p(a) + p(b)) * (b - a);
        }
        let e = chamber_energy(beta, v0, p0, v1);
        assert!(((e - work) / e).abs() < 1e-8, "{e} vs {work}");
    }

    #[test]
    fn end_stops_push_back_and_never_pull() {
        let c = cylinder();
        assert_eq!(end_stop_force(&c, 2.5, 0.1), 0.0);
        let below = end_stop_force(&c, 2.0 - 1e-3, 0.0);
        assert!((below - c.end_stop_stiffness * 1e-3).abs() < 1e-6);
        let above = end_stop_force(&c, 3.0 + 1e-3, 0.0);
        assert!((above + c.end_stop_stiffness * 1e-3).abs() < 1e-6);
        // Leaving the stop fast: the damping may not make the contact pull.
        assert_eq!(end_stop_force(&c, 2.0 - 1e-6, 10.0), 0.0);
    }

    #[test]
    fn relief_opens_only_above_its_pressure() {
        let c = cylinder();
        assert_eq!(
            flows(&c, 0.0, c.relief_pressure - 1.0, 0.0).relief_piston,
            0.0
        );
        let q = flows(&c, 0.0, c.relief_pressure + 1e6, 0.0).relief_piston;
        assert!((q - c.relief_gain * 1e6).abs() < 1e-15);
    }
}
