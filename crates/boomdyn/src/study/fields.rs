//! Every field of a scenario file in one table: its documentation, unit, default and allowed
//! range. `boomdyn config` takes its comments from here, the validation of
//! [`super::scenario::Scenario::validate`] its "expected ..." texts, and the README its field table ([`markdown_table`]); tests check
//! that the table covers every field the serde structs write and that the README is current.
//!
//! Paths are those of the file with `[]` for an element of an array of tables:
//! `booms[].bending_stiffness`, `cylinders[].drive.piston_area`.

/// What a field may hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Allowed {
    /// Any value of the field's type (free text, a table).
    Any,
    /// A finite number.
    Finite,
    /// A finite number > 0.
    Positive,
    /// A finite number >= 0.
    NonNegative,
    /// A constraint checked in code, in words.
    Text(&'static str),
}

impl Allowed {
    /// The "expected ..." text of an error message and of the documentation.
    pub fn expected(self) -> &'static str {
        match self {
            Allowed::Any => "any value of its type",
            Allowed::Finite => "a finite number",
            Allowed::Positive => "a finite number > 0",
            Allowed::NonNegative => "a finite number >= 0",
            Allowed::Text(t) => t,
        }
    }

    /// Whether `x` is allowed; `None` when the constraint is checked in code ([`Allowed::Text`]).
    pub fn admits(self, x: f64) -> Option<bool> {
        match self {
            Allowed::Any => Some(true),
            Allowed::Finite => Some(x.is_finite()),
            Allowed::Positive => Some(x.is_finite() && x > 0.0),
            Allowed::NonNegative => Some(x.is_finite() && x >= 0.0),
            Allowed::Text(_) => None,
        }
    }
}

/// What a field is when omitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Omitted {
    /// It must be given.
    Required,
    /// This TOML value (a test checks that omitting the field gives the same scenario).
    Value(&'static str),
    /// In words: what omitting it means.
    Text(&'static str),
}

/// How `boomdyn config` writes a field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// `key = value` (inline tables and arrays included).
    Value,
    /// A `[table]` header.
    Table,
    /// One `[[table]]` header per element.
    Array,
}

/// One field of the scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldDoc {
    /// Path, `[]` for an element of an array of tables.
    pub path: &'static str,
    /// SI unit, empty when dimensionless or not a number.
    pub unit: &'static str,
    /// What it means.
    pub doc: &'static str,
    /// When omitted.
    pub default: Omitted,
    /// What is allowed.
    pub allowed: Allowed,
    /// How it is written.
    pub layout: Layout,
    /// Shown commented out by `boomdyn config` when the field is absent (a TOML value).
    pub example: Option<&'static str>,
}

impl FieldDoc {
    /// Whether the field must be given (where its table is given).
    pub fn required(&self) -> bool {
        self.default == Omitted::Required
    }

    /// The key: the last part of the path.
    pub fn key(&self) -> &'static str {
        self.path.rsplit('.').next().unwrap_or(self.path)
    }

    /// The path of the table holding the field (`""` at the top).
    pub fn parent(&self) -> &'static str {
        match self.path.rfind('.') {
            Some(i) => &self.path[..i],
            None => "",
        }
    }
}

const fn f(
    path: &'static str,
    unit: &'static str,
    doc: &'static str,
    default: Omitted,
    allowed: Allowed,
) -> FieldDoc {
    FieldDoc {
        path,
        unit,
        doc,
        default,
        allowed,
        layout: Layout::Value,
        example: None,
    }
}

const fn table(path: &'static str, doc: &'static str, default: Omitted) -> FieldDoc {
    FieldDoc {
        path,
        unit: "",
        doc,
        default,
        allowed: Allowed::Any,
        layout: Layout::Table,
        example: None,
    }
}

const fn array(path: &'static str, doc: &'static str, default: Omitted) -> FieldDoc {
    FieldDoc {
        layout: Layout::Array,
        ..table(path, doc, default)
    }
}

const fn ex(mut field: FieldDoc, example: &'static str) -> FieldDoc {
    field.example = Some(example);
    field
}

use Allowed::{Finite, NonNegative, Positive};
use Omitted::{Required, Text, Value};

