//! What an identification does, as plain typed parameters with stated defaults.
//!
//! Units: joint-side quantities carry the joint's units (`_rad`, `_rad_s2`, joint N m);
//! the friction map and the LuGre parameters are on the MOTOR shaft (`_motor_rad`,
//! `_motor_rad_s`, motor N m), as the paper's Table 2 is (`tau_joint = N F(N q')`).

/// The friction-velocity map experiment (per joint, both directions).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapSettings {
    /// Lowest map velocity, motor rad/s (> 0). Default 0.5: near the start of the
    /// Stribeck region of Table 2 (`exp(-alpha v)` is 0.94 and 0.97 there).
    pub min_velocity_motor_rad_s: f64,
    /// Highest map velocity, motor rad/s. Default 100 (2 rad/s at the joint through
    /// N = 50). The map must reach where the Stribeck term has died out
    /// (`alpha v_max >= 5`, 84 motor rad/s for Table 2's joint 2), or `Fc` cannot be
    /// told apart from the Stribeck tail and `sigma2`.
    pub max_velocity_motor_rad_s: f64,
    /// Log-spaced velocity magnitudes from min to max (>= 2); each is held in both
    /// directions. Default 12.
    pub velocity_points: usize,
    /// Peak joint acceleration of the raised-cosine velocity ramps, rad/s^2. Default 10.
    pub acceleration_rad_s2: f64,
    /// Least time a velocity is held before its measuring window, s. Default 0.3
    /// (the velocity loop settles in about 5 time constants of the 6 Hz position loop).
    pub settle_time_s: f64,
    /// Least motor-shaft travel before the measuring window, motor rad. The LuGre
    /// bristles relax over a distance, not a time (`s(v) / sigma0`, 0.3 motor rad for
    /// Table 2 joint 1, 0.5 for joint 2), so slow points settle by distance: the
    /// transient left by the reversal decays as `exp(-x sigma0 / s)`. Default 4.0
    /// (eight relaxation distances of joint 2: a bias below 1e-3 of the friction).
    pub settle_distance_motor_rad: f64,
    /// Least length of the measuring window, s. Default 0.5.
    pub measure_time_s: f64,
    /// Least motor-shaft travel in the measuring window, motor rad. Default 1.0.
    pub measure_distance_motor_rad: f64,
}

impl Default for MapSettings {
    fn default() -> Self {
        MapSettings {
            min_velocity_motor_rad_s: 0.5,
            max_velocity_motor_rad_s: 100.0,
            velocity_points: 12,
            acceleration_rad_s2: 10.0,
            settle_time_s: 0.3,
            settle_distance_motor_rad: 4.0,
            measure_time_s: 0.5,
            measure_distance_motor_rad: 1.0,
        }
    }
}

impl MapSettings {
    /// The map's velocity magnitudes, motor rad/s, ascending and log-spaced.
    pub fn velocities_motor_rad_s(&self) -> Vec<f64> {
        let n = self.velocity_points.max(2);
        let (lo, hi) = (self.min_velocity_motor_rad_s, self.max_velocity_motor_rad_s);
        (0..n)
            .map(|k| lo * (hi / lo).powf(k as f64 / (n - 1) as f64))
            .collect()
    }
}

/// Gains of the identification's own stiff velocity loop (a position/velocity cascade
/// per joint, tuned by bandwidth against the nominal `M_jj` at the start pose).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopGains {
    /// Position-loop bandwidth, Hz. Default 10.
    pub position_bandwidth_hz: f64,
    /// Velocity-loop bandwidth, Hz. Default 50.
    pub velocity_bandwidth_hz: f64,
    /// Encoder-difference velocity filter, Hz. Default 150.
    pub velocity_filter_hz: f64,
}

impl Default for LoopGains {
    fn default() -> Self {
        LoopGains {
            position_bandwidth_hz: 10.0,
            velocity_bandwidth_hz: 50.0,
            velocity_filter_hz: 150.0,
        }
    }
}

/// The pre-sliding experiment: open-loop torque steps below break-away on one joint
/// while the other is held.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreslidingSettings {
    /// Step height as a fraction of the fitted Coulomb level `Fc` (0 < f < 1). Default
    /// 0.5: half way to sliding, so the bristle deflection is large in counts while the
    /// joint stays stuck.
    pub torque_fraction: f64,
    /// Zero torque before the steps, s: the bristles relax from the holding torque to
    /// `z = 0`, the state the model starts from. Default 2.0.
    pub relax_s: f64,
    /// Length of each step (+A, 0, -A, 0), s. Default 0.8.
    pub step_s: f64,
    /// Cycles of the four steps (1..=20): more average a torque disturbance down.
    /// Default 3.
    pub cycles: usize,
    /// Largest motor-shaft excursion allowed while the joint is in open loop, motor rad
    /// (the supervisor's position window for the run). Default 1.0.
    pub max_excursion_motor_rad: f64,
}

