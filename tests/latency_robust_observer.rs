//! The latency-robust observer configuration of docs/algorithm.md section 12 on the
//! simulated card (driven through the `MotionCard` trait by the runner): the state
//! predictor over the known delay with `gamma_max = "auto"` (the paper's box narrowed from
//! both ends to the margin target, `auto_box = "inside"`) and the LuGre model driven by
//! the measured velocity. With none, one and two ticks of command latency it meets issue
//! 19's targets against PI + friction and against the paper's settings; and the
//! sampled-loop analysis's verdict on the paper's box at two ticks (unstable) shows in
//! the simulation as a contour error far above PI + friction.

use servolab::bundled;
use servolab::config::Config;
use servolab::run::{RunOptions, run};
use servolab_control::friction::FrictionCompMode;
use servolab_control::scheme::{AutoBoxShape, AutoKeyword, CompensatorSpec, GammaMax};

fn with_delay(name: &str, d: u32) -> Config {
    let mut cfg = bundled::load(name).unwrap().unwrap();
    cfg.card.sim.as_mut().unwrap().transport_delay_ticks = d;
    cfg
}

fn robust(d: u32) -> Config {
    let mut cfg = with_delay("circle-pi-friction-proposed", d);
    let Some(CompensatorSpec::Observer(o)) = cfg.controller.compensator.as_mut() else {
        panic!("the default runs the observer")
    };
    o.predictor_ticks = d;
    // The paper's box, narrowed from both ends to the margin target.
    let GammaMax::Values(paper_box) = &o.gamma_max else {
        panic!("the default has a numeric box")
    };
    o.auto_reference = Some(paper_box.clone());
    o.auto_box = Some(AutoBoxShape::Inside);
    o.gamma_max = GammaMax::Auto(AutoKeyword::Auto);
    cfg.controller.friction.as_mut().unwrap().mode = FrictionCompMode::Observer;
    cfg
}

fn contour_rms_um(cfg: &Config) -> f64 {
    let opts = RunOptions {
        write_files: false,
        keep_series: false,
        ..RunOptions::new(std::env::temp_dir())
    };
    let r = run(cfg, "latency", &opts, &|| false).unwrap();
    assert_eq!(r.summary.status, "completed");
    r.summary.metrics.contour_error_um.unwrap().rms
}

/// At `d` ticks of latency the robust configuration is at least 30 % better than PI +
/// friction (as bundled: feed-forward on the desired velocity) and at least 3x better
/// than the paper's settings.
fn meets_the_targets(d: u32) {
    let pf = contour_rms_um(&with_delay("circle-pi-friction", d));
    let paper = contour_rms_um(&with_delay("circle-pi-friction-proposed", d));
    let rob = contour_rms_um(&robust(d));
    assert!(
        rob < 0.7 * pf,
        "robust {rob:.2} um vs PI + friction {pf:.2} um"
    );
    assert!(
        rob * 3.0 < paper,
        "robust {rob:.2} um vs paper {paper:.2} um"
    );
}

/// No latency: the robust configuration (the paper's box narrowed to the margin target)
/// is no worse than the paper's settings, whose box misses the target, and at least 30 %
/// better than PI + friction (10.32 um). Measured: 3.5607 against 3.5612 um, 0.015 %
/// better: so thin a margin that the check allows 0.1 %. A rounding-level difference
/// (another machine's libm) can flip an encoder count somewhere in the 10 000 ticks;
/// perturbations of that kind move this RMS by up to a few hundredths of a percent (the
/// sub-step study, docs/performance.md: 3.559 to 3.561 um). Reproduce prints both to
/// four digits.
#[test]
fn robust_configuration_is_no_worse_than_the_paper_without_latency() {
    let pf = contour_rms_um(&with_delay("circle-pi-friction", 0));
    let paper = contour_rms_um(&with_delay("circle-pi-friction-proposed", 0));
    let robust0 = robust(0);
    // validate says that the lower bounds moved (the paper's box misses the target at
    // its low-Gamma_p vertex, so the inside box raises Gamma_p's lower bound)
    let d = servolab::validate::validate(&robust0, "d0.toml").unwrap();
    assert!(
        d.lines
            .iter()
            .any(|l| l.contains("auto_box = \"inside\" raised gamma_min")),
        "{:?}",
        d.lines
    );
    let rob = contour_rms_um(&robust0);
    assert!(
        rob <= paper * 1.001,
        "robust {rob:.4} um vs paper {paper:.4} um"
    );
    assert!(
        rob < 0.7 * pf,
        "robust {rob:.2} um vs PI + friction {pf:.2} um"
    );
}

