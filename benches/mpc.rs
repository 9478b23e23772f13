//! Criterion twin of `limber bench mpc` (random shooting, CEM, iCEM, MPPI at 2500 × 15).

use criterion::{criterion_group, criterion_main, Criterion};
use limber::bench::{peer_mlp_dynamics, MpcWorkload, PlannerKind};

fn mpc(c: &mut Criterion) {
    let mut group = c.benchmark_group("mpc 2500x15 3x512");
    group.sample_size(10);
    for name in ["rs", "cem", "icem", "mppi"] {
        let kind: PlannerKind = name.parse().unwrap();
        let mut w = MpcWorkload::new(peer_mlp_dynamics(20, 6, &[512, 512, 512]), kind, 2500, 15);
        group.bench_function(name, |b| b.iter(|| w.run()));
    }
    group.finish();
}

criterion_group!(benches, mpc);
criterion_main!(benches);
