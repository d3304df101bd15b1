//! The sampled-loop analysis (`servolab_control::analysis`): its linear tick model is the
//! real control laws, its predicted stability boundary is where a simulation of the real
//! laws starts to diverge, and `gamma_max = "auto"` resolves to a box the analysis finds
//! stable with its margin.

use servolab_control::analysis::{
    BoxSearch, GROWTH_GRID_LEVELS, GainBox, LoopModel, MarginTarget, box_grid, box_meets_target,
    box_vertices, check_box, largest_box_scale, largest_gain_scale, stable_with_margin,
};
use servolab_control::scheme::{BuildContext, GammaMax, RigModel, Scheme, SchemeSpec};
use servolab_control::{ControlOutput, Measurement, ServoController, Setpoint};
use servolab_plant::ArmParams;

const T: f64 = 1e-3;
/// The joint-2 diagonal inertia of the paper arm (N = 50) at a mid pose, kg m^2.
const J: f64 = 0.1141;

fn motor_ctx() -> BuildContext {
    BuildContext {
        axes: 1,
        period_s: T,
        torque_limit_nm: [1e9, 0.0],
        rig: RigModel::Motor,
    }
}

/// The paper arm (its nominal model without friction, tuned at a mid pose) at 1 kHz.
fn arm_ctx() -> BuildContext {
    BuildContext {
        axes: 2,
        period_s: T,
        torque_limit_nm: [190.0, 95.0],
        rig: RigModel::Arm {
            nominal: ArmParams::paper().without_friction(),
            tuning_pose_rad: [0.3, 1.48],
        },
    }
}

/// The default circle's cascade + observer (paper `gamma_min`, law and settings) with
/// `gamma_max = "auto"`, and `extra` lines in `[compensator.observer]`.
fn arm_auto_observer(extra: &str) -> SchemeSpec {
    let law = observer_law(true);
    let text = format!(
        r#"
[feedback.cascade]
position_bandwidth_hz = [6.0, 6.0]
ki_pos_per_s2 = [0.0, 0.0]
velocity_bandwidth_hz = [30.0, 30.0]
velocity_filter_hz = 150.0
velocity_limit_rad_s = [5.0, 5.0]

[compensator.observer]
gamma_min = [[20.0, 6.0, 10.0], [10.0, 5.0, 4.0]]
gamma_max = "auto"
gamma_init = [[20.0, 6.0, 10.0], [10.0, 5.0, 4.0]]
{extra}

{law}
"#
    );
    toml::from_str(&text).unwrap_or_else(|e| panic!("{e}"))
}

/// The observer law of these tests (the paper's PID structure and robust-term settings),
/// adaptive or with its gains frozen.
fn observer_law(adaptive: bool) -> String {
    format!(
        r#"[compensator.observer.law]
gamma_type = "pid"
adaptive = {adaptive}
adaptation_rate = 100.0
adaptation_sign = "corrected"
robust_term = true
a_k_lower_row = [-0.5, -0.7]
q_lyapunov = [[50.0, 0.0], [0.0, 50.0]]
backstepping_c1_per_s = 0.3
"#
    )
}

/// A cascade + observer (position output, like the arm's joints) on a one-axis rig with
/// inertia `J`, at fixed gains `gains`.
fn cascade_observer(gains: [f64; 3], extra: &str, nominal_delay: u32) -> SchemeSpec {
    let law = observer_law(false);
    let text = format!(
        r#"
[feedback.cascade]
position_bandwidth_hz = [6.0]
ki_pos_per_s2 = [0.0]
velocity_bandwidth_hz = [30.0]
velocity_filter_hz = 150.0
velocity_limit_rad_s = [1e9]
inertia_kg_m2 = [{J}]

[compensator.observer]
gamma_min = [[0.0, 0.0, 0.0]]
gamma_max = [[{g0}, {g1}, {g2}]]
gamma_init = [[{g0}, {g1}, {g2}]]
nominal_inertia_kg_m2 = {J}
nominal_viscous_nm_s_per_rad = 0.0
output = "position"
nominal_input_delay_ticks = {nominal_delay}
{extra}

{law}
"#,
        g0 = gains[0],
        g1 = gains[1],
        g2 = gains[2],
    );
    toml::from_str(&text).unwrap_or_else(|e| panic!("{e}"))
}

