//! One FMU instance, whatever the FMI version: the scenario read from the FMU's resources, its
//! parameters, the plant (`boomdyn::study::plant::Plant`) and the state machine of
//! Co-Simulation (instantiated, initialization mode, step mode, terminated, error).
//!
//! Parameters may be set until initialization ends; the plant is set up again from the
//! scenario with the new values before it is read or stepped. Inputs are held by the plant and
//! set again on a plant set up anew. Every message goes through the importer's logger.

use crate::description::{self, Output, Role, Variable};
use boomdyn::simulation::Sample;
use boomdyn::study::plant::{DriveKind, Plant, PlantError, PlantState};
use boomdyn::study::Scenario;
use std::path::Path;

/// The file in the FMU's `resources` folder that holds the scenario.
pub const SCENARIO_FILE: &str = "scenario.toml";

/// Status of a call, as both FMI versions number it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Done.
    Ok = 0,
    /// Done, with a message worth reading.
    Warning = 1,
    /// Refused; the instance goes on.
    Discard = 2,
    /// Failed; the instance can only be reset or freed.
    Error = 3,
}

/// Where the instance is in the Co-Simulation state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    Instantiated,
    Initialization,
    Step,
    Terminated,
    Error,
}

/// The logger of the importer: status and message.
pub type Logger = Box<dyn Fn(Status, &str)>;

/// A saved instance, for get/set FMU state.
#[derive(Debug, Clone)]
pub struct Snapshot {
    plant: PlantState,
    mode: Mode,
}

/// One instance.
pub struct Instance {
    log: Logger,
    /// The scenario as in the resources, for a reset.
    original: Scenario,
    /// The scenario with the parameters set so far.
    scenario: Scenario,
    origin: String,
    variables: Vec<Variable>,
    plant: Plant,
    /// The inputs as set (None: not set), per cylinder, to set again on a new plant.
    inputs: Vec<Option<f64>>,
    /// Whether parameters changed since the plant was set up.
    stale: bool,
    start_time: f64,
    /// The master's stop time (s), if it declared one.
    stop_time: Option<f64>,
    mode: Mode,
}

/// Why an instance could not be made.
pub type InstantiationError = String;

impl Instance {
    /// Read the scenario from `resources` (a folder), set it up and check that `token` is the
    /// one of this scenario's variables. `log` receives every message.
    pub fn new(token: &str, resources: &Path, log: Logger) -> Result<Instance, InstantiationError> {
        let path = resources.join(SCENARIO_FILE);
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(&path)
            .map_err(|e| format!("cannot read the scenario {origin}: {e}"))?;
        let scenario = Scenario::from_toml(&text, &origin).map_err(|e| e.to_string())?;
        let mut plant = Plant::new(&scenario, &origin).map_err(|e| e.to_string())?;
        let variables = variables_of(&scenario, &mut plant);
        let expected = description::token(&text, &variables);
        if expected != token {
            return Err(format!(
                "the instantiation token {token} is not that of the scenario in {origin} \
                 ({expected}): the model description and the resources do not belong together"
            ));
        }
        Ok(Instance {
            log,
            inputs: vec![None; plant.layout().drives.len()],
            original: scenario.clone(),
            scenario,
            origin,
            variables,
            plant,
            stale: false,
            start_time: 0.0,
            stop_time: None,
            mode: Mode::Instantiated,
        })
    }

    /// Log `message` with `status`.
    pub fn log(&self, status: Status, message: &str) {
        (self.log)(status, message)
    }

    /// Log an error, enter the error state and return [`Status::Error`].
    pub fn fail(&mut self, message: &str) -> Status {
        self.log(Status::Error, message);
        self.mode = Mode::Error;
        Status::Error
    }

    /// Log a refused call and return [`Status::Error`] (the instance goes on where the
    /// standard allows: the master may still reset or free it).
    pub fn refuse(&mut self, message: &str) -> Status {
        self.log(Status::Error, message);
        Status::Error
    }

    fn in_mode(&mut self, allowed: &[Mode], call: &str) -> Result<(), Status> {
        if allowed.contains(&self.mode) {
            Ok(())
        } else {
            let mode = self.mode;
            Err(self.refuse(&format!("{call} is not allowed in the state {mode:?}")))
        }
    }

    /// Set up the plant again if parameters changed, with the inputs set so far.
    fn fresh(&mut self) -> Result<(), Status> {
        if !self.stale {
            return Ok(());
        }
        match Plant::new(&self.scenario, &self.origin) {
            Ok(plant) => {
                self.plant = plant;
                self.stale = false;
                for j in 0..self.inputs.len() {
                    if let Some(value) = self.inputs[j] {
                        if let Err(e) = self.apply_input(j, value) {
                            return Err(self.fail(&e.to_string()));
                        }
                    }
                }
                Ok(())
            }
            Err(e) => Err(self.fail(&format!("the parameters set give no valid plant: {e}"))),
        }
    }

