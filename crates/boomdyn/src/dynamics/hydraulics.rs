//! A valve-controlled cylinder: chamber pressures, valve flows, fluid stiffness, friction, end
//! stops and relief valves (the parameters are [`HydraulicCylinder`]), and its rest state.
//!
//! With stroke s = y - y_closed, chamber volumes V_A = V_A0 + A_A s, V_B = V_B0 + A_B (h - s),
//! the pressure build-up equations read
//!   p_A' = beta(p_A) / V_A (Q_A - A_A y' - Q_L - Q_RA),
//!   p_B' = beta(p_B) / V_B (Q_B + A_B y' + Q_L - Q_RB),
//! with the leakage Q_L = C_L (p_A - p_B) and the relief flows Q_R = K_R max(p - p_relief, 0).
//! Each volume is floored at 1 % of its dead volume, or, for a dead volume of 0, at the oil of
//! 1 mm of stroke (A x 1 mm), so that beta / V stays finite at and beyond the end stops.
//!
//! **Fluids** ([`BulkModulus`], [`bulk_modulus`]): a constant beta; the polynomial law
//! beta(p) = (1 + a p + b p^2) / (a + 2 b p), the tangent modulus -V dp/dV of a fluid whose volume
//! follows V0 / (1 + a p + b p^2); or oil with entrained air (Merritt, Hydraulic Control Systems,
//! 1967, sec. 2.6; the "basic model" of Gholizadeh, Burton and Schoenau, Int. J. Fluid Power
//! 12(3), 2011): with the absolute pressure P = p + p_atm, the air fraction x0 at P0 = p_atm and
//! the polytropic exponent n,
//!   beta_e(P) = [(1 - x0) + x0 (P0/P)^(1/n)] / [(1 - x0)/beta_oil + x0/(n P0) (P0/P)^((n+1)/n)],
//! the modulus of a mixture whose air follows P V^n = const. A pressure-dependent modulus is
//! evaluated at the gauge pressure clamped to [0, 2 max(p_S, p_relief)]: below 0 gauge the oil
//! would cavitate, which is not modelled.
//!
//! **Valves** ([`Valve`]), spool position x in [-1, 1]:
//! - proportional (critical centre, the default):
//!   Q_A = K_v [x+ r(p_S - p_A) - x- r(p_A - p_T)],   Q_B = K_v [x- r(p_S - p_B) - x+ r(p_B - p_T)],
//!   with x+ = max(x, 0), x- = max(-x, 0), K_v = Q_N / sqrt(dp_N);
//! - orifice, four metering edges with opening areas a_PA(x), a_AT(x), a_PB(x), a_BT(x) (m^2,
//!   piecewise-linear tables, constant outside) and the sharp-edged orifice law
//!   Q = c_d a sqrt(2 dp / rho):
//!   Q_A = c_d sqrt(2/rho) [a_PA(x) r(p_S - p_A) - a_AT(x) r(p_A - p_T)],
//!   Q_B = c_d sqrt(2/rho) [a_PB(x) r(p_S - p_B) - a_BT(x) r(p_B - p_T)];
//!
//! both with the regularized orifice root r(dp) = dp / (dp^2 + dp_r^2)^(1/4), which is
//! sign(dp) sqrt(|dp|) for |dp| >> dp_r and linear through zero, so that the flow has a finite
//! derivative for the implicit solvers.
//! The spool follows the command u with tau x' = u - x; with tau = 0 the flows take x = u at
//! once and the spool state is unused (its rate is 0).
//! The force on the arm along the cylinder axis (pushing positive) is
//!   F = p_A A_A - p_B A_B - d_v y' - F_c tanh(y' / v_c) + F_stop(s, y'),
//! where F_stop is a one-sided contact spring-damper at s < 0 and s > h (purely viscous
//! friction for F_c = 0). The piston's inertia is in the mass matrix, as for every drive.
//!
//! Each hydraulic cylinder owns [`STATES`] solver states, read and written only through
//! [`HydraulicState`]: p_A and p_B in MPa (scaled by [`PRESSURE_SCALE`] so that the solver's
//! tolerances treat them like the other states), the spool x and the high-pass state s_f of
//! the active-damping signal (T_hp s_f' = s - s_f). Its rest state ([`rest_state`]) is where
//! nothing flows and the pressures carry a given force.

use super::scalar::Scalar;
use crate::model::{BulkModulus, HydraulicCylinder, Valve, ATMOSPHERIC_PRESSURE};
use nalgebra::{Matrix3, Vector3};

impl HydraulicCylinder {
    /// Chamber volumes (V_A, V_B) at cylinder length `length` (m^3). Outside the stroke the
    /// volumes are those at the nearest end stop plus the (tiny) stop compression, kept positive:
    /// each is floored at [`HydraulicCylinder::volume_floors`].
    pub(crate) fn volumes<T: Scalar>(&self, length: T) -> (T, T) {
        let s = length - self.closed_length;
        let va = s * self.piston_area + self.dead_volume_piston;
        let vb = (-s + self.stroke) * self.rod_side_area + self.dead_volume_rod;
        let [fa, fb] = self.volume_floors();
        (va.max_real(fa), vb.max_real(fb))
    }

