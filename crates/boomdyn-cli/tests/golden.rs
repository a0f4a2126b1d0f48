//! Every preset's outputs stay the same through refactoring: `run` on each preset and `compare`
//! on the default case, checked against the values recorded in `tests/golden/` (recorded with
//! 3caf6e8, before the setup pipeline was redesigned; `run` of free, collapse, estop,
//! articulating and knuckle re-recorded when the inertia invariants C became symmetric to the
//! bit, which moved them by at most 6 % of each run's own integration error; `run` of free and
//! collapse again when the paper formulation's velocity terms were summed per boom, which moved
//! them by at most 0.12 % of it).
//!
//! Every number is compared bit for bit as parsed: each CSV column by the SHA-256 of the bit
//! patterns of its parsed values (with its first, last and largest magnitude recorded to show
//! what changed), and summary.json as parsed JSON with the wall times (`wall_time_s`,
//! `real_time_factor`) left out. Bit for bit holds on x86-64 with the same toolchain and
//! libm, where CI runs; the recorded values are re-recorded with
//! `BOOMDYN_GOLDEN_RECORD=1 cargo test --release -p boomdyn-cli --test golden` only for a
//! change that is meant to change results, and the commit says why.

use serde_json::{json, Map, Value};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Summary fields that measure the machine, not the model.
const WALL_TIMES: [&str; 2] = ["wall_time_s", "real_time_factor"];

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

/// The binary under test; recording may take another one (`BOOMDYN_GOLDEN_BINARY`, e.g. a
/// build of the commit the values are recorded from).
fn binary() -> PathBuf {
    match std::env::var_os("BOOMDYN_GOLDEN_BINARY") {
        Some(path) if std::env::var_os("BOOMDYN_GOLDEN_RECORD").is_some() => path.into(),
        _ => env!("CARGO_BIN_EXE_boomdyn").into(),
    }
}

/// Run the binary with `args` and `--out out`, except `eval`, which prints its result: its
/// standard output goes to `out/stdout.json`.
fn run(args: &[&str], out: &Path) {
    let eval = args.first() == Some(&"eval");
    let mut command = Command::new(binary());
    command.args(args);
    if !eval {
        command.arg("--out").arg(out);
    }
    let o = command.output().expect("the binary runs");
    assert!(
        o.status.success(),
        "boomdyn {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    if eval {
        std::fs::create_dir_all(out).unwrap();
        std::fs::write(out.join("stdout.json"), &o.stdout).unwrap();
    }
}

/// Header, row count and, per column, the SHA-256 of the parsed values' bit patterns (of the
/// text, for a cell that is not a number, as the variant names and empty cells of some tables).
fn csv_digest(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let mut columns: Vec<Vec<&str>> = vec![Vec::new(); header.len()];
    for line in lines {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells.len(), header.len(), "{}: {line}", path.display());
        for (c, cell) in columns.iter_mut().zip(cells) {
            c.push(cell);
        }
    }
    let mut digests = Map::new();
    for (name, cells) in header.iter().zip(&columns) {
        if WALL_TIMES.contains(name) {
            continue;
        }
        let mut h = Sha256::new();
        let mut max_abs = 0.0f64;
        for cell in cells {
            match cell.parse::<f64>() {
                Ok(v) => {
                    h.update(v.to_bits().to_le_bytes());
                    max_abs = max_abs.max(v.abs());
                }
                Err(_) => {
                    h.update(b"text:");
                    h.update(cell.as_bytes());
                    h.update(b"\n");
                }
            }
        }
        let hex: String = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
        digests.insert(
            name.to_string(),
            json!({ "sha256": hex, "first": cells.first(), "last": cells.last(), "max_abs": max_abs }),
        );
    }
    json!({ "header": header, "rows": columns[0].len(), "columns": digests })
}

fn without_wall_times(v: &mut Value) {
    match v {
        Value::Object(map) => {
            for key in WALL_TIMES {
                map.remove(key);
            }
            map.values_mut().for_each(without_wall_times);
        }
        Value::Array(items) => items.iter_mut().for_each(without_wall_times),
        _ => {}
    }
}

fn digest(dir: &Path, csv: &[&str], json: &[&str]) -> Value {
    let mut files = Map::new();
    for name in csv {
        files.insert(name.to_string(), csv_digest(&dir.join(name)));
    }
    for name in json {
        let mut value: Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join(name)).unwrap()).unwrap();
        without_wall_times(&mut value);
        files.insert(name.to_string(), value);
    }
    Value::Object(files)
}

