//! Single-axis adaptive open-loop observer: the paper's motor velocity loop (Sec. 4.1).

use serde::{Deserialize, Serialize};

use super::{
    AdaptationSign, AdaptiveLawConfig, GammaType, all_finite, check_gain_box, check_scalar, masked,
    projection_step,
};
use crate::ControlError;

/// Which output `y` of the motor the error vector `E(y_e)` is built from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum MotorOutput {
    /// `y = w` (velocity control, the paper's case): `E = [w - w_n, int(w - w_n),
    /// d(w - w_n)/dt] = [x_e2, x_e1, x_e2']`. The integral of the velocity error is the
    /// position error itself, so no extra integrator is needed. The D entry is a backward
    /// difference of the measured velocity error (a second difference of the encoder):
    /// allowed, but noisy and a large gain at the Nyquist frequency (`2 Gamma_d / T`).
    Velocity,
    /// `y = theta`: `E = [theta - theta_n, int(theta - theta_n), w - w_n]`. The integral is
    /// a backward-rectangle sum at the sample period. Kept for the comparison study of the
    /// seed notes (with `y = theta` the observer does worse than the DOB).
    Position,
}

/// Configuration of a [`MotorObserver`].
///
/// All fields are public and documented; [`MotorObserverConfig::paper`] gives the paper's
/// values, [`MotorObserverConfig::validate`] checks a hand-built one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorObserverConfig {
    /// Sample period `T`, s (`> 0`). The paper's gains need `T <= 1e-5` (100 kHz): see
    /// [`MotorObserverConfig::sampled_loop_ratio`] and `docs/algorithm.md`.
    pub period_s: f64,
    /// Nominal inertia `J_n`, kg m^2 (`> 0`). Paper: 2.747e-4.
    pub nominal_inertia_kg_m2: f64,
    /// Nominal viscous friction `B_n`, N m s/rad (`>= 0`). Paper: 2.7312e-4.
    pub nominal_viscous_nm_s_per_rad: f64,
    /// The output `y` the error vector is built from. Paper: [`MotorOutput::Velocity`].
    pub output: MotorOutput,
    /// Initial gains `[Gamma_p, Gamma_i, Gamma_d]` (also the fixed gains when
    /// `adaptive` is false). Units follow `E`: with `y = w`, N m s/rad, N m/rad,
    /// N m s^2/rad; with `y = theta`, N m/rad, N m/(rad s), N m s/rad. Must lie in
    /// `[gamma_min, gamma_max]` (active entries). Paper: not given; `paper()` starts at
    /// `gamma_min`.
    pub gamma_init: [f64; 3],
    /// Lower bounds of the projection box (active entries). Paper: `[10, 5, -]`.
    pub gamma_min: [f64; 3],
    /// Upper bounds of the projection box (active entries). Paper: `[60, 40, -]`.
    pub gamma_max: [f64; 3],
    /// The adaptive law and robust term (shared with the other observer).
    pub law: AdaptiveLawConfig,
}

impl MotorObserverConfig {
    /// The paper's motor case (Sec. 4.1) at 100 kHz: `J_n = 2.747e-4`, `B_n = 2.7312e-4`,
    /// `y = w`, `Gamma_pi` in `[10, 60] x [5, 40]` starting at the lower bounds,
    /// `eta = 10`, `A_k = [[0, 1], [-2, -10]]`, `Q = diag(4, 4)`, `c1 = 10`, adaptive,
    /// corrected sign, robust term on.
    pub fn paper() -> Self {
        Self {
            period_s: 1e-5,
            nominal_inertia_kg_m2: 2.747e-4,
            nominal_viscous_nm_s_per_rad: 2.7312e-4,
            output: MotorOutput::Velocity,
            gamma_init: [10.0, 5.0, 0.0],
            gamma_min: [10.0, 5.0, 0.0],
            gamma_max: [60.0, 40.0, 0.0],
            law: AdaptiveLawConfig {
                gamma_type: GammaType::Pi,
                adaptive: true,
                adaptation_rate: 10.0,
                adaptation_sign: AdaptationSign::Corrected,
                robust_term: true,
                a_k_lower_row: [-2.0, -10.0],
                q_lyapunov: [[4.0, 0.0], [0.0, 4.0]],
                backstepping_c1_per_s: 10.0,
            },
        }
    }

    /// Check every field; the error names the offending one.
    ///
    /// Does not judge the sampled-loop margin, which depends on the true plant inertia
    /// and the feedback gains; use [`MotorObserverConfig::sampled_loop_ratio`] for that.
    pub fn validate(&self) -> Result<(), ControlError> {
        self.validated_p().map(|_| ())
    }