    /// The smallest chamber volumes (V_A, V_B) (m^3): 1 % of the dead volume, or with no dead
    /// volume the oil of `ZERO_DEAD_VOLUME_STROKE` of stroke, A x 1 mm.
    pub fn volume_floors(&self) -> [f64; 2] {
        let floor = |dead: f64, area: f64| {
            if dead > 0.0 {
                0.01 * dead
            } else {
                area * ZERO_DEAD_VOLUME_STROKE
            }
        };
        [
            floor(self.dead_volume_piston, self.piston_area),
            floor(self.dead_volume_rod, self.rod_side_area),
        ]
    }

    /// Oil-column stiffness with both chambers closed,
    /// k = beta(p_A) A_A^2 / V_A + beta(p_B) A_B^2 / V_B (N/m), at cylinder length `length` (m)
    /// and chamber pressures `pressures` (Pa; a constant modulus does not look at them).
    pub(crate) fn oil_column_stiffness(&self, length: f64, pressures: [f64; 2]) -> f64 {
        let (va, vb) = self.volumes(length);
        let (a2, b2) = (self.piston_area.powi(2), self.rod_side_area.powi(2));
        match self.bulk_modulus {
            BulkModulus::Constant(beta) => beta * (a2 / va + b2 / vb),
            _ => {
                bulk_modulus(self, pressures[0]) * a2 / va
                    + bulk_modulus(self, pressures[1]) * b2 / vb
            }
        }
    }
}

/// The stroke whose oil floors a chamber without dead volume (m): 1 mm.
pub const ZERO_DEAD_VOLUME_STROKE: f64 = 1e-3;

/// The bulk modulus beta (Pa) at gauge pressure `p` (Pa), by the cylinder's fluid law (module
/// comment); the pressure clamped to [0, [`HydraulicCylinder::pressure_ceiling`]] for a
/// pressure-dependent law.
pub fn bulk_modulus<T: Scalar>(c: &HydraulicCylinder, p: T) -> T {
    match c.bulk_modulus {
        BulkModulus::Constant(beta) => T::from(beta),
        BulkModulus::Polynomial { a, b } => {
            let p = p.clamp_real(0.0, c.pressure_ceiling());
            (p * a + p * p * b + 1.0) / (p * (2.0 * b) + a)
        }
        BulkModulus::EntrainedAir {
            oil,
            air_fraction: x0,
            polytropic_exponent: n,
        } => {
            let p = p.clamp_real(0.0, c.pressure_ceiling());
            let ratio = (p + ATMOSPHERIC_PRESSURE).recip() * ATMOSPHERIC_PRESSURE;
            let volume = ratio.powf(1.0 / n) * x0 + (1.0 - x0);
            let compliance =
                ratio.powf((n + 1.0) / n) * (x0 / (n * ATMOSPHERIC_PRESSURE)) + (1.0 - x0) / oil;
            volume / compliance
        }
    }
}

/// The piecewise-linear `table` of (x, y) pairs at `x`: linear between the points, constant
/// outside; exactly at an inner breakpoint the derivative is the mean of the two slopes (the
/// convention of [`Scalar`] at kinks). An empty table gives 0, a NaN argument NaN (so that
/// the solver sees a non-finite derivative and reports it).
pub fn piecewise_linear<T: Scalar>(table: &[[f64; 2]], x: T) -> T {
    let xr = x.re();
    let (Some(first), Some(last)) = (table.first(), table.last()) else {
        return T::zero();
    };
    if xr.is_nan() {
        return T::from(f64::NAN);
    }
    if xr < first[0] || table.len() == 1 {
        return T::from(first[1]);
    }
    if xr > last[0] {
        return T::from(last[1]);
    }
    let slope = |i: usize| (table[i + 1][1] - table[i][1]) / (table[i + 1][0] - table[i][0]);
    // The first point above x (1..=n-1 here, or n when x is the last point).
    let i = table.partition_point(|p| p[0] <= xr);
    let [x0, y0] = table[i - 1];
    if xr == x0 {
        // At a breakpoint: the value there, the mean of the slopes on both sides (0 outside).
        let left = if i >= 2 { slope(i - 2) } else { 0.0 };
        let right = if i < table.len() { slope(i - 1) } else { 0.0 };
        return (x - x0) * (0.5 * (left + right)) + y0;
    }
    (x - x0) * slope(i - 1) + y0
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
        let spool = self.effective_spool(c, command);
        let (dpa, dpb) = pressure_rates(c, spool, pa, pb, length, rate);
        dw[0] = dpa / PRESSURE_SCALE;
        dw[1] = dpb / PRESSURE_SCALE;
        dw[2] = if c.valve_time_constant == 0.0 {
            T::zero()
        } else {
            (command - self.spool) / c.valve_time_constant
        };
        dw[3] = filter_rate;
    }

    /// The spool position the flows see: the spool state, or with `valve_time_constant = 0` the
    /// command `command` itself.
    pub fn effective_spool(&self, c: &HydraulicCylinder, command: T) -> T {
        if c.valve_time_constant == 0.0 {
            command
        } else {
            self.spool
        }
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
    /// Newton found no spool position in [-1, 1] at which the valve's flows balance while the
    /// pressures carry the force.
    #[error("no spool position in [-1, 1] holds {force:.0} N at rest (Newton's residual {residual:.2e} of the scaled flows and force): expected valve edges that can feed and drain both chambers at the pressures that carry the load")]
    NoHoldingSpool {
        /// The force to carry (N).
        force: f64,
        /// The smallest scaled residual reached.
        residual: f64,
    },
}

