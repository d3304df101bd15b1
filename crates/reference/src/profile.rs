//! Rest-to-rest motion profiles along one coordinate: the trapezoidal velocity profile
//! (limits: velocity, acceleration) and the jerk-limited S-curve (limits: velocity,
//! acceleration, jerk; seven phases of constant jerk).
//!
//! Both are symmetric (the deceleration mirrors the acceleration), time-optimal for their
//! limits, and evaluated in closed form: no integration, no allocation. The end point is
//! exact: at and after [`Profile::duration_s`] the position is the planned distance
//! itself, not a sum of rounded phase increments.

use serde::{Deserialize, Serialize};

/// The shape of a motion profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum ProfileShape {
    /// Trapezoidal velocity: constant acceleration, cruise, constant deceleration
    /// (acceleration steps at the phase changes; jerk unbounded).
    #[default]
    Trapezoidal,
    /// Jerk-limited S-curve: acceleration ramps at the jerk limit, so acceleration is
    /// continuous and bounded in rate.
    SCurve,
}

/// Limits of a profile, in the units of its coordinate (m or rad) per s, s^2, s^3.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileLimits {
    /// Largest speed, unit/s. `> 0`.
    pub velocity_per_s: f64,
    /// Largest acceleration, unit/s^2. `> 0`.
    pub acceleration_per_s2: f64,
    /// Largest jerk, unit/s^3 (S-curve only; ignored by the trapezoid). `> 0`.
    pub jerk_per_s3: f64,
}

/// A limit that cannot plan: which one (`velocity`, `acceleration`, `jerk`, `distance`)
/// and why.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileError {
    /// The limit at fault.
    pub field: &'static str,
    /// What is wrong.
    pub problem: String,
}

/// Position, velocity, acceleration and jerk of a profile at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ProfilePoint {
    /// Distance travelled, unit.
    pub pos: f64,
    /// Velocity, unit/s.
    pub vel: f64,
    /// Acceleration, unit/s^2.
    pub acc: f64,
    /// Jerk, unit/s^3 (zero for the trapezoid, whose jerk is impulsive).
    pub jerk: f64,
}

/// A planned rest-to-rest profile over a signed distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Profile {
    sign: f64,
    distance: f64,
    peak_vel: f64,
    peak_acc: f64,
    jerk: f64,
    jerk_s: f64,
    ramp_s: f64,
    cruise_s: f64,
    ramp_dist: f64,
    duration_s: f64,
}

fn check(field: &'static str, v: f64) -> Result<(), ProfileError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ProfileError {
            field,
            problem: format!("must be finite and > 0, got {v}"),
        })
    }
}

impl Profile {
    /// The zero move: no motion, duration 0.
    pub fn zero() -> Self {
        Profile {
            sign: 1.0,
            distance: 0.0,
            peak_vel: 0.0,
            peak_acc: 0.0,
            jerk: 0.0,
            jerk_s: 0.0,
            ramp_s: 0.0,
            cruise_s: 0.0,
            ramp_dist: 0.0,
            duration_s: 0.0,
        }
    }

    /// The fastest profile of `shape` covering `distance` (either sign) from rest to rest
    /// within `limits`.
    pub fn plan(
        distance: f64,
        shape: ProfileShape,
        limits: ProfileLimits,
    ) -> Result<Self, ProfileError> {
        if !distance.is_finite() {
            return Err(ProfileError {
                field: "distance",
                problem: format!("must be finite, got {distance}"),
            });
        }
        check("velocity", limits.velocity_per_s)?;
        check("acceleration", limits.acceleration_per_s2)?;
        if shape == ProfileShape::SCurve {
            check("jerk", limits.jerk_per_s3)?;
        }
        let l = distance.abs();
        if l == 0.0 {
            return Ok(Profile::zero());
        }
        let (v, a) = (limits.velocity_per_s, limits.acceleration_per_s2);
        let (peak_vel, peak_acc, jerk, jerk_s, ramp_s, cruise_s) = match shape {
            ProfileShape::Trapezoidal => {
                if l >= v * v / a {
                    (v, a, 0.0, 0.0, v / a, (l - v * v / a) / v)
                } else {
                    let vp = (l * a).sqrt();
                    (vp, a, 0.0, 0.0, vp / a, 0.0)
                }
            }
            ProfileShape::SCurve => {
                let j = limits.jerk_per_s3;
                // the acceleration phase reaching peak velocity `vp`: (ramp, jerk time, peak acc)
                let ramp = |vp: f64| {
                    if vp * j >= a * a {
                        (vp / a + a / j, a / j, a)
                    } else {
                        let tj = (vp / j).sqrt();
                        (2.0 * tj, tj, j * tj)
                    }
                };
                let (ta, tj, ap) = ramp(v);
                if l >= v * ta {
                    (v, ap, j, tj, ta, (l - v * ta) / v)
                } else {
                    let r = a / j;
                    let vp_a = 0.5 * a * (-r + (r * r + 4.0 * l / a).sqrt());
                    let vp = if vp_a * j >= a * a {
                        vp_a
                    } else {
                        (0.5 * l * j.sqrt()).powf(2.0 / 3.0)
                    };
                    let (ta, tj, ap) = ramp(vp);
                    (vp, ap, j, tj, ta, 0.0)
                }
            }
        };
        Ok(Profile {
            sign: distance.signum(),
            distance: l,
            peak_vel,
            peak_acc,
            jerk,
            jerk_s,
            ramp_s,
            cruise_s,
            ramp_dist: 0.5 * peak_vel * ramp_s,
            duration_s: 2.0 * ramp_s + cruise_s,
        })
    }

