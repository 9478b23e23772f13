//! Criterion twin of `limber bench env`: the env against a bare mj_step loop, same trajectory.

use criterion::{criterion_group, criterion_main, Criterion};
use envs::EnvKind;
use runlib::bench::EnvWorkload;

fn env(c: &mut Criterion) {
    for kind in [EnvKind::Cheetah, EnvKind::Ant, EnvKind::Arm] {
        let mut w = EnvWorkload::new(kind, 1000).expect("env loads");
        let mut group = c.benchmark_group(format!("{kind} 1000 steps"));
        group.bench_function("env", |b| b.iter(|| w.run_env()));
        group.bench_function("raw mj_step", |b| b.iter(|| w.run_raw()));
        group.finish();
    }
}

criterion_group!(benches, env);
criterion_main!(benches);
