//! The floor of the default circle: the same arithmetic as `servolab run` of the
//! default config (`circle-pi-friction-proposed`), written as one straight loop with
//! no card, trait object, supervisor bookkeeping, sink or record.
//!
//! Per tick, in the loop's order:
//! * the plant over one 1 ms period: the paper arm with the true LuGre friction on both
//!   motor shafts, classic RK4 at 4 sub-steps, the bristle states by the exact update at
//!   a held velocity from the theta-method balance (coupled linearised step, then a
//!   per-axis Newton check), as `servolab_plant::TwoLinkArm` formulates it;
//! * the encoders: floor of the motor angle in counts (10 000 per rev, N = 50);
//! * the circle reference: phase with the smoothstep ramps, inverse kinematics, the
//!   Jacobian for the joint velocities;
//! * the cascade per joint (position P with velocity feed-forward, velocity PI on a
//!   150 Hz filtered encoder difference), LuGre friction feed-forward at the reference
//!   velocity (identified Table 2 parameters, exact bristle update), the adaptive
//!   open-loop observer (robust term, PID gains with projection, nominal arm by one
//!   RK4 step);
//! * torque saturation, the 16-bit DAC;
//! * evaluation: contour error and lag along the circle from the encoders and from the
//!   true joints, the following error per joint, their RMS, mean |.| and maximum.
//!
//! The bristle kernel is the plant crate's `lugre::bristle_step` (a pure function of
//! the same arithmetic); everything else is written out here. The floor is kept honest
//! by `crates/runner/tests/floor_accuracy.rs`: its contour metrics must match the real
//! loop's.

use servolab_control::lyapunov::solve_continuous_lyapunov;
use servolab_plant::lugre::{BristleStep, LuGreParams, Stribeck, bristle_step};
use std::f64::consts::TAU;

/// What the floor loop measured (contour error in m).
// Every field is read by tests/floor_accuracy.rs; the benches read one.
#[allow(dead_code)]
#[derive(Debug, Clone, Copy, Default)]
pub struct CircleFloor {
    /// Ticks run.
    pub ticks: u64,
    /// Contour error from the encoders: RMS, mean |.|, max, m.
    pub contour: [f64; 3],
    /// Contour error from the true joints: RMS, mean |.|, max, m.
    pub contour_true: [f64; 3],
    /// Lag along the circle from the encoders and from the truth: RMS, mean |.|, max, m.
    pub lag: [[f64; 3]; 2],
    /// Following error per joint from the encoders: RMS, mean |.|, max, rad.
    pub following: [[f64; 3]; 2],
}

#[derive(Default, Clone, Copy)]
struct Stats {
    n: u64,
    sum_sq: f64,
    sum_abs: f64,
    max: f64,
}

impl Stats {
    #[inline(always)]
    fn push(&mut self, x: f64) {
        self.n += 1;
        self.sum_sq += x * x;
        self.sum_abs += x.abs();
        if x.abs() > self.max {
            self.max = x.abs();
        }
    }
    fn figures(&self) -> [f64; 3] {
        let n = self.n.max(1) as f64;
        [(self.sum_sq / n).sqrt(), self.sum_abs / n, self.max]
    }
}

/// Inertia constants: `M11 = a + 2 b c2`, `M12 = d + b c2`, `M22 = e`, `h = b s2`.
#[derive(Clone, Copy)]
struct Inertia {
    a: f64,
    b: f64,
    d: f64,
    e: f64,
}

const L1: f64 = 0.24;
const L2: f64 = 0.16;
const N: [f64; 2] = [50.0, 50.0];

fn inertia() -> Inertia {
    let (m1, lc1, i1) = (2.35, 0.1557, 0.01238);
    let (m2, lc2, i2) = (0.751, 0.0981, 0.00187);
    let jr = [0.67e-4, 0.42e-4];
    let b = m2 * L1 * lc2;
    let d = i2 + m2 * lc2 * lc2;
    let a = i1 + m1 * lc1 * lc1 + d + m2 * L1 * L1 + N[0] * N[0] * jr[0];
    let e = d + N[1] * N[1] * jr[1];
    Inertia { a, b, d, e }
}

