//! Benchmarks of the right-hand side and of every method on the `hold` case, side by side in one
//! run so that ratios are meaningful on a shared machine.
//!
//! `cargo bench -p boomdyn --bench solvers`

use boomdyn::io::preset;
use boomdyn::model::{Formulation, Model};
use boomdyn::simulation::simulate;
use boomdyn::solve::{Method, OutputGrid};
use boomdyn::Workspace;
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use std::time::Duration;

fn rhs(c: &mut Criterion) {
    let prepared = preset("hold").unwrap().prepare("hold").unwrap();
    let mut group = c.benchmark_group("accelerations_n2_modes2");
    for formulation in [Formulation::Paper, Formulation::Full] {
        let model = Model::compile(&prepared.arm, formulation).unwrap();
        let mut ws = Workspace::new(&model);
        let nz = model.coordinates();
        let mut x = prepared.initial_state(&model);
        x[2] = 1e-4;
        x[nz + 2] = 1e-2;
        let mut acc = vec![0.0; nz];
        group.bench_function(formulation.name(), |b| {
            b.iter(|| {
                model
                    .accelerations(black_box(&x[..nz]), black_box(&x[nz..]), &mut ws, &mut acc)
                    .unwrap();
                black_box(&acc);
            })
        });
    }
    group.finish();
}

fn hold_one_second(c: &mut Criterion) {
    let mut group = c.benchmark_group("hold_paper_1s_rtol1e-6");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(10));
    let mut prepared = preset("hold").unwrap().prepare("hold").unwrap();
    prepared.grid = OutputGrid {
        t_end: 1.0,
        dt_out: 1e-3,
    };
    let model = Model::compile(&prepared.arm, Formulation::Paper).unwrap();
    let x0 = prepared.initial_state(&model);
    for method in Method::ALL {
        let mut settings = prepared.solver;
        settings.method = method;
        group.bench_function(method.name(), |b| {
            b.iter(|| {
                let run = simulate(&model, &x0, prepared.grid, &settings, &mut |_| {});
                assert!(run.failure.is_none());
                black_box(run.statistics)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, rhs, hold_one_second);
criterion_main!(benches);
