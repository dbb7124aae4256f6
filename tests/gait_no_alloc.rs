//! `Gait::targets` allocates nothing: counted by a wrapping global allocator.
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use dyret::gait::{Complexity, Gait, Genotype, JointTargets, LegExtensions};

struct Counting;

thread_local! {
    // Per thread, so the test harness's own threads do not count.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

// SAFETY: forwards every call unchanged to the system allocator; only counts allocations.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn targets_do_not_allocate() {
    let genes: Vec<f64> = (0..18).map(|i| (i as f64 * 0.37) % 1.0).collect();
    let genotype = Genotype::from_slice(&genes).unwrap();
    let gait = Gait::new(
        &genotype,
        Complexity::new(0.7).unwrap(),
        LegExtensions::default(),
    );
    let mut out = JointTargets::default();
    let before = allocations();
    let mut sum = 0.0;
    for k in 0..10_000 {
        gait.targets(k as f64 * 0.003, &mut out);
        sum += out.joints_rad[k % 12];
    }
    let after = allocations();
    assert!(sum.is_finite());
    assert_eq!(after - before, 0, "targets() allocated");
    // Building the phenotype does not allocate either (fixed-size tables).
    let before = allocations();
    let again = Gait::new(
        &genotype,
        Complexity::new(0.7).unwrap(),
        LegExtensions::default(),
    );
    assert_eq!(allocations() - before, 0);
    assert_eq!(again, gait);
    // The counter does count (so the zeros above mean something).
    let before = allocations();
    let v = std::hint::black_box(vec![1u8; 16]);
    assert_eq!(allocations() - before, 1);
    drop(v);
}
