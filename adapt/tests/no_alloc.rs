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
/// With `LIMBER_ALLOC_TRACE=1`, where each counted allocation came from (thread and backtrace).
static TRACES: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(vec![]);
static TRACING: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

thread_local! {
    /// Set while a backtrace is taken, whose own allocations are neither counted nor traced.
    static IN_TRACE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

fn count() {
    if IN_TRACE.with(|t| t.get()) {
        return;
    }
    ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
    if TRACING.load(Ordering::Relaxed) {
        IN_TRACE.with(|t| t.set(true));
        let thread = std::thread::current().name().unwrap_or("unnamed").to_string();
        let trace = format!("thread {thread}:\n{}", std::backtrace::Backtrace::force_capture());
        if let Ok(mut t) = TRACES.lock() {
            t.push(trace);
        }
        IN_TRACE.with(|t| t.set(false));
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, size: usize) -> *mut u8 {
        count();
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

/// Allocations in 10 plans after 2 warm-up plans, the fewest over 3 rounds.
///
/// What allocated in the rounds of 40 runs beside two busy processes, traced with
/// `LIMBER_ALLOC_TRACE=1` (docs/guides/reliability.md): libtest's main thread recording the running
/// test (52 allocations), and on a rayon worker that took no part in the warm-up, three one-time
/// initializations: its job FIFO when the thread starts late (rayon's `main_loop`, 27), its
/// crossbeam-epoch registration on its first steal (27), faer's GEMM page buffer on its first
/// product (private-gemm-x86's thread-local, 27). Nothing of the planners or models. So every
/// worker first does a product and a steal (below), and the fewest over rounds drops the harness.
fn allocations<D: BatchDynamics + Sync, P: Planner<D, RewardFn>>(model: &D, planner: &mut P) -> usize {
    let r: RewardFn = reward;
    let state = vec![0.1f32; 20];
    rayon::broadcast(|_| {
        let mut ws = model.workspace(8);
        let mut next = vec![0.0f32; 8 * model.state_dim()];
        model.begin(&mut ws);
        model.predict(&mut ws, &[0.1; 8 * 20], &[0.1; 8 * 6], &mut next);
        rayon::join(|| (), || ());
    });
    for _ in 0..2 {
        planner.plan(model, &r, &state);
    }
    let trace = std::env::var("LIMBER_ALLOC_TRACE").is_ok();
    let rounds: Vec<usize> = (0..3)
        .map(|_| {
            TRACING.store(trace, Ordering::SeqCst);
            let before = ALLOCATIONS.load(Ordering::SeqCst);
            for _ in 0..10 {
                assert!(planner.plan(model, &r, &state).predicted_return.is_finite());
            }
            let n = ALLOCATIONS.load(Ordering::SeqCst) - before;
            TRACING.store(false, Ordering::SeqCst);
            n
        })
        .collect();
    if trace && rounds.iter().any(|&n| n > 0) {
        eprintln!("allocations per round: {rounds:?}");
        for t in TRACES.lock().unwrap().drain(..) {
            eprintln!("{t}");
        }
    }
    rounds.into_iter().min().unwrap()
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
