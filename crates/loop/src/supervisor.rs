//! The safety supervisor around the controller: what a drive's or a CNC's motion
//! supervisor does every servo tick.
//!
//! * Torque saturation per axis (a limit, not a trip; saturated ticks are counted).
//! * Joint position and velocity limits (trip).
//! * Following error with a speed-scaled limit, as LinuxCNC's `MIN_FERROR`/`FERROR`:
//!   `limit = min + (max - min) * min(1, |v_ref| / v_scale)` (trip).
//! * Encoder plausibility: a jump of more counts than the axis can move in one tick (trip,
//!   `encoder_jump`; the card's own line-break detection is the error kind
//!   `encoder_fault`, a different thing).
//! * Stuck encoder: the counter has not changed by a single count while the reference
//!   moved away by more than `following_error_min_rad` (trip, `encoder_stuck`). A card
//!   cannot see a frozen counter (it is a valid reading), and a velocity loop has no
//!   position error to trip on: without this check a frozen encoder on the motor makes the
//!   PI integrate to the torque limit and the motor run away unseen. For a position loop
//!   the following-error check would trip too, a little later and with a less telling
//!   name; the stuck check runs first, so a frozen counter is reported as such. The
//!   distance is the standstill following-error allowance, which validation keeps above
//!   a few counts, so quantisation alone can never trip it; in normal running the arm
//!   changes count every tick or two, three orders of magnitude inside that distance.
//! * A non-finite command (trip).
//!
//! All checks are allocation-free and run in a fixed order, so the first limit crossed
//! is the one reported. A trip is latched: every later check returns it again until
//! [`Supervisor::reset`], as a drive's fault latch does.

use servolab_control::AXES;

/// The supervisor's limits (plain data; [`Supervisor::new`] checks them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorLimits {
    /// Joint-side torque limit per axis, N m; commands are saturated to it (not a trip).
    pub torque_limit_nm: [f64; AXES],
    /// Joint position limits per axis, rad: `[min, max]`, finite.
    pub position_limit_rad: [[f64; 2]; AXES],
    /// Joint velocity limit per axis (absolute), rad/s.
    pub velocity_limit_rad_s: [f64; AXES],
    /// Following-error limit at standstill, rad (LinuxCNC's MIN_FERROR); also the
    /// stuck-encoder distance.
    pub following_error_min_rad: f64,
    /// Following-error limit at `following_error_speed_rad_s`, rad (LinuxCNC's FERROR).
    pub following_error_max_rad: f64,
    /// Commanded speed at which the limit reaches `following_error_max_rad`, rad/s.
    pub following_error_speed_rad_s: f64,
    /// Largest plausible encoder jump between two ticks, counts.
    pub max_encoder_step_counts: u64,
}

/// A limit that cannot be used: the field (with the axis index for per-axis limits) and
/// the problem.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {problem}")]
pub struct LimitError {
    /// Field name, e.g. `torque_limit_nm[1]`.
    pub field: String,
    /// What is wrong.
    pub problem: String,
}

fn limit_err(field: impl Into<String>, problem: impl Into<String>) -> LimitError {
    LimitError {
        field: field.into(),
        problem: problem.into(),
    }
}

impl SupervisorLimits {
    /// Check the limits of the first `axes` axes; every problem found, in field order.
    pub fn check(&self, axes: usize) -> Vec<LimitError> {
        let mut errs = Vec::new();
        let positive = |errs: &mut Vec<LimitError>, field: String, x: f64| {
            if !(x.is_finite() && x > 0.0) {
                errs.push(limit_err(field, format!("must be finite and > 0, got {x}")));
            }
        };
        for a in 0..axes.min(AXES) {
            positive(
                &mut errs,
                format!("torque_limit_nm[{a}]"),
                self.torque_limit_nm[a],
            );
        }
        for a in 0..axes.min(AXES) {
            let [lo, hi] = self.position_limit_rad[a];
            if !(lo.is_finite() && hi.is_finite()) {
                errs.push(limit_err(
                    format!("position_limit_rad[{a}]"),
                    format!(
                        "limits must be finite numbers (use a wide range to allow free rotation), got [{lo}, {hi}]"
                    ),
                ));
            } else if lo >= hi {
                errs.push(limit_err(
                    format!("position_limit_rad[{a}]"),
                    format!("needs min < max, got [{lo}, {hi}]"),
                ));
            }
        }
        for a in 0..axes.min(AXES) {
            positive(
                &mut errs,
                format!("velocity_limit_rad_s[{a}]"),
                self.velocity_limit_rad_s[a],
            );
        }
        positive(
            &mut errs,
            "following_error_min_rad".into(),
            self.following_error_min_rad,
        );
        positive(
            &mut errs,
            "following_error_max_rad".into(),
            self.following_error_max_rad,
        );
        let v = self.following_error_speed_rad_s;
        if !(v.is_finite() && v >= 0.0) {
            errs.push(limit_err(
                "following_error_speed_rad_s",
                format!("must be finite and >= 0, got {v}"),
            ));
        }
        if self.following_error_min_rad > self.following_error_max_rad {
            errs.push(limit_err(
                "following_error_min_rad",
                format!(
                    "must be <= following_error_max_rad ({}), got {}",
                    self.following_error_max_rad, self.following_error_min_rad
                ),
            ));
        }
        if self.max_encoder_step_counts == 0 {
            errs.push(limit_err("max_encoder_step_counts", "must be >= 1"));
        }
        errs
    }
}

