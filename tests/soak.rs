//! Long run: one hour of simulated time of the circle (900 revolutions of 4 s) under a
//! band-limited random disturbance on both joints, checked at EVERY tick:
//!
//! * the adaptive gains stay within `[gamma_min, gamma_max]` (the projection holds);
//! * no value the loop produces or the plant holds is non-finite;
//! * ticks are consecutive (nothing missed) and the run completes without a trip;
//! * memory is flat: the resident set after the hour is within 1 MiB of its size after
//!   the first 10 000 ticks (the loop, controller, card and plant allocate nothing as
//!   they run).
//!
//! The loop is driven through `servo_loop::run_loop` with a checking recorder (the CSV of
//! an hour would be gigabytes); `soak_rig_is_the_production_run` first proves that this
//! assembly reproduces `run::run` exactly.
//!
//! Cost: about 2 us per tick in release, so the hour (3.6 M ticks) takes under 10 s. In
//! a debug build (about 30x slower) the soak is cut to 5 minutes of simulated time.
//! `SERVOLAB_SOAK_S=<seconds>` overrides the length either way, e.g.
//! `SERVOLAB_SOAK_S=36000 cargo test --release --test soak -- --nocapture` for ten hours.

mod faults_support;

use faults_support::*;
use servolab::backend::SimTruth;
use servolab::config::{Config, parse};
use servolab::run::RunOptions;
use servolab_control::scheme::CompensatorSpec;
use servolab_loop::eval::Evaluator;
use servolab_loop::metrics::ErrorStats;
use servolab_loop::sink::{Sink, TickRecord};
use servolab_loop::{LoopEnd, LoopOutcome};

/// The soak scenario: the bundled proposed-observer circle, one hour, random torque.
fn soak_config(duration_s: f64) -> (Config, String) {
    let base = servolab::bundled::text("circle-pi-friction-proposed").unwrap();
    let edits = [
        (
            "name = \"circle-pi-friction-proposed\"",
            "name = \"soak\"".to_string(),
        ),
        ("duration_s = 10.0", format!("duration_s = {duration_s:?}")),
        // 0.5 s ramp + 899 x 4 s + 0.5 s ramp = 3597 s of motion, then a hold
        (
            "revolutions = 2.0",
            format!(
                "revolutions = {:?}",
                ((duration_s - 1.0) / 4.0).floor().max(1.0)
            ),
        ),
        (
            "[[card.sim.plant.arm.disturbance]]\nkind = \"none\"\n\n[[card.sim.plant.arm.disturbance]]\nkind = \"none\"\n",
            "[[card.sim.plant.arm.disturbance]]\nkind = \"random\"\nstd_nm = 3.0\nbandwidth_hz = 2.0\n\n\
             [[card.sim.plant.arm.disturbance]]\nkind = \"random\"\nstd_nm = 1.5\nbandwidth_hz = 2.0\n"
                .to_string(),
        ),
    ];
    let mut text = base.to_string();
    for (find, replace) in edits {
        assert!(text.contains(find), "{find}");
        text = text.replacen(find, &replace, 1);
    }
    let file = "soak (generated from circle-pi-friction-proposed)".to_string();
    (parse(&text, &file).unwrap(), file)
}

fn soak_seconds() -> f64 {
    match std::env::var("SERVOLAB_SOAK_S") {
        Ok(s) => s.parse().expect("SERVOLAB_SOAK_S: seconds"),
        Err(_) if cfg!(debug_assertions) => 300.0,
        Err(_) => 3600.0,
    }
}

/// Resident set size of this process, bytes (Linux; `None` elsewhere).
fn rss_bytes() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
}

/// Checks every tick; keeps only counters and extremes.
struct SoakCheck {
    gamma_min: [[f64; 3]; 2],
    gamma_max: [[f64; 3]; 2],
    /// Entries of the gain vector the scheme uses (`pid`: 3).
    gains_used: usize,
    last_seq: u64,
    ticks: u64,
    first_bad: Option<String>,
    rss_warm: Option<u64>,
    max_contour_um: f64,
    max_torque_nm: [f64; 2],
    gain_range: [[(f64, f64); 3]; 2],
}

impl SoakCheck {
    fn fail(&mut self, what: String) {
        if self.first_bad.is_none() {
            self.first_bad = Some(what);
        }
    }
}

