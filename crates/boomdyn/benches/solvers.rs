//! Benchmarks of the right-hand side and of every method, side by side in one run so that
//! ratios are meaningful on a shared machine.
//!
//! `cargo bench -p boomdyn --features internals --bench solvers` (all), or with a filter, e.g.
//! `cargo bench -p boomdyn --features internals --bench solvers -- hold_paper_10s`.

use boomdyn::internals::{
    accelerations as rhs, dop853_oscillators, program, set_programs, Case, Workspace,
};
use boomdyn::model::{Arm, Attachment, Boom, Cylinder, Formulation, ModeFamily, Model};
use boomdyn::simulation::RunResult;
use boomdyn::solve::{Method, OutputGrid, SolverSettings};
use boomdyn::study::preset;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::hint::black_box;
use std::time::Duration;

/// A chain of `booms` booms of 8 m with `modes` modes each and one cylinder per boom.
fn chain(booms: usize, modes: usize) -> (Arm, Vec<f64>) {
    let mut arm = Arm::seed(modes, [2e4, 2e4]);
    let law = arm.cylinders[1].law;
    while arm.booms.len() < booms {
        let k = arm.booms.len();
        arm.booms.push(Boom {
            length: 6.0,
            mass: 400.0,
            bending_stiffness: 3e8,
            modes,
            mode_family: ModeFamily::PinnedPinnedSine,
            damping_ratio: 0.0,
            correction_modes: false,
            section: None,
        });
        arm.cylinders.push(Cylinder {
            base: Attachment::Boom {
                boom: k - 1,
                abscissa: arm.booms[k - 1].length - 1.5,
            },
            rod: Attachment::Boom {
                boom: k,
                abscissa: 0.8,
            },
            law,
            locked_stiffness: 1.2e7,
            drive: boomdyn::model::Drive::Passive {},
        });
    }
    let pose = (0..booms)
        .map(|k| if k % 2 == 0 { 2.0 } else { 0.5 })
        .collect();
    (arm, pose)
}

fn accelerations(c: &mut Criterion) {
    let mut group = c.benchmark_group("accelerations");
    let mut cases: Vec<(String, usize, usize)> = vec![("n2_modes2".into(), 2, 2)];
    for modes in [4, 8, 16, 32] {
        cases.push((format!("n2_modes{modes}"), 2, modes));
    }
    for booms in [3, 4, 6] {
        cases.push((format!("n{booms}_modes2"), booms, 2));
    }
    cases.push(("n6_modes32".into(), 6, 32));
    for (name, booms, modes) in cases {
        let (arm, pose) = chain(booms, modes);
        for formulation in [Formulation::Paper, Formulation::Full] {
            let model = Model::compile(&arm, formulation).unwrap();
            let nz = model.coordinates();
            let mut ws = Workspace::new(&model);
            let mut z = vec![1e-4; nz];
            z[..booms].copy_from_slice(&pose);
            let zd = vec![1e-2; nz];
            let mut acc = vec![0.0; nz];
            group.bench_function(BenchmarkId::new(formulation.name(), &name), |b| {
                b.iter(|| {
                    assert!(rhs(
                        &model,
                        black_box(&z),
                        black_box(&zd),
                        &mut ws,
                        &mut acc
                    ));
                    black_box(&acc);
                })
            });
            // The specialized program of the same model at the same state, beside it.
            if let Some(mut program) = program(&model, &z, &zd) {
                let id = BenchmarkId::new(format!("{}_program", formulation.name()), &name);
                group.bench_function(id, |b| {
                    b.iter(|| {
                        assert!(program(black_box(&z), black_box(&zd), &mut acc));
                        black_box(&acc);
                    })
                });
            }
        }
    }
    group.finish();
}

/// `hold`, 10 s, paper, dop853 at rtol 1e-6 (atol 1e-9), samples every 1 ms, with the generic
/// right-hand side and with programs, alternated in one group.
fn hold_programs(c: &mut Criterion) {
    let mut scenario = preset("hold").unwrap();
    scenario.time.t_end = 10.0;
    scenario.time.dt_out = 1e-3;
    let case = Case::new(&scenario, Formulation::Paper).unwrap();
    let grid = OutputGrid {
        t_end: 10.0,
        dt_out: 1e-3,
    };
    let settings = dop853_at_1e6();
    let mut group = c.benchmark_group("hold_programs");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5));
    for on in [false, true] {
        let name = if on { "program" } else { "generic" };
        group.bench_function(name, |b| {
            b.iter(|| {
                set_programs(on);
                let result = case.simulate(grid, &settings);
                set_programs(true);
                black_box(result.statistics)
            })
        });
    }
    group.finish();
}

