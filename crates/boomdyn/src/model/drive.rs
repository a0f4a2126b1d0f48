//! How a cylinder is driven: the seed's passive law, an ideal stroke servo, or a
//! valve-controlled differential cylinder with its oil columns (SI units throughout).
//!
//! The hydraulic equations themselves are in `dynamics::hydraulics`; this module only
//! holds the parameters (cylinder, valve, fluid, open-loop command), their typical values for
//! an arm of the seed's size, and their checks.

use super::{non_negative, positive, ModelError};
use serde::{Deserialize, Serialize};

/// The drive of one cylinder.
///
/// The unit-like variants are empty struct variants so that unknown fields next to their
/// `kind` are refused, as everywhere else in a scenario.
///
/// The hydraulic variant is large (its parameters and valve tables inline); there is one drive
/// per cylinder and the right-hand side matches on it at every evaluation, so it is not boxed.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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

/// A differential (or symmetric) cylinder fed by a 4/3 valve ([`Valve`]: today's critical-centre
/// proportional valve or an orifice valve with four metering edges), with oil compressibility
/// ([`BulkModulus`]), leakage, friction, end stops and relief valves, and either a position
/// controller (proportional plus velocity feed-forward) or an open-loop spool command
/// ([`OpenLoopCommand`]) that commands the valve.
///
/// Chamber A is the piston side (it extends the cylinder), chamber B the rod side. Pressures are
/// gauge pressures (Pa); cavitation is not modelled, so a chamber pressure below about -1e5 Pa
/// means the result is not physical there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// Oil volume of chamber A at zero stroke, hoses and valve ports included (m^3); 0 allowed
    /// (the chamber volume is then floored at the oil of 1 mm of stroke, see
    /// `dynamics::hydraulics`).
    #[serde(default = "typical::dead_volume")]
    pub dead_volume_piston: f64,
    /// Oil volume of chamber B at full stroke, hoses included (m^3); 0 allowed as for A.
    #[serde(default = "typical::dead_volume")]
    pub dead_volume_rod: f64,
    /// Effective bulk modulus beta (Pa): a number (mineral oil 1.5e9, lowered by hoses and
    /// air), or pressure dependent ([`BulkModulus`]).
    #[serde(default = "typical::bulk_modulus")]
    pub bulk_modulus: BulkModulus,
    /// The valve: `proportional` (today's critical-centre valve of `rated_flow` and
    /// `rated_pressure_drop`, the default) or `orifice` (four metering edges as tables).
    #[serde(default, skip_serializing_if = "Valve::is_proportional")]
    pub valve: Valve,
    /// An open-loop spool command instead of the position controller, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command: Option<OpenLoopCommand>,
    /// Supply pressure p_S (Pa).
    #[serde(default = "typical::supply_pressure")]
    pub supply_pressure: f64,
    /// Tank pressure p_T (Pa).
    #[serde(default)]
    pub tank_pressure: f64,
    /// Valve flow at full opening and the rated pressure drop across one land (m^3/s); used by
    /// the proportional valve only.
    #[serde(default = "typical::rated_flow")]
    pub rated_flow: f64,
    /// Pressure drop across one land at which `rated_flow` is specified (Pa).
    #[serde(default = "typical::rated_pressure_drop")]
    pub rated_pressure_drop: f64,
    /// Time constant of the first-order spool dynamics (s); 0: the spool follows the command at
    /// once (no spool lag, the spool state is then unused).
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
    /// Position gain of the controller: valve opening per metre of stroke error (1/m);
    /// [`typical::position_gain`] when omitted, refused beside an open-loop `command`
    /// (read it with [`HydraulicCylinder::position_gain`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_gain: Option<f64>,
    /// Velocity feed-forward: valve opening per m/s of reference rate (s/m), used when
    /// `flow_feedforward` is off; [`typical::velocity_feedforward`] when omitted, refused beside
    /// an open-loop `command`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_feedforward: Option<f64>,
    /// Feed-forward by the inverse valve model instead of a fixed gain: the opening whose
    /// meter-in flow at the measured pressures is the reference flow,
    /// u = A_A v / (K_v sqrt(p_S - p_A)) extending, -A_B |v| / (K_v sqrt(p_S - p_B))
    /// retracting (pressure drops floored at 1 bar), for v = y_ref' + tau y_ref'' so that the
    /// spool's lag tau is led. Proportional valve only; false when omitted, refused beside an
    /// open-loop `command`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flow_feedforward: Option<bool>,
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
    pub fn bulk_modulus() -> super::BulkModulus {
        super::BulkModulus::Constant(1.0e9)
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
            valve: Valve::default(),
            command: None,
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
            position_gain: Some(typical::position_gain()),
            velocity_feedforward: Some(typical::velocity_feedforward()),
            flow_feedforward: Some(false),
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
        non_negative(f("dead_volume_piston"), self.dead_volume_piston)?;
        non_negative(f("dead_volume_rod"), self.dead_volume_rod)?;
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
        non_negative(f("valve_time_constant"), self.valve_time_constant)?;
        positive(f("regularization_pressure"), self.regularization_pressure)?;
        non_negative(f("leakage"), self.leakage)?;
        non_negative(f("viscous_friction"), self.viscous_friction)?;
        non_negative(f("coulomb_friction"), self.coulomb_friction)?;
        positive(f("friction_velocity"), self.friction_velocity)?;
        non_negative(f("end_stop_stiffness"), self.end_stop_stiffness)?;
        non_negative(f("end_stop_damping"), self.end_stop_damping)?;
        positive(f("relief_pressure"), self.relief_pressure)?;
        non_negative(f("relief_gain"), self.relief_gain)?;
        if let Some(k) = self.position_gain {
            non_negative(f("position_gain"), k)?;
        }
        if let Some(k) = self.velocity_feedforward {
            non_negative(f("velocity_feedforward"), k)?;
        }
        non_negative(f("rod_pressure"), self.rod_pressure)?;
        if self.rod_pressure > self.supply_pressure {
            return Err(ModelError::OutOfRange {
                field: f("rod_pressure"),
                value: self.rod_pressure,
                expected: "a back pressure no higher than supply_pressure",
            });
        }
        self.bulk_modulus
            .validate(&f("bulk_modulus"), self.pressure_ceiling())?;
        self.valve.validate(&f("valve"))?;
        if self.flow_feedforward == Some(true) && !self.valve.is_proportional() {
            return Err(ModelError::Invalid {
                field: f("flow_feedforward"),
                message: "= true: the inverse valve model is that of the proportional valve; expected false (or omitted) with valve kind \"orifice\", with velocity_feedforward instead".into(),
            });
        }
        if let Some(command) = &self.command {
            command.validate(&f("command"))?;
            let given = [
                ("position_gain", self.position_gain.is_some()),
                ("velocity_feedforward", self.velocity_feedforward.is_some()),
                ("flow_feedforward", self.flow_feedforward.is_some()),
            ];
            if let Some((name, _)) = given.iter().find(|(_, set)| *set) {
                return Err(ModelError::Invalid {
                    field: f(name),
                    message: "contradicts command: a cylinder with an open-loop command has no position controller; expected either command or the controller's fields (position_gain, velocity_feedforward, flow_feedforward), not both".into(),
                });
            }
        }
        Ok(())
    }

    /// The position gain K_p (1/m): 0 with an open-loop command, the typical value when
    /// omitted.
    pub fn position_gain(&self) -> f64 {
        match (&self.command, self.position_gain) {
            (Some(_), _) => 0.0,
            (None, k) => k.unwrap_or_else(typical::position_gain),
        }
    }

    /// The velocity feed-forward gain (s/m): 0 with an open-loop command, the typical value
    /// when omitted.
    pub fn velocity_feedforward(&self) -> f64 {
        match (&self.command, self.velocity_feedforward) {
            (Some(_), _) => 0.0,
            (None, k) => k.unwrap_or_else(typical::velocity_feedforward),
        }
    }

    /// Whether the feed-forward is the inverse valve model (false when omitted).
    pub fn flow_feedforward(&self) -> bool {
        self.flow_feedforward.unwrap_or(false)
    }

    /// Whether something holds the spool at its holding position at rest: the position
    /// controller (K_p > 0) or an open-loop command.
    pub fn holds_spool(&self) -> bool {
        self.command.is_some() || self.position_gain() > 0.0
    }

    /// The highest gauge pressure (Pa) at which a pressure-dependent bulk modulus is evaluated:
    /// twice the higher of supply and relief pressure (above it the modulus is held).
    pub fn pressure_ceiling(&self) -> f64 {
        2.0 * self.supply_pressure.max(self.relief_pressure)
    }
}

