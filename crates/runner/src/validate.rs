//! Validation of a parsed config, and the derived quantities `servolab validate` prints.
//!
//! Every problem is reported with the file and the dotted field path; all problems are
//! collected, not just the first. Past the checks, [`Derived`] holds what a control
//! engineer wants to see before running: the Lyapunov matrix P, and the sampled-loop
//! margins `g T / J` of each loop gain `g` on the inertia `J` it acts on. A proportional
//! velocity gain on a pure inertia, sampled with period T, has the discrete pole
//! `1 - g T / J`: it is stable for `g T / J < 2` and oscillatory above 1, so the
//! report warns above 1 and flags above 2 (see docs/algorithm.md).

use servolab_control::lyapunov::solve_continuous_lyapunov;

use crate::build;
use crate::config::*;
use servolab_reference::CircleTrajectory;

/// What validation derived from a good config.
#[derive(Debug, Clone, Default)]
pub struct Derived {
    /// Number of ticks.
    pub ticks: u64,
    /// Period, s.
    pub period_s: f64,
    /// Lines to print (derived values).
    pub lines: Vec<String>,
    /// Warnings (sampled-loop margins close to or past their limit).
    pub warnings: Vec<String>,
}

struct V<'a> {
    file: &'a str,
    errors: Vec<ConfigError>,
}

impl V<'_> {
    fn err(&mut self, field: &str, problem: impl Into<String>) {
        self.errors.push(ConfigError {
            file: self.file.to_string(),
            field: field.to_string(),
            problem: problem.into(),
            line_col: None,
        });
    }
    fn finite(&mut self, field: &str, x: f64) -> bool {
        if x.is_finite() {
            true
        } else {
            self.err(field, format!("must be a finite number, got {x}"));
            false
        }
    }
    fn positive(&mut self, field: &str, x: f64) {
        if self.finite(field, x) && x <= 0.0 {
            self.err(field, format!("must be > 0, got {x}"));
        }
    }
    fn non_negative(&mut self, field: &str, x: f64) {
        if self.finite(field, x) && x < 0.0 {
            self.err(field, format!("must be >= 0, got {x}"));
        }
    }
    fn range(&mut self, field: &str, x: f64, lo: f64, hi: f64, why: &str) {
        if self.finite(field, x) && !(lo..=hi).contains(&x) {
            self.err(field, format!("must be in [{lo}, {hi}] ({why}), got {x}"));
        }
    }
    fn len<T>(&mut self, field: &str, v: &[T], n: usize) -> bool {
        if v.len() == n {
            true
        } else {
            self.err(
                field,
                format!("needs {n} entries (one per axis), got {}", v.len()),
            );
            false
        }
    }
}

fn check_lugre(v: &mut V, p: &str, l: &LuGreSection) {
    v.positive(&format!("{p}.sigma0_nm_per_rad"), l.sigma0_nm_per_rad);
    v.non_negative(&format!("{p}.sigma1_nm_s_per_rad"), l.sigma1_nm_s_per_rad);
    v.non_negative(&format!("{p}.sigma2_nm_s_per_rad"), l.sigma2_nm_s_per_rad);
    v.positive(&format!("{p}.coulomb_nm"), l.coulomb_nm);
    v.positive(&format!("{p}.stiction_nm"), l.stiction_nm);
    v.non_negative(
        &format!("{p}.stribeck_alpha_s_per_rad"),
        l.stribeck_alpha_s_per_rad,
    );
    if l.stiction_nm.is_finite() && l.coulomb_nm.is_finite() && l.stiction_nm < l.coulomb_nm {
        v.err(
            &format!("{p}.stiction_nm"),
            format!(
                "stiction ({}) must be >= coulomb_nm ({})",
                l.stiction_nm, l.coulomb_nm
            ),
        );
    }
}

fn check_disturbance(v: &mut V, p: &str, d: &DisturbanceSection) {
    match *d {
        DisturbanceSection::None => {}
        DisturbanceSection::Sine {
            amplitude_nm,
            frequency_hz,
            phase_rad,
        } => {
            v.finite(&format!("{p}.amplitude_nm"), amplitude_nm);
            v.non_negative(&format!("{p}.frequency_hz"), frequency_hz);
            v.finite(&format!("{p}.phase_rad"), phase_rad);
        }
        DisturbanceSection::Step {
            amplitude_nm,
            start_s,
        } => {
            v.finite(&format!("{p}.amplitude_nm"), amplitude_nm);
            v.non_negative(&format!("{p}.start_s"), start_s);
        }
        DisturbanceSection::Random {
            std_nm,
            bandwidth_hz,
        } => {
            v.non_negative(&format!("{p}.std_nm"), std_nm);
            v.positive(&format!("{p}.bandwidth_hz"), bandwidth_hz);
        }
    }
}

/// Gains of the type's entries, in `[p, i, d]` order: how many a type uses.
fn gamma_len(t: GammaTypeSection) -> usize {
    match t {
        GammaTypeSection::P => 1,
        GammaTypeSection::Pi => 2,
        GammaTypeSection::Pid => 3,
    }
}

