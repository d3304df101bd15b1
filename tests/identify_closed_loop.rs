//! Identify, then compensate, then run: the circle with friction compensation from the
//! parameters `servolab identify` found on the simulated card performs like the
//! compensation with the card's true parameters.

mod faults_support;

use faults_support::{root, scratch};
use servolab::config::load;
use servolab::identify::{IdentifyOptions, identify, with_friction_params};
use servolab::run::{RunOptions, run};

fn contour_rms_um(cfg: &servolab::config::Config) -> f64 {
    let opts = RunOptions {
        backend: None,
        out_dir: Default::default(),
        realtime: false,
        duration_s: None,
        seed: None,
        write_files: false,
        keep_series: false,
    };
    let r = run(cfg, "closed-loop", &opts, &|| false).unwrap();
    assert_eq!(r.summary.status, "completed");
    r.summary.metrics.contour_error_true_um.unwrap().rms
}

/// On `circle-pi-friction` (true friction: Table 2 with Fc, Fs +25 %, sigma2 +50 %), the
/// true contour-error RMS with the identified compensation is within 2 % of that with
/// the true parameters, and below that with the published Table 2 parameters.
#[test]
fn identified_compensation_performs_like_the_true_one() {
    let path = root().join("configs/circle-pi-friction.toml");
    let cfg = load(&path).unwrap();
    let out = scratch("identify-closed-loop");
    let r = identify(
        &cfg,
        &path.display().to_string(),
        &IdentifyOptions {
            out_dir: out,
            backend: None,
        },
        &|| false,
    )
    .unwrap();
    assert!(r.passed(), "{}", r.human());
    let identified = r.identification.lugre().unwrap();
    let truth = r.truth.clone().unwrap();
    let published = contour_rms_um(&cfg);
    let with_identified = contour_rms_um(&with_friction_params(&cfg, &identified));
    let with_truth = contour_rms_um(&with_friction_params(&cfg, &truth));
    eprintln!(
        "contour RMS (um): Table 2 {published:.3}, identified {with_identified:.3}, true {with_truth:.3}"
    );
    assert!(
        (with_identified / with_truth - 1.0).abs() < 0.02,
        "identified {with_identified} vs true {with_truth}"
    );
    assert!(
        with_identified < published,
        "{with_identified} vs {published}"
    );
}
