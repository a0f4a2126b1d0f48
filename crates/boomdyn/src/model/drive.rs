//! How a cylinder is driven: the seed's passive law, an ideal stroke servo, or a
//! valve-controlled differential cylinder with its oil columns (SI units throughout).
//!
//! The hydraulic equations themselves are in [`crate::dynamics::hydraulics`]; this module only
//! holds the parameters, their typical values for an arm of the seed's size, and their checks.

use super::{non_negative, positive, ModelError};
use serde::{Deserialize, Serialize};

/// The drive of one cylinder.
///
/// The unit-like variants are empty struct variants so that unknown fields next to their
/// `kind` are refused, as everywhere else in a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Drive {
    /// The seed's passive law (eq. 10): preload, spring and damper of [`super::PassiveLaw`].
    Passive {},
    /// An ideal servo: the length follows its reference y_ref(t) exactly, a rheonomic constraint
    /// y(z) = y_ref(t) whose multiplier is the cylinder force.
    Stroke {},
    /// A valve-controlled differential cylinder with a position controller.
    Hydraulic(HydraulicCylinder),
}

impl Default for Drive {
    fn default() -> Self {
        Drive::Passive {}
    }
}

impl Drive {
    /// Whether this is the seed's passive law.
    pub fn is_passive(&self) -> bool {
        matches!(self, Drive::Passive {})
    }

    /// Whether this is an ideal stroke servo.
    pub fn is_stroke(&self) -> bool {
        matches!(self, Drive::Stroke {})
    }

    /// Name used in files and messages.
    pub fn name(&self) -> &'static str {
        match self {
            Drive::Passive {} => "passive",
            Drive::Stroke {} => "stroke",
            Drive::Hydraulic(_) => "hydraulic",
        }
    }
}

/// A differential cylinder fed by a 4/3 proportional valve (critical centre), with oil
/// compressibility, leakage, friction, end stops and relief valves, and a position controller
/// (proportional plus velocity feed-forward) that commands the valve.
///
/// Chamber A is the piston side (it extends the cylinder), chamber B the rod side. Pressures are
/// gauge pressures (Pa); cavitation is not modelled, so a chamber pressure below about -1e5 Pa
/// means the result is not physical there.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HydraulicCylinder {
    /// Piston area A_A (m^2): 100 mm bore gives 7.854e-3.
    pub piston_area: f64,
    /// Rod-side annulus area A_B (m^2): 100 mm bore, 56 mm rod gives 5.391e-3.
    pub rod_side_area: f64,
    /// Length between the attachment points with the piston at the bottom (m).
    pub closed_length: f64,
    /// Usable stroke (m): the end stops sit at closed_length and closed_length + stroke.
    pub stroke: f64,
    /// Oil volume of chamber A at zero stroke, hoses and valve ports included (m^3).
    #[serde(default = "typical::dead_volume")]
    pub dead_volume_piston: f64,
    /// Oil volume of chamber B at full stroke, hoses included (m^3).
    #[serde(default = "typical::dead_volume")]
    pub dead_volume_rod: f64,
    /// Effective bulk modulus beta (Pa): mineral oil 1.5e9, lowered by hoses and air.
    #[serde(default = "typical::bulk_modulus")]
    pub bulk_modulus: f64,
    /// Supply pressure p_S (Pa).
    #[serde(default = "typical::supply_pressure")]
    pub supply_pressure: f64,
    /// Tank pressure p_T (Pa).
    #[serde(default)]
    pub tank_pressure: f64,
    /// Valve flow at full opening and the rated pressure drop across one land (m^3/s).
    #[serde(default = "typical::rated_flow")]
    pub rated_flow: f64,
    /// Pressure drop across one land at which `rated_flow` is specified (Pa).
    #[serde(default = "typical::rated_pressure_drop")]
    pub rated_pressure_drop: f64,
    /// Time constant of the first-order spool dynamics (s).
    #[serde(default = "typical::valve_time_constant")]
    pub valve_time_constant: f64,
    /// Pressure drop below which the orifice law sqrt(dp) turns linear, so that the flow stays
    /// smooth for the implicit solvers (Pa).
    #[serde(default = "typical::regularization_pressure")]
    pub regularization_pressure: f64,
    /// Internal leakage from A to B per pressure difference (m^3/(s Pa)).
    #[serde(default = "typical::leakage")]
    pub leakage: f64,
    /// Viscous friction coefficient of the seals (N s/m).
    #[serde(default = "typical::viscous_friction")]
    pub viscous_friction: f64,
    /// Coulomb friction force of the seals (N).
    #[serde(default = "typical::coulomb_friction")]
    pub coulomb_friction: f64,
    /// Velocity scale of the tanh regularization of the Coulomb friction (m/s).
    #[serde(default = "typical::friction_velocity")]
    pub friction_velocity: f64,
    /// Contact stiffness of the end stops (N/m).
    #[serde(default = "typical::end_stop_stiffness")]
    pub end_stop_stiffness: f64,
    /// Contact damping of the end stops (N s/m), faded in over the first 0.1 mm of contact.
    #[serde(default = "typical::end_stop_damping")]
    pub end_stop_damping: f64,
    /// Cracking pressure of the relief valve of each chamber (Pa).
    #[serde(default = "typical::relief_pressure")]
    pub relief_pressure: f64,
    /// Relief flow per pressure above cracking (m^3/(s Pa)).
    #[serde(default = "typical::relief_gain")]
    pub relief_gain: f64,
    /// Position gain of the controller: valve opening per metre of stroke error (1/m).
    #[serde(default = "typical::position_gain")]
    pub position_gain: f64,
    /// Velocity feed-forward: valve opening per m/s of reference rate (s/m), used when
    /// `flow_feedforward` is off.
    #[serde(default = "typical::velocity_feedforward")]
    pub velocity_feedforward: f64,
    /// Feed-forward by the inverse valve model instead of a fixed gain: the opening whose
    /// meter-in flow at the measured pressures is the reference flow,
    /// u = A_A v / (K_v sqrt(p_S - p_A)) extending, -A_B |v| / (K_v sqrt(p_S - p_B))
    /// retracting (pressure drops floored at 1 bar), for v = y_ref' + tau y_ref'' so that the
    /// spool's lag tau is led.
    #[serde(default)]
    pub flow_feedforward: bool,
    /// Back pressure at t = 0 (Pa): p_B of a pushing cylinder (p_A follows from the initial
    /// force), p_A of a pulling one; with leakage both are then brought to their rest values.
    #[serde(default = "typical::rod_pressure")]
    pub rod_pressure: f64,
}

