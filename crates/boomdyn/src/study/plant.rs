//! A scenario as a plant that a master steps from outside (a co-simulation, the FMU): the case
//! of the scenario's formulation with its drives, set up as [`super::run::run`] sets it up
//! (equilibrium start, hydraulic rest states, shaper), advanced from communication point to
//! communication point with its inputs held in between.
//!
//! Inputs, per cylinder and by drive (each replaces the scenario's own behaviour from the
//! moment it is first set, and holds until it is set again):
//! - hydraulic: the valve command u (saturated to [-1, 1]), replacing the position controller
//!   (and active damping and the emergency stop) of that cylinder;
//! - stroke: the reference length y_ref (m), held with zero rate;
//! - passive: a force (N) added to the preload f0.
//!
//! [`Parameter`]s are scenario fields that a master may change before it builds the plant.
//! Time starts at t = 0 with the scenario's manoeuvre. [`Plant::advance_to`] integrates
//! with the adaptive method of the scenario and ends exactly at the requested time (see
//! `solve::stepper` for how the solver is kept across communication points).

use super::case::Drives;
use super::scenario::{Scenario, ScenarioError};
use crate::model::Drive;
use crate::simulation::{ArmSystem, Sample, Sampler};
use crate::solve::{stepper, SolveError, SolverSettings, SolverStatistics, Stepper};
use std::rc::Rc;

/// The kind of a cylinder's drive, which decides its input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DriveKind {
    /// The seed's passive law; input: a force offset on f0.
    Passive,
    /// An ideal servo; input: the reference length.
    Stroke,
    /// A valve-controlled cylinder; input: the valve command.
    Hydraulic,
}

impl DriveKind {
    /// Name as in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            DriveKind::Passive => "passive",
            DriveKind::Stroke => "stroke",
            DriveKind::Hydraulic => "hydraulic",
        }
    }
}

/// The channels of a plant: modes per boom and the drive of each cylinder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlantLayout {
    /// Number of Ritz modes of each boom, from the turret outwards (0 in the rigid formulation).
    pub modes: Vec<usize>,
    /// Drive of each cylinder, in scenario order.
    pub drives: Vec<DriveKind>,
}

/// A scenario field that may be changed before a plant is built from the scenario.
/// Indices count from 0 here and from 1 in [`Parameter::name`], as in the scenario's messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Parameter {
    /// `platform.mass` (kg).
    PlatformMass,
    /// `boom[k].damping_ratio` of boom `boom` (structural damping ratio of every mode).
    DampingRatio {
        /// Boom index from 0.
        boom: usize,
    },
    /// `solver.rtol`, the relative tolerance of the local error.
    Rtol,
    /// `cylinder[j].position_gain` of hydraulic cylinder `cylinder` (1/m).
    PositionGain {
        /// Cylinder index from 0.
        cylinder: usize,
    },
}

impl Parameter {
    /// Every parameter of a plant with `layout`, in the order above.
    pub fn all(layout: &PlantLayout) -> Vec<Parameter> {
        let mut all = vec![Parameter::PlatformMass];
        all.extend((0..layout.modes.len()).map(|boom| Parameter::DampingRatio { boom }));
        all.push(Parameter::Rtol);
        all.extend(
            (0..layout.drives.len())
                .filter(|&j| layout.drives[j] == DriveKind::Hydraulic)
                .map(|cylinder| Parameter::PositionGain { cylinder }),
        );
        all
    }

    /// Its name, e.g. `boom[2].damping_ratio` (numbers from 1).
    pub fn name(self) -> String {
        match self {
            Parameter::PlatformMass => "platform.mass".into(),
            Parameter::DampingRatio { boom } => format!("boom[{}].damping_ratio", boom + 1),
            Parameter::Rtol => "solver.rtol".into(),
            Parameter::PositionGain { cylinder } => {
                format!("cylinder[{}].position_gain", cylinder + 1)
            }
        }
    }

    /// Its SI unit (`1` for none).
    pub fn unit(self) -> &'static str {
        match self {
            Parameter::PlatformMass => "kg",
            Parameter::DampingRatio { .. } | Parameter::Rtol => "1",
            Parameter::PositionGain { .. } => "1/m",
        }
    }

    /// Its value in `scenario`; `None` if the scenario has no such boom or hydraulic cylinder.
    pub fn get(self, scenario: &Scenario) -> Option<f64> {
        match self {
            Parameter::PlatformMass => Some(scenario.platform.mass),
            Parameter::DampingRatio { boom } => scenario.booms.get(boom).map(|b| b.damping_ratio),
            Parameter::Rtol => Some(scenario.solver.rtol),
            Parameter::PositionGain { cylinder } => match scenario.cylinders.get(cylinder) {
                Some(c) => match &c.drive {
                    Drive::Hydraulic(h) => Some(h.position_gain()),
                    _ => None,
                },
                None => None,
            },
        }
    }

    /// Set it to `value` in `scenario` (checked when a plant is built from it); false if the
    /// scenario has no such boom or hydraulic cylinder.
    pub fn set(self, scenario: &mut Scenario, value: f64) -> bool {
        match self {
            Parameter::PlatformMass => scenario.platform.mass = value,
            Parameter::DampingRatio { boom } => match scenario.booms.get_mut(boom) {
                Some(b) => b.damping_ratio = value,
                None => return false,
            },
            Parameter::Rtol => scenario.solver.rtol = value,
            Parameter::PositionGain { cylinder } => match scenario.cylinders.get_mut(cylinder) {
                Some(c) => match &mut c.drive {
                    Drive::Hydraulic(h) => h.position_gain = Some(value),
                    _ => return false,
                },
                None => return false,
            },
        }
        true
    }
}

