//! The arm as data: booms, cylinders, platform and gravity, in SI units.
//!
//! This is the user-facing description. [`Model::compile`](super::Model::compile) validates it
//! and turns it into flat tables (quadrature points, mode values, coordinate offsets).

use super::mode::ModeFamily;
use super::Drive;
use serde::{Deserialize, Serialize};

/// One elastic boom of the serial chain: a uniform beam in a floating chord frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Boom {
    /// Chord length l_k (m).
    pub length: f64,
    /// Total mass m_k (kg); the line density is rho_k = m_k / l_k.
    pub mass: f64,
    /// Bending stiffness EI_k (N m^2).
    pub bending_stiffness: f64,
    /// Number of Ritz modes n_k; 0 makes the boom rigid.
    pub modes: usize,
    /// Mode shape family (the seed's pinned-pinned sines by default).
    #[serde(default)]
    pub mode_family: ModeFamily,
    /// Structural damping ratio zeta of every mode of this boom (dimensionless, default 0 as in
    /// the paper): a modal force -2 zeta sqrt(k_p m_p) dq_p/dt with the boom's own modal
    /// stiffness k_p and modal mass m_p.
    #[serde(default)]
    pub damping_ratio: f64,
    /// Add static-correction modes (default false, the paper's model): the static deflection
    /// under a unit normal force at each cylinder attachment on this boom (and at the tip when
    /// the mode family lets it deflect), with the dynamic modes removed and made orthogonal to
    /// them. Coordinates `q_k(n+1)..` after the `modes` dynamic ones; see `docs/model.md`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub correction_modes: bool,
    /// Cross section for the nominal stresses of the load envelope; the dynamics do not read it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub section: Option<BoomSection>,
}

/// Cross-section properties of a boom, for the nominal stress |N| / A + |M| / W of the load
/// envelope (`analysis::loads`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoomSection {
    /// Cross-section area A (m^2).
    pub area: f64,
    /// Elastic section modulus W = I / c about the bending axis (m^3).
    pub section_modulus: f64,
}

/// Where a cylinder end is fixed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Attachment {
    /// A fixed point of the vehicle body, in the inertial frame (m).
    Ground {
        /// X coordinate (m).
        x: f64,
        /// Y coordinate (m).
        y: f64,
    },
    /// A point of boom `boom` (0-based index) at chord abscissa `abscissa` (m); it moves with the
    /// deflection of the boom there.
    Boom {
        /// Index of the boom, 0-based.
        boom: usize,
        /// Abscissa along the chord from the boom's base (m).
        abscissa: f64,
    },
}

/// The seed's passive cylinder law (eq. 10) with resisting signs (model.md):
/// F = f0 - c (y - y_free) - d dy/dt - m_y d2y/dt2, positive when pushing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PassiveLaw {
    /// Preload f0 (N).
    pub preload: f64,
    /// Spring stiffness c (N/m), printed as "k" in the seed.
    pub stiffness: f64,
    /// Viscous damping d (N s/m).
    pub damping: f64,
    /// Mass of the piston and rod m_y (kg); it moves with dy/dt along the axis.
    pub piston_mass: f64,
    /// Length at which the spring term vanishes (m): the seed's y_k(0), the initial length.
    pub free_length: f64,
}

/// A hydraulic cylinder between two attachment points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cylinder {
    /// Barrel end.
    pub base: Attachment,
    /// Rod end.
    pub rod: Attachment,
    /// Force law.
    pub law: PassiveLaw,
    /// Axial stiffness of the cylinder when its valve is closed (N/m): the oil columns as a
    /// spring, used by the modal analysis with locked cylinders. See
    /// [`DEFAULT_LOCKED_STIFFNESS`].
    pub locked_stiffness: f64,
    /// How the cylinder is driven; with [`Drive::Passive {}`] the force is `law`, otherwise `law`
    /// keeps only the piston mass and, as `preload`, the force at t = 0.
    #[serde(default)]
    pub drive: Drive,
}

/// Default oil-column stiffness of a locked cylinder (N/m): k = beta A / L with an effective
/// bulk modulus beta = 1.0e9 Pa (mineral oil 1.5e9 Pa, lowered by hoses and entrained air), a
/// 125 mm bore (A = 1.23e-2 m^2) and a 1 m oil column: about 1.2e7 N/m, typical of the lifting
/// cylinders of an arm of the seed's size. The rod-side column adds to it at mid-stroke; set
/// the value per cylinder for a real machine.
pub const DEFAULT_LOCKED_STIFFNESS: f64 = 1.2e7;

/// The work platform with its load: a point mass at the tip of the last boom.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Platform {
    /// Mass of platform, people and tools (kg).
    pub mass: f64,
}

