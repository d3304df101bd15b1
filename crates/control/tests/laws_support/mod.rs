//! Shared helpers for the `laws_*` integration tests: an exactly integrated inertia.
#![allow(dead_code)]

/// `J w' = tau - B w + d` with `tau + d` held constant over each step, integrated exactly
/// (so the tests measure the control law, not an integrator's error).
#[derive(Debug, Clone, Copy)]
pub struct Inertia {
    /// Inertia, kg m^2.
    pub j_kg_m2: f64,
    /// Viscous friction, N m s/rad.
    pub b_nm_s_per_rad: f64,
    /// Angle, rad.
    pub q_rad: f64,
    /// Velocity, rad/s.
    pub w_rad_s: f64,
}

impl Inertia {
    /// At rest at angle 0.
    pub fn new(j_kg_m2: f64, b_nm_s_per_rad: f64) -> Self {
        Self {
            j_kg_m2,
            b_nm_s_per_rad,
            q_rad: 0.0,
            w_rad_s: 0.0,
        }
    }

    /// Advance by `dt_s` with the total torque `torque_nm` (input + disturbance) held.
    pub fn step(&mut self, torque_nm: f64, dt_s: f64) {
        let (j, b) = (self.j_kg_m2, self.b_nm_s_per_rad);
        if b == 0.0 {
            let acc = torque_nm / j;
            self.q_rad += self.w_rad_s * dt_s + 0.5 * acc * dt_s * dt_s;
            self.w_rad_s += acc * dt_s;
        } else {
            let w_ss = torque_nm / b;
            let tau = j / b;
            let decay = (-dt_s / tau).exp();
            let dw0 = self.w_rad_s - w_ss;
            self.q_rad += w_ss * dt_s + dw0 * tau * (1.0 - decay);
            self.w_rad_s = w_ss + dw0 * decay;
        }
    }
}

/// Amplitude of the component of `x` at angular frequency `w_rad_s` (sampled at
/// `t_s[i]`), by least squares on sin/cos over the given samples.
pub fn amplitude_at(x: &[f64], t_s: &[f64], w_rad_s: f64) -> f64 {
    // Normal equations for x ~ a sin + b cos + c.
    let n = x.len() as f64;
    let (mut ss, mut cc, mut sc, mut s1, mut c1) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let (mut xs, mut xc, mut x1) = (0.0, 0.0, 0.0);
    for (&xi, &ti) in x.iter().zip(t_s) {
        let (s, c) = (w_rad_s * ti).sin_cos();
        ss += s * s;
        cc += c * c;
        sc += s * c;
        s1 += s;
        c1 += c;
        xs += xi * s;
        xc += xi * c;
        x1 += xi;
    }
    // Solve the 3x3 system [[ss, sc, s1], [sc, cc, c1], [s1, c1, n]] [a b c] = [xs xc x1].
    let m = [[ss, sc, s1], [sc, cc, c1], [s1, c1, n]];
    let r = [xs, xc, x1];
    let det3 = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det3(m);
    let mut sol = [0.0; 2];
    for (col, s) in sol.iter_mut().enumerate() {
        let mut mc = m;
        for row in 0..3 {
            mc[row][col] = r[row];
        }
        *s = det3(mc) / d;
    }
    sol[0].hypot(sol[1])
}
