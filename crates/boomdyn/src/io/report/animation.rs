//! The animation's data: the arm at a decimated set of frames, embedded in the page as JSON
//! and drawn by `report.js` (and by [`super::gif`]).
//!
//! A point of the arm ([`ArmPose::points`]) is its rigid part r (the pose with the modal
//! coordinates zeroed) plus its deflection d = pose - r, and a viewer draws the deflection
//! magnified s times as r + s d, exactly (the positions are linear in the modal coordinates at
//! fixed angles). r follows from the boom angles and the point's [`Anchor`] (chord geometry:
//! r = sum_{j<k} l_j e_j + x e_k), so each frame stores the angles (in microradians) and d of
//! every point (in units of the track's largest |d| / 30 000), as integers, to keep a 12.5 s
//! run's page small. [`Animation::point`] reads a point back.

use crate::analysis::ModalAnalysis;
use crate::model::{CylinderEnd, Model};
use crate::simulation::{ArmPose, PoseDrawer, Results};
use serde::Serialize;

/// Unit of the stored boom angles (rad): 16 um at the tip of a 16 m arm.
const ANGLE_UNIT: f64 = 1e-6;
/// Largest stored deflection integer.
const DEFLECTION_STEPS: f64 = 30_000.0;
/// Budget of stored numbers over all tracks (the angles and d of every point of every frame):
/// about 6 characters each in the page, so the animation stays near 1 MB whatever the run's
/// length.
const NUMBER_BUDGET: usize = 150_000;
/// At most this many frames per track: 48 per second over a 12.5 s run; the page interpolates
/// between them.
const MAX_FRAMES: usize = 600;
/// At least this many frames when the run has them.
const MIN_FRAMES: usize = 50;
/// The default magnification draws the largest deflection as this fraction of its boom's length.
pub const DEFAULT_DEFLECTION_FRACTION: f64 = 0.05;
/// Visible oscillation of the lowest mode in the modes page (Hz); higher modes faster, see
/// [`Animation::modes`].
const MODE_DISPLAY_HZ: f64 = 0.5;
/// Length of the modes page's time axis (s).
const MODE_LOOP_S: f64 = 8.0;

/// What the page animates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// One run beside its rigid, ideally tracked twin.
    Run,
    /// The flexible run beside the rigid one.
    Compare,
    /// The variants of the control study side by side.
    Control,
    /// Natural mode shapes, each oscillating.
    Modes,
}

/// The whole animation.
#[derive(Debug, Clone, Serialize)]
pub struct Animation {
    /// What is animated.
    pub kind: Kind,
    /// Frame times (s), shared by every track of a run; one time 0 for the modes.
    pub time: Vec<f64>,
    /// Length of the time axis (s): the last sample of the runs, or the modes' loop.
    pub duration: f64,
    /// Interval of the run's samples (s), before decimation.
    pub sample_interval: f64,
    /// Chord length of each boom (m).
    pub boom_lengths: Vec<f64>,
    /// Points on each boom's centre line.
    pub points_per_boom: usize,
    /// Number of cylinders.
    pub cylinders: usize,
    /// Unit of the stored boom angles (rad).
    pub angle_unit: f64,
    /// Where each point of a frame sits on the arm, in the order of [`ArmPose::points`].
    pub anchors: Vec<Anchor>,
    /// The points fixed to the ground (m): the pivot of boom 1 and the ground ends of the
    /// cylinders.
    pub fixed_points: Vec<[f64; 2]>,
    /// The magnification that draws the largest deflection as 5 % of its boom's length; 1
    /// without deflection.
    pub default_scale: f64,
    /// The largest deflection over its boom's length at magnification 1 (1): the page shows
    /// the fraction drawn at the magnification chosen.
    pub largest_deflection: f64,
    /// The panels, side by side.
    pub panels: Vec<Panel>,
}

/// Where a point sits: at an abscissa of a boom's chord, or fixed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Anchor {
    /// The boom (0-based), or none for a point fixed to the ground.
    pub boom: Option<usize>,
    /// On a boom: [chord abscissa (m), 0]; fixed: the point (m).
    pub at: [f64; 2],
}

