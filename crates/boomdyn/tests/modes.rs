//! The `modes`, `frequency_map` and `evaluate` entries.

use boomdyn::analysis::CylinderModel;
use boomdyn::study::modes::{evaluate, frequency_map, modes, ModesError};
use boomdyn::study::Scenario;

/// The hold pose's frequencies as the README's modal table prints them (locked cylinders) and
/// the growth rate of the passive arm's unstable direction.
#[test]
fn the_hold_pose_has_the_documented_modes() {
    let hold = Scenario::preset("hold").unwrap();
    let locked = modes(&hold, "hold", None, CylinderModel::Locked).unwrap();
    let f: Vec<f64> = locked.modes.iter().filter_map(|m| m.frequency_hz).collect();
    for (got, printed) in f.iter().zip([1.630, 3.682, 74.327, 80.226, 256.90, 296.79]) {
        assert!(
            (got - printed).abs() < 0.6e-3 * printed,
            "{got} vs {printed}"
        );
    }
    assert_eq!(locked.coordinate_names().len(), 6);
    assert!(locked.stiffness_asymmetry() < 1e-12);
    let passive = modes(&hold, "hold", None, CylinderModel::Passive).unwrap();
    let growth = passive.modes[0].growth_rate.expect("unstable");
    assert!((growth - 1.043).abs() < 1e-3, "{growth}");
}

#[test]
fn a_pose_needs_one_angle_per_boom_and_a_map_two_booms() {
    let hold = Scenario::preset("hold").unwrap();
    let e = modes(&hold, "hold", Some(&[2.0]), CylinderModel::Locked).unwrap_err();
    assert!(
        matches!(
            e,
            ModesError::Pose {
                found: 1,
                expected: 2
            }
        ),
        "{e}"
    );
    let (f1, f2) = frequency_map(&hold, "hold", CylinderModel::Locked, &[2.09], &[0.52]).unwrap();
    assert!(
        (f1[0] - 1.630).abs() < 1e-3 && (f2[0] - 3.682).abs() < 1e-3,
        "{f1:?} {f2:?}"
    );
}

/// The equations at the initial state: a symmetric mass matrix, and a wrong state refused.
#[test]
fn evaluate_gives_the_equations_at_a_state() {
    let hold = Scenario::preset("hold").unwrap();
    let e = evaluate(&hold, "hold", None).unwrap();
    let m = &e.mass_matrix;
    for i in 0..m.len() {
        for j in 0..m.len() {
            assert!((m[i][j] - m[j][i]).abs() <= 1e-12 * m[i][i].abs().max(m[j][j].abs()));
        }
    }
    let bad = evaluate(&hold, "hold", Some(&[1.0, 2.0])).unwrap_err();
    assert!(
        matches!(
            bad,
            ModesError::State {
                found: 2,
                expected: 12,
                ..
            }
        ),
        "{bad}"
    );
}