/// `x` is over `limit`, or not a number: a NaN measurement must trip, not pass a `>` test.
fn exceeds(x: f64, limit: f64) -> bool {
    x.is_nan() || x > limit
}

/// Why the supervisor stopped the run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Trip {
    /// Following error over the speed-scaled limit.
    FollowingError {
        /// Axis.
        axis: usize,
        /// |q_ref - q_meas|, rad.
        error_rad: f64,
        /// The limit in force, rad.
        limit_rad: f64,
    },
    /// Joint position outside its limits.
    PositionLimit {
        /// Axis.
        axis: usize,
        /// Measured position, rad.
        pos_rad: f64,
    },
    /// Joint velocity over its limit.
    VelocityLimit {
        /// Axis.
        axis: usize,
        /// Estimated velocity, rad/s.
        vel_rad_s: f64,
    },
    /// An encoder moved more in one tick than is physically plausible.
    EncoderJump {
        /// Axis.
        axis: usize,
        /// Counts moved in one tick.
        step_counts: i64,
    },
    /// The encoder count did not change while the reference moved away.
    EncoderStuck {
        /// Axis.
        axis: usize,
        /// How far the reference moved since the last count change, rad.
        ref_travel_rad: f64,
    },
    /// The controller produced a non-finite command.
    NonFiniteCommand {
        /// Axis.
        axis: usize,
    },
}

impl Trip {
    /// Stable kind name for `summary.json`.
    pub fn kind(&self) -> &'static str {
        match self {
            Trip::FollowingError { .. } => "following_error",
            Trip::PositionLimit { .. } => "position_limit",
            Trip::VelocityLimit { .. } => "velocity_limit",
            Trip::EncoderJump { .. } => "encoder_jump",
            Trip::EncoderStuck { .. } => "encoder_stuck",
            Trip::NonFiniteCommand { .. } => "non_finite_command",
        }
    }

    /// A human-readable message.
    pub fn message(&self) -> String {
        match *self {
            Trip::FollowingError {
                axis,
                error_rad,
                limit_rad,
            } => format!(
                "axis {number}: following error {error_rad:.6} rad exceeds the limit {limit_rad:.6} rad",
                number = axis + 1
            ),
            Trip::PositionLimit { axis, pos_rad } => {
                format!(
                    "axis {number}: position {pos_rad:.6} rad outside its limits",
                    number = axis + 1
                )
            }
            Trip::VelocityLimit { axis, vel_rad_s } => {
                format!(
                    "axis {number}: velocity {vel_rad_s:.4} rad/s over its limit",
                    number = axis + 1
                )
            }
            Trip::EncoderJump { axis, step_counts } => format!(
                "axis {number}: encoder moved {step_counts} counts in one tick (implausible: glitch or broken line)",
                number = axis + 1
            ),
            Trip::EncoderStuck {
                axis,
                ref_travel_rad,
            } => format!(
                "axis {number}: encoder count unchanged while the reference moved {ref_travel_rad:.6} rad (stuck encoder or stalled axis)",
                number = axis + 1
            ),
            Trip::NonFiniteCommand { axis } => {
                format!(
                    "axis {number}: controller produced a non-finite torque command",
                    number = axis + 1
                )
            }
        }
    }
}