    fn apply_input(&mut self, j: usize, value: f64) -> Result<(), PlantError> {
        match self.plant.layout().drives[j] {
            DriveKind::Hydraulic => self.plant.set_valve_command(j, value),
            DriveKind::Stroke => self.plant.set_reference_length(j, value),
            DriveKind::Passive => self.plant.set_force_offset(j, value),
        }
    }

    /// Set the start time (s) before initialization (FMI 2's setupExperiment).
    pub fn set_start_time(&mut self, start_time: f64) -> Status {
        if let Err(s) = self.in_mode(&[Mode::Instantiated], "setupExperiment") {
            return s;
        }
        if !start_time.is_finite() {
            return self.refuse(&format!("startTime = {start_time}: expected a finite time"));
        }
        self.start_time = start_time;
        Status::Ok
    }

    /// The master's stop time (s), before initialization: the solver shortens the step that
    /// would pass it, as `boomdyn run` ends its last step at its end time.
    pub fn set_stop_time(&mut self, stop_time: f64) -> Status {
        let modes = [Mode::Instantiated, Mode::Initialization];
        if let Err(s) = self.in_mode(&modes, "setting the stop time") {
            return s;
        }
        if !stop_time.is_finite() {
            return self.refuse(&format!("stopTime = {stop_time}: expected a finite time"));
        }
        self.stop_time = Some(stop_time);
        Status::Ok
    }

    /// The start time (s): the FMU time of the scenario's t = 0.
    pub fn start_time(&self) -> f64 {
        self.start_time
    }

    /// Enter initialization mode at `start_time` (s), the time of t = 0 of the scenario.
    pub fn enter_initialization(&mut self, start_time: f64) -> Status {
        if let Err(s) = self.in_mode(&[Mode::Instantiated], "enterInitializationMode") {
            return s;
        }
        if !start_time.is_finite() {
            return self.refuse(&format!("startTime = {start_time}: expected a finite time"));
        }
        self.start_time = start_time;
        self.mode = Mode::Initialization;
        Status::Ok
    }

    /// Leave initialization mode: the plant is set up with the parameters as set.
    pub fn exit_initialization(&mut self) -> Status {
        if let Err(s) = self.in_mode(&[Mode::Initialization], "exitInitializationMode") {
            return s;
        }
        if let Err(s) = self.fresh() {
            return s;
        }
        if let Some(stop) = self.stop_time {
            self.plant.set_stop_time(stop - self.start_time);
        }
        self.mode = Mode::Step;
        Status::Ok
    }

    /// Terminate.
    pub fn terminate(&mut self) -> Status {
        if let Err(s) = self.in_mode(&[Mode::Step], "terminate") {
            return s;
        }
        self.mode = Mode::Terminated;
        Status::Ok
    }

    /// Back to the state after instantiation: the scenario's parameters, no inputs, t = 0.
    pub fn reset(&mut self) -> Status {
        self.scenario = self.original.clone();
        self.inputs.iter_mut().for_each(|i| *i = None);
        self.stale = true;
        self.start_time = 0.0;
        self.stop_time = None;
        self.mode = Mode::Instantiated;
        match self.fresh() {
            Ok(()) => Status::Ok,
            Err(s) => s,
        }
    }

    /// The values of the variables `vrs` into `values`.
    pub fn get(&mut self, vrs: &[u32], values: &mut [f64]) -> Status {
        let all = [
            Mode::Instantiated,
            Mode::Initialization,
            Mode::Step,
            Mode::Terminated,
            Mode::Error,
        ];
        if let Err(s) = self.in_mode(&all, "getReal") {
            return s;
        }
        if self.mode != Mode::Error {
            if let Err(s) = self.fresh() {
                return s;
            }
        }
        let time = self.start_time + self.plant.time();
        let mut sample: Option<Sample> = None;
        for (&vr, value) in vrs.iter().zip(values.iter_mut()) {
            let Some(v) = self.variables.get(vr as usize) else {
                let n = self.variables.len();
                return self.refuse(&format!(
                    "getReal: no variable has the value reference {vr} (0 to {})",
                    n - 1
                ));
            };
            *value = match v.role {
                Role::Time => time,
                Role::Input(j, _) => self.inputs[j].or(v.start).unwrap_or(0.0),
                Role::Parameter(p) => p.get(&self.scenario).unwrap_or(f64::NAN),
                Role::Output(o) => {
                    let s = sample.get_or_insert_with(|| self.plant.outputs().clone());
                    output(s, o)
                }
            };
        }
        Status::Ok
    }

