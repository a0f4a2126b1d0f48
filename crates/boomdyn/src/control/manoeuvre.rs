//! Manoeuvres: the reference length y_ref(t) of each driven cylinder, built from segments.
//!
//! A segment changes the cylinder's length by `stroke` (m) or the joint angle it spans by
//! `angle` (rad) over `duration` (s) with a smooth [`Profile`], or holds (neither given).
//! Segments follow each other. A joint angle phi = th_outer - th_inner (th = 0 for the ground)
//! is turned into a length by the rigid geometry of the joint:
//!   y(phi) = |R(phi) u_b - u_a|,
//! where u_a is the inner attachment point relative to the joint's pivot in the inner body's
//! frame and u_b the outer one in the outer body's frame; so y_ref = y0 + y(phi(t)) - y(phi0),
//! y_ref' = y_phi phi', y_ref'' = y_phiphi phi'^2 + y_phi phi''. An input shaper, if any, is
//! applied to the whole reference, y_shaped(t) = sum_i A_i y_ref(t - t_i), and a deflection
//! compensation, if any, after it: y_c(t) = y_shaped(t) + delta(t) ([`Correction`]). An
//! emergency stop at t_s freezes the reference at its value then (rates zero).

use super::compensation::Correction;
use super::profile::{scaled, Profile};
use super::shaping::Shaper;
use crate::model::{Arm, Attachment};
use serde::{Deserialize, Serialize};

/// One piece of a cylinder's reference.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// Duration (s), > 0.
    pub duration: f64,
    /// Change of the cylinder length over the segment (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stroke: Option<f64>,
    /// Change of the joint angle spanned by the cylinder, outer body minus inner body,
    /// counterclockwise positive (rad).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle: Option<f64>,
    /// Shape of the motion in time.
    #[serde(default)]
    pub profile: Profile,
}

/// The segments of one cylinder, in sequence from t = 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CylinderPlan {
    /// Segments in order; none means the cylinder holds its initial length.
    #[serde(default)]
    pub segments: Vec<Segment>,
}

/// A manoeuvre of the whole arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Manoeuvre {
    /// One plan per cylinder, in the order of `cylinders` (missing ones hold).
    #[serde(default)]
    pub cylinders: Vec<CylinderPlan>,
    /// Emergency stop (s): every valve command drops to zero and every stroke reference
    /// freezes at this time.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_time: Option<f64>,
}

/// What a cylinder's segments change.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Stroke,
    Angle(JointGeometry),
}

/// The rigid geometry of a cylinder spanning one joint (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointGeometry {
    /// Inner attachment relative to the pivot, in the inner body's frame (m).
    pub inner: [f64; 2],
    /// Outer attachment relative to the pivot, in the outer body's frame (m).
    pub outer: [f64; 2],
    /// The outer body (boom index); the inner one is `outer - 1`, or the ground for boom 0.
    pub outer_boom: usize,
}

impl JointGeometry {
    /// The geometry of cylinder `cylinder` of `arm` (0-based), if its ends sit on two adjacent
    /// bodies (ground and boom 1, or booms k and k + 1).
    pub fn of(arm: &Arm, cylinder: usize) -> Option<JointGeometry> {
        let c = &arm.cylinders[cylinder];
        let body = |a: &Attachment| match a {
            Attachment::Ground { .. } => -1,
            Attachment::Boom { boom, .. } => *boom as i64,
        };
        let (inner, outer) = if body(&c.base) < body(&c.rod) {
            (c.base, c.rod)
        } else {
            (c.rod, c.base)
        };
        let outer_boom = body(&outer);
        if outer_boom != body(&inner) + 1 {
            return None;
        }
        let inner = match inner {
            Attachment::Ground { x, y } => [x, y],
            Attachment::Boom { boom, abscissa } => [abscissa - arm.booms[boom].length, 0.0],
        };
        let outer = match outer {
            Attachment::Boom { abscissa, .. } => [abscissa, 0.0],
            Attachment::Ground { .. } => unreachable!("the outer end is on a boom"),
        };
        Some(JointGeometry {
            inner,
            outer,
            outer_boom: outer_boom as usize,
        })
    }

    /// The joint angle at the boom angles `theta` (rad).
    pub fn angle(&self, theta: &[f64]) -> f64 {
        let k = self.outer_boom;
        theta[k] - if k == 0 { 0.0 } else { theta[k - 1] }
    }

