//! One simulation: a compiled model, its actuation, an initial state, a solver, and the
//! sampled outputs.
//!
//! The state handed to the solver is x = [z, z', w] with x' = [z', z'', w']: z'' from
//! [`Model::accelerations`] (stroke constraints included) and w the actuator states of the
//! hydraulic cylinders ([`crate::control::HYDRAULIC_STATES`] each: p_A, p_B in MPa, spool,
//! filtered damping signal) with the rates of [`crate::dynamics::hydraulics`] and the valve
//! command of [`crate::control`]. Every sample adds the platform position and acceleration,
//! the cylinder lengths and forces, and the references and pressures of the driven cylinders.

use crate::control::{Actuation, PRESSURE_SCALE};
use crate::dynamics::{hydraulics, DynamicsError, Scalar, Workspace};
use crate::model::{Drive, Model};
use crate::solve::{
    integrator, OdeSystem, OutputGrid, SolveError, SolverSettings, SolverStatistics,
};
use num_dual::Dual64;
use std::cell::{Cell, RefCell};

mod results;
pub use results::{
    BoomResults, Column, CylinderResults, HydraulicResults, ModeResults, PlatformResults, Results,
};
use std::rc::Rc;
use std::time::Instant;

/// The equations of motion with their drives as a first-order system for the solver.
pub struct ArmSystem {
    model: Model,
    actuation: Actuation,
    workspace: RefCell<Workspace>,
    tangent: RefCell<TangentScratch>,
    failure: Cell<Option<DynamicsError>>,
}

/// Dual-number scratch of [`OdeSystem::jacobian_vector_product`]: x + eps v, g(x + eps v) and
/// the workspace, allocated once with the system.
struct TangentScratch {
    workspace: Workspace<Dual64>,
    x: Vec<Dual64>,
    dxdt: Vec<Dual64>,
}

impl ArmSystem {
    /// Wrap a model and its actuation.
    pub fn driven(model: Model, actuation: Actuation) -> ArmSystem {
        let workspace = RefCell::new(Workspace::new(&model));
        let n = 2 * model.coordinates() + actuation.states();
        let tangent = RefCell::new(TangentScratch {
            workspace: Workspace::for_scalar(&model),
            x: vec![Dual64::from_re(0.0); n],
            dxdt: vec![Dual64::from_re(0.0); n],
        });
        ArmSystem {
            model,
            actuation,
            workspace,
            tangent,
            failure: Cell::new(None),
        }
    }

    /// The Jacobian dg/dx at (t, x), column by column from the exact products J e_i of
    /// [`OdeSystem::jacobian_vector_product`]; `None` if an evaluation fails (the reason is in
    /// [`OdeSystem::failure`]).
    pub fn jacobian(&self, t: f64, x: &[f64]) -> Option<nalgebra::DMatrix<f64>> {
        let n = self.dimension();
        let mut jacobian = nalgebra::DMatrix::zeros(n, n);
        let (mut unit, mut column) = (vec![0.0; n], vec![0.0; n]);
        for i in 0..n {
            unit[i] = 1.0;
            self.jacobian_vector_product(t, x, &unit, &mut column);
            unit[i] = 0.0;
            if column.iter().any(|c| !c.is_finite()) {
                return None;
            }
            jacobian.column_mut(i).copy_from_slice(&column);
        }
        Some(jacobian)
    }

    /// Scratch space for [`ArmSystem::derivative`].
    pub fn workspace(&self) -> Workspace {
        Workspace::new(&self.model)
    }

