//! The presets of model.md (`free`, `collapse`, `hold`) and their commented TOML form.

use super::scenario::{
    AttachmentSpec, CylinderSpec, InitialSpec, Preload, Scenario, ScenarioError, TimeSpec,
};
use crate::model::{Boom, Formulation, ModeFamily, Platform};
use crate::solve::SolverSettings;
use std::fmt::Write;

/// Names and one-line descriptions of the presets.
pub const PRESETS: [(&str, &str); 3] = [
    (
        "free",
        "the paper's arm without cylinders falling under gravity for 1 s: total energy must stay constant",
    ),
    (
        "collapse",
        "the paper's arm with f0 = 0: nothing holds it up; 1 s",
    ),
    (
        "hold",
        "the paper's arm with f0 holding the rigid arm at rest at the initial pose; the flexible booms vibrate about it; 5 s (default)",
    ),
];

/// The paper's arm (model.md, "Parameters of the paper") as a scenario with `preload`.
fn seed_scenario(name: &str, t_end: f64, preload: Option<Preload>) -> Scenario {
    let boom = |length, mass, bending_stiffness| Boom {
        length,
        mass,
        bending_stiffness,
        modes: 2,
        mode_family: ModeFamily::PinnedPinnedSine,
        damping_ratio: 0.0,
    };
    let cylinder = |base, rod, preload| CylinderSpec {
        base,
        rod,
        preload,
        stiffness: 0.03,
        damping: 0.05,
        piston_mass: 20.0,
        free_length: None,
        locked_stiffness: None,
    };
    let on = |boom, at| AttachmentSpec {
        ground: None,
        boom: Some(boom),
        at: Some(at),
    };
    let cylinders = match preload {
        None => Vec::new(),
        Some(p) => vec![
            cylinder(
                AttachmentSpec {
                    ground: Some([-0.9, -0.9]),
                    ..Default::default()
                },
                on(1, 1.8),
                p,
            ),
            cylinder(on(1, 7.5 - 1.8), on(2, 0.9), p),
        ],
    };
    Scenario {
        name: name.to_string(),
        description: PRESETS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, d)| d.to_string())
            .unwrap_or_default(),
        formulation: Formulation::Paper,
        gravity: 9.81,
        time: TimeSpec {
            t_end,
            dt_out: 5e-4,
        },
        solver: SolverSettings::default(),
        platform: Platform { mass: 150.0 },
        booms: vec![boom(7.5, 650.0, 6e8), boom(8.5, 550.0, 5e8)],
        cylinders,
        initial: InitialSpec {
            theta: vec![2.09, 0.52],
            dtheta: vec![0.0, 0.0],
            q: Vec::new(),
            dq: Vec::new(),
        },
    }
}

/// The preset called `name`.
pub fn preset(name: &str) -> Result<Scenario, ScenarioError> {
    match name {
        "free" => Ok(seed_scenario("free", 1.0, None)),
        "collapse" => Ok(seed_scenario("collapse", 1.0, Some(Preload::Force(0.0)))),
        "hold" => Ok(seed_scenario("hold", 5.0, Some(Preload::Hold))),
        other => Err(ScenarioError::UnknownPreset {
            name: other.to_string(),
            expected: PRESETS
                .iter()
                .map(|(n, _)| format!("\"{n}\""))
                .collect::<Vec<_>>()
                .join(", "),
        }),
    }
}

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
        let _ = writeln!(w, "method = \"{}\"   # \"auto\" (dop853 undamped, esdirk34 from 1 % damping, bdf from 10 % or rigid), \"bdf\", \"esdirk34\", \"tr-bdf2\" (stiff), \"dop853\", \"tsit45\" (explicit)", self.solver.method.name());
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
            let _ = writeln!(
                w,
                "stiffness = {}   # c (N/m), printed as \"k\" in the seed",
                num(c.stiffness)
            );
            let _ = writeln!(w, "damping = {}     # d (N s/m)", num(c.damping));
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
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn unknown_preset_lists_the_known_ones() {
        let e = preset("hodl").unwrap_err().to_string();
        assert!(
            e.contains("\"hodl\"") && e.contains("\"hold\"") && e.contains("\"free\""),
            "{e}"
        );
    }
}
