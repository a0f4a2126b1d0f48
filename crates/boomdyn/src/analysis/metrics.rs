//! Deviations of a flexible run from the rigid one (the seed's Figs. 3-6 in numbers).

use crate::simulation::Results;
use serde::Serialize;

/// Largest differences between a flexible and a rigid run sampled on the same grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Deviations {
    /// max |theta2_flex - theta2_rigid| (rad); theta1 for a single boom.
    pub max_theta2: f64,
    /// max |px_flex - px_rigid| (m).
    pub max_px: f64,
    /// max |py_flex - py_rigid| (m).
    pub max_py: f64,
    /// max |q1_1| of the flexible run (m); 0 when boom 1 has no modes.
    pub max_q1_1: f64,
    /// Samples compared (the shorter run if one stopped early).
    pub samples: usize,
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Compare `flexible` with `rigid` sample by sample.
pub fn compare(flexible: &Results, rigid: &Results) -> Deviations {
    fn angle(r: &Results) -> &[f64] {
        r.booms.get(1).or(r.booms.first()).map_or(&[], |b| &b.angle)
    }
    Deviations {
        max_theta2: max_abs_diff(angle(flexible), angle(rigid)),
        max_px: max_abs_diff(&flexible.platform.x, &rigid.platform.x),
        max_py: max_abs_diff(&flexible.platform.y, &rigid.platform.y),
        max_q1_1: flexible.max_first_mode(),
        samples: flexible.len().min(rigid.len()),
    }
}

/// How a manoeuvre went: the platform against its rigid, ideally tracked path, the vibration
/// left after the motion, and what the cylinders had to do.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MotionMetrics {
    /// When the references stop moving (s): the end of the last segment, delayed by the shaper,
    /// or the emergency stop; 0 without a manoeuvre.
    pub motion_end_s: f64,
    /// The window of the residual vibration: [motion_end, motion_end + 5 s], cut at the end of
    /// the run (s).
    pub residual_window_s: [f64; 2],
    /// max |P - P_ideal| over the run (m): the platform against the rigid arm whose cylinders
    /// follow the same references exactly.
    pub platform_max_deviation_m: f64,
    /// RMS of |P - P_ideal| over the run (m).
    pub platform_rms_deviation_m: f64,
    /// The path error during the motion: max |P - P_ideal| from the motion's start to its end
    /// (over the whole run when nothing moves) (m). The ideal twin follows the references of the
    /// manoeuvre without any deflection compensation, so P_ideal is the commanded path.
    pub platform_path_error_max_m: f64,
    /// RMS of |P - P_ideal| over the same samples (m).
    pub platform_path_error_rms_m: f64,
    /// |P - P_ideal| at the end of the run (m): where the platform stands against the commanded
    /// point.
    pub platform_path_error_final_m: f64,
    /// Residual vibration: the larger of the peak-to-peak ranges of px and py in the window (m).
    pub residual_peak_to_peak_m: f64,
    /// The same peak-to-peak range after removing a least-squares quadratic trend from px and
    /// py in the window (m): the vibration without the slow creep of the position loops
    /// (which settle a leakage-driven tracking error over seconds).
    pub residual_vibration_peak_to_peak_m: f64,
    /// Residual vibration: max |a_P| of the platform in the window (m/s^2).
    pub residual_peak_acceleration_m_s2: f64,
    /// RMS of |a_P| in the window (m/s^2): how long the vibration lasts, not only its start.
    pub residual_rms_acceleration_m_s2: f64,
    /// One entry per cylinder.
    pub cylinders: Vec<CylinderMetrics>,
}

/// What one cylinder had to do.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CylinderMetrics {
    /// Cylinder number, from 1.
    pub cylinder: usize,
    /// max |F| on the arm (N).
    pub peak_force_n: f64,
    /// Highest piston-side pressure (Pa), hydraulic drives only.
    pub peak_pressure_piston_pa: Option<f64>,
    /// Highest rod-side pressure (Pa), hydraulic drives only.
    pub peak_pressure_rod_pa: Option<f64>,
    /// Lowest pressure of either chamber (Pa, gauge), hydraulic drives only: below about
    /// -1e5 Pa the oil would cavitate, which the model does not represent.
    pub min_pressure_pa: Option<f64>,
    /// max |y - y_ref| (m), driven cylinders only.
    pub max_tracking_error_m: Option<f64>,
    /// RMS of y - y_ref (m), driven cylinders only.
    pub rms_tracking_error_m: Option<f64>,
}

/// Gauge pressure below which a chamber would cavitate (Pa): about absolute vacuum.
pub const CAVITATION_PRESSURE: f64 = -1e5;

/// Residual vibration is measured over this long after the motion (s).
pub const RESIDUAL_WINDOW: f64 = 5.0;

impl MotionMetrics {
    /// What a reader of these metrics must be told: a chamber below the cavitation pressure
    /// (which the model does not represent), and a residual window cut short by the end of
    /// the run. One sentence each; none when all is well.
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        for c in &self.cylinders {
            if let Some(p) = c.min_pressure_pa.filter(|p| *p < CAVITATION_PRESSURE) {
                out.push(format!(
                    "cylinder {} reaches {:.1} bar (gauge), below vacuum: the oil would cavitate there, which the model does not represent",
                    c.cylinder,
                    p / 1e5
                ));
            }
        }
        let window = self.residual_window_s[1] - self.residual_window_s[0];
        if window < 0.99 * RESIDUAL_WINDOW {
            out.push(format!(
                "the residual window is only {window:.2} s long (the run ends {window:.2} s after the motion): raise t_end for the full 5 s"
            ));
        }
        out
    }
}

fn range(v: impl Iterator<Item = f64>) -> f64 {
    let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
        (lo.min(x), hi.max(x))
    });
    if hi >= lo {
        hi - lo
    } else {
        f64::NAN
    }
}