/// The real laws on a linear plant `J q'' = p`, `p_k = tau_{k-d}` (exact ZOH, the
/// simulated card's timing), started `q0` away from the set-point 0. Returns `q_k`.
fn simulate(scheme: &mut Scheme, d: usize, q0: f64, ticks: usize) -> Vec<f64> {
    let (mut q, mut w) = (q0, 0.0);
    let mut pending = vec![0.0; d];
    let mut meas = Measurement::default();
    meas.pos_rad[0] = q;
    scheme.reset(&meas);
    let setpoint = Setpoint::default();
    let mut out = ControlOutput::default();
    let mut applied = [0.0; 2];
    let mut traj = Vec::with_capacity(ticks);
    for _ in 0..ticks {
        meas.pos_rad[0] = q;
        traj.push(q);
        scheme.step(&meas, &setpoint, &applied, &mut out).unwrap();
        let tau = out.torque_nm[0];
        let p = if d == 0 {
            tau
        } else {
            pending.insert(0, tau);
            pending.pop().unwrap()
        };
        applied[0] = tau;
        q += T * w + T * T / (2.0 * J) * p;
        w += T / J * p;
    }
    traj
}

fn loop_model(scheme: &Scheme, d: usize) -> LoopModel {
    scheme.loop_model(0, J, J, 0.0, d, T).expect("modelled").0
}

/// The model's trajectory of `q` from rest at `q0` (after a bumpless reset).
fn model_trajectory(model: &LoopModel, q0: f64, ticks: usize) -> Vec<f64> {
    let mut state = model.rest_state(q0);
    let mut traj = Vec::with_capacity(ticks);
    for _ in 0..ticks {
        traj.push(state[0]);
        model.step_state(&mut state);
    }
    traj
}

/// The analysis's tick model is the real laws: a cascade + observer (with nominal delay,
/// the state predictor and the tracking velocity estimator all switched on) on a plant
/// with two ticks of latency follows the model's trajectory to rounding.
#[test]
fn tick_model_matches_the_real_laws() {
    let extra = "predictor_ticks = 2\n[compensator.observer.velocity_estimator.tracking]\nbandwidth_hz = 200.0";
    for (extra, nominal_delay) in [("", 0), ("", 2), (extra, 0)] {
        let spec = cascade_observer([15.0, 6.0, 12.0], extra, nominal_delay);
        let mut scheme = spec.build(&motor_ctx()).unwrap();
        let model = loop_model(&scheme, 2);
        let real = simulate(&mut scheme, 2, 1e-3, 600);
        let lin = model_trajectory(&model, 1e-3, 600);
        let scale = real.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        for (k, (r, l)) in real.iter().zip(&lin).enumerate() {
            assert!(
                (r - l).abs() <= 1e-9 * scale,
                "tick {k} ({extra:?}, nominal delay {nominal_delay}): laws {r}, model {l}"
            );
        }
    }
}

/// Growth of `|q|` over a run: the peak of the last fifth over the peak of the second
/// fifth (> 1: diverging), or infinite once `|q|` has grown a thousandfold over its
/// start (before the torque limit of the test rig can bound it).
fn growth(traj: &[f64]) -> f64 {
    let n = traj.len() / 5;
    let peak = |s: &[f64]| s.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    if peak(traj) > 1e3 * traj[0].abs() {
        return f64::INFINITY;
    }
    peak(&traj[4 * n..]) / peak(&traj[n..2 * n])
}

/// The predicted stability boundary along the ray of the paper's joint-2 upper bounds
/// (`s [50, 20, 40]`, fixed gains) agrees with the simulated divergence boundary of the
/// real laws within 20 % at d = 0, 1, 2: 20 % below the predicted scale the simulation
/// decays, 20 % above it grows.
#[test]
fn predicted_boundary_agrees_with_simulated_divergence() {
    let ray = [50.0, 20.0, 40.0];
    for d in 0..=2 {
        let base = cascade_observer(ray, "", d as u32)
            .build(&motor_ctx())
            .unwrap();
        let s = largest_gain_scale(&loop_model(&base, d), ray, 100.0, &MarginTarget::STABLE)
            .expect("the loop without observer gains is stable");
        for (factor, diverges) in [(0.8, false), (1.2, true)] {
            let g = ray.map(|x| x * s * factor);
            let mut scheme = cascade_observer(g, "", d as u32)
                .build(&motor_ctx())
                .unwrap();
            let traj = simulate(&mut scheme, d, 1e-6, 5_000);
            let r = growth(&traj);
            assert_eq!(
                r > 1.0,
                diverges,
                "d = {d}: predicted boundary s = {s:.3}; at {factor} s the growth is {r:.3e}"
            );
        }
    }
}