/// Why a plant refused a call.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// The scenario is invalid or cannot be set up.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// No such cylinder.
    #[error("cylinder[{cylinder}]: the scenario has {count} cylinders")]
    NoCylinder {
        /// Cylinder number, from 1.
        cylinder: usize,
        /// Cylinders of the scenario.
        count: usize,
    },
    /// The input does not belong to the cylinder's drive.
    #[error(
        "cylinder[{cylinder}].{input}: the cylinder has a {drive} drive; expected a {needed} one"
    )]
    WrongDrive {
        /// Cylinder number, from 1.
        cylinder: usize,
        /// The input's name.
        input: &'static str,
        /// The cylinder's drive.
        drive: &'static str,
        /// The drive the input needs.
        needed: &'static str,
    },
    /// An input or a step that is not a finite number.
    #[error("{name} = {value}: expected a finite number")]
    NonFinite {
        /// What was set.
        name: String,
        /// The value given.
        value: f64,
    },
    /// A step that does not go forward.
    #[error("advance to t = {to} s from t = {from} s: expected a later time")]
    Backwards {
        /// Time reached (s).
        from: f64,
        /// Time asked for (s).
        to: f64,
    },
    /// The solver failed; the plant stays at the last communication point.
    #[error(transparent)]
    Solve(#[from] SolveError),
}

/// The state of a plant at a communication point, to return to with [`Plant::restore`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlantState {
    t: f64,
    x: Vec<f64>,
    valve_commands: Vec<Option<f64>>,
    reference_lengths: Vec<Option<f64>>,
    force_offsets: Vec<f64>,
}

impl PlantState {
    /// Its time (s).
    pub fn time(&self) -> f64 {
        self.t
    }
}

/// A scenario's case stepped from outside: see the module documentation.
pub struct Plant {
    system: Rc<ArmSystem>,
    stepper: Box<dyn Stepper>,
    settings: SolverSettings,
    sampler: Sampler,
    layout: PlantLayout,
    /// Whether an input changed since the last step.
    inputs_changed: bool,
    /// The end of the run, if known (s).
    stop_time: Option<f64>,
}

impl Plant {
    /// Validate `scenario` and set up its formulation with its drives, at t = 0; `origin`
    /// names the scenario in errors.
    pub fn new(scenario: &Scenario, origin: &str) -> Result<Plant, PlantError> {
        let setup = |source| ScenarioError::Setup {
            origin: origin.to_string(),
            source,
        };
        let prepared = scenario.prepare(origin)?;
        let case = prepared
            .case(prepared.formulation, Drives::AsGiven)
            .map_err(setup)?;
        super::run::refuse_failing_start(scenario, origin, &case)?;
        let system = ArmSystem::driven(case.model, case.actuation)
            .map_err(|e| setup(super::CaseError::Simulation(e)))?;
        let system = Rc::new(system);
        let settings = system.resolved(&prepared.solver);
        let stepper = stepper(system.clone(), 0.0, &case.x0, &settings)?;
        let model = system.model();
        let layout = PlantLayout {
            modes: model.booms.iter().map(|b| b.modes).collect(),
            drives: model
                .cylinders
                .iter()
                .map(|c| match c.drive {
                    Drive::Passive {} => DriveKind::Passive,
                    Drive::Stroke {} => DriveKind::Stroke,
                    Drive::Hydraulic(_) => DriveKind::Hydraulic,
                })
                .collect(),
        };
        Ok(Plant {
            // A plant samples for as long as its master steps it.
            sampler: Sampler::new(system.clone(), usize::MAX),
            system,
            stepper,
            settings,
            layout,
            inputs_changed: false,
            stop_time: None,
        })
    }

    /// Its channels: modes per boom, drive per cylinder.
    pub fn layout(&self) -> &PlantLayout {
        &self.layout
    }

