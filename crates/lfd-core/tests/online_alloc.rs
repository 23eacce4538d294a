//! The online planner allocates nothing per tick after construction (issue 12): a counting
//! global allocator (per test binary, hence this file of its own) counts 0 allocations over
//! 1000 ticks with 10 moving obstacles of two classes and phase stopping. It counts the
//! allocations of the thread that runs the ticks (the planner's step is single-threaded), not
//! those the test harness's own threads may make meanwhile (which made it flaky under load).

use lfd_core::mpc::MpcParams;
use lfd_core::online::OnlinePlanner;
use lfd_core::reward::Reward;
use nalgebra::DMatrix;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static COUNT: AtomicUsize = AtomicUsize::new(0);
thread_local! {
    /// Whether this thread's allocations are counted (const-initialised: no allocation).
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

fn armed() -> bool {
    ARMED.try_with(Cell::get).unwrap_or(false)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if armed() {
            COUNT.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if armed() {
            COUNT.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if armed() {
            COUNT.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn no_allocation_per_tick() {
    let t_len = 1001;
    let dt = 0.001;
    let nom = DMatrix::from_fn(t_len, 2, |t, k| {
        let x = 0.2 * t as f64 / (t_len - 1) as f64;
        if k == 0 {
            x
        } else {
            0.01 * (x * 10.0).sin()
        }
    });
    let rw = Reward::new(
        vec![200.0, 200.0],
        vec![
            ("marker".into(), vec![475.8, 8576.3]),
            ("box".into(), vec![300.0, 5000.0]),
        ],
    )
    .unwrap();
    let params = MpcParams::default()
        .with_horizon(20)
        .unwrap()
        .with_d_bounds(Some((vec![-0.03], vec![0.03])))
        .unwrap();
    let n = 10;
    let mut op = OnlinePlanner::new(&nom, &rw, &params, n, dt).unwrap();
    let mut pos = vec![0.0; 2 * n];
    let mut vel = vec![0.0; 2 * n];
    let classes: Vec<usize> = (0..n).map(|j| j % 2).collect();
    let mut actual = [0.0; 2];
    let mut traj = vec![0.0; 20 * 2 * n];
    let mut ticks = 0;
    let mut advanced = 0;
    let mut iterations = 0;
    COUNT.store(0, Ordering::SeqCst);
    ARMED.with(|a| a.set(true));
    for tick in 0..1000 {
        let time = tick as f64 * dt;
        for j in 0..n {
            // markers crossing the path on conveyors and moving along it, off the path's line
            let x0 = 0.02 + 0.016 * j as f64;
            let side = if j % 2 == 0 { 1.0 } else { -1.0 };
            vel[2 * j] = if j % 3 == 0 { 0.02 } else { 0.0 };
            vel[2 * j + 1] = if j % 3 == 0 { 0.0 } else { -side * 0.01 };
            pos[2 * j] = x0 + vel[2 * j] * time;
            pos[2 * j + 1] = side * 0.015 + 0.0013 * j as f64 + vel[2 * j + 1] * time;
        }
        // the actor lags its command a little (phase stopping at work)
        let x = op.position();
        actual[0] = x[0] - 0.0005;
        actual[1] = x[1];
        // every other tick the same prediction as a trajectory of 20 samples
        let s = if tick % 2 == 0 {
            op.step(&pos, Some(&classes), Some(&vel), Some(&actual))
                .unwrap()
        } else {
            for k in 1..=20 {
                for i in 0..2 * n {
                    traj[(k - 1) * 2 * n + i] = pos[i] + k as f64 * (dt * vel[i]);
                }
            }
            op.step_with_trajectory(&pos, Some(&classes), &traj, Some(&actual))
                .unwrap()
        };
        ticks += 1;
        advanced += s.advanced as usize;
        iterations += s.iterations;
    }
    ARMED.with(|a| a.set(false));
    let count = COUNT.load(Ordering::SeqCst);
    assert_eq!(ticks, 1000);
    // the ticks did work: most advanced (a few held by phase stopping), with Newton iterations
    assert!(advanced > 500 && advanced < 1000, "advanced {advanced}");
    assert!(iterations > advanced, "iterations {iterations}");
    assert_eq!(count, 0, "{count} allocations over 1000 ticks");
}
