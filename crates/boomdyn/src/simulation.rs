//! One simulation: a compiled model, an initial state, a solver, and the sampled outputs.
//!
//! The state handed to the solver is x = [z, z'] with x' = [z', M(z)^-1 f(z, z')]; every
//! sample adds the platform position and the cylinder lengths and forces.

use crate::dynamics::{DynamicsError, Workspace};
use crate::model::Model;
use crate::solve::{
    integrator, OdeSystem, OutputGrid, SolveError, SolverSettings, SolverStatistics,
};
use serde::Serialize;
use std::cell::{Cell, RefCell};
use std::rc::Rc;
use std::time::Instant;

/// The equations of motion as a first-order system for the solver.
pub struct ArmSystem {
    model: Model,
    workspace: RefCell<Workspace>,
    failure: Cell<Option<DynamicsError>>,
}

impl ArmSystem {
    /// Wrap a model.
    pub fn new(model: Model) -> ArmSystem {
        let workspace = RefCell::new(Workspace::new(&model));
        ArmSystem {
            model,
            workspace,
            failure: Cell::new(None),
        }
    }
}

impl OdeSystem for ArmSystem {
    fn dimension(&self) -> usize {
        2 * self.model.coordinates()
    }

    fn rhs(&self, _t: f64, x: &[f64], dxdt: &mut [f64]) {
        let nz = self.model.coordinates();
        let (z, zdot) = x.split_at(nz);
        let (dz, dzdot) = dxdt.split_at_mut(nz);
        dz.copy_from_slice(zdot);
        if x.iter().any(|v| !v.is_finite()) {
            dzdot.fill(f64::NAN);
            return;
        }
        let mut ws = self.workspace.borrow_mut();
        match self.model.accelerations(z, zdot, &mut ws, dzdot) {
            Ok(()) => self.failure.set(None),
            Err(e) => {
                self.failure.set(Some(e));
                dzdot.fill(f64::NAN);
            }
        }
    }

    fn failure(&self) -> Option<String> {
        self.failure.get().map(|e| e.to_string())
    }
}

/// Sampled outputs, column by column: `t`, `theta{k}`, `q{k}_{p}`, `dtheta{k}`, `dq{k}_{p}`,
/// `px`, `py`, then `y{j}`, `f{j}` for each cylinder (SI units, radians).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Timeseries {
    /// Column names.
    pub names: Vec<String>,
    /// Columns of equal length, in the order of `names`.
    pub columns: Vec<Vec<f64>>,
}

impl Timeseries {
    /// Empty series with the columns of `model`.
    pub fn for_model(model: &Model) -> Timeseries {
        let coords = model.coordinate_names();
        let mut names = vec!["t".to_string()];
        names.extend(coords.iter().cloned());
        names.extend(coords.iter().map(|c| format!("d{c}")));
        names.push("px".into());
        names.push("py".into());
        for j in 1..=model.cylinders.len() {
            names.push(format!("y{j}"));
            names.push(format!("f{j}"));
        }
        let columns = vec![Vec::new(); names.len()];
        Timeseries { names, columns }
    }

    /// The column named `name`, if any.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.columns[i].as_slice())
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.columns.first().map_or(0, Vec::len)
    }

    /// Whether no sample was taken.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The state x = [z, z'] of sample `i`.
    pub fn state(&self, i: usize, coordinates: usize) -> Vec<f64> {
        (1..=2 * coordinates).map(|c| self.columns[c][i]).collect()
    }
}

/// The outcome of one run: samples up to the end or up to the failure.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The samples.
    pub timeseries: Timeseries,
    /// Work done by the solver.
    pub statistics: SolverStatistics,
    /// Wall time of the integration (s).
    pub wall_time: f64,
    /// Name of the method used.
    pub method: &'static str,
    /// Why the run stopped early, if it did.
    pub failure: Option<SolveError>,
}

/// Integrate `model` from x(0) = `x0` = [z(0), z'(0)] over `grid` with `settings`.
///
/// `progress(t)` is called with each sample time. The result holds every sample taken, also when
/// the solver fails.
pub fn simulate(
    model: &Model,
    x0: &[f64],
    grid: OutputGrid,
    settings: &SolverSettings,
    progress: &mut dyn FnMut(f64),
) -> RunResult {
    let nz = model.coordinates();
    assert_eq!(x0.len(), 2 * nz, "x0 must hold z and z'");
    let system = Rc::new(ArmSystem::new(model.clone()));
    let mut series = Timeseries::for_model(model);
    let mut ws = Workspace::new(model);
    let mut acc = vec![0.0; nz];
    let min_damping = model
        .booms
        .iter()
        .zip(&model.arm.booms)
        .filter(|(b, _)| b.modes > 0)
        .map(|(_, a)| a.damping_ratio)
        .reduce(f64::min);
    let mut settings = *settings;
    settings.method = settings.method.resolve(min_damping);
    let settings = &settings;
    let method = integrator(settings.method);
    let start = Instant::now();
    let outcome = method.integrate(system, x0, grid, settings, &mut |t, x| {
        let (z, zdot) = x.split_at(nz);
        let cols = &mut series.columns;
        cols[0].push(t);
        for (i, v) in x.iter().enumerate() {
            cols[1 + i].push(*v);
        }
        let mut c = 1 + 2 * nz;
        let p = model.platform_position(z, &mut ws);
        let forces_ok = model.accelerations(z, zdot, &mut ws, &mut acc).is_ok();
        cols[c].push(p[0]);
        cols[c + 1].push(p[1]);
        c += 2;
        for s in &ws.cylinders {
            cols[c].push(s.length);
            cols[c + 1].push(if forces_ok { s.force } else { f64::NAN });
            c += 2;
        }
        progress(t);
    });
    let wall_time = start.elapsed().as_secs_f64();
    let (statistics, failure) = match outcome {
        Ok(s) => (s, None),
        Err(f) => (f.statistics, Some(f.error)),
    };
    RunResult {
        timeseries: series,
        statistics,
        wall_time,
        method: method.name(),
        failure,
    }
}