/// The paper's joint-2 box is linearly unstable at two ticks of latency (the analysis
/// and the simulation agree), and the state predictor restores a stable loop with the
/// same box.
#[test]
fn paper_box_fails_at_two_ticks_and_the_predictor_restores_it() {
    let ray = [50.0, 20.0, 40.0];
    let plain = cascade_observer(ray, "", 2).build(&motor_ctx()).unwrap();
    assert!(!stable_with_margin(
        &loop_model(&plain, 2),
        &MarginTarget::STABLE
    ));
    let mut plain = plain;
    assert!(growth(&simulate(&mut plain, 2, 1e-6, 5_000)) > 1.0);
    let pred = cascade_observer(ray, "predictor_ticks = 2", 0)
        .build(&motor_ctx())
        .unwrap();
    // 6 dB of gain margin; the damping target is not met (a 50 Hz mode at zeta 0.11),
    // which is why `gamma_max = "auto"` picks a smaller box.
    let gain_only = MarginTarget {
        min_damping_ratio: 0.0,
        ..MarginTarget::DEFAULT
    };
    assert!(stable_with_margin(&loop_model(&pred, 2), &gain_only));
    assert!(!stable_with_margin(
        &loop_model(&pred, 2),
        &MarginTarget::DEFAULT
    ));
    let mut pred = pred;
    assert!(growth(&simulate(&mut pred, 2, 1e-6, 5_000)) < 1.0);
}

/// `gamma_max = "auto"` resolves to a box `[gamma_min, s gamma_min]` with `s >= 1` whose
/// upper corner meets the default target (6 dB gain margin, damping ratio 0.3), and it
/// is the largest such box.
#[test]
fn auto_gamma_max_is_stable_with_its_margin() {
    let ctx = arm_ctx();
    let spec = arm_auto_observer("nominal_input_delay_ticks = 1");
    assert!(matches!(
        spec.compensator.as_ref().map(|c| match c {
            servolab_control::scheme::CompensatorSpec::Observer(o) => o.gamma_max.clone(),
            _ => unreachable!(),
        }),
        Some(GammaMax::Auto(_))
    ));
    let scheme = spec.build(&ctx).unwrap();
    let m = ArmParams::paper().mass_matrix([0.3, 1.48]);
    for (a, row) in m.iter().enumerate() {
        let (model, gbox) = scheme.loop_model(a, row[a], row[a], 0.0, 1, T).unwrap();
        let gbox = gbox.unwrap();
        let s = gbox.max[0] / gbox.min[0];
        assert!(s >= 1.0, "axis {a}: scale {s}");
        for i in 0..3 {
            assert!((gbox.max[i] - s * gbox.min[i]).abs() < 1e-9 * gbox.max[i]);
        }
        assert!(
            stable_with_margin(&model, &MarginTarget::DEFAULT),
            "axis {a}"
        );
        // ... and it is the largest such box: 1 % more fails the target.
        let hi = gbox.max.map(|g| 1.01 * g);
        let larger = check_box(&model, gbox.min, hi, gbox.active, &MarginTarget::DEFAULT);
        assert!(
            !larger.ok,
            "axis {a}: a 1 % larger box still meets the target"
        );
    }
}