impl Default for PreslidingSettings {
    fn default() -> Self {
        PreslidingSettings {
            torque_fraction: 0.5,
            relax_s: 2.0,
            step_s: 0.8,
            cycles: 3,
            max_excursion_motor_rad: 1.0,
        }
    }
}

/// The latency experiment: a pseudo-random binary torque dither on a joint sliding at
/// constant velocity in closed loop, both directions; the delay is read off the
/// response of the encoder's second difference to the applied torque
/// ([`crate::latency`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatencySettings {
    /// Run it (after the friction experiments). Default true.
    pub enabled: bool,
    /// Plateau velocity, motor rad/s (> 0). Default 20: well past the Stribeck region,
    /// where the friction is smooth.
    pub velocity_motor_rad_s: f64,
    /// Dither amplitude as a fraction of the identification's torque limit (0 < f <=
    /// 0.2). Default 0.1 (4.75 and 2.4 N m at the bundled arm's joints: a few encoder
    /// counts of second difference per tick, a velocity ripple of a few mrad/s).
    pub dither_fraction: f64,
    /// Time left out at the start of each plateau, s. Default 0.2.
    pub settle_s: f64,
    /// Measuring window per direction, s. Default 2.0.
    pub measure_s: f64,
    /// Lags fitted, ticks (1..=50): the longest delay looked for, and long enough to
    /// hold the closed loop's whole reaction to a dither step (a shorter fit leaves the
    /// rest of it as noise). Default 10.
    pub max_lag_ticks: usize,
}

impl Default for LatencySettings {
    fn default() -> Self {
        LatencySettings {
            enabled: true,
            velocity_motor_rad_s: 20.0,
            dither_fraction: 0.1,
            settle_s: 0.2,
            measure_s: 2.0,
            max_lag_ticks: 10,
        }
    }
}

/// The tests a result must pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QualitySettings {
    /// Settling test: the mean torques of the two halves of a point's measuring window
    /// may differ by this fraction of the mean (or by three standard errors of the
    /// difference, whichever is larger). Default 0.01.
    pub settle_tolerance: f64,
    /// Settling test: the encoder's mean velocity over the window must be within this
    /// fraction of the commanded one. Default 0.02.
    pub velocity_tolerance: f64,
    /// Static fit: the residual RMS may be at most this fraction of the RMS of the
    /// measured friction. Default 0.05.
    pub max_residual_fraction: f64,
    /// Static and dynamic fits: the relative standard error of `Fc`, `Fs`, `sigma2`,
    /// `sigma0` and `sigma1` may be at most this. Default 0.1.
    pub max_relative_se: f64,
    /// Pre-sliding: the steps must deflect the joint by at least this many encoder
    /// counts, or the bristle stiffness is not resolved. Default 20.
    pub min_presliding_counts: f64,
    /// Pre-sliding: the residual RMS may be at most this fraction of the largest
    /// deflection (and is always allowed one count). Default 0.1.
    pub max_presliding_residual_fraction: f64,
}

impl Default for QualitySettings {
    fn default() -> Self {
        QualitySettings {
            settle_tolerance: 0.01,
            velocity_tolerance: 0.02,
            max_residual_fraction: 0.05,
            max_relative_se: 0.1,
            min_presliding_counts: 20.0,
            max_presliding_residual_fraction: 0.1,
        }
    }
}

/// Everything an identification does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Run the friction experiments (the map and pre-sliding). Default true; false with
    /// `latency.enabled` measures the delay alone.
    pub friction: bool,
    /// The friction-velocity map.
    pub map: MapSettings,
    /// The velocity loop that holds the map's velocities.
    pub gains: LoopGains,
    /// The pre-sliding experiment.
    pub presliding: PreslidingSettings,
    /// The latency experiment.
    pub latency: LatencySettings,
    /// The quality tests.
    pub quality: QualitySettings,
    /// Largest joint travel either side of the start pose during the map, rad.
    /// Default 1.5 (the supervisor allows +-3.1 rad on the bundled rig).
    pub travel_rad: f64,
    /// Fraction of the supervisor's torque limit the identification may command
    /// (0 < f <= 1). Default 0.25.
    pub torque_limit_fraction: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            friction: true,
            map: MapSettings::default(),
            gains: LoopGains::default(),
            presliding: PreslidingSettings::default(),
            latency: LatencySettings::default(),
            quality: QualitySettings::default(),
            travel_rad: 1.5,
            torque_limit_fraction: 0.25,
        }
    }
}

/// A setting that cannot be used: the field (as named in the `[identify]` config
/// section) and the problem.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {problem}")]
pub struct SettingError {
    /// Field, e.g. `max_velocity_motor_rad_s`.
    pub field: String,
    /// What is wrong.
    pub problem: String,
}

fn err(field: &str, problem: String) -> SettingError {
    SettingError {
        field: field.into(),
        problem,
    }
}