    /// (y, dy/dphi, d2y/dphi2) at joint angle `phi` (m, m/rad, m/rad^2).
    pub fn length(&self, phi: f64) -> [f64; 3] {
        let (s, c) = phi.sin_cos();
        let r = [
            c * self.outer[0] - s * self.outer[1],
            s * self.outer[0] + c * self.outer[1],
        ];
        let d = [r[0] - self.inner[0], r[1] - self.inner[1]];
        let dd = [-r[1], r[0]];
        let ddd = [-r[0], -r[1]];
        let y = (d[0] * d[0] + d[1] * d[1]).sqrt();
        let y1 = (d[0] * dd[0] + d[1] * dd[1]) / y;
        let y2 = (dd[0] * dd[0] + dd[1] * dd[1] + d[0] * ddd[0] + d[1] * ddd[1] - y1 * y1) / y;
        [y, y1, y2]
    }
}

/// The reference y_ref(t) of one cylinder (m, m/s, m/s^2).
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    start_length: f64,
    start_angle: f64,
    kind: Kind,
    /// (start time, duration, amount, profile) of each moving segment.
    moves: Vec<(f64, f64, f64, Profile)>,
    motion_end: f64,
    shaper: Option<Shaper>,
    correction: Option<Correction>,
    stop_time: Option<f64>,
}

/// Why a cylinder's plan gives no reference; `field` is its path in the scenario file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// Stroke and angle segments in one plan.
    #[error("{field}: mixes stroke and angle segments: expected one kind per cylinder")]
    MixedSegments {
        /// The plan.
        field: String,
    },
    /// Angle segments on a cylinder that does not span one joint.
    #[error("{field}: angle segments need a cylinder between two adjacent bodies (ground and boom 1, or booms k and k+1)")]
    NoJoint {
        /// The plan.
        field: String,
    },
    /// A segment without a positive finite duration.
    #[error("{field}.duration = {}: expected a finite duration > 0 s", crate::model::Short(*value))]
    Duration {
        /// The segment.
        field: String,
        /// The duration given (s).
        value: f64,
    },
    /// A bad motion profile.
    #[error("{field}: {source}")]
    Profile {
        /// The profile.
        field: String,
        /// What is wrong with it.
        source: super::profile::ProfileError,
    },
    /// A change that is not a finite number.
    #[error("{field}: {} is not a finite change", crate::model::Short(*value))]
    NotFinite {
        /// The segment.
        field: String,
        /// The change given (m or rad).
        value: f64,
    },
}

impl Reference {
    /// A reference that holds `length` (m).
    pub fn hold(length: f64) -> Reference {
        Reference {
            start_length: length,
            start_angle: 0.0,
            kind: Kind::Stroke,
            moves: Vec::new(),
            motion_end: 0.0,
            shaper: None,
            correction: None,
            stop_time: None,
        }
    }

    /// The reference of cylinder `cylinder` of `arm` following `plan` from `start_length` (m)
    /// at the boom angles `theta` (rad). `field` names the plan in errors.
    pub fn new(
        arm: &Arm,
        cylinder: usize,
        plan: &CylinderPlan,
        start_length: f64,
        theta: &[f64],
        field: &str,
    ) -> Result<Reference, ReferenceError> {
        let strokes = plan.segments.iter().any(|s| s.stroke.is_some());
        let angles = plan.segments.iter().any(|s| s.angle.is_some());
        if strokes && angles {
            return Err(ReferenceError::MixedSegments {
                field: field.to_string(),
            });
        }
        let kind = if angles {
            Kind::Angle(JointGeometry::of(arm, cylinder).ok_or_else(|| {
                ReferenceError::NoJoint {
                    field: field.to_string(),
                }
            })?)
        } else {
            Kind::Stroke
        };
        let mut t = 0.0;
        let mut moves = Vec::new();
        let mut motion_end: f64 = 0.0;
        for (i, s) in plan.segments.iter().enumerate() {
            let at = format!("{field}.segments[{}]", i + 1);
            if !(s.duration.is_finite() && s.duration > 0.0) {
                return Err(ReferenceError::Duration {
                    field: at,
                    value: s.duration,
                });
            }
            s.profile
                .validate()
                .map_err(|source| ReferenceError::Profile {
                    field: format!("{at}.profile"),
                    source,
                })?;
            if let Some(amount) = s.stroke.or(s.angle) {
                if !amount.is_finite() {
                    return Err(ReferenceError::NotFinite {
                        field: at,
                        value: amount,
                    });
                }
                moves.push((t, s.duration, amount, s.profile));
                motion_end = t + s.duration;
            }
            t += s.duration;
        }
        let start_angle = match kind {
            Kind::Angle(g) => g.angle(theta),
            Kind::Stroke => 0.0,
        };
        Ok(Reference {
            start_length,
            start_angle,
            kind,
            moves,
            motion_end,
            shaper: None,
            correction: None,
            stop_time: None,
        })
    }

