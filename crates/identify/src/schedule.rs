//! The identification experiments as a fixed schedule of segments in card time, shared
//! by the reference (what the held joints track) and the controller (which joint is in
//! closed loop and which is driven by an open-loop torque).
//!
//! A schedule is computed before the run and is a pure function of time, as the loop's
//! [`Reference`] contract asks: the settling test is therefore applied after the run on
//! each point's recorded window (see [`crate::map`]), not by waiting on-line. Every
//! point is held long enough, by time and by motor-shaft travel, for the test to pass
//! on the friction of the paper; a point that still fails it is reported and left out
//! of the fit.

use std::f64::consts::PI;
use std::sync::Arc;

use servolab_control::{AXES, Setpoint};
use servolab_loop::reference::{RefSample, Reference, ReferenceError};

use crate::settings::{SettingError, Settings};

/// What one axis does during a segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// Hold the position (closed loop).
    Hold,
    /// Raised-cosine velocity ramp from `v0` to `v1`, joint rad/s (closed loop).
    Ramp {
        /// Start velocity, rad/s.
        v0_rad_s: f64,
        /// End velocity, rad/s.
        v1_rad_s: f64,
    },
    /// Constant velocity, joint rad/s (closed loop).
    Cruise {
        /// Velocity, rad/s.
        v_rad_s: f64,
    },
    /// Constant velocity, joint rad/s (closed loop), with a pseudo-random binary torque
    /// of `+-amplitude_nm` (joint N m) added to the loop's command, one value per tick:
    /// the latency experiment's excitation.
    Dither {
        /// Velocity, rad/s.
        v_rad_s: f64,
        /// Dither amplitude, joint N m.
        amplitude_nm: f64,
    },
    /// Open-loop torque, joint N m (the axis is not position controlled).
    Torque {
        /// Torque, N m (joint side).
        torque_nm: f64,
    },
}

/// One segment: `axis` does `motion` over `[t0_s, t0_s + dur_s)`; every other axis holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Start, s of card time.
    pub t0_s: f64,
    /// Duration, s.
    pub dur_s: f64,
    /// The active axis.
    pub axis: usize,
    /// What it does.
    pub motion: Motion,
    /// Position reference offsets of every axis from the start pose at `t0_s`, rad.
    pub offset0_rad: [f64; AXES],
}

impl Segment {
    /// Position offset, velocity and acceleration of the active axis `tau` seconds
    /// into the segment (relative to the segment start).
    fn kinematics(&self, tau: f64) -> (f64, f64, f64) {
        let tau = tau.clamp(0.0, self.dur_s);
        match self.motion {
            Motion::Hold | Motion::Torque { .. } => (0.0, 0.0, 0.0),
            Motion::Cruise { v_rad_s } | Motion::Dither { v_rad_s, .. } => {
                (v_rad_s * tau, v_rad_s, 0.0)
            }
            Motion::Ramp { v0_rad_s, v1_rad_s } => {
                let d = self.dur_s;
                let dv = v1_rad_s - v0_rad_s;
                let w = PI / d;
                let (s, c) = (w * tau).sin_cos();
                let p = v0_rad_s * tau + 0.5 * dv * (tau - s / w);
                let v = v0_rad_s + 0.5 * dv * (1.0 - c);
                let a = 0.5 * dv * w * s;
                (p, v, a)
            }
        }
    }

    /// End of the segment, s.
    pub fn t1_s(&self) -> f64 {
        self.t0_s + self.dur_s
    }
}

/// One point of the friction-velocity map as planned: which axis, which velocity and
/// where its windows lie.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapPointPlan {
    /// The axis.
    pub axis: usize,
    /// Commanded motor-shaft velocity, motor rad/s (signed).
    pub velocity_motor_rad_s: f64,
    /// Start of the constant-velocity plateau, s.
    pub plateau_t0_s: f64,
    /// Start of the measuring window (after the settling time and travel), s.
    pub measure_t0_s: f64,
    /// End of the plateau and of the measuring window, s.
    pub measure_t1_s: f64,
}