    /// x' = g(t, x) into `dxdt`, using `ws`; afterwards `ws.cylinders` holds the cylinder
    /// states and forces of this instant. Over dual numbers x + eps v it gives g + eps J v.
    pub fn derivative<T: Scalar>(
        &self,
        t: f64,
        x: &[T],
        ws: &mut Workspace<T>,
        dxdt: &mut [T],
    ) -> Result<(), DynamicsError> {
        let nz = self.model.coordinates();
        let (z, rest) = x.split_at(nz);
        let (zdot, w) = rest.split_at(nz);
        let (dz, drest) = dxdt.split_at_mut(nz);
        let (dzdot, dw) = drest.split_at_mut(nz);
        dz.copy_from_slice(zdot);
        let act = &self.actuation;
        for (j, c) in self.model.cylinders.iter().enumerate() {
            match (&c.drive, act.hydraulic_offsets[j]) {
                (Drive::Hydraulic(_), Some(o)) => {
                    ws.chamber_pressures[j] = [w[o] * PRESSURE_SCALE, w[o + 1] * PRESSURE_SCALE];
                }
                (Drive::Stroke {}, _) => ws.stroke_references[j] = act.references[j].sample(t),
                _ => {}
            }
        }
        self.model.accelerations(z, zdot, ws, dzdot)?;
        for (j, c) in self.model.cylinders.iter().enumerate() {
            let (Drive::Hydraulic(h), Some(o)) = (&c.drive, act.hydraulic_offsets[j]) else {
                continue;
            };
            let p = ws.chamber_pressures[j];
            let s = &ws.cylinders[j];
            let spool = w[o + 2];
            let (dpa, dpb) = hydraulics::pressure_rates(h, spool, p[0], p[1], s.length, s.rate);
            let signal = act.damping_signal(j, h, p, z);
            let highpassed = signal - w[o + 3];
            let command = act.valve_command(j, h, t, s.length, p, highpassed);
            dw[o] = dpa / PRESSURE_SCALE;
            dw[o + 1] = dpb / PRESSURE_SCALE;
            dw[o + 2] = (command - spool) / h.valve_time_constant;
            dw[o + 3] = match &act.active_damping {
                Some(a) => highpassed / a.highpass_time,
                None => T::zero(),
            };
        }
        Ok(())
    }
}

impl OdeSystem for ArmSystem {
    fn dimension(&self) -> usize {
        2 * self.model.coordinates() + self.actuation.states()
    }

    fn rhs(&self, t: f64, x: &[f64], dxdt: &mut [f64]) {
        if x.iter().any(|v| !v.is_finite()) {
            dxdt.fill(f64::NAN);
            return;
        }
        let mut ws = self.workspace.borrow_mut();
        match self.derivative(t, x, &mut ws, dxdt) {
            Ok(()) => self.failure.set(None),
            Err(e) => {
                self.failure.set(Some(e));
                dxdt.fill(f64::NAN);
            }
        }
    }

    /// One evaluation of g on the dual numbers x + eps v: its dual part is J v, exact to
    /// rounding. A failed evaluation, a non-finite x or v, or a non-finite product fills `jv`
    /// with NaN and records why for [`OdeSystem::failure`].
    fn jacobian_vector_product(&self, t: f64, x: &[f64], v: &[f64], jv: &mut [f64]) -> bool {
        if x.iter().chain(v).any(|v| !v.is_finite()) {
            self.failure.set(Some(DynamicsError::NonFinite));
            jv.fill(f64::NAN);
            return true;
        }
        let mut scratch = self.tangent.borrow_mut();
        let s = &mut *scratch;
        for ((d, &xi), &vi) in s.x.iter_mut().zip(x).zip(v) {
            *d = Dual64::new(xi, vi);
        }
        match self.derivative(t, &s.x, &mut s.workspace, &mut s.dxdt) {
            Ok(()) => {
                for (j, d) in jv.iter_mut().zip(&s.dxdt) {
                    *j = d.eps;
                }
                if jv.iter().all(|j| j.is_finite()) {
                    self.failure.set(None);
                } else {
                    self.failure.set(Some(DynamicsError::NonFinite));
                    jv.fill(f64::NAN);
                }
            }
            Err(e) => {
                self.failure.set(Some(e));
                jv.fill(f64::NAN);
            }
        }
        true
    }

    fn failure(&self) -> Option<String> {
        self.failure.get().map(|e| e.to_string())
    }
}

