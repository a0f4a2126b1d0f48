//! Deflection-compensated references (`control.compensation`): cylinder references that put
//! the flexible arm's platform on the commanded path instead of the rigid arm's.
//!
//! **The command.** The commanded path is the platform path P*(t) of the rigid arm whose driven
//! cylinders follow the uncompensated (shaped) references y_r(t) exactly: the ideal twin of
//! every run. At each knot t_i its pose theta*(t_i) solves y(theta) = y_r(t_i) by Newton on the
//! rigid joint geometry, and P*(t_i) = P_rigid(theta*).
//!
//! **Static.** At each knot, the references of the pose whose static equilibrium has the
//! platform at P*(t_i). The platform is the tip of the last boom, where every mode shape is
//! zero (the pinned-pinned sine modes of docs/model.md), so P depends on the chord angles
//! alone and the pose is theta*(t_i) itself: the map from pose to references is direct, no
//! Newton needed. The equilibrium solver (`analysis::modal::static_equilibrium`) gives the
//! static deflection q and the cylinder forces F at theta*, the cylinder lengths follow,
//! y_j(theta*, q), and a hydraulic drive holds its length with the steady error e_j(F_j) of its
//! position loop (the leakage fed through the valve, `dynamics::hydraulics::rest_state`), so
//!   y_c,j(t_i) = y_j(theta*, q) + e_j(F_j).
//! The correction delta_j = y_c,j - y_j,ref is interpolated between the knots by a clamped
//! cubic spline ([`crate::control::Correction`]). The platform of the equilibrium is checked
//! against P* at every knot.
//!
//! **Dynamic.** Iterative learning control on the flexible arm's own dynamics: the manoeuvre is
//! run with the references y_ref + delta^k, the platform error e^k(t_i) = P^k(t_i) - P*(t_i) is
//! mapped through the quasi-static Jacobian of the platform position with respect to the
//! references, G_i = P_theta (J_theta)^-1 at theta*(t_i) (P_theta = dP/dtheta, J_theta =
//! dy/dtheta of the driven cylinders, both of the rigid arm), and the references are corrected:
//!   delta^{k+1} = delta_s + Q[ delta^k - delta_s - J_theta P_theta^+ e^k ],
//! from delta^0 = delta_s, the static correction. Q is a zero-phase Gaussian low pass whose
//! cut-off lies well below the lowest lightly damped mode of the closed loop at the final pose
//! (`PreparedRun::learning_filter`): learning through a static gain converges where the loop's
//! response is close to its static gain, at low frequencies, and would build up content near a
//! resonance, which Q applied to the whole learned part keeps from accumulating (the classic
//! robust form u^{k+1} = Q(u^k + L e^k)). The knots of the learning end with the motion;
//! after it the learned part fades out, over [`FADE_TIME`] with a quintic, to the static
//! correction of the final pose, so that the arm comes to rest where the static compensation
//! puts it. Learning on through the settling instead places the platform better at the end of
//! a short run but moves the references while the arm settles, which shows as residual motion
//! (docs/drives.md has the numbers). The iterate with the smallest largest error during the
//! motion is kept.

use super::case::{held_at, pose_for_lengths, rest_states, Case, CaseError, Drives};
use super::scenario::PreparedRun;
use crate::control::{Compensation, Correction, Reference};
use crate::dynamics::Workspace;
use crate::model::{Formulation, Model};
use crate::solve::OutputGrid;
use nalgebra::DMatrix;

/// Largest spacing of the knots of the corrections (s). Measured on `luffing` and `unfold`: the
/// static correction interpolated from knots 0.1 s apart differs from the one computed at the
/// midpoints by at most 3.5e-9 m (`tests::compensation`), five orders below the 0.5 mm aimed
/// at; the motion of the presets takes 5-6 s, so 50-60 knots.
pub(crate) const KNOT_SPACING: f64 = 0.1;

