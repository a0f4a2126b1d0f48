//! The sampled results of one run as typed channels: time, the boom angles and modal
//! coordinates with their rates, the platform's position and acceleration, and per cylinder its
//! length, force, reference and hydraulic states. SI units, radians.
//!
//! Every file and figure is derived from these fields: [`Results::columns`] lays them out as
//! the CSV columns `t`, `theta{k}`, `q{k}_{p}`, `dtheta{k}`, `dq{k}_{p}`, `px`, `py`, `ax`,
//! `ay`, `y{j}`, `f{j}`, then `yref{j}` for each driven cylinder and `pa{j}`, `pb{j}`,
//! `spool{j}` for each hydraulic one (k counts booms, p modes and j cylinders, from 1).

use crate::model::{Drive, Model};
use serde::Serialize;

/// The samples of one run, channel by channel; every channel has one value per sample time.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Results {
    /// Sample times t (s).
    pub time: Vec<f64>,
    /// One entry per boom, from the turret outwards.
    pub booms: Vec<BoomResults>,
    /// The platform at the tip of the last boom.
    pub platform: PlatformResults,
    /// One entry per cylinder, in scenario order.
    pub cylinders: Vec<CylinderResults>,
}

/// The rigid and elastic motion of one boom.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct BoomResults {
    /// Absolute chord angle theta_k (rad).
    pub angle: Vec<f64>,
    /// Angular velocity theta_k' (rad/s).
    pub angular_velocity: Vec<f64>,
    /// Angular acceleration theta_k'' from the equations of motion at the sample (rad/s^2);
    /// NaN where the accelerations failed. Not a CSV column: it feeds the internal loads.
    pub angular_acceleration: Vec<f64>,
    /// One entry per Ritz mode of the boom (none for a rigid boom or the rigid formulation).
    pub modes: Vec<ModeResults>,
}

/// One modal coordinate of a boom.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ModeResults {
    /// Modal coordinate q_kp (m).
    pub coordinate: Vec<f64>,
    /// Its rate q_kp' (m/s).
    pub rate: Vec<f64>,
    /// Its acceleration q_kp'' from the equations of motion at the sample (m/s^2); NaN where
    /// the accelerations failed. Not a CSV column: it feeds the internal loads.
    pub acceleration: Vec<f64>,
}

/// Position and acceleration of the platform P in the inertial frame.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct PlatformResults {
    /// X coordinate (m).
    pub x: Vec<f64>,
    /// Y coordinate (m), up.
    pub y: Vec<f64>,
    /// Acceleration along X (m/s^2); NaN at a sample where the accelerations failed.
    pub ax: Vec<f64>,
    /// Acceleration along Y (m/s^2); NaN at a sample where the accelerations failed.
    pub ay: Vec<f64>,
}

/// What one cylinder did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct CylinderResults {
    /// Length y between its ends (m).
    pub length: Vec<f64>,
    /// Force on the arm along its axis, pushing positive, piston inertia included (N).
    pub force: Vec<f64>,
    /// Reference length y_ref (m), for a driven (stroke or hydraulic) cylinder.
    pub reference: Option<Vec<f64>>,
    /// Chamber pressures and spool, for a hydraulic cylinder.
    pub hydraulic: Option<HydraulicResults>,
}

/// The states of a hydraulic cylinder.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct HydraulicResults {
    /// Piston-side pressure p_A (Pa, gauge).
    pub piston_pressure: Vec<f64>,
    /// Rod-side pressure p_B (Pa, gauge).
    pub rod_pressure: Vec<f64>,
    /// Spool position x in [-1, 1] (fraction of the rated opening).
    pub spool: Vec<f64>,
}

/// The state of the arm and its drives at one instant: what one sample of [`Results`] holds,
/// plus the cylinder velocities. SI units, radians.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Sample {
    /// Time t (s).
    pub time: f64,
    /// One entry per boom, from the turret outwards.
    pub booms: Vec<BoomSample>,
    /// Platform position x, y (m) and acceleration ax, ay (m/s^2, NaN if the accelerations
    /// failed).
    pub platform: PlatformSample,
    /// One entry per cylinder, in scenario order.
    pub cylinders: Vec<CylinderSample>,
}

