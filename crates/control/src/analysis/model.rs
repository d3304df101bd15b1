//! The linear tick model of one axis and its closed-loop state matrix.

use nalgebra::DMatrix;

use crate::observer::MotorZoh;

/// The feedback law of the loop, linearised (no saturation, zero reference).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FeedbackModel {
    /// The position/velocity cascade: position P(I) into a velocity PI on the filtered
    /// encoder-difference velocity (`crate::cascade::Cascade`).
    Cascade {
        /// Position gain, 1/s.
        kp_pos_per_s: f64,
        /// Position integral gain, 1/s^2.
        ki_pos_per_s2: f64,
        /// Velocity gain, N m s/rad.
        kp_vel_nm_s_per_rad: f64,
        /// Velocity integral gain, N m/rad.
        ki_vel_nm_per_rad: f64,
        /// Cut-off of the velocity filter, Hz.
        velocity_filter_hz: f64,
    },
    /// A velocity PI on the filtered encoder-difference velocity (`crate::pi::VelocityPi`
    /// with `crate::filter::VelocityEstimator`): no position feedback.
    VelocityPi {
        /// Proportional gain, N m s/rad.
        kp_nm_s_per_rad: f64,
        /// Integral gain, N m/rad.
        ki_nm_per_rad: f64,
        /// Cut-off of the velocity filter, Hz.
        velocity_filter_hz: f64,
    },
}

impl FeedbackModel {
    fn velocity_filter_hz(&self) -> f64 {
        match *self {
            FeedbackModel::Cascade {
                velocity_filter_hz, ..
            }
            | FeedbackModel::VelocityPi {
                velocity_filter_hz, ..
            } => velocity_filter_hz,
        }
    }
}

/// Where the observer takes the measured velocity from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EstimatorModel {
    /// The feedback law's filtered encoder difference (the paper's structure).
    Feedback,
    /// The type-2 tracking estimator of `crate::scheme::TrackingVelocity`: gains
    /// `[l1, l2]` (dimensionless, 1/s) of `x_hat = xbar + L (q - xbar_1)`.
    Tracking {
        /// Position gain `l1`.
        l1: f64,
        /// Velocity gain `l2`, 1/s.
        l2_per_s: f64,
    },
}

/// Which error vector the observer forms (see `crate::observer`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObserverForm {
    /// Position output (the arm): `E = [e, int e, e']`.
    Position,
    /// Velocity output (the motor): `E = [e', e, .]` (the D entry is not modelled).
    Velocity,
}

/// The adaptive observer at frozen gains, linearised at rest (the arm's Coriolis term
/// is quadratic in the velocity and drops out).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObserverModel {
    /// Error vector.
    pub form: ObserverForm,
    /// Frozen gains `[p, i, d]` on `E`.
    pub gains: [f64; 3],
    /// Lower row `[a21, a22]` of `A_k` when the robust term is on.
    pub robust_a_k_lower_row: Option<[f64; 2]>,
    /// Nominal inertia (the arm: `M_jj` at the pose), kg m^2.
    pub nominal_inertia_kg_m2: f64,
    /// Nominal viscous friction, N m s/rad.
    pub nominal_viscous_nm_s_per_rad: f64,
    /// Ticks by which the feedback output is delayed into the nominal model.
    pub nominal_input_delay_ticks: usize,
    /// Ticks over which the measured state is predicted with the commanded torques
    /// before it is compared with the nominal (0: no prediction).
    pub predictor_ticks: usize,
    /// The velocity the observer uses.
    pub velocity: EstimatorModel,
}

/// One axis closed around its plant: `J w' = p - B w`, `q' = w`, `p_k = tau_{k-d}`
/// held over `[k, k+1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopModel {
    /// Sample period, s.
    pub period_s: f64,
    /// Plant inertia, kg m^2.
    pub plant_inertia_kg_m2: f64,
    /// Plant viscous friction, N m s/rad.
    pub plant_viscous_nm_s_per_rad: f64,
    /// Command-path delay `d`, ticks (0: the command computed at tick `k` acts over
    /// `[k, k+1]`, the simulated card's timing).
    pub transport_delay_ticks: usize,
    /// The feedback law.
    pub feedback: FeedbackModel,
    /// The observer, if any.
    pub observer: Option<ObserverModel>,
}

/// Index layout of the state vector.
#[derive(Debug, Clone, Copy)]
struct Layout {
    q: usize,
    w: usize,
    /// `tau_{k-1} .. tau_{k-d}` (the plant's delay line), `d` entries from here.
    tau: usize,
    d: usize,
    q_prev: usize,
    v_filt: usize,
    i_vel: usize,
    i_pos: usize,
    qr: usize,
    wr: usize,
    int_e: usize,
    /// `u_{k-1} .. u_{k-dn}`.
    u_hist: usize,
    dn: usize,
    /// `tau_{k-1} .. tau_{k-dp}` (the predictor's own record of the commands).
    p_hist: usize,
    dp: usize,
    qh: usize,
    vh: usize,
    n: usize,
}

