//! The specialized program of the accelerations (`dynamics::program`) against the generic code
//! it is traced from: the same bits on random states for every formulation and drive, guards
//! that hand a state back when a decision of the generic code differs from the trace, and
//! whole simulations identical with and without programs.

use super::common::uniform;
use crate::dynamics::program::{self, Program};
use crate::dynamics::{DriveInputs, Workspace};
use crate::model::{Arm, Drive, Formulation, HydraulicCylinder, Model};
use crate::simulation::{simulate, unobserved};
use crate::solve::{Method, OutputGrid};
use crate::study::preset;

/// The seed arm (2 modes per boom) with its second cylinder driven by `drive` ("passive",
/// "stroke" or "hydraulic", the hydraulic one mid-stroke at `z` with a stroke of `stroke`), and
/// a point mass with rotary inertia on boom 2 and a sprung, damped joint 2, so that the
/// tangent-angle terms (atan, 1 / (1 + s^2)) are traced too.
fn arm(drive: &str, formulation: Formulation, z: &[f64], stroke: f64) -> Model {
    let mut arm = Arm::seed(2, [2e4, 1e4]);
    arm.point_masses.push(crate::model::PointMass {
        boom: 1,
        abscissa: 5.5,
        mass: 60.0,
        inertia: 20.0,
    });
    arm.joints.push(crate::model::JointLaw {
        joint: 1,
        stiffness: 2e4,
        damping: 500.0,
        reference_angle: -1.5,
    });
    match drive {
        "stroke" => arm.cylinders[1].drive = Drive::Stroke {},
        "hydraulic" => {
            let passive = Model::compile(&arm, formulation).unwrap();
            let nz = passive.coordinates();
            let y =
                passive.cylinder_states(&z[..nz], &vec![0.0; nz], &mut Workspace::new(&passive))[1]
                    .length;
            let h = HydraulicCylinder::typical(7.854e-3, 5.391e-3, y - 0.5 * stroke, stroke);
            arm.cylinders[1].drive = Drive::Hydraulic(h);
        }
        _ => {}
    }
    Model::compile(&arm, formulation).unwrap()
}

/// A state near the seed's pose: z, z', chamber pressures and stroke references.
type State = (Vec<f64>, Vec<f64>, Vec<[f64; 2]>, Vec<[f64; 3]>);

fn state(nz: usize, spread: f64, u: &mut impl FnMut() -> f64) -> State {
    let mut z: Vec<f64> = (0..nz).map(|_| 1e-3 * u()).collect();
    z[0] = 2.09 + spread * u();
    z[1] = 0.52 + spread * u();
    let zd = (0..nz).map(|_| 0.2 * u()).collect();
    let pressures = (0..2).map(|_| [1e7 + 5e6 * u(), 5e6 + 2e6 * u()]).collect();
    let references = (0..2)
        .map(|_| [3.0 + 0.1 * u(), 0.05 * u(), 0.2 * u()])
        .collect();
    (z, zd, pressures, references)
}

fn inputs<'a>(s: &'a State) -> DriveInputs<'a, f64> {
    DriveInputs {
        chamber_pressures: &s.2,
        stroke_references: &s.3,
        force_offsets: &[],
    }
}

/// z'' and the cylinder lengths, rates and forces of the program, or None if a guard differed.
fn run(p: &Program, model: &Model, s: &State) -> Option<(Vec<f64>, Vec<[f64; 3]>)> {
    run_with(p, model, s, &mut p.registers())
}

/// [`run`] with the program's `registers`, left as the run leaves them.
fn run_with(
    p: &Program,
    model: &Model,
    s: &State,
    registers: &mut [f64],
) -> Option<(Vec<f64>, Vec<[f64; 3]>)> {
    let nz = model.coordinates();
    let mut out = vec![0.0; nz];
    let mut cylinders = Workspace::new(model).cylinders;
    p.accelerations(&s.0, &s.1, inputs(s), registers, &mut out, &mut cylinders)
        .then(|| {
            (
                out,
                cylinders
                    .iter()
                    .map(|c| [c.length, c.rate, c.force])
                    .collect(),
            )
        })
}

fn generic(model: &Model, s: &State) -> (Vec<f64>, Vec<[f64; 3]>) {
    let mut ws = Workspace::new(model);
    let mut out = vec![0.0; model.coordinates()];
    model
        .accelerations(&s.0, &s.1, inputs(s), &mut ws, &mut out)
        .unwrap();
    (
        out,
        ws.cylinders
            .iter()
            .map(|c| [c.length, c.rate, c.force])
            .collect(),
    )
}

fn bits(r: &(Vec<f64>, Vec<[f64; 3]>)) -> Vec<u64> {
    r.0.iter()
        .chain(r.1.iter().flatten())
        .map(|x| x.to_bits())
        .collect()
}