/// Atmospheric pressure (Pa, absolute): the reference of gauge pressures and of the entrained
/// air fraction.
pub const ATMOSPHERIC_PRESSURE: f64 = 101_325.0;

/// The bulk modulus of the oil: constant, or pressure dependent. A pressure-dependent modulus
/// is evaluated at the gauge pressure clamped to [0, [`HydraulicCylinder::pressure_ceiling`]]
/// (below 0 gauge the oil would cavitate, which is not modelled).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BulkModulus {
    /// beta (Pa), the same at every pressure (a plain number in the file).
    Constant(f64),
    /// beta(p) = (1 + a p + b p^2) / (a + 2 b p) (Pa), the tangent modulus -V dp/dV of a fluid
    /// whose volume follows V0 / (1 + a p + b p^2): `{ a, b }` with a in 1/Pa and b in 1/Pa^2.
    Polynomial {
        /// a (1/Pa): 1/a is the modulus at p = 0.
        a: f64,
        /// b (1/Pa^2).
        b: f64,
    },
    /// Oil with entrained air: `{ oil, air_fraction, polytropic_exponent }`, the effective
    /// modulus of `dynamics::hydraulics` (Merritt's mixture law with polytropic air).
    EntrainedAir {
        /// Modulus of the air-free oil (Pa).
        oil: f64,
        /// Volume fraction of free air at atmospheric pressure, in [0, 1).
        air_fraction: f64,
        /// Polytropic exponent n of the air: 1 isothermal (slow), 1.4 adiabatic (fast).
        polytropic_exponent: f64,
    },
}