impl LoopModel {
    fn layout(&self) -> Layout {
        let d = self.transport_delay_ticks;
        let (dn, dp) = self
            .observer
            .map_or((0, 0), |o| (o.nominal_input_delay_ticks, o.predictor_ticks));
        let mut n = 0;
        let mut take = |k: usize| {
            let i = n;
            n += k;
            i
        };
        let q = take(1);
        let w = take(1);
        let tau = take(d);
        let q_prev = take(1);
        let v_filt = take(1);
        let i_vel = take(1);
        // The position integrator only with a position integral gain (else it is a dead
        // state, an exact eigenvalue 1 nothing depends on).
        let pos_integral = usize::from(matches!(
            self.feedback,
            FeedbackModel::Cascade { ki_pos_per_s2, .. } if ki_pos_per_s2 != 0.0
        ));
        let i_pos = take(pos_integral);
        let obs = usize::from(self.observer.is_some());
        let qr = take(obs);
        let wr = take(obs);
        // The error integral only when it has a gain (else a dead state, eigenvalue 1).
        let integral = usize::from(
            self.observer
                .is_some_and(|o| o.form == ObserverForm::Position && o.gains[1] != 0.0),
        );
        let int_e = take(integral);
        let u_hist = take(dn);
        let p_hist = take(dp);
        let tracking = usize::from(matches!(
            self.observer.map(|o| o.velocity),
            Some(EstimatorModel::Tracking { .. })
        ));
        let qh = take(tracking);
        let vh = take(tracking);
        Layout {
            q,
            w,
            tau,
            d,
            q_prev,
            v_filt,
            i_vel,
            i_pos,
            qr,
            wr,
            int_e,
            u_hist,
            dn,
            p_hist,
            dp,
            qh,
            vh,
            n,
        }
    }

    /// Dimension of the state vector.
    pub fn order(&self) -> usize {
        self.layout().n
    }

    /// One controller tick and one plant period on the state `x` (written to `y`): the
    /// same difference equations, in the same order, as the control laws.
    fn tick(&self, l: &Layout, x: &[f64], y: &mut [f64]) {
        let t = self.period_s;
        y.copy_from_slice(x);
        let q = x[l.q];
        // Velocity estimator: backward difference into the first-order low-pass.
        let a = (-2.0 * core::f64::consts::PI * self.feedback.velocity_filter_hz() * t).exp();
        let v = a * x[l.v_filt] + (1.0 - a) * (q - x[l.q_prev]) / t;
        y[l.v_filt] = v;
        y[l.q_prev] = q;
        let u = match self.feedback {
            FeedbackModel::Cascade {
                kp_pos_per_s,
                ki_pos_per_s2,
                kp_vel_nm_s_per_rad,
                ki_vel_nm_per_rad,
                ..
            } => {
                let e = -q;
                let i_pos = if ki_pos_per_s2 != 0.0 {
                    let i = x[l.i_pos] + ki_pos_per_s2 * t * e;
                    y[l.i_pos] = i;
                    i
                } else {
                    0.0
                };
                let ev = kp_pos_per_s * e + i_pos - v;
                let i_vel = x[l.i_vel] + ki_vel_nm_per_rad * t * ev;
                y[l.i_vel] = i_vel;
                kp_vel_nm_s_per_rad * ev + i_vel
            }
            FeedbackModel::VelocityPi {
                kp_nm_s_per_rad,
                ki_nm_per_rad,
                ..
            } => {
                let ev = -v;
                let i_vel = x[l.i_vel] + ki_nm_per_rad * t * ev;
                y[l.i_vel] = i_vel;
                kp_nm_s_per_rad * ev + i_vel
            }
        };
        let mut c = 0.0;
        if let Some(o) = &self.observer {
            let zoh = MotorZoh::new(o.nominal_inertia_kg_m2, o.nominal_viscous_nm_s_per_rad, t);
            let v_obs = match o.velocity {
                EstimatorModel::Feedback => v,
                EstimatorModel::Tracking { l1, l2_per_s } => {
                    let qbar = x[l.qh] + t * x[l.vh];
                    let r = q - qbar;
                    y[l.qh] = qbar + l1 * r;
                    let vh = x[l.vh] + l2_per_s * r;
                    y[l.vh] = vh;
                    vh
                }
            };
            // Predict the measured state over the commands not yet applied (oldest first).
            let (mut qm, mut wm) = (q, v_obs);
            for j in 0..l.dp {
                let p = x[l.p_hist + l.dp - 1 - j];
                let q_next = qm + zoh.c * wm + zoh.d * p;
                wm = zoh.a * wm + zoh.b * p;
                qm = q_next;
            }
            let e = qm - x[l.qr];
            let ed = wm - x[l.wr];
            let g = o.gains;
            c = match o.form {
                ObserverForm::Position => {
                    let int_e = if g[1] != 0.0 {
                        let i = x[l.int_e] + t * e;
                        y[l.int_e] = i;
                        i
                    } else {
                        0.0
                    };
                    g[0] * e + g[1] * int_e + g[2] * ed
                }
                ObserverForm::Velocity => g[0] * ed + g[1] * e,
            };
            if let Some([a21, a22]) = o.robust_a_k_lower_row {
                c -= o.nominal_inertia_kg_m2 * (a21 * e + a22 * ed);
            }
            let u_nom = if l.dn == 0 { u } else { x[l.u_hist + l.dn - 1] };
            y[l.qr] = x[l.qr] + zoh.c * x[l.wr] + zoh.d * u_nom;
            y[l.wr] = zoh.a * x[l.wr] + zoh.b * u_nom;
            shift_in(
                &mut y[l.u_hist..l.u_hist + l.dn],
                &x[l.u_hist..l.u_hist + l.dn],
                u,
            );
        }
        let tau = u - c;
        if let Some(o) = &self.observer
            && o.predictor_ticks > 0
        {
            shift_in(
                &mut y[l.p_hist..l.p_hist + l.dp],
                &x[l.p_hist..l.p_hist + l.dp],
                tau,
            );
        }
        let p = if l.d == 0 { tau } else { x[l.tau + l.d - 1] };
        shift_in(&mut y[l.tau..l.tau + l.d], &x[l.tau..l.tau + l.d], tau);
        let zp = MotorZoh::new(self.plant_inertia_kg_m2, self.plant_viscous_nm_s_per_rad, t);
        y[l.q] = q + zp.c * x[l.w] + zp.d * p;
        y[l.w] = zp.a * x[l.w] + zp.b * p;
    }