/// The tracking velocity estimator is type 2: on a ramp it converges to the exact
/// velocity (zero steady-state error), where the filtered difference does too but with
/// a lag `v / (2 pi f_c)` in its position-equivalent; and its error dynamics have the
/// double pole `exp(-2 pi f T)` (trace `2p`, determinant `p^2`).
#[test]
fn tracking_estimator_is_type_two_with_the_designed_poles() {
    use servolab_control::filter::TrackingVelocity;
    let (f, t) = (200.0, 1e-3);
    let mut est = TrackingVelocity::new(f, t).unwrap();
    est.reset(0.0, 0.0);
    let v = 0.37;
    let mut last = 0.0;
    for k in 1..=400 {
        last = est.update(v * t * f64::from(k));
    }
    assert!((last - v).abs() < 1e-9, "estimate {last}");
    let [l1, l2] = est.gain_pair();
    let p = (-2.0 * std::f64::consts::PI * f * t).exp();
    // (I - L C) Phi = [[1 - l1, (1 - l1) T], [-l2, 1 - l2 T]]
    let trace = (1.0 - l1) + (1.0 - l2 * t);
    let det = (1.0 - l1) * (1.0 - l2 * t) + l2 * t * (1.0 - l1);
    assert!((trace - 2.0 * p).abs() < 1e-12 && (det - p * p).abs() < 1e-12);
}

/// `auto_inertia_range = [lo, hi]` designs the automatic box over the plant inertias
/// `lo J_n .. hi J_n`: the box meets the default target at both ends and at `J_n` (on
/// every vertex), and 1 % more fails it at one of them; it is no larger than the box
/// designed on `J_n` alone. (The 1 kHz motor case of docs/algorithm.md section 12.5.)
#[test]
fn auto_box_over_an_inertia_range_meets_the_target_at_both_ends() {
    let ctx = BuildContext {
        axes: 1,
        period_s: 1e-3,
        torque_limit_nm: [40.0, 0.0],
        rig: RigModel::Motor,
    };
    let text = |range: &str| {
        format!(
            r#"
[feedback.velocity_pi]
kp_nm_s_per_rad = 0.1
ki_nm_per_rad = 2.0
velocity_filter_hz = 200.0

[compensator.observer]
nominal_inertia_kg_m2 = 2.747e-4
nominal_viscous_nm_s_per_rad = 2.7312e-4
output = "velocity"
gamma_min = [[0.06, 20.0]]
gamma_max = "auto"
gamma_init = [[0.06, 20.0]]
velocity_estimator = {{ tracking = {{ bandwidth_hz = 450.0 }} }}
{range}

[compensator.observer.law]
gamma_type = "pi"
adaptive = true
adaptation_rate = 10.0
adaptation_sign = "corrected"
robust_term = true
a_k_lower_row = [-2.0, -10.0]
q_lyapunov = [[4.0, 0.0], [0.0, 4.0]]
backstepping_c1_per_s = 10.0
"#
        )
    };
    let j_n = 2.747e-4;
    let b_n = 2.7312e-4;
    let build = |range: &str| {
        let spec: SchemeSpec = toml::from_str(&text(range)).unwrap();
        spec.build(&ctx).unwrap_or_else(|e| panic!("{e:?}"))
    };
    let robust = build("auto_inertia_range = [0.8, 1.25]");
    let nominal = build("");
    let top = |s: &Scheme| s.loop_model(0, j_n, j_n, b_n, 0, 1e-3).unwrap().1.unwrap();
    let (rb, nb) = (top(&robust), top(&nominal));
    assert!(rb.max[1] <= nb.max[1] * (1.0 + 1e-9), "{rb:?} vs {nb:?}");
    let check = |hi: [f64; 3]| {
        [0.8, 1.0, 1.25].map(|k| {
            let (model, _) = robust.loop_model(0, j_n, k * j_n, b_n, 0, 1e-3).unwrap();
            check_box(&model, rb.min, hi, rb.active, &MarginTarget::DEFAULT).ok
        })
    };
    assert_eq!(check(rb.max), [true; 3]);
    assert!(
        check(rb.max.map(|g| 1.01 * g)).contains(&false),
        "a 1 % larger box meets the target over the whole range"
    );
}