/// One drawing area.
#[derive(Debug, Clone, Serialize)]
pub struct Panel {
    /// Caption.
    pub title: String,
    /// The arms drawn in it, ghosts first.
    pub tracks: Vec<Track>,
    /// For a mode shape: its oscillation.
    pub oscillation: Option<Oscillation>,
}

/// How a mode shape is shown oscillating: r + s cos(2 pi display_hz t) d.
#[derive(Debug, Clone, Serialize)]
pub struct Oscillation {
    /// Natural frequency (Hz); none for an unstable mode.
    pub frequency_hz: Option<f64>,
    /// Damping ratio.
    pub damping_ratio: f64,
    /// Growth rate of an unstable mode (1/s).
    pub growth_rate: Option<f64>,
    /// Frequency of the drawing's oscillation (Hz), slowed down to be seen.
    pub display_hz: f64,
}

/// One arm over the frames.
#[derive(Debug, Clone, Serialize)]
pub struct Track {
    /// Legend label.
    pub label: String,
    /// Drawn as a grey ghost (the rigid arm) rather than in the arm's colours.
    pub ghost: bool,
    /// Frames stored (fewer than the animation's when the run stopped early).
    pub frames: usize,
    /// Boom angles theta_k, frame by frame, in units of `angle_unit`.
    pub angles: Vec<i64>,
    /// Deflections d, frame by frame, point by point, x then y, in units of
    /// `deflection_unit`; empty when none.
    pub deflection: Vec<i64>,
    /// Unit of `deflection` (m).
    pub deflection_unit: f64,
    /// Cylinder forces and pressures, frame by frame.
    pub cylinders: Vec<CylinderTrack>,
}

/// What one cylinder carries over the frames, rounded for display.
#[derive(Debug, Clone, Serialize)]
pub struct CylinderTrack {
    /// Force on the arm, pushing positive (N, to 1 N).
    pub force_n: Vec<i64>,
    /// Piston-side pressure (kPa, to 1 kPa), for a hydraulic cylinder.
    pub piston_pressure_kpa: Option<Vec<i64>>,
    /// Rod-side pressure (kPa, to 1 kPa), for a hydraulic cylinder.
    pub rod_pressure_kpa: Option<Vec<i64>>,
}

/// One arm to animate: its samples and the model that draws them.
pub(crate) struct TrackInput<'a> {
    pub label: String,
    pub ghost: bool,
    pub results: &'a Results,
    pub model: &'a Model,
}

/// One panel to animate.
pub(crate) struct PanelInput<'a> {
    pub title: String,
    pub tracks: Vec<TrackInput<'a>>,
}

/// Points on each centre line: enough for the shortest mode's half wave to look round.
fn points_per_boom(model: &Model) -> usize {
    let modes = model.booms.iter().map(|b| b.modes).max().unwrap_or(0);
    (4 * modes + 5).clamp(13, 65)
}

/// The pivot of boom 1 and the cylinder ends fixed to the ground (m).
fn fixed_points(model: Option<&Model>) -> Vec<[f64; 2]> {
    let mut out = vec![[0.0, 0.0]];
    for c in model.map_or(&[][..], |m| &m.cylinders[..]) {
        for end in c.ends {
            if let CylinderEnd::Ground(p) = end {
                out.push(p);
            }
        }
    }
    out
}

/// The anchors of the points of [`ArmPose::points`] for `model` with `points` per boom.
fn anchors(model: &Model, points: usize) -> Vec<Anchor> {
    let on = |boom: usize, x: f64| Anchor {
        boom: Some(boom),
        at: [x, 0.0],
    };
    let mut out = Vec::new();
    for (k, b) in model.booms.iter().enumerate() {
        out.extend((0..points).map(|i| on(k, b.length * i as f64 / (points - 1) as f64)));
    }
    for c in &model.cylinders {
        for end in c.ends {
            out.push(match end {
                CylinderEnd::Ground(p) => Anchor { boom: None, at: p },
                CylinderEnd::Boom { boom, abscissa, .. } => on(boom, abscissa),
            });
        }
    }
    let last = model.booms.len().saturating_sub(1);
    out.push(on(last, model.booms.get(last).map_or(0.0, |b| b.length)));
    out
}