/// Typical values for the lifting cylinders of an arm of the seed's size (about 1.3 t of booms
/// and platform, 16 m reach): a 100/56 mm cylinder on a 200 bar supply through a 60 l/min valve.
pub mod typical {
    /// 1 l per chamber: valve ports, hoses and the cushion volume.
    pub fn dead_volume() -> f64 {
        1.0e-3
    }
    /// 1.0e9 Pa: mineral oil (1.5e9 Pa) in series with hose compliance and a little air.
    pub fn bulk_modulus() -> f64 {
        1.0e9
    }
    /// 200 bar.
    pub fn supply_pressure() -> f64 {
        2.0e7
    }
    /// 60 l/min.
    pub fn rated_flow() -> f64 {
        1.0e-3
    }
    /// 35 bar per land (70 bar across the valve), the usual catalogue rating.
    pub fn rated_pressure_drop() -> f64 {
        3.5e6
    }
    /// 15 ms: a proportional valve with about 10 Hz bandwidth.
    pub fn valve_time_constant() -> f64 {
        0.015
    }
    /// 1 bar.
    pub fn regularization_pressure() -> f64 {
        1.0e5
    }
    /// 1e-12 m^3/(s Pa): 0.06 l/min per 10 bar, a worn-in piston seal.
    pub fn leakage() -> f64 {
        1.0e-12
    }
    /// 2e3 N s/m.
    pub fn viscous_friction() -> f64 {
        2.0e3
    }
    /// 300 N.
    pub fn coulomb_friction() -> f64 {
        300.0
    }
    /// 1 mm/s.
    pub fn friction_velocity() -> f64 {
        1.0e-3
    }
    /// 2e8 N/m: 0.5 mm of compression at 100 kN.
    pub fn end_stop_stiffness() -> f64 {
        2.0e8
    }
    /// 2e6 N s/m.
    pub fn end_stop_damping() -> f64 {
        2.0e6
    }
    /// 250 bar, above the supply so that it only acts against external loads.
    pub fn relief_pressure() -> f64 {
        2.5e7
    }
    /// 1e-9 m^3/(s Pa): the full valve flow passes with 10 bar of override.
    pub fn relief_gain() -> f64 {
        1.0e-9
    }
    /// 4 per metre: full opening at 25 cm of error. The loop gain K_p v_max (about 1/s) must
    /// stay below 2 zeta_h w_h of the oil-column mode (about 9 rad/s, 4-8 % damped by leakage
    /// and friction in the closed loop); at 10 per metre the luffing arm's loop is unstable.
    pub fn position_gain() -> f64 {
        4.0
    }
    /// 5 s/m: full opening at 0.2 m/s, the speed the valve gives at full opening and a
    /// typical load.
    pub fn velocity_feedforward() -> f64 {
        5.0
    }
    /// 20 bar of back pressure in the rod side.
    pub fn rod_pressure() -> f64 {
        2.0e6
    }
}