/// `auto_box = "per_entry"` (the one-scale box, then each entry's upper bound grown
/// alone): on the paper arm's joints with the circle's cascade, at 0 and 2 ticks (known
/// to the observer through the predictor), the box contains the one-scale box, meets the
/// default target on its vertices and on the grid the design checks, and also on a
/// finer grid; and raising any one active entry's upper bound by 1 % breaks the target
/// on the design's grid (the box cannot grow in any single entry).
#[test]
fn per_entry_auto_box_is_maximal_in_every_entry() {
    let ctx = arm_ctx();
    let m = ArmParams::paper().mass_matrix([0.3, 1.48]);
    for d in [0_u32, 2] {
        let build = |shape: &str| {
            arm_auto_observer(&format!("predictor_ticks = {d}\nauto_box = \"{shape}\""))
                .build(&ctx)
                .unwrap_or_else(|e| panic!("{e:?}"))
        };
        let (grown, scaled) = (build("per_entry"), build("scale"));
        for (a, row) in m.iter().enumerate() {
            let j = row[a];
            let (model, gbox) = joint_box(&grown, a, j, d);
            let sbox = joint_box(&scaled, a, j, d).1;
            let meets = |hi: [f64; 3], levels: usize| meets_on_grid(&model, &gbox, hi, levels);
            for i in 0..3 {
                assert!(
                    gbox.max[i] >= sbox.max[i] * (1.0 - 1e-9),
                    "d = {d}, axis {a}: {gbox:?} does not contain {sbox:?}"
                );
            }
            assert_meets_inside(&model, &gbox, &format!("d = {d}, axis {a}"));
            for i in (0..3).filter(|&i| gbox.active[i]) {
                let mut hi = gbox.max;
                hi[i] *= 1.01;
                assert!(
                    !meets(hi, GROWTH_GRID_LEVELS),
                    "d = {d}, axis {a}: entry {i} grows by 1 % and still meets the target"
                );
            }
        }
    }
}

/// The box checks (which compute the feedback law's own damping once per search and stop
/// at the first point that misses) give the answer of the definition: `stable_with_margin`
/// at every point of the box, on boxes from well inside to well past the automatic one,
/// at 0, 1 and 2 ticks; and the largest box scale is the definition's boundary (met at
/// it, missed 1 % beyond).
#[test]
fn box_checks_agree_with_the_pointwise_definition() {
    let ctx = arm_ctx();
    let target = MarginTarget::DEFAULT;
    let m = ArmParams::paper().mass_matrix([0.3, 1.48]);
    for d in 0..3usize {
        let spec = arm_auto_observer(&format!("predictor_ticks = {d}"));
        let scheme = spec.build(&ctx).unwrap();
        for (a, row) in m.iter().enumerate() {
            let (model, gbox) = scheme.loop_model(a, row[a], row[a], 0.0, d, T).unwrap();
            let gbox = gbox.unwrap();
            let defined = |lo: [f64; 3], hi: [f64; 3], levels: usize| {
                box_grid(lo, hi, gbox.active, levels)
                    .iter()
                    .all(|g| stable_with_margin(&model.with_gains(*g), &target))
            };
            let (mut met, mut missed) = (0, 0);
            for k in [0.3, 0.7, 0.95, 1.0, 1.05, 1.4, 3.0] {
                let hi = gbox.max.map(|g| k * g);
                let want = defined(gbox.min, hi, 2);
                assert_eq!(
                    check_box(&model, gbox.min, hi, gbox.active, &target).ok,
                    want,
                    "d {d} axis {a} x{k}: vertices"
                );
                assert_eq!(
                    box_meets_target(&[model], gbox.min, hi, gbox.active, 2, &target),
                    want,
                    "d {d} axis {a} x{k}: vertices"
                );
                assert_eq!(
                    box_meets_target(&[model], gbox.min, hi, gbox.active, 5, &target),
                    defined(gbox.min, hi, 5),
                    "d {d} axis {a} x{k}: 5-level grid"
                );
                if want {
                    met += 1;
                } else {
                    missed += 1;
                }
            }
            assert!(
                met > 0 && missed > 0,
                "d {d} axis {a}: both answers checked"
            );
            let search = BoxSearch {
                gamma_min: gbox.min,
                direction: gbox.min,
                active: gbox.active,
                max_scale: 1e3,
            };
            let s = largest_box_scale(&model, &search, &target).unwrap();
            let at = |k: f64| {
                let hi = gbox.min.map(|g| k * g);
                box_vertices(gbox.min, hi, gbox.active)
                    .iter()
                    .all(|g| stable_with_margin(&model.with_gains(*g), &target))
            };
            assert!(at(s), "d {d} axis {a}: met at the scale found");
            assert!(!at(1.01 * s), "d {d} axis {a}: missed 1 % beyond");
        }
    }
}
/// The paper's hand-picked upper bounds, as `auto_reference`.
const PAPER_BOX: &str = "[[60.0, 30.0, 50.0], [50.0, 20.0, 40.0]]";