    /// The integration method used (the scenario's, `auto` resolved).
    pub fn method(&self) -> &'static str {
        self.settings.method.name()
    }

    /// Time reached t (s).
    pub fn time(&self) -> f64 {
        self.stepper.time()
    }

    /// Work done by the solver so far.
    pub fn statistics(&self) -> SolverStatistics {
        self.stepper.statistics()
    }

    fn check_input(
        &self,
        cylinder: usize,
        input: &'static str,
        needed: DriveKind,
        value: f64,
    ) -> Result<(), PlantError> {
        let count = self.layout.drives.len();
        let drive = *self
            .layout
            .drives
            .get(cylinder)
            .ok_or(PlantError::NoCylinder {
                cylinder: cylinder + 1,
                count,
            })?;
        if drive != needed {
            return Err(PlantError::WrongDrive {
                cylinder: cylinder + 1,
                input,
                drive: drive.name(),
                needed: needed.name(),
            });
        }
        if !value.is_finite() {
            return Err(PlantError::NonFinite {
                name: format!("cylinder[{}].{input}", cylinder + 1),
                value,
            });
        }
        Ok(())
    }

    /// Replace the controller of hydraulic cylinder `cylinder` (from 0) by the valve command
    /// `u` (fraction of the rated opening, saturated to [-1, 1]) from now on.
    pub fn set_valve_command(&mut self, cylinder: usize, u: f64) -> Result<(), PlantError> {
        self.check_input(cylinder, "valve_command", DriveKind::Hydraulic, u)?;
        let external = &self.system.actuation().external;
        self.inputs_changed |= external.valve_command(cylinder) != Some(u);
        external.set_valve_command(cylinder, u);
        Ok(())
    }

    /// Hold stroke cylinder `cylinder` (from 0) at the reference length `y` (m) from now on.
    pub fn set_reference_length(&mut self, cylinder: usize, y: f64) -> Result<(), PlantError> {
        self.check_input(cylinder, "reference_length", DriveKind::Stroke, y)?;
        let external = &self.system.actuation().external;
        self.inputs_changed |= external.reference_length(cylinder) != Some(y);
        external.set_reference_length(cylinder, y);
        Ok(())
    }

    /// Add `f` (N) to the preload f0 of passive cylinder `cylinder` (from 0) from now on.
    pub fn set_force_offset(&mut self, cylinder: usize, f: f64) -> Result<(), PlantError> {
        self.check_input(cylinder, "force_offset", DriveKind::Passive, f)?;
        let external = &self.system.actuation().external;
        self.inputs_changed |= external.force_offset(cylinder) != f;
        external.set_force_offset(cylinder, f);
        Ok(())
    }

    /// The input of cylinder `cylinder` (from 0) as set, if it was: valve command, reference
    /// length (m) or force offset (N), by its drive.
    pub fn input(&self, cylinder: usize) -> Option<f64> {
        let external = &self.system.actuation().external;
        match self.layout.drives.get(cylinder)? {
            DriveKind::Hydraulic => external.valve_command(cylinder),
            DriveKind::Stroke => external.reference_length(cylinder),
            DriveKind::Passive => Some(external.force_offset(cylinder)),
        }
    }

    /// Tell the plant where the whole run ends (s): its solver then shortens the step that
    /// would pass it, as [`super::run::run`] ends its last step at the end time, so that a plant
    /// stepped to there with inputs unset gives the very samples of the run.
    pub fn set_stop_time(&mut self, t: f64) {
        self.stop_time = Some(t);
        self.stepper.set_stop_time(t);
    }

    /// Integrate with the inputs held from [`Plant::time`] to `t_end` (s), ending exactly there.
    /// On a solver failure the plant cannot go on (restore a saved state or build a new one).
    pub fn advance_to(&mut self, t_end: f64) -> Result<(), PlantError> {
        let from = self.time();
        if !t_end.is_finite() {
            return Err(PlantError::NonFinite {
                name: "t_end".into(),
                value: t_end,
            });
        }
        if t_end <= from {
            return Err(PlantError::Backwards { from, to: t_end });
        }
        let changed = std::mem::take(&mut self.inputs_changed);
        self.stepper.advance(t_end, changed)?;
        Ok(())
    }

    /// [`Plant::advance_to`] `time() + h`, h in s.
    pub fn step(&mut self, h: f64) -> Result<(), PlantError> {
        self.advance_to(self.time() + h)
    }

    /// The outputs at [`Plant::time`] with the inputs as set now.
    pub fn outputs(&mut self) -> &Sample {
        let t = self.stepper.time();
        self.sampler.sample(t, self.stepper.state())
    }

    /// The state to come back to with [`Plant::restore`]: time, solver state and inputs.
    pub fn save(&self) -> PlantState {
        let external = &self.system.actuation().external;
        let n = self.layout.drives.len();
        PlantState {
            t: self.time(),
            x: self.stepper.state().to_vec(),
            valve_commands: (0..n).map(|j| external.valve_command(j)).collect(),
            reference_lengths: (0..n).map(|j| external.reference_length(j)).collect(),
            force_offsets: (0..n).map(|j| external.force_offset(j)).collect(),
        }
    }

    /// Go back (or forward) to a state saved from this plant; the solver starts anew there.
    pub fn restore(&mut self, state: &PlantState) -> Result<(), PlantError> {
        let external = &self.system.actuation().external;
        for (j, &f) in state.force_offsets.iter().enumerate() {
            external.set_force_offset(j, f);
        }
        external.restore(&state.valve_commands, &state.reference_lengths);
        self.stepper = stepper(self.system.clone(), state.t, &state.x, &self.settings)?;
        if let Some(t) = self.stop_time {
            self.stepper.set_stop_time(t);
        }
        self.inputs_changed = false;
        Ok(())
    }
}