    fn validated_p(&self) -> Result<[[f64; 2]; 2], ControlError> {
        check_scalar("period_s", self.period_s, true)?;
        check_scalar("nominal_inertia_kg_m2", self.nominal_inertia_kg_m2, true)?;
        check_scalar(
            "nominal_viscous_nm_s_per_rad",
            self.nominal_viscous_nm_s_per_rad,
            false,
        )?;
        check_gain_box(
            self.law.gamma_type.active(),
            self.gamma_min,
            self.gamma_init,
            self.gamma_max,
            &[
                ("gamma_min[0]", "gamma_init[0]", "gamma_max[0]"),
                ("gamma_min[1]", "gamma_init[1]", "gamma_max[1]"),
                ("gamma_min[2]", "gamma_init[2]", "gamma_max[2]"),
            ],
        )?;
        self.law.validated_p()
    }

    /// The largest gain, N m s/rad, the observer can put on the velocity error at the
    /// Nyquist frequency: the velocity-error entry's upper bound (`Gamma_p` for `y = w`,
    /// `Gamma_d` for `y = theta`), `2 Gamma_d / T` for the differenced velocity error
    /// (`y = w` with PID), and `J_n k2` of the robust term.
    pub fn velocity_gain_nm_s_per_rad(&self) -> f64 {
        let active = self.law.gamma_type.active();
        let bound = |i: usize| {
            if active[i] {
                let init = self.gamma_init[i].abs();
                if self.law.adaptive {
                    init.max(self.gamma_min[i].abs())
                        .max(self.gamma_max[i].abs())
                } else {
                    init
                }
            } else {
                0.0
            }
        };
        let observer = match self.output {
            MotorOutput::Velocity => bound(0) + 2.0 * bound(2) / self.period_s,
            MotorOutput::Position => bound(2),
        };
        let robust = if self.law.robust_term {
            (self.nominal_inertia_kg_m2 * self.law.a_k_lower_row[1]).abs()
        } else {
            0.0
        };
        observer + robust
    }

    /// The sampled-loop figure `g T / J` of seed notes section 3 for a plant of inertia
    /// `plant_inertia_kg_m2`, with `g` this observer's velocity gain
    /// ([`Self::velocity_gain_nm_s_per_rad`]) plus the feedback controller's
    /// `feedback_velocity_gain_nm_s_per_rad` (e.g. the PI's `Kp`). The loop is stable only
    /// if it is below about 2. The paper's case at 100 kHz on the true `J = 3.2964e-4`:
    /// `(60 + 2 + 0.0027) 1e-5 / 3.2964e-4 = 1.88`; on the nominal `J_n` it would be
    /// 2.26, so the paper's numbers rely on the true inertia exceeding the nominal one.
    pub fn sampled_loop_ratio(
        &self,
        plant_inertia_kg_m2: f64,
        feedback_velocity_gain_nm_s_per_rad: f64,
    ) -> f64 {
        (self.velocity_gain_nm_s_per_rad() + feedback_velocity_gain_nm_s_per_rad.abs())
            * self.period_s
            / plant_inertia_kg_m2
    }
}

/// What one [`MotorObserver::step`] produced (all at tick `k`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ObserverOutput {
    /// The compensation `c = u_hat_d + u_rc`, N m: subtract it from the plant input.
    pub compensation_nm: f64,
    /// The adaptive part `u_hat_d = Gamma . E`, N m (gains before this step's update).
    pub u_hat_d_nm: f64,
    /// The backstepping robust term `u_rc`, N m (0 when disabled).
    pub u_rc_nm: f64,
    /// Position error `theta - theta_n`, rad.
    pub error_pos_rad: f64,
    /// Velocity error `w - w_n`, rad/s.
    pub error_vel_rad_s: f64,
}

/// Exact ZOH discretisation of the nominal motor `J_n w' = u - B_n w`, `theta' = w`
/// over one period with `u` held:
/// `w+ = a w + b u`, `theta+ = theta + c w + d u`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MotorZoh {
    pub(crate) a: f64,
    pub(crate) b: f64,
    pub(crate) c: f64,
    pub(crate) d: f64,
}

impl MotorZoh {
    pub(crate) fn new(j: f64, bv: f64, t: f64) -> Self {
        // x = (B_n / J_n) T. g1 = (1 - e^-x)/x, g2 = (x - 1 + e^-x)/x^2, both smooth at 0;
        // a short series avoids the cancellation in g2 for the tiny x of the paper's case
        // (x ~ 1e-5).
        let x = bv / j * t;
        let (g1, g2) = if x < 1e-3 {
            (
                1.0 - x / 2.0 + x * x / 6.0 - x * x * x / 24.0,
                0.5 - x / 6.0 + x * x / 24.0 - x * x * x / 120.0,
            )
        } else {
            (-(-x).exp_m1() / x, (x + (-x).exp_m1()) / (x * x))
        };
        Self {
            a: (-x).exp(),
            b: t * g1 / j,
            c: t * g1,
            d: t * t * g2 / j,
        }
    }
}

