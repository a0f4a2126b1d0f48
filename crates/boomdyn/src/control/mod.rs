//! Driving the arm: manoeuvres (reference lengths of the cylinders), motion profiles, input
//! shaping, and the valve command of the hydraulic drives with optional active damping.
//!
//! The valve command of a hydraulic cylinder is a position controller with velocity
//! feed-forward, minus the high-passed feedback of a measurable vibration signal s:
//!   u = sat( K_p (y_ref - y) + u_ff - g (s - s_f) ),   T_hp s_f' = s - s_f,
//! with u_ff = K_ff y_ref' or, with `flow_feedforward`, the inverse valve model
//! u_ff = A v / (K_v sqrt(dp_meter-in)) at the measured pressures for the rate
//! v = y_ref' + tau y_ref'' that the spool (time constant tau) reaches when it lags by tau,
//! saturated to [-1, 1]; s is the cylinder's load force p_A A_A - p_B A_B (N) or the bending
//! moment EI v''(l/2) at the middle of the boom that carries the rod end (N m). The high pass
//! (s - s_f) lets the slow changes of the static load through without a command, so the
//! feedback only acts on vibration. A cylinder with an open-loop command has no controller:
//! u = sat( x_hold + offset(t) - g (s - s_f) ), with the holding spool x_hold of its static start
//! and the command's piecewise-linear offsets. After an emergency stop u = 0.
//!
//! A master outside the scenario (a co-simulation, see [`crate::study::plant`]) may override
//! each cylinder's drive through `ExternalInputs`: the valve command u of a hydraulic cylinder
//! (replacing the controller above, saturated to [-1, 1]), the reference length of a stroke
//! drive (held, with zero rate and acceleration) and a force offset added to f0 of a passive one.

pub(crate) mod compensation;
pub(crate) mod manoeuvre;
pub(crate) mod profile;
pub(crate) mod shaping;

pub use compensation::Compensation;
pub(crate) use compensation::Correction;
pub(crate) use manoeuvre::Reference;
pub use manoeuvre::{CylinderPlan, Manoeuvre, ReferenceError, Segment};
pub use profile::{Profile, ProfileError};
pub use shaping::ShaperError;
pub(crate) use shaping::{Shaper, ShaperKind};

use crate::dynamics::Scalar;
use crate::model::{HydraulicCylinder, Model};
use serde::{Deserialize, Serialize};
use std::cell::Cell;

/// The signal fed back by active damping.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DampingSignal {
    /// The cylinder's load force p_A A_A - p_B A_B (N), from its two pressure sensors.
    Pressure,
    /// The bending moment at mid-span of the boom carrying the rod end (N m), from a strain
    /// gauge there: EI sum_p q_p phi_p''(l/2).
    Strain,
}

/// Active damping: feedback of a vibration signal into the valve commands.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActiveDamping {
    /// Which signal is fed back.
    pub signal: DampingSignal,
    /// Gain g of each cylinder, in cylinder order (valve opening per N or per N m); passive
    /// and stroke cylinders ignore theirs.
    pub gains: Vec<f64>,
    /// Time constant T_hp of the high-pass filter (s).
    pub highpass_time: f64,
}

/// Input shaping of the references.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ShaperChoice {
    /// No shaping.
    #[default]
    None,
    /// Zero vibration (two impulses, half a period).
    Zv,
    /// Zero vibration and derivative (three impulses, one period).
    Zvd,
    /// Extra insensitive, 5 % vibration tolerance (three impulses, one period).
    Ei,
}

impl std::str::FromStr for ShaperChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        ShaperChoice::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| {
                format!("shaper = \"{s}\": expected \"none\", \"zv\", \"zvd\" or \"ei\"")
            })
    }
}

impl ShaperChoice {
    /// All choices, "none" first.
    pub const ALL: [ShaperChoice; 4] = [
        ShaperChoice::None,
        ShaperChoice::Zv,
        ShaperChoice::Zvd,
        ShaperChoice::Ei,
    ];

    /// The shaper kind, if any.
    pub fn kind(self) -> Option<ShaperKind> {
        match self {
            ShaperChoice::None => None,
            ShaperChoice::Zv => Some(ShaperKind::Zv),
            ShaperChoice::Zvd => Some(ShaperKind::Zvd),
            ShaperChoice::Ei => Some(ShaperKind::Ei),
        }
    }

    /// Name used in files.
    pub fn name(self) -> &'static str {
        match self {
            ShaperChoice::None => "none",
            ShaperChoice::Zv => "zv",
            ShaperChoice::Zvd => "zvd",
            ShaperChoice::Ei => "ei",
        }
    }
}