/// Check the gain bounds of one observer axis. Fields are named
/// `{p}.gamma_min[k]` (motor) or `{p}.gamma_min[joint][k]` (arm).
fn check_gammas(
    v: &mut V,
    p: &str,
    joint: Option<usize>,
    t: GammaTypeSection,
    min: &[f64],
    max: &[f64],
    init: &[f64],
) {
    let n = gamma_len(t);
    let j = joint.map_or(String::new(), |j| format!("[{j}]"));
    let mut all_finite = true;
    for (name, g) in [("gamma_min", min), ("gamma_max", max), ("gamma_init", init)] {
        if g.len() != n {
            v.err(
                &format!("{p}.{name}{j}"),
                format!(
                    "gamma_type `{t:?}` needs {n} entries ([p, i, d] prefix), got {}",
                    g.len()
                ),
            );
            return;
        }
        for (k, x) in g.iter().enumerate() {
            all_finite &= x.is_finite();
            v.non_negative(&format!("{p}.{name}{j}[{k}]"), *x);
        }
    }
    if !all_finite {
        // already reported; the order checks below would only repeat it
        return;
    }
    for k in 0..n {
        if min[k] > max[k] {
            v.err(
                &format!("{p}.gamma_min{j}[{k}]"),
                format!("gamma_min ({}) > gamma_max ({})", min[k], max[k]),
            );
        } else if !(min[k] <= init[k] && init[k] <= max[k]) {
            v.err(
                &format!("{p}.gamma_init{j}[{k}]"),
                format!(
                    "gamma_init ({}) must lie in [gamma_min, gamma_max] = [{}, {}]",
                    init[k], min[k], max[k]
                ),
            );
        }
    }
}

fn margin(d: &mut Derived, what: &str, g: f64, t: f64, j: f64) {
    let m = g * t / j;
    d.lines.push(format!("  {what}: g T / J = {m:.3}"));
    if m >= 2.0 {
        d.warnings.push(format!(
            "{what}: g T / J = {m:.2} >= 2: the sampled loop is unstable at this rate (raise rate_hz above {:.0} Hz)",
            g / (2.0 * j)
        ));
    } else if m >= 1.0 {
        d.warnings.push(format!(
            "{what}: g T / J = {m:.2} >= 1: the sampled loop rings (discrete pole on the negative real axis)"
        ));
    }
}

fn check_observer_common(v: &mut V, p: &str, a: [f64; 2], q: [f64; 2], eta: f64, c1: f64) {
    v.finite(&format!("{p}.a_k_lower_row[0]"), a[0]);
    v.finite(&format!("{p}.a_k_lower_row[1]"), a[1]);
    v.finite(&format!("{p}.q_lyapunov_diag[0]"), q[0]);
    v.finite(&format!("{p}.q_lyapunov_diag[1]"), q[1]);
    v.non_negative(&format!("{p}.adaptation_rate"), eta);
    v.positive(&format!("{p}.backstepping_c1_per_s"), c1);
}

/// Solve the Lyapunov equation of the observer's target dynamics; a non-Hurwitz A_k or a
/// Q that is not positive definite is a config error naming the field.
fn lyapunov_line(v: &mut V, d: &mut Derived, p: &str, a: [f64; 2], q: [f64; 2]) {
    if !(a.iter().chain(q.iter()).all(|x| x.is_finite())) {
        return;
    }
    if q[0] <= 0.0 || q[1] <= 0.0 {
        v.err(
            &format!("{p}.q_lyapunov_diag"),
            format!("Q must be positive definite (both entries > 0), got {q:?}"),
        );
        return;
    }
    let am = [[0.0, 1.0], [a[0], a[1]]];
    let qm = [[q[0], 0.0], [0.0, q[1]]];
    match solve_continuous_lyapunov(&am, &qm) {
        Ok(pm) => d.lines.push(format!(
            "observer: A_k = [[0, 1], [{}, {}]], Q = diag({}, {}), {}",
            a[0],
            a[1],
            q[0],
            q[1],
            fmt_p(&pm)
        )),
        Err(e) => v.err(
            &format!("{p}.a_k_lower_row"),
            format!("A_k = [[0, 1], [{}, {}]] is not usable: {e}", a[0], a[1]),
        ),
    }
}

fn fmt_p(p: &[[f64; 2]; 2]) -> String {
    format!(
        "P = [[{:.4}, {:.4}], [{:.4}, {:.4}]]",
        p[0][0], p[0][1], p[1][0], p[1][1]
    )
}

/// Smallest standstill following-error allowance, in encoder counts at the joint. The
/// measured position is quantised to one count while the reference is continuous, and an
/// axis creeping slower than a count per tick legitimately shows no count change for up
/// to one count of travel: both the following-error and the stuck-encoder checks need a
/// few counts of margin over that, or quantisation alone trips them.
pub const MIN_FOLLOWING_ERROR_COUNTS: f64 = 4.0;