impl Default for BulkModulus {
    fn default() -> Self {
        typical::bulk_modulus()
    }
}

impl BulkModulus {
    /// Check the parameters under `field` and, for the polynomial law, that beta(p) stays
    /// positive and finite on [0, `ceiling`] (Pa).
    pub fn validate(&self, field: &str, ceiling: f64) -> Result<(), ModelError> {
        let f = |name: &str| format!("{field}.{name}");
        match *self {
            BulkModulus::Constant(beta) => positive(field, beta),
            BulkModulus::Polynomial { a, b } => {
                positive(f("a"), a)?;
                super::finite(f("b"), b)?;
                // The denominator is linear and the numerator quadratic in p: both positive at
                // the ends of [0, ceiling] (and the numerator at its vertex inside) is enough.
                let numerator = |p: f64| 1.0 + a * p + b * p * p;
                let vertex = if b != 0.0 { -a / (2.0 * b) } else { -1.0 };
                let mut points = vec![0.0, ceiling];
                if (0.0..=ceiling).contains(&vertex) {
                    points.push(vertex);
                }
                let denominator_ok = a + 2.0 * b * ceiling > 0.0;
                if !denominator_ok || points.iter().any(|&p| numerator(p) <= 0.0) {
                    return Err(ModelError::Invalid {
                        field: f("b"),
                        message: format!(
                            "= {b:e} with a = {a:e}: expected 1 + a p + b p^2 > 0 and a + 2 b p > 0 for every p from 0 to {ceiling:e} Pa (twice the higher of supply and relief pressure), so that beta(p) stays positive"
                        ),
                    });
                }
                Ok(())
            }
            BulkModulus::EntrainedAir {
                oil,
                air_fraction,
                polytropic_exponent,
            } => {
                positive(f("oil"), oil)?;
                if !(0.0..1.0).contains(&air_fraction) {
                    return Err(ModelError::OutOfRange {
                        field: f("air_fraction"),
                        value: air_fraction,
                        expected: "a volume fraction >= 0 and < 1",
                    });
                }
                if !(1.0..=1.4).contains(&polytropic_exponent) {
                    return Err(ModelError::OutOfRange {
                        field: f("polytropic_exponent"),
                        value: polytropic_exponent,
                        expected: "a number from 1 (isothermal) to 1.4 (adiabatic)",
                    });
                }
                Ok(())
            }
        }
    }

    /// Whether the modulus is the same at every pressure.
    pub fn is_constant(&self) -> bool {
        matches!(self, BulkModulus::Constant(_))
    }
}