/// One axis' pre-sliding experiment as planned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreslidingPlan {
    /// The axis.
    pub axis: usize,
    /// Step height, joint N m.
    pub torque_nm: f64,
    /// Start of the zero-torque relaxation, s.
    pub release_t0_s: f64,
    /// Start of the steps (the fit starts here), s.
    pub steps_t0_s: f64,
    /// End of the steps, s.
    pub steps_t1_s: f64,
}

/// A whole run's schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    axes: usize,
    segments: Vec<Segment>,
    duration_s: f64,
    /// The map points (a map schedule), in time order.
    pub map_points: Vec<MapPointPlan>,
    /// The pre-sliding experiments (a pre-sliding schedule), in time order.
    pub presliding: Vec<PreslidingPlan>,
    /// The latency experiments (a latency schedule), in time order.
    pub latency: Vec<LatencyPlan>,
}

/// One axis' latency experiment as planned: the dithered plateaus' measuring windows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatencyPlan {
    /// The axis.
    pub axis: usize,
    /// Measuring windows `[t0, t1)`, s: one per direction.
    pub windows_s: [[f64; 2]; 2],
}

/// Longest experiment accepted, s of card time (the recording is sized for it before
/// the run).
pub const MAX_DURATION_S: f64 = 1800.0;

/// Rest at the start and end of each axis' part, s.
const HOLD_S: f64 = 0.3;
/// Rest between two map points, s.
const BETWEEN_POINTS_S: f64 = 0.2;
/// Closed-loop hold before releasing an axis, and after its steps, s.
const PRESLIDING_HOLD_S: f64 = 0.5;

/// Fastest centring move, joint rad/s: the map's slowest point or 0.5 rad/s at the
/// joint, whichever is faster (a centring move is not measured).
fn v_move_max(m: &crate::settings::MapSettings, n: f64) -> f64 {
    (m.min_velocity_motor_rad_s / n).max(0.5)
}

struct Builder {
    axes: usize,
    t: f64,
    offset: [f64; AXES],
    segments: Vec<Segment>,
}

impl Builder {
    fn new(axes: usize) -> Self {
        Builder {
            axes,
            t: 0.0,
            offset: [0.0; AXES],
            segments: Vec::new(),
        }
    }

    /// Lowest and highest offset of `axis` over the segments so far (sampled).
    fn reach(&self, axis: usize) -> (f64, f64) {
        let mut r = (0.0f64, 0.0f64);
        for seg in self.segments.iter().filter(|s| s.axis == axis) {
            for k in 0..=64 {
                let (p, _, _) = seg.kinematics(seg.dur_s * f64::from(k) / 64.0);
                let x = seg.offset0_rad[axis] + p;
                r = (r.0.min(x), r.1.max(x));
            }
        }
        r
    }

    fn push(&mut self, axis: usize, motion: Motion, dur_s: f64) -> Segment {
        let seg = Segment {
            t0_s: self.t,
            dur_s,
            axis,
            motion,
            offset0_rad: self.offset,
        };
        let (p, _, _) = seg.kinematics(dur_s);
        self.offset[axis] += p;
        self.t += dur_s;
        self.segments.push(seg);
        seg
    }

    fn ramp(&mut self, axis: usize, v0: f64, v1: f64, acc: f64) {
        // Raised cosine: peak acceleration pi |dv| / (2 D).
        let d = PI * (v1 - v0).abs() / (2.0 * acc);
        if d > 0.0 {
            self.push(
                axis,
                Motion::Ramp {
                    v0_rad_s: v0,
                    v1_rad_s: v1,
                },
                d,
            );
        }
    }