impl HydraulicCylinder {
    /// The typical cylinder of [`typical`] with the given geometry (m^2, m).
    pub fn typical(
        piston_area: f64,
        rod_side_area: f64,
        closed_length: f64,
        stroke: f64,
    ) -> HydraulicCylinder {
        HydraulicCylinder {
            piston_area,
            rod_side_area,
            closed_length,
            stroke,
            dead_volume_piston: typical::dead_volume(),
            dead_volume_rod: typical::dead_volume(),
            bulk_modulus: typical::bulk_modulus(),
            supply_pressure: typical::supply_pressure(),
            tank_pressure: 0.0,
            rated_flow: typical::rated_flow(),
            rated_pressure_drop: typical::rated_pressure_drop(),
            valve_time_constant: typical::valve_time_constant(),
            regularization_pressure: typical::regularization_pressure(),
            leakage: typical::leakage(),
            viscous_friction: typical::viscous_friction(),
            coulomb_friction: typical::coulomb_friction(),
            friction_velocity: typical::friction_velocity(),
            end_stop_stiffness: typical::end_stop_stiffness(),
            end_stop_damping: typical::end_stop_damping(),
            relief_pressure: typical::relief_pressure(),
            relief_gain: typical::relief_gain(),
            position_gain: typical::position_gain(),
            velocity_feedforward: typical::velocity_feedforward(),
            flow_feedforward: false,
            rod_pressure: typical::rod_pressure(),
        }
    }

    /// Check every parameter; `field` is the scenario path of this drive, e.g.
    /// `cylinders[1].drive`.
    pub fn validate(&self, field: &str) -> Result<(), ModelError> {
        let f = |name: &str| format!("{field}.{name}");
        positive(f("piston_area"), self.piston_area)?;
        positive(f("rod_side_area"), self.rod_side_area)?;
        if self.rod_side_area > self.piston_area {
            return Err(ModelError::OutOfRange {
                field: f("rod_side_area"),
                value: self.rod_side_area,
                expected: "an annulus no larger than piston_area",
            });
        }
        positive(f("closed_length"), self.closed_length)?;
        positive(f("stroke"), self.stroke)?;
        positive(f("dead_volume_piston"), self.dead_volume_piston)?;
        positive(f("dead_volume_rod"), self.dead_volume_rod)?;
        positive(f("bulk_modulus"), self.bulk_modulus)?;
        positive(f("supply_pressure"), self.supply_pressure)?;
        non_negative(f("tank_pressure"), self.tank_pressure)?;
        if self.tank_pressure >= self.supply_pressure {
            return Err(ModelError::OutOfRange {
                field: f("tank_pressure"),
                value: self.tank_pressure,
                expected: "a pressure below supply_pressure",
            });
        }
        positive(f("rated_flow"), self.rated_flow)?;
        positive(f("rated_pressure_drop"), self.rated_pressure_drop)?;
        positive(f("valve_time_constant"), self.valve_time_constant)?;
        positive(f("regularization_pressure"), self.regularization_pressure)?;
        non_negative(f("leakage"), self.leakage)?;
        non_negative(f("viscous_friction"), self.viscous_friction)?;
        non_negative(f("coulomb_friction"), self.coulomb_friction)?;
        positive(f("friction_velocity"), self.friction_velocity)?;
        non_negative(f("end_stop_stiffness"), self.end_stop_stiffness)?;
        non_negative(f("end_stop_damping"), self.end_stop_damping)?;
        positive(f("relief_pressure"), self.relief_pressure)?;
        non_negative(f("relief_gain"), self.relief_gain)?;
        non_negative(f("position_gain"), self.position_gain)?;
        non_negative(f("velocity_feedforward"), self.velocity_feedforward)?;
        non_negative(f("rod_pressure"), self.rod_pressure)?;
        if self.rod_pressure > self.supply_pressure {
            return Err(ModelError::OutOfRange {
                field: f("rod_pressure"),
                value: self.rod_pressure,
                expected: "a back pressure no higher than supply_pressure",
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_parameters_are_refused_with_their_field() {
        let mut c = HydraulicCylinder::typical(7.854e-3, 5.391e-3, 2.0, 1.0);
        c.validate("cylinders[1].drive").unwrap();
        c.rod_side_area = 1e-2;
        let e = c.validate("cylinders[1].drive").unwrap_err().to_string();
        assert!(e.contains("cylinders[1].drive.rod_side_area"), "{e}");
        c.rod_side_area = 5e-3;
        c.valve_time_constant = 0.0;
        let e = c.validate("cylinders[2].drive").unwrap_err().to_string();
        assert!(e.contains("valve_time_constant = 0"), "{e}");
    }
}
