//! Two-joint adaptive open-loop observer: the paper's manipulator case (Sec. 4.2).
//!
//! Per joint `j` the error state is `x_e,j = [e_j, e_j']`, `e = q - q_r`, with `q_r` the
//! nominal rigid-body arm `M_r(q_r) q_r'' + C_r(q_r, q_r') q_r' = u` driven by the feedback
//! output `u` only. With the state ordered `[e_1, e_2, e_1', e_2']`, `A_k = [[0, I],
//! [K1, K2]]` with diagonal `K1 = a21 I`, `K2 = a22 I` and `Q = blockdiag`, the 4x4 `P` is
//! `[[p11 I, p12 I], [p12 I, p22 I]]` with the per-joint 2x2 `P` (see the Lyapunov tests),
//! so `B_r^T P x_e = M_r(q)^-1 (p12 e + p22 e')` with `B_r = [0; M_r(q)^-1]` evaluated at
//! the MEASURED `q` (the nominal model's inertia where the plant actually is).

use servolab_plant::{ArmParams, rk4_step};

use super::{
    AdaptationSign, AdaptiveLawConfig, GammaType, all_finite, check_gain_box, check_scalar, masked,
    projection_step,
};
use crate::ControlError;

/// Configuration of an [`ArmObserver`]. Gains are per joint: `gamma_*[j] = [Gamma_pj,
/// Gamma_ij, Gamma_dj]` on `E_j = [e_j, int e_j, e_j']` (N m/rad, N m/(rad s), N m s/rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmObserverConfig {
    /// Sample period `T`, s (`> 0`). Paper rig: 1e-3 (1 kHz).
    pub period_s: f64,
    /// The nominal arm `M_r`, `C_r` (joint side, reflected rotor inertia included). Its
    /// friction fields are ignored: the nominal model is the rigid body only.
    pub nominal: ArmParams,
    /// Initial (or, with `adaptive = false`, fixed) gains per joint; within the box.
    /// Paper: not given; `paper()` starts at `gamma_min`.
    pub gamma_init: [[f64; 3]; 2],
    /// Lower bounds per joint. Paper: `[[20, 6, 10], [10, 5, 4]]`.
    pub gamma_min: [[f64; 3]; 2],
    /// Upper bounds per joint. Paper: `[[60, 30, 50], [50, 20, 40]]`.
    pub gamma_max: [[f64; 3]; 2],
    /// The adaptive law and robust term (shared with the other observer).
    pub law: AdaptiveLawConfig,
}

const GAIN_NAMES: [[(&str, &str, &str); 3]; 2] = [
    [
        ("gamma_min[0][0]", "gamma_init[0][0]", "gamma_max[0][0]"),
        ("gamma_min[0][1]", "gamma_init[0][1]", "gamma_max[0][1]"),
        ("gamma_min[0][2]", "gamma_init[0][2]", "gamma_max[0][2]"),
    ],
    [
        ("gamma_min[1][0]", "gamma_init[1][0]", "gamma_max[1][0]"),
        ("gamma_min[1][1]", "gamma_init[1][1]", "gamma_max[1][1]"),
        ("gamma_min[1][2]", "gamma_init[1][2]", "gamma_max[1][2]"),
    ],
];

impl ArmObserverConfig {
    /// The paper's arm settings (Sec. 4.2) at 1 kHz around the given nominal arm:
    /// PID type, `eta = 100`, `K1 = -0.5 I`, `K2 = -0.7 I`, `Q = 50 I`, `c1 = 0.3`, the
    /// paper's gain box, starting at its lower bounds; adaptive, corrected sign, robust
    /// term on.
    pub fn paper(nominal: ArmParams) -> Self {
        let gamma_min = [[20.0, 6.0, 10.0], [10.0, 5.0, 4.0]];
        Self {
            period_s: 1e-3,
            nominal,
            gamma_init: gamma_min,
            gamma_min,
            gamma_max: [[60.0, 30.0, 50.0], [50.0, 20.0, 40.0]],
            law: AdaptiveLawConfig {
                gamma_type: GammaType::Pid,
                adaptive: true,
                adaptation_rate: 100.0,
                adaptation_sign: AdaptationSign::Corrected,
                robust_term: true,
                a_k_lower_row: [-0.5, -0.7],
                q_lyapunov: [[50.0, 0.0], [0.0, 50.0]],
                backstepping_c1_per_s: 0.3,
            },
        }
    }

    /// Check every field; the error names the offending one (`nominal` errors carry the
    /// plant crate's field path in the message).
    ///
    /// Does not judge the sampled-loop margin; see [`Self::sampled_loop_ratios`].
    pub fn validate(&self) -> Result<(), ControlError> {
        self.validated_p().map(|_| ())
    }

