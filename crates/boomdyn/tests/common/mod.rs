//! Fixtures shared by the tests of the public API.

use boomdyn::study::Scenario;

/// The preset `name` cut to `t_end` (s).
pub fn preset_until(name: &str, t_end: f64) -> Scenario {
    let mut scenario = Scenario::preset(name).unwrap_or_else(|e| panic!("{name}: {e}"));
    scenario.time.t_end = t_end;
    scenario
}

/// max |a_i - b_i| over the common samples.
pub fn max_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}