impl Serialize for BulkModulus {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        match *self {
            BulkModulus::Constant(beta) => s.serialize_f64(beta),
            BulkModulus::Polynomial { a, b } => {
                let mut m = s.serialize_map(Some(2))?;
                m.serialize_entry("a", &a)?;
                m.serialize_entry("b", &b)?;
                m.end()
            }
            BulkModulus::EntrainedAir {
                oil,
                air_fraction,
                polytropic_exponent,
            } => {
                let mut m = s.serialize_map(Some(3))?;
                m.serialize_entry("oil", &oil)?;
                m.serialize_entry("air_fraction", &air_fraction)?;
                m.serialize_entry("polytropic_exponent", &polytropic_exponent)?;
                m.end()
            }
        }
    }
}

impl<'de> Deserialize<'de> for BulkModulus {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::{self, MapAccess, Visitor};
        struct V;
        const EXPECTED: &str =
            "a number (Pa), { a, b } or { oil, air_fraction, polytropic_exponent }";
        impl<'de> Visitor<'de> for V {
            type Value = BulkModulus;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str(EXPECTED)
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<BulkModulus, E> {
                Ok(BulkModulus::Constant(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<BulkModulus, E> {
                Ok(BulkModulus::Constant(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<BulkModulus, E> {
                Ok(BulkModulus::Constant(v as f64))
            }
            fn visit_map<M: MapAccess<'de>>(self, mut map: M) -> Result<BulkModulus, M::Error> {
                let mut entries = std::collections::BTreeMap::<String, f64>::new();
                while let Some((k, v)) = map.next_entry::<String, f64>()? {
                    if entries.insert(k.clone(), v).is_some() {
                        return Err(de::Error::duplicate_field("bulk_modulus key"));
                    }
                }
                let keys: Vec<&str> = entries.keys().map(String::as_str).collect();
                let get = |k: &str| entries[k];
                match keys.as_slice() {
                    ["a", "b"] => Ok(BulkModulus::Polynomial {
                        a: get("a"),
                        b: get("b"),
                    }),
                    ["air_fraction", "oil", "polytropic_exponent"] => {
                        Ok(BulkModulus::EntrainedAir {
                            oil: get("oil"),
                            air_fraction: get("air_fraction"),
                            polytropic_exponent: get("polytropic_exponent"),
                        })
                    }
                    _ => Err(de::Error::custom(format!(
                        "bulk_modulus with keys {keys:?}: expected {EXPECTED}"
                    ))),
                }
            }
        }
        d.deserialize_any(V)
    }
}

/// A piecewise-linear table of (x, y) pairs, x strictly increasing: linear between the points,
/// constant outside (evaluated by `dynamics::hydraulics::piecewise_linear`).
pub type Table = Vec<[f64; 2]>;

/// Check a table under `field`: at least one point, finite, x strictly increasing, y >= 0 when
/// `non_negative_values`.
fn validate_table(
    field: &str,
    table: &[[f64; 2]],
    x_name: &str,
    non_negative_values: bool,
) -> Result<(), ModelError> {
    if table.is_empty() {
        return Err(ModelError::Invalid {
            field: field.to_string(),
            message: format!("is empty: expected at least one [{x_name}, value] pair"),
        });
    }
    for (i, &[x, y]) in table.iter().enumerate() {
        let entry = format!("{field}[{}]", i + 1);
        super::finite(format!("{entry}[1]"), x)?;
        if non_negative_values {
            non_negative(format!("{entry}[2]"), y)?;
        } else {
            super::finite(format!("{entry}[2]"), y)?;
        }
        if i > 0 && x <= table[i - 1][0] {
            return Err(ModelError::OutOfRange {
                field: format!("{entry}[1]"),
                value: x,
                expected:
                    "a value above the one before it (the table's first column strictly increasing)",
            });
        }
    }
    Ok(())
}

/// The valve between supply, tank and the two chambers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Valve {
    /// Today's critical-centre 4/3 proportional valve: flow K_v x sqrt(dp) per land, K_v from
    /// the cylinder's `rated_flow` and `rated_pressure_drop`.
    Proportional {},
    /// Four metering edges with tabulated opening areas and the sharp-edged orifice law.
    Orifice(OrificeValve),
}

impl Default for Valve {
    fn default() -> Self {
        Valve::Proportional {}
    }
}

impl Valve {
    /// Whether this is the proportional valve (the default).
    pub fn is_proportional(&self) -> bool {
        matches!(self, Valve::Proportional {})
    }

    /// Check the parameters under `field` (`cylinders[1].drive.valve`).
    pub fn validate(&self, field: &str) -> Result<(), ModelError> {
        match self {
            Valve::Proportional {} => Ok(()),
            Valve::Orifice(o) => o.validate(field),
        }
    }
}

/// A 4/3 valve of four metering edges P->A, A->T, P->B, B->T, each an opening area a(x) (m^2)
/// tabulated over the spool position x in [-1, 1] (open centre, closed centre, overlap and
/// underlap are all tables), through which flows Q = c_d a(x) sqrt(2 dp / rho).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrificeValve {
    /// Discharge coefficient c_d of every edge, in (0, 1] (sharp edges: 0.6-0.7).
    pub discharge_coefficient: f64,
    /// Oil density rho (kg/m^3): mineral oil 870.
    pub oil_density: f64,
    /// Edge P->A: [spool position, opening area m^2] pairs.
    pub pa: Table,
    /// Edge A->T.
    pub at: Table,
    /// Edge P->B.
    pub pb: Table,
    /// Edge B->T.
    pub bt: Table,
}

impl OrificeValve {
    /// Check the parameters under `field`.
    pub fn validate(&self, field: &str) -> Result<(), ModelError> {
        let f = |name: &str| format!("{field}.{name}");
        let c = self.discharge_coefficient;
        if !(c > 0.0 && c <= 1.0) {
            return Err(ModelError::OutOfRange {
                field: f("discharge_coefficient"),
                value: c,
                expected: "a number > 0 and <= 1",
            });
        }
        positive(f("oil_density"), self.oil_density)?;
        for (name, table) in self.edges() {
            validate_table(&f(name), table, "spool position", true)?;
        }
        Ok(())
    }