/// The first difference between `expected` and `found`, as a path and both values.
fn first_difference(path: &str, expected: &Value, found: &Value) -> Option<String> {
    match (expected, found) {
        (Value::Object(a), Value::Object(b)) => {
            for key in a.keys().chain(b.keys()) {
                let (x, y) = (
                    a.get(key).unwrap_or(&Value::Null),
                    b.get(key).unwrap_or(&Value::Null),
                );
                if let Some(d) = first_difference(&format!("{path}.{key}"), x, y) {
                    return Some(d);
                }
            }
            None
        }
        (Value::Array(a), Value::Array(b)) if a.len() == b.len() => a
            .iter()
            .zip(b)
            .enumerate()
            .find_map(|(i, (x, y))| first_difference(&format!("{path}[{i}]"), x, y)),
        _ if expected == found => None,
        _ => Some(format!("{path}: recorded {expected}, now {found}")),
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("boomdyn-golden-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn check(name: &str, args: &[&str], csv: &[&str], json: &[&str]) {
    let out = scratch(name);
    run(args, &out);
    let found = digest(&out, csv, json);
    let _ = std::fs::remove_dir_all(&out);
    let fixture = fixtures().join(format!("{name}.json"));
    if std::env::var_os("BOOMDYN_GOLDEN_RECORD").is_some() {
        std::fs::create_dir_all(fixtures()).unwrap();
        std::fs::write(
            &fixture,
            serde_json::to_string_pretty(&found).unwrap() + "\n",
        )
        .unwrap();
        return;
    }
    let expected: Value = serde_json::from_str(&std::fs::read_to_string(&fixture).unwrap())
        .unwrap_or_else(|e| panic!("{}: {e}", fixture.display()));
    if let Some(d) = first_difference(name, &expected, &found) {
        panic!("{name} changed: {d}");
    }
}

#[test]
fn every_preset_runs_to_the_recorded_results() {
    for preset in [
        "free",
        "collapse",
        "hold",
        "luffing",
        "unfold",
        "estop",
        "articulating",
        "knuckle",
    ] {
        check(
            &format!("run-{preset}"),
            &["run", "--preset", preset],
            &["timeseries.csv"],
            &["summary.json"],
        );
    }
}

#[test]
fn the_main_job_compares_to_the_recorded_results() {
    check(
        "compare-hold",
        &["compare"],
        &["flexible.csv", "rigid.csv"],
        &["summary.json"],
    );
}

#[test]
fn the_full_formulation_with_bdf_runs_to_the_recorded_results() {
    check(
        "run-hold-full-bdf",
        &[
            "run",
            "--preset",
            "hold",
            "--formulation",
            "full",
            "--method",
            "bdf",
            "--t-end",
            "1",
        ],
        &["timeseries.csv"],
        &["summary.json"],
    );
}

/// The shaper tuned on the closed loop of the hydraulic drives, and the active damping.
#[test]
fn shaped_and_actively_damped_manoeuvres_run_to_the_recorded_results() {
    check(
        "run-luffing-zvd",
        &["run", "--preset", "luffing", "--shaper", "zvd"],
        &["timeseries.csv"],
        &["summary.json"],
    );
    check(
        "control-unfold",
        &["control", "--preset", "unfold"],
        &["control.csv"],
        &["control.json"],
    );
}

#[test]
fn the_modal_analysis_gives_the_recorded_modes() {
    for cylinders in ["locked", "passive"] {
        check(
            &format!("modes-hold-{cylinders}"),
            &["modes", "--cylinders", cylinders],
            &["modes.csv"],
            &["modes.json"],
        );
    }
    check(
        "modes-luffing",
        &["modes", "--preset", "luffing"],
        &["modes.csv"],
        &["modes.json"],
    );
}

/// A grid sweep (the cases do not depend on a random generator): every row's metrics.
#[test]
fn a_grid_sweep_gives_the_recorded_rows() {
    let dir = scratch("sweep-definition");
    std::fs::create_dir_all(&dir).unwrap();
    let sweep = dir.join("sweep.toml");
    std::fs::write(
        &sweep,
        "sampling = \"grid\"\nbase = { preset = \"hold\" }\n[[parameters]]\nfield = \"platform.mass\"\nvalues = [100.0, 200.0]\n[[parameters]]\nfield = \"time.t_end\"\nvalues = [0.5]\n",
    )
    .unwrap();
    check(
        "sweep-hold-grid",
        &["sweep", sweep.to_str().unwrap()],
        &["sweep.csv"],
        &[],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The frequency map, the convergence study and the equations at one state (recorded with the
/// binary of 3caf6e8, through `BOOMDYN_GOLDEN_BINARY`).
#[test]
fn map_convergence_and_eval_give_the_recorded_results() {
    check(
        "map-hold",
        &["map", "--grid", "3"],
        &["frequency_map.csv"],
        &[],
    );
    check(
        "convergence-hold",
        &["convergence", "--modes", "1,2", "--t-end", "0.2"],
        &["convergence.csv"],
        &["convergence.json"],
    );
    for (name, extra) in [("eval-hold", "paper"), ("eval-luffing", "full")] {
        let preset = if name == "eval-hold" {
            "hold"
        } else {
            "luffing"
        };
        check(
            name,
            &["eval", "--preset", preset, "--formulation", extra],
            &[],
            &["stdout.json"],
        );
    }
}
