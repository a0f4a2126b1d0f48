//! The variables of a boomdyn FMU and its `modelDescription.xml` for FMI 2.0 and 3.0.
//!
//! The variables follow from the scenario's plant layout ([`PlantLayout`]); j counts cylinders,
//! k booms and p modes, all from 1. Value reference 0 is the time, then, in this order: the
//! input of each cylinder by its drive, the parameters ([`Parameter::all`]), the outputs. The
//! FMU builds the same list from the scenario in its resources at instantiation, and the
//! instantiation token, a digest of the scenario and of this list, makes sure that both agree.

use boomdyn::study::plant::{DriveKind, Parameter, PlantLayout};
use boomdyn::study::Scenario;
use sha2::{Digest, Sha256};
use std::fmt::Write;

/// The FMI version of a model description.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FmiVersion {
    /// FMI 2.0 Co-Simulation.
    Fmi2,
    /// FMI 3.0 Co-Simulation.
    Fmi3,
}

impl FmiVersion {
    /// The folder of the Linux x86-64 binary inside the FMU.
    pub fn binary_folder(self) -> &'static str {
        match self {
            FmiVersion::Fmi2 => "binaries/linux64",
            FmiVersion::Fmi3 => "binaries/x86_64-linux",
        }
    }
}

/// An output of the plant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// `platform.x` (m).
    PlatformX,
    /// `platform.y` (m).
    PlatformY,
    /// `platform.ax` (m/s2).
    PlatformAx,
    /// `platform.ay` (m/s2).
    PlatformAy,
    /// `boom[k].angle` (rad), k from 0 here.
    Angle(usize),
    /// `boom[k].angular_velocity` (rad/s).
    AngularVelocity(usize),
    /// `boom[k].q[p]` (m), boom and mode from 0 here.
    Modal(usize, usize),
    /// `cylinder[j].length` (m), j from 0 here.
    Length(usize),
    /// `cylinder[j].velocity` (m/s).
    Velocity(usize),
    /// `cylinder[j].force` (N).
    Force(usize),
    /// `cylinder[j].pressure_a` (Pa).
    PressureA(usize),
    /// `cylinder[j].pressure_b` (Pa).
    PressureB(usize),
    /// `cylinder[j].spool` (1).
    Spool(usize),
}

/// What a value reference stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The independent variable, time (s).
    Time,
    /// The input of cylinder j (from 0), by its drive.
    Input(usize, DriveKind),
    /// A parameter, fixed after initialization.
    Parameter(Parameter),
    /// An output.
    Output(Output),
}

/// One variable of the FMU.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    /// Its name, e.g. `cylinder[1].valve_command`.
    pub name: String,
    /// What it stands for; its value reference is its index in [`variables`].
    pub role: Role,
    /// SI unit (a name of [`UNITS`]), `None` if dimensionless.
    pub unit: Option<&'static str>,
    /// One line of description.
    pub description: String,
    /// Start value of inputs and parameters.
    pub start: Option<f64>,
}

/// The units the variables use, with their SI base-unit exponents (kg, m, s, rad).
pub const UNITS: [(&str, [i32; 4]); 10] = [
    ("s", [0, 0, 1, 0]),
    ("m", [0, 1, 0, 0]),
    ("rad", [0, 0, 0, 1]),
    ("m/s", [0, 1, -1, 0]),
    ("rad/s", [0, 0, -1, 1]),
    ("m/s2", [0, 1, -2, 0]),
    ("N", [1, 1, -2, 0]),
    ("Pa", [1, -1, -2, 0]),
    ("kg", [1, 0, 0, 0]),
    ("1/m", [0, -1, 0, 0]),
];