/// On 200 random states around the traced one (angles within 0.05 rad, modal coordinates,
/// rates, pressures and stroke references at random), the program gives z'' and the cylinder
/// lengths, rates and forces of the generic code to the bit, for every formulation and drive, and its
/// guards hold on all of them (no end stop is reached, M stays definite). So does the program
/// of the output samples, and its platform position and acceleration are those of the generic
/// kinematics at that z''.
#[test]
fn the_program_is_the_generic_code_on_random_states() {
    let mut u = uniform(20);
    for formulation in [Formulation::Paper, Formulation::Full, Formulation::Rigid] {
        for drive in ["passive", "stroke", "hydraulic"] {
            let case = format!("{formulation:?}, {drive}");
            let z0 = state(6, 0.0, &mut u).0;
            let model = arm(drive, formulation, &z0, 1.0);
            let nz = model.coordinates();
            let traced = state(nz, 0.0, &mut u);
            let p = Program::trace(&model, &traced.0, &traced.1, inputs(&traced))
                .unwrap_or_else(|e| panic!("{case}: {e}"));
            let for_samples =
                Program::trace_compiled_for_samples(&model, &traced.0, &traced.1, inputs(&traced))
                    .and_then(|p| p.or_else(|traced| traced.compile(&model)))
                    .unwrap_or_else(|e| panic!("{case}, samples: {e}"));
            let mut ws = Workspace::new(&model);
            for _ in 0..200 {
                let s = state(nz, 0.05, &mut u);
                let expected = generic(&model, &s);
                let found = run(&p, &model, &s).unwrap_or_else(|| panic!("{case}: a guard"));
                assert_eq!(bits(&found), bits(&expected), "{case}");
                assert!(found.0.iter().all(|a| a.is_finite() && *a != 0.0), "{case}");
                let mut registers = for_samples.registers();
                let sampled = run_with(&for_samples, &model, &s, &mut registers)
                    .unwrap_or_else(|| panic!("{case}, samples: a guard"));
                assert_eq!(bits(&sampled), bits(&expected), "{case}, samples");
                let (p, a) =
                    model.platform_position_and_acceleration(&s.0, &s.1, &expected.0, &mut ws);
                let (q, b) = for_samples.platform(&registers).expect("a sample program");
                let platform_bits =
                    |p: [f64; 2], a: [f64; 2]| [p[0], p[1], a[0], a[1]].map(f64::to_bits);
                assert_eq!(platform_bits(q, b), platform_bits(p, a), "{case}, platform");
                assert!(b.iter().all(|a| a.is_finite() && *a != 0.0), "{case}");
            }
        }
    }
}

/// The end stops of a hydraulic cylinder are comparisons of the generic code (s < 0,
/// s > stroke): traced mid-stroke, the program hands back every state past an end, and the
/// states it keeps are the generic code's to the bit.
#[test]
fn a_guard_that_differs_hands_the_state_back() {
    let mut u = uniform(21);
    let z0 = state(6, 0.0, &mut u).0;
    // A stroke of 2 cm: angles 0.05 rad apart reach both ends.
    let model = arm("hydraulic", Formulation::Full, &z0, 0.02);
    let nz = model.coordinates();
    let mut traced = state(nz, 0.0, &mut u);
    traced.0[..2].copy_from_slice(&z0[..2]);
    let p = Program::trace(&model, &traced.0, &traced.1, inputs(&traced)).unwrap();
    let Drive::Hydraulic(h) = &model.cylinders[1].drive else {
        unreachable!()
    };
    let (mut inside, mut outside) = (0, 0);
    for _ in 0..200 {
        let s = state(nz, 0.05, &mut u);
        let expected = generic(&model, &s);
        let stroke = expected.1[1][0] - h.closed_length;
        match run(&p, &model, &s) {
            Some(found) => {
                assert!((0.0..=h.stroke).contains(&stroke), "{stroke}");
                assert_eq!(bits(&found), bits(&expected));
                inside += 1;
            }
            None => {
                assert!(!(0.0..=h.stroke).contains(&stroke), "{stroke}");
                outside += 1;
            }
        }
    }
    assert!(
        inside > 10 && outside > 10,
        "{inside} inside, {outside} outside"
    );
}

/// A model that differs from a compiled one only in its data (another platform mass: other
/// constants, the same operations) finds the machine code compiled, and its program is its own
/// generic code to the bit, not the first model's.
#[test]
fn a_model_of_the_same_structure_reuses_the_machine_code() {
    let mut u = uniform(5);
    let s = state(6, 0.0, &mut u);
    let compile = |mass: f64| {
        let mut arm = Arm::seed(2, [2e4, 1e4]);
        arm.platform.mass = mass;
        let model = Model::compile(&arm, Formulation::Full).unwrap();
        (
            model.clone(),
            Program::trace_compiled(&model, &s.0, &s.1, DriveInputs::passive()),
        )
    };
    let (first, traced) = compile(180.0);
    if let Err(traced) = traced.unwrap() {
        traced.compile(&first).unwrap();
    }
    let (second, traced) = compile(95.0);
    let Ok(Ok(p)) = traced else {
        panic!("the second model traced without finding the machine code");
    };
    let mut v = state(6, 0.05, &mut u);
    v.2.clear();
    v.3.clear();
    let expected = generic(&second, &v);
    assert_eq!(bits(&run(&p, &second, &v).unwrap()), bits(&expected));
    assert_ne!(bits(&generic(&first, &v)), bits(&expected));
}