/// A hydraulic drive's field, optional with the typical value of [`crate::model::drive::typical`].
const fn hyd(
    path: &'static str,
    unit: &'static str,
    doc: &'static str,
    default: &'static str,
    allowed: Allowed,
) -> FieldDoc {
    f(path, unit, doc, Value(default), allowed)
}

/// What omitting a field of the entrained-air fluid means.
const AIR_FORM: &str =
    "required in the entrained-air form { oil, air_fraction, polytropic_exponent }";

/// Every field of a scenario file, in the order of the file.
pub const FIELDS: &[FieldDoc] = &[
    f("name", "", "Short name (the preset's name, or free text)", Value("\"\""), Allowed::Any),
    f("description", "", "One line on what the scenario is for", Value("\"\""), Allowed::Any),
    f(
        "formulation",
        "",
        "Equations of motion: full = exact Lagrange equations (recommended), paper = the seed's simplification (inertia frozen at q = 0, gravity on the rigid part only), rigid = no modes",
        Required,
        Allowed::Text("\"full\", \"paper\" or \"rigid\""),
    ),
    f("gravity", "m/s^2", "Gravitational acceleration g, along -Y", Required, NonNegative),
    table("time", "Time span and sampling.", Required),
    f("time.t_end", "s", "End time", Required, Positive),
    f(
        "time.dt_out",
        "s",
        "Output interval: samples by dense output, not forced steps",
        Required,
        Allowed::Text("a finite number > 0, no longer than time.t_end, at most 1e8 samples over it, and samples that fit 2 GiB (both runs and the CSV)"),
    ),
    table("solver", "Solver settings.", Required),
    f(
        "solver.method",
        "",
        "Integration method: auto = dop853 undamped, esdirk547 from 1 % damping, bdf from 10 % or rigid; bdf, esdirk34, esdirk547, tr-bdf2 are stiff, tsit45 and dop853 explicit",
        Value("\"auto\""),
        Allowed::Text("\"auto\", \"bdf\", \"esdirk34\", \"esdirk547\", \"tr-bdf2\", \"tsit45\" or \"dop853\""),
    ),
    f(
        "solver.rtol",
        "",
        "Relative tolerance of the local error",
        Required,
        Allowed::Text("a finite number > 0 and < 1"),
    ),
    f(
        "solver.atol",
        "rad, m, rad/s, m/s",
        "Absolute tolerance of the local error, every state",
        Required,
        Positive,
    ),
    f(
        "solver.max_steps",
        "",
        "Stop with an error after this many steps",
        Value("10000000"),
        Allowed::Text("an integer >= 1"),
    ),
    f(
        "solver.max_wall_time",
        "s",
        "Stop with an error (the samples up to then kept) after this much wall time of one integration; no limit by default, so that results never depend on the machine's speed (max_steps bounds every run)",
        Text("no limit"),
        Positive,
    ),
    table("platform", "The platform at the tip of the last boom.", Required),
    f("platform.mass", "kg", "Platform, people and tools at the tip of the last boom", Required, NonNegative),
    array("booms", "Booms from the turret outwards; boom k+1 starts at the tip of boom k.", Required),
    f("booms[].length", "m", "Chord length l_k", Required, Positive),
    f(
        "booms[].mass",
        "kg",
        "Mass m_k, uniform: rho_k = m_k / l_k; 0 for a massless rigid link (modes = 0) whose inertia comes from point masses and outboard booms",
        Required,
        Allowed::Text("a finite number > 0, or >= 0 for a rigid link (modes = 0)"),
    ),
    f("booms[].bending_stiffness", "N m^2", "Bending stiffness EI_k", Required, Positive),
    f(
        "booms[].modes",
        "",
        "Ritz modes n_k (0 = rigid boom)",
        Required,
        Allowed::Text("an integer from 0 to 64"),
    ),
    f(
        "booms[].mode_family",
        "",
        "Mode shapes and floating frame: pinned-pinned-sine = sin(p pi x / l), chord frame; clamped-free = cantilever beam functions, frame tangent at the base; free-free = free beam functions less their base value (docs/model.md)",
        Value("\"pinned-pinned-sine\""),
        Allowed::Text("\"pinned-pinned-sine\", \"clamped-free\" or \"free-free\""),
    ),
    f(
        "booms[].correction_modes",
        "",
        "Add static-correction modes: the static deflection under a unit normal force at each cylinder attachment on the boom (and the tip unless pinned-pinned-sine), less the dynamic modes; coordinates after the modes dynamic ones",
        Value("false"),
        Allowed::Text("true or false"),
    ),
    f(
        "booms[].damping_ratio",
        "",
        "Structural damping ratio zeta of every mode (0 in the paper): modal force -2 zeta sqrt(k_p m_p) dq_p/dt",
        Value("0.0"),
        NonNegative,
    ),
    ex(
        f(
            "booms[].section",
            "",
            "Cross section for the nominal stress |N| / A + |M| / W of the load envelope",
            Text("none: no stresses"),
            Allowed::Text("{ area = A, section_modulus = W }"),
        ),
        "{ area = 4.0e-3, section_modulus = 6.0e-4 }",
    ),
    f("booms[].section.area", "m^2", "Cross-section area A", Required, Positive),
    f("booms[].section.section_modulus", "m^3", "Elastic section modulus W = I / c about the bending axis", Required, Positive),
    array(
        "cylinders",
        "Cylinders between two points. Force law (seed eq. 10, resisting signs): F = f0 - c (y - y_free) - d dy/dt - m_y d2y/dt2, positive when pushing; Q = J^T F.",
        Value("[]"),
    ),
    f(
        "cylinders[].base",
        "",
        "Barrel end",
        Required,
        Allowed::Text("either { ground = [x, y] } or { boom = k, at = x }"),
    ),
    f("cylinders[].base.ground", "m", "Fixed point [x, y] in the inertial frame", Text("one of ground or boom and at"), Finite),
    f(
        "cylinders[].base.boom",
        "",
        "Boom number, from 1; the point moves with the deflection",
        Text("one of ground or boom and at"),
        Allowed::Text("a boom number from 1 to the number of booms"),
    ),
    f(
        "cylinders[].base.at",
        "m",
        "Abscissa along that boom's chord",
        Text("one of ground or boom and at"),
        Allowed::Text("0 <= at <= the boom's length"),
    ),
    f(
        "cylinders[].rod",
        "",
        "Rod end",
        Required,
        Allowed::Text("either { ground = [x, y] } or { boom = k, at = x }"),
    ),
    f("cylinders[].rod.ground", "m", "Fixed point [x, y] in the inertial frame", Text("one of ground or boom and at"), Finite),
    f(
        "cylinders[].rod.boom",
        "",
        "Boom number, from 1; the point moves with the deflection",
        Text("one of ground or boom and at"),
        Allowed::Text("a boom number from 1 to the number of booms"),
    ),
    f(
        "cylinders[].rod.at",
        "m",
        "Abscissa along that boom's chord",
        Text("one of ground or boom and at"),
        Allowed::Text("0 <= at <= the boom's length"),
    ),
    f(
        "cylinders[].preload",
        "N",
        "f0, or \"hold\": the force that holds the rigid arm at the initial pose; for stroke and hydraulic drives the force at t = 0, which sets the chamber pressures",
        Required,
        Allowed::Text("a force in N or the string \"hold\""),
    ),
    f(
        "cylinders[].stiffness",
        "N/m",
        "c, printed as \"k\" in the seed",
        Text("an error for passive drives (not allowed for others)"),
        Allowed::Text("a number, passive drives only"),
    ),
    f(
        "cylinders[].damping",
        "N s/m",
        "d",
        Text("an error for passive drives (not allowed for others)"),
        Allowed::Text("a number, passive drives only"),
    ),
    f("cylinders[].piston_mass", "kg", "m_y", Required, NonNegative),
    ex(
        f(
            "cylinders[].free_length",
            "m",
            "y_free, where the spring is relaxed",
            Text("the initial length"),
            Positive,
        ),
        "2.0",
    ),
    f(
        "cylinders[].locked_stiffness",
        "N/m",
        "Oil-column stiffness when the valve is closed, for `modes --cylinders locked` (hydraulic drives compute theirs)",
        Value("12000000.0"),
        Positive,
    ),
    table(
        "cylinders[].drive",
        "Drive: \"stroke\" (ideal servo on the reference) or \"hydraulic\" (valve-controlled differential cylinder; see docs/drives.md for the equations).",
        Value("{ kind = \"passive\" }"),
    ),
    f(
        "cylinders[].drive.kind",
        "",
        "Drive kind: passive = the seed's law, stroke = an ideal servo, hydraulic = a valve-controlled cylinder",
        Required,
        Allowed::Text("\"passive\", \"stroke\" or \"hydraulic\""),
    ),
    f("cylinders[].drive.piston_area", "m^2", "Piston area A_A (100 mm bore: 7.854e-3)", Required, Positive),
    f(
        "cylinders[].drive.rod_side_area",
        "m^2",
        "Rod-side annulus area A_B (100 mm bore, 56 mm rod: 5.391e-3)",
        Required,
        Allowed::Text("a finite number > 0, no larger than piston_area"),
    ),
    f("cylinders[].drive.closed_length", "m", "Length between the attachment points with the piston at the bottom", Required, Positive),
    f("cylinders[].drive.stroke", "m", "Usable stroke: end stops at closed_length and closed_length + stroke", Required, Positive),
    hyd("cylinders[].drive.dead_volume_piston", "m^3", "Oil volume of chamber A at zero stroke, hoses and valve ports included; 0 allowed (the chamber is then floored at the oil of 1 mm of stroke)", "0.001", NonNegative),
    hyd("cylinders[].drive.dead_volume_rod", "m^3", "Oil volume of chamber B at full stroke, hoses included; 0 allowed (floored as for A)", "0.001", NonNegative),
    hyd(
        "cylinders[].drive.bulk_modulus",
        "Pa",
        "Effective bulk modulus beta: a number (mineral oil 1.5e9, lowered by hoses and air), { a, b } for beta(p) = (1 + a p + b p^2) / (a + 2 b p), or { oil, air_fraction, polytropic_exponent } for oil with entrained air (docs/drives.md); pressure-dependent laws are evaluated at the gauge pressure clamped to [0, 2 max(supply, relief)]",
        "1000000000.0",
        Allowed::Text("a finite number > 0, or one of the two tables"),
    ),
    f("cylinders[].drive.bulk_modulus.a", "1/Pa", "a of the volume law V0 / (1 + a p + b p^2); 1/a is the modulus at p = 0 (1/1.5e9 = 6.7e-10)", Required, Positive),
    f(
        "cylinders[].drive.bulk_modulus.b",
        "1/Pa^2",
        "b of the volume law V0 / (1 + a p + b p^2)",
        Required,
        Allowed::Text("a finite number with 1 + a p + b p^2 > 0 and a + 2 b p > 0 for p from 0 to twice the higher of supply and relief pressure"),
    ),
    f("cylinders[].drive.bulk_modulus.oil", "Pa", "Modulus of the air-free oil (mineral oil 1.5e9)", Text(AIR_FORM), Positive),
    f(
        "cylinders[].drive.bulk_modulus.air_fraction",
        "",
        "Volume fraction of free air at atmospheric pressure (101325 Pa absolute)",
        Text(AIR_FORM),
        Allowed::Text("a volume fraction >= 0 and < 1"),
    ),
    f(
        "cylinders[].drive.bulk_modulus.polytropic_exponent",
        "",
        "Polytropic exponent n of the air, P V^n = const: 1 isothermal (slow), 1.4 adiabatic (fast)",
        Text(AIR_FORM),
        Allowed::Text("a number from 1 (isothermal) to 1.4 (adiabatic)"),
    ),
    f(
        "cylinders[].drive.valve",
        "",
        "The valve: { kind = \"proportional\" } (critical centre, rated_flow and rated_pressure_drop) or { kind = \"orifice\", discharge_coefficient, oil_density, pa, at, pb, bt } (four metering edges, Q = c_d a sqrt(2 dp / rho))",
        Value("{ kind = \"proportional\" }"),
        Allowed::Any,
    ),
    f(
        "cylinders[].drive.valve.kind",
        "",
        "Valve kind: proportional = today's critical-centre valve, orifice = four tabulated metering edges",
        Required,
        Allowed::Text("\"proportional\" or \"orifice\""),
    ),
    f(
        "cylinders[].drive.valve.discharge_coefficient",
        "",
        "Discharge coefficient c_d of every edge (sharp edges: 0.6-0.7)",
        Required,
        Allowed::Text("a number > 0 and <= 1"),
    ),
    f("cylinders[].drive.valve.oil_density", "kg/m^3", "Oil density rho (mineral oil 870)", Required, Positive),
    f(
        "cylinders[].drive.valve.pa",
        "m^2",
        "Edge P->A: [spool position, opening area] pairs, spool positions strictly increasing, linear between, constant outside",
        Required,
        Allowed::Text("at least one pair, finite, the first column strictly increasing, areas >= 0"),
    ),
    f(
        "cylinders[].drive.valve.at",
        "m^2",
        "Edge A->T, as pa",
        Required,
        Allowed::Text("at least one pair, finite, the first column strictly increasing, areas >= 0"),
    ),
    f(
        "cylinders[].drive.valve.pb",
        "m^2",
        "Edge P->B, as pa",
        Required,
        Allowed::Text("at least one pair, finite, the first column strictly increasing, areas >= 0"),
    ),
    f(
        "cylinders[].drive.valve.bt",
        "m^2",
        "Edge B->T, as pa",
        Required,
        Allowed::Text("at least one pair, finite, the first column strictly increasing, areas >= 0"),
    ),
    f(
        "cylinders[].drive.command",
        "",
        "Open-loop spool command instead of the position controller: { offsets = [[t, offset], ...] }, offsets from the holding spool position of the static start",
        Text("none: the position controller commands the valve"),
        Allowed::Any,
    ),
    f(
        "cylinders[].drive.command.offsets",
        "s, 1",
        "[t, spool offset] pairs: linear between, constant before the first and after the last; the command (holding spool + offset) is saturated to [-1, 1]",
        Required,
        Allowed::Text("at least one pair, finite, t >= 0 strictly increasing"),
    ),
    hyd("cylinders[].drive.supply_pressure", "Pa", "Supply pressure p_S (200 bar)", "20000000.0", Positive),
    hyd(
        "cylinders[].drive.tank_pressure",
        "Pa",
        "Tank pressure p_T",
        "0.0",
        Allowed::Text("a finite number >= 0, below supply_pressure"),
    ),
    hyd("cylinders[].drive.rated_flow", "m^3/s", "Valve flow at full opening and rated_pressure_drop across one land (60 l/min); proportional valve only", "0.001", Positive),
    hyd("cylinders[].drive.rated_pressure_drop", "Pa", "Pressure drop across one land at which rated_flow is specified; proportional valve only", "3500000.0", Positive),
    hyd("cylinders[].drive.valve_time_constant", "s", "Time constant of the first-order spool dynamics; 0: the spool follows the command at once", "0.015", NonNegative),
    hyd("cylinders[].drive.regularization_pressure", "Pa", "Pressure drop below which the orifice law sqrt(dp) turns linear", "100000.0", Positive),
    hyd("cylinders[].drive.leakage", "m^3/(s Pa)", "Internal leakage from A to B per pressure difference", "1e-12", NonNegative),
    hyd("cylinders[].drive.viscous_friction", "N s/m", "Viscous friction coefficient of the seals", "2000.0", NonNegative),
    hyd("cylinders[].drive.coulomb_friction", "N", "Coulomb friction force of the seals", "300.0", NonNegative),
    hyd("cylinders[].drive.friction_velocity", "m/s", "Velocity scale of the tanh regularization of the Coulomb friction", "0.001", Positive),
    hyd("cylinders[].drive.end_stop_stiffness", "N/m", "Contact stiffness of the end stops", "200000000.0", NonNegative),
    hyd("cylinders[].drive.end_stop_damping", "N s/m", "Contact damping of the end stops, faded in over the first 0.1 mm", "2000000.0", NonNegative),
    hyd("cylinders[].drive.relief_pressure", "Pa", "Cracking pressure of the relief valve of each chamber", "25000000.0", Positive),
    hyd("cylinders[].drive.relief_gain", "m^3/(s Pa)", "Relief flow per pressure above cracking", "1e-9", NonNegative),
    f(
        "cylinders[].drive.position_gain",
        "1/m",
        "Position gain: valve opening per metre of stroke error; refused beside command",
        Text("4.0 (none with command)"),
        NonNegative,
    ),
    f(
        "cylinders[].drive.velocity_feedforward",
        "s/m",
        "Valve opening per m/s of reference rate, when flow_feedforward is off; refused beside command",
        Text("5.0 (none with command)"),
        NonNegative,
    ),
    f(
        "cylinders[].drive.flow_feedforward",
        "",
        "Feed-forward by the inverse valve model instead of velocity_feedforward; proportional valve only, refused beside command",
        Text("false"),
        Allowed::Text("true or false; true only with the proportional valve"),
    ),
    hyd(
        "cylinders[].drive.rod_pressure",
        "Pa",
        "Back pressure at t = 0: p_B of a pushing cylinder, p_A of a pulling one",
        "2000000.0",
        Allowed::Text("a finite number >= 0, no higher than supply_pressure"),
    ),
    array(
        "point_masses",
        "Point masses on the booms (a winch, a counterweight, a hook block): each moves with the deflected centre line and turns with its tangent (docs/model.md, Point masses).",
        Value("[]"),
    ),
    f(
        "point_masses[].boom",
        "",
        "Boom carrying it, from 1",
        Required,
        Allowed::Text("a boom number from 1 to the number of booms"),
    ),
    f(
        "point_masses[].at",
        "m",
        "Abscissa from the boom's base joint",
        Required,
        Allowed::Text("0 <= at <= the boom's length"),
    ),
    f("point_masses[].mass", "kg", "Mass", Required, NonNegative),
    f(
        "point_masses[].inertia",
        "kg m^2",
        "Moment of inertia about its own centre, normal to the plane",
        Value("0.0"),
        NonNegative,
    ),
    array(
        "joints",
        "Rotational springs and dampers at the joints, only where wanted. Joint k joins boom k to what is inside it; a joint no cylinder spans is a free pin, which the static starts (preload = \"hold\", at_equilibrium) let hang in its own stable equilibrium.",
        Value("[]"),
    ),
    f(
        "joints[].joint",
        "",
        "Joint number k, from 1 (joint 1 joins boom 1 to the turret)",
        Required,
        Allowed::Text("a joint number from 1 to the number of booms, each at most once"),
    ),
    f(
        "joints[].stiffness",
        "N m/rad",
        "Rotational spring about the relative angle of the initial state as given",
        Value("0.0"),
        NonNegative,
    ),
    f(
        "joints[].damping",
        "N m s/rad",
        "Rotational viscous damper on the joint's relative rate",
        Value("0.0"),
        NonNegative,
    ),
    table("initial", "Initial state.", Required),
    f(
        "initial.theta",
        "rad",
        "Absolute chord angles theta_k from +X, one per boom",
        Required,
        Allowed::Text("a finite angle within two turns, |theta| <= 4 pi"),
    ),
    f("initial.dtheta", "rad/s", "Angular velocities, one per boom", Required, Finite),
    ex(
        f(
            "initial.q",
            "m",
            "Modal coordinates, one list per boom (dynamic modes; correction modes start at 0)",
            Text("zeros"),
            Allowed::Text("finite numbers whose deflection stays within 10 % of each boom's length"),
        ),
        "[[0.0, 0.0], [0.0, 0.0]]",
    ),
    ex(
        f("initial.dq", "m/s", "Modal velocities, one list per boom", Text("zeros"), Finite),
        "[[0.0, 0.0], [0.0, 0.0]]",
    ),
    f(
        "initial.at_equilibrium",
        "",
        "Start at rest in each formulation's static deflection at theta (then dtheta = 0, no q or dq)",
        Value("false"),
        Allowed::Text("true or false"),
    ),
    table(
        "manoeuvre",
        "Manoeuvre: the reference motion of the driven cylinders.",
        Text("every cylinder holds"),
    ),
    ex(
        f(
            "manoeuvre.stop_time",
            "s",
            "Emergency stop: valve commands drop to zero and stroke references freeze",
            Text("no stop"),
            Positive,
        ),
        "3.5",
    ),
    array(
        "manoeuvre.cylinders",
        "One plan per cylinder, in the order of cylinders (missing ones hold).",
        Value("[]"),
    ),
    array(
        "manoeuvre.cylinders[].segments",
        "Segments in sequence from t = 0; none: the cylinder holds its initial length.",
        Value("[]"),
    ),
    f(
        "manoeuvre.cylinders[].segments[].duration",
        "s",
        "Duration of the segment",
        Required,
        // The text of control::ReferenceError, which checks it.
        Allowed::Text("a finite duration > 0 s"),
    ),
    f(
        "manoeuvre.cylinders[].segments[].stroke",
        "m",
        "Change of the cylinder length over the segment",
        Text("with no angle either, the segment holds"),
        Allowed::Text("a finite number; not with angle"),
    ),
    f(
        "manoeuvre.cylinders[].segments[].angle",
        "rad",
        "Change of the joint angle, outer body minus inner, counterclockwise",
        Text("with no stroke either, the segment holds"),
        Allowed::Text("a finite number; not with stroke"),
    ),
    f(
        "manoeuvre.cylinders[].segments[].profile",
        "",
        "Shape of the motion in time",
        Value("\"quintic\""),
        Allowed::Text("\"quintic\" or { trapezoidal = { ... } }"),
    ),
    f(
        "manoeuvre.cylinders[].segments[].profile.trapezoidal",
        "",
        "Trapezoidal velocity with limited jerk (7-phase S-curve), symmetric",
        Text("not trapezoidal"),
        Allowed::Any,
    ),
    f(
        "manoeuvre.cylinders[].segments[].profile.trapezoidal.acceleration_time",
        "",
        "Duration of the acceleration (and deceleration) phase, fraction of the duration",
        Required,
        Allowed::Text("0 < acceleration_time <= 0.5"),
    ),
    f(
        "manoeuvre.cylinders[].segments[].profile.trapezoidal.jerk_time",
        "",
        "Duration of each linear acceleration ramp, fraction of the duration",
        Required,
        Allowed::Text("0 < jerk_time <= acceleration_time / 2"),
    ),
    table(
        "control",
        "Vibration control and positioning.",
        Text("no shaping, no active damping, no compensation"),
    ),
    f(
        "control.shaper",
        "",
        "Input shaper of every reference, tuned at the final pose",
        Value("\"none\""),
        Allowed::Text("\"none\", \"zv\", \"zvd\" or \"ei\""),
    ),
    f(
        "control.shaped_modes",
        "",
        "How many of the lowest modes the shaper cancels (shapers convolved)",
        Value("1"),
        Allowed::Text("an integer from 1 to 4"),
    ),
    f(
        "control.compensation",
        "",
        "Deflection compensation of the references, after shaping: \"static\" puts the platform of the static equilibrium on the commanded path, \"dynamic\" also during the motion (iterative learning on the flexible arm, see docs/drives.md)",
        Value("\"none\""),
        Allowed::Text("\"none\", \"static\" or \"dynamic\", with one driven cylinder per boom"),
    ),
    table(
        "control.active_damping",
        "Active damping: feedback of a vibration signal into the valve commands.",
        Text("none"),
    ),
    f(
        "control.active_damping.signal",
        "",
        "Signal fed back: pressure = the load force from the two pressures, strain = the bending moment at mid-span of the rod-end boom",
        Required,
        Allowed::Text("\"pressure\" or \"strain\""),
    ),
    f(
        "control.active_damping.gains",
        "1/N or 1/(N m)",
        "Valve opening per N (or N m), one gain per cylinder",
        Required,
        Finite,
    ),
    f("control.active_damping.highpass_time", "s", "Time constant T_hp of the high-pass filter", Required, Positive),
    table(
        "checks",
        "Limits of the design checks (docs/checks.md: which come from EN 280-1).",
        Text("the default limits"),
    ),
    f("checks.platform_speed_vertical", "m/s", "Largest vertical platform speed (EN 280-1, raising and lowering)", Value("0.4"), Positive),
    f("checks.platform_speed_horizontal", "m/s", "Largest horizontal platform speed (EN 280-1's slewing figure)", Value("0.7"), Positive),
    f("checks.platform_acceleration", "m/s^2", "Largest platform acceleration over the run (a project default, not from the standard)", Value("2.0"), Positive),
    f("checks.platform_tilt", "rad", "Largest platform tilt, 5 degrees (EN 280-1)", Value("0.08726646259971647"), Positive),
    f(
        "checks.platform_levelled",
        "",
        "The platform is levelled to the last boom's chord (tilt = elastic slope at the tip); false: fixed to the tip (tilt = change of the tip's tangent angle)",
        Value("true"),
        Allowed::Text("true or false"),
    ),
    f("checks.residual_peak_to_peak", "m", "Largest detrended residual peak-to-peak platform vibration after the motion (a project default)", Value("0.05"), Positive),
    f("checks.residual_peak_acceleration", "m/s^2", "Largest residual platform acceleration after the motion (a project default)", Value("1.0"), Positive),
    table(
        "stability",
        "Stability of the machine on its outriggers, in the plane of the arm: overturning moments about the two tipping lines with the arm's inertia, wind and a manual force.",
        Text("no stability check"),
    ),
    f("stability.chassis_mass", "kg", "Chassis with turret and outriggers, without the arm", Required, NonNegative),
    f("stability.chassis_centre_of_gravity", "m", "Its centre of gravity [x, y]", Required, Finite),
    f(
        "stability.tipping_lines",
        "m",
        "X of the two tipping lines (edges of the outrigger footprint), smaller first",
        Required,
        Allowed::Text("two finite numbers, the first smaller"),
    ),
    f("stability.ground_level", "m", "Y of the ground the outriggers stand on", Required, Finite),
    f("stability.wind_speed", "m/s", "Wind speed (EN 280-1: 12.5 m/s)", Value("12.5"), NonNegative),
    f("stability.air_density", "kg/m^3", "Air density rho of the dynamic pressure 1/2 rho v^2", Value("1.25"), Positive),
    f("stability.platform_drag_area", "m^2", "Drag area c_d A of the platform with its people", Required, NonNegative),
    f("stability.boom_drag_width", "m", "Drag width of every boom: c_d times its width across the plane", Required, NonNegative),
    f("stability.manual_force", "N", "Manual force on the platform, horizontal and outward (EN 280-1: 200 N per person)", Value("200.0"), NonNegative),
    f("stability.manual_force_height", "m", "Height of the manual force above the platform point (EN 280-1: 1.1 m above the floor)", Value("1.1"), Finite),
];

