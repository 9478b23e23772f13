//! Criterion twin of `limber bench mpc` (random shooting, CEM, iCEM, MPPI at 2500 × 15; random
//! shooting also in bf16 where the CPU has AMX).

use criterion::{criterion_group, criterion_main, Criterion};
use dynamics::infer::Precision;
use mpc::PlannerKind;
use runlib::bench::{peer_mlp_dynamics, MpcWorkload};

fn mpc(c: &mut Criterion) {
    let mut group = c.benchmark_group("mpc 2500x15 3x512");
    group.sample_size(10);
    for name in ["rs", "cem", "icem", "mppi"] {
        let kind: PlannerKind = name.parse().unwrap();
        let model = peer_mlp_dynamics(20, 6, &[512, 512, 512], Precision::F32).unwrap();
        let mut w = MpcWorkload::new(model, kind, 2500, 15);
        group.bench_function(name, |b| b.iter(|| w.run()));
    }
    if let Ok(model) = peer_mlp_dynamics(20, 6, &[512, 512, 512], Precision::Bf16) {
        let mut w = MpcWorkload::new(model, PlannerKind::RandomShooting, 2500, 15);
        group.bench_function("rs bf16", |b| b.iter(|| w.run()));
    }
    group.finish();
}

criterion_group!(benches, mpc);
criterion_main!(benches);