/// Metrics of `run` against `ideal` (sampled on the same grid) for a motion from `motion[0]`
/// to `motion[1]` (s).
pub fn motion_metrics(run: &Results, ideal: &Results, motion: [f64; 2]) -> MotionMetrics {
    let [motion_start, motion_end] = motion;
    let t = &run.time;
    let (px, py) = (&run.platform.x, &run.platform.y);
    let (ix, iy) = (&ideal.platform.x, &ideal.platform.y);
    let n = px.len().min(ix.len());
    let deviation: Vec<f64> = (0..n)
        .map(|i| (px[i] - ix[i]).hypot(py[i] - iy[i]))
        .collect();
    let moving: Vec<f64> = if motion_end > motion_start {
        (0..n)
            .filter(|&i| t[i] >= motion_start - 1e-12 && t[i] <= motion_end + 1e-12)
            .map(|i| deviation[i])
            .collect()
    } else {
        deviation.clone()
    };
    let t_last = t.last().copied().unwrap_or(0.0);
    let window = [
        motion_end.min(t_last),
        (motion_end + RESIDUAL_WINDOW).min(t_last),
    ];
    let inside: Vec<usize> = (0..t.len())
        .filter(|&i| t[i] >= window[0] - 1e-12 && t[i] <= window[1] + 1e-12)
        .collect();
    let (ax, ay) = (&run.platform.ax, &run.platform.ay);
    let peak = |p: &[f64]| p.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let cylinders = run
        .cylinders
        .iter()
        .enumerate()
        .map(|(j, c)| {
            let error: Option<Vec<f64>> = c
                .reference
                .as_ref()
                .map(|r| c.length.iter().zip(r).map(|(y, r)| y - r).collect());
            let hydraulic = c.hydraulic.as_ref();
            CylinderMetrics {
                cylinder: j + 1,
                peak_force_n: c.force.iter().map(|v| v.abs()).fold(0.0, f64::max),
                peak_pressure_piston_pa: hydraulic.map(|h| peak(&h.piston_pressure)),
                peak_pressure_rod_pa: hydraulic.map(|h| peak(&h.rod_pressure)),
                min_pressure_pa: hydraulic.and_then(|h| {
                    h.piston_pressure
                        .iter()
                        .chain(&h.rod_pressure)
                        .copied()
                        .reduce(f64::min)
                }),
                max_tracking_error_m: error
                    .as_ref()
                    .map(|e| e.iter().map(|v| v.abs()).fold(0.0, f64::max)),
                rms_tracking_error_m: error.as_ref().map(|e| rms(e)),
            }
        })
        .collect();
    MotionMetrics {
        motion_end_s: motion_end,
        residual_window_s: window,
        platform_max_deviation_m: deviation.iter().copied().fold(0.0, f64::max),
        platform_rms_deviation_m: rms(&deviation),
        platform_path_error_max_m: moving.iter().copied().fold(0.0, f64::max),
        platform_path_error_rms_m: rms(&moving),
        platform_path_error_final_m: deviation.last().copied().unwrap_or(f64::NAN),
        residual_peak_to_peak_m: range(inside.iter().map(|&i| px[i]))
            .max(range(inside.iter().map(|&i| py[i]))),
        residual_vibration_peak_to_peak_m: detrended_range(&inside, t, px)
            .max(detrended_range(&inside, t, py)),
        residual_peak_acceleration_m_s2: inside
            .iter()
            .map(|&i| ax[i].hypot(ay[i]))
            .fold(0.0, f64::max),
        residual_rms_acceleration_m_s2: rms(&inside
            .iter()
            .map(|&i| ax[i].hypot(ay[i]))
            .collect::<Vec<_>>()),
        cylinders,
    }
}

/// Peak-to-peak range of `y[i]` over the samples `inside` after subtracting the least-squares
/// quadratic in t (normal equations in the centred time; well conditioned over seconds).
fn detrended_range(inside: &[usize], t: &[f64], y: &[f64]) -> f64 {
    if inside.len() < 4 {
        return f64::NAN;
    }
    let t0 = inside.iter().map(|&i| t[i]).sum::<f64>() / inside.len() as f64;
    let mut a = nalgebra::Matrix3::<f64>::zeros();
    let mut b = nalgebra::Vector3::<f64>::zeros();
    for &i in inside {
        let s = t[i] - t0;
        let basis = nalgebra::Vector3::new(1.0, s, s * s);
        a += basis * basis.transpose();
        b += basis * y[i];
    }
    let Some(c) = a.lu().solve(&b) else {
        return f64::NAN;
    };
    range(inside.iter().map(|&i| {
        let s = t[i] - t0;
        y[i] - (c[0] + c[1] * s + c[2] * s * s)
    }))
}

fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1 mm, 1.5 Hz oscillation on a 4 mm quadratic creep: the detrended range is the
    /// oscillation's 2 mm to within the part of the sine that the least-squares quadratic takes
    /// over a window of w T = 47 rad (its linear term picks up to about 6 / (w T) = 13 % of the
    /// amplitude); the raw range is dominated by the creep.
    #[test]
    fn detrending_separates_vibration_from_creep() {
        let t: Vec<f64> = (0..=5000).map(|i| i as f64 * 1e-3).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|&s| {
                1e-3 * (2.0 * std::f64::consts::PI * 1.5 * s).sin() + 4e-3 * (s / 5.0).powi(2)
            })
            .collect();
        let inside: Vec<usize> = (0..t.len()).collect();
        let d = detrended_range(&inside, &t, &y);
        assert!((d - 2e-3).abs() < 0.13 * 2e-3, "{d}");
        assert!(range(y.iter().copied()) > 4e-3);
    }
}