/// One tick (measured: 3.68 um against 9.80 and 42.1 um).
#[test]
fn robust_configuration_meets_the_targets_at_one_tick() {
    meets_the_targets(1);
}

/// Two ticks (measured: 5.74 um against 13.2 and 108 um; docs/algorithm.md section 12.5
/// for the parts).
#[test]
fn robust_configuration_meets_the_targets_at_two_ticks() {
    meets_the_targets(2);
}

/// The analysis predicts the paper's box unstable at two ticks (validate warns), and the
/// simulated circle is then far worse than PI + friction (measured: 108 against 13.2 um).
#[test]
fn paper_box_predicted_unstable_at_two_ticks_is_bad_in_simulation() {
    let cfg = with_delay("circle-pi-friction-proposed", 2);
    let d = servolab::validate::validate(&cfg, "d2.toml").unwrap();
    assert!(
        d.warnings
            .iter()
            .any(|w| w.contains("past the sampled-loop stability limit")),
        "{:?}",
        d.warnings
    );
    let pf = contour_rms_um(&with_delay("circle-pi-friction", 2));
    let paper = contour_rms_um(&cfg);
    assert!(
        paper > 3.0 * pf,
        "paper {paper:.2} um vs PI + friction {pf:.2} um"
    );
}

/// Three ticks, where no box meets the margin target: the reproduce study's fallback, the
/// box resolved at two ticks run with the predictor at three, completes even with encoder
/// noise (the paper's box there trips the following-error limit with noise) and stays
/// below PI + friction (measured: 63.8 against 73.5 um with noise).
#[test]
fn fallback_box_at_three_ticks_completes_with_noise() {
    let exp = servolab::experiment::Experiment::for_run(&robust(2), "d2").unwrap();
    let boxes: Vec<_> = (0..2)
        .map(|a| {
            exp.controller
                .compensator()
                .and_then(|c| c.gain_box(a))
                .unwrap()
        })
        .collect();
    let noisy = |mut cfg: Config| {
        cfg.card.sim.as_mut().unwrap().faults.encoder_noise =
            Some(servolab_hal_sim::EncoderNoise { std_counts: 1.0 });
        cfg
    };
    let mut cfg = noisy(with_delay("circle-pi-friction-proposed", 3));
    let Some(CompensatorSpec::Observer(o)) = cfg.controller.compensator.as_mut() else {
        panic!("the default runs the observer")
    };
    o.predictor_ticks = 3;
    o.gamma_min = boxes.iter().map(|b| b.min.to_vec()).collect();
    o.gamma_init = o.gamma_min.clone();
    o.gamma_max = GammaMax::Values(boxes.iter().map(|b| b.max.to_vec()).collect());
    cfg.controller.friction.as_mut().unwrap().mode = FrictionCompMode::Observer;
    let fallback = contour_rms_um(&cfg);
    let pf = contour_rms_um(&noisy(with_delay("circle-pi-friction", 3)));
    assert!(
        fallback < pf,
        "fallback {fallback:.2} um vs PI + friction {pf:.2} um"
    );
}

/// `gamma_max = "auto"` that no box satisfies (three ticks, predictor on) is refused by
/// the validator with the field named.
#[test]
fn auto_box_without_a_solution_is_refused() {
    let cfg = robust(3);
    let e = servolab::validate::validate(&cfg, "d3.toml").unwrap_err();
    assert!(
        e.0.iter().any(|e| e
            .field
            .starts_with("controller.compensator.observer.gamma_max")),
        "{e}"
    );
}
