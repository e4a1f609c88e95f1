//! Sampling never allocates: a counting global allocator watches every
//! reference and disturbance kind while it is sampled.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use hydroarm_scenario::{
    stream_rng, BiasConfig, DisturbanceConfig, ImpulsesConfig, MultiSineConfig,
    OrnsteinUhlenbeckConfig, PointToPointConfig, RandomSplineConfig, ReferenceConfig, Scenario,
    ScenarioConfig, SinesConfig,
};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts on the side.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn sampling_does_not_allocate() {
    let references = [
        ReferenceConfig::Paper {},
        ReferenceConfig::MultiSine(MultiSineConfig::default()),
        ReferenceConfig::RandomSpline(RandomSplineConfig::default()),
        ReferenceConfig::PointToPoint(PointToPointConfig::default()),
    ];
    let disturbance = DisturbanceConfig::Sum {
        terms: vec![
            DisturbanceConfig::Paper {},
            DisturbanceConfig::Sines(SinesConfig::default()),
            DisturbanceConfig::OrnsteinUhlenbeck(OrnsteinUhlenbeckConfig::default()),
            DisturbanceConfig::Impulses(ImpulsesConfig {
                rate: 5.0,
                ..Default::default()
            }),
            DisturbanceConfig::Bias(BiasConfig::default()),
        ],
    };
    for reference in references {
        let config = ScenarioConfig {
            reference,
            disturbance: disturbance.clone(),
            current: serde_json::from_str(
                r#"{"kind": "sum", "terms": [{"kind": "constant"}, {"kind": "sines", "count": 1, "amplitude": [0, 0.3]},
                    {"kind": "ornstein_uhlenbeck", "sigma": [0.1, 0.1]}]}"#,
            )
            .unwrap(),
        };
        let built = allocations();
        let mut scenario = Scenario::new(&config, 10.0, &mut stream_rng(1, 2)).unwrap();
        let before = allocations();
        assert!(before > built, "the counter sees the build's allocations");
        let mut acc = 0.0;
        for i in 0..20_000 {
            let t = i as f64 * 1e-3;
            let r = scenario.sample_reference(t);
            let d = scenario.sample_disturbance(t);
            let u = scenario.sample_current(t);
            acc += r.theta_d[0] + r.theta_d_dot[1] + r.theta_d_ddot[0] + d[1];
            acc += u.velocity[0] + u.acceleration[1];
        }
        assert!(acc.is_finite());
        assert_eq!(allocations(), before, "{config:?}");
    }
}