    /// The closed-loop state matrix `A`: `x_{k+1} = A x_k` (columns: the tick applied to
    /// the unit vectors; the tick is linear, so this is exact).
    pub fn state_matrix(&self) -> DMatrix<f64> {
        let l = self.layout();
        let mut a = DMatrix::zeros(l.n, l.n);
        let mut x = vec![0.0; l.n];
        let mut y = vec![0.0; l.n];
        for j in 0..l.n {
            x.fill(0.0);
            x[j] = 1.0;
            self.tick(&l, &x, &mut y);
            for i in 0..l.n {
                a[(i, j)] = y[i];
            }
        }
        a
    }

    /// The state of a loop at rest at angle `q0_rad` just after a bumpless reset there:
    /// the plant, the estimator's last angle, the nominal model and the tracking
    /// estimate at `q0_rad`, everything else zero.
    pub fn rest_state(&self, q0_rad: f64) -> Vec<f64> {
        let l = self.layout();
        let mut x = vec![0.0; l.n];
        x[l.q] = q0_rad;
        x[l.q_prev] = q0_rad;
        if self.observer.is_some() {
            x[l.qr] = q0_rad;
        }
        if matches!(
            self.observer.map(|o| o.velocity),
            Some(EstimatorModel::Tracking { .. })
        ) {
            x[l.qh] = q0_rad;
        }
        x
    }

    /// Advance the state `x` by one tick (for simulations of the model itself).
    pub fn step_state(&self, x: &mut Vec<f64>) {
        let l = self.layout();
        x.resize(l.n, 0.0);
        let mut y = vec![0.0; l.n];
        self.tick(&l, x, &mut y);
        x.copy_from_slice(&y);
    }

    /// The largest modulus of the closed-loop eigenvalues. Below 1: asymptotically
    /// stable. For a velocity loop (no position feedback) a common translation of every
    /// position-like state is an exact eigenvalue 1 that nothing depends on; it is
    /// removed before the eigenvalues are taken.
    pub fn spectral_radius(&self) -> f64 {
        self.radius_of(self.state_matrix())
    }

    /// [`Self::spectral_radius`] and [`Self::min_damping_ratio`] together: the same two
    /// values, from one eigenvalue decomposition where both take the same matrix (every
    /// loop but a velocity PI's, whose radius drops the translation first).
    pub fn spectral_radius_and_damping(&self) -> (f64, f64) {
        let a = self.state_matrix();
        if matches!(self.feedback, FeedbackModel::VelocityPi { .. }) {
            let zeta = self.damping_of(a.clone());
            return (self.radius_of(a), zeta);
        }
        if a.iter().any(|v| !v.is_finite()) {
            return (f64::INFINITY, f64::NEG_INFINITY);
        }
        match eigenvalues(a) {
            Some(ev) => (
                ev.iter().map(|z| z.norm()).fold(0.0, f64::max),
                self.damping_of_eigenvalues(&ev),
            ),
            None => (f64::INFINITY, f64::NEG_INFINITY),
        }
    }

