//! Internal loads, design checks and stability through the public API of a run.

mod common;

use boomdyn::analysis::checks::{CheckName, StabilitySpec};
use boomdyn::analysis::loads::{arm_loads, DEFAULT_SECTIONS};
use boomdyn::model::{BoomSection, Formulation};
use boomdyn::study::run::{quiet, run, RunOutcome};
use common::preset_until;

/// A chassis of 8 t on outriggers 5 m apart, with the EN 280-1 wind and manual force.
fn chassis() -> StabilitySpec {
    StabilitySpec {
        chassis_mass: 8000.0,
        chassis_centre_of_gravity: [-0.5, -1.0],
        tipping_lines: [-2.5, 2.5],
        ground_level: -2.0,
        wind_speed: 12.5,
        air_density: 1.25,
        platform_drag_area: 1.0,
        boom_drag_width: 0.3,
        manual_force: 200.0,
        manual_force_height: 1.1,
    }
}

fn run_preset(name: &str, t_end: f64, formulation: Option<Formulation>) -> RunOutcome {
    let mut s = preset_until(name, t_end);
    if let Some(f) = formulation {
        s.formulation = f;
    }
    run(&s, name, &mut quiet).unwrap()
}

/// The first 4 s of `luffing` (the boom accelerating and at full speed) in `paper` and in
/// `full`: the bending moments by force summation agree to the deflection terms the paper
/// leaves out, and the balance residual at the pins is that of rounding in `full` and small
/// in `paper`.
#[test]
fn paper_loads_agree_with_full_to_the_deflection_terms_and_only_full_balances_exactly() {
    let full = run_preset("luffing", 4.0, Some(Formulation::Full));
    let paper = run_preset("luffing", 4.0, Some(Formulation::Paper));
    let peak = full.envelope.booms[0].moment_n_m.value;
    let loads = |o: &RunOutcome| arm_loads(&o.model, &o.run.results, DEFAULT_SECTIONS);
    let (full_loads, paper_loads) = (loads(&full), loads(&paper));
    let mut worst = 0.0f64;
    for (f, p) in full_loads.sections.iter().zip(&paper_loads.sections) {
        assert_eq!(f.section, p.section);
        worst = worst.max(common::max_difference(&f.moment, &p.moment));
    }
    // Measured 5e-5 of the peak (1.3 N m): on this slow, damped manoeuvre the two formulations
    // differ only by the gravity load on the deflection and the deflection-dependent inertia;
    // the bound keeps a factor 20.
    assert!(worst < 1e-3 * peak, "{worst} of {peak} N m");
    assert!(worst > 1e-6 * peak, "the formulations do differ: {worst}");
    assert!(
        full.envelope.joint_moment_residual_n_m < 1e-9 * peak,
        "{}",
        full.envelope.joint_moment_residual_n_m
    );
    assert!(paper.envelope.joint_moment_residual_n_m < 1e-3 * peak);
}

/// The `luffing` preset's platform moves at 0.78 m/s horizontally (0.82 m/s in all), above the
/// default 0.7 m/s, which its description says; every other check passes, and a higher limit
/// passes that one too. The envelope finds the largest moment of boom 1 at the cylinder
/// attachment C (x = 5.7 m) with a dynamic factor above 1.
#[test]
fn luffing_exceeds_only_the_horizontal_speed_limit_as_its_description_says() {
    let mut s = preset_until("luffing", 12.5);
    let outcome = run(&s, "luffing", &mut quiet).unwrap();
    let failed: Vec<_> = outcome.failed_checks().map(|c| c.name).collect();
    assert_eq!(failed, [CheckName::PlatformSpeedHorizontal]);
    let speed = outcome
        .check(CheckName::PlatformSpeedHorizontal)
        .unwrap()
        .value;
    assert!((speed - 0.78).abs() < 0.01, "{speed}");
    assert!(s.description.contains("0.7 m/s"), "{}", s.description);
    let b1 = &outcome.envelope.booms[0];
    assert_eq!(b1.moment_abscissa_m, 5.7);
    assert!(b1.moment_n_m.dynamic_factor > 1.1, "{:?}", b1.moment_n_m);
    s.checks.platform_speed_horizontal = 1.0;
    let outcome = run(&s, "luffing", &mut quiet).unwrap();
    assert_eq!(outcome.failed_checks().count(), 0, "{:?}", outcome.checks);
}

/// A boom section gives the nominal stress |N| / A + |M| / W at the section of the peak; a
/// stability table gives the margin as a check, which a light chassis fails.
#[test]
fn a_section_gives_stresses_and_a_chassis_the_stability_margin() {
    let mut s = preset_until("hold", 0.2);
    s.formulation = Formulation::Rigid;
    let section = BoomSection {
        area: 4e-3,
        section_modulus: 6e-4,
    };
    s.booms[0].section = Some(section);
    let chassis = chassis();
    s.stability = Some(chassis);
    let outcome = run(&s, "hold", &mut quiet).unwrap();
    let b1 = &outcome.envelope.booms[0];
    let stress = b1.stress_pa.unwrap();
    // The rigid held arm rests: the stress is its static value, at least |M|max / W.
    assert!(stress.value >= b1.moment_n_m.value / 6e-4);
    assert!((stress.dynamic_factor - 1.0).abs() < 1e-9, "{stress:?}");
    assert!(outcome.envelope.booms[1].stress_pa.is_none());
    let margin = outcome.check(CheckName::StabilityMargin).unwrap();
    assert!(margin.passed, "{margin:?}");
    s.stability = Some(StabilitySpec {
        chassis_mass: 100.0,
        tipping_lines: [-0.5, 0.5],
        ..chassis
    });
    let outcome = run(&s, "hold", &mut quiet).unwrap();
    assert!(!outcome.checks.last().unwrap().passed);
}

/// Bad design data is refused before anything runs, naming the field, the value and what is
/// allowed.
#[test]
fn bad_sections_limits_and_tipping_lines_are_refused_naming_the_field() {
    let refused = |edit: &dyn Fn(&mut boomdyn::study::Scenario)| -> String {
        let mut s = preset_until("hold", 0.1);
        edit(&mut s);
        s.validate("t").unwrap_err().to_string()
    };
    let e = refused(&|s| {
        s.booms[1].section = Some(BoomSection {
            area: -1.0,
            section_modulus: 1e-4,
        })
    });
    assert!(
        e.contains("booms[2].section.area = -1: expected a finite number > 0"),
        "{e}"
    );
    let e = refused(&|s| s.checks.platform_tilt = 0.0);
    assert!(e.contains("checks.platform_tilt = 0"), "{e}");
    let e = refused(&|s| {
        s.stability = Some(StabilitySpec {
            tipping_lines: [2.0, -2.0],
            ..chassis()
        })
    });
    assert!(
        e.contains(
            "stability.tipping_lines[2] = -2: expected two finite numbers, the first smaller"
        ),
        "{e}"
    );
}