    fn validated_p(&self) -> Result<[[f64; 2]; 2], ControlError> {
        check_scalar("period_s", self.period_s, true)?;
        self.nominal
            .validate()
            .map_err(|e| ControlError::InvalidParameter {
                field: "nominal",
                problem: e.to_string(),
            })?;
        let active = self.law.gamma_type.active();
        for (j, names) in GAIN_NAMES.iter().enumerate() {
            check_gain_box(
                active,
                self.gamma_min[j],
                self.gamma_init[j],
                self.gamma_max[j],
                names,
            )?;
        }
        self.law.validated_p()
    }

    /// Smallest effective inertia `1 / (M_r^-1)_jj` of each joint over the elbow angle,
    /// kg m^2: what a velocity gain on joint `j` alone acts against in the worst pose.
    pub fn min_effective_inertia_kg_m2(&self) -> [f64; 2] {
        let mut out = [f64::INFINITY; 2];
        // M depends on q2 only, through cos q2; 181 poses over [0, pi] cover it.
        for k in 0..=180 {
            let q2 = std::f64::consts::PI * f64::from(k) / 180.0;
            let m = self.nominal.mass_matrix([0.0, q2]);
            let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
            out[0] = out[0].min(det / m[1][1]);
            out[1] = out[1].min(det / m[0][0]);
        }
        out
    }

    /// The largest gain per joint, N m s/rad, the observer can put on that joint's
    /// velocity error: the `Gamma_d` bound plus `|a22| M_jj` of the robust term (at the
    /// pose where `M_jj` is largest).
    pub fn velocity_gain_nm_s_per_rad(&self) -> [f64; 2] {
        let d_active = self.law.gamma_type.active()[2];
        let mut out = [0.0; 2];
        for (j, o) in out.iter_mut().enumerate() {
            let gd = if !d_active {
                0.0
            } else if self.law.adaptive {
                self.gamma_min[j][2]
                    .abs()
                    .max(self.gamma_max[j][2].abs())
                    .max(self.gamma_init[j][2].abs())
            } else {
                self.gamma_init[j][2].abs()
            };
            let m_jj_max = [0.0, std::f64::consts::PI]
                .iter()
                .map(|&q2| self.nominal.mass_matrix([0.0, q2])[j][j])
                .fold(0.0_f64, f64::max);
            let robust = if self.law.robust_term {
                self.law.a_k_lower_row[1].abs() * m_jj_max
            } else {
                0.0
            };
            *o = gd + robust;
        }
        out
    }

    /// The sampled-loop figure `g T / J` of seed notes section 3 per joint, with `g` this
    /// observer's velocity gain plus the feedback's `feedback_velocity_gain_nm_s_per_rad`
    /// (e.g. the cascade's velocity-loop `Kp`, joint side), and `J` the smallest effective
    /// nominal inertia. Must stay below about 2. With the paper's `Gamma_d2 = 40` at 1 kHz a
    /// direct-drive joint 2 (`J` about 4.5e-3) gives about 9: unstable; with `N = 50`
    /// (`J` about 0.11) about 0.4.
    pub fn sampled_loop_ratios(&self, feedback_velocity_gain_nm_s_per_rad: [f64; 2]) -> [f64; 2] {
        let g = self.velocity_gain_nm_s_per_rad();
        let j = self.min_effective_inertia_kg_m2();
        [
            (g[0] + feedback_velocity_gain_nm_s_per_rad[0].abs()) * self.period_s / j[0],
            (g[1] + feedback_velocity_gain_nm_s_per_rad[1].abs()) * self.period_s / j[1],
        ]
    }
}

/// What one [`ArmObserver::step`] produced (all at tick `k`, per joint).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmObserverOutput {
    /// The compensation `c = u_hat_d + u_rc`, joint-side N m: subtract it from the joint
    /// torque command.
    pub compensation_nm: [f64; 2],
    /// `u_hat_d,j = Gamma_j . E_j`, N m (gains before this step's update).
    pub u_hat_d_nm: [f64; 2],
    /// The robust term `u_rc`, N m (0 when disabled).
    pub u_rc_nm: [f64; 2],
    /// Position error `q - q_r`, rad.
    pub error_rad: [f64; 2],
    /// Velocity error `q' - q_r'`, rad/s.
    pub error_rad_s: [f64; 2],
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct ArmState {
    q_r_rad: [f64; 2],
    qd_r_rad_s: [f64; 2],
    gamma: [[f64; 3]; 2],
    /// `int e_j`, rad s (backward rectangle).
    int_err_rad_s: [f64; 2],
}