/// A hydraulic cylinder at rest (see [`rest_state`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestState {
    /// (p_A, p_B) (Pa).
    pub pressures: [f64; 2],
    /// Spool position: the holding spool position.
    pub spool: f64,
    /// y_ref - y that the controller holds the spool open with (m); 0 with an open-loop command.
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
/// pressures (Pa) and the holding spool position x with p_A' = p_B' = 0 at y' = 0 and
/// p_A A_A - p_B A_B + F_stop = F.
///
/// - Nothing holds the spool (no position controller, K_p = 0, and no open-loop command): the
///   centred spool with the pressures of [`initial_pressures`]. With leakage or an open centre
///   the cylinder then creeps, and nothing is at rest.
/// - The centred spool with those pressures is already at rest (a valve closed at x = 0 and no
///   leakage): that is the start.
/// - Proportional valve with leakage C_L: the valve must feed, through one land, the flow that
///   leaks across the piston, and drain it through the other: K_v |x| r(p_S - p_high) =
///   C_L |p_A - p_B| = K_v |x| r(p_low - p_T), so p_A + p_B = p_S + p_T (the valve's null
///   pressure), which with the force balance gives p_A = (F - F_stop + (p_S + p_T) A_B) /
///   (A_A + A_B) and then x, in closed form. This is where the simulated pressures settle under
///   position control.
/// - Orifice valve: Newton on (p_A, p_B, x) for Q_A - Q_L - Q_RA = 0, Q_B + Q_L - Q_RB = 0 and
///   the force balance ([`holding_state`]); with an open centre the holding spool is not the
///   centre.
///
/// The controller holds the spool open with a steady error e = x / K_p, so the reference starts
/// at y + e; an open-loop command holds it at x by its offsets from x.
pub fn rest_state(
    h: &HydraulicCylinder,
    force: f64,
    length: f64,
) -> Result<RestState, RestStateError> {
    let closed = RestState {
        pressures: initial_pressures(h, force, length),
        spool: 0.0,
        position_error: 0.0,
    };
    let rest = match &h.valve {
        Valve::Proportional {} if h.leakage == 0.0 || !h.holds_spool() => closed,
        Valve::Proportional {} => proportional_rest_state(h, force, length)?,
        Valve::Orifice(_) => {
            let [pa, pb] = closed.pressures;
            let r = rest_residual(
                h,
                force,
                length,
                [pa / PRESSURE_SCALE, pb / PRESSURE_SCALE, 0.0],
            );
            if !h.holds_spool() || (r[0] == 0.0 && r[1] == 0.0) {
                closed
            } else {
                holding_state(h, force, length)?
            }
        }
    };
    check_pressures(h, force, rest.pressures)?;
    let gain = h.position_gain();
    Ok(RestState {
        position_error: if gain > 0.0 { rest.spool / gain } else { 0.0 },
        ..rest
    })
}

/// Refuse chamber pressures outside [p_T, min(p_S, p_relief)].
fn check_pressures(h: &HydraulicCylinder, force: f64, p: [f64; 2]) -> Result<(), RestStateError> {
    let limit = h.supply_pressure.min(h.relief_pressure);
    match [("piston side", p[0]), ("rod side", p[1])]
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
    }
}

/// The closed-form rest state of the proportional valve with leakage (see [`rest_state`]).
fn proportional_rest_state(
    h: &HydraulicCylinder,
    force: f64,
    length: f64,
) -> Result<RestState, RestStateError> {
    let stop = end_stop_force(h, length, 0.0);
    let null = h.supply_pressure + h.tank_pressure;
    let pa = (force - stop + null * h.rod_side_area) / (h.piston_area + h.rod_side_area);
    let pb = null - pa;
    check_pressures(h, force, [pa, pb])?;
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
        position_error: 0.0,
    })
}

/// A flow of the size the valve passes (m^3/s), to scale the flow residuals: the rated flow,
/// or the largest edge open at half the supply pressure.
fn flow_scale(h: &HydraulicCylinder) -> f64 {
    match &h.valve {
        Valve::Proportional {} => h.rated_flow,
        Valve::Orifice(o) => {
            let largest = o
                .edges()
                .iter()
                .flat_map(|(_, t)| t.iter().map(|p| p[1]))
                .fold(0.0, f64::max);
            let area = if largest > 0.0 { largest } else { 1e-6 };
            o.discharge_coefficient * area * (h.supply_pressure / o.oil_density).sqrt()
        }
    }
}

/// The rest equations at u = (p_A, p_B in MPa, x), scaled: the net flows into A and B at rest
/// (Q_A - Q_L - Q_RA, Q_B + Q_L - Q_RB) per [`flow_scale`], and the force balance
/// p_A A_A - p_B A_B + F_stop - F per p_S A_A.
fn rest_residual<T: Scalar>(h: &HydraulicCylinder, force: f64, length: f64, u: [T; 3]) -> [T; 3] {
    let (pa, pb) = (u[0] * PRESSURE_SCALE, u[1] * PRESSURE_SCALE);
    let q = flows(h, u[2], pa, pb);
    let (qs, fs) = (flow_scale(h), h.supply_pressure * h.piston_area);
    let stop = end_stop_force(h, length, 0.0);
    [
        (q.valve_piston - q.leakage - q.relief_piston) / qs,
        (q.valve_rod + q.leakage - q.relief_rod) / qs,
        (pressure_force(h, pa, pb) + stop - force) / fs,
    ]
}

