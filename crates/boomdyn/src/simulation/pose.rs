//! Where the parts of the arm are at one state z, for drawings (the report's animation, GIFs):
//! each boom's deflected centre line R_k(x) (docs/model.md, "Kinematics"), both ends of every
//! cylinder and the platform P, in the inertial frame (m).
//!
//! The positions are linear in the modal coordinates at fixed angles, so a drawing with the
//! deflection magnified s times is [`ArmPose::rigid`] + s (pose - rigid pose), point by point.
//! The mode shapes are those of the model's mode family, tabulated at the drawn abscissae
//! ([`PoseDrawer`]).

use crate::model::{CylinderEnd, Model};

/// The arm drawn at one state (m, inertial frame, Y up).
#[derive(Debug, Clone, PartialEq)]
pub struct ArmPose {
    /// Per boom, from the turret outwards: points of its deflected centre line at equally
    /// spaced chord abscissae from its root (x = 0) to its tip (x = l_k).
    pub booms: Vec<Vec<[f64; 2]>>,
    /// Per cylinder, in scenario order: its barrel end and its rod end.
    pub cylinders: Vec<[[f64; 2]; 2]>,
    /// The platform P at the tip of the last boom.
    pub platform: [f64; 2],
}

/// Draws poses of one model: the mode values at every drawn abscissa (the centre-line points
/// and the cylinder ends on booms) tabulated once, so that a pose costs one pass along the
/// chain (for the hundreds of frames of an animation).
#[derive(Debug, Clone)]
pub struct PoseDrawer<'m> {
    model: &'m Model,
    points_per_boom: usize,
    /// Per boom: the abscissae drawn (m), the centre-line points first, then the cylinder ends
    /// on that boom.
    abscissae: Vec<Vec<f64>>,
    /// Per boom: phi_p at each abscissa, abscissa-major (modes of the boom per abscissa).
    modes: Vec<Vec<f64>>,
    /// Per cylinder end (barrel, rod): a ground point, or (boom, index into its abscissae).
    ends: Vec<[End; 2]>,
}

#[derive(Debug, Clone, Copy)]
enum End {
    Ground([f64; 2]),
    Boom(usize, usize),
}

impl<'m> PoseDrawer<'m> {
    /// A drawer of `model` with `points_per_boom` >= 2 equally spaced points on each centre
    /// line, root (x = 0) to tip (x = l_k).
    pub fn new(model: &'m Model, points_per_boom: usize) -> PoseDrawer<'m> {
        let n = points_per_boom.max(2);
        let mut abscissae: Vec<Vec<f64>> = model
            .booms
            .iter()
            .map(|b| {
                (0..n)
                    .map(|i| b.length * i as f64 / (n - 1) as f64)
                    .collect()
            })
            .collect();
        let mut end = |e: CylinderEnd| match e {
            CylinderEnd::Ground(p) => End::Ground(p),
            CylinderEnd::Boom { boom, abscissa, .. } => {
                abscissae[boom].push(abscissa);
                End::Boom(boom, abscissae[boom].len() - 1)
            }
        };
        let ends = model
            .cylinders
            .iter()
            .map(|c| [end(c.ends[0]), end(c.ends[1])])
            .collect();
        let modes = model
            .booms
            .iter()
            .zip(&abscissae)
            .enumerate()
            .map(|(k, (b, xs))| {
                xs.iter()
                    .flat_map(|&x| (0..b.modes).map(move |p| model.mode_shape(k, p, x).value))
                    .collect()
            })
            .collect();
        PoseDrawer {
            model,
            points_per_boom: n,
            abscissae,
            modes,
            ends,
        }
    }

    /// The pose at the coordinates `z` (angles first, then each boom's modal coordinates, as
    /// [`crate::simulation::Results::z`]).
    ///
    /// # Panics
    /// If `z` does not have one entry per coordinate of the model ([`Model::coordinates`]).
    pub fn pose(&self, z: &[f64]) -> ArmPose {
        self.pose_with(z, true)
    }

    /// The pose at the angles of `z` with every modal coordinate zero: the rigid part of
    /// [`PoseDrawer::pose`].
    pub fn rigid(&self, z: &[f64]) -> ArmPose {
        self.pose_with(z, false)
    }

    fn pose_with(&self, z: &[f64], deflected: bool) -> ArmPose {
        let model = self.model;
        assert_eq!(
            z.len(),
            model.coordinates(),
            "ArmPose: z has {} entries, the model {} coordinates",
            z.len(),
            model.coordinates()
        );
        let mut base = [0.0, 0.0];
        // Per boom, every drawn abscissa's position.
        let mut drawn: Vec<Vec<[f64; 2]>> = Vec::with_capacity(model.booms.len());
        for (k, b) in model.booms.iter().enumerate() {
            let (s, c) = z[b.theta_index].sin_cos();
            let (e, n) = ([c, s], [-s, c]);
            let q = &z[b.mode_offset..b.mode_offset + b.modes];
            let points: Vec<[f64; 2]> = self.abscissae[k]
                .iter()
                .enumerate()
                .map(|(i, &x)| {
                    let v: f64 = if deflected {
                        let phi = &self.modes[k][i * b.modes..(i + 1) * b.modes];
                        phi.iter().zip(q).map(|(p, q)| p * q).sum()
                    } else {
                        0.0
                    };
                    [base[0] + x * e[0] + v * n[0], base[1] + x * e[1] + v * n[1]]
                })
                .collect();
            base = points[self.points_per_boom - 1];
            drawn.push(points);
        }
        let at = |end: End| match end {
            End::Ground(p) => p,
            End::Boom(k, i) => drawn[k][i],
        };
        let cylinders = self.ends.iter().map(|[a, b]| [at(*a), at(*b)]).collect();
        let booms: Vec<Vec<[f64; 2]>> = drawn
            .into_iter()
            .map(|mut points| {
                points.truncate(self.points_per_boom);
                points
            })
            .collect();
        let platform = booms
            .last()
            .and_then(|b| b.last())
            .copied()
            .unwrap_or([0.0, 0.0]);
        ArmPose {
            booms,
            cylinders,
            platform,
        }
    }
}

impl ArmPose {
    /// The pose of `model` at the coordinates `z` with `points_per_boom` >= 2 points on each
    /// centre line ([`PoseDrawer::pose`]; for many poses of one model, make the drawer once).
    ///
    /// # Panics
    /// If `z` does not have one entry per coordinate of `model` ([`Model::coordinates`]).
    pub fn new(model: &Model, z: &[f64], points_per_boom: usize) -> ArmPose {
        PoseDrawer::new(model, points_per_boom).pose(z)
    }

    /// The pose of `model` at the angles of `z` with every modal coordinate zero
    /// ([`PoseDrawer::rigid`]).
    pub fn rigid(model: &Model, z: &[f64], points_per_boom: usize) -> ArmPose {
        PoseDrawer::new(model, points_per_boom).rigid(z)
    }

    /// Every point in one list: the booms' points in order, then each cylinder's two ends,
    /// then the platform.
    pub fn points(&self) -> Vec<[f64; 2]> {
        let mut out: Vec<[f64; 2]> = self.booms.iter().flatten().copied().collect();
        out.extend(self.cylinders.iter().flatten());
        out.push(self.platform);
        out
    }
}
