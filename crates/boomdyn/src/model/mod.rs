//! The model: booms, modes, cylinders and platform as data, and their compiled form.
//!
//! An [`Arm`] is what a user writes; [`Model::compile`] validates it once and lays it out as flat
//! tables (quadrature points with their mode values, the coordinate layout, the strain-energy
//! matrices) that the equations of motion (the crate's `dynamics` layer) read without
//! allocating.

mod arm;
mod basis;
mod compiled;
mod drive;
mod error;
mod invariants;
mod mode;
mod quadrature;

pub use arm::{
    Arm, Attachment, Boom, BoomSection, Cylinder, JointLaw, PassiveLaw, Platform, PointMass,
    DEFAULT_LOCKED_STIFFNESS,
};
pub(crate) use basis::ModeBasis;
pub(crate) use compiled::mode_count;
pub(crate) use compiled::validate;
pub use compiled::{BoomBasis, Model, MAX_MODES};
pub(crate) use compiled::{CompiledJoint, CylinderEnd, TangentPoint};
pub use drive::{
    typical as typical_hydraulics, BulkModulus, Drive, HydraulicCylinder, OpenLoopCommand,
    OrificeValve, Table, Valve, ATMOSPHERIC_PRESSURE,
};
pub use error::ModelError;
pub(crate) use error::Short;
pub(crate) use error::{finite, non_negative, positive};
pub use mode::{ModeFamily, ModeValue};
pub(crate) use quadrature::gauss_legendre;

use serde::{Deserialize, Serialize};

/// Which equations of motion are assembled (model.md, "Formulations").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Formulation {
    /// Exact Lagrange equations of the floating-frame kinematics: deflection-dependent inertia
    /// and gravity on the deflection kept. Recommended for engineering answers.
    Full,
    /// The seed's simplification: kinetic energy with M(theta, q = 0) frozen, gravity on the rigid
    /// part only (eq. 9). Reproduces the printed G, H, M, N of eq. 13.
    #[default]
    Paper,
    /// No deflection at all: every boom compiled with zero modes.
    Rigid,
}

impl Formulation {
    /// Name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Formulation::Full => "full",
            Formulation::Paper => "paper",
            Formulation::Rigid => "rigid",
        }
    }
}

impl std::fmt::Display for Formulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Formulation {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "full" => Ok(Formulation::Full),
            "paper" => Ok(Formulation::Paper),
            "rigid" => Ok(Formulation::Rigid),
            other => Err(format!(
                "formulation = \"{other}\": expected one of \"full\", \"paper\", \"rigid\""
            )),
        }
    }
}
