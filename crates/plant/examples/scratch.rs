//! scratch timing
use servolab_plant::*;
fn cpu_s() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap();
    let f: Vec<&str> = s.rsplit(')').next().unwrap().split_whitespace().collect();
    (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
}
fn main() {
    let n = 1_000_000u64;
    for case in 0..4 {
        let (p, d) = match case {
            0 => (ArmParams::paper(), [Disturbance::None; 2]),
            1 => (
                ArmParams::paper(),
                [Disturbance::sine(0.5, 10.0), Disturbance::sine(0.2, 7.0)],
            ),
            2 => (
                ArmParams::paper().without_friction(),
                [Disturbance::None; 2],
            ),
            _ => (
                ArmParams::paper().without_friction(),
                [Disturbance::sine(0.5, 10.0), Disturbance::sine(0.2, 7.0)],
            ),
        };
        let mut arm = TwoLinkArm::new(p, d, 4).unwrap();
        arm.set_state([0.3, 0.8], [0.5, -0.7]);
        let t0 = cpu_s();
        let mut acc = 0.0;
        for k in 0..n {
            let s = if (k / 500) & 1 == 0 { 1.0 } else { -1.0 };
            let tau = if case == 1 || case == 3 {
                [0.1, -0.05]
            } else {
                [0.3 * s, -0.15 * s]
            };
            arm.advance(1e-3, std::hint::black_box(&tau));
            acc += arm.joint_position_rad(0);
        }
        let t1 = cpu_s();
        println!(
            "case {case}: {:.3} us/tick (cpu) {acc:e} qd {:?}",
            (t1 - t0) / n as f64 * 1e6,
            arm.qd_rad_s()
        );
    }
    let mut m = Motor::new(MotorParams::paper(), Disturbance::sine(15.0, 80.0), 1).unwrap();
    let t0 = cpu_s();
    for _ in 0..10 * n {
        m.advance(1e-5, std::hint::black_box(&[0.2]));
    }
    println!(
        "motor {:.1} ns/tick",
        (cpu_s() - t0) / (10 * n) as f64 * 1e9
    );
}