/// The two-joint adaptive open-loop observer (see the [module docs](super)).
#[derive(Debug, Clone, PartialEq)]
pub struct ArmObserver {
    cfg: ArmObserverConfig,
    active: [bool; 3],
    p: [[f64; 2]; 2],
    state: ArmState,
}

impl ArmObserver {
    /// Validate `cfg`, solve for the per-joint `P`, and start at rest at zero (call
    /// [`ArmObserver::reset`] with the measured state before the first step).
    pub fn new(cfg: ArmObserverConfig) -> Result<Self, ControlError> {
        let p = cfg.validated_p()?;
        let active = cfg.law.gamma_type.active();
        let mut obs = Self {
            cfg,
            active,
            p,
            state: ArmState {
                q_r_rad: [0.0; 2],
                qd_r_rad_s: [0.0; 2],
                gamma: [
                    masked(active, cfg.gamma_init[0]),
                    masked(active, cfg.gamma_init[1]),
                ],
                int_err_rad_s: [0.0; 2],
            },
        };
        obs.reset([0.0; 2], [0.0; 2]);
        Ok(obs)
    }

    /// Bumpless (re)start: nominal state := measured, integrals zero, gains back to
    /// `gamma_init`. Non-finite values are replaced by zero.
    pub fn reset(&mut self, q_rad: [f64; 2], qd_rad_s: [f64; 2]) {
        let f = |v: f64| if v.is_finite() { v } else { 0.0 };
        self.state = ArmState {
            q_r_rad: [f(q_rad[0]), f(q_rad[1])],
            qd_r_rad_s: [f(qd_rad_s[0]), f(qd_rad_s[1])],
            gamma: [
                masked(self.active, self.cfg.gamma_init[0]),
                masked(self.active, self.cfg.gamma_init[1]),
            ],
            int_err_rad_s: [0.0; 2],
        };
    }