/// Round `v` to the nearest multiple of `unit`, as an integer (half away from zero; a cast
/// rather than a call of `round`, for the hundreds of thousands of stored numbers).
fn quantize(v: f64, unit: f64) -> i64 {
    let x = v / unit;
    (x + 0.5f64.copysign(x)) as i64
}

/// The boom angles and the deflections of every point at the samples `indices`, unquantized
/// (no deflections for a rigid model).
fn poses(input: &TrackInput<'_>, indices: &[usize], points: usize) -> (Vec<f64>, Vec<f64>) {
    let (mut angles, mut deflection) = (Vec::new(), Vec::new());
    let flexible = input.model.booms.iter().any(|b| b.modes > 0);
    let drawer = PoseDrawer::new(input.model, points);
    let nb = input.model.booms.len();
    for &i in indices {
        let z = input.results.z(i);
        angles.extend_from_slice(&z[..nb]);
        if flexible {
            let r = drawer.rigid(&z).points();
            let p = drawer.pose(&z).points();
            for (a, b) in r.iter().zip(&p) {
                deflection.extend([b[0] - a[0], b[1] - a[1]]);
            }
        }
    }
    (angles, deflection)
}

/// The largest |d| of a boom's centre-line points over all frames, relative to the boom's
/// length; `deflection` holds frames of `per_frame` points, the booms' `points` each first.
fn largest_relative_deflection(
    deflection: &[f64],
    lengths: &[f64],
    points: usize,
    per_frame: usize,
) -> f64 {
    let mut largest: f64 = 0.0;
    for frame in deflection.chunks_exact(2 * per_frame) {
        for (k, &l) in lengths.iter().enumerate() {
            for p in 0..points {
                let i = 2 * (k * points + p);
                largest = largest.max(frame[i].hypot(frame[i + 1]) / l);
            }
        }
    }
    largest
}

impl Track {
    fn new(input: &TrackInput<'_>, indices: &[usize], points: usize) -> (Track, Vec<f64>) {
        let (angles, deflection) = poses(input, indices, points);
        let largest = deflection.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let deflection_unit = largest / DEFLECTION_STEPS;
        let stored = if largest > 0.0 {
            deflection
                .iter()
                .map(|&v| quantize(v, deflection_unit))
                .collect()
        } else {
            Vec::new()
        };
        let pick = |v: &[f64], unit: f64| {
            indices
                .iter()
                .map(|&i| quantize(v[i], unit))
                .collect::<Vec<_>>()
        };
        let cylinders = input
            .results
            .cylinders
            .iter()
            .map(|c| CylinderTrack {
                force_n: pick(&c.force, 1.0),
                piston_pressure_kpa: c.hydraulic.as_ref().map(|h| pick(&h.piston_pressure, 1e3)),
                rod_pressure_kpa: c.hydraulic.as_ref().map(|h| pick(&h.rod_pressure, 1e3)),
            })
            .collect();
        let track = Track {
            label: input.label.clone(),
            ghost: input.ghost,
            frames: indices.len(),
            angles: angles.iter().map(|&v| quantize(v, ANGLE_UNIT)).collect(),
            deflection: stored,
            deflection_unit,
            cylinders,
        };
        (track, deflection)
    }
}

/// The magnification that draws the largest relative deflection as
/// [`DEFAULT_DEFLECTION_FRACTION`] of its boom; 1 when nothing deflects.
fn default_scale(largest_relative: f64) -> f64 {
    if largest_relative > 1e-12 {
        let s = DEFAULT_DEFLECTION_FRACTION / largest_relative;
        // Two significant digits, so the factor shown is a round number.
        let e = 10f64.powi(s.log10().floor() as i32 - 1);
        ((s / e).round() * e).max(1.0)
    } else {
        1.0
    }
}