impl Sink for SoakCheck {
    fn record(&mut self, r: &mut TickRecord) -> std::io::Result<()> {
        self.ticks += 1;
        if r.seq != self.last_seq + 1 {
            self.fail(format!("tick {} after {}", r.seq, self.last_seq));
        }
        self.last_seq = r.seq;
        let t = &r.truth;
        let o = &r.out;
        let groups: [(&str, &[f64]); 18] = [
            ("setpoint.pos_rad", &r.setpoint.pos_rad),
            ("setpoint.vel_rad_s", &r.setpoint.vel_rad_s),
            ("tool_ref_m", &r.tool_ref_m),
            ("meas_pos_rad", &r.meas_pos_rad),
            ("out.u_nm", &o.u_nm),
            ("out.ff_nm", &o.ff_nm),
            ("out.comp_nm", &o.comp_nm),
            ("out.torque_nm", &o.torque_nm),
            ("out.vel_est_rad_s", &o.vel_est_rad_s),
            ("torque_cmd_nm", &r.torque_cmd_nm),
            ("dac_v", &r.dac_v),
            ("truth.q_rad", &t.q_rad),
            ("truth.qd_rad_s", &t.qd_rad_s),
            ("truth.friction_nm", &t.friction_nm),
            ("truth.disturbance_nm", &t.disturbance_nm),
            ("tool_meas_m", &r.eval.tool_meas_m),
            ("tool_true_m", &r.eval.tool_true_m),
            (
                "contour",
                &[r.eval.contour_meas_m, r.eval.contour_true_m, r.time_s],
            ),
        ];
        for (name, vals) in groups {
            if vals.iter().any(|x| !x.is_finite()) {
                self.fail(format!("tick {}: non-finite {name} = {vals:?}", r.seq));
            }
        }
        for j in 0..2 {
            for k in 0..self.gains_used {
                let g = o.gains[j][k];
                if !(self.gamma_min[j][k] <= g && g <= self.gamma_max[j][k]) {
                    self.fail(format!(
                        "tick {}: gain [{j}][{k}] = {g} outside [{}, {}]",
                        r.seq, self.gamma_min[j][k], self.gamma_max[j][k]
                    ));
                }
                let (lo, hi) = &mut self.gain_range[j][k];
                *lo = lo.min(g);
                *hi = hi.max(g);
            }
            self.max_torque_nm[j] = self.max_torque_nm[j].max(r.torque_cmd_nm[j].abs());
        }
        self.max_contour_um = self.max_contour_um.max(r.eval.contour_true_m.abs() * 1e6);
        if self.ticks == 10_000 {
            self.rss_warm = rss_bytes();
        }
        Ok(())
    }
}

/// Run the soak scenario for `duration_s` through the rig with the checking recorder.
fn soak(duration_s: f64) -> (LoopOutcome, SoakCheck, Option<u64>, ErrorStats) {
    let (cfg, file) = soak_config(duration_s);
    let mut rig = CircleRig::new(&cfg, &file);
    let Some(CompensatorSpec::Observer(obs)) = &cfg.controller.compensator else {
        panic!("the soak runs the observer")
    };
    let g3 = |v: &[f64]| [v[0], v[1], v[2]];
    let check = SoakCheck {
        gamma_min: [g3(&obs.gamma_min[0]), g3(&obs.gamma_min[1])],
        gamma_max: [
            g3(&obs.gamma_max.values()[0]),
            g3(&obs.gamma_max.values()[1]),
        ],
        gains_used: 3,
        last_seq: 0,
        ticks: 0,
        first_bad: None,
        rss_warm: None,
        max_contour_um: 0.0,
        max_torque_nm: [0.0; 2],
        gain_range: [[(f64::INFINITY, f64::NEG_INFINITY); 3]; 2],
    };
    let start = cfg.scenario.metrics_start_s;
    let mut sink = Evaluator::new(rig.exp.eval_mode(), start, check);
    let outcome = rig
        .exp
        .run_loop(&mut rig.card, Some(&SimTruth), &mut sink, None, &|| false);
    let truth = sink.whole.from_truth;
    let check = sink.into_inner();
    let rss_end = rss_bytes();
    (outcome, check, rss_end, truth)
}

/// The rig the soak drives is the production run: same config and seed, `run::run`
/// gives the same ticks, final gains and contour metrics, bit for bit.
#[test]
fn soak_rig_is_the_production_run() {
    let (cfg, file) = soak_config(20.0);
    let opts = RunOptions {
        backend: None,
        out_dir: scratch_path("soak-unused"),
        realtime: false,
        duration_s: None,
        seed: None,
        write_files: false,
        keep_series: false,
    };
    let prod = servolab::run::run(&cfg, &file, &opts, &|| false)
        .unwrap()
        .summary;
    let (outcome, check, _, truth) = soak(20.0);
    assert_eq!(outcome.end, LoopEnd::Completed);
    assert_eq!(prod.status, "completed");
    assert_eq!(prod.loop_stats.ticks, outcome.ticks);
    assert_eq!(prod.gains_final.as_deref(), Some(&outcome.gains_final[..]));
    let c = servolab::metrics::contour(&truth, 1e6);
    assert!(c.is_some());
    assert_eq!(prod.metrics.contour_error_true_um, c);
    assert_eq!(check.ticks, outcome.ticks);
}

/// One hour (release) of the circle under random torque: see the module docs.
#[test]
fn one_hour_soak_keeps_gains_bounded_values_finite_and_memory_flat() {
    let duration_s = soak_seconds();
    let t0 = std::time::Instant::now();
    let (outcome, check, rss_end, _) = soak(duration_s);
    let wall = t0.elapsed().as_secs_f64();
    eprintln!(
        "soak: {duration_s} s simulated, {} ticks in {wall:.1} s wall ({:.0} ns/tick); \
         max contour error {:.2} um, max |torque| {:?} N m, gains [min, max] {:?}; \
         RSS after 10k ticks {:?} B, at the end {:?} B; end {:?}",
        outcome.ticks,
        wall * 1e9 / outcome.ticks.max(1) as f64,
        check.max_contour_um,
        check.max_torque_nm,
        check.gain_range,
        check.rss_warm,
        rss_end,
        outcome.end
    );
    assert_eq!(outcome.end, LoopEnd::Completed);
    assert_eq!(outcome.ticks, (duration_s * 1000.0).round() as u64);
    assert_eq!(check.ticks, outcome.ticks);
    assert_eq!(check.first_bad, None);
    assert_eq!(outcome.missed_ticks, 0);
    // the disturbance did work the observer: the gains moved off their initial values
    assert!(check.gain_range[0][0].1 > check.gain_range[0][0].0);
    if let (Some(warm), Some(end)) = (check.rss_warm, rss_end) {
        let growth = end.saturating_sub(warm);
        assert!(
            growth <= 1 << 20,
            "resident memory grew by {growth} B over the run ({warm} -> {end})"
        );
    }
}
