//! `Env::step` and `Env::reset` do not allocate (on the Rust heap; MuJoCo's own step works in the
//! arena of its `mjData`): a counting global allocator watches them for every registered env.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use dail_actor::env::{make_env, ActionSpace, ENV_IDS};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static WATCHING: Cell<bool> = const { Cell::new(false) };
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if WATCHING.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if WATCHING.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn step_and_reset_do_not_allocate() {
    for id in ENV_IDS {
        let mut env = make_env(id).unwrap();
        let spec = env.spec().clone();
        let mut rng = StdRng::seed_from_u64(1);
        let mut obs = vec![0.0f32; spec.obs_dim];
        let n = spec.action_space.dim();
        let actions: Vec<Vec<f32>> = (0..300)
            .map(|_| match &spec.action_space {
                ActionSpace::Discrete(k) => vec![rng.gen_range(0..*k) as f32],
                ActionSpace::Box { low, high } => {
                    (0..n).map(|j| rng.gen_range(low[j]..=high[j])).collect()
                }
            })
            .collect();
        env.reset(&mut rng, &mut obs);
        ALLOCATIONS.store(0, Ordering::Relaxed);
        WATCHING.with(|w| w.set(true));
        for a in &actions {
            let r = env.step(a, &mut obs).unwrap();
            if r.terminated || r.truncated {
                env.reset(&mut rng, &mut obs);
            }
        }
        env.reset(&mut rng, &mut obs);
        WATCHING.with(|w| w.set(false));
        assert_eq!(ALLOCATIONS.load(Ordering::Relaxed), 0, "{id} allocated");
    }
}
