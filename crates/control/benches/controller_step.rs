//! Per-tick cost of the arm controller set at 1 kHz (target: median <= 1 us for the whole
//! two-joint set): two cascades + two LuGre friction compensators, then the same plus the
//! adaptive open-loop observer; and the single-axis DOB and ESO steps for reference.
//!
//! Run: `cargo bench -p servolab-control --bench controller_step`.

use criterion::{Criterion, criterion_group, criterion_main};
use servolab_control::cascade::{Cascade, CascadeConfig};
use servolab_control::dob::{Dob, DobConfig, QOrder};
use servolab_control::eso::{Eso, EsoConfig};
use servolab_control::friction::{FrictionCompConfig, FrictionCompMode, FrictionCompensator};
use servolab_control::observer::{ArmObserver, ArmObserverConfig};
use servolab_plant::{ArmParams, LuGreParams};
use std::hint::black_box;

const T: f64 = 1e-3;
const N_SAMPLES: usize = 1024;

/// Joint references and "measurements" along a circle-like motion (precomputed so the
/// bench times the controllers, not `sin`).
struct Inputs {
    q_ref: Vec<[f64; 2]>,
    v_ref: Vec<[f64; 2]>,
    q_meas: Vec<[f64; 2]>,
    v_meas: Vec<[f64; 2]>,
}

fn inputs() -> Inputs {
    let mut s = Inputs {
        q_ref: Vec::with_capacity(N_SAMPLES),
        v_ref: Vec::with_capacity(N_SAMPLES),
        q_meas: Vec::with_capacity(N_SAMPLES),
        v_meas: Vec::with_capacity(N_SAMPLES),
    };
    for k in 0..N_SAMPLES {
        let t = k as f64 * T;
        let w = 2.0 * std::f64::consts::PI * 0.5;
        let q = [0.3 + 0.4 * (w * t).sin(), 1.2 + 0.3 * (w * t).cos()];
        let v = [0.4 * w * (w * t).cos(), -0.3 * w * (w * t).sin()];
        s.q_ref.push(q);
        s.v_ref.push(v);
        s.q_meas.push([q[0] - 1e-4 * (7.0 * t).sin(), q[1] + 2e-4]);
        s.v_meas.push([v[0] + 1e-3, v[1] - 2e-3]);
    }
    s
}

struct ArmSet {
    cascades: [Cascade; 2],
    friction: [FrictionCompensator; 2],
}

fn arm_set() -> ArmSet {
    let arm = ArmParams::paper();
    let m = arm.mass_matrix([0.3, 1.2]);
    let limits = [3.8 * 50.0, 1.9 * 50.0];
    let cascade = |j: usize| {
        Cascade::new(CascadeConfig::from_bandwidths(
            m[j][j], 6.0, 30.0, 150.0, limits[j], T,
        ))
        .unwrap()
    };
    let friction = |p: LuGreParams| {
        FrictionCompensator::new(FrictionCompConfig {
            lugre: p,
            gear_ratio: 50.0,
            mode: FrictionCompMode::FeedForward,
            period_s: T,
        })
        .unwrap()
    };
    ArmSet {
        cascades: [cascade(0), cascade(1)],
        friction: [
            friction(LuGreParams::paper_joint1()),
            friction(LuGreParams::paper_joint2()),
        ],
    }
}

impl ArmSet {
    /// One tick of both joints; returns the joint torques `u + tau_ff` and the feedback `u`.
    #[inline]
    fn tick(&mut self, inp: &Inputs, k: usize) -> ([f64; 2], [f64; 2]) {
        let mut tau = [0.0; 2];
        let mut u = [0.0; 2];
        for j in 0..2 {
            let out = self.cascades[j].step(inp.q_ref[k][j], inp.v_ref[k][j], inp.q_meas[k][j]);
            u[j] = out.torque_nm;
            tau[j] = out.torque_nm + self.friction[j].step(inp.v_ref[k][j], out.velocity_est_rad_s);
        }
        (tau, u)
    }
}

fn bench(c: &mut Criterion) {
    let inp = inputs();
    let mut group = c.benchmark_group("controller_step");

    let mut set = arm_set();
    let mut k = 0usize;
    group.bench_function("two_joint_cascade_friction", |b| {
        b.iter(|| {
            k = (k + 1) % N_SAMPLES;
            black_box(set.tick(black_box(&inp), k))
        })
    });

    let mut set = arm_set();
    let mut observer = ArmObserver::new(ArmObserverConfig::paper(ArmParams::paper())).unwrap();
    observer.reset(inp.q_meas[0], inp.v_meas[0]);
    let mut k = 0usize;
    group.bench_function("two_joint_cascade_friction_observer", |b| {
        b.iter(|| {
            k = (k + 1) % N_SAMPLES;
            let (tau, u) = set.tick(black_box(&inp), k);
            let c = match observer.step(inp.q_meas[k], inp.v_meas[k], u) {
                Ok(o) => o.compensation_nm,
                Err(_) => [0.0; 2],
            };
            black_box([tau[0] - c[0], tau[1] - c[1]])
        })
    });

    let mut dob = Dob::new(DobConfig {
        nominal_inertia_kg_m2: 2e-4,
        nominal_viscous_nm_s_per_rad: 0.0,
        bandwidth_hz: 100.0,
        order: QOrder::Second,
        period_s: 1e-5,
    })
    .unwrap();
    let mut k = 0usize;
    group.bench_function("dob_second_order_one_axis", |b| {
        b.iter(|| {
            k = (k + 1) % N_SAMPLES;
            black_box(dob.step(black_box(inp.v_meas[k][0]), black_box(inp.q_ref[k][1])))
        })
    });

    let mut eso = Eso::new(EsoConfig {
        b0_per_kg_m2: 10.0,
        observer_bandwidth_hz: 60.0,
        period_s: T,
    })
    .unwrap();
    let mut k = 0usize;
    group.bench_function("eso_one_axis", |b| {
        b.iter(|| {
            k = (k + 1) % N_SAMPLES;
            black_box(eso.step(black_box(inp.q_meas[k][0]), black_box(inp.v_ref[k][1])))
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