impl Animation {
    /// The animation of runs on one time grid, each panel with its tracks. The samples are
    /// decimated evenly so that all tracks together stay within the page's budget.
    pub(crate) fn runs(kind: Kind, panels: &[PanelInput<'_>]) -> Animation {
        let tracks: Vec<&TrackInput<'_>> = panels.iter().flat_map(|p| &p.tracks).collect();
        let first = tracks.first().map(|t| t.results);
        let model = tracks.first().map(|t| t.model);
        let time = first.map_or(&[][..], |r| &r.time[..]);
        let samples = time.len();
        let points = model.map_or(13, points_per_boom);
        let boom_lengths: Vec<f64> =
            model.map_or(Vec::new(), |m| m.booms.iter().map(|b| b.length).collect());
        let cylinders = model.map_or(0, |m| m.cylinders.len());
        let per_frame_points = boom_lengths.len() * points + 2 * cylinders + 1;
        let per_frame: usize = tracks
            .iter()
            .map(|t| {
                let flexible = t.model.booms.iter().any(|b| b.modes > 0);
                boom_lengths.len() + if flexible { 2 * per_frame_points } else { 0 }
            })
            .sum();
        let frames = (NUMBER_BUDGET / per_frame.max(1))
            .clamp(MIN_FRAMES, MAX_FRAMES)
            .min(samples);
        let stride = if frames > 1 {
            (samples - 1).div_ceil(frames - 1).max(1)
        } else {
            1
        };
        let mut indices: Vec<usize> = (0..samples).step_by(stride).collect();
        if samples > 0 && indices.last() != Some(&(samples - 1)) {
            indices.push(samples - 1);
        }
        let mut largest: f64 = 0.0;
        let mut out_panels = Vec::new();
        for p in panels {
            let mut out_tracks = Vec::new();
            for t in &p.tracks {
                let own: Vec<usize> = indices
                    .iter()
                    .copied()
                    .filter(|&i| i < t.results.len())
                    .collect();
                let (track, deflection) = Track::new(t, &own, points);
                largest = largest.max(largest_relative_deflection(
                    &deflection,
                    &boom_lengths,
                    points,
                    per_frame_points,
                ));
                out_tracks.push(track);
            }
            // Ghosts first, so that the arm is drawn over them.
            out_tracks.sort_by_key(|t| !t.ghost);
            out_panels.push(Panel {
                title: p.title.clone(),
                tracks: out_tracks,
                oscillation: None,
            });
        }
        let sample_interval = if samples > 1 { time[1] - time[0] } else { 0.0 };
        Animation {
            kind,
            time: indices
                .iter()
                .map(|&i| (time[i] * 1e6).round() / 1e6)
                .collect(),
            duration: time.last().copied().unwrap_or(0.0),
            sample_interval,
            boom_lengths,
            points_per_boom: points,
            cylinders,
            angle_unit: ANGLE_UNIT,
            anchors: model.map_or(Vec::new(), |m| anchors(m, points)),
            fixed_points: fixed_points(model),
            default_scale: default_scale(largest),
            largest_deflection: largest,
            panels: out_panels,
        }
    }

    /// The first `count` mode shapes of `analysis`, one panel each: the arm at its equilibrium
    /// displaced along the (linearized) shape, oscillating at 0.5 Hz x sqrt(f / f_1) so that
    /// every mode is seen moving and the higher ones move faster.
    pub(crate) fn modes(analysis: &ModalAnalysis, count: usize) -> Animation {
        let model = &analysis.model;
        let z0 = &analysis.equilibrium.z;
        let points = points_per_boom(model);
        let boom_lengths: Vec<f64> = model.booms.iter().map(|b| b.length).collect();
        let rest = ArmPose::new(model, z0, points).points();
        let lowest = analysis
            .modes
            .iter()
            .find_map(|m| m.frequency_hz)
            .unwrap_or(1.0);
        let mut largest: f64 = 0.0;
        let mut panels = Vec::new();
        for (i, m) in analysis.modes.iter().take(count).enumerate() {
            // The shape's largest entry moved by 1e-6 (rad or m): small enough to be linear.
            let big = m.shape.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let eps = if big > 0.0 { 1e-6 / big } else { 0.0 };
            let z: Vec<f64> = z0.iter().zip(&m.shape).map(|(a, p)| a + eps * p).collect();
            let moved = ArmPose::new(model, &z, points).points();
            let mut deflection = Vec::new();
            for (a, b) in rest.iter().zip(&moved) {
                if eps > 0.0 {
                    deflection.extend([(b[0] - a[0]) / eps, (b[1] - a[1]) / eps]);
                } else {
                    deflection.extend([0.0, 0.0]);
                }
            }
            largest = largest.max(largest_relative_deflection(
                &deflection,
                &boom_lengths,
                points,
                rest.len(),
            ));
            let biggest = deflection.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let unit = biggest / DEFLECTION_STEPS;
            let label = match m.frequency_hz {
                Some(f) => format!(
                    "mode {}: {:.3} Hz, damping {:.2} %",
                    i + 1,
                    f,
                    100.0 * m.damping_ratio
                ),
                None => format!(
                    "mode {}: unstable, growth {:.3} 1/s",
                    i + 1,
                    m.growth_rate.unwrap_or(0.0)
                ),
            };
            let display_hz = MODE_DISPLAY_HZ
                * m.frequency_hz
                    .map_or(1.0, |f| (f / lowest).max(0.0).sqrt().clamp(1.0, 6.0));
            let quantized: Vec<i64> = z0[..model.booms.len()]
                .iter()
                .map(|&v| quantize(v, ANGLE_UNIT))
                .collect();
            panels.push(Panel {
                title: label,
                tracks: vec![
                    Track {
                        label: "at rest".into(),
                        ghost: true,
                        frames: 1,
                        angles: quantized.clone(),
                        deflection: Vec::new(),
                        deflection_unit: 0.0,
                        cylinders: Vec::new(),
                    },
                    Track {
                        label: "mode shape (magnified)".into(),
                        ghost: false,
                        frames: 1,
                        angles: quantized,
                        deflection: if unit > 0.0 {
                            deflection.iter().map(|&v| quantize(v, unit)).collect()
                        } else {
                            Vec::new()
                        },
                        deflection_unit: unit,
                        cylinders: Vec::new(),
                    },
                ],
                oscillation: Some(Oscillation {
                    frequency_hz: m.frequency_hz,
                    damping_ratio: m.damping_ratio,
                    growth_rate: m.growth_rate,
                    display_hz,
                }),
            });
        }
        Animation {
            kind: Kind::Modes,
            time: vec![0.0],
            duration: MODE_LOOP_S,
            sample_interval: 0.0,
            boom_lengths,
            points_per_boom: points,
            cylinders: model.cylinders.len(),
            angle_unit: ANGLE_UNIT,
            anchors: anchors(model, points),
            fixed_points: fixed_points(Some(model)),
            default_scale: default_scale(largest),
            largest_deflection: largest,
            panels,
        }
    }

    /// Point `k` of `track` at its stored frame `frame` (the last one beyond), deflection
    /// magnified `s` times: r + s d (m), as `report.js` draws it.
    ///
    /// # Panics
    /// If `k` is not below [`Animation::points_per_frame`].
    pub fn point(&self, track: &Track, frame: usize, s: f64, k: usize) -> [f64; 2] {
        let frame = frame.min(track.frames.saturating_sub(1));
        let nb = self.boom_lengths.len();
        let angle = |j: usize| track.angles[frame * nb + j] as f64 * self.angle_unit;
        let anchor = self.anchors[k];
        let mut p = match anchor.boom {
            None => anchor.at,
            Some(b) => {
                let mut p = [0.0, 0.0];
                for j in 0..=b {
                    let length = if j < b {
                        self.boom_lengths[j]
                    } else {
                        anchor.at[0]
                    };
                    let (sin, cos) = angle(j).sin_cos();
                    p = [p[0] + length * cos, p[1] + length * sin];
                }
                p
            }
        };
        let a = 2 * (frame * self.points_per_frame() + k);
        if let Some(d) = track.deflection.get(a..a + 2) {
            p[0] += s * d[0] as f64 * track.deflection_unit;
            p[1] += s * d[1] as f64 * track.deflection_unit;
        }
        p
    }

    /// Points of one frame: every boom's, two per cylinder, the platform.
    pub fn points_per_frame(&self) -> usize {
        self.boom_lengths.len() * self.points_per_boom + 2 * self.cylinders + 1
    }
}
