//! `Gait::targets` allocates nothing: counted by a wrapping global allocator.

mod common;

use dyret::gait::{Complexity, Gait, Genotype, JointTargets, LegExtensions};

use common::counting_alloc::{allocations, Counting};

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
