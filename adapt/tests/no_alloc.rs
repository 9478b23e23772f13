//! Planning allocates nothing per plan after warm-up, with the real MLP and LSTM planning models,
//! shown with a counting allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use adapt::model::{LstmDynamics, MlpDynamics, Scaling};
use dynamics::infer::Precision;
use dynamics::{Lstm, Mlp};
use mpc::{BatchDynamics, Cem, CemConfig, Mppi, MppiConfig, Planner, RandomShooting};
use rand::rngs::StdRng;
use rand::SeedableRng;

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

type RewardFn = fn(&[f32], &[f32], &[f32], &mut [f32]);

fn reward(_s: &[f32], a: &[f32], n: &[f32], out: &mut [f32]) {
    for (r, o) in out.iter_mut().enumerate() {
        *o = n[r * 20] - 0.05 * a[r * 6..(r + 1) * 6].iter().map(|x| x * x).sum::<f32>();
    }
}

/// Allocations in 10 plans after 2 warm-up plans, the fewest over 3 rounds: a one-time lazy
/// initialization in a rayon worker that joins late (seen once in CI) shows in one round only,
/// while an allocation per plan shows in every round.
fn allocations<D: BatchDynamics, P: Planner<D, RewardFn>>(model: &D, planner: &mut P) -> usize {
    let r: RewardFn = reward;
    let state = vec![0.1f32; 20];
    for _ in 0..2 {
        planner.plan(model, &r, &state);
    }
    (0..3)
        .map(|_| {
            let before = ALLOCATIONS.load(Ordering::SeqCst);
            for _ in 0..10 {
                assert!(planner.plan(model, &r, &state).predicted_return.is_finite());
            }
            ALLOCATIONS.load(Ordering::SeqCst) - before
        })
        .min()
        .unwrap()
}

#[test]
fn planners_allocate_nothing_per_plan_after_warm_up() {
    let rng = &mut StdRng::seed_from_u64(0);
    let net = Mlp::new(26, &[64, 64], 20);
    let params = net.init(rng);
    let mlp = MlpDynamics::new(&net, &params, Scaling::identity(20, 6));
    // bf16 on AMX where the CPU has it.
    let bf16 = MlpDynamics::with_precision(&net, &params, Scaling::identity(20, 6), Precision::Bf16).ok();
    let net = Lstm::new(26, 32, 2, 20);
    let params = net.init(rng);
    let lstm = LstmDynamics::new(&net, &params, Scaling::identity(20, 6));
    let lstm_bf16 = LstmDynamics::with_precision(&net, &params, Scaling::identity(20, 6), Precision::Bf16).ok();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    pool.install(|| {
        let mut counts = vec![
            ("rs/mlp", allocations(&mlp, &mut RandomShooting::new(700, 5, 6, 0))),
            (
                "cem/mlp",
                allocations(&mlp, &mut Cem::new(CemConfig::cem(300, 5, 3), 6, 0)),
            ),
            (
                "icem/mlp",
                allocations(&mlp, &mut Cem::new(CemConfig::icem(300, 5, 3), 6, 0)),
            ),
            (
                "mppi/mlp",
                allocations(&mlp, &mut Mppi::new(MppiConfig::new(300, 5), 6, 0)),
            ),
            ("rs/lstm", allocations(&lstm, &mut RandomShooting::new(700, 5, 6, 0))),
        ];
        if let (Some(mlp), Some(lstm)) = (&bf16, &lstm_bf16) {
            counts.push(("rs/mlp bf16", allocations(mlp, &mut RandomShooting::new(700, 5, 6, 0))));
            counts.push((
                "rs/lstm bf16",
                allocations(lstm, &mut RandomShooting::new(700, 5, 6, 0)),
            ));
        }
        for (name, n) in counts {
            assert_eq!(n, 0, "{name}: {n} heap allocations in 10 warm plans");
        }
    });
    // The counter does see allocations.
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let _ = RandomShooting::<()>::new(10, 2, 6, 0);
    assert!(ALLOCATIONS.load(Ordering::SeqCst) > before);
}
