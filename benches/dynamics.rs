//! Criterion twins of `limber bench model` and `limber bench meta-grad` (same workloads).

use criterion::{criterion_group, criterion_main, Criterion};
use dynamics::meta::Order;
use runlib::bench::{MetaGradWorkload, ModelWorkload};

fn model(c: &mut Criterion) {
    let mut w = ModelWorkload::new(2500, 20, 6, &[512, 512, 512]);
    c.bench_function("model forward 2500 rows 3x512", |b| b.iter(|| w.run()));
}

fn meta_grad(c: &mut Criterion) {
    let mut group = c.benchmark_group("meta-grad 32 tasks M=K=32 3x512");
    group.sample_size(10);
    for (name, order) in [("order 2", Order::Second), ("order 1", Order::First)] {
        let w = MetaGradWorkload::new(32, 32, 32, 20, 6, &[512, 512, 512], order);
        group.bench_function(name, |b| b.iter(|| w.run()));
    }
    group.finish();
}

criterion_group!(benches, model, meta_grad);
criterion_main!(benches);