/// How long the learned part of the dynamic correction takes to fade out after the motion,
/// back to the static correction of the final pose (s), with a quintic profile: slow against
/// the oil-column mode (15 periods on the presets) and the residual window (twice it), as the
/// position loops themselves settle over tens of seconds. Measured on luffing and unfold:
/// without the fade the learned offset stays (7.0 and 6.0 mm at rest after 100 s, against
/// 0.03 and 1.3 mm with it); a fade over 2 or 5 s shows as residual motion (luffing: 73-85 %
/// more detrended peak-to-peak than uncompensated, against 37 % less with 10 s).
pub(crate) const FADE_TIME: f64 = 10.0;

/// Tolerance of the equilibrium platform against the command (m).
const PLATFORM_TOLERANCE: f64 = 1e-9;

/// Learning iterations of the dynamic compensation.
const LEARNING_ITERATIONS: usize = 10;

/// The settings of the learning, from the closed loop at the final pose
/// ([`PreparedRun::learning_filter`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Learning {
    /// Cut-off f_c of the low pass Q (Hz).
    pub cutoff_hz: f64,
    /// Knot spacing (s).
    pub step: f64,
}

/// The commanded path on the knots.
#[derive(Debug, Clone)]
pub(crate) struct Command {
    /// Knot spacing h (s); the knots are t_i = i h from 0 to the end of the motion.
    pub step: f64,
    /// Rigid poses theta*(t_i) (rad).
    pub poses: Vec<Vec<f64>>,
    /// Platform P*(t_i) (m).
    pub platform: Vec<[f64; 2]>,
}

impl Command {
    /// The knot times (s).
    pub fn times(&self) -> impl Iterator<Item = f64> + '_ {
        (0..self.poses.len()).map(|i| i as f64 * self.step)
    }
}

/// Knots from 0 to `end` (s): (count, spacing), spacing at most `max_step` (s).
fn knots(end: f64, max_step: f64) -> (usize, f64) {
    if end <= 0.0 {
        return (2, max_step);
    }
    let n = (end / max_step).ceil().max(1.0) as usize;
    (n + 1, end / n as f64)
}

/// Whether the tip of `boom` can leave its chord (a flexible boom of a family that does not pin
/// the tip): then the platform is not fixed by the chord angles alone.
pub(crate) fn tip_deflects(boom: &crate::model::Boom) -> bool {
    !boom.mode_family.pins_the_tip() && (boom.modes > 0 || boom.correction_modes)
}

fn command_error(t: f64) -> impl Fn(CaseError) -> CaseError {
    move |e| match e {
        CaseError::ShaperPoseUndetermined { driven, booms } => {
            CaseError::CompensationUndetermined { driven, booms }
        }
        CaseError::ShaperPoseSingular | CaseError::ShaperPoseNotFound => {
            CaseError::CompensationPose { time: t }
        }
        other => other,
    }
}

impl PreparedRun {
    /// The driven cylinders (stroke or hydraulic), in order.
    fn driven(&self) -> Vec<usize> {
        (0..self.arm.cylinders.len())
            .filter(|&j| !self.arm.cylinders[j].drive.is_passive())
            .collect()
    }

    /// The commanded path of the ideal twin's references `twin` on knots up to `end` (s), at
    /// most `max_step` (s) apart.
    pub(crate) fn commanded_path(
        &self,
        twin: &[Reference],
        end: f64,
        max_step: f64,
    ) -> Result<Command, CaseError> {
        let (count, step) = knots(end, max_step);
        let driven = self.driven();
        let nb = self.arm.booms.len();
        let rigid = Model::compile(&self.arm, Formulation::Rigid)?;
        let mut ws = Workspace::new(&rigid);
        let mut guess = self.z0[..nb].to_vec();
        let mut poses = Vec::with_capacity(count);
        let mut platform = Vec::with_capacity(count);
        for i in 0..count {
            let t = i as f64 * step;
            let lengths: Vec<f64> = twin.iter().map(|r| r.sample(t)[0]).collect();
            let pose =
                pose_for_lengths(&self.arm, &driven, &lengths, &guess).map_err(command_error(t))?;
            platform.push(rigid.platform_position(&pose, &mut ws));
            guess.clone_from(&pose);
            poses.push(pose);
        }
        Ok(Command {
            step,
            poses,
            platform,
        })
    }