/// The variables of a plant with `layout` made from `scenario` (its parameter values and the
/// inputs' start values `input_starts`, one per cylinder, from the plant at t = 0), in value
/// reference order.
pub fn variables(layout: &PlantLayout, scenario: &Scenario, input_starts: &[f64]) -> Vec<Variable> {
    let var = |name: String, role, unit, description: &str, start| Variable {
        name,
        role,
        unit,
        description: description.to_string(),
        start,
    };
    let mut v = vec![var(
        "time".into(),
        Role::Time,
        Some("s"),
        "Simulation time",
        None,
    )];
    for (j, &drive) in layout.drives.iter().enumerate() {
        let n = j + 1;
        let start = Some(input_starts[j]);
        v.push(match drive {
            DriveKind::Hydraulic => var(
                format!("cylinder[{n}].valve_command"),
                Role::Input(j, drive),
                None,
                "Valve spool command in [-1, 1]; once set it replaces the position controller",
                start,
            ),
            DriveKind::Stroke => var(
                format!("cylinder[{n}].reference_length"),
                Role::Input(j, drive),
                Some("m"),
                "Reference length of the ideal servo; once set it replaces the manoeuvre",
                start,
            ),
            DriveKind::Passive => var(
                format!("cylinder[{n}].force_offset"),
                Role::Input(j, drive),
                Some("N"),
                "Force added to the preload f0",
                start,
            ),
        });
    }
    for p in Parameter::all(layout) {
        let description = match p {
            Parameter::PlatformMass => "Platform, people and tools at the tip of the last boom",
            Parameter::DampingRatio { .. } => "Structural damping ratio of every mode of the boom",
            Parameter::Rtol => "Relative tolerance of the solver's local error",
            Parameter::PositionGain { .. } => "Position gain of the cylinder's controller",
        };
        let unit = match p.unit() {
            "1" => None,
            u => UNITS.iter().find(|(n, _)| *n == u).map(|(n, _)| *n),
        };
        v.push(var(
            p.name(),
            Role::Parameter(p),
            unit,
            description,
            p.get(scenario),
        ));
    }
    let out = |v: &mut Vec<Variable>, name: String, o, unit, description: &str| {
        v.push(var(name, Role::Output(o), unit, description, None))
    };
    out(
        &mut v,
        "platform.x".into(),
        Output::PlatformX,
        Some("m"),
        "Platform X coordinate",
    );
    out(
        &mut v,
        "platform.y".into(),
        Output::PlatformY,
        Some("m"),
        "Platform Y coordinate, up",
    );
    let (ax, ay) = (
        "Platform acceleration along X",
        "Platform acceleration along Y",
    );
    out(
        &mut v,
        "platform.ax".into(),
        Output::PlatformAx,
        Some("m/s2"),
        ax,
    );
    out(
        &mut v,
        "platform.ay".into(),
        Output::PlatformAy,
        Some("m/s2"),
        ay,
    );
    for (k, &modes) in layout.modes.iter().enumerate() {
        let n = k + 1;
        let angle = "Absolute chord angle from +X";
        out(
            &mut v,
            format!("boom[{n}].angle"),
            Output::Angle(k),
            Some("rad"),
            angle,
        );
        let rate = "Angular velocity of the chord";
        let name = format!("boom[{n}].angular_velocity");
        out(
            &mut v,
            name,
            Output::AngularVelocity(k),
            Some("rad/s"),
            rate,
        );
        for p in 0..modes {
            let name = format!("boom[{n}].q[{}]", p + 1);
            out(
                &mut v,
                name,
                Output::Modal(k, p),
                Some("m"),
                "Modal coordinate",
            );
        }
    }
    for (j, &drive) in layout.drives.iter().enumerate() {
        let n = j + 1;
        let name = |s: &str| format!("cylinder[{n}].{s}");
        let length = "Length between the attachment points";
        out(&mut v, name("length"), Output::Length(j), Some("m"), length);
        let rate = "Rate of the length, extending positive";
        out(
            &mut v,
            name("velocity"),
            Output::Velocity(j),
            Some("m/s"),
            rate,
        );
        let force = "Force on the arm along the axis, pushing positive";
        out(&mut v, name("force"), Output::Force(j), Some("N"), force);
        if drive == DriveKind::Hydraulic {
            let a = "Piston-side chamber pressure (gauge)";
            out(
                &mut v,
                name("pressure_a"),
                Output::PressureA(j),
                Some("Pa"),
                a,
            );
            let b = "Rod-side chamber pressure (gauge)";
            out(
                &mut v,
                name("pressure_b"),
                Output::PressureB(j),
                Some("Pa"),
                b,
            );
            let spool = "Spool position, fraction of the rated opening";
            out(&mut v, name("spool"), Output::Spool(j), None, spool);
        }
    }
    v
}