/// The whole arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Arm {
    /// Booms from the turret outwards; boom k+1 starts at the tip of boom k.
    pub booms: Vec<Boom>,
    /// Cylinders, in the order of their forces in the output.
    pub cylinders: Vec<Cylinder>,
    /// Platform at the tip of the last boom.
    pub platform: Platform,
    /// Gravitational acceleration g (m/s^2), acting along -Y.
    pub gravity: f64,
    /// Point masses on the booms (a winch, a counterweight, a hanging payload's hook block).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub point_masses: Vec<PointMass>,
    /// Rotational springs and dampers at the joints (free joints, passive links).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub joints: Vec<JointLaw>,
}

/// A rigid body of negligible size fixed to a boom's deflected centre line.
///
/// Its centre moves with the deflection at `abscissa` (a mass point of the kinetic energy and
/// of gravity, exactly as the quadrature points are) and it turns with the centre line's
/// tangent: the angle psi = theta_k + atan(v'(x)) in `full` (v' = sum phi_p'(x) q_p), the
/// small-slope psi = theta_k + v'(x) in `paper`, theta_k when rigid (model.md, "Point masses").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointMass {
    /// Boom carrying it, 0-based.
    pub boom: usize,
    /// Chord abscissa from the boom's base joint (m).
    pub abscissa: f64,
    /// Mass (kg).
    pub mass: f64,
    /// Moment of inertia about its own centre, normal to the plane of motion (kg m^2).
    #[serde(default)]
    pub inertia: f64,
}

/// A rotational spring and viscous damper across joint k, which joins boom k to what is inside
/// it (boom k-1, or the turret for k = 1).
///
/// With r the joint's relative rotation, psi_k(0) - psi_(k-1)(l_(k-1)) (tangent angles of the
/// two centre lines at the pin, as for [`PointMass`]; psi_0 = 0), the joint adds the moment
/// -stiffness (r - reference_angle) - damping r' to the generalized forces through dr/dz.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointLaw {
    /// Joint index k, 0-based (joint 0 joins boom 0 to the turret).
    pub joint: usize,
    /// Rotational stiffness (N m/rad).
    #[serde(default)]
    pub stiffness: f64,
    /// Rotational viscous damping (N m s/rad).
    #[serde(default)]
    pub damping: f64,
    /// Relative rotation at which the spring is relaxed (rad); the scenario sets it to the
    /// relative rotation of the initial state.
    #[serde(default)]
    pub reference_angle: f64,
}

impl Arm {
    /// The seed paper's arm (model.md, "Parameters of the paper") with the given number of modes
    /// per boom and preloads `preload` (N) for the two cylinders.
    ///
    /// The free lengths are the cylinder lengths at the paper's initial pose (2.09, 0.52) rad.
    pub fn seed(modes: usize, preload: [f64; 2]) -> Arm {
        let boom = |length, mass, bending_stiffness| Boom {
            length,
            mass,
            bending_stiffness,
            modes,
            mode_family: ModeFamily::PinnedPinnedSine,
            damping_ratio: 0.0,
            correction_modes: false,
            section: None,
        };
        let (l1, a01, a11, a12, a21, a22) = (7.5, 0.9, 0.9, 1.8, 1.8, 0.9);
        let (th1, th2) = (2.09_f64, 0.52_f64);
        let law = |preload, free_length| PassiveLaw {
            preload,
            stiffness: 0.03,
            damping: 0.05,
            piston_mass: 20.0,
            free_length,
        };
        // Rigid initial lengths; sine modes are at rest (q = 0) initially, so these are exact.
        let y1 = ((a12 * th1.cos() + a11).powi(2) + (a12 * th1.sin() + a01).powi(2)).sqrt();
        let c = [(l1 - a21) * th1.cos(), (l1 - a21) * th1.sin()];
        let d = [
            l1 * th1.cos() + a22 * th2.cos(),
            l1 * th1.sin() + a22 * th2.sin(),
        ];
        let y2 = ((d[0] - c[0]).powi(2) + (d[1] - c[1]).powi(2)).sqrt();
        Arm {
            booms: vec![boom(7.5, 650.0, 6e8), boom(8.5, 550.0, 5e8)],
            cylinders: vec![
                Cylinder {
                    base: Attachment::Ground { x: -a11, y: -a01 },
                    rod: Attachment::Boom {
                        boom: 0,
                        abscissa: a12,
                    },
                    law: law(preload[0], y1),
                    locked_stiffness: DEFAULT_LOCKED_STIFFNESS,
                    drive: Drive::Passive {},
                },
                Cylinder {
                    base: Attachment::Boom {
                        boom: 0,
                        abscissa: l1 - a21,
                    },
                    rod: Attachment::Boom {
                        boom: 1,
                        abscissa: a22,
                    },
                    law: law(preload[1], y2),
                    locked_stiffness: DEFAULT_LOCKED_STIFFNESS,
                    drive: Drive::Passive {},
                },
            ],
            platform: Platform { mass: 150.0 },
            gravity: 9.81,
            point_masses: Vec::new(),
            joints: Vec::new(),
        }
    }
}