    /// The references (m) of every cylinder that hold the arm of `formulation` in its static
    /// equilibrium at the chord angles `pose` (rad), and the platform there (m): the
    /// equilibrium's cylinder lengths plus the steady position error of each hydraulic drive.
    pub(crate) fn static_references(
        &self,
        formulation: Formulation,
        pose: &[f64],
    ) -> Result<(Vec<f64>, [f64; 2]), CaseError> {
        let mut arm = self.arm.clone();
        let z = held_at(&mut arm, formulation, pose)?;
        let model = Model::compile(&arm, formulation)?;
        let mut ws = Workspace::new(&model);
        let zero = vec![0.0; z.len()];
        let states = model.cylinder_states(&z, &zero, &mut ws);
        let rest = rest_states(&arm, &states)?;
        let references = states
            .iter()
            .zip(&rest)
            .map(|(s, r)| s.length + r.map_or(0.0, |r| r.position_error))
            .collect();
        Ok((references, model.platform_position(&z, &mut ws)))
    }

    /// The corrections of the static compensation of `references` (the case's own, in
    /// `formulation`) along `command`, one per cylinder (None for passive ones).
    pub(crate) fn static_corrections(
        &self,
        formulation: Formulation,
        references: &[Reference],
        command: &Command,
    ) -> Result<Vec<Option<Correction>>, CaseError> {
        if let Some(k) = self.arm.booms.iter().position(tip_deflects) {
            return Err(CaseError::CompensationTipDeflects {
                boom: k + 1,
                family: self.arm.booms[k].mode_family.name(),
            });
        }
        let mut values = vec![Vec::with_capacity(command.poses.len()); references.len()];
        for ((t, pose), target) in command.times().zip(&command.poses).zip(&command.platform) {
            let (compensated, platform) = self.static_references(formulation, pose)?;
            let miss = (platform[0] - target[0]).hypot(platform[1] - target[1]);
            if miss > PLATFORM_TOLERANCE {
                return Err(CaseError::CompensationPlatform { time: t, miss });
            }
            for (j, y) in compensated.iter().enumerate() {
                values[j].push(y - references[j].sample(t)[0]);
            }
        }
        Ok(self.splines(command.step, values))
    }

    fn splines(&self, step: f64, values: Vec<Vec<f64>>) -> Vec<Option<Correction>> {
        values
            .into_iter()
            .zip(&self.arm.cylinders)
            .map(|(v, c)| (!c.drive.is_passive()).then(|| Correction::new(0.0, step, v)))
            .collect()
    }

    /// The learning gains L_i = J_theta P_theta^+ (driven cylinders x 2) at the command's
    /// poses, of the rigid arm.
    fn learning_gains(&self, command: &Command) -> Result<Vec<DMatrix<f64>>, CaseError> {
        let driven = self.driven();
        let rigid = Model::compile(&self.arm, Formulation::Rigid)?;
        let mut ws = Workspace::new(&rigid);
        let nb = rigid.boom_count();
        let zero = vec![0.0; nb];
        let h = 1e-7;
        command
            .poses
            .iter()
            .zip(command.times())
            .map(|(pose, t)| {
                let mut p_theta = DMatrix::zeros(2, nb);
                let mut x = pose.clone();
                for k in 0..nb {
                    x[k] = pose[k] + h;
                    let plus = rigid.platform_position(&x, &mut ws);
                    x[k] = pose[k] - h;
                    let minus = rigid.platform_position(&x, &mut ws);
                    x[k] = pose[k];
                    p_theta[(0, k)] = (plus[0] - minus[0]) / (2.0 * h);
                    p_theta[(1, k)] = (plus[1] - minus[1]) / (2.0 * h);
                }
                let states = rigid.cylinder_states(pose, &zero, &mut ws);
                let j_theta =
                    DMatrix::from_fn(driven.len(), nb, |r, k| states[driven[r]].jacobian[k]);
                let pinv = p_theta
                    .pseudo_inverse(1e-12)
                    .map_err(|_| CaseError::CompensationPose { time: t })?;
                Ok(j_theta * pinv)
            })
            .collect()
    }