/// Checks that depend on the drive train of each axis (`gear[k]` joint per motor
/// radian): the DAC must be able to command the supervisor's torque limit (otherwise
/// the DAC clips silently below the limit and saturation goes uncounted), and the
/// following-error allowance must be several encoder counts.
fn check_drive_limits(v: &mut V, c: &CardSection, sv: &SupervisorSection, gear: &[f64]) {
    let cpr = f64::from(c.counts_per_rev);
    for (k, &n) in gear.iter().enumerate() {
        let kt = c
            .torque_constant_nm_per_v
            .get(k)
            .copied()
            .unwrap_or(f64::NAN);
        let limit = sv.torque_limit_nm.get(k).copied().unwrap_or(f64::NAN);
        let span_nm = c.dac_range_v * kt * n;
        if span_nm.is_finite()
            && span_nm > 0.0
            && limit.is_finite()
            && limit > span_nm * (1.0 + 1e-9)
        {
            v.err(
                &format!("supervisor.torque_limit_nm[{k}]"),
                format!(
                    "{limit} N m is more than the DAC can command on axis {k} (dac_range_v x torque_constant_nm_per_v x gear = {span_nm:.6} N m): the DAC would clip silently below the limit"
                ),
            );
        }
        let rad_per_count = std::f64::consts::TAU / (cpr * n);
        let fe_min = sv.following_error_min_rad;
        if c.counts_per_rev > 0
            && rad_per_count.is_finite()
            && fe_min.is_finite()
            && fe_min < MIN_FOLLOWING_ERROR_COUNTS * rad_per_count
        {
            v.err(
                "supervisor.following_error_min_rad",
                format!(
                    "{fe_min} rad is less than {MIN_FOLLOWING_ERROR_COUNTS} encoder counts on axis {k} ({:.3e} rad): quantisation alone would trip the following-error and stuck-encoder checks",
                    MIN_FOLLOWING_ERROR_COUNTS * rad_per_count
                ),
            );
        }
    }
}