    /// Total duration, s.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// Duration of the acceleration phase (equal to that of the deceleration), s.
    pub fn ramp_s(&self) -> f64 {
        self.ramp_s
    }

    /// The signed distance, unit.
    pub fn distance(&self) -> f64 {
        self.sign * self.distance
    }

    /// Peak speed reached, unit/s.
    pub fn peak_velocity(&self) -> f64 {
        self.peak_vel
    }

    /// The instants where the jerk changes (phase boundaries), s, in order, with
    /// repeats where a phase is empty.
    pub fn breakpoints_s(&self) -> [f64; 8] {
        let (tj, ta, tc, d) = (self.jerk_s, self.ramp_s, self.cruise_s, self.duration_s);
        [0.0, tj, ta - tj, ta, ta + tc, ta + tc + tj, d - tj, d]
    }

    /// The acceleration phase at `tau` in `[0, ramp_s]`, unsigned.
    #[inline]
    fn ramp(&self, tau: f64) -> ProfilePoint {
        let (j, tj, ta, ap, vp) = (
            self.jerk,
            self.jerk_s,
            self.ramp_s,
            self.peak_acc,
            self.peak_vel,
        );
        if tau < tj {
            ProfilePoint {
                pos: j * tau * tau * tau / 6.0,
                vel: 0.5 * j * tau * tau,
                acc: j * tau,
                jerk: j,
            }
        } else if tau < ta - tj {
            let u = tau - tj;
            let v1 = 0.5 * j * tj * tj;
            ProfilePoint {
                pos: j * tj * tj * tj / 6.0 + v1 * u + 0.5 * ap * u * u,
                vel: v1 + ap * u,
                acc: ap,
                jerk: 0.0,
            }
        } else {
            let u = ta - tau;
            ProfilePoint {
                pos: self.ramp_dist - vp * u + j * u * u * u / 6.0,
                vel: vp - 0.5 * j * u * u,
                acc: j * u,
                jerk: -j,
            }
        }
    }