/// Supervisor state: limits and counters.
#[derive(Debug, Clone)]
pub struct Supervisor {
    axes: usize,
    torque_limit_nm: [f64; AXES],
    position_limit_rad: [[f64; 2]; AXES],
    velocity_limit_rad_s: [f64; AXES],
    fe_min_rad: f64,
    fe_max_rad: f64,
    fe_speed_rad_s: f64,
    max_step_counts: u64,
    /// Reference position at the last count change per axis (`None` before the first
    /// tick), rad.
    stall_anchor_rad: [Option<f64>; AXES],
    tripped: Option<Trip>,
    /// Ticks in which at least one axis was saturated.
    pub saturated_ticks: u64,
    /// Largest following error seen per axis, rad.
    pub max_following_error_rad: [f64; AXES],
}

impl Supervisor {
    /// A supervisor for `axes` axes. Refuses limits that [`SupervisorLimits::check`]
    /// rejects (the first problem).
    pub fn new(cfg: &SupervisorLimits, axes: usize) -> Result<Self, LimitError> {
        if let Some(e) = cfg.check(axes).into_iter().next() {
            return Err(e);
        }
        Ok(Self::new_unchecked(cfg, axes))
    }

    fn new_unchecked(cfg: &SupervisorLimits, axes: usize) -> Self {
        let mut s = Supervisor {
            axes,
            torque_limit_nm: [0.0; AXES],
            position_limit_rad: [[f64::NEG_INFINITY, f64::INFINITY]; AXES],
            velocity_limit_rad_s: [f64::INFINITY; AXES],
            fe_min_rad: cfg.following_error_min_rad,
            fe_max_rad: cfg.following_error_max_rad,
            fe_speed_rad_s: cfg.following_error_speed_rad_s,
            max_step_counts: cfg.max_encoder_step_counts,
            stall_anchor_rad: [None; AXES],
            tripped: None,
            saturated_ticks: 0,
            max_following_error_rad: [0.0; AXES],
        };
        for a in 0..axes.min(AXES) {
            s.torque_limit_nm[a] = cfg.torque_limit_nm[a];
            s.position_limit_rad[a] = cfg.position_limit_rad[a];
            s.velocity_limit_rad_s[a] = cfg.velocity_limit_rad_s[a];
        }
        s
    }

    /// Following-error limit at a commanded speed, rad.
    pub fn following_error_limit_rad(&self, vel_ref_rad_s: f64) -> f64 {
        let x = if self.fe_speed_rad_s > 0.0 {
            (vel_ref_rad_s.abs() / self.fe_speed_rad_s).min(1.0)
        } else {
            1.0
        };
        self.fe_min_rad + (self.fe_max_rad - self.fe_min_rad) * x
    }

    /// The latched trip, if any.
    pub fn tripped(&self) -> Option<Trip> {
        self.tripped
    }

    /// Clear the latched trip and the stuck-encoder history (an explicit operator reset;
    /// the counters of saturated ticks and the largest following error are kept).
    pub fn reset(&mut self) {
        self.tripped = None;
        self.stall_anchor_rad = [None; AXES];
    }

    fn trip(&mut self, t: Trip) -> Result<(), Trip> {
        self.tripped.get_or_insert(t);
        Err(t)
    }

    /// Check the feedback of one tick: encoder steps, stuck encoder, position and
    /// velocity limits and following error (position reference vs measured position).
    #[inline(always)]
    pub fn check_feedback(
        &mut self,
        step_counts: &[i64; AXES],
        pos_rad: &[f64; AXES],
        vel_rad_s: &[f64; AXES],
        pos_ref_rad: &[f64; AXES],
        vel_ref_rad_s: &[f64; AXES],
        check_following: bool,
    ) -> Result<(), Trip> {
        if let Some(t) = self.tripped {
            return Err(t);
        }
        for a in 0..self.axes {
            if step_counts[a].unsigned_abs() > self.max_step_counts {
                return self.trip(Trip::EncoderJump {
                    axis: a,
                    step_counts: step_counts[a],
                });
            }
            // Stuck encoder: measured from the reference at the last count change.
            match self.stall_anchor_rad[a] {
                Some(anchor) if step_counts[a] == 0 => {
                    let travel = (pos_ref_rad[a] - anchor).abs();
                    if exceeds(travel, self.fe_min_rad) {
                        return self.trip(Trip::EncoderStuck {
                            axis: a,
                            ref_travel_rad: travel,
                        });
                    }
                }
                _ => self.stall_anchor_rad[a] = Some(pos_ref_rad[a]),
            }
            let [lo, hi] = self.position_limit_rad[a];
            if !(pos_rad[a] >= lo && pos_rad[a] <= hi) {
                return self.trip(Trip::PositionLimit {
                    axis: a,
                    pos_rad: pos_rad[a],
                });
            }
            if exceeds(vel_rad_s[a].abs(), self.velocity_limit_rad_s[a]) {
                return self.trip(Trip::VelocityLimit {
                    axis: a,
                    vel_rad_s: vel_rad_s[a],
                });
            }
            if check_following {
                let e = (pos_ref_rad[a] - pos_rad[a]).abs();
                if e > self.max_following_error_rad[a] {
                    self.max_following_error_rad[a] = e;
                }
                let limit = self.following_error_limit_rad(vel_ref_rad_s[a]);
                if exceeds(e, limit) {
                    return self.trip(Trip::FollowingError {
                        axis: a,
                        error_rad: e,
                        limit_rad: limit,
                    });
                }
            }
        }
        Ok(())
    }