    /// The spectral radius of the state matrix `a` (see [`Self::spectral_radius`]).
    fn radius_of(&self, a: DMatrix<f64>) -> f64 {
        let l = self.layout();
        let a = if matches!(self.feedback, FeedbackModel::VelocityPi { .. }) {
            // Translation t: 1 on q, q_prev, qr, qh; the quotient drops q (index 0).
            let mut t = vec![0.0; l.n];
            t[l.q] = 1.0;
            t[l.q_prev] = 1.0;
            if self.observer.is_some() {
                t[l.qr] = 1.0;
            }
            if matches!(
                self.observer.map(|o| o.velocity),
                Some(EstimatorModel::Tracking { .. })
            ) {
                t[l.qh] = 1.0;
            }
            let i0 = l.q;
            let keep: Vec<usize> = (0..l.n).filter(|&i| i != i0).collect();
            DMatrix::from_fn(keep.len(), keep.len(), |r, c| {
                let (j, m) = (keep[r], keep[c]);
                a[(j, m)] - t[j] * a[(i0, m)]
            })
        } else {
            a
        };
        if a.iter().any(|v| !v.is_finite()) {
            return f64::INFINITY;
        }
        match eigenvalues(a) {
            Some(ev) => ev.iter().map(|z| z.norm()).fold(0.0, f64::max),
            // no convergence (a badly scaled loop, e.g. absurd gains): not shown stable
            None => f64::INFINITY,
        }
    }

    /// The smallest damping ratio `zeta = sigma / |s|` over the oscillatory closed-loop
    /// poles (`s = ln(z) / T`, `arg z != 0`); 1 if there are none. A pole on the negative
    /// real axis counts as oscillating at the Nyquist frequency.
    pub fn min_damping_ratio(&self) -> f64 {
        self.damping_of(self.state_matrix())
    }

    /// The smallest damping ratio of the state matrix `a`'s eigenvalues.
    fn damping_of(&self, a: DMatrix<f64>) -> f64 {
        if a.iter().any(|v| !v.is_finite()) {
            return f64::NEG_INFINITY;
        }
        let Some(ev) = eigenvalues(a) else {
            return f64::NEG_INFINITY;
        };
        self.damping_of_eigenvalues(&ev)
    }

    /// The smallest damping ratio over the oscillatory ones of eigenvalues `ev`.
    fn damping_of_eigenvalues(&self, ev: &nalgebra::DVector<nalgebra::Complex<f64>>) -> f64 {
        let t = self.period_s;
        ev.iter()
            .filter(|z| z.im.abs() > 1e-12 || z.re < 0.0)
            .map(|z| {
                let sigma = -z.norm().ln() / t;
                let omega = z.arg().abs() / t;
                sigma / sigma.hypot(omega)
            })
            .fold(1.0, f64::min)
    }

    /// The same loop with the plant's input gain `1 / J` multiplied by `k`.
    pub fn with_plant_gain(&self, k: f64) -> Self {
        LoopModel {
            plant_inertia_kg_m2: self.plant_inertia_kg_m2 / k,
            plant_viscous_nm_s_per_rad: self.plant_viscous_nm_s_per_rad / k,
            ..*self
        }
    }

    /// The same loop with the observer's gains replaced.
    pub fn with_gains(&self, gains: [f64; 3]) -> Self {
        let mut m = *self;
        if let Some(o) = &mut m.observer {
            o.gains = gains;
        }
        m
    }
}

/// `dst = [new, src[0], .., src[n-2]]`.
fn shift_in(dst: &mut [f64], src: &[f64], new: f64) {
    if dst.is_empty() {
        return;
    }
    for i in (1..dst.len()).rev() {
        dst[i] = src[i - 1];
    }
    dst[0] = new;
}

/// The eigenvalues of `a` by the real Schur form, with a bounded number of QR sweeps:
/// `None` when it does not converge (nalgebra's unbounded default can spin forever on
/// a badly scaled matrix, as a config with absurd gains makes).
fn eigenvalues(a: DMatrix<f64>) -> Option<nalgebra::DVector<nalgebra::Complex<f64>>> {
    let n = a.nrows().max(1);
    nalgebra::linalg::Schur::try_new(a, f64::EPSILON, 100 * n).map(|s| s.complex_eigenvalues())
}