/// Validate a parsed config. `file` names it in errors.
pub fn validate(cfg: &Config, file: &str) -> Result<Derived, ConfigErrors> {
    let mut v = V {
        file,
        errors: Vec::new(),
    };
    let mut d = Derived::default();

    // --- scenario -------------------------------------------------------------------
    let s = &cfg.scenario;
    if s.name.trim().is_empty()
        || !s
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.+".contains(c))
    {
        v.err(
            "scenario.name",
            format!(
                "must be non-empty and use only letters, digits and - _ . + (it names the output folder), got {:?}",
                s.name
            ),
        );
    }
    v.range(
        "scenario.rate_hz",
        s.rate_hz,
        MIN_RATE_HZ,
        MAX_RATE_HZ,
        "a servo loop between 10 Hz and 1 MHz",
    );
    v.positive("scenario.duration_s", s.duration_s);
    if s.rate_hz.is_finite() && s.duration_s.is_finite() && s.duration_s * s.rate_hz > MAX_TICKS {
        v.err(
            "scenario.duration_s",
            format!(
                "{} s at {} Hz is {:.3e} ticks; at most {MAX_TICKS:.0e} ticks are allowed (one CSV row each)",
                s.duration_s,
                s.rate_hz,
                s.duration_s * s.rate_hz
            ),
        );
    }
    v.non_negative("scenario.metrics_start_s", s.metrics_start_s);
    if s.metrics_start_s.is_finite()
        && s.duration_s.is_finite()
        && s.metrics_start_s >= s.duration_s
    {
        v.err(
            "scenario.metrics_start_s",
            format!(
                "must be before the end of the run ({} s), got {}",
                s.duration_s, s.metrics_start_s
            ),
        );
    }
    if s.realtime.spin_us > 10_000 {
        v.err(
            "scenario.realtime.spin_us",
            format!("at most 10000 us, got {}", s.realtime.spin_us),
        );
    }
    let period_s = 1.0 / s.rate_hz;
    d.period_s = period_s;
    d.ticks = if s.duration_s.is_finite() && s.rate_hz.is_finite() {
        (s.duration_s * s.rate_hz).round().max(0.0) as u64
    } else {
        0
    };

    // --- experiment -----------------------------------------------------------------
    let axes = match (&cfg.motor, &cfg.circle) {
        (Some(_), None) => 1,
        (None, Some(_)) => 2,
        _ => {
            v.err(
                "motor",
                "exactly one experiment section, [motor] or [circle], must be present",
            );
            0
        }
    };

    // --- card -----------------------------------------------------------------------
    let c = &cfg.card;
    if c.counts_per_rev < 4 {
        v.err(
            "card.counts_per_rev",
            format!("must be >= 4, got {}", c.counts_per_rev),
        );
    }
    if !(1..=32).contains(&c.encoder_counter_bits) {
        v.err(
            "card.encoder_counter_bits",
            format!("must be in 1..=32, got {}", c.encoder_counter_bits),
        );
    }
    if !(2..=24).contains(&c.dac_bits) {
        v.err(
            "card.dac_bits",
            format!("must be in 2..=24, got {}", c.dac_bits),
        );
    }
    v.positive("card.dac_range_v", c.dac_range_v);
    if axes > 0
        && v.len(
            "card.torque_constant_nm_per_v",
            &c.torque_constant_nm_per_v,
            axes,
        )
    {
        for (k, x) in c.torque_constant_nm_per_v.iter().enumerate() {
            v.positive(&format!("card.torque_constant_nm_per_v[{k}]"), *x);
        }
    }
    if c.watchdog_ticks == 0 {
        v.err("card.watchdog_ticks", "must be >= 1");
    }
    if c.transport_delay_ticks > 100 {
        v.err(
            "card.transport_delay_ticks",
            format!("at most 100, got {}", c.transport_delay_ticks),
        );
    }
    let f = &c.faults;
    let axis_ok = |v: &mut V, field: &str, a: usize| {
        if a >= axes.max(1) {
            v.err(field, format!("axis {a} does not exist (axes: {axes})"));
        }
    };
    if let Some(g) = &f.encoder_glitch {
        axis_ok(&mut v, "card.faults.encoder_glitch.axis", g.axis);
    }
    if let Some(g) = &f.stuck_encoder {
        axis_ok(&mut v, "card.faults.stuck_encoder.axis", g.axis);
    }
    if let Some(g) = &f.amplifier_fault {
        axis_ok(&mut v, "card.faults.amplifier_fault.axis", g.axis);
    }
    if let Some(g) = &f.encoder_loss {
        axis_ok(&mut v, "card.faults.encoder_loss.axis", g.axis);
    }
    if let Some(m) = &f.missed_ticks {
        if m.count == 0 || m.count > 10_000 {
            v.err(
                "card.faults.missed_ticks.count",
                format!("must be in 1..=10000, got {}", m.count),
            );
        }
        if m.at_tick == 0 {
            v.err(
                "card.faults.missed_ticks.at_tick",
                "must be >= 1 (tick 1 is the first period after start)",
            );
        }
    }
    if let Some(l) = &f.added_latency
        && l.ticks > 100
    {
        v.err(
            "card.faults.added_latency.ticks",
            format!("at most 100, got {}", l.ticks),
        );
    }
    if let Some(n) = f.encoder_noise_counts {
        // the sim card's own bound: beyond it the counts themselves lose meaning
        v.range(
            "card.faults.encoder_noise_counts",
            n,
            0.0,
            1e9,
            "a standard deviation in counts",
        );
    }

    // --- supervisor -----------------------------------------------------------------
    let sv = &cfg.supervisor;
    if axes > 0 {
        if v.len("supervisor.torque_limit_nm", &sv.torque_limit_nm, axes) {
            for (k, x) in sv.torque_limit_nm.iter().enumerate() {
                v.positive(&format!("supervisor.torque_limit_nm[{k}]"), *x);
            }
        }
        if v.len(
            "supervisor.position_limit_rad",
            &sv.position_limit_rad,
            axes,
        ) {
            for (k, [lo, hi]) in sv.position_limit_rad.iter().enumerate() {
                let field = format!("supervisor.position_limit_rad[{k}]");
                if !(lo.is_finite() && hi.is_finite()) {
                    v.err(
                        &field,
                        format!(
                            "limits must be finite numbers (use a wide range to allow free rotation), got [{lo}, {hi}]"
                        ),
                    );
                } else if lo >= hi {
                    v.err(&field, format!("needs min < max, got [{lo}, {hi}]"));
                }
            }
        }
        if v.len(
            "supervisor.velocity_limit_rad_s",
            &sv.velocity_limit_rad_s,
            axes,
        ) {
            for (k, x) in sv.velocity_limit_rad_s.iter().enumerate() {
                v.positive(&format!("supervisor.velocity_limit_rad_s[{k}]"), *x);
            }
        }
    }
    v.positive(
        "supervisor.following_error_min_rad",
        sv.following_error_min_rad,
    );
    v.positive(
        "supervisor.following_error_max_rad",
        sv.following_error_max_rad,
    );
    v.non_negative(
        "supervisor.following_error_speed_rad_s",
        sv.following_error_speed_rad_s,
    );
    if sv.following_error_min_rad > sv.following_error_max_rad {
        v.err(
            "supervisor.following_error_min_rad",
            format!(
                "must be <= following_error_max_rad ({}), got {}",
                sv.following_error_max_rad, sv.following_error_min_rad
            ),
        );
    }
    if sv.max_encoder_step_counts == 0 {
        v.err("supervisor.max_encoder_step_counts", "must be >= 1");
    }

    // Torque range the DAC can command, per axis, must cover the supervisor's limit
    // (otherwise the DAC saturates silently before the supervisor's limit).
    d.lines.push(format!(
        "ticks: {} at {} Hz (T = {:.3e} s)",
        d.ticks, s.rate_hz, period_s
    ));
    let lsb_v = c.dac_range_v / f64::from(1u32 << (c.dac_bits.clamp(2, 24) - 1));

    if let Some(m) = &cfg.motor {
        validate_motor(&mut v, &mut d, m, c, sv, period_s, lsb_v);
    }
    if let Some(ci) = &cfg.circle {
        validate_circle(&mut v, &mut d, ci, c, sv, s, period_s, lsb_v);
    }

    if v.errors.is_empty() {
        check_constructors(&mut v, cfg, period_s);
    }
    if v.errors.is_empty() {
        Ok(d)
    } else {
        Err(ConfigErrors(v.errors))
    }
}