/// The mutable part of the observer (replaced as a whole, so a rejected step leaves it
/// untouched).
#[derive(Debug, Clone, Copy, PartialEq)]
struct MotorState {
    pos_n_rad: f64,
    vel_n_rad_s: f64,
    gamma: [f64; 3],
    /// `int(theta - theta_n)` for `y = theta`, rad s.
    int_pos_err_rad_s: f64,
    /// Last velocity error, for the D entry with `y = w`, rad/s.
    prev_vel_err_rad_s: f64,
}

/// The single-axis adaptive open-loop observer (see the [module docs](super)).
#[derive(Debug, Clone, PartialEq)]
pub struct MotorObserver {
    cfg: MotorObserverConfig,
    active: [bool; 3],
    p: [[f64; 2]; 2],
    /// `B_r^T P x_e = s_pos e + s_vel e'`: `[p12 / J_n, p22 / J_n]`.
    s_coef: [f64; 2],
    zoh: MotorZoh,
    state: MotorState,
}

impl MotorObserver {
    /// Validate `cfg`, solve for `P`, and start at rest at zero (call
    /// [`MotorObserver::reset`] with the measured state before the first step).
    pub fn new(cfg: MotorObserverConfig) -> Result<Self, ControlError> {
        let p = cfg.validated_p()?;
        let active = cfg.law.gamma_type.active();
        let j = cfg.nominal_inertia_kg_m2;
        let mut obs = Self {
            cfg,
            active,
            p,
            s_coef: [p[0][1] / j, p[1][1] / j],
            zoh: MotorZoh::new(j, cfg.nominal_viscous_nm_s_per_rad, cfg.period_s),
            state: MotorState {
                pos_n_rad: 0.0,
                vel_n_rad_s: 0.0,
                gamma: masked(active, cfg.gamma_init),
                int_pos_err_rad_s: 0.0,
                prev_vel_err_rad_s: 0.0,
            },
        };
        obs.reset(0.0, 0.0);
        Ok(obs)
    }

    /// Bumpless (re)start: nominal state := the measured one (so the errors start at
    /// zero), integral and difference memories zeroed, gains back to `gamma_init`.
    /// Non-finite values are replaced by zero.
    pub fn reset(&mut self, pos_rad: f64, vel_rad_s: f64) {
        let finite_or_zero = |v: f64| if v.is_finite() { v } else { 0.0 };
        self.state = MotorState {
            pos_n_rad: finite_or_zero(pos_rad),
            vel_n_rad_s: finite_or_zero(vel_rad_s),
            gamma: masked(self.active, self.cfg.gamma_init),
            int_pos_err_rad_s: 0.0,
            prev_vel_err_rad_s: 0.0,
        };
    }