/// `auto_box = "clip"` with the paper's box as `auto_reference` (it misses the default
/// target at 0 and 2 ticks): on the paper arm's joints at 0 and 2 ticks (known to the
/// observer through the predictor), the clipped box lies between `gamma_min` and the
/// reference and differs from the reference, meets the default target on its vertices,
/// on the design's grid and on a finer grid, and no shrunk entry can be relaxed alone by
/// 1 % toward the reference without breaking the target on the design's grid (a local
/// least change). Given the clipped box itself as the reference (it meets the target),
/// the clip returns it unchanged.
#[test]
fn clipped_auto_box_meets_the_target_inside_the_reference_with_least_change() {
    let ctx = arm_ctx();
    let m = ArmParams::paper().mass_matrix([0.3, 1.48]);
    let reference = [[60.0, 30.0, 50.0], [50.0, 20.0, 40.0]];
    let fmt = |b: &[[f64; 3]; 2]| {
        format!(
            "[[{}, {}, {}], [{}, {}, {}]]",
            b[0][0], b[0][1], b[0][2], b[1][0], b[1][1], b[1][2]
        )
    };
    for d in [0_u32, 2] {
        let build = |reference: &str| shaped_auto_box(&ctx, d, "clip", reference);
        let clipped = build(PAPER_BOX);
        let mut tops = [[0.0; 3]; 2];
        for (a, row) in m.iter().enumerate() {
            let j = row[a];
            let (model, gbox) = clipped.loop_model(a, j, j, 0.0, d as usize, T).unwrap();
            let gbox = gbox.unwrap();
            tops[a] = gbox.max;
            let meets = |hi: [f64; 3], levels: usize| meets_on_grid(&model, &gbox, hi, levels);
            let r = reference[a];
            assert!(
                !meets(r, GROWTH_GRID_LEVELS),
                "d = {d}, axis {a}: the paper box meets the target (nothing to clip)"
            );
            for i in 0..3 {
                assert!(
                    gbox.min[i] <= gbox.max[i] && gbox.max[i] <= r[i],
                    "d = {d}, axis {a}: {gbox:?} is not inside [gamma_min, {r:?}]"
                );
            }
            assert_ne!(gbox.max, r, "d = {d}, axis {a}");
            assert_meets_inside(&model, &gbox, &format!("d = {d}, axis {a}"));
            for i in (0..3).filter(|&i| gbox.active[i] && gbox.max[i] < r[i]) {
                let mut hi = gbox.max;
                hi[i] = (1.01 * hi[i]).min(r[i]);
                assert!(
                    !meets(hi, GROWTH_GRID_LEVELS),
                    "d = {d}, axis {a}: entry {i} relaxes to {hi:?} and still meets the target"
                );
            }
        }
        // A reference that meets the target is kept as it is.
        let again = build(&fmt(&tops));
        for (a, row) in m.iter().enumerate() {
            let j = row[a];
            let kept = again
                .loop_model(a, j, j, 0.0, d as usize, T)
                .unwrap()
                .1
                .unwrap();
            assert_eq!(kept.max, tops[a], "d = {d}, axis {a}");
        }
    }
}

/// Joint `a` of `scheme` on a plant of inertia `j` (nominal and true) with `d` ticks of
/// delay: its loop model and its (resolved) gain box.
fn joint_box(scheme: &Scheme, a: usize, j: f64, d: u32) -> (LoopModel, GainBox) {
    let (model, gbox) = scheme.loop_model(a, j, j, 0.0, d as usize, T).unwrap();
    (model, gbox.unwrap())
}

/// The default circle's scheme with `gamma_max = "auto"` of shape `shape` on the box
/// `reference`, the predictor over `d` ticks.
fn shaped_auto_box(ctx: &BuildContext, d: u32, shape: &str, reference: &str) -> Scheme {
    arm_auto_observer(&format!(
        "predictor_ticks = {d}\nauto_box = \"{shape}\"\nauto_reference = {reference}"
    ))
    .build(ctx)
    .unwrap_or_else(|e| panic!("{e:?}"))
}