/// DOP853 at rtol 1e-6 (atol 1e-9), the tolerance of the `hold` target.
fn dop853_at_1e6() -> SolverSettings {
    SolverSettings {
        method: Method::Dop853,
        rtol: 1e-6,
        atol: 1e-9,
        ..SolverSettings::default()
    }
}

/// DOP853's own cost: six undamped oscillators at the seed arm's modal frequencies (74-297 Hz,
/// 12 states, as `hold`), 5 s, rtol 1e-6, with samples every 0.5 ms (a sweep case's grid) and
/// every 10 ms; the right-hand side is 12 operations, so the time is the method's stage sums,
/// error estimates, dense output and samples.
fn dop853_arithmetic(c: &mut Criterion) {
    let frequencies = [0.0, 0.0, 74.0, 80.0, 200.0, 297.0];
    let settings = dop853_at_1e6();
    let mut group = c.benchmark_group("dop853_arithmetic");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(3));
    for (name, dt_out) in [
        ("oscillators_5s_0.5ms", 5e-4),
        ("oscillators_5s_10ms", 1e-2),
    ] {
        let grid = OutputGrid { t_end: 5.0, dt_out };
        group.bench_function(name, |b| {
            b.iter(|| black_box(dop853_oscillators(&frequencies, grid, &settings)))
        });
    }
    group.finish();
}

/// Time `run` for every method at every rtol (atol = rtol * 1e-3), in one group of `c`.
fn methods_at_tolerances(
    c: &mut Criterion,
    name: &str,
    base: SolverSettings,
    methods: &[Method],
    rtols: &[f64],
    run: impl Fn(&SolverSettings) -> RunResult,
) {
    let mut group = c.benchmark_group(name);
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5));
    for &rtol in rtols {
        for &method in methods {
            let settings = SolverSettings {
                method,
                rtol,
                atol: rtol * 1e-3,
                ..base
            };
            group.bench_function(
                BenchmarkId::new(method.name(), format!("rtol{rtol:e}")),
                |b| {
                    b.iter(|| {
                        let result = run(&settings);
                        assert!(result.failure.is_none(), "{:?}", result.failure);
                        black_box(result.statistics)
                    })
                },
            );
        }
    }
    group.finish();
}

/// The `hold` case, 10 s, paper formulation, dense output every 1 ms.
fn hold(c: &mut Criterion, name: &str, damping_ratio: f64) {
    let mut scenario = preset("hold").unwrap();
    for b in &mut scenario.booms {
        b.damping_ratio = damping_ratio;
    }
    scenario.time.t_end = 10.0;
    scenario.time.dt_out = 1e-3;
    // The passive cylinders hold their initial lengths: the bare integration of the arm.
    let case = Case::new(&scenario, Formulation::Paper).unwrap();
    let grid = OutputGrid {
        t_end: 10.0,
        dt_out: 1e-3,
    };
    methods_at_tolerances(
        c,
        name,
        scenario.solver,
        &Method::ALL,
        &[1e-4, 1e-6, 1e-8],
        |settings| case.simulate(grid, settings),
    );
}

/// The hydraulic `luffing` manoeuvre (full formulation, 2 % damping, 12.5 s): a stable, damped
/// arm where the explicit method's step is bounded by stability, so the stiff one should win.
fn luffing(c: &mut Criterion) {
    let scenario = preset("luffing").unwrap();
    let case = Case::new(&scenario, Formulation::Full).unwrap();
    let grid = OutputGrid {
        t_end: scenario.time.t_end,
        dt_out: 1e-2,
    };
    methods_at_tolerances(
        c,
        "luffing_full_damping2pct",
        scenario.solver,
        &[Method::Dop853, Method::Esdirk34, Method::Esdirk547],
        &[1e-4, 1e-5, 1e-6],
        |settings| case.simulate(grid, settings),
    );
}

fn hold_undamped(c: &mut Criterion) {
    hold(c, "hold_paper_10s", 0.0);
}

fn hold_damped(c: &mut Criterion) {
    hold(c, "hold_paper_10s_damping2pct", 0.02);
}

criterion_group!(
    benches,
    accelerations,
    dop853_arithmetic,
    hold_programs,
    hold_undamped,
    hold_damped,
    luffing
);
criterion_main!(benches);