/// The instantiation token (FMI 2 GUID) of an FMU of `scenario_toml` with `variables`: a
/// digest of both, so that a description and a scenario that do not belong together are
/// refused at instantiation.
pub fn token(scenario_toml: &str, variables: &[Variable]) -> String {
    let mut hash = Sha256::new();
    hash.update(scenario_toml.as_bytes());
    for v in variables {
        hash.update(v.name.as_bytes());
        hash.update([0]);
    }
    let d = hash.finalize();
    let hex: String = d[..16].iter().map(|b| format!("{b:02x}")).collect();
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &hex[..8],
        &hex[8..12],
        &hex[12..16],
        &hex[16..20],
        &hex[20..32]
    )
}

/// `text` with the five XML special characters escaped, for attribute values.
pub fn escape(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => s.push_str("&amp;"),
            '<' => s.push_str("&lt;"),
            '>' => s.push_str("&gt;"),
            '"' => s.push_str("&quot;"),
            '\'' => s.push_str("&apos;"),
            // Tab, newline and carriage return as references (kept in attribute values); the
            // other control characters are not allowed in XML 1.0 at all: left out.
            '\t' | '\n' | '\r' => {
                let _ = write!(s, "&#{};", c as u32);
            }
            c if (c as u32) < 0x20 => {}
            c => s.push(c),
        }
    }
    s
}

/// What a model description states besides the variables.
#[derive(Debug, Clone, PartialEq)]
pub struct Header<'a> {
    /// Model name.
    pub model_name: &'a str,
    /// Model identifier: the shared library's file name without `.so`.
    pub model_identifier: &'a str,
    /// One line of description.
    pub description: &'a str,
    /// [`token`].
    pub token: &'a str,
    /// Default stop time (s).
    pub stop_time: f64,
    /// Default communication step (s).
    pub step_size: f64,
    /// Default relative tolerance.
    pub tolerance: f64,
}

/// Shortest text that reads back to the same f64.
fn number(x: f64) -> String {
    format!("{x:?}")
}