/// The path of the table entry for a field of a file: indices dropped, `booms[2].length` gives
/// `booms[].length`, `initial.theta[1]` gives `initial.theta`.
pub fn doc_path(field: &str) -> String {
    let mut out = String::with_capacity(field.len());
    let mut chars = field.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '[' {
            for d in chars.by_ref() {
                if d == ']' {
                    break;
                }
            }
            if chars.peek().is_some() {
                out.push_str("[]");
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// The table entry of a field of a file (indices allowed: `booms[2].length`).
pub fn lookup(field: &str) -> Option<&'static FieldDoc> {
    let path = doc_path(field);
    FIELDS.iter().find(|f| f.path == path)
}

/// The "expected ..." text of a field of a file.
pub fn expected(field: &str) -> &'static str {
    match lookup(field) {
        Some(f) => f.allowed.expected(),
        None => {
            debug_assert!(false, "{field} is not in the field table");
            "a valid value"
        }
    }
}

/// The README's field table (Markdown).
pub fn markdown_table() -> String {
    let cell = |s: &str| s.replace('|', "\\|");
    let mut out =
        String::from("| field | unit | default | allowed | meaning |\n|---|---|---|---|---|\n");
    for f in FIELDS {
        let default = match f.default {
            Required => "required".to_string(),
            Value(v) => format!("`{v}`"),
            Text(t) => t.to_string(),
        };
        let allowed = match f.allowed {
            Allowed::Any => String::new(),
            a => a.expected().to_string(),
        };
        out.push_str(&format!(
            "| `{}` | {} | {} | {} | {} |\n",
            f.path,
            cell(f.unit),
            cell(&default),
            cell(&allowed),
            cell(f.doc)
        ));
    }
    out
}