/// Sum over the active entries of the squared log-changes of a box's bounds against
/// `[lo, reference]`.
fn log_change(gbox: &GainBox, lo: [f64; 3], reference: [f64; 3]) -> f64 {
    (0..3)
        .filter(|&i| gbox.active[i])
        .map(|i| {
            let top = (reference[i] / gbox.max[i]).ln();
            let bottom = if lo[i] > 0.0 {
                (gbox.min[i] / lo[i]).ln()
            } else {
                0.0
            };
            top * top + bottom * bottom
        })
        .sum()
}

/// `auto_box = "inside"` (the reference narrowed from both ends): on the paper arm's
/// joints at 0 and 2 ticks the resolved box lies inside `[gamma_min, reference]`, meets
/// the default target on its vertices, the design's grid and a finer grid, and no changed
/// bound can be relaxed alone by 1 % (a raised lower bound lowered, a lowered upper
/// bound raised) without breaking the target; it changes the paper's box no more than
/// `clip` does (whose box is one of those it chooses from); at d = 0, where the paper's
/// box misses the damping target at `[Gamma_p,min, Gamma_i,max, Gamma_d,max]`, it raises
/// `Gamma_p`'s lower bound on both joints; and the gains start inside the resolved box.
#[test]
fn inside_auto_box_is_the_least_changed_box_inside_the_reference() {
    let ctx = arm_ctx();
    let m = ArmParams::paper().mass_matrix([0.3, 1.48]);
    let reference = [[60.0, 30.0, 50.0], [50.0, 20.0, 40.0]];
    let lo = [[20.0, 6.0, 10.0], [10.0, 5.0, 4.0]];
    for d in [0_u32, 2] {
        let inside = shaped_auto_box(&ctx, d, "inside", PAPER_BOX);
        let clip = shaped_auto_box(&ctx, d, "clip", PAPER_BOX);
        let start = inside.compensator().unwrap().gains().unwrap();
        for (a, row) in m.iter().enumerate() {
            let j = row[a];
            let what = format!("d = {d}, axis {a}");
            let (model, gbox) = joint_box(&inside, a, j, d);
            let clipped = joint_box(&clip, a, j, d).1;
            let (r, l) = (reference[a], lo[a]);
            for i in 0..3 {
                assert!(
                    l[i] <= gbox.min[i] && gbox.min[i] <= gbox.max[i] && gbox.max[i] <= r[i],
                    "{what}: {gbox:?} is not inside [{l:?}, {r:?}]"
                );
                assert!(
                    gbox.min[i] <= start[a][i] && start[a][i] <= gbox.max[i],
                    "{what}: the gains start at {:?}, outside {gbox:?}",
                    start[a]
                );
            }
            assert_meets_inside(&model, &gbox, &what);
            let meets = |lo: [f64; 3], hi: [f64; 3]| {
                box_meets_target(
                    &[model],
                    lo,
                    hi,
                    gbox.active,
                    GROWTH_GRID_LEVELS,
                    &MarginTarget::DEFAULT,
                )
            };
            for i in (0..3).filter(|&i| gbox.active[i]) {
                if gbox.max[i] < r[i] {
                    let mut hi = gbox.max;
                    hi[i] = (1.01 * hi[i]).min(r[i]);
                    assert!(!meets(gbox.min, hi), "{what}: top {i} relaxes to {hi:?}");
                }
                if gbox.min[i] > l[i] {
                    let mut bottom = gbox.min;
                    bottom[i] = (bottom[i] / 1.01).max(l[i]);
                    assert!(
                        !meets(bottom, gbox.max),
                        "{what}: bottom {i} relaxes to {bottom:?}"
                    );
                }
            }
            let (ci, cc) = (log_change(&gbox, l, r), log_change(&clipped, l, r));
            assert!(
                ci <= cc + 1e-3,
                "{what}: inside changes {ci:.4}, clip {cc:.4}"
            );
            if d == 0 {
                assert!(gbox.min[0] > l[0] * 1.01, "{what}: {gbox:?}");
                assert!(
                    ci < 0.9 * cc,
                    "{what}: inside changes {ci:.4}, clip {cc:.4}"
                );
            }
        }
    }
}

