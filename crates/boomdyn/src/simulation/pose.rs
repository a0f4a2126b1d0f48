//! Where the parts of the arm are at one state z, for drawings (the report's animation, GIFs):
//! each boom's deflected centre line R_k(x) (docs/model.md, "Kinematics"), both ends of every
//! cylinder and the platform P, in the inertial frame (m).
//!
//! The positions are linear in the modal coordinates at fixed angles, so a drawing with the
//! deflection magnified s times is [`ArmPose::rigid`] + s (pose - rigid pose), point by point.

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

impl ArmPose {
    /// The pose of `model` at the coordinates `z` (angles first, then each boom's modal
    /// coordinates, as [`crate::simulation::Results::z`]), with `points_per_boom` >= 2 points
    /// on each centre line.
    ///
    /// # Panics
    /// If `z` does not have one entry per coordinate of `model` ([`Model::coordinates`]).
    pub fn new(model: &Model, z: &[f64], points_per_boom: usize) -> ArmPose {
        assert_eq!(
            z.len(),
            model.coordinates(),
            "ArmPose::new: z has {} entries, the model {} coordinates",
            z.len(),
            model.coordinates()
        );
        let booms: Vec<Vec<[f64; 2]>> = (0..model.boom_count())
            .map(|k| model.boom_shape(z, k, points_per_boom))
            .collect();
        let end = |e: CylinderEnd| match e {
            CylinderEnd::Ground(p) => p,
            CylinderEnd::Boom { boom, abscissa, .. } => model.boom_points(z, boom, &[abscissa])[0],
        };
        let cylinders = model
            .cylinders
            .iter()
            .map(|c| [end(c.ends[0]), end(c.ends[1])])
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

    /// The pose of `model` at the angles of `z` with every modal coordinate zero: the rigid
    /// part of [`ArmPose::new`].
    pub fn rigid(model: &Model, z: &[f64], points_per_boom: usize) -> ArmPose {
        let mut rigid = z.to_vec();
        let angles = model.boom_count().min(rigid.len());
        rigid[angles..].fill(0.0);
        ArmPose::new(model, &rigid, points_per_boom)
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