    /// The corrections of the dynamic compensation: iterative learning (module docs) on this
    /// run's flexible arm in `formulation`, from the static corrections `start`, along
    /// `command`, for a motion that ends at `motion_end` (s).
    pub(crate) fn learned_corrections(
        &self,
        formulation: Formulation,
        command: &Command,
        start: Vec<Option<Correction>>,
        learning: &Learning,
        motion_end: f64,
    ) -> Result<Vec<Option<Correction>>, CaseError> {
        let base = self.uncompensated_case(formulation, Drives::AsGiven)?;
        let gains = self.learning_gains(command)?;
        let driven = self.driven();
        let count = command.poses.len();
        let end = (count - 1) as f64 * command.step;
        let grid = OutputGrid {
            t_end: end,
            dt_out: command.step,
        };
        let motion_start = base.actuation.motion_start();
        let mut values: Vec<Vec<f64>> = start
            .iter()
            .map(|c| c.as_ref().map_or(vec![0.0; count], |c| c.values().to_vec()))
            .collect();
        let statics = values.clone();
        let sigma = (2f64.ln()).sqrt() / (2.0 * std::f64::consts::PI * learning.cutoff_hz);
        let mut best: Option<(f64, Vec<Vec<f64>>)> = None;
        for iteration in 0..=LEARNING_ITERATIONS {
            let case = with_corrections(&base, self.splines(command.step, values.clone()));
            let run = case.simulate(grid, &self.solver, &mut |_| {
                std::ops::ControlFlow::Continue(())
            })?;
            if let Some(e) = run.failure {
                return Err(CaseError::CompensationRun {
                    iteration,
                    reason: e.to_string(),
                });
            }
            let p = &run.results.platform;
            if p.x.len() < count {
                return Err(CaseError::CompensationRun {
                    iteration,
                    reason: format!("{} samples for {count} knots", p.x.len()),
                });
            }
            let errors: Vec<[f64; 2]> = (0..count)
                .map(|i| {
                    let target = command.platform[i];
                    [p.x[i] - target[0], p.y[i] - target[1]]
                })
                .collect();
            let largest = command
                .times()
                .zip(&errors)
                .filter(|(t, _)| *t >= motion_start - 1e-12 && *t <= motion_end + 1e-12)
                .map(|(_, e)| e[0].hypot(e[1]))
                .fold(0.0, f64::max);
            if best.as_ref().is_none_or(|b| largest < b.0) {
                best = Some((largest, values.clone()));
            }
            if iteration == LEARNING_ITERATIONS {
                break;
            }
            for (row, &j) in driven.iter().enumerate() {
                let update: Vec<f64> = (0..count)
                    .map(|i| {
                        -(gains[i][(row, 0)] * errors[i][0] + gains[i][(row, 1)] * errors[i][1])
                    })
                    .collect();
                let learned: Vec<f64> = (0..count)
                    .map(|i| values[j][i] - statics[j][i] + update[i])
                    .collect();
                let filtered = gaussian(&learned, sigma / command.step);
                for ((v, s), l) in values[j].iter_mut().zip(&statics[j]).zip(filtered) {
                    *v = s + l;
                }
            }
        }
        let (_, values) = best.expect("one iteration ran");
        Ok(self.splines(command.step, values))
    }

