//! The sweep entry: cases drawn from a definition and run in parallel, a failed case kept
//! with its error while the others go on.

use boomdyn::study::sweep::{run_cases, CaseFailure, CaseResult, Study};
use boomdyn::study::{Scenario, ScenarioError};
use std::path::Path;
use std::sync::Mutex;

fn no_file(path: &Path) -> Result<Scenario, ScenarioError> {
    panic!("no base file expected: {}", path.display())
}

#[test]
fn a_list_sweep_runs_every_case_and_keeps_a_failed_one_with_its_error() {
    let text = "sampling = \"list\"\nbase = { preset = \"hold\" }\n[[parameters]]\nfield = \"platform.mass\"\nvalues = [100.0, -5.0, 200.0]\n[[parameters]]\nfield = \"time.t_end\"\nvalues = [0.2, 0.2, 0.2]\n";
    let study = Study::from_toml(text, "sweep.toml", &no_file).unwrap();
    assert_eq!(study.cases.len(), 3);
    let results = Mutex::new(Vec::new());
    run_cases(&study, &[0, 1, 2], &|r: CaseResult| -> Result<(), ()> {
        results.lock().unwrap().push(r);
        Ok(())
    })
    .unwrap();
    let mut results = results.into_inner().unwrap();
    results.sort_by_key(|r| r.index);
    let failed = results[1].outcome.as_ref().unwrap_err();
    assert!(
        matches!(failed, CaseFailure::Scenario(ScenarioError::Invalid { .. })),
        "{failed}"
    );
    let text = failed.to_string();
    assert!(
        text.contains("platform.mass") && text.contains("-5"),
        "{text}"
    );
    let (light, heavy) = (
        results[0].outcome.as_ref().unwrap(),
        results[2].outcome.as_ref().unwrap(),
    );
    assert_eq!((light.t_reached_s, heavy.t_reached_s), (0.2, 0.2));
    // The first mode of boom 1 rings about a static deflection that grows with the load it
    // carries, as a step load on an undamped structure does (peaks near twice it).
    assert!(
        heavy.max_q1_1_m > light.max_q1_1_m,
        "a heavier platform bends boom 1 more: {} vs {} m",
        heavy.max_q1_1_m,
        light.max_q1_1_m
    );
}

/// Two cases run as a pair (their flexible runs in lock step, in the two lanes of one
/// program) give the same table cells as each run alone, the wall time aside: cases that
/// differ in platform mass, pose and end time, a pair with a case that cannot be set up, and a
/// pair whose hydraulic runs integrate with another method (then one after the other).
#[test]
fn a_pair_of_cases_gives_the_cells_of_each_case_alone() {
    use boomdyn::study::sweep::{run_case, run_case_pair, CaseMetrics};
    let wall = CaseMetrics::NAMES
        .iter()
        .position(|&n| n == "wall_time_s")
        .unwrap();
    let cells = |r: &CaseResult| match &r.outcome {
        Ok(m) => {
            let mut c = m.cells();
            c.remove(wall);
            Ok(c)
        }
        Err(e) => Err(e.to_string()),
    };
    let studies = [
        "sampling = \"list\"\nbase = { preset = \"hold\" }\n[[parameters]]\nfield = \"platform.mass\"\nvalues = [90.0, 280.0, -1.0]\n[[parameters]]\nfield = \"initial.theta[1]\"\nvalues = [1.95, 2.15, 2.0]\n[[parameters]]\nfield = \"time.t_end\"\nvalues = [1.0, 1.4, 1.0]\n",
        "sampling = \"list\"\nbase = { preset = \"knuckle\" }\n[[parameters]]\nfield = \"platform.mass\"\nvalues = [100.0, 200.0]\n[[parameters]]\nfield = \"time.t_end\"\nvalues = [0.3, 0.3]\n",
    ];
    for (k, text) in studies.iter().enumerate() {
        let study = Study::from_toml(text, "sweep.toml", &no_file).unwrap();
        let pairs: &[[usize; 2]] = if k == 0 { &[[0, 1], [1, 2]] } else { &[[0, 1]] };
        for &pair in pairs {
            let together = run_case_pair(&study, pair);
            for (r, &i) in together.iter().zip(&pair) {
                assert_eq!(r.index, i);
                assert_eq!(cells(r), cells(&run_case(&study, i)), "study {k}, case {i}");
            }
        }
    }
}