/// `auto_box = "clip"` and `auto_reference` go together, with `gamma_max = "auto"`, and
/// the reference has `gamma_max`'s shape above `gamma_min`: every other combination is
/// refused with the offending field named.
#[test]
fn clip_and_its_reference_are_checked_together() {
    let ctx = arm_ctx();
    let field_of = |spec: SchemeSpec| -> Vec<String> {
        spec.build(&ctx)
            .map(|_| Vec::new())
            .unwrap_or_else(|errs| errs.into_iter().map(|e| e.field).collect())
    };
    let cases = [
        (
            "auto_box = \"clip\"".to_string(),
            "compensator.observer.auto_reference",
        ),
        (
            format!("auto_reference = {PAPER_BOX}"),
            "compensator.observer.auto_reference",
        ),
        (
            format!("auto_box = \"per_entry\"\nauto_reference = {PAPER_BOX}"),
            "compensator.observer.auto_reference",
        ),
        (
            "auto_box = \"inside\"".to_string(),
            "compensator.observer.auto_reference",
        ),
        (
            "auto_box = \"inside\"\nauto_reference = [[60.0, 30.0, 50.0], [50.0, 20.0, 3.0]]"
                .to_string(),
            "compensator.observer.auto_reference[1][2]",
        ),
        (
            "auto_box = \"clip\"\nauto_reference = [[60.0, 30.0, 50.0]]".to_string(),
            "compensator.observer.auto_reference",
        ),
        (
            "auto_box = \"clip\"\nauto_reference = [[60.0, 30.0], [50.0, 20.0, 40.0]]".to_string(),
            "compensator.observer.auto_reference[0]",
        ),
        (
            "auto_box = \"clip\"\nauto_reference = [[60.0, 30.0, 50.0], [50.0, 20.0, 3.0]]"
                .to_string(),
            "compensator.observer.auto_reference[1][2]",
        ),
    ];
    for (extra, field) in cases {
        let fields = field_of(arm_auto_observer(&extra));
        assert!(fields.iter().any(|f| f == field), "{extra}: {fields:?}");
    }
    // "clip" with a given gamma_max: the shape is the one at fault.
    let mut numeric = arm_auto_observer(&format!(
        "auto_box = \"clip\"\nauto_reference = {PAPER_BOX}"
    ));
    if let Some(servolab_control::scheme::CompensatorSpec::Observer(o)) =
        numeric.compensator.as_mut()
    {
        o.gamma_max = GammaMax::Values(vec![vec![60.0, 30.0, 50.0], vec![50.0, 20.0, 40.0]]);
    }
    let fields = field_of(numeric);
    assert!(
        fields.iter().any(|f| f == "compensator.observer.auto_box"),
        "{fields:?}"
    );
    // ... and the right combination builds.
    assert_eq!(
        field_of(arm_auto_observer(&format!(
            "auto_box = \"clip\"\nauto_reference = {PAPER_BOX}"
        ))),
        Vec::<String>::new()
    );
}

/// Whether the box `[gbox.min, hi]` meets the default target on its `levels`-grid.
fn meets_on_grid(model: &LoopModel, gbox: &GainBox, hi: [f64; 3], levels: usize) -> bool {
    box_meets_target(
        &[*model],
        gbox.min,
        hi,
        gbox.active,
        levels,
        &MarginTarget::DEFAULT,
    )
}

/// `gbox` meets the default target at its vertices, on the growth searches' grid and on
/// a finer 9-level grid (inside the box, not only at its corners).
fn assert_meets_inside(model: &LoopModel, gbox: &GainBox, what: &str) {
    assert!(
        check_box(
            model,
            gbox.min,
            gbox.max,
            gbox.active,
            &MarginTarget::DEFAULT
        )
        .ok,
        "{what}: a vertex of {gbox:?} misses the target"
    );
    assert!(
        meets_on_grid(model, gbox, gbox.max, GROWTH_GRID_LEVELS),
        "{what}"
    );
    assert!(
        meets_on_grid(model, gbox, gbox.max, 9),
        "{what}: inside the box"
    );
}