    /// The corrections of `compensation` for a case of `formulation` whose references are
    /// `references` (uncompensated), the ideal twin following `twin`.
    pub(super) fn corrections(
        &self,
        compensation: Compensation,
        formulation: Formulation,
        references: &[Reference],
        twin: &[Reference],
        motion_end: f64,
    ) -> Result<Option<Vec<Option<Correction>>>, CaseError> {
        if compensation == Compensation::None {
            return Ok(None);
        }
        if compensation == Compensation::Static {
            let command = self.commanded_path(twin, motion_end, KNOT_SPACING)?;
            return Ok(Some(self.static_corrections(
                formulation,
                references,
                &command,
            )?));
        }
        let learning = self.learning_filter(references)?;
        let command = self.commanded_path(twin, motion_end, learning.step)?;
        let fixed = self.static_corrections(formulation, references, &command)?;
        let at_rest: Vec<Option<f64>> = fixed
            .iter()
            .map(|c| c.as_ref().and_then(|c| c.values().last().copied()))
            .collect();
        let learned =
            self.learned_corrections(formulation, &command, fixed, &learning, motion_end)?;
        let extra = (FADE_TIME / command.step).ceil() as usize;
        let values = learned
            .iter()
            .zip(at_rest)
            .map(|(c, rest)| {
                let mut v = c.as_ref().map_or_else(Vec::new, |c| c.values().to_vec());
                if let (Some(&end), Some(rest)) = (v.last(), rest) {
                    for i in 1..=extra {
                        let tau = i as f64 / extra as f64;
                        let p = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
                        v.push(rest + (end - rest) * (1.0 - p));
                    }
                }
                v
            })
            .collect();
        Ok(Some(self.splines(command.step, values)))
    }

    /// The learning's low pass and knots: (cut-off f_c (Hz), knot spacing (s)), from the
    /// lowest lightly damped mode of the closed loop at the final pose (f_1, zeta; 1 Hz and
    /// zeta = 0.2 when the pose has none).
    ///
    /// Near f_1 the platform answers a reference change up to 1 + 1 / (2 zeta) times more
    /// than statically, so the learning through the static gain amplifies the error there by
    /// about Q(f_1) (1 + 1 / (2 zeta)); the Gaussian's Q(f) = exp(-(ln 2 / 2) (f / f_c)^2) keeps
    /// that below 0.1 with f_c = f_1 / sqrt(2 ln(10 (1 + 1 / (2 zeta))) / ln 2) (f_1 / 3.6 at
    /// 5.7 % damping, f_1 / 4.0 at 2 %). The knots sample f_1 ten times a period (and at most
    /// [`KNOT_SPACING`] apart), so that its ringing in the error is filtered, not aliased to a
    /// frequency the filter passes.
    pub(crate) fn learning_filter(&self, references: &[Reference]) -> Result<Learning, CaseError> {
        let (_, spectrum) = self.final_modes(references)?;
        let (frequency, zeta) = spectrum
            .modes
            .iter()
            .find(|m| m.damping_ratio < super::case::LIGHTLY_DAMPED)
            .map_or((1.0, super::case::LIGHTLY_DAMPED), |m| {
                (m.frequency_hz, m.damping_ratio.max(1e-3))
            });
        let ratio = (2.0 * (10.0 * (1.0 + 0.5 / zeta)).ln() / 2f64.ln()).sqrt();
        Ok(Learning {
            cutoff_hz: frequency / ratio,
            step: KNOT_SPACING.min(0.1 / frequency),
        })
    }
}

/// `base` with the corrections added to its references.
pub(crate) fn with_corrections(base: &Case, corrections: Vec<Option<Correction>>) -> Case {
    let mut case = base.clone();
    for (r, c) in case.actuation.references.iter_mut().zip(corrections) {
        *r = r.uncompensated().with_correction(c);
    }
    case
}

/// Zero-phase Gaussian smoothing of `v` with a standard deviation of `sigma` samples, the
/// kernel cut at 4 sigma and renormalized at the ends (so constants pass unchanged).
fn gaussian(v: &[f64], sigma: f64) -> Vec<f64> {
    if sigma < 1e-3 {
        return v.to_vec();
    }
    let reach = (4.0 * sigma).ceil() as isize;
    let weights: Vec<f64> = (-reach..=reach)
        .map(|k| (-0.5 * (k as f64 / sigma).powi(2)).exp())
        .collect();
    let n = v.len() as isize;
    (0..n)
        .map(|i| {
            let (mut sum, mut norm) = (0.0, 0.0);
            for (w, k) in weights.iter().zip(-reach..=reach) {
                let m = i + k;
                if (0..n).contains(&m) {
                    sum += w * v[m as usize];
                    norm += w;
                }
            }
            sum / norm
        })
        .collect()
}