/// A whole simulation (`hold`, 3 s, dop853: some 80 000 evaluations, the program from the
/// [`PROGRAM_TRACE_AT`](crate::simulation::PROGRAM_TRACE_AT)-th on, or from when its machine
/// code is compiled; the samples through a program of their own once it is compiled) gives the
/// same samples to the bit with programs on and off.
#[test]
fn simulations_are_the_same_with_and_without_programs() {
    let mut scenario = preset("hold").unwrap();
    scenario.solver.method = Method::Dop853;
    let mut prepared = scenario.prepare("hold").unwrap();
    // As many samples as make a run compile its samples' program.
    let samples = crate::simulation::SAMPLE_PROGRAM_COMPILE_AT;
    prepared.grid = OutputGrid {
        t_end: 3.0,
        dt_out: 3.0 / samples as f64,
    };
    let model = Model::compile(&prepared.arm, Formulation::Paper).unwrap();
    let x0 = prepared.initial_state(&model);
    let run = |on: bool| {
        program::set_enabled(on);
        let r = simulate(
            &model,
            &x0,
            prepared.grid,
            &prepared.solver,
            &mut unobserved,
        )
        .unwrap();
        program::set_enabled(true);
        assert!(r.failure.is_none() && r.statistics.rhs_evaluations > 50_000);
        r
    };
    let (generic, specialized) = (run(false), run(true));
    assert_eq!(generic.results, specialized.results);
    assert_eq!(generic.statistics, specialized.statistics);
    // Again, once the samples' program is compiled (aside, by an earlier run): every sample
    // through it but the few before the system's own program (traced at its 50th evaluation).
    let mut tries = 0;
    loop {
        let before = crate::simulation::PROGRAM_SAMPLES.with(|n| n.get());
        let again = run(true);
        let through = crate::simulation::PROGRAM_SAMPLES.with(|n| n.get()) - before;
        assert_eq!(generic.results, again.results);
        let len = again.results.len();
        if through < len && through + 20 > len {
            break;
        }
        tries += 1;
        assert!(
            tries < 100,
            "{through} of {len} samples through the program"
        );
    }
}

/// A system whose program's machine code is not compiled yet traces it at the
/// [`PROGRAM_TRACE_AT`](crate::simulation::PROGRAM_TRACE_AT)-th evaluation, goes on with the
/// generic code while another thread compiles, and runs the program from the first evaluation
/// after it is ready, with the generic code's bits. (Three modes per boom and a point mass on
/// boom 1: a structure no other test compiles, so the trace finds no machine code.)
#[test]
fn a_program_compiled_aside_takes_over_when_ready() {
    let mut arm = Arm::seed(3, [2e4, 1e4]);
    arm.point_masses.push(crate::model::PointMass {
        boom: 0,
        abscissa: 4.0,
        mass: 35.0,
        inertia: 0.0,
    });
    let model = Model::compile(&arm, Formulation::Full).unwrap();
    let nz = model.coordinates();
    let mut u = uniform(11);
    let s = state(nz, 0.02, &mut u);
    let x: Vec<f64> = s.0.iter().chain(&s.1).copied().collect();
    let system = crate::simulation::ArmSystem::driven(
        model.clone(),
        crate::control::Actuation::holding(&model, &s.0),
    )
    .unwrap();
    let mut dxdt = vec![0.0; x.len()];
    use crate::solve::OdeSystem;
    for _ in 1..crate::simulation::PROGRAM_TRACE_AT {
        system.rhs(0.0, &x, &mut dxdt);
    }
    assert_eq!(
        system.program_ready(),
        None,
        "traced before the {}th evaluation",
        crate::simulation::PROGRAM_TRACE_AT
    );
    system.rhs(0.0, &x, &mut dxdt);
    assert_eq!(system.program_ready(), Some(false), "not compiled aside");
    let start = std::time::Instant::now();
    loop {
        match system.program_ready() {
            Some(true) => break,
            Some(false) => assert!(start.elapsed().as_secs() < 120, "never ready"),
            None => panic!("the program compiled aside was refused"),
        }
        std::thread::sleep(std::time::Duration::from_millis(1));
        system.rhs(0.0, &x, &mut dxdt);
    }
    let (expected, _) = generic(&model, &(s.0.clone(), s.1.clone(), vec![], vec![]));
    system.rhs(0.0, &x, &mut dxdt);
    let bits_of = |v: &[f64]| v.iter().map(|a| a.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits_of(&dxdt[nz..2 * nz]), bits_of(&expected));
}
