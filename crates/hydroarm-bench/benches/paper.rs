//! One 20 s paper-scenario run of the proposed controller (200,000 ticks),
//! of the ESO comparison and of two classical baselines beside it, batched
//! stepping, and the batched kernel on each instruction set the CPU has
//! (same bits, different speed).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use hydroarm_control::BaselineConfig;
use hydroarm_env::{evaluate, Buffers, Control, EnvConfig, EvaluateConfig, InstructionSet, VecEnv};

fn paper(c: &mut Criterion) {
    let mut group = c.benchmark_group("paper");
    group.sample_size(10);
    for name in ["fteso-gftsmc", "eso-gftsmc", "fteso-pid", "none-ctc"] {
        let config = EvaluateConfig {
            baseline: BaselineConfig::from_name(name).unwrap(),
            ..Default::default()
        };
        group.bench_function(format!("evaluate_20s/{name}"), |b| {
            b.iter(|| evaluate(black_box(&config)).unwrap())
        });
    }
    group.finish();
}

fn vec_env(c: &mut Criterion) {
    let mut group = c.benchmark_group("vec_env");
    group.sample_size(10);
    for (n, frame_skip) in [(1usize, 1u32), (1, 100), (256, 100)] {
        for control in [Control::Direct, Control::Residual] {
            // One thread, as every run of this bench since it was written.
            let config = EnvConfig {
                control,
                frame_skip,
                num_threads: 1,
                ..EnvConfig::default()
            };
            let mut env = VecEnv::new(config, n).unwrap();
            let mut buf = Buffers::for_env(&env);
            env.reset(Some(0), None, None, buf.outputs()).unwrap();
            let actions = vec![0.0; 2 * n];
            group.bench_function(format!("step/{control:?}/n{n}/skip{frame_skip}"), |b| {
                b.iter(|| env.step(black_box(&actions), buf.outputs()).unwrap())
            });
        }
    }
    group.finish();
}

fn instruction_sets(c: &mut Criterion) {
    let mut group = c.benchmark_group("instruction_set");
    group.sample_size(10);
    let n = 1024;
    for isa in InstructionSet::ALL[1..]
        .iter()
        .filter(|isa| isa.is_supported())
    {
        let config = EnvConfig {
            control: Control::Residual,
            instruction_set: *isa,
            num_threads: 1,
            ..EnvConfig::default()
        };
        let mut env = VecEnv::new(config, n).unwrap();
        let mut buf = Buffers::for_env(&env);
        env.reset(Some(0), None, None, buf.outputs()).unwrap();
        let actions = vec![0.0; 2 * n];
        group.bench_function(format!("step/residual/n{n}/skip100/{}", isa.name()), |b| {
            b.iter(|| env.step(black_box(&actions), buf.outputs()).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, paper, vec_env, instruction_sets);
criterion_main!(benches);