/// Scaled residual below which Newton's rest state counts as found: flows to 1e-12 of the
/// valve's size and the force to 1e-12 of p_S A_A, a few hundred roundings of the sums.
const REST_TOLERANCE: f64 = 1e-12;

/// The holding state of any valve by Newton on (p_A, p_B, x) (see [`rest_state`]), with the
/// exact Jacobian by dual numbers and a backtracking line search, from the null pressures
/// p_A + p_B = p_S + p_T and a few spool positions on the side of the loaded chamber.
pub fn holding_state(
    h: &HydraulicCylinder,
    force: f64,
    length: f64,
) -> Result<RestState, RestStateError> {
    use num_dual::Dual64;
    let stop = end_stop_force(h, length, 0.0);
    // No pressures in [p_T, min(p_S, p_relief)] carry the force: say which chamber would need
    // more, with the other at tank pressure.
    let (limit, pt) = (h.supply_pressure.min(h.relief_pressure), h.tank_pressure);
    let f = force - stop;
    let needed = if f > limit * h.piston_area - pt * h.rod_side_area {
        Some([(f + pt * h.rod_side_area) / h.piston_area, pt])
    } else if f < pt * h.piston_area - limit * h.rod_side_area {
        Some([pt, (pt * h.piston_area - f) / h.rod_side_area])
    } else {
        None
    };
    if let Some(p) = needed {
        check_pressures(h, force, p)?;
    }
    let null = h.supply_pressure + h.tank_pressure;
    let pa0 = (force - stop + null * h.rod_side_area) / (h.piston_area + h.rod_side_area);
    let pb0 = null - pa0;
    let side = if force - stop >= 0.0 { 1.0 } else { -1.0 };
    let norm = |r: [f64; 3]| r.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let mut best = f64::INFINITY;
    for x0 in [1e-6, 0.01, 0.05, 0.2, 0.5, -1e-6, -0.05, -0.2] {
        let mut u = [pa0 / PRESSURE_SCALE, pb0 / PRESSURE_SCALE, side * x0];
        for _ in 0..100 {
            let r = rest_residual(h, force, length, u);
            let n0 = norm(r);
            best = best.min(n0);
            if n0 < REST_TOLERANCE {
                if u[2].abs() <= 1.0 {
                    return Ok(RestState {
                        pressures: [u[0] * PRESSURE_SCALE, u[1] * PRESSURE_SCALE],
                        spool: u[2],
                        position_error: 0.0,
                    });
                }
                break;
            }
            let mut jac = Matrix3::zeros();
            for k in 0..3 {
                let ud: [Dual64; 3] =
                    std::array::from_fn(|i| Dual64::new(u[i], if i == k { 1.0 } else { 0.0 }));
                let rd = rest_residual(h, force, length, ud);
                for i in 0..3 {
                    jac[(i, k)] = rd[i].eps;
                }
            }
            let Some(step) = jac.lu().solve(&-Vector3::from(r)) else {
                break;
            };
            let mut lambda = 1.0;
            let accepted = loop {
                let trial = std::array::from_fn(|i| u[i] + lambda * step[i]);
                let n = norm(rest_residual(h, force, length, trial));
                if n < n0 {
                    break Some(trial);
                }
                lambda *= 0.5;
                if lambda < 1e-8 {
                    break None;
                }
            };
            match accepted {
                Some(trial) => u = trial,
                None => break,
            }
        }
    }
    Err(RestStateError::NoHoldingSpool {
        force,
        residual: best,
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

/// Valve flows into chambers A and B (m^3/s) at spool position `spool` and pressures (Pa), by
/// the cylinder's valve (module comment).
pub fn valve_flows<T: Scalar>(c: &HydraulicCylinder, spool: T, pa: T, pb: T) -> (T, T) {
    let r = |dp| orifice_root(dp, c.regularization_pressure);
    let (ps, pt) = (T::from(c.supply_pressure), c.tank_pressure);
    match &c.valve {
        Valve::Proportional {} => {
            let kv = flow_coefficient(c);
            let (xp, xn) = (spool.max_real(0.0), (-spool).max_real(0.0));
            (
                (xp * r(ps - pa) - xn * r(pa - pt)) * kv,
                (xn * r(ps - pb) - xp * r(pb - pt)) * kv,
            )
        }
        Valve::Orifice(o) => {
            let k = o.discharge_coefficient * (2.0 / o.oil_density).sqrt();
            let a = |edge: &[[f64; 2]]| piecewise_linear(edge, spool);
            (
                (a(&o.pa) * r(ps - pa) - a(&o.at) * r(pa - pt)) * k,
                (a(&o.pb) * r(ps - pb) - a(&o.bt) * r(pb - pt)) * k,
            )
        }
    }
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
    let (beta_a, beta_b) = (bulk_modulus(c, pa), bulk_modulus(c, pb));
    (
        beta_a / va * (q.valve_piston - rate * c.piston_area - q.leakage - q.relief_piston),
        beta_b / vb * (q.valve_rod + rate * c.rod_side_area + q.leakage - q.relief_rod),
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
            let scale = bulk_modulus(&h, 0.0) * h.rated_flow / va.min(vb);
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
            assert!((r.position_error - r.spool / h.position_gain()).abs() < 1e-15);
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
        let beta = bulk_modulus(&c, 0.0);
        let dpa = beta * (va / va1).ln();
        let dpb = beta * (vb / vb1).ln();
        let df = dpa * c.piston_area - dpb * c.rod_side_area;
        let k = c.oil_column_stiffness(y, [0.0; 2]);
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

    use crate::model::{OpenLoopCommand, OrificeValve};

    /// An open-centre orifice valve of linear edges around the centre, for the tests:
    /// a_PA(x) = a_BT(x) = k (x + 0.1) and a_AT(x) = a_PB(x) = k (0.1 - x) with k m^2 per unit
    /// spool, each edge closing at |x| = 0.1 on its far side (so 0.1 k open at the centre), and
    /// constant beyond the table.
    fn open_centre(k: f64) -> Valve {
        let rising = vec![[-0.1, 0.0], [1.0, 1.1 * k]];
        let falling = vec![[-1.0, 1.1 * k], [0.1, 0.0]];
        Valve::Orifice(OrificeValve {
            discharge_coefficient: 0.7,
            oil_density: 870.0,
            pa: rising.clone(),
            at: falling.clone(),
            pb: falling,
            bt: rising,
        })
    }

    /// The tables at their breakpoints, between them and outside, and the derivative at a
    /// breakpoint (the mean of the two slopes), against the values read off by hand.
    #[test]
    fn tables_are_linear_between_and_constant_outside() {
        let t = [[-1.0, 0.0], [0.05, 0.0], [1.0, 4e-5]];
        for (x, expected) in [
            (-2.0, 0.0),
            (-1.0, 0.0),
            (0.0, 0.0),
            (0.05, 0.0),
            (0.525, 2e-5),
            (1.0, 4e-5),
            (3.0, 4e-5),
        ] {
            let v = piecewise_linear(&t, x);
            assert!(
                (v - expected).abs() < 1e-20,
                "a({x}) = {v}, expected {expected}"
            );
        }
        let slope = 4e-5 / 0.95;
        let d = |x: f64| piecewise_linear(&t, Dual64::new(x, 1.0)).eps;
        assert_eq!(d(0.3), slope);
        assert_eq!(d(0.05), 0.5 * slope);
        assert_eq!(d(1.0), 0.5 * slope);
        assert_eq!(d(2.0), 0.0);
        assert_eq!(d(-0.5), 0.0);
        assert_eq!(piecewise_linear(&[[0.0, 3.0]], 7.0), 3.0);
        assert_eq!(piecewise_linear::<f64>(&[], 7.0), 0.0);
        // A NaN spool (a blown-up state) gives NaN, not an index below the table (a panic
        // the fuzzer found with a regularization pressure of 1e308).
        assert!(piecewise_linear(&t, f64::NAN).is_nan());
        assert!(piecewise_linear(&t, Dual64::new(f64::NAN, 1.0)).re.is_nan());
    }

    /// The sharp-edged orifice law Q = c_d a sqrt(2 dp / rho) against the hand-computed flows of
    /// the valve (c_d = 0.7, rho = 870 kg/m^3): at x = 0.525 the P->A edge is half open,
    /// 2e-5 m^2, and with 100 bar across it Q = 0.7 * 2e-5 * sqrt(2e7 / 870) = 2.1226745e-3 m^3/s;
    /// at x = -0.525 A drains through A->T (2e-5 m^2, 100 bar: -2.1226745e-3) and B fills
    /// through P->B (2e-5 m^2, 150 bar: 2.5997347e-3). With dp_r = 100 Pa the regularization
    /// changes the root by (dp_r / dp)^2 / 4 < 3e-11 relative, so 1e-9 bounds the comparison.
    #[test]
    fn orifice_flows_are_the_hand_computed_ones() {
        let mut c = cylinder();
        c.regularization_pressure = 100.0;
        c.valve = Valve::Orifice(OrificeValve {
            discharge_coefficient: 0.7,
            oil_density: 870.0,
            pa: vec![[-1.0, 0.0], [0.05, 0.0], [1.0, 4e-5]],
            at: vec![[-1.0, 4e-5], [-0.05, 0.0], [1.0, 0.0]],
            pb: vec![[-1.0, 4e-5], [-0.05, 0.0], [1.0, 0.0]],
            bt: vec![[-1.0, 0.0], [0.05, 0.0], [1.0, 4e-5]],
        });
        c.validate("cylinders[1].drive").unwrap();
        let close = |q: f64, expected: f64| (q - expected).abs() < 1e-9 * expected.abs();
        let (qa, qb) = valve_flows(&c, 0.525, 1e7, 5e6);
        // B drains through B->T, half open too: 2e-5 m^2 with 50 bar.
        let drain_b = 0.7 * 2e-5 * (2.0 * 5e6 / 870.0_f64).sqrt();
        assert!(close(qa, 2.1226745220209297e-3), "{qa}");
        assert!(close(qb, -drain_b), "{qb}");
        let (qa, qb) = valve_flows(&c, -0.525, 1e7, 5e6);
        assert!(close(qa, -2.1226745220209297e-3), "{qa}");
        assert!(close(qb, 2.599734734478726e-3), "{qb}");
        // Inside the overlap every edge is closed; beyond the table the edges stay as at its end.
        assert_eq!(valve_flows(&c, 0.04, 1e7, 5e6), (0.0, 0.0));
        assert_eq!(
            valve_flows(&c, 1.0, 1e7, 5e6),
            valve_flows(&c, 1.7, 1e7, 5e6)
        );
        // Derivatives through the tables and the orifice law are exact in the dual numbers.
        let d = Dual64::from_re;
        let error = derivative_error(|x| valve_flows(&c, x, d(1e7), d(5e6)).0, 0.3);
        assert!(error < 1e-6, "{error:e}");
        let error = derivative_error(|p| valve_flows(&c, d(0.3), p, d(5e6)).0, 1e7);
        assert!(error < 1e-6, "{error:e}");
    }

    /// The polynomial law is the tangent modulus -V dp/dV of V = V0 / (1 + a p + b p^2), by a
    /// central difference of the volume (step 1 kPa: truncation ~ (h a)^2 ~ 1e-12 and rounding
    /// ~ 1e-16 / (h a) ~ 1e-10 relative, so 1e-8 bounds it).
    #[test]
    fn the_polynomial_fluid_is_the_tangent_modulus_of_its_volume_law() {
        let mut c = cylinder();
        let (a, b) = (7.0e-10, -1.0e-18);
        c.bulk_modulus = BulkModulus::Polynomial { a, b };
        let volume = |p: f64| 1.0 / (1.0 + a * p + b * p * p);
        for p in [0.0, 5e6, 2e7] {
            let h = 1e3;
            let dv = (volume(p + h) - volume(p - h)) / (2.0 * h);
            let expected = -volume(p) / dv;
            let beta: f64 = bulk_modulus(&c, p);
            assert!(
                ((beta - expected) / expected).abs() < 1e-8,
                "{p}: {beta} vs {expected}"
            );
        }
        // Clamped outside [0, 2 max(p_S, p_relief)].
        assert_eq!(bulk_modulus(&c, -3e5), bulk_modulus(&c, 0.0));
        assert_eq!(
            bulk_modulus(&c, 1e9),
            bulk_modulus(&c, c.pressure_ceiling())
        );
    }

    /// The entrained-air law against -V dP/dV of the mixture V = V0 [(1 - x0)(1 - (P - P0) /
    /// beta_oil) + x0 (P0 / P)^(1/n)] by central differences (step 1e-5 P: rounding
    /// 1e-16 V / (h V') < 1e-9, truncation ~ (h / P)^2 = 1e-10). The closed form takes the mixture
    /// volume in the numerator without the oil's own compression ((1 - x0) (P - P0) / beta_oil
    /// of V0, 1.3 % at 200 bar) and has the same dV/dP, so it is -V dP/dV times exactly the
    /// ratio of the two volumes: compared to 1e-8. With x0 = 0 the law is the oil's modulus.
    #[test]
    fn the_entrained_air_fluid_is_the_modulus_of_its_mixture() {
        let mut c = cylinder();
        let (oil, x0, n) = (1.5e9, 0.01, 1.4);
        c.bulk_modulus = BulkModulus::EntrainedAir {
            oil,
            air_fraction: x0,
            polytropic_exponent: n,
        };
        let p0 = ATMOSPHERIC_PRESSURE;
        let volume = |pa: f64| (1.0 - x0) * (1.0 - (pa - p0) / oil) + x0 * (p0 / pa).powf(1.0 / n);
        for p in [0.0, 1e6, 2e7] {
            let pa = p + p0;
            let h = 1e-5 * pa;
            let dv = (volume(pa + h) - volume(pa - h)) / (2.0 * h);
            let expected = -volume(pa) / dv;
            let beta: f64 = bulk_modulus(&c, p);
            // Exactly the ratio of the two volumes, to the difference's 1e-8.
            let approximate = (1.0 - x0) + x0 * (p0 / pa).powf(1.0 / n);
            let expected = expected * approximate / volume(pa);
            assert!(
                ((beta - expected) / expected).abs() < 1e-8,
                "{p}: {beta} vs {expected}"
            );
        }
        // Air makes the oil much softer at low pressure and hardly at all at high pressure.
        assert!(bulk_modulus(&c, 0.0) < 0.05 * oil);
        assert!(bulk_modulus(&c, 2e7) > 0.8 * oil);
        c.bulk_modulus = BulkModulus::EntrainedAir {
            oil,
            air_fraction: 0.0,
            polytropic_exponent: n,
        };
        assert!((bulk_modulus(&c, 1e7) - oil).abs() < 1e-6 * oil);
    }

    /// A mass m on a cylinder with both chambers closed oscillates at the oil-column frequency
    /// omega = sqrt(k / m), k = beta(p_A) A_A^2 / V_A + beta(p_B) A_B^2 / V_B at the pressures
    /// that carry its weight (here with the pressure-dependent oil, whose modulus at
    /// 116 bar is 3.6 % above that at 0: a constant beta would miss by 1.8 % in omega). The
    /// pressure equations of the code are integrated with a hand-written RK4 at 1/2000 of the
    /// period, from the static state with a velocity of 1e-4 m/s (amplitude ~1e-6 m), and the
    /// period is measured over 20 cycles by zero crossings. Errors: RK4 (omega dt)^4 / 120 ~
    /// 1e-13, the amplitude's nonlinearity (A X / V)^2 ~ 1e-10, the crossing interpolation
    /// O(dt^3) at an inflection: 1e-7 relative bounds the comparison with margin.
    #[test]
    fn a_locked_cylinder_rings_at_the_oil_column_frequency_of_its_pressure() {
        let mut c = cylinder();
        c.bulk_modulus = BulkModulus::Polynomial {
            a: 7.0e-10,
            b: -1.0e-18,
        };
        c.leakage = 0.0;
        c.viscous_friction = 0.0;
        c.coulomb_friction = 0.0;
        let (m, y0, force) = (2000.0, 2.4, 8.0e4);
        let [pa0, pb0] = initial_pressures(&c, force, y0);
        let (va, vb) = c.volumes(y0);
        let k = bulk_modulus(&c, pa0) * c.piston_area.powi(2) / va
            + bulk_modulus(&c, pb0) * c.rod_side_area.powi(2) / vb;
        let omega = (k / m).sqrt();
        assert!(
            bulk_modulus(&c, pa0) > 1.03 * bulk_modulus(&c, 0.0),
            "the test must see beta(p)"
        );
        // State (y, v, p_A, p_B); the valve closed (proportional, x = 0), the load F0 on it.
        let rate = |s: [f64; 4]| -> [f64; 4] {
            let (dpa, dpb) = pressure_rates(&c, 0.0, s[2], s[3], s[0], s[1]);
            let f = drive_force(&c, s[2], s[3], s[0], s[1]) - force;
            [s[1], f / m, dpa, dpb]
        };
        let period = 2.0 * std::f64::consts::PI / omega;
        let dt = period / 2000.0;
        let add = |a: [f64; 4], b: [f64; 4], h: f64| -> [f64; 4] {
            std::array::from_fn(|i| a[i] + h * b[i])
        };
        let mut s = [y0, 1e-4, pa0, pb0];
        let mut t = 0.0;
        let mut crossings = Vec::new();
        while crossings.len() < 41 {
            let k1 = rate(s);
            let k2 = rate(add(s, k1, 0.5 * dt));
            let k3 = rate(add(s, k2, 0.5 * dt));
            let k4 = rate(add(s, k3, dt));
            let next: [f64; 4] = std::array::from_fn(|i| {
                s[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            });
            let (before, after) = (s[0] - y0, next[0] - y0);
            if t > 0.0 && before * after < 0.0 {
                crossings.push(t + dt * before / (before - after));
            }
            s = next;
            t += dt;
        }
        let measured = (crossings[40] - crossings[0]) / 20.0;
        assert!(
            ((measured - period) / period).abs() < 1e-7,
            "measured {measured} s, analytic {period} s"
        );
        // The model's own oil-column stiffness is the same k.
        let model = c.oil_column_stiffness(y0, [pa0, pb0]);
        assert!(((model - k) / k).abs() < 1e-14, "{model} vs {k}");
    }

    /// A symmetric cylinder (A_A = A_B = A) on the open-centre orifice valve, without leakage:
    /// the holding state is the closed form. Each chamber is at rest when its meter-in and
    /// meter-out flows balance, a_in^2 (p_S - p) = a_out^2 (p - p_T); for A and B together with
    /// these mirrored edges that gives p_A + p_B = p_S + p_T, so p_A,B = (p_S + p_T +- F/A) / 2,
    /// and in A ((0.1 + x) / (0.1 - x))^2 = (p_A - p_T) / (p_S - p_A), so x = 0.1 (s - 1) / (s + 1)
    /// with s = sqrt((p_A - p_T) / (p_S - p_A)). Newton stops at scaled residuals of 1e-12 (of
    /// p_S A in force, of the valve's flow in the flows) and the regularization at dp_r = 1 Pa
    /// changes the roots by < 1e-13 relative: 1e-9 of p_S and 1e-9 in x bound the comparison.
    #[test]
    fn the_holding_spool_of_a_symmetric_cylinder_is_the_closed_form() {
        let mut c = cylinder();
        c.piston_area = 5e-3;
        c.rod_side_area = 5e-3;
        c.leakage = 0.0;
        c.regularization_pressure = 1.0;
        c.tank_pressure = 5e5;
        c.valve = open_centre(1e-4);
        c.validate("cylinders[1].drive").unwrap();
        let (ps, pt, area) = (c.supply_pressure, c.tank_pressure, c.piston_area);
        for force in [2e4, -3e4, 0.0] {
            let pa = (ps + pt + force / area) / 2.0;
            let pb = (ps + pt - force / area) / 2.0;
            let s = ((pa - pt) / (ps - pa)).sqrt();
            let x = 0.1 * (s - 1.0) / (s + 1.0);
            for commanded in [false, true] {
                let mut h = c.clone();
                if commanded {
                    h.position_gain = None;
                    h.velocity_feedforward = None;
                    h.flow_feedforward = None;
                    h.command = Some(OpenLoopCommand {
                        offsets: vec![[0.0, 0.0]],
                    });
                }
                let r = rest_state(&h, force, 2.4).unwrap();
                assert!(
                    (r.pressures[0] - pa).abs() < 1e-9 * ps,
                    "{force}: {r:?} vs {pa}"
                );
                assert!(
                    (r.pressures[1] - pb).abs() < 1e-9 * ps,
                    "{force}: {r:?} vs {pb}"
                );
                assert!((r.spool - x).abs() < 1e-9, "{force}: {} vs {x}", r.spool);
                let expected_error = if commanded {
                    0.0
                } else {
                    r.spool / h.position_gain()
                };
                assert_eq!(r.position_error, expected_error);
            }
        }
        // A pushing load needs the spool off the centre: the holding spool is not 0.
        let r = rest_state(&c, 2e4, 2.4).unwrap();
        assert!(r.spool > 0.01, "{r:?}");
    }

    /// Newton's holding state of the proportional valve with leakage is the closed form that
    /// `rest_state` uses for it (null pressure, the spool feeding the leakage), to the Newton
    /// tolerance: two ways to the same state.
    #[test]
    fn newtons_holding_state_agrees_with_the_proportional_closed_form() {
        let mut c = cylinder();
        c.tank_pressure = 3e5;
        for force in [4e4, -3e4] {
            let closed = rest_state(&c, force, 2.4).unwrap();
            let newton = holding_state(&c, force, 2.4).unwrap();
            for i in 0..2 {
                let d = (closed.pressures[i] - newton.pressures[i]).abs();
                assert!(d < 1e-9 * c.supply_pressure, "{closed:?} vs {newton:?}");
            }
            assert!(
                (closed.spool - newton.spool).abs() < 1e-9 * closed.spool.abs(),
                "{closed:?} vs {newton:?}"
            );
        }
        // A load the supply cannot carry is said by name.
        let mut weak = c.clone();
        weak.valve = open_centre(1e-4);
        weak.supply_pressure = 2.0e6;
        weak.relief_pressure = 2.5e6;
        weak.rod_pressure = 1e6;
        let e = rest_state(&weak, 4e4, 2.4).unwrap_err();
        assert!(
            matches!(e, RestStateError::PressureOutOfRange { .. }),
            "{e}"
        );
    }

    /// A closed centre without leakage starts closed with the rod-pressure start (nothing
    /// flows there), and nothing holding the spool starts centred.
    #[test]
    fn closed_centres_and_free_spools_start_centred() {
        let mut c = cylinder();
        c.leakage = 0.0;
        c.valve = Valve::Orifice(OrificeValve {
            discharge_coefficient: 0.7,
            oil_density: 870.0,
            pa: vec![[0.0, 0.0], [1.0, 4e-5]],
            at: vec![[-1.0, 4e-5], [0.0, 0.0]],
            pb: vec![[-1.0, 4e-5], [0.0, 0.0]],
            bt: vec![[0.0, 0.0], [1.0, 4e-5]],
        });
        let r = rest_state(&c, 4e4, 2.4).unwrap();
        assert_eq!(r.spool, 0.0);
        assert_eq!(r.pressures, initial_pressures(&c, 4e4, 2.4));
        // With leakage Newton finds the opening that feeds it, on the loaded side.
        c.leakage = 1e-12;
        let r = rest_state(&c, 4e4, 2.4).unwrap();
        assert!(r.spool > 0.0 && r.spool < 0.01, "{r:?}");
        let (dpa, dpb) = pressure_rates(&c, r.spool, r.pressures[0], r.pressures[1], 2.4, 0.0);
        let scale = bulk_modulus(&c, 0.0) * 1e-3 / c.volumes(2.4).0;
        assert!(
            dpa.abs() < 1e-9 * scale && dpb.abs() < 1e-9 * scale,
            "{dpa} {dpb}"
        );
        let mut free = c.clone();
        free.valve = open_centre(1e-4);
        free.position_gain = Some(0.0);
        let r = rest_state(&free, 4e4, 2.4).unwrap();
        assert_eq!((r.spool, r.position_error), (0.0, 0.0));
    }

    /// Without a spool lag the flows see the command itself and the spool state stays; without
    /// dead volume a chamber is floored at the oil of 1 mm of stroke.
    #[test]
    fn no_spool_lag_and_no_dead_volume() {
        let mut c = cylinder();
        c.valve_time_constant = 0.0;
        let state = HydraulicState {
            pressures: [5e6, 2e6],
            spool: 0.1,
            filtered_signal: 0.0,
        };
        let mut dw = [0.0; STATES];
        state.write_rates(&c, 2.4, 0.05, 0.3, 0.0, &mut dw);
        let (dpa, dpb) = pressure_rates(&c, 0.3, 5e6, 2e6, 2.4, 0.05);
        assert_eq!(dw[0], dpa / PRESSURE_SCALE);
        assert_eq!(dw[1], dpb / PRESSURE_SCALE);
        assert_eq!(dw[2], 0.0);
        c.dead_volume_piston = 0.0;
        c.dead_volume_rod = 0.0;
        let (va, _) = c.volumes(c.closed_length - 1e-3);
        assert_eq!(va, c.piston_area * ZERO_DEAD_VOLUME_STROKE);
        let (va, vb) = c.volumes(c.closed_length + c.stroke);
        assert_eq!(va, c.piston_area * c.stroke);
        assert_eq!(vb, c.rod_side_area * ZERO_DEAD_VOLUME_STROKE);
        let (va, _) = c.volumes(c.closed_length + 0.5);
        assert_eq!(va, c.piston_area * 0.5);
    }
}
