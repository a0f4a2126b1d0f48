//! The `boomdyn` binary end to end: files written, messages, exit codes.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn boomdyn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_boomdyn"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("boomdyn-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn csv_header_and_rows(path: &Path) -> (Vec<String>, usize) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    (header, lines.count())
}

#[test]
fn compare_writes_both_runs_the_summary_and_the_four_figures() {
    let out = scratch("compare");
    let o = boomdyn(&["compare", "--t-end", "0.5", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (header, rows) = csv_header_and_rows(&out.join("flexible.csv"));
    let expected = "t,theta1,theta2,q1_1,q1_2,q2_1,q2_2,dtheta1,dtheta2,dq1_1,dq1_2,dq2_1,dq2_2,px,py,ax,ay,y1,f1,y2,f2";
    assert_eq!(header.join(","), expected);
    assert_eq!(rows, 1001, "t = 0 .. 0.5 s every 0.5 ms");
    let (header, rows) = csv_header_and_rows(&out.join("rigid.csv"));
    assert_eq!(
        header.join(","),
        "t,theta1,theta2,dtheta1,dtheta2,px,py,ax,ay,y1,f1,y2,f2"
    );
    assert_eq!(rows, 1001);
    for fig in ["fig3_theta2", "fig4_px", "fig5_q11", "fig6_dtheta2"] {
        for ext in ["png", "svg"] {
            let size = std::fs::metadata(out.join(format!("{fig}.{ext}")))
                .unwrap()
                .len();
            assert!(size > 10_000, "{fig}.{ext} has {size} bytes");
        }
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["scenario"]["name"], "hold");
    assert_eq!(summary["flexible"]["formulation"], "paper");
    assert!(summary["flexible"]["statistics"]["steps"].as_u64().unwrap() > 100);
    assert!(summary["wall_time_s"].as_f64().unwrap() > 0.0);
    let d = &summary["deviations"];
    for key in ["max_theta2", "max_px", "max_py", "max_q1_1"] {
        let v = d[key].as_f64().unwrap();
        assert!(v > 0.0 && v < 0.1, "{key} = {v}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn run_writes_timeseries_and_summary_with_overrides() {
    let out = scratch("run");
    let o = boomdyn(&[
        "run",
        "--preset",
        "collapse",
        "--formulation",
        "full",
        "--modes",
        "3",
        "--t-end",
        "0.2",
        "--dt-out",
        "0.01",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (header, rows) = csv_header_and_rows(&out.join("timeseries.csv"));
    assert_eq!(rows, 21);
    assert!(header.contains(&"q2_3".to_string()) && header.contains(&"dq2_3".to_string()));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["run"]["formulation"], "full");
    assert_eq!(summary["scenario"]["booms"][0]["modes"], 3);
    let _ = std::fs::remove_dir_all(&out);
}

/// `run` writes loads.csv (a column per section and quantity, named with boom, abscissa and
/// unit, one row per sample), puts the checks and the load envelope into summary.json and prints
/// the checks; a failed check leaves the exit status 0 unless `--strict`, which still writes
/// every output; `--no-loads` leaves loads.csv out.
#[test]
fn run_writes_the_loads_and_reports_the_checks_and_strict_fails_on_a_failed_check() {
    let out = scratch("loads");
    let args = |strict: bool| {
        let mut a = vec![
            "run",
            "--preset",
            "luffing",
            "--t-end",
            "7.5",
            "--no-report",
            "--out",
            out.to_str().unwrap(),
        ];
        if strict {
            a.push("--strict");
        }
        boomdyn(&a)
    };
    let o = args(false);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("platform_speed_horizontal"), "{e}");
    assert!(e.contains("FAILED") && e.contains("passed"), "{e}");
    assert!(e.contains("boom 1: max |M|"), "{e}");
    let (header, rows) = csv_header_and_rows(&out.join("loads.csv"));
    let timeseries = csv_header_and_rows(&out.join("timeseries.csv")).1;
    assert_eq!(rows, timeseries, "one row per sample");
    assert_eq!(header[0], "t [s]");
    for name in [
        "b1@0.0000m:N [N]",
        "b1@1.8000m:M [N*m]",
        "b1@5.7000m:V [N]",
        "b2@0.9000m:EIv'' [N*m]",
        "b2@8.5000m:M [N*m]",
        "joint1:Fx [N]",
        "joint2:M [N*m]",
        "chassis:M_O [N*m]",
    ] {
        assert!(header.iter().any(|h| h == name), "{name} not in {header:?}");
    }
    // 21 sections per boom plus the attachments 1.8 and 5.7 m (boom 1) and 0.9 m (boom 2), four
    // quantities each; three per joint, three for the chassis, and the time.
    assert_eq!(header.len(), 1 + 4 * (2 * 21 + 3) + 3 * 2 + 3);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let checks = summary["checks"].as_array().unwrap();
    assert_eq!(checks.len(), 6);
    let horizontal = &checks[1];
    assert_eq!(horizontal["name"], "platform_speed_horizontal");
    assert_eq!(horizontal["passed"], false);
    assert_eq!(horizontal["limit"], 0.7);
    assert_eq!(horizontal["unit"], "m/s");
    assert_eq!(summary["loads"]["booms"][0]["moment_abscissa_m"], 5.7);
    assert!(summary["stability"].is_null());
    std::fs::remove_file(out.join("loads.csv")).unwrap();
    let o = args(true);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("--strict: 1 design check(s) failed: platform_speed_horizontal"),
        "{e}"
    );
    assert!(out.join("loads.csv").exists(), "written before the error");
    // --no-loads: no loads.csv, the checks all the same.
    let _ = std::fs::remove_dir_all(&out);
    let o = boomdyn(&[
        "run",
        "--preset",
        "luffing",
        "--t-end",
        "1",
        "--no-report",
        "--no-loads",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!out.join("loads.csv").exists());
    assert!(out.join("timeseries.csv").exists() && stderr(&o).contains("design check"));
    let _ = std::fs::remove_dir_all(&out);
}

/// `eval --damping-ratio` adds the modal damping force -2 zeta sqrt(k_p m_p) q_p' and nothing
/// else: against the undamped evaluation at the same state, each mode's force differs by that,
/// with k_p = EI (p pi / l)^4 l / 2 and m_p = m / 2 of a sine mode written out here, and the
/// angles' forces and the mass matrix are unchanged.
#[test]
fn eval_applies_the_damping_ratio_to_the_modal_forces() {
    let state = "2.0,0.5,1e-3,-2e-4,5e-4,1e-4,0.3,-0.2,0.7,-1.1,0.4,0.9";
    let eval = |extra: &[&str]| -> serde_json::Value {
        let mut args = vec!["eval", "--preset", "hold", "--state", state];
        args.extend_from_slice(extra);
        let o = boomdyn(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let zeta = 0.02;
    let plain = eval(&[]);
    let damped = eval(&["--damping-ratio", "0.02"]);
    assert_eq!(plain["mass_matrix"], damped["mass_matrix"]);
    let force = |v: &serde_json::Value, i: usize| v["force"][i].as_f64().unwrap();
    let rates: Vec<f64> = state
        .split(',')
        .skip(6)
        .map(|x| x.parse().unwrap())
        .collect();
    for i in 0..2 {
        assert_eq!(force(&plain, i), force(&damped, i), "angle {i}");
    }
    let booms = plain["arm"]["booms"].as_array().unwrap();
    for (k, boom) in booms.iter().enumerate() {
        let l = boom["length"].as_f64().unwrap();
        let m = boom["mass"].as_f64().unwrap();
        let ei = boom["bending_stiffness"].as_f64().unwrap();
        for p in 1..=2 {
            let i = 2 + 2 * k + (p - 1);
            let stiffness = ei * (p as f64 * std::f64::consts::PI / l).powi(4) * l / 2.0;
            let expected = -2.0 * zeta * (stiffness * m / 2.0).sqrt() * rates[i];
            let got = force(&damped, i) - force(&plain, i);
            // boomdyn integrates the modal mass and stiffness (sin^2 integrands) by Gauss
            // quadrature, far past 1e-9 relative at its rule's order; a wrong factor (2, pi,
            // a missing square root) would be off by far more.
            assert!(
                (got - expected).abs() <= 1e-9 * expected.abs(),
                "boom {k} mode {p}: {got} against {expected}"
            );
        }
    }
}

/// Print `preset` with `boomdyn config`, replace the line starting with `key` by `line`, save
/// it as `name`.toml in a scratch folder and run it into `out`.
fn run_edited(preset: &str, key: &str, line: &str, name: &str, out: &Path) -> Output {
    let dir = scratch(&format!("{name}-in"));
    std::fs::create_dir_all(&dir).unwrap();
    let config = boomdyn(&["config", "--preset", preset]);
    let text = String::from_utf8(config.stdout).unwrap();
    assert!(
        text.lines().any(|l| l.starts_with(key)),
        "{key} not in the preset"
    );
    let text: Vec<&str> = text
        .lines()
        .map(|l| if l.starts_with(key) { line } else { l })
        .collect();
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(&file, text.join("\n")).unwrap();
    let o = boomdyn(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let _ = std::fs::remove_dir_all(&dir);
    o
}

#[test]
fn a_bad_scenario_is_refused_and_nothing_is_written() {
    let out = scratch("bad");
    let o = run_edited("hold", "mass = 650.0", "mass = -650.0", "bad", &out);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("booms[1].mass = -650") && e.contains("> 0"),
        "{e}"
    );
    assert!(
        !out.exists(),
        "nothing may be written for a refused scenario"
    );
    let o = boomdyn(&["run", "--preset", "nope"]);
    assert!(stderr(&o).contains("unknown preset \"nope\""));
}

/// A scenario refused in its set-up (here a cylinder whose closed length exceeds its length at
/// the pose) makes no output folder in the commands that run it (`modes` analyses the arm with
/// its cylinders locked and does not set the drives up), and an existing folder with a killed
/// run's temporary file gets it removed by the next run.
#[test]
fn every_writing_command_refuses_before_making_its_folder_and_cleans_up_after_killed_runs() {
    let dir = scratch("refusals");
    std::fs::create_dir_all(&dir).unwrap();
    let config = boomdyn(&["config", "--preset", "luffing"]);
    let text = String::from_utf8(config.stdout).unwrap();
    assert!(text.contains("closed_length = 2.0"));
    let file = dir.join("bad.toml");
    std::fs::write(
        &file,
        text.replacen("closed_length = 2.0", "closed_length = 10.0", 1),
    )
    .unwrap();
    for command in ["run", "compare", "control"] {
        let out = dir.join(format!("out-{command}"));
        let o = boomdyn(&[
            command,
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(!o.status.success(), "{command}");
        assert!(
            stderr(&o).contains("closed_length"),
            "{command}: {}",
            stderr(&o)
        );
        assert!(
            !out.exists(),
            "{command} made its folder for a refused scenario"
        );
    }
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let stale = out.join(".timeseries.csv.999999999.AbC123.boomdyn.tmp");
    std::fs::write(&stale, "partial").unwrap();
    let o = boomdyn(&[
        "run",
        "--preset",
        "hold",
        "--t-end",
        "0.01",
        "--out",
        out.to_str().unwrap(),
        "--no-report",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stale.exists(), "a killed run's temporary file is removed");
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_solver_failure_reports_the_time_reached_and_keeps_the_samples() {
    let out = scratch("fail");
    let o = run_edited("collapse", "max_steps", "max_steps = 300", "short", &out);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("maximum of 300 steps at t = "), "{e}");
    let (_, rows) = csv_header_and_rows(&out.join("timeseries.csv"));
    assert!(rows > 1 && rows < 2001, "{rows} samples kept");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let failure = summary["run"]["failure"].as_str().unwrap();
    assert!(failure.contains("300 steps"), "{failure}");
    let steps = summary["run"]["statistics"]["steps"].as_u64().unwrap();
    // The budget counts attempted steps; the accepted ones are reported.
    assert!(
        (100..=300).contains(&steps),
        "the work before the failure is reported: {steps} steps"
    );
    // The report animates the samples kept and says why they end.
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(
        page.contains("run stopped at t = "),
        "the warning in the report"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn run_writes_the_report_unless_told_not_to_and_the_gif_on_request() {
    let out = scratch("report");
    let gif = out.join("arm.gif");
    let o = boomdyn(&[
        "run",
        "--t-end",
        "0.3",
        "--out",
        out.to_str().unwrap(),
        "--gif",
        gif.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(page.starts_with("<!DOCTYPE html>") && page.trim_end().ends_with("</html>"));
    assert!(std::fs::read(&gif).unwrap().starts_with(b"GIF89a"));
    assert!(stderr(&o).contains("report.html"), "{}", stderr(&o));

    let quiet = scratch("no-report");
    let o = boomdyn(&[
        "run",
        "--t-end",
        "0.3",
        "--out",
        quiet.to_str().unwrap(),
        "--no-report",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(quiet.join("timeseries.csv").exists());
    assert!(!quiet.join("report.html").exists());

    // A GIF that cannot be written is an error naming it; the other outputs are kept.
    let lost = scratch("gif-nowhere");
    let nowhere = lost.join("missing").join("arm.gif");
    let o = boomdyn(&[
        "compare",
        "--t-end",
        "0.2",
        "--out",
        lost.to_str().unwrap(),
        "--gif",
        nowhere.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("arm.gif"), "{}", stderr(&o));
    for kept in ["flexible.csv", "rigid.csv", "summary.json", "report.html"] {
        assert!(lost.join(kept).exists(), "{kept} is kept");
    }
    for dir in [out, quiet, lost] {
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn presets_and_config_print_every_preset() {
    let o = boomdyn(&["presets"]);
    let text = String::from_utf8(o.stdout).unwrap();
    for name in ["free", "collapse", "hold"] {
        assert!(text.lines().any(|l| l.starts_with(name)), "{text}");
        let c = boomdyn(&["config", "--preset", name]);
        assert!(c.status.success());
        let toml = String::from_utf8(c.stdout).unwrap();
        assert!(toml.contains(&format!("name = \"{name}\"")) && toml.contains("[[booms]]"));
    }
}

#[test]
fn modes_prints_the_table_and_writes_csv_json_and_the_mode_shapes() {
    let out = scratch("modes");
    let o = boomdyn(&[
        "modes",
        "--formulation",
        "full",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8(o.stdout).unwrap();
    assert!(
        table.contains("frequency Hz") && table.contains("q1_1"),
        "{table}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("modes.json")).unwrap()).unwrap();
    let modes = json["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 6);
    let f: Vec<f64> = modes
        .iter()
        .map(|m| m["frequency_hz"].as_f64().unwrap())
        .collect();
    assert!(f.windows(2).all(|w| w[0] <= w[1]), "sorted: {f:?}");
    let (_, rows) = csv_header_and_rows(&out.join("modes.csv"));
    assert_eq!(rows, 6);
    for ext in ["png", "svg"] {
        assert!(
            std::fs::metadata(out.join(format!("mode_shapes.{ext}")))
                .unwrap()
                .len()
                > 10_000
        );
    }
    // The page embeds the mode-shape figure and animates the modes of the table.
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(
        page.contains("<figure class=\"plot\"><svg"),
        "the figure inline"
    );
    assert!(
        page.contains(&format!("mode 1: {:.3} Hz", f[0])),
        "the first mode labelled"
    );
    let o = boomdyn(&["modes", "--pose", "2.0", "--out", out.to_str().unwrap()]);
    assert!(
        stderr(&o).contains("--pose has 1 angles: expected 2"),
        "{}",
        stderr(&o)
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn map_writes_a_frequency_grid_and_its_heat_maps() {
    let out = scratch("map");
    let o = boomdyn(&["map", "--grid", "4", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (header, rows) = csv_header_and_rows(&out.join("frequency_map.csv"));
    assert_eq!(header.join(","), "theta1,theta2,f1_hz,f2_hz");
    assert_eq!(rows, 16);
    assert!(
        std::fs::metadata(out.join("frequency_map.png"))
            .unwrap()
            .len()
            > 10_000
    );
    let o = boomdyn(&["map", "--theta1", "2:1", "--out", out.to_str().unwrap()]);
    assert!(stderr(&o).contains("lower < upper"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn convergence_tabulates_each_mode_count() {
    let out = scratch("convergence");
    let o = boomdyn(&[
        "convergence",
        "--modes",
        "1,2,3",
        "--t-end",
        "0.2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (header, rows) = csv_header_and_rows(&out.join("convergence.csv"));
    assert_eq!(header[0], "modes");
    assert_eq!(rows, 3);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("convergence.json")).unwrap())
            .unwrap();
    let f1: Vec<f64> = json
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["frequencies_hz"][0].as_f64().unwrap())
        .collect();
    assert!(f1[0] >= f1[1] && f1[1] >= f1[2], "Rayleigh-Ritz: {f1:?}");
    assert!(
        std::fs::metadata(out.join("convergence.png"))
            .unwrap()
            .len()
            > 10_000
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn sweep_runs_every_case_records_failures_and_resumes() {
    let dir = scratch("sweep-in");
    let out = scratch("sweep-out");
    std::fs::create_dir_all(&dir).unwrap();
    let config = boomdyn(&["config", "--preset", "hold"]);
    let text = String::from_utf8(config.stdout)
        .unwrap()
        .replacen("t_end = 5.0", "t_end = 0.1", 1)
        .replacen("dt_out = 0.0005", "dt_out = 0.01", 1);
    std::fs::write(dir.join("short.toml"), text).unwrap();
    // The second mass is negative: that case fails and is recorded, the others run.
    let sweep = "sampling = \"grid\"\nbase = { file = \"short.toml\" }\n\
        [[parameters]]\nfield = \"platform.mass\"\nvalues = [150.0, -1.0]\n\
        [[parameters]]\nfield = \"initial.theta[2]\"\nvalues = [0.5, 0.6]\n";
    std::fs::write(dir.join("sweep.toml"), sweep).unwrap();
    let file = dir.join("sweep.toml");
    let o = boomdyn(&[
        "sweep",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("4 cases run now (0 done before)"),
        "{}",
        stderr(&o)
    );
    let table = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let rows: Vec<&str> = table.lines().collect();
    assert_eq!(rows.len(), 5);
    assert!(rows[0].starts_with("case,platform.mass,initial.theta[2],t_reached_s"));
    assert!(
        rows[3].contains("platform.mass = -1") && rows[4].contains("platform.mass = -1"),
        "{table}"
    );
    assert!(
        rows[1].ends_with(','),
        "successful cases have no error: {}",
        rows[1]
    );
    // Interrupted after two cases: the journal keeps them and a torn third line.
    let journal = out.join("sweep.journal.csv");
    let text = std::fs::read_to_string(&journal).unwrap();
    let kept: Vec<&str> = text.lines().take(4).collect();
    std::fs::write(&journal, format!("{}\n3,150,0.6,0.1,0.00", kept.join("\n"))).unwrap();
    let o = boomdyn(&[
        "sweep",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        stderr(&o).contains("2 cases run now (2 done before)"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read_to_string(out.join("sweep.csv"))
            .unwrap()
            .lines()
            .count(),
        5
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&out);
}

/// A Latin-hypercube study in three shards, merged: the table of one unsharded run (every
/// shard regenerates the same design from the seed), wall times aside; an incomplete set of
/// shards is refused naming the missing cases.
#[test]
fn three_shards_merged_equal_the_unsharded_sweep() {
    let dir = scratch("shard-in");
    std::fs::create_dir_all(&dir).unwrap();
    let sweep =
        "sampling = \"latin-hypercube\"\ncount = 7\nseed = 11\nbase = { preset = \"hold\" }\n\
        [[parameters]]\nfield = \"platform.mass\"\nrange = [100.0, 300.0]\n\
        [[parameters]]\nfield = \"time.t_end\"\nrange = [0.02, 0.05]\n";
    let file = dir.join("sweep.toml");
    std::fs::write(&file, sweep).unwrap();
    let file = file.to_str().unwrap();
    let run = |extra: &[&str], out: &Path| {
        let mut args = vec!["sweep", file, "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        let o = boomdyn(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    let whole = dir.join("whole");
    run(&[], &whole);
    let shards: Vec<PathBuf> = (1..=3).map(|i| dir.join(format!("shard{i}"))).collect();
    for (i, out) in shards.iter().enumerate() {
        run(&["--shard", &format!("{}/3", i + 1)], out);
    }
    let merged = dir.join("merged");
    let mut args = vec!["sweep", "merge"];
    args.extend(shards.iter().map(|p| p.to_str().unwrap()));
    args.extend(["--out", merged.to_str().unwrap()]);
    let o = boomdyn(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("7 cases from 3 shards"),
        "{}",
        stderr(&o)
    );
    let table = |p: &Path| -> Vec<Vec<String>> {
        let mut reader = csv::Reader::from_path(p.join("sweep.csv")).unwrap();
        let wall = reader
            .headers()
            .unwrap()
            .iter()
            .position(|h| h == "wall_time_s")
            .unwrap();
        reader
            .records()
            .map(|r| {
                let mut cells: Vec<String> = r.unwrap().iter().map(str::to_string).collect();
                cells.remove(wall);
                cells
            })
            .collect()
    };
    let expected = table(&whole);
    assert_eq!(expected.len(), 7);
    assert_eq!(table(&merged), expected);
    assert_eq!(
        table(&shards[1]),
        vec![expected[1].clone(), expected[4].clone()],
        "shard 2/3 runs cases 2 and 5"
    );
    let o = boomdyn(&[
        "sweep",
        "merge",
        shards[0].to_str().unwrap(),
        shards[2].to_str().unwrap(),
        "--out",
        dir.join("incomplete").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("2 of 7 cases are missing: 2, 5 (shards 2/3 not given)"),
        "{}",
        stderr(&o)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A hydraulic manoeuvre end to end: `run` writes the drive columns and the metrics,
/// `control` writes its table, CSV, JSON and figure with one row per variant.
#[test]
fn manoeuvres_run_and_the_control_study_writes_its_outputs() {
    let out = scratch("luffing");
    let o = boomdyn(&["run", "--preset", "unfold", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (header, rows) = csv_header_and_rows(&out.join("timeseries.csv"));
    for column in ["ax", "ay", "yref2", "pa2", "pb2", "spool2"] {
        assert!(header.iter().any(|h| h == column), "{column} in {header:?}");
    }
    assert_eq!(rows, 5751, "t = 0 .. 11.5 s every 2 ms");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let m = &summary["metrics"];
    assert_eq!(m["motion_end_s"], 5.5);
    assert!(m["residual_peak_acceleration_m_s2"].as_f64().unwrap() > 0.0);
    assert_eq!(m["cylinders"].as_array().unwrap().len(), 2);
    assert_eq!(summary["ideal"]["formulation"], "rigid");

    let out = scratch("control");
    let o = boomdyn(&[
        "control",
        "--preset",
        "unfold",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    let variants = [
        "uncontrolled",
        "zv",
        "zvd",
        "ei",
        "active damping",
        "static compensation",
        "static compensation + ei",
        "dynamic compensation",
        "dynamic compensation + ei",
    ];
    for variant in variants {
        assert!(table.contains(variant), "{variant} in:\n{table}");
    }
    let (header, rows) = csv_header_and_rows(&out.join("control.csv"));
    assert_eq!(header[0], "variant");
    assert_eq!(rows, 9);
    assert!(header.iter().any(|h| h == "platform_path_error_final_m"));
    for ext in ["png", "svg"] {
        let size = std::fs::metadata(out.join(format!("control_platform.{ext}")))
            .unwrap()
            .len();
        assert!(size > 10_000, "control_platform.{ext} has {size} bytes");
    }
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    for variant in variants {
        assert!(
            page.contains(&format!("\"title\":\"{variant}\"")),
            "panel {variant}"
        );
    }
    let o = boomdyn(&[
        "control",
        "--preset",
        "hold",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("no manoeuvre"), "{}", stderr(&o));
}

/// The case arguments are declared once and shared: convergence takes the solver overrides,
/// eval the formulation and the damping ratio, and every one lands in the scenario as run.
#[test]
fn the_shared_case_arguments_reach_every_command() {
    let out = scratch("shared-arguments");
    let o = boomdyn(&[
        "convergence",
        "--modes",
        "1,2",
        "--t-end",
        "0.1",
        "--method",
        "dop853",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("convergence.json")).unwrap())
            .unwrap();
    assert_eq!(rows.as_array().unwrap().len(), 2);
    let o = boomdyn(&["eval", "--formulation", "full", "--damping-ratio", "0.02"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let eval: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(eval["formulation"], "full");
    assert_eq!(eval["arm"]["booms"][1]["damping_ratio"], 0.02);
    let o = boomdyn(&[
        "compare",
        "--formulation",
        "rigid",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("compare needs a flexible formulation"),
        "{}",
        stderr(&o)
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// `boomdyn fmu` with `BOOMDYN_FMU_LIBRARY` set to `library`.
fn fmu(library: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_boomdyn"))
        .arg("fmu")
        .args(args)
        .env("BOOMDYN_FMU_LIBRARY", library)
        .output()
        .expect("the binary runs")
}

/// The FMU is the standard zip: the description, the library under the model identifier in
/// the platform folder of the FMI version, and the scenario; without the library nothing is
/// written. (The library here is a stand-in: the fmpy tests load the real one.)
#[test]
fn fmu_packs_the_description_the_library_and_the_scenario() {
    let out = scratch("fmu");
    std::fs::create_dir_all(&out).unwrap();
    let library = out.join("libstand_in.so");
    std::fs::write(&library, b"a stand-in for the shared library").unwrap();
    for (version, folder) in [("2", "binaries/linux64"), ("3", "binaries/x86_64-linux")] {
        let path = out.join(format!("luffing{version}.fmu"));
        let o = fmu(
            &library,
            &[
                "--preset",
                "luffing",
                "--fmi",
                version,
                "--out",
                path.to_str().unwrap(),
            ],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        let mut archive = zip::ZipArchive::new(std::fs::File::open(&path).unwrap()).unwrap();
        let names: Vec<String> = (0..archive.len())
            .map(|i| archive.by_index(i).unwrap().name().unwrap().to_string())
            .collect();
        let so = format!("{folder}/boomdyn_luffing.so");
        assert_eq!(
            names,
            [
                "modelDescription.xml",
                so.as_str(),
                "resources/scenario.toml"
            ]
        );
        let read = |archive: &mut zip::ZipArchive<std::fs::File>, name: &str| {
            let mut bytes = Vec::new();
            std::io::Read::read_to_end(&mut archive.by_name(name).unwrap(), &mut bytes).unwrap();
            bytes
        };
        assert_eq!(
            read(&mut archive, &so),
            b"a stand-in for the shared library"
        );
        let xml = String::from_utf8(read(&mut archive, "modelDescription.xml")).unwrap();
        assert!(
            xml.contains(&format!(r#"fmiVersion="{version}.0""#)),
            "{xml}"
        );
        for name in [
            "cylinder[1].valve_command",
            "cylinder[2].position_gain",
            "boom[2].q[2]",
            "cylinder[2].pressure_b",
        ] {
            assert!(xml.contains(&format!(r#"name="{name}""#)), "{name} missing");
        }
        assert!(xml.contains(r#"<Unit name="Pa">"#));
        let toml = String::from_utf8(read(&mut archive, "resources/scenario.toml")).unwrap();
        let scenario = boomdyn::study::Scenario::from_toml_str(&toml).unwrap();
        assert_eq!(scenario.name, "luffing");
    }
    let missing = out.join("none.fmu");
    let o = fmu(
        &out.join("libmissing.so"),
        &["--preset", "luffing", "--out", missing.to_str().unwrap()],
    );
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("libmissing.so: no such file"),
        "{}",
        stderr(&o)
    );
    assert!(!missing.exists());
    let o = fmu(
        &library,
        &["--fmi", "4", "--out", missing.to_str().unwrap()],
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--fmi"), "{}", stderr(&o));
}

/// Every command that simulates or analyses works with static-correction modes and with the
/// other mode families: the files a user reads have the extra coordinates, and `modes` names the
/// bases. (Their physics is tested in the library: energy, frequencies, orthogonality.)
#[test]
fn every_command_runs_with_correction_modes_and_every_mode_family() {
    let dir = scratch("bases-in");
    std::fs::create_dir_all(&dir).unwrap();
    let config = boomdyn(&["config", "--preset", "luffing"]);
    let text = String::from_utf8(config.stdout).unwrap();
    for family in ["pinned-pinned-sine", "clamped-free", "free-free"] {
        let edited: String = text
            .lines()
            .map(|l| {
                if l.starts_with("mode_family") {
                    format!("mode_family = \"{family}\"\ncorrection_modes = true\n")
                } else if l.starts_with("t_end") {
                    "t_end = 0.5".to_string()
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        let file = dir.join(format!("{family}.toml"));
        std::fs::write(&file, edited).unwrap();
        let file = file.to_str().unwrap();
        let out = scratch(&format!("bases-{family}"));
        let o = |cmd: &str, extra: &[&str]| {
            let sub = out.join(cmd);
            let mut args = vec![cmd, file, "--out", sub.to_str().unwrap(), "--no-report"];
            args.extend_from_slice(extra);
            let o = boomdyn(&args);
            assert!(o.status.success(), "{family} {cmd}: {}", stderr(&o));
            (sub, o)
        };
        let (sub, _) = o("run", &[]);
        let (header, rows) = csv_header_and_rows(&sub.join("timeseries.csv"));
        // Sines: boom 1 carries two attachments, boom 2 one (three correction modes); the other
        // families also let both tips deflect (five).
        let corrections = if family == "pinned-pinned-sine" { 3 } else { 5 };
        let q = header.iter().filter(|h| h.starts_with('q')).count();
        assert_eq!(q, 4 + corrections, "{family}: {header:?}");
        assert_eq!(rows, 251, "0.5 s every 2 ms, the preset's dt_out");
        let (sub, _) = o("compare", &[]);
        assert!(sub.join("flexible.csv").exists());
        let (_, modes) = o("modes", &[]);
        let text = String::from_utf8_lossy(&modes.stdout).into_owned();
        assert!(
            text.contains(&format!("boom 1: 2 {family} modes + "))
                && text.contains("correction mode"),
            "{family}: {text}"
        );
        let (sub, _) = o("control", &[]);
        assert!(sub.join("control.json").exists());
        // The deflection compensation needs tips on their chords: sines with corrections
        // compensate, the other families are refused by name.
        let sub = out.join("compensated");
        let args = [
            "run",
            file,
            "--compensation",
            "static",
            "--no-report",
            "--out",
        ];
        let c = boomdyn(&[&args[..], &[sub.to_str().unwrap()]].concat());
        if family == "pinned-pinned-sine" {
            assert!(c.status.success(), "{}", stderr(&c));
        } else {
            let e = stderr(&c);
            assert!(
                !c.status.success() && e.contains("whose tip deflects"),
                "{e}"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `run` of hold in `full` with 8 modes over 200 s into `out`: minutes of simulation, to be
/// interrupted; stderr piped.
fn long_run(out: &Path) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_boomdyn"))
        .args(["run", "--preset", "hold", "--formulation", "full"])
        .args([
            "--modes",
            "8",
            "--t-end",
            "200",
            "--dt-out",
            "0.01",
            "--no-report",
        ])
        .args(["--out", out.to_str().unwrap()])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the binary starts")
}

/// Ctrl-C during `run` stops the simulation at a sample and writes what was computed (the
/// message names the time reached); in a command without such a stop, SIGTERM exits at once
/// with code 130. Neither leaves a temporary file in the output folder.
#[test]
fn an_interrupted_run_keeps_its_samples_and_leaves_no_temporary_file() {
    let signal = |sig: &str, pid: u32| {
        let ok = Command::new("kill")
            .args([sig, &pid.to_string()])
            .status()
            .expect("kill runs")
            .success();
        assert!(ok, "kill {sig} {pid}");
    };
    let temporaries = |dir: &Path| -> Vec<String> {
        std::fs::read_dir(dir)
            .map(|d| {
                d.flatten()
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.ends_with(".tmp"))
                    .collect()
            })
            .unwrap_or_default()
    };
    let out = scratch("sigint");
    let child = long_run(&out);
    std::thread::sleep(std::time::Duration::from_millis(1500));
    signal("-INT", child.id());
    let o = child.wait_with_output().unwrap();
    let err = stderr(&o);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("interrupted at t = "), "{err}");
    let (_, rows) = csv_header_and_rows(&out.join("timeseries.csv"));
    assert!(rows > 10, "samples up to the interruption: {rows}");
    assert!(out.join("summary.json").exists());
    assert_eq!(temporaries(&out), Vec::<String>::new());
    // Commands without a stop at a sample (here `convergence`) exit at the first signal.
    let out = scratch("sigterm");
    let child = Command::new(env!("CARGO_BIN_EXE_boomdyn"))
        .args([
            "convergence",
            "--modes",
            "1,32",
            "--out",
            out.to_str().unwrap(),
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the binary starts");
    std::thread::sleep(std::time::Duration::from_millis(1500));
    signal("-TERM", child.id());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert_eq!(temporaries(&out), Vec::<String>::new());
}

/// A run into a folder with an earlier run's outputs removes them first: the folder never holds
/// a mixture of two runs (here the old page and loads are gone although this run writes
/// neither), and files that are not outputs of the command stay.
#[test]
fn a_run_into_a_used_folder_leaves_no_output_of_the_earlier_run() {
    let out = scratch("stale");
    std::fs::create_dir_all(&out).unwrap();
    for name in ["report.html", "loads.csv", "summary.json", "notes.txt"] {
        std::fs::write(out.join(name), "old").unwrap();
    }
    let o = boomdyn(&[
        "run",
        "--t-end",
        "0.05",
        "--no-report",
        "--no-loads",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!out.join("report.html").exists() && !out.join("loads.csv").exists());
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("\"t_end\": 0.05"), "the new summary");
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "old"
    );
}

/// The completion marker `outputs.json` as JSON.
fn marker(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("outputs.json")).expect("outputs.json");
    serde_json::from_str(&text).expect("outputs.json is JSON")
}

/// The files a marker names.
fn marked_files(m: &serde_json::Value) -> Vec<String> {
    m["files"]
        .as_array()
        .expect("files")
        .iter()
        .map(|f| f.as_str().expect("a name").to_string())
        .collect()
}

/// Wait (polling, up to `limit`) until `ready()`; false if it never was.
fn wait_until(limit: std::time::Duration, ready: impl Fn() -> bool) -> bool {
    let start = std::time::Instant::now();
    while start.elapsed() < limit {
        if ready() {
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    ready()
}

/// A folder is marked complete after its last output and names the files written; the next
/// run into it removes them, a `--gif` written into the folder by an earlier run included; a
/// run killed (SIGKILL: no handler runs) while it simulates leaves the marker saying it is not
/// complete, and none of the earlier run's files beside it. The user's own files stay.
#[test]
fn a_killed_run_leaves_its_folder_marked_unfinished_and_no_file_of_the_run_before() {
    let out = scratch("marker");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let out_s = out.to_str().unwrap();
    let gif = out.join("arm.gif");
    let short = |extra: &[&str]| {
        let mut args = vec!["run", "--t-end", "0.05", "--no-loads", "--out", out_s];
        args.extend_from_slice(extra);
        let o = boomdyn(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    short(&["--gif", gif.to_str().unwrap()]);
    let m = marker(&out);
    assert_eq!(m["command"], "run");
    assert_eq!(m["complete"], true);
    assert_eq!(
        marked_files(&m),
        ["arm.gif", "report.html", "summary.json", "timeseries.csv"]
    );
    assert!(gif.exists());
    // Without --gif, the earlier run's GIF goes with its other outputs.
    short(&["--no-report"]);
    assert!(!gif.exists(), "the GIF of the run before is removed");
    assert!(!out.join("report.html").exists());
    assert_eq!(
        marked_files(&marker(&out)),
        ["summary.json", "timeseries.csv"]
    );
    short(&["--gif", gif.to_str().unwrap()]);

    // A long run, killed while it simulates.
    let child = long_run(&out);
    let unfinished = || {
        std::fs::read_to_string(out.join("outputs.json"))
            .is_ok_and(|t| t.contains("\"complete\": false"))
    };
    let started = wait_until(std::time::Duration::from_secs(60), unfinished);
    let ok = Command::new("kill")
        .args(["-KILL", &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    let status = child.wait_with_output().unwrap().status;
    assert!(started && ok, "the run marked its folder before simulating");
    assert!(!status.success());
    let m = marker(&out);
    assert_eq!(m["complete"], false);
    let named = marked_files(&m);
    for name in [
        "arm.gif",
        "report.html",
        "summary.json",
        "timeseries.csv",
        "loads.csv",
    ] {
        assert!(named.iter().any(|n| n == name), "{name} in {named:?}");
        assert!(!out.join(name).exists(), "{name} of the run before is gone");
    }
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
    short(&[]);
    let m = marker(&out);
    assert_eq!(m["complete"], true);
    assert_eq!(
        marked_files(&m),
        ["report.html", "summary.json", "timeseries.csv"]
    );
    assert!(!gif.exists());
    let _ = std::fs::remove_dir_all(&out);
}

/// A signal during a sweep exits with 130 and removes this process's temporary files from the
/// sweep's folder (here one planted under its name, as `sweep.csv`'s would be while it is
/// written), keeping the journal's finished cases.
#[test]
fn an_interrupted_sweep_removes_its_temporary_files_and_keeps_its_journal() {
    let dir = scratch("sweep-signal");
    let out = dir.join("out");
    std::fs::create_dir_all(&dir).unwrap();
    // 400 cases of 2 s: far longer than the wait for the first one.
    let many: Vec<String> = (0..400)
        .map(|i| format!("{}", 2.0 + 1e-3 * i as f64))
        .collect();
    let sweep = format!(
        "sampling = \"list\"\nbase = {{ preset = \"hold\" }}\n[[parameters]]\nfield = \"time.t_end\"\nvalues = [{}]\n",
        many.join(", ")
    );
    std::fs::write(dir.join("sweep.toml"), sweep).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_boomdyn"))
        .args(["sweep", dir.join("sweep.toml").to_str().unwrap()])
        .args(["--out", out.to_str().unwrap()])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the binary starts");
    let journal = out.join("sweep.journal.csv");
    let rows =
        || std::fs::read_to_string(&journal).map_or(0, |t| t.lines().count().saturating_sub(2));
    let running = wait_until(std::time::Duration::from_secs(60), || rows() >= 1);
    let planted = out.join(format!(".sweep.csv.{}.AbC123.boomdyn.tmp", child.id()));
    std::fs::write(&planted, "partial").unwrap();
    let ok = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    let o = child.wait_with_output().unwrap();
    assert!(running && ok, "the sweep ran cases: {}", stderr(&o));
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(!planted.exists(), "the process's temporary file is removed");
    assert!(rows() >= 1 && !out.join("sweep.csv").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
