//! Bad scenarios are refused before anything runs, with a message that names the field, the
//! value and what is allowed.

use boomdyn::study::{preset, Scenario};

/// The `hold` preset's TOML with `from` replaced by `to` (which must occur).
fn edited(from: &str, to: &str) -> String {
    let text = preset("hold").unwrap().to_commented_toml();
    assert!(text.contains(from), "{from:?} not in the preset text");
    text.replacen(from, to, 1)
}

/// Parse and prepare; the error message.
fn refusal(text: &str) -> String {
    match Scenario::from_toml(text, "test.toml").and_then(|s| s.validate("test.toml")) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

fn assert_refused(from: &str, to: &str, expected: &[&str]) {
    let message = refusal(&edited(from, to));
    for part in expected {
        assert!(message.contains(part), "message {message:?} lacks {part:?}");
    }
}

#[test]
fn the_preset_text_itself_is_accepted() {
    let s = Scenario::from_toml(&edited("", ""), "test.toml").unwrap();
    s.validate("test.toml").unwrap();
}

#[test]
fn missing_field_is_refused_naming_it() {
    assert_refused("length = 7.5", "", &["missing field `length`"]);
    assert_refused(
        "[time]\nt_end = 5.0",
        "[time]\n",
        &["missing field `t_end`"],
    );
}

#[test]
fn unknown_field_is_refused_naming_it() {
    assert_refused(
        "length = 7.5",
        "lenght = 7.5",
        &["unknown field `lenght`", "length"],
    );
    assert_refused(
        "[platform]",
        "[platform]\ncolor = 3",
        &["unknown field `color`"],
    );
}

#[test]
fn wrong_type_is_refused() {
    assert_refused(
        "length = 7.5",
        "length = \"long\"",
        &["invalid type", "line"],
    );
    assert_refused("modes = 2", "modes = -2", &["modes"]);
    assert_refused(
        "preload = \"hold\"",
        "preload = \"hodl\"",
        &["\"hodl\"", "a force in N or the string \"hold\""],
    );
    assert_refused(
        "formulation = \"paper\"",
        "formulation = \"fulll\"",
        &["fulll", "full", "paper", "rigid"],
    );
}

#[test]
fn non_positive_or_non_finite_boom_parameters_are_refused() {
    assert_refused(
        "length = 7.5",
        "length = -7.5",
        &["booms[1].length = -7.5", "expected a finite number > 0"],
    );
    assert_refused("mass = 550.0", "mass = 0.0", &["booms[2].mass = 0", "> 0"]);
    assert_refused(
        "bending_stiffness = 600000000.0",
        "bending_stiffness = nan",
        &["booms[1].bending_stiffness = NaN", "finite"],
    );
    assert_refused(
        "bending_stiffness = 500000000.0",
        "bending_stiffness = inf",
        &["booms[2].bending_stiffness = inf"],
    );
}

#[test]
fn attachment_outside_its_boom_is_refused() {
    assert_refused(
        "rod = { boom = 1, at = 1.8 }",
        "rod = { boom = 1, at = 9.0 }",
        &["cylinders[1].rod.at = 9 m", "outside boom 1", "7.5 m"],
    );
    assert_refused(
        "rod = { boom = 2, at = 0.9 }",
        "rod = { boom = 2, at = -0.1 }",
        &["cylinders[2].rod.at = -0.1 m", "boom 2"],
    );
    assert_refused(
        "rod = { boom = 2, at = 0.9 }",
        "rod = { boom = 3, at = 0.9 }",
        &["cylinders[2].rod.boom = 3", "from 1 to 2"],
    );
    assert_refused(
        "rod = { boom = 2, at = 0.9 }",
        "rod = { at = 0.9 }",
        &["cylinders[2].rod", "ground", "boom = k"],
    );
}

#[test]
fn cylinder_of_zero_length_is_refused() {
    // Both ends at the pivot O of boom 1.
    let text = edited(
        "base = { ground = [-0.9, -0.9] }",
        "base = { ground = [0.0, 0.0] }",
    )
    .replacen(
        "rod = { boom = 1, at = 1.8 }",
        "rod = { boom = 1, at = 0.0 }",
        1,
    );
    let message = refusal(&text);
    assert!(
        message.contains("cylinders[1]") && message.contains("length is 0 m"),
        "{message}"
    );
}

#[test]
fn bad_time_and_tolerances_are_refused() {
    assert_refused("t_end = 5.0", "t_end = 0.0", &["time.t_end = 0", "> 0"]);
    assert_refused("t_end = 5.0", "t_end = -1.0", &["time.t_end = -1"]);
    assert_refused(
        "dt_out = 0.0005",
        "dt_out = 10.0",
        &["time.dt_out = 10", "no longer than time.t_end"],
    );
    assert_refused("rtol = 1e-6", "rtol = 0.0", &["solver.rtol = 0", "> 0"]);
    assert_refused("atol = 1e-9", "atol = -1e-9", &["solver.atol = -1e-9"]);
}

#[test]
fn initial_state_of_the_wrong_size_is_refused() {
    assert_refused(
        "theta = [2.09, 0.52]",
        "theta = [2.09]",
        &["initial.theta has 1 entries", "expected 2"],
    );
    assert_refused(
        "# q = [[0.0, 0.0], [0.0, 0.0]]",
        "q = [[0.0, 0.0], [0.0]]",
        &["initial.q[2] has 1 entries", "expected 2"],
    );
}

/// The drive, manoeuvre and control sections are checked before anything runs, each error
/// naming its field.
#[test]
fn drive_and_manoeuvre_errors_name_their_field() {
    let base = boomdyn::study::preset("luffing")
        .unwrap()
        .to_commented_toml();
    let check = |edit: &dyn Fn(&str) -> String, expect: &[&str]| {
        let text = edit(&base);
        let e = match boomdyn::study::Scenario::from_toml(&text, "t") {
            Err(e) => e.to_string(),
            Ok(s) => s.validate("t").unwrap_err().to_string(),
        };
        for x in expect {
            assert!(e.contains(x), "expected {x:?} in: {e}");
        }
    };
    check(
        &|t| {
            t.replacen(
                "piston_area = 0.007853981633974483",
                "piston_area = -1.0",
                1,
            )
        },
        &["cylinders[1].drive.piston_area = -1", "> 0"],
    );
    check(
        &|t| {
            t.replacen(
                "bulk_modulus = 1000000000.0",
                "bulk_modulus = 1e9\nbulk_modulsu = 2.0",
                1,
            )
        },
        &["bulk_modulsu"],
    );
    check(
        &|t| {
            t.replacen(
                "piston_mass = 20.0",
                "piston_mass = 20.0\nstiffness = 1.0",
                1,
            )
        },
        &["cylinders[1].stiffness", "only for passive drives"],
    );
    check(
        &|t| {
            t.replacen("kind = \"hydraulic\"", "kind = \"passive\"", 1)
                .replacen("piston_area = 0.007853981633974483", "", 1)
        },
        &["[cylinders.drive]", "unknown field"],
    );
    check(
        &|t| t.replacen("duration = 6.0", "duration = 0.0", 1),
        &["manoeuvre.cylinders[1].segments[2].duration = 0"],
    );
    check(
        &|t| format!("{t}\n[control]\nshaper = \"zvd\"\nshaped_modes = 9\n"),
        &["control.shaped_modes = 9"],
    );
    check(
        &|t| {
            format!("{t}\n[control]\nshaper = \"zvd\"\n[control.active_damping]\nsignal = \"pressure\"\ngains = [1e-6]\nhighpass_time = 0.2\n")
        },
        &["control.active_damping.gains has 1 entries"],
    );
}

/// The scenario snippet of the README (trapezoidal profile, stroke drive, active damping) parses
/// and prepares: a reader can start from it.
#[test]
fn a_manoeuvre_with_an_s_curve_and_a_stroke_drive_prepares() {
    let mut s = boomdyn::study::preset("luffing").unwrap();
    s.cylinders[0].drive = boomdyn::model::Drive::Stroke {};
    let text = s.to_commented_toml().replacen(
        "profile = \"quintic\"",
        "profile = { trapezoidal = { acceleration_time = 0.25, jerk_time = 0.1 } }",
        2,
    );
    let text = format!(
        "{text}\n[control]\nshaper = \"ei\"\n[control.active_damping]\nsignal = \"strain\"\ngains = [0.0, 1e-7]\nhighpass_time = 0.3\n"
    );
    let parsed = boomdyn::study::Scenario::from_toml(&text, "t").unwrap();
    let plan = &parsed.manoeuvre.as_ref().unwrap().cylinders[0].segments[0];
    assert!(matches!(
        plan.profile,
        boomdyn::control::Profile::Trapezoidal { .. }
    ));
    // A short run is enough to see it set up: the shaper tuned, one hydraulic cylinder left.
    let mut short = parsed;
    short.time.t_end = 0.2;
    let outcome = boomdyn::study::run::run(&short, "t", &mut boomdyn::study::run::quiet).unwrap();
    assert!(outcome.shaper.is_some());
    let cylinders = &outcome.run.results.cylinders;
    assert!(cylinders[0].hydraulic.is_none() && cylinders[0].reference.is_some());
    assert!(
        cylinders[1].hydraulic.is_some(),
        "one hydraulic cylinder left"
    );
}

/// A mode count far beyond the limit (as `--modes` or a script may give it) is refused naming
/// the field before anything is sized by it: once it overflowed a capacity (a panic) or ran out
/// of memory (an abort).
#[test]
fn an_absurd_mode_count_is_refused_before_anything_is_allocated() {
    for modes in [65, 4_294_967_296, usize::MAX] {
        let mut s = preset("hold").unwrap();
        s.set_modes(modes);
        let e = s.validate("t").unwrap_err().to_string();
        assert!(
            e.contains("booms[1].modes") && e.contains("expected an integer from 0 to 64"),
            "{modes}: {e}"
        );
    }
    let mut s = preset("hold").unwrap();
    s.initial.q = vec![vec![1e-3, 0.0], vec![0.0, 0.0]];
    s.set_modes(3);
    assert_eq!(
        s.initial.q[0],
        [1e-3, 0.0, 0.0],
        "given values kept, zeros added"
    );
    s.validate("t").unwrap();
}

/// A sampling that passes the 1e8-sample bound but whose results would take tens of GB is
/// refused up front with the interval that would fit; one just inside the limit is taken.
#[test]
fn an_output_grid_beyond_the_memory_limit_is_refused_with_the_interval_that_fits() {
    let mut s = preset("hold").unwrap();
    s.time.t_end = 0.1;
    s.time.dt_out = 1e-9;
    let e = s.validate("t").unwrap_err().to_string();
    assert!(
        e.contains("time.dt_out = 1e-9: 100000001 samples of 21 channels"),
        "{e}"
    );
    assert!(e.contains("over the limit of 2 GiB"), "{e}");
    let fit: f64 = e
        .split("raise time.dt_out to ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .unwrap()
        .parse()
        .unwrap();
    // The interval named fits (the estimate is linear in the samples), a tenth of it not.
    s.time.dt_out = fit * 1.01;
    s.validate("t").unwrap();
    s.time.dt_out = fit / 10.0;
    assert!(s.validate("t").unwrap_err().to_string().contains("GiB"));
    // The channels counted are those of the run's CSV.
    let mut short = preset("hold").unwrap();
    short.time.t_end = 0.01;
    let outcome = boomdyn::study::run::run(&short, "t", &mut boomdyn::study::run::quiet).unwrap();
    assert_eq!(outcome.run.results.columns().len(), 21);
}

/// Inputs that parse but describe nothing physical are refused, naming the field (issue 19's
/// reproducers): an extra coordinate of a ground point, an angle of 1e300 rad, a 10 m modal
/// deflection on a 7.5 m boom, a NaN modal coordinate, and a mode count that would cut a
/// nonzero initial modal value.
#[test]
fn physically_meaningless_inputs_are_refused_naming_the_field() {
    assert_refused(
        "ground = [-0.9, -0.9]",
        "ground = [-0.9, -0.9, 0.0]",
        &["invalid length 3, expected exactly two numbers", "line"],
    );
    assert_refused(
        "theta = [2.09, 0.52]",
        "theta = [1e300, 0.52]",
        &["initial.theta[1] = 1e300", "within two turns"],
    );
    assert_refused(
        "theta = [2.09, 0.52]",
        "theta = [120.0, 0.52]",
        &["initial.theta[1] = 120", "|theta| <= 4 pi"],
    );
    // Two turns exactly is a pose.
    let ok = edited("theta = [2.09, 0.52]", "theta = [-12.566, 0.52]");
    Scenario::from_toml(&ok, "t")
        .unwrap()
        .validate("t")
        .unwrap();
    let with_q = |q: &str| edited("[initial]\n", &format!("[initial]\nq = {q}\n"));
    let m = refusal(&with_q("[[10.0, 0.0], [0.0, 0.0]]"));
    assert!(
        m.contains("initial.q[1]: a deflection of 10 m on boom 1 of 7.5 m")
            && m.contains("at most 10 %"),
        "{m}"
    );
    let m = refusal(&with_q("[[0.0, 0.0], [nan, 0.0]]"));
    assert!(
        m.contains("initial.q[2][1] = NaN: expected a finite number"),
        "{m}"
    );
    // A small deflection is accepted; `--modes 1` (set_modes) keeps a nonzero second value,
    // which validation then refuses instead of dropping it silently.
    let mut s = Scenario::from_toml(&with_q("[[1e-3, 2e-3], [0.0, 0.0]]"), "t").unwrap();
    s.validate("t").unwrap();
    s.set_modes(1);
    let m = s.validate("t").unwrap_err().to_string();
    assert!(m.contains("initial.q[1] has 2 entries: expected 1"), "{m}");
    let mut s = Scenario::from_toml(&with_q("[[1e-3, 0.0], [0.0, 0.0]]"), "t").unwrap();
    s.set_modes(1);
    s.validate("t").unwrap();
    assert_eq!(
        s.initial.q,
        vec![vec![1e-3], vec![0.0]],
        "zeros are cut, values kept"
    );
}

/// A parse error in a very long line quotes a window around the error, not the whole line.
#[test]
fn a_parse_error_in_a_long_line_is_quoted_short() {
    // The error far along a line, and at column ~70 of a line longer than the excerpt.
    for n in [3000, 60] {
        let long = format!("name = \"{}\" = 1", "x".repeat(n));
        let m = refusal(&edited("name = \"hold\"", &long));
        assert!(m.len() < 600, "{} characters: {m}", m.len());
        assert!(
            m.contains('…') && m.contains('^') && m.contains("line"),
            "{m}"
        );
        // The caret stays under the error: the second `=` of the line.
        let lines: Vec<Vec<char>> = m.lines().map(|l| l.chars().collect()).collect();
        let caret = lines.iter().find_map(|l| l.iter().position(|&c| c == '^'));
        let source = lines.iter().find(|l| l.contains(&'x')).unwrap();
        assert_eq!(caret.map(|i| source[i]), Some('='), "{m}");
    }
}

/// Inputs so large that the equations of motion fail at the initial state (the mass matrix is
/// no longer positive definite, the accelerations overflow) are refused before the run, naming
/// the field: the run used to record NaN accelerations and forces at t = 0. The same refusal
/// comes from `validate`, `run` and the stepping API.
#[test]
fn inputs_that_break_the_equations_at_the_initial_state_are_refused_naming_the_field() {
    use boomdyn::study::ScenarioError;
    let base = preset("hold").unwrap();
    type Edit = fn(&mut Scenario);
    let cases: [(Edit, &str, &str); 3] = [
        (
            |s| s.platform.mass = 1e300,
            "platform.mass = 1e300",
            "mass matrix is not positive definite",
        ),
        (|s| s.booms[1].mass = 1e300, "booms[2].mass = 1e300", ""),
        (
            |s| s.cylinders[0].piston_mass = 1e300,
            "cylinders[1].piston_mass = 1e300",
            "mass matrix is not positive definite",
        ),
    ];
    for (edit, field, reason) in cases {
        let mut s = base.clone();
        edit(&mut s);
        let e = s.validate("t").unwrap_err();
        assert!(matches!(e, ScenarioError::InitialState { .. }), "{e:?}");
        let m = e.to_string();
        assert!(
            m.contains(&format!(
                "the most extreme input, the likely cause, is {field}"
            )) && m.contains(reason)
                && m.contains("cannot be evaluated at the initial state"),
            "{m}"
        );
        let run = boomdyn::study::run::run(&s, "t", &mut boomdyn::study::run::quiet);
        assert!(matches!(run, Err(ScenarioError::InitialState { .. })));
        assert!(boomdyn::study::plant::Plant::new(&s, "t").is_err());
    }
    // A large platform that the equations still carry runs.
    let mut heavy = base.clone();
    heavy.platform.mass = 1e6;
    heavy.time.t_end = 0.01;
    heavy.validate("t").unwrap();
}
