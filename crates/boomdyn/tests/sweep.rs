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