/// Build, once, every object a run builds from the config (plant, controller, card), so
/// that a constructor refusing what the range checks above let through (a mass matrix
/// that is not positive definite, a gain that overflows to infinity, an observer pole
/// past Nyquist) is a validation error naming its field: `servolab validate` then agrees
/// with `servolab run`, and a run never starts to fail in its set-up.
fn check_constructors(v: &mut V, cfg: &Config, period_s: f64) {
    use servolab_hal::MAX_AXES;
    let seed = cfg.scenario.seed;
    let sv = &cfg.supervisor;
    let mut kt = [1.0; MAX_AXES];
    for (k, x) in cfg
        .card
        .torque_constant_nm_per_v
        .iter()
        .take(MAX_AXES)
        .enumerate()
    {
        kt[k] = *x;
    }
    let sim = crate::faults::sim_card_config_quiet(&cfg.card, kt, seed);
    let card_err = |v: &mut V, e: servolab_hal_sim::SimError| v.err("card", e.to_string());
    if let Some(m) = &cfg.motor {
        match servolab_plant::Motor::new(
            build::motor_params(&m.plant),
            build::disturbance(&m.disturbance, seed),
            m.plant.substeps,
        ) {
            Ok(_) => {
                if let Err(e) = sim.validate(1) {
                    card_err(v, e);
                }
            }
            Err(e) => v.err("motor.plant", e.to_string()),
        }
        if let Err(e) = build::motor_controller(m, sv.torque_limit_nm[0], period_s) {
            v.err(&e.field, e.problem);
        }
    }
    if let Some(ci) = &cfg.circle {
        let arm = build::true_arm(&ci.arm);
        match servolab_plant::TwoLinkArm::new(
            arm,
            [
                build::disturbance(&ci.disturbance[0], seed),
                build::disturbance(&ci.disturbance[1], seed.wrapping_add(1)),
            ],
            ci.arm.substeps,
        ) {
            Ok(_) => {
                if let Err(e) = sim.validate(2) {
                    card_err(v, e);
                }
            }
            Err(e) => v.err("circle.arm", e.to_string()),
        }
        if let Ok(start) = CircleTrajectory::new(arm, &ci.path).at(0.0) {
            let limits = [sv.torque_limit_nm[0], sv.torque_limit_nm[1]];
            if let Err(e) = build::arm_controller(ci, start.q_rad, limits, period_s) {
                v.err(&e.field, e.problem);
            }
        }
    }
}