    /// Move `axis` by `dist_rad` from rest to rest: raised-cosine ramps of peak
    /// acceleration `acc` to at most `v_max` and a cruise between them.
    fn move_by(&mut self, axis: usize, dist_rad: f64, v_max: f64, acc: f64) {
        if dist_rad.abs() < 1e-12 {
            return;
        }
        // Each ramp covers u d / 2 with d = pi u / (2 acc): u^2 pi / (2 acc) in all.
        let u = v_max.min((2.0 * acc * dist_rad.abs() / PI).sqrt());
        let ramps = PI * u * u / (2.0 * acc);
        let s = dist_rad.signum();
        self.ramp(axis, 0.0, s * u, acc);
        let cruise = (dist_rad.abs() - ramps).max(0.0) / u;
        if cruise > 0.0 {
            self.push(axis, Motion::Cruise { v_rad_s: s * u }, cruise);
        }
        self.ramp(axis, s * u, 0.0, acc);
    }

    fn finish(self, map_points: Vec<MapPointPlan>, presliding: Vec<PreslidingPlan>) -> Schedule {
        Schedule {
            axes: self.axes,
            duration_s: self.t,
            segments: self.segments,
            map_points,
            presliding,
            latency: Vec::new(),
        }
    }
}

impl Schedule {
    /// The friction-velocity map of every axis in turn: for each velocity magnitude, a
    /// ramp to `+v`, a plateau, a ramp through zero to `-v`, a plateau and a ramp back
    /// to rest. The whole sequence is centred on the start pose (a move to its start
    /// before, and back to the start pose after), so the travel it needs is shared
    /// between both sides. `gear_ratio` converts the
    /// motor-shaft velocities of the settings to the joint. The plan is refused, naming
    /// the setting, when a point would travel further than `settings.travel_rad`.
    pub fn map(
        settings: &Settings,
        axes: usize,
        gear_ratio: [f64; AXES],
    ) -> Result<Schedule, SettingError> {
        let m = &settings.map;
        let mut b = Builder::new(axes);
        let mut points = Vec::new();
        for (axis, &n) in gear_ratio.iter().enumerate().take(axes.min(AXES)) {
            b.push(axis, Motion::Hold, HOLD_S);
            for v_motor in m.velocities_motor_rad_s() {
                let settle = m.settle_time_s.max(m.settle_distance_motor_rad / v_motor);
                let measure = m.measure_time_s.max(m.measure_distance_motor_rad / v_motor);
                let v = v_motor / n;
                let acc = m.acceleration_rad_s2;
                // The sequence's reach on its own, to centre it.
                let (lo, hi, end) = {
                    let mut s = Builder::new(axes);
                    s.ramp(axis, 0.0, v, acc);
                    s.push(axis, Motion::Cruise { v_rad_s: v }, settle + measure);
                    s.ramp(axis, v, -v, acc);
                    s.push(axis, Motion::Cruise { v_rad_s: -v }, settle + measure);
                    s.ramp(axis, -v, 0.0, acc);
                    let (lo, hi) = s.reach(axis);
                    (lo, hi, s.offset[axis])
                };
                let centre = -0.5 * (lo + hi);
                let v_move = v.max(m.min_velocity_motor_rad_s / n).min(v_move_max(m, n));
                b.move_by(axis, centre, v_move, acc);
                b.ramp(axis, 0.0, v, acc);
                for sign in [1.0, -1.0] {
                    let t0 = b.t;
                    b.push(axis, Motion::Cruise { v_rad_s: sign * v }, settle + measure);
                    points.push(MapPointPlan {
                        axis,
                        velocity_motor_rad_s: sign * v_motor,
                        plateau_t0_s: t0,
                        measure_t0_s: t0 + settle,
                        measure_t1_s: t0 + settle + measure,
                    });
                    if sign > 0.0 {
                        b.ramp(axis, v, -v, acc);
                    }
                }
                b.ramp(axis, -v, 0.0, acc);
                b.move_by(axis, -(centre + end), v_move, acc);
                b.push(axis, Motion::Hold, BETWEEN_POINTS_S);
            }
            b.push(axis, Motion::Hold, HOLD_S);
        }
        let s = b.finish(points, Vec::new());
        if !crate::at_most(s.duration_s, MAX_DURATION_S) {
            return Err(SettingError {
                field: "min_velocity_motor_rad_s".into(),
                problem: format!(
                    "the map would take {:.0} s of card time, more than {MAX_DURATION_S} s (raise min_velocity_motor_rad_s, or lower settle_distance_motor_rad, measure_distance_motor_rad or velocity_points)",
                    s.duration_s
                ),
            });
        }
        for axis in 0..axes.min(AXES) {
            let (reach, at_s) = s.max_excursion_rad(axis);
            if reach > settings.travel_rad {
                let v = s
                    .map_points
                    .iter()
                    .filter(|p| p.axis == axis && p.plateau_t0_s <= at_s)
                    .map(|p| p.velocity_motor_rad_s.abs())
                    .next_back()
                    .unwrap_or(f64::NAN);
                return Err(SettingError {
                    field: "travel_rad".into(),
                    problem: format!(
                        "the map point at {v} motor rad/s on axis {number} travels {reach:.3} rad from the start pose, more than travel_rad = {} rad (lower max_velocity_motor_rad_s, measure_time_s or settle_time_s, or raise acceleration_rad_s2 or travel_rad)",
                        settings.travel_rad,
                        number = axis + 1
                    ),
                });
            }
        }
        Ok(s)
    }