impl Settings {
    /// Check every field on its own; every problem found, in field order.
    pub fn check(&self) -> Vec<SettingError> {
        let mut e = Vec::new();
        let pos = |e: &mut Vec<SettingError>, f: &str, x: f64| {
            if !(x.is_finite() && x > 0.0) {
                e.push(err(f, format!("must be finite and > 0, got {x}")));
            }
        };
        let nonneg = |e: &mut Vec<SettingError>, f: &str, x: f64| {
            if !(x.is_finite() && x >= 0.0) {
                e.push(err(f, format!("must be finite and >= 0, got {x}")));
            }
        };
        let frac = |e: &mut Vec<SettingError>, f: &str, x: f64, hi_inclusive: bool| {
            let ok = x.is_finite() && x > 0.0 && (x < 1.0 || (hi_inclusive && x == 1.0));
            if !ok {
                let hi = if hi_inclusive { "<= 1" } else { "< 1" };
                e.push(err(f, format!("must be > 0 and {hi}, got {x}")));
            }
        };
        let m = &self.map;
        pos(
            &mut e,
            "min_velocity_motor_rad_s",
            m.min_velocity_motor_rad_s,
        );
        pos(
            &mut e,
            "max_velocity_motor_rad_s",
            m.max_velocity_motor_rad_s,
        );
        if m.min_velocity_motor_rad_s.is_finite()
            && m.max_velocity_motor_rad_s.is_finite()
            && m.max_velocity_motor_rad_s <= m.min_velocity_motor_rad_s
        {
            e.push(err(
                "max_velocity_motor_rad_s",
                format!(
                    "must be above min_velocity_motor_rad_s ({}), got {}",
                    m.min_velocity_motor_rad_s, m.max_velocity_motor_rad_s
                ),
            ));
        }
        if !(2..=100).contains(&m.velocity_points) {
            e.push(err(
                "velocity_points",
                format!(
                    "must be 2..=100 (the static fit has 5 parameters and uses both directions), got {}",
                    m.velocity_points
                ),
            ));
        }
        pos(&mut e, "acceleration_rad_s2", m.acceleration_rad_s2);
        nonneg(&mut e, "settle_time_s", m.settle_time_s);
        nonneg(
            &mut e,
            "settle_distance_motor_rad",
            m.settle_distance_motor_rad,
        );
        pos(&mut e, "measure_time_s", m.measure_time_s);
        nonneg(
            &mut e,
            "measure_distance_motor_rad",
            m.measure_distance_motor_rad,
        );
        let g = &self.gains;
        pos(&mut e, "position_bandwidth_hz", g.position_bandwidth_hz);
        pos(&mut e, "velocity_bandwidth_hz", g.velocity_bandwidth_hz);
        pos(&mut e, "velocity_filter_hz", g.velocity_filter_hz);
        let p = &self.presliding;
        frac(
            &mut e,
            "presliding_torque_fraction",
            p.torque_fraction,
            false,
        );
        pos(&mut e, "presliding_relax_s", p.relax_s);
        pos(&mut e, "presliding_step_s", p.step_s);
        if !(1..=20).contains(&p.cycles) {
            e.push(err(
                "presliding_cycles",
                format!("must be 1..=20, got {}", p.cycles),
            ));
        }
        pos(
            &mut e,
            "presliding_max_excursion_motor_rad",
            p.max_excursion_motor_rad,
        );
        let l = &self.latency;
        pos(
            &mut e,
            "latency_velocity_motor_rad_s",
            l.velocity_motor_rad_s,
        );
        if !(l.dither_fraction.is_finite() && l.dither_fraction > 0.0 && l.dither_fraction <= 0.2) {
            e.push(err(
                "latency_dither_fraction",
                format!("must be > 0 and <= 0.2, got {}", l.dither_fraction),
            ));
        }
        nonneg(&mut e, "latency_settle_s", l.settle_s);
        pos(&mut e, "latency_measure_s", l.measure_s);
        if !(1..=50).contains(&l.max_lag_ticks) {
            e.push(err(
                "latency_max_lag_ticks",
                format!("must be 1..=50, got {}", l.max_lag_ticks),
            ));
        }
        let q = &self.quality;
        pos(&mut e, "settle_tolerance", q.settle_tolerance);
        pos(&mut e, "velocity_tolerance", q.velocity_tolerance);
        pos(&mut e, "max_residual_fraction", q.max_residual_fraction);
        pos(&mut e, "max_relative_se", q.max_relative_se);
        nonneg(&mut e, "min_presliding_counts", q.min_presliding_counts);
        pos(
            &mut e,
            "max_presliding_residual_fraction",
            q.max_presliding_residual_fraction,
        );
        pos(&mut e, "travel_rad", self.travel_rad);
        frac(
            &mut e,
            "torque_limit_fraction",
            self.torque_limit_fraction,
            true,
        );
        e
    }
}