/// The `modelDescription.xml` of an FMU with `header` and `variables`.
pub fn model_description(version: FmiVersion, header: &Header, variables: &[Variable]) -> String {
    let mut x = String::new();
    let h = header;
    let e = escape;
    let (fmi_version, token_attribute) = match version {
        FmiVersion::Fmi2 => ("2.0", "guid"),
        FmiVersion::Fmi3 => ("3.0", "instantiationToken"),
    };
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        r#"<fmiModelDescription fmiVersion="{fmi_version}" modelName="{}" description="{}" {token_attribute}="{}" generationTool="boomdyn {}" variableNamingConvention="structured"{}>"#,
        e(h.model_name),
        e(h.description),
        e(h.token),
        env!("CARGO_PKG_VERSION"),
        if version == FmiVersion::Fmi2 {
            r#" numberOfEventIndicators="0""#
        } else {
            ""
        }
    );
    match version {
        FmiVersion::Fmi2 => {
            let _ = writeln!(
                x,
                r#"  <CoSimulation modelIdentifier="{}" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true" canSerializeFMUstate="false" canNotUseMemoryManagementFunctions="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0"/>"#,
                e(h.model_identifier)
            );
        }
        FmiVersion::Fmi3 => {
            let _ = writeln!(
                x,
                r#"  <CoSimulation modelIdentifier="{}" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUState="true" canSerializeFMUState="false" hasEventMode="false" canReturnEarlyAfterIntermediateUpdate="false" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false"/>"#,
                e(h.model_identifier)
            );
        }
    }
    let _ = writeln!(x, "  <UnitDefinitions>");
    for (name, [kg, m, s, rad]) in UNITS {
        let mut base = String::new();
        for (symbol, exponent) in [("kg", kg), ("m", m), ("s", s), ("rad", rad)] {
            if exponent != 0 {
                let _ = write!(base, r#" {symbol}="{exponent}""#);
            }
        }
        let _ = writeln!(
            x,
            r#"    <Unit name="{}">
      <BaseUnit{base}/>
    </Unit>"#,
            e(name)
        );
    }
    let _ = writeln!(x, "  </UnitDefinitions>");
    let _ = writeln!(
        x,
        r#"  <LogCategories>
    <Category name="logStatusError" description="Invalid scenarios, refused calls and solver failures"/>
  </LogCategories>"#
    );
    let _ = writeln!(
        x,
        r#"  <DefaultExperiment startTime="0.0" stopTime="{}" stepSize="{}" tolerance="{}"/>"#,
        number(h.stop_time),
        number(h.step_size),
        number(h.tolerance)
    );
    let _ = writeln!(x, "  <ModelVariables>");
    for (vr, v) in variables.iter().enumerate() {
        let (causality, variability, initial) = match v.role {
            Role::Time => ("independent", "continuous", None),
            Role::Input(..) => ("input", "continuous", None),
            Role::Parameter(_) => ("parameter", "fixed", Some("exact")),
            Role::Output(_) => ("output", "continuous", Some("calculated")),
        };
        let initial = initial
            .map(|i| format!(r#" initial="{i}""#))
            .unwrap_or_default();
        let unit = v
            .unit
            .map(|u| format!(r#" unit="{}""#, e(u)))
            .unwrap_or_default();
        let start = v
            .start
            .map(|s| format!(r#" start="{}""#, number(s)))
            .unwrap_or_default();
        let common = format!(
            r#"name="{}" valueReference="{vr}" causality="{causality}" variability="{variability}"{initial} description="{}""#,
            e(&v.name),
            e(&v.description)
        );
        match version {
            FmiVersion::Fmi2 => {
                let _ = writeln!(
                    x,
                    r#"    <ScalarVariable {common}>
      <Real{unit}{start}/>
    </ScalarVariable>"#
                );
            }
            FmiVersion::Fmi3 => {
                let _ = writeln!(x, r#"    <Float64 {common}{unit}{start}/>"#);
            }
        }
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let outputs: Vec<usize> = (0..variables.len())
        .filter(|&i| matches!(variables[i].role, Role::Output(_)))
        .collect();
    let _ = writeln!(x, "  <ModelStructure>");
    match version {
        FmiVersion::Fmi2 => {
            // Indices count the ScalarVariables from 1.
            let _ = writeln!(x, "    <Outputs>");
            for &i in &outputs {
                let _ = writeln!(x, r#"      <Unknown index="{}"/>"#, i + 1);
            }
            let _ = writeln!(x, "    </Outputs>");
            let _ = writeln!(x, "    <InitialUnknowns>");
            for &i in &outputs {
                let _ = writeln!(x, r#"      <Unknown index="{}"/>"#, i + 1);
            }
            let _ = writeln!(x, "    </InitialUnknowns>");
        }
        FmiVersion::Fmi3 => {
            for &i in &outputs {
                let _ = writeln!(x, r#"    <Output valueReference="{i}"/>"#);
            }
            for &i in &outputs {
                let _ = writeln!(x, r#"    <InitialUnknown valueReference="{i}"/>"#);
            }
        }
    }
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escape_replaces_every_xml_special_character() {
        assert_eq!(
            escape(r#"a<b & "c" 'd'>"#),
            "a&lt;b &amp; &quot;c&quot; &apos;d&apos;&gt;"
        );
        assert_eq!(escape("line\nbreak"), "line&#10;break");
        // Control characters other than tab, newline and return are not XML 1.0: left out.
        assert_eq!(escape("bell\u{7}tab\t"), "belltab&#9;");
    }

    #[test]
    fn the_token_changes_with_the_scenario_and_has_the_guid_shape() {
        let a = token("name = \"a\"", &[]);
        let b = token("name = \"b\"", &[]);
        assert_ne!(a, b);
        assert_eq!(a.len(), 38);
        assert!(a.starts_with('{') && a.ends_with('}'));
        assert_eq!(a.matches('-').count(), 4);
    }
}
