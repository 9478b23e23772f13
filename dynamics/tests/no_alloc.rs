//! The inference path allocates nothing per call after warm-up, shown with a counting allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use dynamics::infer::{LstmInference, MlpInference};
use dynamics::{Lstm, Mlp, Params};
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

#[test]
fn batched_forward_allocates_nothing_after_warm_up() {
    let rng = &mut StdRng::seed_from_u64(0);
    let mlp = Mlp::new(26, &[64, 64, 64], 20);
    let params: Params<f32> = mlp.init(rng);
    let lstm = Lstm::new(26, 32, 2, 20);
    let lstm_params: Params<f32> = lstm.init(rng);
    let rows = 1000;
    let x = vec![0.1f32; rows * 26];
    let mut out = vec![0.0f32; rows * 20];
    let mut mlp_inf = MlpInference::new(&mlp, &params);
    let mut lstm_inf = LstmInference::new(&lstm, &lstm_params);
    // Run inside the pool, as the planner does: jobs then go to the workers' own deques.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let counted = pool.install(|| {
        // Each worker's one-time initializations first (its first steal registers it with
        // crossbeam-epoch, its first product fills faer's thread-local GEMM pages): traced in
        // adapt/tests/no_alloc.rs, outside every call measured here.
        rayon::broadcast(|_| {
            let mut own = MlpInference::new(&mlp, &params);
            own.forward(&x[..8 * 26], &mut vec![0.0; 8 * 20]);
            rayon::join(|| (), || ());
        });
        mlp_inf.forward(&x, &mut out);
        lstm_inf.reset(rows, &[], &[]);
        lstm_inf.step(&x, &mut out);
        // The fewest over three rounds: libtest's main thread, recording the running test, can
        // allocate once while the first round runs; an allocation per call shows in every round.
        (0..3)
            .map(|_| {
                let before = ALLOCATIONS.load(Ordering::SeqCst);
                for _ in 0..20 {
                    mlp_inf.forward(&x, &mut out);
                    lstm_inf.reset(rows, &[], &[]);
                    lstm_inf.step(&x, &mut out);
                }
                ALLOCATIONS.load(Ordering::SeqCst) - before
            })
            .min()
            .unwrap()
    });
    assert_eq!(counted, 0, "{counted} heap allocations in 20 warm calls");
    // The counter does see allocations: the graph path allocates on every op.
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let _ = mlp.forward(&params.vars, &dynamics::Var::constant(dynamics::Tensor::zeros((4, 26))));
    assert!(ALLOCATIONS.load(Ordering::SeqCst) > before);
    assert!(out.iter().all(|v| v.is_finite()));
}