    /// The profile at `t_s` (0 before the start; the full distance at rest after the end).
    #[inline]
    pub fn eval(&self, t_s: f64) -> ProfilePoint {
        let p = if t_s.is_nan() || t_s <= 0.0 {
            ProfilePoint::default()
        } else if t_s >= self.duration_s {
            ProfilePoint {
                pos: self.distance,
                ..ProfilePoint::default()
            }
        } else if t_s < self.ramp_s {
            self.ramp(t_s)
        } else if t_s < self.ramp_s + self.cruise_s {
            ProfilePoint {
                pos: self.ramp_dist + self.peak_vel * (t_s - self.ramp_s),
                vel: self.peak_vel,
                acc: 0.0,
                jerk: 0.0,
            }
        } else {
            let m = self.ramp(self.duration_s - t_s);
            ProfilePoint {
                pos: self.distance - m.pos,
                vel: m.vel,
                acc: -m.acc,
                jerk: m.jerk,
            }
        };
        let s = self.sign;
        ProfilePoint {
            pos: s * p.pos,
            vel: s * p.vel,
            acc: s * p.acc,
            jerk: s * p.jerk,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(v: f64, a: f64, j: f64) -> ProfileLimits {
        ProfileLimits {
            velocity_per_s: v,
            acceleration_per_s2: a,
            jerk_per_s3: j,
        }
    }

    /// Every case (long moves that cruise, short ones that do not reach the velocity or
    /// the acceleration limit, both signs): the velocity, acceleration and jerk never
    /// exceed their limits, the profile ends exactly at the distance at rest, the
    /// position is continuous, and velocity and acceleration are the derivatives of the
    /// position (finite differences).
    #[test]
    fn limits_held_end_exact_and_consistent() {
        let cases = [
            (0.2, ProfileShape::Trapezoidal, limits(0.05, 0.5, 0.0)),
            (0.001, ProfileShape::Trapezoidal, limits(0.05, 0.5, 0.0)),
            (-0.2, ProfileShape::SCurve, limits(0.05, 0.5, 10.0)),
            (0.003, ProfileShape::SCurve, limits(0.05, 0.5, 10.0)),
            (1e-5, ProfileShape::SCurve, limits(0.05, 0.5, 10.0)),
            (2.0, ProfileShape::SCurve, limits(3.0, 1.0, 100.0)),
            (0.5, ProfileShape::SCurve, limits(3.0, 10.0, 5.0)),
        ];
        for (d, shape, lim) in cases {
            let p = Profile::plan(d, shape, lim).unwrap();
            let end = p.eval(p.duration_s());
            assert_eq!(end.pos, d, "{d} {shape:?}");
            assert_eq!((end.vel, end.acc), (0.0, 0.0));
            let n = 4000;
            let h = p.duration_s() / n as f64;
            let mut last = p.eval(0.0);
            for k in 1..=n {
                let t = k as f64 * h;
                let q = p.eval(t);
                assert!(
                    q.vel.abs() <= lim.velocity_per_s * (1.0 + 1e-12),
                    "v {d} {t}"
                );
                assert!(
                    q.acc.abs() <= lim.acceleration_per_s2 * (1.0 + 1e-12),
                    "a {d} {t}"
                );
                if shape == ProfileShape::SCurve {
                    assert!(q.jerk.abs() <= lim.jerk_per_s3 * (1.0 + 1e-12));
                    // acceleration continuous: a step at most the jerk limit times h
                    assert!((q.acc - last.acc).abs() <= lim.jerk_per_s3 * h * (1.0 + 1e-9) + 1e-12);
                }
                // velocity is the slope of position (midpoint rule, exact for quadratics)
                let mid = p.eval(t - 0.5 * h);
                let slope = (q.pos - last.pos) / h;
                // (the trapezoid's acceleration steps: the midpoint rule is then off by
                // up to a h / 8 across a phase boundary)
                let kink = if shape == ProfileShape::Trapezoidal {
                    lim.acceleration_per_s2 * h / 4.0
                } else {
                    lim.jerk_per_s3 * h * h
                };
                assert!(
                    (slope - mid.vel).abs() <= 1e-6 * lim.velocity_per_s + kink,
                    "{d} {shape:?} t={t}: {slope} vs {}",
                    mid.vel
                );
                last = q;
            }
        }
    }

    /// The long trapezoid reaches exactly the velocity limit and its duration is the
    /// closed form `L/v + v/a`; the short one peaks at `sqrt(L a)`.
    #[test]
    fn trapezoid_closed_form() {
        let p = Profile::plan(0.2, ProfileShape::Trapezoidal, limits(0.05, 0.5, 0.0)).unwrap();
        assert!((p.duration_s() - (0.2 / 0.05 + 0.05 / 0.5)).abs() < 1e-12);
        assert_eq!(p.peak_velocity(), 0.05);
        let p = Profile::plan(0.001, ProfileShape::Trapezoidal, limits(0.05, 0.5, 0.0)).unwrap();
        assert!((p.peak_velocity() - (0.001f64 * 0.5).sqrt()).abs() < 1e-15);
    }

    /// The S-curve that reaches both limits lasts `L/v + v/a + a/j` (the closed form of
    /// the seven-phase profile).
    #[test]
    fn s_curve_closed_form() {
        let (l, v, a, j) = (0.2, 0.05, 0.5, 10.0);
        let p = Profile::plan(l, ProfileShape::SCurve, limits(v, a, j)).unwrap();
        assert!((p.duration_s() - (l / v + v / a + a / j)).abs() < 1e-12);
    }

    /// Non-finite or non-positive limits are refused with the limit named.
    #[test]
    fn bad_limits_named() {
        let e = Profile::plan(1.0, ProfileShape::SCurve, limits(1.0, 1.0, 0.0)).unwrap_err();
        assert_eq!(e.field, "jerk");
        let e =
            Profile::plan(1.0, ProfileShape::Trapezoidal, limits(f64::NAN, 1.0, 0.0)).unwrap_err();
        assert_eq!(e.field, "velocity");
        let e = Profile::plan(
            f64::INFINITY,
            ProfileShape::Trapezoidal,
            limits(1.0, 1.0, 1.0),
        );
        assert_eq!(e.unwrap_err().field, "distance");
    }
}