fn validate_motor(
    v: &mut V,
    d: &mut Derived,
    m: &MotorExperiment,
    c: &CardSection,
    sv: &SupervisorSection,
    period_s: f64,
    lsb_v: f64,
) {
    check_drive_limits(v, c, sv, &[1.0]);
    v.finite("motor.velocity_setpoint_rad_s", m.velocity_setpoint_rad_s);
    v.non_negative("motor.setpoint_ramp_s", m.setpoint_ramp_s);
    v.positive("motor.plant.inertia_kg_m2", m.plant.inertia_kg_m2);
    v.non_negative(
        "motor.plant.viscous_nm_s_per_rad",
        m.plant.viscous_nm_s_per_rad,
    );
    if !(1..=1000).contains(&m.plant.substeps) {
        v.err(
            "motor.plant.substeps",
            format!("must be in 1..=1000, got {}", m.plant.substeps),
        );
    }
    check_disturbance(v, "motor.disturbance", &m.disturbance);
    v.non_negative("motor.pi.kp_nm_s_per_rad", m.pi.kp_nm_s_per_rad);
    v.non_negative("motor.pi.ki_nm_per_rad", m.pi.ki_nm_per_rad);
    v.positive("motor.pi.velocity_filter_hz", m.pi.velocity_filter_hz);
    let nyquist = 0.5 / period_s;
    if m.pi.velocity_filter_hz.is_finite() && m.pi.velocity_filter_hz >= nyquist {
        v.err(
            "motor.pi.velocity_filter_hz",
            format!(
                "must be below the Nyquist frequency {nyquist:.0} Hz, got {}",
                m.pi.velocity_filter_hz
            ),
        );
    }
    let need = |v: &mut V, present: bool, s: &str| {
        if !present {
            v.err(
                &format!("motor.{s}"),
                format!("scheme `{}` needs a [motor.{s}] section", m.scheme.as_str()),
            );
        }
    };
    match m.scheme {
        MotorScheme::Pi => {}
        MotorScheme::PiDob => need(v, m.dob.is_some(), "dob"),
        MotorScheme::PiEso => need(v, m.eso.is_some(), "eso"),
        MotorScheme::PiProposed => need(v, m.observer.is_some(), "observer"),
    }
    if let Some(dob) = &m.dob {
        v.positive("motor.dob.nominal_inertia_kg_m2", dob.nominal_inertia_kg_m2);
        v.non_negative(
            "motor.dob.nominal_viscous_nm_s_per_rad",
            dob.nominal_viscous_nm_s_per_rad,
        );
        v.positive("motor.dob.bandwidth_hz", dob.bandwidth_hz);
        if dob.bandwidth_hz.is_finite() && dob.bandwidth_hz >= nyquist {
            v.err(
                "motor.dob.bandwidth_hz",
                format!("must be below the Nyquist frequency {nyquist:.0} Hz"),
            );
        }
    }
    if let Some(e) = &m.eso {
        v.positive("motor.eso.nominal_inertia_kg_m2", e.nominal_inertia_kg_m2);
        v.positive("motor.eso.observer_bandwidth_hz", e.observer_bandwidth_hz);
    }
    if let Some(o) = &m.observer {
        let p = "motor.observer";
        v.positive(
            &format!("{p}.nominal_inertia_kg_m2"),
            o.nominal_inertia_kg_m2,
        );
        v.non_negative(
            &format!("{p}.nominal_viscous_nm_s_per_rad"),
            o.nominal_viscous_nm_s_per_rad,
        );
        check_observer_common(
            v,
            p,
            o.a_k_lower_row,
            o.q_lyapunov_diag,
            o.adaptation_rate,
            o.backstepping_c1_per_s,
        );
        check_gammas(
            v,
            p,
            None,
            o.gamma_type,
            &o.gamma_min,
            &o.gamma_max,
            &o.gamma_init,
        );
        lyapunov_line(v, d, p, o.a_k_lower_row, o.q_lyapunov_diag);
    }
    if v.errors.is_empty() {
        let j = m.plant.inertia_kg_m2;
        d.lines
            .push("sampled-loop margins (g T / J < 2 for stability):".into());
        margin(d, "velocity PI Kp on J", m.pi.kp_nm_s_per_rad, period_s, j);
        if let Some(o) = m
            .observer
            .as_ref()
            .filter(|_| m.scheme == MotorScheme::PiProposed)
        {
            // The observer's largest velocity-error gain (Gamma bound + J_n k2 of the
            // robust term) adds to the PI's Kp on the same velocity error.
            let oc = build::motor_observer_config(o, period_s);
            let g = oc.velocity_gain_nm_s_per_rad() + m.pi.kp_nm_s_per_rad;
            margin(
                d,
                "PI Kp + observer velocity gain (bounds) on J",
                g,
                period_s,
                j,
            );
            margin(
                d,
                "the same on the observer's nominal J_n",
                g,
                period_s,
                o.nominal_inertia_kg_m2,
            );
        }
        let kt = c.torque_constant_nm_per_v[0];
        d.lines.push(format!(
            "torque: DAC span +-{:.4} N m, resolution {:.3e} N m per code; supervisor limit {} N m",
            c.dac_range_v * kt,
            lsb_v * kt,
            sv.torque_limit_nm[0]
        ));
        d.lines.push(format!(
            "encoder: {:.3e} rad per count; velocity quantum at this rate {:.4} rad/s",
            2.0 * std::f64::consts::PI / f64::from(c.counts_per_rev),
            2.0 * std::f64::consts::PI / f64::from(c.counts_per_rev) / period_s
        ));
    }
}