    /// Shape the whole reference with `shaper`.
    pub fn with_shaper(mut self, shaper: Option<Shaper>) -> Reference {
        self.shaper = shaper;
        self
    }

    /// Add the deflection compensation `correction` to the (shaped) reference; the motion's
    /// start and end stay those of the manoeuvre.
    pub fn with_correction(mut self, correction: Option<Correction>) -> Reference {
        self.correction = correction;
        self
    }

    /// The reference without its deflection compensation.
    pub fn uncompensated(&self) -> Reference {
        self.clone().with_correction(None)
    }

    /// Freeze the reference at `stop_time` (s).
    pub fn with_stop(mut self, stop_time: Option<f64>) -> Reference {
        self.stop_time = stop_time;
        self
    }

    /// When the reference stops moving (s): its last move, delayed by the shaper, or the stop.
    pub fn motion_end(&self) -> f64 {
        if self.moves.is_empty() {
            return 0.0;
        }
        let end = self.motion_end + self.shaper.as_ref().map_or(0.0, Shaper::duration);
        self.stop_time.map_or(end, |s| end.min(s))
    }

    /// When the first move starts (s), if there is one.
    pub fn motion_start(&self) -> Option<f64> {
        self.moves.first().map(|m| m.0)
    }

    /// The final length the reference settles at (m), stop and shaper included.
    pub fn final_length(&self) -> f64 {
        self.sample(self.motion_end() + 1.0)[0]
    }

    fn unshaped(&self, t: f64) -> [f64; 3] {
        let mut d = [0.0; 3];
        for &(start, duration, amount, profile) in &self.moves {
            let s = scaled(&profile, start, duration, amount, t);
            d[0] += s.position;
            d[1] += s.velocity;
            d[2] += s.acceleration;
        }
        match self.kind {
            Kind::Stroke => [self.start_length + d[0], d[1], d[2]],
            Kind::Angle(g) => {
                let [y, y1, y2] = g.length(self.start_angle + d[0]);
                let y0 = g.length(self.start_angle)[0];
                [
                    self.start_length + y - y0,
                    y1 * d[1],
                    y2 * d[1] * d[1] + y1 * d[2],
                ]
            }
        }
    }

    fn shaped(&self, t: f64) -> [f64; 3] {
        match &self.shaper {
            None => self.unshaped(t),
            Some(s) => s.apply(t, |tau| self.unshaped(tau)),
        }
    }

    fn compensated(&self, t: f64) -> [f64; 3] {
        let y = self.shaped(t);
        match &self.correction {
            None => y,
            Some(c) => {
                let d = c.sample(t);
                [y[0] + d[0], y[1] + d[1], y[2] + d[2]]
            }
        }
    }

    /// (y_ref, y_ref', y_ref'') at time `t` (s).
    pub fn sample(&self, t: f64) -> [f64; 3] {
        match self.stop_time {
            Some(s) if t >= s => [self.compensated(s)[0], 0.0, 0.0],
            _ => self.compensated(t),
        }
    }