    /// One tick: measurement `(pos_meas_rad, vel_meas_rad_s)` at tick `k` and the feedback
    /// output `u_nm` (NOT the applied torque) that goes to the plant over `[k, k+1]`
    /// together with `-c_k`. Returns `c_k`, then adapts the gains and advances the nominal
    /// model by one period with `u_nm`.
    ///
    /// # Errors
    /// [`ControlError::NonFiniteInput`] naming the input if one is not finite, or `"u_nm"`
    /// if an input is so large that the state would overflow; the state is unchanged.
    pub fn step(
        &mut self,
        pos_meas_rad: f64,
        vel_meas_rad_s: f64,
        u_nm: f64,
    ) -> Result<ObserverOutput, ControlError> {
        if !all_finite([pos_meas_rad, vel_meas_rad_s, u_nm]) {
            for (name, v) in [
                ("pos_meas_rad", pos_meas_rad),
                ("vel_meas_rad_s", vel_meas_rad_s),
                ("u_nm", u_nm),
            ] {
                if !v.is_finite() {
                    return Err(ControlError::NonFiniteInput(name));
                }
            }
        }
        let cfg = &self.cfg;
        let t = cfg.period_s;
        let mut next = self.state;

        // Error state x_e = [e, e'] against the nominal model's prediction for tick k.
        let e = pos_meas_rad - self.state.pos_n_rad;
        let ev = vel_meas_rad_s - self.state.vel_n_rad_s;

        // Error vector E(y_e) = [E_p, E_i, E_d].
        let big_e = match cfg.output {
            MotorOutput::Velocity => {
                next.prev_vel_err_rad_s = ev;
                [ev, e, (ev - self.state.prev_vel_err_rad_s) / t]
            }
            MotorOutput::Position => {
                next.int_pos_err_rad_s = self.state.int_pos_err_rad_s + t * e;
                [e, next.int_pos_err_rad_s, ev]
            }
        };

        // u_hat_d = Gamma . E (inactive gains are zero).
        let g = self.state.gamma;
        let u_hat_d = g[0] * big_e[0] + g[1] * big_e[1] + g[2] * big_e[2];

        // Robust term, Eq. 34 read with Z2 = x_e2 - alpha1: u_rc = J_n [k1 Z1 + k2 (Z2 + alpha1)]
        // with k1 = -a21, k2 = -a22. Z2 + alpha1 = x_e2, so c1 cancels.
        let u_rc = if cfg.law.robust_term {
            let z1 = e;
            let alpha1 = -cfg.law.backstepping_c1_per_s * z1;
            let z2 = ev - alpha1;
            let (k1, k2) = (-cfg.law.a_k_lower_row[0], -cfg.law.a_k_lower_row[1]);
            cfg.nominal_inertia_kg_m2 * (k1 * z1 + k2 * (z2 + alpha1))
        } else {
            0.0
        };

        // Adaptive law Gamma' = sign eta (B_r^T P x_e) E, B_r = [0; 1/J_n], then the
        // discrete projection.
        if cfg.law.adaptive {
            let s = self.s_coef[0] * e + self.s_coef[1] * ev;
            let k = cfg.law.adaptation_sign.factor() * cfg.law.adaptation_rate * s;
            for i in 0..3 {
                if self.active[i] {
                    next.gamma[i] =
                        projection_step(g[i], k * big_e[i], t, cfg.gamma_min[i], cfg.gamma_max[i]);
                }
            }
        }

        // Nominal plant, driven by u only, exact ZOH over [k, k+1].
        let z = &self.zoh;
        next.pos_n_rad = self.state.pos_n_rad + z.c * self.state.vel_n_rad_s + z.d * u_nm;
        next.vel_n_rad_s = z.a * self.state.vel_n_rad_s + z.b * u_nm;

        let out = ObserverOutput {
            compensation_nm: u_hat_d + u_rc,
            u_hat_d_nm: u_hat_d,
            u_rc_nm: u_rc,
            error_pos_rad: e,
            error_vel_rad_s: ev,
        };
        let finite = all_finite([
            out.compensation_nm,
            next.pos_n_rad,
            next.vel_n_rad_s,
            next.int_pos_err_rad_s,
            big_e[2],
            next.gamma[0],
            next.gamma[1],
            next.gamma[2],
        ]);
        if !finite {
            return Err(ControlError::NonFiniteInput("u_nm"));
        }
        self.state = next;
        Ok(out)
    }

    /// Current gains `[Gamma_p, Gamma_i, Gamma_d]` (inactive entries 0).
    pub fn gains(&self) -> [f64; 3] {
        self.state.gamma
    }

    /// The Lyapunov matrix `P` solving `A_k^T P + P A_k = -Q`.
    pub fn p_matrix(&self) -> [[f64; 2]; 2] {
        self.p
    }

    /// The configuration it was built from.
    pub fn config(&self) -> &MotorObserverConfig {
        &self.cfg
    }

    /// Nominal model state `(theta_n rad, w_n rad/s)` predicted for the next tick.
    pub fn nominal_state(&self) -> (f64, f64) {
        (self.state.pos_n_rad, self.state.vel_n_rad_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The ZOH coefficients match the closed form at a large `x` (no series) and tend to
    /// the pure-inertia values `T/J`, `T`, `T^2/(2J)` as `B_n -> 0`.
    #[test]
    fn zoh_coefficients() {
        let (j, b, t) = (2.0, 3.0, 0.5);
        let z = MotorZoh::new(j, b, t);
        let lam = b / j;
        let a = (-lam * t).exp();
        assert!((z.a - a).abs() < 1e-15);
        assert!((z.b - (1.0 - a) / b).abs() < 1e-15);
        assert!((z.c - (1.0 - a) / lam).abs() < 1e-15);
        assert!((z.d - (t - (1.0 - a) / lam) / (lam * j)).abs() < 1e-14);
        let z0 = MotorZoh::new(j, 0.0, t);
        assert_eq!((z0.a, z0.b, z0.c, z0.d), (1.0, t / j, t, t * t / (2.0 * j)));
        // Just inside the series branch it agrees with the closed form.
        let x: f64 = 0.999e-3;
        let s = MotorZoh::new(1.0, x, 1.0);
        assert!((s.c - (-(-x).exp_m1() / x)).abs() < 1e-14);
        assert!((s.d - (x + (-x).exp_m1()) / (x * x)).abs() < 1e-9);
    }
}