/// One boom at one instant.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct BoomSample {
    /// Absolute chord angle theta_k (rad).
    pub angle: f64,
    /// Angular velocity theta_k' (rad/s).
    pub angular_velocity: f64,
    /// Angular acceleration theta_k'' (rad/s^2; NaN if the accelerations failed).
    pub angular_acceleration: f64,
    /// Modal coordinates q_kp (m), one per mode.
    pub q: Vec<f64>,
    /// Their rates q_kp' (m/s).
    pub dq: Vec<f64>,
    /// Their accelerations q_kp'' (m/s^2; NaN if the accelerations failed).
    pub ddq: Vec<f64>,
}

/// The platform at one instant.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PlatformSample {
    /// X coordinate (m).
    pub x: f64,
    /// Y coordinate (m), up.
    pub y: f64,
    /// Acceleration along X (m/s^2).
    pub ax: f64,
    /// Acceleration along Y (m/s^2).
    pub ay: f64,
}

/// One cylinder at one instant.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct CylinderSample {
    /// Length y (m).
    pub length: f64,
    /// Rate y' (m/s), extending positive.
    pub velocity: f64,
    /// Force on the arm along its axis, pushing positive, piston inertia included (N; NaN if
    /// the accelerations failed).
    pub force: f64,
    /// Reference length y_ref (m), for a driven cylinder.
    pub reference: Option<f64>,
    /// Chamber pressures and spool, for a hydraulic cylinder.
    pub hydraulic: Option<HydraulicSample>,
}

/// The states of a hydraulic cylinder at one instant.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct HydraulicSample {
    /// Piston-side pressure p_A (Pa, gauge).
    pub piston_pressure: f64,
    /// Rod-side pressure p_B (Pa, gauge).
    pub rod_pressure: f64,
    /// Spool position x in [-1, 1] (fraction of the rated opening).
    pub spool: f64,
}

impl Sample {
    /// A zero sample with the channels of `model`.
    pub(crate) fn for_model(model: &Model) -> Sample {
        Sample {
            time: 0.0,
            booms: model
                .booms
                .iter()
                .map(|b| BoomSample {
                    q: vec![0.0; b.modes],
                    dq: vec![0.0; b.modes],
                    ddq: vec![0.0; b.modes],
                    ..Default::default()
                })
                .collect(),
            platform: PlatformSample::default(),
            cylinders: model
                .cylinders
                .iter()
                .map(|c| CylinderSample {
                    reference: (!c.drive.is_passive()).then_some(0.0),
                    hydraulic: matches!(c.drive, Drive::Hydraulic(_))
                        .then(HydraulicSample::default),
                    ..Default::default()
                })
                .collect(),
        }
    }
}

/// One column of [`Results::columns`]: its name in files, its unit and its values.
#[derive(Debug, Clone, PartialEq)]
pub struct Column<'a> {
    /// Name in CSV headers, e.g. `theta2` or `pa1`.
    pub name: String,
    /// SI unit, e.g. `rad` or `Pa` (`1` for the spool).
    pub unit: &'static str,
    /// One value per sample.
    pub values: &'a [f64],
}

impl Results {
    /// Empty results with the channels of `model`, room reserved for `capacity` samples.
    pub(crate) fn for_model(model: &Model, capacity: usize) -> Results {
        let column = || Vec::with_capacity(capacity);
        Results {
            time: column(),
            booms: model
                .booms
                .iter()
                .map(|b| BoomResults {
                    angle: column(),
                    angular_velocity: column(),
                    angular_acceleration: column(),
                    modes: (0..b.modes)
                        .map(|_| ModeResults {
                            coordinate: column(),
                            rate: column(),
                            acceleration: column(),
                        })
                        .collect(),
                })
                .collect(),
            platform: PlatformResults {
                x: column(),
                y: column(),
                ax: column(),
                ay: column(),
            },
            cylinders: model
                .cylinders
                .iter()
                .map(|c| CylinderResults {
                    length: column(),
                    force: column(),
                    reference: (!c.drive.is_passive()).then(column),
                    hydraulic: matches!(c.drive, Drive::Hydraulic(_)).then(|| HydraulicResults {
                        piston_pressure: column(),
                        rod_pressure: column(),
                        spool: column(),
                    }),
                })
                .collect(),
        }
    }