/// Vibration control settings of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlSettings {
    /// Input shaper applied to every reference, tuned by the modal analysis of the final pose.
    #[serde(default)]
    pub shaper: ShaperChoice,
    /// How many of the lowest modes the shaper cancels (shapers convolved), >= 1.
    #[serde(default = "one")]
    pub shaped_modes: usize,
    /// Active damping, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub active_damping: Option<ActiveDamping>,
    /// Compensation of the references for the deflection of the arm, applied after shaping.
    #[serde(default, skip_serializing_if = "Compensation::is_none")]
    pub compensation: Compensation,
}

fn one() -> usize {
    1
}

impl Default for ControlSettings {
    fn default() -> Self {
        ControlSettings {
            shaper: ShaperChoice::None,
            shaped_modes: 1,
            active_damping: None,
            compensation: Compensation::None,
        }
    }
}

/// Everything that drives a compiled model in time: the references of the driven cylinders and
/// the active damping (the solver states of the drives are laid out by
/// [`crate::simulation::StateLayout`]).
#[derive(Debug, Clone)]
pub(crate) struct Actuation {
    /// Reference of each cylinder (holding its initial length when it has no plan); passive
    /// cylinders ignore theirs.
    pub references: Vec<Reference>,
    /// Active damping, if any.
    pub active_damping: Option<ActiveDamping>,
    /// Strain-signal coefficients of each cylinder: (coordinate index, EI phi_p''(l/2)).
    strain_coefficients: Vec<Vec<(usize, f64)>>,
    /// Inputs set from outside the scenario; none set by default.
    pub external: ExternalInputs,
    /// The holding spool position of each cylinder found by the static start (0 for those
    /// without one): the base of an open-loop command's offsets.
    pub holding_spools: Vec<f64>,
}

/// Drive inputs set from outside the scenario, one entry per cylinder, each held until it is
/// set again. They are cells so that a master can change them between communication points
/// while the system is shared with its integrator; nothing set means the scenario's own
/// behaviour.
#[derive(Debug, Clone, Default)]
pub(crate) struct ExternalInputs {
    valve_command: Vec<Cell<Option<f64>>>,
    reference_length: Vec<Cell<Option<f64>>>,
    force_offset: Vec<Cell<f64>>,
}

impl ExternalInputs {
    /// Nothing overridden, for `cylinders` cylinders.
    fn none(cylinders: usize) -> ExternalInputs {
        ExternalInputs {
            valve_command: vec![Cell::new(None); cylinders],
            reference_length: vec![Cell::new(None); cylinders],
            force_offset: vec![Cell::new(0.0); cylinders],
        }
    }

    /// Replace cylinder `j`'s controller by the valve command `u` (saturated to [-1, 1]).
    pub fn set_valve_command(&self, j: usize, u: f64) {
        self.valve_command[j].set(Some(u));
    }

    /// The valve command set for cylinder `j`, if any.
    pub fn valve_command(&self, j: usize) -> Option<f64> {
        self.valve_command[j].get()
    }

    /// Replace cylinder `j`'s reference by the fixed length `y` (m).
    pub fn set_reference_length(&self, j: usize, y: f64) {
        self.reference_length[j].set(Some(y));
    }

    /// The reference length set for cylinder `j` (m), if any.
    pub fn reference_length(&self, j: usize) -> Option<f64> {
        self.reference_length[j].get()
    }

    /// Add `f` (N) to cylinder `j`'s preload f0.
    pub fn set_force_offset(&self, j: usize, f: f64) {
        self.force_offset[j].set(f);
    }

    /// Set the valve commands and reference lengths of every cylinder as given (None: not
    /// overridden).
    pub fn restore(&self, valve_commands: &[Option<f64>], reference_lengths: &[Option<f64>]) {
        for (cell, &u) in self.valve_command.iter().zip(valve_commands) {
            cell.set(u);
        }
        for (cell, &y) in self.reference_length.iter().zip(reference_lengths) {
            cell.set(y);
        }
    }

    /// The force offset of cylinder `j` (N), 0 unless set.
    pub fn force_offset(&self, j: usize) -> f64 {
        self.force_offset[j].get()
    }
}

impl Actuation {
    /// Actuation of `model` with the given references (one per cylinder, checked when a system is
    /// made of them) and active damping.
    pub fn new(
        model: &Model,
        references: Vec<Reference>,
        active_damping: Option<ActiveDamping>,
    ) -> Actuation {
        let strain_coefficients = model
            .cylinders
            .iter()
            .map(|c| {
                let boom = c.ends.iter().rev().find_map(|e| match e {
                    crate::model::CylinderEnd::Boom { boom, .. } => Some(*boom),
                    _ => None,
                });
                let Some(k) = boom else { return Vec::new() };
                let b = &model.booms[k];
                (0..b.modes)
                    .map(|p| {
                        let curvature = model.mode_shape(k, p, 0.5 * b.length).curvature;
                        (b.mode_offset + p, b.bending_stiffness * curvature)
                    })
                    .collect()
            })
            .collect();
        Actuation {
            references,
            active_damping,
            strain_coefficients,
            external: ExternalInputs::none(model.cylinders.len()),
            holding_spools: vec![0.0; model.cylinders.len()],
        }
    }