    /// Whether the emergency stop has happened at `t` (s).
    pub fn stopped(&self, t: f64) -> bool {
        self.stop_time.is_some_and(|s| t >= s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed-form y(phi) and its derivatives against the seed's own cylinder 2 length
    /// formula (law of cosines) and central differences (errors O(h^2) ~ 1e-10).
    #[test]
    fn joint_geometry_matches_the_law_of_cosines_and_differences() {
        let arm = Arm::seed(2, [0.0; 2]);
        let g = JointGeometry::of(&arm, 1).unwrap();
        let phi: f64 = 0.52 - 2.09;
        // |C D|^2 = a^2 + b^2 - 2 a b cos(pi - |phi|), with a = a21 = 1.8 and b = a22 = 0.9.
        let (a, b) = (1.8, 0.9);
        let law = (a * a + b * b - 2.0 * a * b * (std::f64::consts::PI - phi.abs()).cos()).sqrt();
        let [y, y1, y2] = g.length(phi);
        assert!((y - law).abs() < 1e-12, "{y} vs {law}");
        assert!((y - arm.cylinders[1].law.free_length).abs() < 1e-12);
        let h = 1e-5;
        let fd1 = (g.length(phi + h)[0] - g.length(phi - h)[0]) / (2.0 * h);
        let fd2 = (g.length(phi + h)[0] - 2.0 * y + g.length(phi - h)[0]) / (h * h);
        assert!((y1 - fd1).abs() < 1e-9, "{y1} vs {fd1}");
        assert!((y2 - fd2).abs() < 1e-5, "{y2} vs {fd2}");
        let g1 = JointGeometry::of(&arm, 0).unwrap();
        assert!((g1.length(2.09)[0] - arm.cylinders[0].law.free_length).abs() < 1e-12);
    }

    /// An angle segment: the reference length is the geometry at the moved angle, its rate the
    /// time derivative: central differences with h = 1e-4 s err by h^2 |y'''| / 6 ~ 1e-10 m/s
    /// (|y'''| ~ 60 * 0.28 m / (6 s)^3) plus rounding 1e-16 * 2.5 m / h ~ 1e-11 m/s.
    #[test]
    fn angle_reference_follows_the_geometry_and_is_differentiable() {
        let arm = Arm::seed(2, [0.0; 2]);
        let theta = [2.09, 0.52];
        let plan = CylinderPlan {
            segments: vec![
                Segment {
                    duration: 0.5,
                    stroke: None,
                    angle: None,
                    profile: Profile::Quintic,
                },
                Segment {
                    duration: 6.0,
                    stroke: None,
                    angle: Some(-0.349),
                    profile: Profile::Quintic,
                },
            ],
        };
        let y0 = arm.cylinders[0].law.free_length;
        let r = Reference::new(&arm, 0, &plan, y0, &theta, "manoeuvre.cylinders[1]").unwrap();
        assert_eq!(r.sample(0.2), [y0, 0.0, 0.0]);
        let g = JointGeometry::of(&arm, 0).unwrap();
        assert!((r.final_length() - g.length(2.09 - 0.349)[0]).abs() < 1e-12);
        assert!((r.motion_end() - 6.5).abs() < 1e-12);
        let h = 1e-4;
        for t in [1.0, 3.5, 6.2] {
            let [_, v, a] = r.sample(t);
            let fv = (r.sample(t + h)[0] - r.sample(t - h)[0]) / (2.0 * h);
            let fa = (r.sample(t + h)[1] - r.sample(t - h)[1]) / (2.0 * h);
            assert!((v - fv).abs() < 1e-9, "t = {t}: {v} vs {fv}");
            assert!(
                (a - fa).abs() < 1e-6 * a.abs().max(1e-3),
                "t = {t}: {a} vs {fa}"
            );
        }
        let stopped = r.clone().with_stop(Some(3.5));
        assert_eq!(stopped.sample(5.0), [r.sample(3.5)[0], 0.0, 0.0]);
        assert_eq!(stopped.motion_end(), 3.5);
    }

    #[test]
    fn bad_plans_are_refused_with_their_field() {
        let arm = Arm::seed(2, [0.0; 2]);
        let seg = |stroke, angle, duration| Segment {
            duration,
            stroke,
            angle,
            profile: Profile::Quintic,
        };
        let mixed = CylinderPlan {
            segments: vec![seg(Some(0.1), None, 1.0), seg(None, Some(0.1), 1.0)],
        };
        let e = Reference::new(
            &arm,
            0,
            &mixed,
            2.0,
            &[2.09, 0.52],
            "manoeuvre.cylinders[1]",
        )
        .unwrap_err();
        assert!(matches!(e, ReferenceError::MixedSegments { .. }), "{e}");
        let e = e.to_string();
        assert!(
            e.contains("manoeuvre.cylinders[1]") && e.contains("mixes"),
            "{e}"
        );
        let zero = CylinderPlan {
            segments: vec![seg(Some(0.1), None, 0.0)],
        };
        let e = Reference::new(&arm, 0, &zero, 2.0, &[2.09, 0.52], "manoeuvre.cylinders[2]")
            .unwrap_err();
        assert!(
            matches!(e, ReferenceError::Duration { value: 0.0, .. }),
            "{e}"
        );
        assert!(e.to_string().contains("segments[1].duration = 0"), "{e}");
    }
}