    /// Append `sample`, which has the channels of these results.
    pub(crate) fn push(&mut self, sample: &Sample) {
        self.time.push(sample.time);
        for (b, r) in sample.booms.iter().zip(&mut self.booms) {
            r.angle.push(b.angle);
            r.angular_velocity.push(b.angular_velocity);
            r.angular_acceleration.push(b.angular_acceleration);
            for (p, mode) in r.modes.iter_mut().enumerate() {
                mode.coordinate.push(b.q[p]);
                mode.rate.push(b.dq[p]);
                mode.acceleration.push(b.ddq[p]);
            }
        }
        let p = &sample.platform;
        self.platform.x.push(p.x);
        self.platform.y.push(p.y);
        self.platform.ax.push(p.ax);
        self.platform.ay.push(p.ay);
        for (c, r) in sample.cylinders.iter().zip(&mut self.cylinders) {
            r.length.push(c.length);
            r.force.push(c.force);
            if let (Some(reference), Some(y)) = (&mut r.reference, c.reference) {
                reference.push(y);
            }
            if let (Some(h), Some(s)) = (&mut r.hydraulic, c.hydraulic) {
                h.piston_pressure.push(s.piston_pressure);
                h.rod_pressure.push(s.rod_pressure);
                h.spool.push(s.spool);
            }
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.time.len()
    }

    /// Whether no sample was taken.
    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }

    /// The last sample time (s); 0 without samples.
    pub fn t_reached(&self) -> f64 {
        self.time.last().copied().unwrap_or(0.0)
    }

    /// Number of generalized coordinates: one angle per boom and every modal coordinate.
    pub fn coordinates(&self) -> usize {
        self.booms.iter().map(|b| 1 + b.modes.len()).sum()
    }

    /// The generalized coordinates z of sample `i`: the angles, then each boom's modal
    /// coordinates (rad, m).
    ///
    /// # Panics
    /// If `i` is not below [`Results::len`].
    pub fn z(&self, i: usize) -> Vec<f64> {
        let mut z = Vec::new();
        self.extend_z(i, &mut z);
        z
    }

    /// Append z of sample `i` to `out` (the order of [`Results::z`]).
    pub(crate) fn extend_z(&self, i: usize, out: &mut Vec<f64>) {
        out.extend(self.booms.iter().map(|b| b.angle[i]));
        for b in &self.booms {
            out.extend(b.modes.iter().map(|m| m.coordinate[i]));
        }
    }

    /// The state x = [z, z'] of sample `i` (rad, m, rad/s, m/s).
    ///
    /// # Panics
    /// If `i` is not below [`Results::len`].
    pub fn state(&self, i: usize) -> Vec<f64> {
        let mut x = Vec::new();
        self.state_into(i, &mut x);
        x
    }

    /// [`Results::state`] of sample `i` written into `x` (cleared first), reusing its memory.
    pub(crate) fn state_into(&self, i: usize, x: &mut Vec<f64>) {
        x.clear();
        self.extend_z(i, x);
        self.extend_zdot(i, x);
    }

    /// Append z' of sample `i` to `out` (the order of [`Results::z`]).
    pub(crate) fn extend_zdot(&self, i: usize, out: &mut Vec<f64>) {
        out.extend(self.booms.iter().map(|b| b.angular_velocity[i]));
        for b in &self.booms {
            out.extend(b.modes.iter().map(|m| m.rate[i]));
        }
    }

    /// Append z'' of sample `i` to `out` (the order of [`Results::z`]).
    pub(crate) fn extend_zddot(&self, i: usize, out: &mut Vec<f64>) {
        out.extend(self.booms.iter().map(|b| b.angular_acceleration[i]));
        for b in &self.booms {
            out.extend(b.modes.iter().map(|m| m.acceleration[i]));
        }
    }

    /// The accelerations z'' of sample `i` in the order of [`Results::z`] (rad/s^2, m/s^2).
    ///
    /// # Panics
    /// If `i` is not below [`Results::len`].
    pub fn zddot(&self, i: usize) -> Vec<f64> {
        let mut a = Vec::new();
        self.zddot_into(i, &mut a);
        a
    }

    /// [`Results::zddot`] of sample `i` written into `a` (cleared first), reusing its memory.
    pub(crate) fn zddot_into(&self, i: usize, a: &mut Vec<f64>) {
        a.clear();
        self.extend_zddot(i, a);
    }