    /// The pre-sliding experiment of every axis in turn: hold, release to zero torque
    /// for `relax_s`, then `cycles` times the steps `+A, 0, -A, 0` (`A = torque_nm[axis]`, joint N m)
    /// of `step_s` each, then hold again. Axes with `torque_nm = None` are skipped.
    pub fn presliding(
        settings: &Settings,
        axes: usize,
        torque_nm: [Option<f64>; AXES],
    ) -> Result<Self, SettingError> {
        let p = &settings.presliding;
        let mut b = Builder::new(axes);
        let mut plans = Vec::new();
        for (axis, amp) in torque_nm.iter().enumerate().take(axes.min(AXES)) {
            let Some(a) = *amp else { continue };
            b.push(axis, Motion::Hold, PRESLIDING_HOLD_S);
            let release_t0 = b.t;
            b.push(axis, Motion::Torque { torque_nm: 0.0 }, p.relax_s);
            let steps_t0 = b.t;
            for _ in 0..p.cycles {
                for u in [a, 0.0, -a, 0.0] {
                    b.push(axis, Motion::Torque { torque_nm: u }, p.step_s);
                }
            }
            plans.push(PreslidingPlan {
                axis,
                torque_nm: a,
                release_t0_s: release_t0,
                steps_t0_s: steps_t0,
                steps_t1_s: b.t,
            });
            b.push(axis, Motion::Hold, PRESLIDING_HOLD_S);
        }
        let s = b.finish(Vec::new(), plans);
        if !crate::at_most(s.duration_s, MAX_DURATION_S) {
            return Err(SettingError {
                field: "presliding_relax_s".into(),
                problem: format!(
                    "the pre-sliding experiment would take {:.0} s of card time, more than {MAX_DURATION_S} s (lower presliding_relax_s, presliding_step_s or presliding_cycles)",
                    s.duration_s
                ),
            });
        }
        Ok(s)
    }