/// The outcome of one run: samples up to the end or up to the failure.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The samples, channel by channel.
    pub results: Results,
    /// Work done by the solver.
    pub statistics: SolverStatistics,
    /// Wall time of the integration (s).
    pub wall_time: f64,
    /// Name of the method used.
    pub method: &'static str,
    /// Why the run stopped early, if it did.
    pub failure: Option<SolveError>,
}

/// Integrate `model` from x(0) = `x0` = [z(0), z'(0)] over `grid` with `settings`, every
/// cylinder holding its length at z(0) (so the model may have no hydraulic drives).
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
    let actuation = Actuation::holding(model, &x0[..model.coordinates()]);
    simulate_driven(model, actuation, x0, grid, settings, progress)
}

/// Integrate `model` driven by `actuation` from x(0) = `x0` = [z(0), z'(0), w(0)] over `grid`.
///
/// `progress(t)` is called with each sample time. The result holds every sample taken, also when
/// the solver fails.
pub fn simulate_driven(
    model: &Model,
    actuation: Actuation,
    x0: &[f64],
    grid: OutputGrid,
    settings: &SolverSettings,
    progress: &mut dyn FnMut(f64),
) -> RunResult {
    let nz = model.coordinates();
    let system = Rc::new(ArmSystem::driven(model.clone(), actuation));
    assert_eq!(
        x0.len(),
        system.dimension(),
        "x0 must hold z, z' and the actuator states"
    );
    // Every channel holds grid.len() samples at the end: reserved once rather than grown by
    // copies (up to 2^20 samples, 8 MiB a channel; beyond that they grow as they fill).
    let mut results = Results::for_model(model, grid.len().min(1 << 20));
    let mut ws = Workspace::new(model);
    let mut dx = vec![0.0; x0.len()];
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
    let sampler = system.clone();
    let start = Instant::now();
    let outcome = method.integrate(system, x0, grid, settings, &mut |t, x| {
        let z = &x[..nz];
        let r = &mut results;
        r.time.push(t);
        for (b, boom) in model.booms.iter().zip(&mut r.booms) {
            boom.angle.push(x[b.theta_index]);
            boom.angular_velocity.push(x[nz + b.theta_index]);
            for (p, mode) in boom.modes.iter_mut().enumerate() {
                mode.coordinate.push(x[b.mode_offset + p]);
                mode.rate.push(x[nz + b.mode_offset + p]);
            }
        }
        let ok = sampler.derivative(t, x, &mut ws, &mut dx).is_ok();
        let (p, a) = if ok {
            model.platform_position_and_acceleration(z, &x[nz..2 * nz], &dx[nz..2 * nz], &mut ws)
        } else {
            (model.platform_position(z, &mut ws), [f64::NAN; 2])
        };
        r.platform.x.push(p[0]);
        r.platform.y.push(p[1]);
        r.platform.ax.push(a[0]);
        r.platform.ay.push(a[1]);
        let act = &sampler.actuation;
        for (j, (s, c)) in ws.cylinders.iter().zip(&mut r.cylinders).enumerate() {
            c.length.push(s.length);
            c.force.push(if ok { s.force } else { f64::NAN });
            if let Some(reference) = &mut c.reference {
                reference.push(act.references[j].sample(t)[0]);
            }
            if let (Some(h), Some(o)) = (&mut c.hydraulic, act.hydraulic_offsets[j]) {
                let w = &x[2 * nz + o..];
                h.piston_pressure.push(w[0] * PRESSURE_SCALE);
                h.rod_pressure.push(w[1] * PRESSURE_SCALE);
                h.spool.push(w[2]);
            }
        }
        progress(t);
    });
    let wall_time = start.elapsed().as_secs_f64();
    let (statistics, failure) = match outcome {
        Ok(s) => (s, None),
        Err(f) => (f.statistics, Some(f.error)),
    };
    RunResult {
        results,
        statistics,
        wall_time,
        method: method.name(),
        failure,
    }
}