    /// Set the variables `vrs` to `values`: inputs at any time before termination,
    /// parameters until initialization ends.
    pub fn set(&mut self, vrs: &[u32], values: &[f64]) -> Status {
        for (&vr, &value) in vrs.iter().zip(values) {
            let Some(v) = self.variables.get(vr as usize) else {
                return self.refuse(&format!(
                    "setReal: no variable has the value reference {vr}"
                ));
            };
            let name = v.name.clone();
            match v.role {
                Role::Input(j, _) => {
                    let modes = [Mode::Instantiated, Mode::Initialization, Mode::Step];
                    if let Err(s) = self.in_mode(&modes, "setting an input") {
                        return s;
                    }
                    if let Err(e) = self.apply_input(j, value) {
                        return self.refuse(&format!("setReal {name}: {e}"));
                    }
                    self.inputs[j] = Some(value);
                }
                Role::Parameter(p) => {
                    let modes = [Mode::Instantiated, Mode::Initialization];
                    if let Err(s) = self.in_mode(&modes, "setting a parameter") {
                        return s;
                    }
                    if !value.is_finite() {
                        return self.refuse(&format!("{name} = {value}: expected a finite number"));
                    }
                    if p.get(&self.scenario) != Some(value) {
                        p.set(&mut self.scenario, value);
                        self.stale = true;
                    }
                }
                Role::Time | Role::Output(_) => {
                    return self.refuse(&format!(
                        "setReal {name}: only inputs and parameters can be set"
                    ));
                }
            }
        }
        Status::Ok
    }

    /// Advance from the communication point `t` to `t + h` (s).
    pub fn do_step(&mut self, t: f64, h: f64) -> Status {
        if let Err(s) = self.in_mode(&[Mode::Step], "doStep") {
            return s;
        }
        let now = self.start_time + self.plant.time();
        if (t - now).abs() > 1e-9 * now.abs().max(1.0) {
            return self.refuse(&format!(
                "doStep from t = {t} s: the FMU is at t = {now} s (expected the same communication point)"
            ));
        }
        if !(h > 0.0 && h.is_finite()) {
            return self.refuse(&format!("doStep with h = {h} s: expected a step > 0"));
        }
        match self.plant.advance_to(t + h - self.start_time) {
            Ok(()) => Status::Ok,
            Err(e) => self.fail(&format!("doStep from t = {t} s by h = {h} s: {e}")),
        }
    }

    /// The time reached (s).
    pub fn time(&self) -> f64 {
        self.start_time + self.plant.time()
    }

    /// The state to come back to.
    pub fn save(&mut self) -> Result<Snapshot, Status> {
        self.fresh()?;
        Ok(Snapshot {
            plant: self.plant.save(),
            mode: self.mode,
        })
    }

    /// Come back to a saved state.
    pub fn restore(&mut self, snapshot: &Snapshot) -> Status {
        if let Err(s) = self.fresh() {
            return s;
        }
        match self.plant.restore(&snapshot.plant) {
            Ok(()) => {
                self.mode = snapshot.mode;
                for j in 0..self.inputs.len() {
                    self.inputs[j] = match self.plant.layout().drives[j] {
                        DriveKind::Passive => self.plant.input(j).filter(|&f| f != 0.0),
                        _ => self.plant.input(j),
                    };
                }
                Status::Ok
            }
            Err(e) => self.fail(&format!("setFMUState: {e}")),
        }
    }
}

/// The variables of `scenario` with its `plant` at t = 0 (for the inputs' start values).
pub fn variables_of(scenario: &Scenario, plant: &mut Plant) -> Vec<Variable> {
    let layout = plant.layout().clone();
    let sample = plant.outputs().clone();
    let starts: Vec<f64> = layout
        .drives
        .iter()
        .zip(&sample.cylinders)
        .map(|(d, c)| match d {
            DriveKind::Stroke => c.reference.unwrap_or(c.length),
            _ => 0.0,
        })
        .collect();
    description::variables(&layout, scenario, &starts)
}

/// The value of output `o` in `s`.
fn output(s: &Sample, o: Output) -> f64 {
    let hydraulic = |j: usize| s.cylinders[j].hydraulic.unwrap_or_default();
    match o {
        Output::PlatformX => s.platform.x,
        Output::PlatformY => s.platform.y,
        Output::PlatformAx => s.platform.ax,
        Output::PlatformAy => s.platform.ay,
        Output::Angle(k) => s.booms[k].angle,
        Output::AngularVelocity(k) => s.booms[k].angular_velocity,
        Output::Modal(k, p) => s.booms[k].q[p],
        Output::Length(j) => s.cylinders[j].length,
        Output::Velocity(j) => s.cylinders[j].velocity,
        Output::Force(j) => s.cylinders[j].force,
        Output::PressureA(j) => hydraulic(j).piston_pressure,
        Output::PressureB(j) => hydraulic(j).rod_pressure,
        Output::Spool(j) => hydraulic(j).spool,
    }
}