    /// The latency experiment of every axis in turn: a ramp to `+v`, a dithered plateau,
    /// a ramp through zero to `-v`, a dithered plateau, a ramp to rest and a move back
    /// to the start pose (`v`, the amplitude per axis and the lengths from
    /// `settings.latency`; the joint slides, so the friction is smooth and the dither
    /// meets the inertia, not the bristles' stiffness). The first `settle_s` of each
    /// plateau is left out of its window.
    pub fn latency(
        settings: &Settings,
        axes: usize,
        gear_ratio: [f64; AXES],
        amplitude_nm: [f64; AXES],
    ) -> Result<Self, SettingError> {
        let l = &settings.latency;
        let acc = settings.map.acceleration_rad_s2;
        let mut b = Builder::new(axes);
        let mut plans = Vec::new();
        for (axis, &n) in gear_ratio.iter().enumerate().take(axes.min(AXES)) {
            let v = l.velocity_motor_rad_s / n;
            let plateau = l.settle_s + l.measure_s;
            b.push(axis, Motion::Hold, HOLD_S);
            // centre the excursion on the start pose: the two plateaus cancel, the
            // ramps leave the reach of a single ramp on the + side
            b.move_by(axis, -0.5 * v * plateau, v, acc);
            b.ramp(axis, 0.0, v, acc);
            let mut windows = [[0.0; 2]; 2];
            for (k, sign) in [1.0, -1.0].into_iter().enumerate() {
                let t0 = b.t;
                b.push(
                    axis,
                    Motion::Dither {
                        v_rad_s: sign * v,
                        amplitude_nm: amplitude_nm[axis],
                    },
                    plateau,
                );
                windows[k] = [t0 + l.settle_s, t0 + plateau];
                if sign > 0.0 {
                    b.ramp(axis, v, -v, acc);
                }
            }
            b.ramp(axis, -v, 0.0, acc);
            let back = -b.offset[axis];
            b.move_by(axis, back, v, acc);
            b.push(axis, Motion::Hold, HOLD_S);
            plans.push(LatencyPlan {
                axis,
                windows_s: windows,
            });
        }
        let mut s = b.finish(Vec::new(), Vec::new());
        s.latency = plans;
        for axis in 0..axes.min(AXES) {
            let (reach, _) = s.max_excursion_rad(axis);
            if reach > settings.travel_rad {
                return Err(SettingError {
                    field: "latency_velocity_motor_rad_s".into(),
                    problem: format!(
                        "the latency experiment moves axis {} up to {reach:.3} rad from the start pose, more than travel_rad = {} rad (lower latency_velocity_motor_rad_s or latency_measure_s)",
                        axis + 1,
                        settings.travel_rad
                    ),
                });
            }
        }
        Ok(s)
    }

    /// Total duration, s.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// Axes.
    pub fn axes(&self) -> usize {
        self.axes
    }

    /// The segments, in time order.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Index of the segment active at `t_s` (the last one past the end).
    fn index_at(&self, t_s: f64) -> usize {
        let i = self.segments.partition_point(|s| s.t0_s <= t_s);
        i.saturating_sub(1)
    }

    /// What every axis is commanded at `t_s`: the setpoint offsets from the start pose
    /// and, per axis, the open-loop torque if it is not in closed loop. `hint` caches
    /// the last segment index (time only moves forward in a run).
    pub fn at(&self, t_s: f64, hint: &mut usize) -> Command {
        let mut i = (*hint).min(self.segments.len().saturating_sub(1));
        if self.segments.get(i).is_none_or(|s| s.t0_s > t_s) {
            i = self.index_at(t_s);
        }
        while i + 1 < self.segments.len() && self.segments[i + 1].t0_s <= t_s {
            i += 1;
        }
        *hint = i;
        let mut c = Command::default();
        let Some(seg) = self.segments.get(i) else {
            return c;
        };
        c.setpoint.pos_rad = seg.offset0_rad;
        let (p, v, a) = seg.kinematics(t_s - seg.t0_s);
        let ax = seg.axis.min(AXES - 1);
        c.setpoint.pos_rad[ax] += p;
        c.setpoint.vel_rad_s[ax] = v;
        c.setpoint.acc_rad_s2[ax] = a;
        match seg.motion {
            Motion::Torque { torque_nm } => c.open_loop_nm[ax] = Some(torque_nm),
            Motion::Dither { amplitude_nm, .. } => c.dither_nm[ax] = amplitude_nm,
            _ => {}
        }
        c
    }

