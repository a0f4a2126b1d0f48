//! The internal loads of one output sample (every section of every boom, the pins and the
//! chassis), as the design checks of every run and every sweep case evaluate them: the generic
//! code and the traced kernel side by side; and the whole design assessment of a run (the
//! loads of every sample, the envelope, the stability and the checks).
//!
//! `cargo bench -p boomdyn --features internals --bench loads`

use boomdyn::analysis::checks::assess;
use boomdyn::analysis::loads::{LoadSampler, DEFAULT_SECTIONS};
use boomdyn::internals::set_programs;
use boomdyn::study::preset;
use boomdyn::study::run::{quiet, run};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

/// One sample of `hold` (0.5 ms samples over 1 s, cycled through): the loads a sweep case
/// evaluates 10 000 times.
fn sample(c: &mut Criterion) {
    let mut group = c.benchmark_group("loads");
    for name in ["hold", "knuckle"] {
        let mut scenario = preset(name).unwrap();
        scenario.time.t_end = 1.0;
        scenario.time.dt_out = 5e-4;
        let outcome = run(&scenario, name, &mut quiet).unwrap();
        let results = &outcome.run.results;
        for kernel in [false, true] {
            set_programs(kernel);
            let mut sampler = LoadSampler::new(&outcome.model, DEFAULT_SECTIONS);
            set_programs(true);
            // The kernel compiles aside from the first sample on; criterion's warm-up (3 s)
            // is far longer.
            let mut i = 0;
            let id = format!("{name}_{}", if kernel { "kernel" } else { "generic" });
            group.bench_function(id, |b| {
                b.iter(|| {
                    i = (i + 1) % results.len();
                    black_box(sampler.sample(results, black_box(i)).chassis_moment)
                })
            });
        }
    }
    group.finish();
}

/// The assessment of a `hold` run of 1 s with 0.5 ms samples (2 001 samples: a fifth of a
/// sweep case's), the kernel compiled as in every sweep case after the first.
fn assessment(c: &mut Criterion) {
    let mut group = c.benchmark_group("assess");
    let mut scenario = preset("hold").unwrap();
    scenario.time.t_end = 1.0;
    scenario.time.dt_out = 5e-4;
    let outcome = run(&scenario, "hold", &mut quiet).unwrap();
    let sections: Vec<_> = scenario.booms.iter().map(|b| b.section).collect();
    group.bench_function("hold_1s", |b| {
        b.iter(|| {
            black_box(assess(
                &outcome.model,
                &outcome.run.results,
                &outcome.metrics,
                &scenario.checks,
                scenario.stability.as_ref(),
                &sections,
            ))
        })
    });
    group.finish();
}

criterion_group!(benches, sample, assessment);
criterion_main!(benches);
