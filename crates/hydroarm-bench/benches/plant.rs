//! Cost of one model evaluation and one RK4 step.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use hydroarm_plant::{Plant, PlantParams, State, Vector2};

fn bench(c: &mut Criterion) {
    let plant = Plant::new(PlantParams::default()).unwrap();
    let state = State::from_array([0.4, -0.3, 1.2, -2.5]);
    let tau = Vector2::new(3.0, -1.0);
    let d = Vector2::new(0.5, 0.2);
    c.bench_function("derivative", |b| {
        b.iter(|| plant.derivative(black_box(&state), black_box(&tau), black_box(&d)))
    });
    c.bench_function("rk4_step", |b| {
        b.iter(|| {
            plant.rk4_step(
                black_box(&state),
                black_box(&tau),
                black_box(&d),
                black_box(1e-4),
            )
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