    /// The four edges with their names, P->A, A->T, P->B, B->T.
    pub fn edges(&self) -> [(&'static str, &Table); 4] {
        [
            ("pa", &self.pa),
            ("at", &self.at),
            ("pb", &self.pb),
            ("bt", &self.bt),
        ]
    }
}

/// An open-loop spool command: offsets from the holding spool position that the static start
/// finds, as [t (s), offset] pairs, linear between, constant before the first and after the
/// last; the command u(t) = x_hold + offset(t) is saturated to [-1, 1].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpenLoopCommand {
    /// [t (s), spool offset] pairs, t >= 0 strictly increasing.
    pub offsets: Table,
}

impl OpenLoopCommand {
    /// Check the table under `field` (`cylinders[1].drive.command`).
    pub fn validate(&self, field: &str) -> Result<(), ModelError> {
        let f = format!("{field}.offsets");
        validate_table(&f, &self.offsets, "t", false)?;
        if let Some(&[t, _]) = self.offsets.first() {
            non_negative(format!("{f}[1][1]"), t)?;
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
        c.valve_time_constant = -1e-3;
        let e = c.validate("cylinders[2].drive").unwrap_err().to_string();
        assert!(e.contains("valve_time_constant = -0.001"), "{e}");
        // Allowed since issue 16: no spool lag, no dead volume, a symmetric cylinder.
        c.valve_time_constant = 0.0;
        c.dead_volume_piston = 0.0;
        c.dead_volume_rod = 0.0;
        c.rod_side_area = c.piston_area;
        c.coulomb_friction = 0.0;
        c.validate("cylinders[2].drive").unwrap();
    }

    /// An open-loop command beside the controller's fields is refused by the field's name.
    #[test]
    fn a_command_beside_the_controller_is_contradictory() {
        let mut c = HydraulicCylinder::typical(7.854e-3, 5.391e-3, 2.0, 1.0);
        c.command = Some(OpenLoopCommand {
            offsets: vec![[0.0, 0.0], [1.0, 0.2]],
        });
        let e = c.validate("cylinders[1].drive").unwrap_err().to_string();
        assert!(
            e.contains("cylinders[1].drive.position_gain") && e.contains("contradicts command"),
            "{e}"
        );
        c.position_gain = None;
        let e = c.validate("cylinders[1].drive").unwrap_err().to_string();
        assert!(e.contains("cylinders[1].drive.velocity_feedforward"), "{e}");
        c.velocity_feedforward = None;
        let e = c.validate("cylinders[1].drive").unwrap_err().to_string();
        assert!(e.contains("cylinders[1].drive.flow_feedforward"), "{e}");
        c.flow_feedforward = None;
        c.validate("cylinders[1].drive").unwrap();
        assert_eq!(c.position_gain(), 0.0);
        c.command = Some(OpenLoopCommand {
            offsets: vec![[1.0, 0.0], [1.0, 0.2]],
        });
        let e = c.validate("cylinders[1].drive").unwrap_err().to_string();
        assert!(
            e.contains("cylinders[1].drive.command.offsets[2][1] = 1"),
            "{e}"
        );
    }

    /// The valve's and the fluid's fields are checked by name and value.
    #[test]
    fn bad_valves_and_fluids_are_refused_with_their_field() {
        let mut c = HydraulicCylinder::typical(7.854e-3, 5.391e-3, 2.0, 1.0);
        let edge = vec![[-1.0, 0.0], [1.0, 4e-5]];
        let mut valve = OrificeValve {
            discharge_coefficient: 0.7,
            oil_density: 870.0,
            pa: edge.clone(),
            at: edge.clone(),
            pb: edge.clone(),
            bt: vec![[-1.0, 0.0], [1.0, -4e-5]],
        };
        c.valve = Valve::Orifice(valve.clone());
        let e = c.validate("cylinders[1].drive").unwrap_err().to_string();
        assert!(
            e.contains("cylinders[1].drive.valve.bt[2][2] = -0.00004"),
            "{e}"
        );
        valve.bt = Vec::new();
        c.valve = Valve::Orifice(valve.clone());
        let e = c.validate("cylinders[1].drive").unwrap_err().to_string();
        assert!(e.contains("cylinders[1].drive.valve.bt: is empty"), "{e}");
        valve.bt = edge;
        valve.discharge_coefficient = 1.5;
        c.valve = Valve::Orifice(valve);
        let e = c.validate("cylinders[1].drive").unwrap_err().to_string();
        assert!(e.contains("valve.discharge_coefficient = 1.5"), "{e}");
        c.valve = Valve::default();
        // beta(p) = (1 + a p + b p^2) / (a + 2 b p): the denominator changes sign at
        // p = a / (-2 b) = 3.5e7 Pa, inside [0, 5e7] (twice the relief pressure).
        c.bulk_modulus = BulkModulus::Polynomial {
            a: 7e-10,
            b: -1e-17,
        };
        let e = c.validate("cylinders[1].drive").unwrap_err().to_string();
        assert!(
            e.contains("cylinders[1].drive.bulk_modulus.b: = -1e-17"),
            "{e}"
        );
        c.bulk_modulus = BulkModulus::Polynomial {
            a: 7e-10,
            b: -1e-18,
        };
        c.validate("cylinders[1].drive").unwrap();
        c.bulk_modulus = BulkModulus::EntrainedAir {
            oil: 1.5e9,
            air_fraction: 0.01,
            polytropic_exponent: 2.0,
        };
        let e = c.validate("cylinders[1].drive").unwrap_err().to_string();
        assert!(e.contains("bulk_modulus.polytropic_exponent = 2"), "{e}");
    }

    /// The fluid reads as a number or as one of the two tables, and writes back the same way.
    #[test]
    fn bulk_modulus_reads_a_number_or_a_table() {
        #[derive(Deserialize, Serialize)]
        struct T {
            bulk_modulus: BulkModulus,
        }
        for (text, expected) in [
            ("bulk_modulus = 1.5e9", BulkModulus::Constant(1.5e9)),
            ("bulk_modulus = 1500000000", BulkModulus::Constant(1.5e9)),
            (
                "bulk_modulus = { a = 7.0e-10, b = -1.0e-18 }",
                BulkModulus::Polynomial {
                    a: 7e-10,
                    b: -1e-18,
                },
            ),
            (
                "bulk_modulus = { oil = 1.5e9, air_fraction = 0.01, polytropic_exponent = 1.4 }",
                BulkModulus::EntrainedAir {
                    oil: 1.5e9,
                    air_fraction: 0.01,
                    polytropic_exponent: 1.4,
                },
            ),
        ] {
            let t: T = toml::from_str(text).unwrap();
            assert_eq!(t.bulk_modulus, expected, "{text}");
            let back: T = toml::from_str(&toml::to_string(&t).unwrap()).unwrap();
            assert_eq!(back.bulk_modulus, expected, "{text}");
        }
        let e = toml::from_str::<T>("bulk_modulus = { a = 7.0e-10 }")
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("expected a number (Pa), { a, b }"), "{e}");
    }
}
