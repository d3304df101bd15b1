//! The floor benches (`benches/floor_circle.rs`, `benches/floor_motor.rs`) are only a
//! floor if they compute the same run as `servolab`: a cheaper integration or a
//! dropped term would make the ratio they report meaningless. Here each floor loop runs
//! beside `run::run` of its config (no files) and its metrics must agree with the
//! summary's within the sub-step accuracy tolerance of `substeps_accuracy.rs`: RMS and
//! AIAE (mean |e|) within 1 %, MAX within 1 % or one encoder count (at the tool for the
//! arm, one count per period in the velocity estimate for the motor: the runs differ by
//! a count wherever a count flips at another tick, and MAX is a single sample).

#[path = "../benches/floor/circle.rs"]
mod floor_circle;
#[path = "../benches/floor/motor.rs"]
mod floor_motor;

use servolab::bundled;
use servolab::run::{RunOptions, run};

fn opts(duration_s: Option<f64>) -> RunOptions {
    RunOptions {
        backend: None,
        out_dir: std::env::temp_dir().join("servolab-floor-unused"),
        realtime: false,
        duration_s,
        seed: None,
        write_files: false,
        keep_series: false,
    }
}

fn close(what: &str, floor: f64, real: f64, abs_tol: f64) {
    let tol = (0.01 * real.abs()).max(abs_tol);
    eprintln!("{what}: floor {floor:.6e}, servolab {real:.6e}");
    assert!(
        (floor - real).abs() <= tol,
        "{what}: floor {floor:.6e} vs servolab {real:.6e} (tolerance {tol:.3e})"
    );
}

#[test]
fn circle_floor_computes_the_default_run() {
    let (cfg, file) = bundled::default_config();
    let r = run(&cfg, &file, &opts(None), &|| false).unwrap();
    assert_eq!(r.summary.status, "completed");
    let f = floor_circle::run_circle();
    assert_eq!(f.ticks, r.summary.loop_stats.ticks);
    let m = r.summary.metrics.contour_error_um.unwrap();
    let t = r.summary.metrics.contour_error_true_um.unwrap();
    // One shoulder count seen at the tool: 2 pi / (10 000 x 50) rad x 0.4 m reach.
    let count_um = std::f64::consts::TAU / 500_000.0 * 0.4 * 1e6;
    let um = |x: f64| x * 1e6;
    close("contour RMS", um(f.contour[0]), m.rms, 0.0);
    close("contour AIAE", um(f.contour[1]), m.aiae, 0.0);
    close("contour MAX", um(f.contour[2]), m.max, count_um);
    close("true contour RMS", um(f.contour_true[0]), t.rms, 0.0);
    close("true contour AIAE", um(f.contour_true[1]), t.aiae, 0.0);
    close("true contour MAX", um(f.contour_true[2]), t.max, count_um);
}

#[test]
fn motor_floor_computes_the_100khz_run() {
    let name = "motor-pi-proposed-80hz";
    let cfg = bundled::load(name).unwrap().unwrap();
    let r = run(&cfg, &bundled::label(name), &opts(Some(1.0)), &|| false).unwrap();
    assert_eq!(r.summary.status, "completed");
    let f = floor_motor::run_motor();
    assert_eq!(f.ticks, r.summary.loop_stats.ticks);
    let v = r.summary.metrics.velocity_error_rad_s.unwrap();
    let vt = r.summary.metrics.velocity_error_true_rad_s.unwrap();
    // One count per period in the encoder difference: 2 pi / 2^28 rad in 10 us.
    let count_rad_s = std::f64::consts::TAU / 268_435_456.0 / 1e-5;
    close("velocity error RMS", f.vel_err[0], v.rms, 0.0);
    close("velocity error MAX", f.vel_err[1], v.max, count_rad_s);
    close("true velocity error RMS", f.vel_err_true[0], vt.rms, 0.0);
    close(
        "true velocity error MAX",
        f.vel_err_true[1],
        vt.max,
        count_rad_s,
    );
}