    /// Largest |position offset| of `axis` over the schedule and when it occurs, rad, s.
    pub fn max_excursion_rad(&self, axis: usize) -> (f64, f64) {
        let mut best = (0.0f64, 0.0f64);
        for seg in self.segments.iter().filter(|s| s.axis == axis) {
            for k in 0..=64 {
                let tau = seg.dur_s * f64::from(k) / 64.0;
                let (p, _, _) = seg.kinematics(tau);
                let x = (seg.offset0_rad[axis] + p).abs();
                if x > best.0 {
                    best = (x, seg.t0_s + tau);
                }
            }
        }
        best
    }

    /// Largest commanded |velocity| of `axis`, rad/s.
    pub fn max_velocity_rad_s(&self, axis: usize) -> f64 {
        self.segments
            .iter()
            .filter(|s| s.axis == axis)
            .map(|s| match s.motion {
                Motion::Cruise { v_rad_s } | Motion::Dither { v_rad_s, .. } => v_rad_s.abs(),
                Motion::Ramp { v0_rad_s, v1_rad_s } => v0_rad_s.abs().max(v1_rad_s.abs()),
                Motion::Hold | Motion::Torque { .. } => 0.0,
            })
            .fold(0.0, f64::max)
    }
}

/// What the schedule commands at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// Position offsets from the start pose, velocities and accelerations.
    pub setpoint: Setpoint,
    /// Per axis: `Some(torque)` when the axis is driven open loop (joint N m).
    pub open_loop_nm: [Option<f64>; AXES],
    /// Per axis: amplitude of the binary dither added to the closed loop's torque,
    /// joint N m (0: none).
    pub dither_nm: [f64; AXES],
}

/// The schedule as the loop's [`Reference`]: the start pose (the measured position at
/// the start of the run) plus the schedule's offsets.
#[derive(Debug, Clone)]
pub struct ScheduleReference {
    schedule: Arc<Schedule>,
    start_rad: [f64; AXES],
    hint: usize,
}

impl ScheduleReference {
    /// A reference that follows `schedule` from the pose measured at the start.
    pub fn new(schedule: Arc<Schedule>) -> Self {
        ScheduleReference {
            schedule,
            start_rad: [0.0; AXES],
            hint: 0,
        }
    }
}