    /// (y_ref, y_ref', y_ref'') of cylinder `cylinder` at time `t` (s): its reference, or the
    /// overriding length held with zero rate and acceleration (m, m/s, m/s^2).
    pub fn stroke_reference(&self, cylinder: usize, t: f64) -> [f64; 3] {
        match self.external.reference_length(cylinder) {
            Some(y) => [y, 0.0, 0.0],
            None => self.references[cylinder].sample(t),
        }
    }

    /// Actuation that holds every driven cylinder at its length in `z0` (no manoeuvre).
    #[cfg(test)]
    pub fn holding(model: &Model, z0: &[f64]) -> Actuation {
        let mut ws = crate::dynamics::Workspace::new(model);
        let zero = vec![0.0; z0.len()];
        let references = model
            .cylinder_states(z0, &zero, &mut ws)
            .iter()
            .map(|s| Reference::hold(s.length))
            .collect();
        Actuation::new(model, references, None)
    }

    /// When the first reference starts moving (s); 0 without a manoeuvre.
    pub fn motion_start(&self) -> f64 {
        self.references
            .iter()
            .filter_map(Reference::motion_start)
            .fold(f64::INFINITY, f64::min)
            .min(self.motion_end())
    }

    /// When the last reference stops moving (s).
    pub fn motion_end(&self) -> f64 {
        self.references
            .iter()
            .map(Reference::motion_end)
            .fold(0.0, f64::max)
    }

    /// The damping signal of cylinder `cylinder` at pressures (Pa) and coordinates z.
    pub fn damping_signal<T: Scalar>(
        &self,
        cylinder: usize,
        h: &HydraulicCylinder,
        p: [T; 2],
        z: &[T],
    ) -> T {
        match self.active_damping.as_ref().map(|a| a.signal) {
            Some(DampingSignal::Pressure) => {
                crate::dynamics::hydraulics::pressure_force(h, p[0], p[1])
            }
            Some(DampingSignal::Strain) => self.strain_coefficients[cylinder]
                .iter()
                .map(|&(i, c)| z[i] * c)
                .sum(),
            None => T::zero(),
        }
    }

    /// Valve command u in [-1, 1] of hydraulic cylinder `cylinder` at time `t` (s), length
    /// `length` (m), chamber pressures `p` (Pa) and high-passed damping signal `highpassed`; the
    /// overriding command instead, once one is set.
    pub fn valve_command<T: Scalar>(
        &self,
        cylinder: usize,
        h: &HydraulicCylinder,
        t: f64,
        length: T,
        p: [T; 2],
        highpassed: T,
    ) -> T {
        if let Some(u) = self.external.valve_command(cylinder) {
            return T::from(u.clamp(-1.0, 1.0));
        }
        let r = &self.references[cylinder];
        if r.stopped(t) {
            return T::zero();
        }
        let gain = self
            .active_damping
            .as_ref()
            .and_then(|a| a.gains.get(cylinder).copied())
            .unwrap_or(0.0);
        if let Some(command) = &h.command {
            // Open loop: the holding spool plus the table's offset at t.
            let offset = crate::dynamics::hydraulics::piecewise_linear(&command.offsets, t);
            let u = self.holding_spools.get(cylinder).copied().unwrap_or(0.0) + offset;
            return (T::from(u) - highpassed * gain).clamp_real(-1.0, 1.0);
        }
        let [y_ref, rate_ref, acc_ref] = r.sample(t);
        let feedforward = if h.flow_feedforward() {
            // Lead the spool's first-order lag: command the rate it will reach tau later.
            let rate_ref = rate_ref + h.valve_time_constant * acc_ref;
            let kv = crate::dynamics::hydraulics::flow_coefficient(h);
            let floor = 1e5;
            let supply = T::from(h.supply_pressure);
            let (area, p_in) = if rate_ref >= 0.0 {
                (h.piston_area, p[0])
            } else {
                (h.rod_side_area, p[1])
            };
            T::from(area * rate_ref) / ((supply - p_in).max_real(floor).sqrt() * kv)
        } else {
            T::from(h.velocity_feedforward() * rate_ref)
        };
        ((T::from(y_ref) - length) * h.position_gain() + feedforward - highpassed * gain)
            .clamp_real(-1.0, 1.0)
    }
}