fn lugre(s0: f64, s1: f64, s2: f64, fc: f64, fs: f64, alpha: f64) -> LuGreParams {
    LuGreParams {
        sigma0_nm_per_rad: s0,
        sigma1_nm_s_per_rad: s1,
        sigma2_nm_s_per_rad: s2,
        coulomb_nm: fc,
        stiction_nm: fs,
        stribeck: Stribeck::Exponential {
            alpha_s_per_rad: alpha,
        },
    }
}

/// `M^-1 (tau - C q')`.
#[inline(always)]
fn accel(k: &Inertia, s2: f64, c2: f64, qd: [f64; 2], tau: [f64; 2]) -> [f64; 2] {
    let m11 = k.a + 2.0 * k.b * c2;
    let m12 = k.d + k.b * c2;
    let m22 = k.e;
    let h = k.b * s2;
    let r1 = tau[0] + h * qd[1] * (2.0 * qd[0] + qd[1]);
    let r2 = tau[1] - h * qd[0] * qd[0];
    let inv_det = 1.0 / (m11 * m22 - m12 * m12);
    [
        (m22 * r1 - m12 * r2) * inv_det,
        (m11 * r2 - m12 * r1) * inv_det,
    ]
}

/// The held motor velocities of one sub-step and the joint-side bristle friction.
#[inline(always)]
fn bristle(
    p: &[LuGreParams; 2],
    z: &mut [f64; 2],
    minv: &[[f64; 2]; 2],
    r: &[f64; 2],
    qd0: [f64; 2],
    h: f64,
) -> [f64; 2] {
    let w = [
        h * N[0] * (minv[0][0] * r[0] + minv[0][1] * r[1]),
        h * N[1] * (minv[1][0] * r[0] + minv[1][1] * r[1]),
    ];
    let g = [
        [h * N[0] * minv[0][0] * N[0], h * N[0] * minv[0][1] * N[1]],
        [h * N[1] * minv[1][0] * N[0], h * N[1] * minv[1][1] * N[1]],
    ];
    let v0 = [N[0] * qd0[0], N[1] * qd0[1]];
    let at0 = [
        bristle_step(&p[0], z[0], v0[0], h),
        bristle_step(&p[1], z[1], v0[1], h),
    ];
    let slope = [
        at0[0].slope_nm_s_per_rad.max(0.0),
        at0[1].slope_nm_s_per_rad.max(0.0),
    ];
    let theta = [
        0.5 + 0.5 * (g[0][0] * slope[0]) / (1.0 + g[0][0] * slope[0]),
        0.5 + 0.5 * (g[1][1] * slope[1]) / (1.0 + g[1][1] * slope[1]),
    ];
    let b0 = [at0[0].bristle_nm, at0[1].bristle_nm];
    let rhs = [
        theta[0] * (w[0] - g[0][0] * b0[0] - g[0][1] * b0[1]),
        theta[1] * (w[1] - g[1][0] * b0[0] - g[1][1] * b0[1]),
    ];
    let l11 = 1.0 + theta[0] * g[0][0] * slope[0];
    let l12 = theta[0] * g[0][1] * slope[1];
    let l21 = theta[1] * g[1][0] * slope[0];
    let l22 = 1.0 + theta[1] * g[1][1] * slope[1];
    let inv_l = 1.0 / (l11 * l22 - l12 * l21);
    let mut v = [
        v0[0] + (l22 * rhs[0] - l12 * rhs[1]) * inv_l,
        v0[1] + (l11 * rhs[1] - l21 * rhs[0]) * inv_l,
    ];
    let mut cur: [BristleStep; 2] = [
        bristle_step(&p[0], z[0], v[0], h),
        bristle_step(&p[1], z[1], v[1], h),
    ];
    // Newton on each axis' balance until the step is below the plant's tolerance
    // (for the paper's soft bristles the linearised step already is).
    for _sweep in 0..8 {
        let mut moved = false;
        for i in 0..2 {
            let j = 1 - i;
            let tg = theta[i] * g[i][i];
            let c = v0[i] + theta[i] * (w[i] - g[i][j] * cur[j].bristle_nm);
            let tol = 1e-7 * (v[i].abs() + v0[i].abs())
                + 1e-12 * p[i].stiction_nm / (p[i].sigma0_nm_per_rad * h);
            let start = v[i];
            for _ in 0..80 {
                let phi = v[i] - c + tg * cur[i].bristle_nm;
                let dphi = 1.0 + tg * cur[i].slope_nm_s_per_rad;
                let next = v[i] - phi / dphi;
                if (next - v[i]).abs() <= tol {
                    break;
                }
                v[i] = next;
                cur[i] = bristle_step(&p[i], z[i], v[i], h);
            }
            moved |= (v[i] - start).abs() > tol;
        }
        if !moved {
            break;
        }
    }
    z[0] = cur[0].z_end_rad;
    z[1] = cur[1].z_end_rad;
    [N[0] * cur[0].bristle_nm, N[1] * cur[1].bristle_nm]
}