    /// Saturate a torque command in place; trips on a non-finite value.
    #[inline]
    pub fn limit_command(&mut self, torque_nm: &mut [f64; AXES]) -> Result<bool, Trip> {
        if let Some(t) = self.tripped {
            return Err(t);
        }
        let mut saturated = false;
        for (a, t) in torque_nm.iter_mut().enumerate().take(self.axes) {
            if !t.is_finite() {
                self.tripped = Some(Trip::NonFiniteCommand { axis: a });
                return Err(Trip::NonFiniteCommand { axis: a });
            }
            let lim = self.torque_limit_nm[a];
            if t.abs() > lim {
                *t = t.clamp(-lim, lim);
                saturated = true;
            }
        }
        if saturated {
            self.saturated_ticks += 1;
        }
        Ok(saturated)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> SupervisorLimits {
        SupervisorLimits {
            torque_limit_nm: [10.0, 5.0],
            position_limit_rad: [[-1.0, 1.0], [-2.0, 2.0]],
            velocity_limit_rad_s: [3.0, 3.0],
            following_error_min_rad: 0.01,
            following_error_max_rad: 0.05,
            following_error_speed_rad_s: 2.0,
            max_encoder_step_counts: 100,
        }
    }

    /// Unusable limits are refused with the field named, all of them at once.
    #[test]
    fn bad_limits_are_named() {
        let mut c = cfg();
        c.torque_limit_nm[1] = 0.0;
        c.position_limit_rad[0] = [1.0, -1.0];
        c.following_error_min_rad = 0.1;
        let fields: Vec<String> = c.check(2).into_iter().map(|e| e.field).collect();
        assert_eq!(
            fields,
            [
                "torque_limit_nm[1]",
                "position_limit_rad[0]",
                "following_error_min_rad"
            ]
        );
        assert_eq!(
            Supervisor::new(&c, 2).unwrap_err().field,
            "torque_limit_nm[1]"
        );
        // only the axes in use are checked
        assert!(cfg().check(1).is_empty() && Supervisor::new(&cfg(), 2).is_ok());
    }

    /// The following-error limit grows linearly with speed from MIN_FERROR to FERROR and
    /// stays at FERROR above the scaling speed.
    #[test]
    fn following_error_limit_scales_with_speed() {
        let s = Supervisor::new(&cfg(), 2).unwrap();
        assert_eq!(s.following_error_limit_rad(0.0), 0.01);
        assert!((s.following_error_limit_rad(1.0) - 0.03).abs() < 1e-15);
        assert_eq!(s.following_error_limit_rad(-5.0), 0.05);
    }

    /// Saturation clamps to the per-axis limit and counts the tick; NaN trips.
    #[test]
    fn saturation_and_nan() {
        let mut s = Supervisor::new(&cfg(), 2).unwrap();
        let mut t = [20.0, -7.0];
        assert!(s.limit_command(&mut t).unwrap());
        assert_eq!(t, [10.0, -5.0]);
        assert_eq!(s.saturated_ticks, 1);
        let mut t = [f64::NAN, 0.0];
        assert!(matches!(
            s.limit_command(&mut t),
            Err(Trip::NonFiniteCommand { axis: 0 })
        ));
    }

    /// Each feedback limit trips with its own kind.
    #[test]
    fn feedback_trips() {
        let z = [0.0; 2];
        let kind = |step: [i64; 2], pos: [f64; 2], vel: [f64; 2], pos_ref: [f64; 2]| {
            // a fresh supervisor each time: trips are latched
            let mut s = Supervisor::new(&cfg(), 2).unwrap();
            s.check_feedback(&step, &pos, &vel, &pos_ref, &z, true)
                .err()
                .map(|t| t.kind())
        };
        assert_eq!(kind([0, 0], z, z, z), None);
        assert_eq!(kind([0, 101], z, z, z), Some("encoder_jump"));
        assert_eq!(
            kind([0, 0], [1.5, 0.0], z, [1.5, 0.0]),
            Some("position_limit")
        );
        assert_eq!(kind([0, 0], z, [0.0, -4.0], z), Some("velocity_limit"));
        // (the first tick only anchors the stuck-encoder check, so it cannot trip here)
        assert_eq!(kind([0, 0], z, z, [0.02, 0.0]), Some("following_error"));
        // not checked when disabled (the motor's velocity loop has no position reference)
        let mut s = Supervisor::new(&cfg(), 2).unwrap();
        assert!(
            s.check_feedback(&[0, 0], &z, &z, &[0.02, 0.0], &z, false)
                .is_ok()
        );
    }

    /// A trip is latched: later checks return it even on good data, until `reset`.
    #[test]
    fn trips_are_latched_until_reset() {
        let mut s = Supervisor::new(&cfg(), 2).unwrap();
        let z = [0.0; 2];
        let first = s
            .check_feedback(&[0, 0], &z, &[0.0, -4.0], &z, &z, true)
            .unwrap_err();
        assert_eq!(first.kind(), "velocity_limit");
        assert_eq!(s.check_feedback(&[1, 1], &z, &z, &z, &z, true), Err(first));
        assert_eq!(s.limit_command(&mut [0.0, 0.0]), Err(first));
        assert_eq!(s.tripped(), Some(first));
        s.reset();
        assert!(s.check_feedback(&[1, 1], &z, &z, &z, &z, true).is_ok());
        assert_eq!(s.limit_command(&mut [0.0, 0.0]), Ok(false));
    }

    /// A frozen counter trips `encoder_stuck` once the reference has moved more than the
    /// standstill following-error allowance since the last count change, in a velocity
    /// loop too; any count change re-arms the check from the current reference.
    #[test]
    fn stuck_encoder_trips_after_min_ferror_of_reference_travel() {
        let mut s = Supervisor::new(&cfg(), 2).unwrap();
        let z = [0.0; 2];
        // Tick 1 anchors the reference; the counter then stays frozen.
        let mut q_ref = 0.0;
        let mut trip = None;
        for k in 0..100 {
            let step = if k == 0 { [1, 1] } else { [0, 1] };
            if let Err(t) = s.check_feedback(&step, &z, &z, &[q_ref, 0.0], &z, false) {
                trip = Some((k, t));
                break;
            }
            // a power of two: exact sums, so the expected tick is exact
            q_ref += 1.0 / 1024.0;
        }
        let (k, t) = trip.expect("a frozen counter must trip");
        assert_eq!(t.kind(), "encoder_stuck");
        // 0.01 rad of travel is allowed: the trip comes at the first tick past it
        // (11/1024 > 0.01 >= 10/1024).
        assert_eq!(k, 11);
        // A moving counter never trips it, however far the reference goes.
        let mut s = Supervisor::new(&cfg(), 2).unwrap();
        for k in 0..100 {
            let q = 0.001 * k as f64;
            assert!(
                s.check_feedback(&[1, 1], &z, &z, &[q, q], &z, false)
                    .is_ok()
            );
        }
    }

    /// NaN feedback or reference trips instead of slipping through a `>` comparison.
    #[test]
    fn nan_feedback_trips() {
        let z = [0.0; 2];
        let mut s = Supervisor::new(&cfg(), 2).unwrap();
        assert!(
            s.check_feedback(&[0, 0], &z, &[f64::NAN, 0.0], &z, &z, false)
                .is_err()
        );
        let mut s = Supervisor::new(&cfg(), 2).unwrap();
        assert!(
            s.check_feedback(&[0, 0], &[f64::NAN, 0.0], &z, &z, &z, false)
                .is_err()
        );
        let mut s = Supervisor::new(&cfg(), 2).unwrap();
        assert!(
            s.check_feedback(&[0, 0], &z, &z, &[f64::NAN, 0.0], &z, true)
                .is_err()
        );
    }
}
