//! `boomdyn config`: a scenario as a complete TOML file with a comment on every field.

use crate::control::{ControlSettings, Manoeuvre};
use crate::study::scenario::{AttachmentSpec, Preload, Scenario};
use std::fmt::Write;

/// A float as TOML accepts it (always with a decimal point or an exponent).
fn num(x: f64) -> String {
    let s = format!("{x:?}");
    if s.contains(['.', 'e', 'E']) || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

fn list(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(", ")
    )
}

fn attachment(a: &AttachmentSpec) -> String {
    match (a.ground, a.boom, a.at) {
        (Some(g), _, _) => format!("{{ ground = {} }}", list(&g)),
        (None, Some(b), Some(x)) => format!("{{ boom = {b}, at = {} }}", num(x)),
        _ => "{ }".to_string(),
    }
}

impl Scenario {
    /// The scenario as a complete TOML file with a comment on every field, ready to copy and edit.
    pub fn to_commented_toml(&self) -> String {
        let mut s = String::new();
        let w = &mut s;
        let _ = writeln!(
            w,
            "# boomdyn scenario. SI units throughout: m, kg, s, N, rad."
        );
        let _ = writeln!(
            w,
            "# Every field below is required unless marked optional.\n"
        );
        let _ = writeln!(w, "name = {:?}", self.name);
        let _ = writeln!(w, "description = {:?}", self.description);
        let _ = writeln!(
            w,
            "# Equations of motion: \"full\" (exact Lagrange equations, recommended), \"paper\" (the seed's\n# simplification: inertia frozen at q = 0, gravity on the rigid part only), \"rigid\" (no modes)."
        );
        let _ = writeln!(w, "formulation = \"{}\"", self.formulation);
        let _ = writeln!(w, "# Gravitational acceleration along -Y (m/s^2).");
        let _ = writeln!(w, "gravity = {}\n", num(self.gravity));
        let _ = writeln!(w, "[time]");
        let _ = writeln!(w, "t_end = {}      # end time (s)", num(self.time.t_end));
        let _ = writeln!(
            w,
            "dt_out = {}   # output interval (s): samples by dense output, not forced steps\n",
            num(self.time.dt_out)
        );
        let _ = writeln!(w, "[solver]");
        let _ = writeln!(w, "method = \"{}\"   # \"auto\" (dop853 undamped, esdirk547 from 1 % damping, bdf from 10 % or rigid), \"bdf\", \"esdirk547\", \"esdirk34\", \"tr-bdf2\" (stiff), \"dop853\", \"tsit45\" (explicit)", self.solver.method.name());
        let _ = writeln!(
            w,
            "rtol = {}      # relative tolerance of the local error",
            num(self.solver.rtol)
        );
        let _ = writeln!(
            w,
            "atol = {}      # absolute tolerance, every state (rad, m, rad/s, m/s)",
            num(self.solver.atol)
        );
        let _ = writeln!(
            w,
            "max_steps = {}   # optional: stop with an error after this many steps\n",
            self.solver.max_steps
        );
        let _ = writeln!(w, "[platform]");
        let _ = writeln!(
            w,
            "mass = {}   # platform, people and tools at the tip of the last boom (kg)\n",
            num(self.platform.mass)
        );
        let _ = writeln!(
            w,
            "# Booms from the turret outwards; boom k+1 starts at the tip of boom k."
        );
        for b in &self.booms {
            let _ = writeln!(w, "[[booms]]");
            let _ = writeln!(
                w,
                "length = {}               # chord length l_k (m)",
                num(b.length)
            );
            let _ = writeln!(
                w,
                "mass = {}               # m_k (kg), uniform: rho_k = m_k / l_k",
                num(b.mass)
            );
            let _ = writeln!(
                w,
                "bending_stiffness = {}  # EI_k (N m^2)",
                num(b.bending_stiffness)
            );
            let _ = writeln!(
                w,
                "modes = {}                  # Ritz modes n_k (0 = rigid boom)",
                b.modes
            );
            let _ = writeln!(
                w,
                "mode_family = \"{}\"   # optional: phi_p = sin(p pi x / l)",
                b.mode_family.name()
            );
            let _ = writeln!(
                w,
                "damping_ratio = {}          # optional: structural damping ratio of every mode (0 in the paper)\n",
                num(b.damping_ratio)
            );
        }
        if self.cylinders.is_empty() {
            let _ = writeln!(
                w,
                "# No cylinders (the section is optional): add [[cylinders]] tables to hold the arm.\n"
            );
        } else {
            let _ = writeln!(
                w,
                "# Cylinders between two points: {{ ground = [x, y] }} (m, inertial frame) or"
            );
            let _ = writeln!(w, "# {{ boom = k, at = x }} (boom number from 1, abscissa along its chord in m; the point");
            let _ = writeln!(
                w,
                "# moves with the deflection). Force law (seed eq. 10, resisting signs):"
            );
            let _ = writeln!(w, "# F = f0 - c (y - y_free) - d dy/dt - m_y d2y/dt2, positive when pushing; Q = J^T F.");
        }
        for c in &self.cylinders {
            let _ = writeln!(w, "[[cylinders]]");
            let _ = writeln!(w, "base = {}", attachment(&c.base));
            let _ = writeln!(w, "rod = {}", attachment(&c.rod));
            let pre = match c.preload {
                Preload::Hold => "\"hold\"".to_string(),
                Preload::Force(f) => num(f),
            };
            let _ = writeln!(w, "preload = {pre}   # f0 (N), or \"hold\": the force that holds the rigid arm at the initial pose");
            if let Some(k) = c.stiffness {
                let _ = writeln!(
                    w,
                    "stiffness = {}   # c (N/m), printed as \"k\" in the seed; passive drives only",
                    num(k)
                );
            }
            if let Some(d) = c.damping {
                let _ = writeln!(
                    w,
                    "damping = {}     # d (N s/m); passive drives only",
                    num(d)
                );
            }
            let _ = writeln!(w, "piston_mass = {} # m_y (kg)", num(c.piston_mass));
            match c.free_length {
                Some(l) => {
                    let _ = writeln!(w, "free_length = {}   # optional: y_free (m); the initial length when omitted", num(l));
                }
                None => {
                    let _ = writeln!(w, "# free_length = 2.0   # optional: y_free (m); the initial length when omitted");
                }
            }
            let locked = c
                .locked_stiffness
                .unwrap_or(crate::model::DEFAULT_LOCKED_STIFFNESS);
            let _ = writeln!(
                w,
                "{}locked_stiffness = {}   # optional: oil-column stiffness (N/m) when the valve is closed, for `modes --cylinders locked`",
                if c.locked_stiffness.is_some() { "" } else { "# " },
                num(locked)
            );
            if !c.drive.is_passive() {
                let _ = writeln!(w, "# Drive: \"stroke\" (ideal servo on the reference) or \"hydraulic\" (valve-controlled");
                let _ = writeln!(w, "# differential cylinder; areas m^2, lengths m, volumes m^3, pressures Pa, flows m^3/s,");
                let _ = writeln!(w, "# gains 1/m and s/m; see README \"Hydraulic drives\" for each field and its typical value).");
                let _ = writeln!(w, "[cylinders.drive]");
                let _ = write!(w, "{}", toml::to_string(&c.drive).unwrap_or_default());
            }
            let _ = writeln!(w);
        }
        let _ = writeln!(w, "[initial]");
        let _ = writeln!(
            w,
            "theta = {}    # absolute chord angles theta_k from +X (rad)",
            list(&self.initial.theta)
        );
        let _ = writeln!(
            w,
            "dtheta = {}   # angular velocities (rad/s)",
            list(&self.initial.dtheta)
        );
        for (name, what, v) in [
            ("q", "modal coordinates (m)", &self.initial.q),
            ("dq", "modal velocities (m/s)", &self.initial.dq),
        ] {
            if v.is_empty() {
                let _ = writeln!(w, "# {name} = [[0.0, 0.0], [0.0, 0.0]]   # optional: {what}, one list per boom; zeros when omitted");
            } else {
                let rows: Vec<String> = v.iter().map(|r| list(r)).collect();
                let _ = writeln!(
                    w,
                    "{name} = [{}]   # optional: {what}, one list per boom",
                    rows.join(", ")
                );
            }
        }
        if self.initial.at_equilibrium {
            let _ = writeln!(w, "at_equilibrium = true   # optional: start at rest in each formulation's static deflection");
        }
        #[derive(serde::Serialize)]
        struct Section<'a> {
            #[serde(skip_serializing_if = "Option::is_none")]
            manoeuvre: Option<&'a Manoeuvre>,
            #[serde(skip_serializing_if = "Option::is_none")]
            control: Option<&'a ControlSettings>,
        }
        if let Some(m) = &self.manoeuvre {
            let _ = writeln!(w, "\n# Manoeuvre: per cylinder, segments in sequence from t = 0: {{ duration = s }} holds,");
            let _ = writeln!(w, "# {{ duration = s, stroke = m }} changes the length, {{ duration = s, angle = rad }} the joint angle");
            let _ = writeln!(
                w,
                "# (outer body minus inner, counterclockwise), profile = \"quintic\" or"
            );
            let _ = writeln!(w, "# {{ trapezoidal = {{ acceleration_time = 0.25, jerk_time = 0.1 }} }} (fractions of the duration).");
            let _ = writeln!(
                w,
                "# stop_time (optional, s): emergency stop, valves closed abruptly."
            );
            let section = Section {
                manoeuvre: Some(m),
                control: None,
            };
            let _ = write!(w, "{}", toml::to_string(&section).unwrap_or_default());
        }
        if self.control != ControlSettings::default() {
            let _ = writeln!(w, "\n# Vibration control: shaper = \"none\", \"zv\", \"zvd\" or \"ei\" (tuned at the final pose),");
            let _ = writeln!(w, "# shaped_modes = lowest modes cancelled; active_damping = {{ signal = \"pressure\" | \"strain\",");
            let _ = writeln!(w, "# gains = [per cylinder], highpass_time = s }}.");
            let section = Section {
                manoeuvre: None,
                control: Some(&self.control),
            };
            let _ = write!(w, "{}", toml::to_string(&section).unwrap_or_default());
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use crate::study::presets::{preset, PRESETS};
    use crate::study::scenario::Scenario;

    #[test]
    fn every_preset_prints_as_toml_that_parses_back_to_itself() {
        for (name, _) in PRESETS {
            let scenario = preset(name).unwrap();
            let text = scenario.to_commented_toml();
            let parsed =
                Scenario::from_toml(&text, name).unwrap_or_else(|e| panic!("{name}: {e}\n{text}"));
            assert_eq!(parsed, scenario, "{name}");
            scenario.prepare(name).unwrap();
        }
    }
}