impl Reference for ScheduleReference {
    fn axes(&self) -> usize {
        self.schedule.axes()
    }
    fn start(&mut self, measured_pos_rad: &[f64; AXES]) -> Result<(), ReferenceError> {
        if measured_pos_rad.iter().any(|x| !x.is_finite()) {
            return Err(ReferenceError::NonFinite { t_s: 0.0 });
        }
        self.start_rad = *measured_pos_rad;
        self.hint = 0;
        Ok(())
    }
    fn sample(&mut self, t_s: f64, out: &mut RefSample) -> Result<(), ReferenceError> {
        let c = self.schedule.at(t_s, &mut self.hint);
        out.setpoint = c.setpoint;
        for a in 0..AXES {
            out.setpoint.pos_rad[a] += self.start_rad[a];
        }
        out.segment = 0;
        Ok(())
    }
    fn motion_end_s(&self) -> f64 {
        self.schedule.duration_s()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each map point returns the axis to its start pose, its windows lie inside its
    /// plateau in time order, the ramps respect the acceleration setting, and the
    /// position reference is the integral of the velocity reference.
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn map_schedule_is_consistent() {
        let s = Settings::default();
        let sch = Schedule::map(&s, 2, [50.0, 50.0]).unwrap();
        assert_eq!(sch.map_points.len(), 2 * 2 * s.map.velocity_points);
        let mut hint = 0;
        let dt = 1e-4;
        let mut pos = [0.0; 2];
        let mut t = 0.0;
        let mut max_acc = 0.0f64;
        while t < sch.duration_s() {
            let c0 = sch.at(t, &mut hint);
            let c1 = sch.at(t + dt, &mut hint);
            for a in 0..2 {
                pos[a] += 0.5 * dt * (c0.setpoint.vel_rad_s[a] + c1.setpoint.vel_rad_s[a]);
                max_acc = max_acc.max(c0.setpoint.acc_rad_s2[a].abs());
            }
            t += dt;
            let c = sch.at(t, &mut hint);
            for a in 0..2 {
                assert!(
                    (c.setpoint.pos_rad[a] - pos[a]).abs() < 1e-6,
                    "t {t} axis {a}: {} vs {}",
                    c.setpoint.pos_rad[a],
                    pos[a]
                );
            }
        }
        assert!(
            max_acc <= s.map.acceleration_rad_s2 * (1.0 + 1e-9),
            "{max_acc}"
        );
        let end = sch.at(sch.duration_s() + 1.0, &mut hint);
        assert!(end.setpoint.pos_rad.iter().all(|p| p.abs() < 1e-9));
        for p in &sch.map_points {
            assert!(p.plateau_t0_s < p.measure_t0_s && p.measure_t0_s < p.measure_t1_s);
            let mid = 0.5 * (p.measure_t0_s + p.measure_t1_s);
            let c = sch.at(mid, &mut 0);
            assert!((c.setpoint.vel_rad_s[p.axis] * 50.0 - p.velocity_motor_rad_s).abs() < 1e-9);
        }
        for a in 0..2 {
            assert!(sch.max_excursion_rad(a).0 <= s.travel_rad);
        }
    }

    /// A plan that would run for hours (a near-zero slowest velocity settled by
    /// distance) is refused before anything is allocated, naming the setting.
    #[test]
    fn endless_map_is_refused() {
        let mut s = Settings::default();
        s.map.min_velocity_motor_rad_s = 1e-9;
        let e = Schedule::map(&s, 2, [50.0, 50.0]).unwrap_err();
        assert_eq!(e.field, "min_velocity_motor_rad_s");
        let mut s = Settings::default();
        s.presliding.relax_s = 1e12;
        let e = Schedule::presliding(&s, 2, [Some(1.0), None]).unwrap_err();
        assert_eq!(e.field, "presliding_relax_s");
    }

    /// A plan that needs more travel than allowed is refused, naming `travel_rad`.
    #[test]
    fn too_much_travel_is_refused() {
        let s = Settings {
            travel_rad: 0.2,
            ..Settings::default()
        };
        let e = Schedule::map(&s, 2, [50.0, 50.0]).unwrap_err();
        assert_eq!(e.field, "travel_rad");
        assert!(e.problem.contains("motor rad/s"), "{}", e.problem);
    }

    /// The pre-sliding schedule drives the tested axis open loop with +A, 0, -A, 0 and
    /// holds the other axis; the position reference never moves.
    #[test]
    fn presliding_schedule() {
        let s = Settings::default();
        let sch = Schedule::presliding(&s, 2, [Some(1.5), Some(0.7)]).unwrap();
        assert_eq!(sch.presliding.len(), 2);
        let p = sch.presliding[1];
        let step = s.presliding.step_s;
        let at = |t: f64| sch.at(t, &mut 0);
        assert_eq!(at(p.release_t0_s + 0.1).open_loop_nm, [None, Some(0.0)]);
        assert_eq!(at(p.steps_t0_s + 0.5 * step).open_loop_nm[1], Some(0.7));
        assert_eq!(at(p.steps_t0_s + 2.5 * step).open_loop_nm[1], Some(-0.7));
        assert_eq!(at(p.steps_t1_s + 0.1).open_loop_nm, [None, None]);
        for k in 0..1000 {
            let c = at(sch.duration_s() * f64::from(k) / 1000.0);
            assert_eq!(c.setpoint.pos_rad, [0.0; 2]);
        }
    }
}