#[allow(clippy::too_many_arguments)]
fn validate_circle(
    v: &mut V,
    d: &mut Derived,
    ci: &CircleExperiment,
    c: &CardSection,
    sv: &SupervisorSection,
    s: &Scenario,
    period_s: f64,
    lsb_v: f64,
) {
    let a = &ci.arm;
    for (name, l) in [("link1", &a.link1), ("link2", &a.link2)] {
        let p = format!("circle.arm.{name}");
        v.positive(&format!("{p}.length_m"), l.length_m);
        v.positive(&format!("{p}.mass_kg"), l.mass_kg);
        v.non_negative(&format!("{p}.com_m"), l.com_m);
        v.non_negative(&format!("{p}.inertia_kg_m2"), l.inertia_kg_m2);
    }
    for j in 0..2 {
        v.positive(&format!("circle.arm.gear_ratio[{j}]"), a.gear_ratio[j]);
        v.non_negative(
            &format!("circle.arm.rotor_inertia_kg_m2[{j}]"),
            a.rotor_inertia_kg_m2[j],
        );
        check_lugre(v, &format!("circle.arm.friction[{j}]"), &a.friction[j]);
        check_disturbance(v, &format!("circle.disturbance[{j}]"), &ci.disturbance[j]);
        v.positive(
            &format!("circle.cascade.position_bandwidth_hz[{j}]"),
            ci.cascade.position_bandwidth_hz[j],
        );
        v.non_negative(
            &format!("circle.cascade.ki_pos_per_s2[{j}]"),
            ci.cascade.ki_pos_per_s2[j],
        );
        v.positive(
            &format!("circle.cascade.velocity_bandwidth_hz[{j}]"),
            ci.cascade.velocity_bandwidth_hz[j],
        );
        v.positive(
            &format!("circle.cascade.velocity_limit_rad_s[{j}]"),
            ci.cascade.velocity_limit_rad_s[j],
        );
    }
    if a.gear_ratio.iter().all(|n| n.is_finite() && *n > 0.0) {
        check_drive_limits(v, c, sv, &a.gear_ratio);
    }
    if !(1..=1000).contains(&a.substeps) {
        v.err(
            "circle.arm.substeps",
            format!("must be in 1..=1000, got {}", a.substeps),
        );
    }
    v.positive(
        "circle.cascade.velocity_filter_hz",
        ci.cascade.velocity_filter_hz,
    );
    let nyquist = 0.5 / period_s;
    // A loop bandwidth at or past Nyquist cannot be realised by a sampled loop (and an
    // absurd one overflows the derived gains to infinity).
    for j in 0..2 {
        for (name, f) in [
            ("position_bandwidth_hz", ci.cascade.position_bandwidth_hz[j]),
            ("velocity_bandwidth_hz", ci.cascade.velocity_bandwidth_hz[j]),
        ] {
            if f.is_finite() && f >= nyquist {
                v.err(
                    &format!("circle.cascade.{name}[{j}]"),
                    format!("must be below the Nyquist frequency {nyquist:.0} Hz, got {f}"),
                );
            }
        }
    }
    if ci.cascade.velocity_filter_hz.is_finite() && ci.cascade.velocity_filter_hz >= nyquist {
        v.err(
            "circle.cascade.velocity_filter_hz",
            format!("must be below the Nyquist frequency {nyquist:.0} Hz"),
        );
    }
    let p = &ci.path;
    v.finite("circle.path.centre_m[0]", p.centre_m[0]);
    v.finite("circle.path.centre_m[1]", p.centre_m[1]);
    v.positive("circle.path.radius_m", p.radius_m);
    v.positive("circle.path.period_s", p.period_s);
    v.non_negative("circle.path.revolutions", p.revolutions);
    v.non_negative("circle.path.ramp_s", p.ramp_s);
    v.finite("circle.path.start_angle_rad", p.start_angle_rad);

    let need = |v: &mut V, present: bool, sec: &str| {
        if !present {
            v.err(
                &format!("circle.{sec}"),
                format!(
                    "scheme `{}` needs a [circle.{sec}] section",
                    ci.scheme.as_str()
                ),
            );
        }
    };
    if ci.scheme.uses_friction_comp() {
        need(v, ci.friction_comp.is_some(), "friction_comp");
    }
    match ci.scheme {
        CircleScheme::PiFrictionProposed => need(v, ci.observer.is_some(), "observer"),
        CircleScheme::PiFrictionEso => need(v, ci.eso.is_some(), "eso"),
        _ => {}
    }
    if let Some(f) = &ci.friction_comp {
        for j in 0..2 {
            check_lugre(
                v,
                &format!("circle.friction_comp.identified[{j}]"),
                &f.identified[j],
            );
        }
    }
    if let Some(e) = &ci.eso {
        v.positive("circle.eso.observer_bandwidth_hz", e.observer_bandwidth_hz);
    }
    if let Some(o) = &ci.observer {
        let pre = "circle.observer";
        if o.nominal_input_delay_ticks as usize > servolab_control::delay::MAX_DELAY_TICKS {
            v.err(
                &format!("{pre}.nominal_input_delay_ticks"),
                format!(
                    "at most {} ticks (the delay line's length), got {}",
                    servolab_control::delay::MAX_DELAY_TICKS,
                    o.nominal_input_delay_ticks
                ),
            );
        }
        check_observer_common(
            v,
            pre,
            o.a_k_lower_row,
            o.q_lyapunov_diag,
            o.adaptation_rate,
            o.backstepping_c1_per_s,
        );
        for j in 0..2 {
            check_gammas(
                v,
                pre,
                Some(j),
                o.gamma_type,
                &o.gamma_min[j],
                &o.gamma_max[j],
                &o.gamma_init[j],
            );
        }
        lyapunov_line(v, d, pre, o.a_k_lower_row, o.q_lyapunov_diag);
    }
    if !v.errors.is_empty() {
        return;
    }

    // The whole circle must be reachable: sample it densely (the reference is a pure
    // function of time) and ask the inverse kinematics for every point.
    let arm = build::true_arm(a);
    let traj = CircleTrajectory::new(arm, p);
    let (rmin, rmax) = arm.reach_m();
    let dist = (p.centre_m[0].powi(2) + p.centre_m[1].powi(2)).sqrt();
    if dist + p.radius_m > rmax || dist - p.radius_m < rmin {
        v.err(
            "circle.path.radius_m",
            format!(
                "the circle (centre {:?} m, radius {} m) leaves the workspace: the tool reaches {rmin:.4} to {rmax:.4} m from the base, the circle spans {:.4} to {:.4} m",
                p.centre_m,
                p.radius_m,
                (dist - p.radius_m).max(0.0),
                dist + p.radius_m
            ),
        );
        return;
    }
    let nominal = build::nominal_arm(a);
    let mut jeff_min = [f64::INFINITY; 2];
    let mut jeff_max = [0.0f64; 2];
    let mut qd_max = [0.0f64; 2];
    let n = 720;
    let t_end = traj.motion_end_s();
    for k in 0..=n {
        let t = t_end * k as f64 / n as f64;
        match traj.at(t) {
            Ok(pt) => {
                let m = nominal.mass_matrix(pt.q_rad);
                let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
                // effective inertia seen by joint j alone: 1 / (M^-1)_jj
                let je = [det / m[1][1], det / m[0][0]];
                for j in 0..2 {
                    jeff_min[j] = jeff_min[j].min(je[j]);
                    jeff_max[j] = jeff_max[j].max(je[j]);
                    qd_max[j] = qd_max[j].max(pt.qd_rad_s[j].abs());
                }
            }
            Err(e) => {
                v.err(
                    "circle.path",
                    format!("the circle leaves the workspace at t = {t:.3} s: {e}"),
                );
                return;
            }
        }
    }
    for (j, (&need, &limit)) in qd_max.iter().zip(&sv.velocity_limit_rad_s).enumerate() {
        if need > limit {
            v.err(
                &format!("supervisor.velocity_limit_rad_s[{j}]"),
                format!("the circle needs {need:.3} rad/s on joint {j}, above the limit {limit}"),
            );
        }
    }
    let q0 = match traj.at(0.0) {
        Ok(p) => p.q_rad,
        Err(_) => return,
    };
    let inertia = build::tuning_inertia(&nominal, q0);
    d.lines.push(format!(
        "circle: {:.3} s of motion ({} s ramps), {:.1} mm/s tool speed, peak joint speeds [{:.3}, {:.3}] rad/s",
        t_end,
        p.ramp_s,
        1e3 * p.radius_m * traj.omega_rad_s,
        qd_max[0],
        qd_max[1]
    ));
    if t_end > s.duration_s {
        d.warnings.push(format!(
            "the circle needs {t_end:.3} s but the run lasts {} s: it will be cut short",
            s.duration_s
        ));
    }
    d.lines.push(format!(
        "joint inertia (incl. N^2 J_rotor): tuning M_jj = [{:.4e}, {:.4e}] kg m^2, effective 1/(M^-1)_jj over the circle [{:.4e}..{:.4e}], [{:.4e}..{:.4e}]",
        inertia[0], inertia[1], jeff_min[0], jeff_max[0], jeff_min[1], jeff_max[1]
    ));
    let um_per_count = 1e6 * 2.0 * std::f64::consts::PI
        / (f64::from(c.counts_per_rev) * a.gear_ratio[0].min(a.gear_ratio[1]))
        * (a.link1.length_m + a.link2.length_m);
    d.lines.push(format!(
        "encoder: {} counts per joint rev on joint 1, <= {:.2} um at the tool per count",
        f64::from(c.counts_per_rev) * a.gear_ratio[0],
        um_per_count
    ));
    d.lines
        .push("sampled-loop margins (g T / J < 2 for stability):".into());
    for j in 0..2 {
        let kp_vel = 2.0 * std::f64::consts::PI * ci.cascade.velocity_bandwidth_hz[j] * inertia[j];
        margin(
            d,
            &format!("joint {j} velocity loop kp_vel = {kp_vel:.3} N m s/rad"),
            kp_vel,
            period_s,
            jeff_min[j],
        );
        if let Some(o) = ci
            .observer
            .as_ref()
            .filter(|_| ci.scheme == CircleScheme::PiFrictionProposed)
        {
            let oc = build::arm_observer_config(o, nominal, period_s);
            let g = oc.velocity_gain_nm_s_per_rad()[j] + kp_vel;
            margin(
                d,
                &format!("joint {j} kp_vel + observer velocity gain (Gamma_d bound + robust term)"),
                g,
                period_s,
                jeff_min[j],
            );
        }
        let kt = c.torque_constant_nm_per_v[j];
        let span = c.dac_range_v * kt * a.gear_ratio[j];
        d.lines.push(format!(
            "joint {j} torque: DAC span +-{span:.3} N m at the joint, {:.3e} N m per code; supervisor limit {} N m",
            lsb_v * kt * a.gear_ratio[j],
            sv.torque_limit_nm[j]
        ));
    }
}