    /// One tick: measured joint angles and velocities at tick `k` and the feedback output
    /// `u_nm` (joint-side N m, NOT the applied torque) that goes to the plant over
    /// `[k, k+1]` together with `-c_k` (and any friction feed-forward). Returns `c_k`,
    /// adapts the gains and advances the nominal arm by one period with `u_nm`.
    ///
    /// # Errors
    /// [`ControlError::NonFiniteInput`] naming the input if one is not finite, or `"u_nm"`
    /// if the state would overflow; the state is unchanged.
    pub fn step(
        &mut self,
        q_meas_rad: [f64; 2],
        qd_meas_rad_s: [f64; 2],
        u_nm: [f64; 2],
    ) -> Result<ArmObserverOutput, ControlError> {
        let inputs = [
            q_meas_rad[0],
            q_meas_rad[1],
            qd_meas_rad_s[0],
            qd_meas_rad_s[1],
            u_nm[0],
            u_nm[1],
        ];
        if !all_finite(inputs) {
            for (name, v) in [
                ("q_meas_rad", q_meas_rad),
                ("qd_meas_rad_s", qd_meas_rad_s),
                ("u_nm", u_nm),
            ] {
                if !(v[0].is_finite() && v[1].is_finite()) {
                    return Err(ControlError::NonFiniteInput(name));
                }
            }
        }
        let cfg = &self.cfg;
        let t = cfg.period_s;
        let s0 = &self.state;
        let mut next = *s0;

        let e = [q_meas_rad[0] - s0.q_r_rad[0], q_meas_rad[1] - s0.q_r_rad[1]];
        let ed = [
            qd_meas_rad_s[0] - s0.qd_r_rad_s[0],
            qd_meas_rad_s[1] - s0.qd_r_rad_s[1],
        ];

        // M_r at the measured pose, and its inverse (M_r is SPD for a validated arm).
        let m = cfg.nominal.mass_matrix(q_meas_rad);
        let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
        let m_inv = [
            [m[1][1] / det, -m[0][1] / det],
            [-m[1][0] / det, m[0][0] / det],
        ];

        let mut out = ArmObserverOutput {
            error_rad: e,
            error_rad_s: ed,
            ..ArmObserverOutput::default()
        };

        // Robust term, Eq. 33 read consistently: u_rc = -M_r(q) [K1 Z1 + K2 (Z2 + alpha1)],
        // Z1 = e, alpha1 = -c1 Z1, Z2 = x_e2 - alpha1 (so Z2 + alpha1 = e' and c1 cancels).
        // The minus sign goes with A_k = [[0, I], [K1, K2]] (K negative definite); the
        // paper's printed "+M_r" pairs with the opposite convention of Eq. 34.
        if cfg.law.robust_term {
            let (k1, k2) = (cfg.law.a_k_lower_row[0], cfg.law.a_k_lower_row[1]);
            let mut v = [0.0; 2];
            for j in 0..2 {
                let z1 = e[j];
                let alpha1 = -cfg.law.backstepping_c1_per_s * z1;
                let z2 = ed[j] - alpha1;
                v[j] = k1 * z1 + k2 * (z2 + alpha1);
            }
            out.u_rc_nm = [
                -(m[0][0] * v[0] + m[0][1] * v[1]),
                -(m[1][0] * v[0] + m[1][1] * v[1]),
            ];
        }

        // s = B_r^T P x_e = M_r^-1 (p12 e + p22 e'), per joint.
        let w = [
            self.p[0][1] * e[0] + self.p[1][1] * ed[0],
            self.p[0][1] * e[1] + self.p[1][1] * ed[1],
        ];
        let s = [
            m_inv[0][0] * w[0] + m_inv[0][1] * w[1],
            m_inv[1][0] * w[0] + m_inv[1][1] * w[1],
        ];

        for j in 0..2 {
            next.int_err_rad_s[j] = s0.int_err_rad_s[j] + t * e[j];
            let big_e = [e[j], next.int_err_rad_s[j], ed[j]];
            let g = s0.gamma[j];
            out.u_hat_d_nm[j] = g[0] * big_e[0] + g[1] * big_e[1] + g[2] * big_e[2];
            out.compensation_nm[j] = out.u_hat_d_nm[j] + out.u_rc_nm[j];
            if cfg.law.adaptive {
                let k = cfg.law.adaptation_sign.factor() * cfg.law.adaptation_rate * s[j];
                for i in 0..3 {
                    if self.active[i] {
                        next.gamma[j][i] = projection_step(
                            g[i],
                            k * big_e[i],
                            t,
                            cfg.gamma_min[j][i],
                            cfg.gamma_max[j][i],
                        );
                    }
                }
            }
        }

        // Nominal arm driven by u only: one classical RK4 step with u held (ZOH), like the
        // plant sees its torque. At 1 kHz against the loop bandwidths of tens of Hz the
        // RK4 truncation error is negligible; the cost is four inverse-dynamics solves.
        let (q1, qd1) = rk4_arm(&cfg.nominal, s0.q_r_rad, s0.qd_r_rad_s, u_nm, t);
        next.q_r_rad = q1;
        next.qd_r_rad_s = qd1;

        let [g0, g1] = next.gamma;
        let finite = all_finite([
            out.compensation_nm[0],
            out.compensation_nm[1],
            next.q_r_rad[0],
            next.q_r_rad[1],
            next.qd_r_rad_s[0],
            next.qd_r_rad_s[1],
            next.int_err_rad_s[0],
            next.int_err_rad_s[1],
            g0[0],
            g0[1],
            g0[2],
            g1[0],
            g1[1],
            g1[2],
        ]);
        if !finite {
            return Err(ControlError::NonFiniteInput("u_nm"));
        }
        self.state = next;
        Ok(out)
    }

    /// Current gains per joint `[Gamma_p, Gamma_i, Gamma_d]` (inactive entries 0).
    pub fn gains(&self) -> [[f64; 3]; 2] {
        self.state.gamma
    }

    /// The per-joint Lyapunov matrix `P` (the 4x4 one is its block form).
    pub fn p_matrix(&self) -> [[f64; 2]; 2] {
        self.p
    }

    /// The configuration it was built from.
    pub fn config(&self) -> &ArmObserverConfig {
        &self.cfg
    }

    /// Nominal arm state `(q_r rad, q_r' rad/s)` predicted for the next tick.
    pub fn nominal_state(&self) -> ([f64; 2], [f64; 2]) {
        (self.state.q_r_rad, self.state.qd_r_rad_s)
    }
}

/// One step of the plant crate's RK4 ([`servolab_plant::rk4_step`]) on the state
/// `[q1, q2, q1', q2']` of `q'' = M^-1 (u - C q')` with `u` held: the nominal arm is
/// integrated by the same integrator as the true one.
fn rk4_arm(
    arm: &ArmParams,
    q: [f64; 2],
    qd: [f64; 2],
    u: [f64; 2],
    h: f64,
) -> ([f64; 2], [f64; 2]) {
    let f = |_t: f64, x: &[f64; 4]| {
        let a = arm.forward_dynamics([x[0], x[1]], [x[2], x[3]], u);
        [x[2], x[3], a[0], a[1]]
    };
    let x = rk4_step(f, 0.0, &[q[0], q[1], qd[0], qd[1]], h);
    ([x[0], x[1]], [x[2], x[3]])
}