/// One plant period of `dt` at joint torques `tau`, `substeps` RK4 sub-steps.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn plant_period(
    k: &Inertia,
    fr: &[LuGreParams; 2],
    visc: [f64; 2],
    x: &mut [f64; 4],
    z: &mut [f64; 2],
    tau: [f64; 2],
    dt: f64,
    substeps: u32,
) {
    let h = dt / f64::from(substeps);
    for _ in 0..substeps {
        let qd0 = [x[2], x[3]];
        let (s2, c2) = x[1].sin_cos();
        let m11 = k.a + 2.0 * k.b * c2;
        let m12 = k.d + k.b * c2;
        let inv_det = 1.0 / (m11 * k.e - m12 * m12);
        let minv = [
            [k.e * inv_det, -m12 * inv_det],
            [-m12 * inv_det, m11 * inv_det],
        ];
        let hh = k.b * s2;
        let r0 = [
            tau[0] + hh * qd0[1] * (2.0 * qd0[0] + qd0[1]) - visc[0] * qd0[0],
            tau[1] - hh * qd0[0] * qd0[0] - visc[1] * qd0[1],
        ];
        let fb = bristle(fr, z, &minv, &r0, qd0, h);
        let f0 = [r0[0] - fb[0], r0[1] - fb[1]];
        let base = [tau[0] - fb[0], tau[1] - fb[1]];
        let f = |x: &[f64; 4]| -> [f64; 4] {
            let qd = [x[2], x[3]];
            let t = [base[0] - visc[0] * qd[0], base[1] - visc[1] * qd[1]];
            let (s2, c2) = x[1].sin_cos();
            let a = accel(k, s2, c2, qd, t);
            [qd[0], qd[1], a[0], a[1]]
        };
        let k1 = [
            qd0[0],
            qd0[1],
            minv[0][0] * f0[0] + minv[0][1] * f0[1],
            minv[1][0] * f0[0] + minv[1][1] * f0[1],
        ];
        let mut xs = [0.0; 4];
        for i in 0..4 {
            xs[i] = x[i] + 0.5 * h * k1[i];
        }
        let k2 = f(&xs);
        for i in 0..4 {
            xs[i] = x[i] + 0.5 * h * k2[i];
        }
        let k3 = f(&xs);
        for i in 0..4 {
            xs[i] = x[i] + h * k3[i];
        }
        let k4 = f(&xs);
        for i in 0..4 {
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
}

/// Inverse kinematics (elbow down) of the tool point `p`: `(q, [c1, s1, c12, s12])`.
#[inline(always)]
fn ik(p: [f64; 2]) -> [f64; 2] {
    let [x, y] = p;
    let c2 = ((x * x + y * y - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)).clamp(-1.0, 1.0);
    let s2 = (1.0 - c2 * c2).max(0.0).sqrt();
    let q2 = s2.atan2(c2);
    let q1 = y.atan2(x) - (L2 * s2).atan2(L1 + L2 * c2);
    [q1, q2]
}

#[inline(always)]
fn fk(q: [f64; 2]) -> [f64; 2] {
    let (s1, c1) = q[0].sin_cos();
    let (s12, c12) = (q[0] + q[1]).sin_cos();
    [L1 * c1 + L2 * c12, L1 * s1 + L2 * s12]
}

/// Smoothstep `3x^2 - 2x^3` and its integral `x^3 - x^4/2`.
#[inline(always)]
fn smooth(x: f64) -> (f64, f64) {
    (x * x * (3.0 - 2.0 * x), x * x * x * (1.0 - 0.5 * x))
}

/// The default circle (10 s at 1 kHz, 4 plant sub-steps) as one straight loop.
pub fn run_circle() -> CircleFloor {
    let period = 1e-3;
    let ticks: u64 = 10_000;
    let substeps = 4;
    let k = inertia();
    // True friction (Table 2 with Fc, Fs +25 % and sigma2 +50 %) and the identified one.
    let truth = [
        lugre(0.18535, 0.011494, 0.001064805, 0.0554975, 0.063475, 0.11953),
        lugre(
            0.11208,
            0.020577,
            0.001346445,
            0.02850125,
            0.0571875,
            0.05971,
        ),
    ];
    let ident = [
        lugre(0.18535, 0.011494, 0.00070987, 0.044398, 0.05078, 0.11953),
        lugre(0.11208, 0.020577, 0.00089763, 0.022801, 0.04575, 0.05971),
    ];
    let visc = [
        N[0] * N[0] * truth[0].sigma2_nm_s_per_rad,
        N[1] * N[1] * truth[1].sigma2_nm_s_per_rad,
    ];
    // Card: 10 000 counts per motor rev, 16-bit DAC over +-10 V, kt per axis.
    let cpr = 10_000.0;
    let rad_per_count = [TAU / (cpr * N[0]), TAU / (cpr * N[1])];
    let lsb_v = 10.0 / 32768.0;
    let kt = [0.38, 0.19];
    let volts_per_nm = [1.0 / (N[0] * kt[0]), 1.0 / (N[1] * kt[1])];
    let torque_limit = [190.0, 95.0];
    // Circle: centre (0.25, 0), R 50 mm, 4 s per rev, 2 revs, 0.5 s ramps, elbow down.
    let (cx, cy, rad) = (0.25, 0.0, 0.05);
    let omega = TAU / 4.0;
    let (ramp, cruise) = (0.5, 8.0);
    // Start: at rest on the circle's start point, relaxed bristles.
    let q_start = ik([cx + rad, cy]);
    let mut x = [q_start[0], q_start[1], 0.0, 0.0];
    let mut z = [0.0; 2];
    let mut z_ff = [0.0; 2];
    let mut code = [0i32; 2];
    // Cascade tuned by bandwidth against M_jj at the start pose.
    let c2s = q_start[1].cos();
    let m_start = [k.a + 2.0 * k.b * c2s, k.e];
    let kp_pos = TAU * 6.0;
    let w_v = TAU * 30.0;
    let kp_vel = [w_v * m_start[0], w_v * m_start[1]];
    let ki_vel = [kp_vel[0] * w_v / 4.0, kp_vel[1] * w_v / 4.0];
    let pole = (-TAU * 150.0 * period).exp();
    let vlim = 5.0;
    // Observer: A_k lower row (-0.5, -0.7), Q = 50 I, eta 100, PID gains in their box.
    let (a21, a22) = (-0.5, -0.7);
    let p = solve_continuous_lyapunov(&[[0.0, 1.0], [a21, a22]], &[[50.0, 0.0], [0.0, 50.0]])
        .expect("P");
    let gmin = [[20.0, 6.0, 10.0], [10.0, 5.0, 4.0]];
    let gmax = [[60.0, 30.0, 50.0], [50.0, 20.0, 40.0]];
    let mut gamma = gmin;
    let eta = 100.0;
    let c1 = 0.3;
    // Controller state.
    let mut q_meas = [0.0; 2];
    for a in 0..2 {
        let count = (N[a] * x[a] * cpr / TAU).floor();
        q_meas[a] = count * rad_per_count[a];
    }
    let mut prev_q = q_meas;
    let mut v_est = [0.0; 2];
    let mut integ = [0.0; 2];
    let mut q_r = q_meas;
    let mut qd_r = [0.0; 2];
    let mut int_e = [0.0; 2];
    let mut st = Stats::default();
    let mut st_true = Stats::default();
    let mut lag_meas = Stats::default();
    let mut lag_true = Stats::default();
    let mut follow = [Stats::default(); 2];

    for seq in 1..=ticks {
        // The card: apply the latched command over the period, then sample.
        let tau = [
            N[0] * f64::from(code[0]) * lsb_v * kt[0],
            N[1] * f64::from(code[1]) * lsb_v * kt[1],
        ];
        plant_period(&k, &truth, visc, &mut x, &mut z, tau, period, substeps);
        for a in 0..2 {
            let count = (N[a] * x[a] * cpr / TAU).floor();
            q_meas[a] = count * rad_per_count[a];
        }
        let t = seq as f64 * period;

        // Reference: phase, tool point, joint angles and velocities.
        let (phi, phid) = if t < ramp {
            let (s, si) = smooth(t / ramp);
            (omega * ramp * si, omega * s)
        } else if t < ramp + cruise {
            (omega * ramp * 0.5 + omega * (t - ramp), omega)
        } else {
            let base = omega * ramp * 0.5 + omega * cruise;
            let td = t - ramp - cruise;
            if td < ramp {
                let xr = td / ramp;
                let (s, si) = smooth(xr);
                (base + omega * ramp * (xr - si), omega * (1.0 - s))
            } else {
                (base + omega * ramp * 0.5, 0.0)
            }
        };
        let (sa, ca) = phi.sin_cos();
        let tool = [cx + rad * ca, cy + rad * sa];
        let tool_v = [-rad * sa * phid, rad * ca * phid];
        let qr = ik(tool);
        let (s1, c1j) = qr[0].sin_cos();
        let (s12, c12) = (qr[0] + qr[1]).sin_cos();
        let j = [
            [-L1 * s1 - L2 * s12, -L2 * s12],
            [L1 * c1j + L2 * c12, L2 * c12],
        ];
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        let vr = [
            (j[1][1] * tool_v[0] - j[0][1] * tool_v[1]) / det,
            (-j[1][0] * tool_v[0] + j[0][0] * tool_v[1]) / det,
        ];

        // Cascade per joint.
        let mut u = [0.0; 2];
        for a in 0..2 {
            let raw = (q_meas[a] - prev_q[a]) / period;
            prev_q[a] = q_meas[a];
            v_est[a] = raw + pole * (v_est[a] - raw);
            let e = qr[a] - q_meas[a];
            let v_cmd = (vr[a] + kp_pos * e).clamp(-vlim, vlim);
            let ev = v_cmd - v_est[a];
            let pn = kp_vel[a] * ev;
            let cand = integ[a] + ki_vel[a] * period * ev;
            let lim = torque_limit[a];
            let unsat = pn + cand;
            if !((unsat > lim && ev > 0.0) || (unsat < -lim && ev < 0.0)) {
                integ[a] = cand.clamp(-lim, lim);
            }
            u[a] = (pn + integ[a]).clamp(-lim, lim);
        }
        // Friction feed-forward at the reference velocity.
        let mut ff = [0.0; 2];
        for a in 0..2 {
            let v = N[a] * vr[a];
            let s = bristle_step(&ident[a], z_ff[a], v, period);
            z_ff[a] = s.z_end_rad;
            ff[a] = N[a] * (s.bristle_nm + ident[a].sigma2_nm_s_per_rad * v);
        }
        // Adaptive open-loop observer.
        let e = [q_meas[0] - q_r[0], q_meas[1] - q_r[1]];
        let ed = [v_est[0] - qd_r[0], v_est[1] - qd_r[1]];
        let c2m = q_meas[1].cos();
        let m = [
            [k.a + 2.0 * k.b * c2m, k.d + k.b * c2m],
            [k.d + k.b * c2m, k.e],
        ];
        let mdet = m[0][0] * m[1][1] - m[0][1] * m[1][0];
        let minv = [
            [m[1][1] / mdet, -m[0][1] / mdet],
            [-m[1][0] / mdet, m[0][0] / mdet],
        ];
        let mut vv = [0.0; 2];
        for jn in 0..2 {
            let alpha1 = -c1 * e[jn];
            let z2 = ed[jn] - alpha1;
            vv[jn] = a21 * e[jn] + a22 * (z2 + alpha1);
        }
        let u_rc = [
            -(m[0][0] * vv[0] + m[0][1] * vv[1]),
            -(m[1][0] * vv[0] + m[1][1] * vv[1]),
        ];
        let w = [
            p[0][1] * e[0] + p[1][1] * ed[0],
            p[0][1] * e[1] + p[1][1] * ed[1],
        ];
        let s = [
            minv[0][0] * w[0] + minv[0][1] * w[1],
            minv[1][0] * w[0] + minv[1][1] * w[1],
        ];
        let mut comp = [0.0; 2];
        for jn in 0..2 {
            int_e[jn] += period * e[jn];
            let big_e = [e[jn], int_e[jn], ed[jn]];
            let g = gamma[jn];
            comp[jn] = g[0] * big_e[0] + g[1] * big_e[1] + g[2] * big_e[2] + u_rc[jn];
            let kk = eta * s[jn];
            for i in 0..3 {
                gamma[jn][i] = (g[i] + period * kk * big_e[i])
                    .max(gmin[jn][i])
                    .min(gmax[jn][i]);
            }
        }
        // Nominal arm: one RK4 step of the rigid body driven by u.
        let fnom = |xs: &[f64; 4]| -> [f64; 4] {
            let (s2, c2) = xs[1].sin_cos();
            let a = accel(&k, s2, c2, [xs[2], xs[3]], u);
            [xs[2], xs[3], a[0], a[1]]
        };
        let xn = [q_r[0], q_r[1], qd_r[0], qd_r[1]];
        let k1 = fnom(&xn);
        let mut xs = [0.0; 4];
        for i in 0..4 {
            xs[i] = xn[i] + 0.5 * period * k1[i];
        }
        let k2 = fnom(&xs);
        for i in 0..4 {
            xs[i] = xn[i] + 0.5 * period * k2[i];
        }
        let k3 = fnom(&xs);
        for i in 0..4 {
            xs[i] = xn[i] + period * k3[i];
        }
        let k4 = fnom(&xs);
        let mut xn1 = [0.0; 4];
        for i in 0..4 {
            xn1[i] = xn[i] + period / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        q_r = [xn1[0], xn1[1]];
        qd_r = [xn1[2], xn1[3]];

        // Command: saturate, DAC code.
        for a in 0..2 {
            let torque = (u[a] + ff[a] - comp[a]).clamp(-torque_limit[a], torque_limit[a]);
            code[a] = ((torque * volts_per_nm[a]) / lsb_v)
                .round()
                .clamp(-32768.0, 32767.0) as i32;
        }

        // Evaluation: contour error from the encoders and from the truth.
        // Lag along the circle: the reference's arc length is known from its phase.
        let along_ref = phi * rad;
        let circ = TAU * rad;
        for (pnt, stats, lag) in [
            (fk(q_meas), &mut st, &mut lag_meas),
            (fk([x[0], x[1]]), &mut st_true, &mut lag_true),
        ] {
            let (dx, dy) = (pnt[0] - cx, pnt[1] - cy);
            stats.push(((dx * dx + dy * dy).sqrt() - rad).abs());
            let along = dy.atan2(dx).rem_euclid(TAU) * rad;
            let d = along_ref - along;
            lag.push(d - circ * (d / circ + 0.5).floor());
        }
        for a in 0..2 {
            follow[a].push(qr[a] - q_meas[a]);
        }
    }
    CircleFloor {
        ticks,
        contour: st.figures(),
        contour_true: st_true.figures(),
        lag: [lag_meas.figures(), lag_true.figures()],
        following: [follow[0].figures(), follow[1].figures()],
    }
}
