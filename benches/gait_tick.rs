//! µs per gait tick: joint targets for all 12 joints (spline + wag + IK for 4 legs) at one instant.
use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use dyret::gait::{Complexity, Gait, Genotype, JointTargets, LegExtensions};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn gait_tick(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let genes: Vec<f64> = (0..16).map(|_| rng.random()).collect();
    let Ok(genotype) = Genotype::from_slice(&genes) else {
        return;
    };
    let Ok(complexity) = Complexity::new(1.0) else {
        return;
    };
    let gait = Gait::new(&genotype, complexity, LegExtensions::default());
    let mut out = JointTargets::default();
    let mut t_s = 0.0;
    c.bench_function("gait tick (12 joints)", |b| {
        b.iter(|| {
            // 100 Hz ticks, so the legs sweep through stance and swing.
            t_s += 0.01;
            gait.targets(black_box(t_s), &mut out);
            black_box(&out);
        })
    });
    c.bench_function("gait phenotype build", |b| {
        b.iter(|| Gait::new(black_box(&genotype), complexity, LegExtensions::default()))
    });
}

criterion_group!(benches, gait_tick);
criterion_main!(benches);
