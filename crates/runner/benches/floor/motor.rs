//! The floor of the 100 kHz motor (`motor-pi-proposed-80hz`, 1 s): the same arithmetic
//! as `servolab run` of that config, as one straight loop.
//!
//! Per tick: the motor (inertia + viscous friction) with the 15 N m, 80 Hz sine
//! disturbance over one 10 us period by one classic RK4 step (the disturbance at the
//! stage times by a rotation recurrence), the 2^28-count encoder, the ramped velocity
//! setpoint, the velocity PI on the 20 kHz filtered encoder difference, the adaptive
//! open-loop observer (velocity output, PI gains with projection, robust term, exact
//! ZOH nominal model), torque saturation, the 16-bit DAC, and the velocity error from
//! the encoder estimate and from the true velocity over the metrics window (0.5 s on).
//! Kept honest by `crates/runner/tests/floor_accuracy.rs`.

use servolab_control::lyapunov::solve_continuous_lyapunov;
use std::f64::consts::TAU;

/// What the floor loop measured.
// Every field is read by tests/floor_accuracy.rs; the benches read one.
#[allow(dead_code)]
#[derive(Debug, Clone, Copy, Default)]
pub struct MotorFloor {
    /// Ticks run.
    pub ticks: u64,
    /// Velocity error from the encoder estimate: RMS, max |.|, rad/s.
    pub vel_err: [f64; 2],
    /// Velocity error from the true velocity: RMS, max |.|, rad/s.
    pub vel_err_true: [f64; 2],
}

#[derive(Default, Clone, Copy)]
struct Stats {
    n: u64,
    sum_sq: f64,
    max: f64,
}

impl Stats {
    #[inline(always)]
    fn push(&mut self, x: f64) {
        self.n += 1;
        self.sum_sq += x * x;
        if x.abs() > self.max {
            self.max = x.abs();
        }
    }
    fn figures(&self) -> [f64; 2] {
        [(self.sum_sq / self.n.max(1) as f64).sqrt(), self.max]
    }
}

/// 1 s of the motor at 100 kHz.
pub fn run_motor() -> MotorFloor {
    let period = 1e-5;
    let ticks: u64 = 100_000;
    let window_start = 0.5;
    // Plant.
    let (j, b) = (3.2964e-4, 2.7312e-4);
    let inv_j = 1.0 / j;
    let (amp, w_d) = (15.0, TAU * 80.0);
    let h = period;
    let (rot_s, rot_c) = (w_d * 0.5 * h).sin_cos();
    let (mut ds, mut dc) = (0.0_f64, 1.0_f64); // sin, cos of w t at the tick start
    let mut x = [0.0_f64, 0.0_f64];
    // Card.
    let cpr = 268_435_456.0;
    let rad_per_count = TAU / cpr;
    let lsb_v = 10.0 / 32768.0;
    let kt = 4.0;
    let volts_per_nm = 1.0 / kt;
    let lim = 40.0;
    let mut code = 0i32;
    // Reference: 100 rad/s after a 0.1 s smoothstep ramp.
    let (v_ref, ramp) = (100.0, 0.1);
    // Velocity PI on the filtered encoder difference.
    let (kp, ki) = (2.0, 0.8);
    let pole = (-TAU * 20_000.0 * period).exp();
    let mut prev_q = 0.0;
    let mut v_est = 0.0;
    let mut integ = 0.0;
    // Observer.
    let (j_n, b_n) = (2.747e-4, 2.7312e-4);
    let (a21, a22) = (-2.0, -10.0);
    let p =
        solve_continuous_lyapunov(&[[0.0, 1.0], [a21, a22]], &[[4.0, 0.0], [0.0, 4.0]]).expect("P");
    let s_coef = [p[0][1] / j_n, p[1][1] / j_n];
    let xz = b_n / j_n * period;
    let (g1, g2) = (
        1.0 - xz / 2.0 + xz * xz / 6.0 - xz * xz * xz / 24.0,
        0.5 - xz / 6.0 + xz * xz / 24.0 - xz * xz * xz / 120.0,
    );
    let (za, zb, zc, zd) = (
        (-xz).exp(),
        period * g1 / j_n,
        period * g1,
        period * period * g2 / j_n,
    );
    let (gmin, gmax) = ([10.0, 5.0], [60.0, 40.0]);
    let mut gamma = gmin;
    let eta = 10.0;
    let c1 = 10.0;
    let (mut pos_n, mut vel_n) = (0.0, 0.0);
    let mut st = Stats::default();
    let mut st_true = Stats::default();

    for seq in 1..=ticks {
        // Plant: one RK4 step with the disturbance at t0, t0 + h/2, t0 + h.
        let tau = f64::from(code) * lsb_v * kt;
        let d0 = amp * ds;
        let (s1, c1r) = (ds * rot_c + dc * rot_s, dc * rot_c - ds * rot_s);
        let d_mid = amp * s1;
        (ds, dc) = (s1 * rot_c + c1r * rot_s, c1r * rot_c - s1 * rot_s);
        let d_end = amp * ds;
        let f = |v: f64, d: f64| (tau - b * v + d) * inv_j;
        let k1 = [x[1], f(x[1], d0)];
        let v2 = x[1] + 0.5 * h * k1[1];
        let k2 = [v2, f(v2, d_mid)];
        let v3 = x[1] + 0.5 * h * k2[1];
        let k3 = [v3, f(v3, d_mid)];
        let v4 = x[1] + h * k3[1];
        let k4 = [v4, f(v4, d_end)];
        x[0] += h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]);
        x[1] += h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]);
        let q = (x[0] * cpr / TAU).floor() * rad_per_count;
        let t = seq as f64 * period;
        // Reference.
        let vr = if t < ramp {
            let r = t / ramp;
            v_ref * r * r * (3.0 - 2.0 * r)
        } else {
            v_ref
        };
        // Velocity PI.
        let raw = (q - prev_q) / period;
        prev_q = q;
        v_est = raw + pole * (v_est - raw);
        let ev_pi = vr - v_est;
        let pn = kp * ev_pi;
        let cand = integ + ki * period * ev_pi;
        let unsat = pn + cand;
        if !((unsat > lim && ev_pi > 0.0) || (unsat < -lim && ev_pi < 0.0)) {
            integ = cand.clamp(-lim, lim);
        }
        let u = (pn + integ).clamp(-lim, lim);
        // Observer.
        let e = q - pos_n;
        let ev = v_est - vel_n;
        let big_e = [ev, e];
        let comp_d = gamma[0] * big_e[0] + gamma[1] * big_e[1];
        let alpha1 = -c1 * e;
        let z2 = ev - alpha1;
        let u_rc = j_n * (-a21 * e + -a22 * (z2 + alpha1));
        let s = s_coef[0] * e + s_coef[1] * ev;
        let k = eta * s;
        for i in 0..2 {
            gamma[i] = (gamma[i] + period * (k * big_e[i]))
                .max(gmin[i])
                .min(gmax[i]);
        }
        (pos_n, vel_n) = (pos_n + zc * vel_n + zd * u, za * vel_n + zb * u);
        let comp = comp_d + u_rc;
        // Command.
        let torque = (u - comp).clamp(-lim, lim);
        code = ((torque * volts_per_nm) / lsb_v)
            .round()
            .clamp(-32768.0, 32767.0) as i32;
        // Evaluation.
        if t >= window_start {
            st.push(vr - v_est);
            st_true.push(vr - x[1]);
        }
    }
    MotorFloor {
        ticks,
        vel_err: st.figures(),
        vel_err_true: st_true.figures(),
    }
}