    /// The largest |q_1,1| (m): the first modal coordinate of boom 1; 0 when it has none.
    pub fn max_first_mode(&self) -> f64 {
        self.booms
            .first()
            .and_then(|b| b.modes.first())
            .map_or(0.0, |m| {
                m.coordinate.iter().map(|v| v.abs()).fold(0.0, f64::max)
            })
    }

    /// Every channel as a named column with its unit, in the order of the CSV files (see the
    /// module documentation). The names are built here once, with the values borrowed.
    pub fn columns(&self) -> Vec<Column<'_>> {
        fn column<'a>(name: String, unit: &'static str, values: &'a [f64]) -> Column<'a> {
            Column { name, unit, values }
        }
        let mut out = vec![column("t".into(), "s", &self.time)];
        for (k, b) in self.booms.iter().enumerate() {
            out.push(column(format!("theta{}", k + 1), "rad", &b.angle));
        }
        for (k, b) in self.booms.iter().enumerate() {
            for (p, m) in b.modes.iter().enumerate() {
                out.push(column(format!("q{}_{}", k + 1, p + 1), "m", &m.coordinate));
            }
        }
        for (k, b) in self.booms.iter().enumerate() {
            out.push(column(
                format!("dtheta{}", k + 1),
                "rad/s",
                &b.angular_velocity,
            ));
        }
        for (k, b) in self.booms.iter().enumerate() {
            for (p, m) in b.modes.iter().enumerate() {
                out.push(column(format!("dq{}_{}", k + 1, p + 1), "m/s", &m.rate));
            }
        }
        let p = &self.platform;
        out.push(column("px".into(), "m", &p.x));
        out.push(column("py".into(), "m", &p.y));
        out.push(column("ax".into(), "m/s^2", &p.ax));
        out.push(column("ay".into(), "m/s^2", &p.ay));
        for (j, c) in self.cylinders.iter().enumerate() {
            out.push(column(format!("y{}", j + 1), "m", &c.length));
            out.push(column(format!("f{}", j + 1), "N", &c.force));
        }
        for (j, c) in self.cylinders.iter().enumerate() {
            if let Some(r) = &c.reference {
                out.push(column(format!("yref{}", j + 1), "m", r));
            }
            if let Some(h) = &c.hydraulic {
                out.push(column(format!("pa{}", j + 1), "Pa", &h.piston_pressure));
                out.push(column(format!("pb{}", j + 1), "Pa", &h.rod_pressure));
                out.push(column(format!("spool{}", j + 1), "1", &h.spool));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Arm, Formulation};

    /// The column layout of the files: names in order, one per channel, and z and x read back
    /// in the solver's coordinate order.
    #[test]
    fn columns_follow_the_file_layout_and_states_the_coordinate_order() {
        let arm = Arm::seed(2, [0.0, 0.0]);
        let model = Model::compile(&arm, Formulation::Full).unwrap();
        let mut r = Results::for_model(&model, 1);
        r.time.push(0.5);
        for (k, b) in r.booms.iter_mut().enumerate() {
            b.angle.push(k as f64 + 1.0);
            b.angular_velocity.push(-(k as f64) - 1.0);
            for (p, m) in b.modes.iter_mut().enumerate() {
                m.coordinate.push(10.0 * (k as f64 + 1.0) + p as f64 + 1.0);
                m.rate.push(-10.0 * (k as f64 + 1.0) - p as f64 - 1.0);
            }
        }
        let names: Vec<String> = r.columns().into_iter().map(|c| c.name).collect();
        assert_eq!(
            names.join(","),
            "t,theta1,theta2,q1_1,q1_2,q2_1,q2_2,dtheta1,dtheta2,dq1_1,dq1_2,dq2_1,dq2_2,px,py,ax,ay,y1,f1,y2,f2"
        );
        assert_eq!(model.coordinate_names(), names[1..7]);
        assert_eq!(r.z(0), [1.0, 2.0, 11.0, 12.0, 21.0, 22.0]);
        assert_eq!(
            r.state(0),
            [1.0, 2.0, 11.0, 12.0, 21.0, 22.0, -1.0, -2.0, -11.0, -12.0, -21.0, -22.0]
        );
        assert_eq!(r.coordinates(), 6);
        assert_eq!(r.max_first_mode(), 11.0);
    }
}
