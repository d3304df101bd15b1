//! References for the motor (axis 0): step, ramp, sine, chirp (swept sine), multi-sine,
//! trapezoidal / S-curve position moves, and time-stamped set-point files.
//!
//! Each signal is defined either as a position (relative to the measured start
//! position) or as a velocity, whichever the spec gives; the other quantities follow
//! exactly: the velocity and acceleration of a position signal are its derivatives in
//! closed form, the position of a velocity signal is its integral, in closed form where
//! there is one (steps, ramps, sines without fades, set-point files) and otherwise (chirps,
//! faded windows) from a table of the integral at the sample period prepared at build
//! (4-point Gauss-Legendre per period) plus the integral from the last table entry. So
//! position, velocity and acceleration are consistent whatever the scheme tracks.
//!
//! Windows: a signal starts at `at_s`, lasts `duration_s` (or for ever) and may fade in
//! and out over `fade_s` with the C2 smootherstep `6x^5 - 15x^4 + 10x^3`; outside the
//! window it is `offset`.

use servolab_control::AXES;
use servolab_loop::reference::{RefSample, Reference, ReferenceError, SegmentOrigin};

use crate::poly::{Piecewise, Poly5};
use crate::profile::Profile;

/// What a signal's values are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Position relative to the start, rad.
    Position,
    /// Velocity, rad/s.
    Velocity,
}

/// The oscillating part of a windowed signal.
#[derive(Debug, Clone, PartialEq)]
pub enum Wave {
    /// `A sin(2 pi f tau + phase)`.
    Sine {
        /// Amplitude.
        amplitude: f64,
        /// Frequency, Hz.
        frequency_hz: f64,
        /// Phase at the window start, rad.
        phase_rad: f64,
    },
    /// `A sin(phi(tau))`, the frequency swept from `f0` to `f1` over the window.
    Chirp {
        /// Amplitude.
        amplitude: f64,
        /// Start frequency, Hz.
        start_hz: f64,
        /// End frequency, Hz.
        end_hz: f64,
        /// Exponential (log) sweep rather than linear.
        exponential: bool,
    },
    /// `sum A_k sin(2 pi f_k tau + phase_k)`.
    Multi {
        /// Amplitudes.
        amplitudes: Vec<f64>,
        /// Frequencies, Hz.
        frequencies_hz: Vec<f64>,
        /// Phases, rad.
        phases_rad: Vec<f64>,
    },
}

/// A motor signal.
#[derive(Debug, Clone, PartialEq)]
pub enum Signal {
    /// A step of `amplitude` at `at_s`.
    Step {
        /// Time of the step, s.
        at_s: f64,
        /// Height.
        amplitude: f64,
    },
    /// A ramp of `slope` per second from `at_s` for `duration_s`, then held.
    Ramp {
        /// Start, s.
        at_s: f64,
        /// Slope (rad/s for a position ramp, rad/s^2 for a velocity ramp).
        slope: f64,
        /// Duration, s (`INFINITY`: for ever).
        duration_s: f64,
    },
    /// A windowed wave on an offset.
    Window {
        /// Start, s.
        at_s: f64,
        /// Duration, s (`INFINITY` only without fades and for sines and multi-sines).
        duration_s: f64,
        /// Fade in and out, s.
        fade_s: f64,
        /// Constant added everywhere.
        offset: f64,
        /// The wave.
        wave: Wave,
    },
    /// Interpolated set-points (`Piecewise` in absolute time).
    Table(Piecewise),
}

/// Value, first and second derivative.
type D3 = (f64, f64, f64);

fn smootherstep(x: f64) -> D3 {
    if x <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    if x >= 1.0 {
        return (1.0, 0.0, 0.0);
    }
    let x2 = x * x;
    (
        x2 * x * (10.0 + x * (-15.0 + 6.0 * x)),
        30.0 * x2 * (1.0 - x) * (1.0 - x),
        60.0 * x * (1.0 - x) * (1.0 - 2.0 * x),
    )
}

impl Wave {
    #[inline]
    fn eval(&self, tau: f64, duration_s: f64) -> D3 {
        use std::f64::consts::TAU;
        match self {
            Wave::Sine {
                amplitude: a,
                frequency_hz: f,
                phase_rad: p,
            } => {
                let w = TAU * f;
                let (s, c) = (w * tau + p).sin_cos();
                (a * s, a * w * c, -a * w * w * s)
            }
            Wave::Chirp {
                amplitude: a,
                start_hz: f0,
                end_hz: f1,
                exponential,
            } => {
                let (ph, w, wd) = if *exponential {
                    let lk = (f1 / f0).ln() / duration_s;
                    let g = (lk * tau).exp();
                    (TAU * f0 * (g - 1.0) / lk, TAU * f0 * g, TAU * f0 * g * lk)
                } else {
                    let r = (f1 - f0) / duration_s;
                    (
                        TAU * (f0 * tau + 0.5 * r * tau * tau),
                        TAU * (f0 + r * tau),
                        TAU * r,
                    )
                };
                let (s, c) = ph.sin_cos();
                (a * s, a * c * w, a * (c * wd - s * w * w))
            }
            Wave::Multi {
                amplitudes,
                frequencies_hz,
                phases_rad,
            } => {
                let mut out = (0.0, 0.0, 0.0);
                for k in 0..amplitudes.len() {
                    let (a, w) = (amplitudes[k], TAU * frequencies_hz[k]);
                    let (s, c) = (w * tau + phases_rad[k]).sin_cos();
                    out.0 += a * s;
                    out.1 += a * w * c;
                    out.2 -= a * w * w * s;
                }
                out
            }
        }
    }

    /// `int_0^tau` of the wave, when it has a closed form.
    fn integral(&self, tau: f64) -> Option<f64> {
        use std::f64::consts::TAU;
        let one = |a: f64, f: f64, p: f64| {
            let w = TAU * f;
            a / w * (p.cos() - (w * tau + p).cos())
        };
        match self {
            Wave::Sine {
                amplitude,
                frequency_hz,
                phase_rad,
            } => Some(one(*amplitude, *frequency_hz, *phase_rad)),
            Wave::Multi {
                amplitudes,
                frequencies_hz,
                phases_rad,
            } => Some(
                (0..amplitudes.len())
                    .map(|k| one(amplitudes[k], frequencies_hz[k], phases_rad[k]))
                    .sum(),
            ),
            Wave::Chirp { .. } => None,
        }
    }
}

impl Signal {
    /// Value and derivatives at `t_s`; `hint` is a set-point table's interval.
    #[inline]
    fn eval(&self, t_s: f64, hint: &mut usize) -> D3 {
        match self {
            Signal::Step { at_s, amplitude } => {
                (if t_s >= *at_s { *amplitude } else { 0.0 }, 0.0, 0.0)
            }
            Signal::Ramp {
                at_s,
                slope,
                duration_s,
            } => {
                let tau = t_s - at_s;
                if tau <= 0.0 {
                    (0.0, 0.0, 0.0)
                } else if tau < *duration_s {
                    (slope * tau, *slope, 0.0)
                } else {
                    (slope * duration_s, 0.0, 0.0)
                }
            }
            Signal::Window {
                at_s,
                duration_s,
                fade_s,
                offset,
                wave,
            } => {
                let tau = t_s - at_s;
                if tau < 0.0 || tau >= *duration_s {
                    return (*offset, 0.0, 0.0);
                }
                let (w, wd, wdd) = wave.eval(tau, *duration_s);
                let (e, ed, edd) = if *fade_s > 0.0 {
                    let (a, ad, add) = smootherstep(tau / fade_s);
                    let (b, bd, bdd) = smootherstep((duration_s - tau) / fade_s);
                    let k = 1.0 / fade_s;
                    // E = a(tau) b(D - tau)
                    (
                        a * b,
                        k * (ad * b - a * bd),
                        k * k * (add * b - 2.0 * ad * bd + a * bdd),
                    )
                } else {
                    (1.0, 0.0, 0.0)
                };
                (
                    offset + e * w,
                    ed * w + e * wd,
                    edd * w + 2.0 * ed * wd + e * wdd,
                )
            }
            Signal::Table(p) => {
                let v = p.eval(t_s, hint);
                (v.f, v.d1, v.d2)
            }
        }
    }

    /// End of the signal's changes, s.
    pub fn end_s(&self) -> f64 {
        match self {
            Signal::Step { at_s, .. } => *at_s,
            Signal::Ramp {
                at_s, duration_s, ..
            } => at_s + duration_s,
            Signal::Window {
                at_s, duration_s, ..
            } => at_s + duration_s,
            Signal::Table(p) => p.knots()[p.knots().len() - 1],
        }
    }
}

/// How the position of a velocity signal is integrated.
#[derive(Debug, Clone, PartialEq)]
enum Integral {
    /// A position signal: nothing to integrate.
    None,
    /// In closed form (step, ramp, sines without fades).
    Closed,
    /// A table at step `h` over the window, then Gauss-Legendre from the last entry.
    Table { h: f64, values: Vec<f64> },
    /// The exact integral of a set-point table: its value at each knot.
    Knots(Vec<f64>),
}

const GL4_X: [f64; 4] = [
    0.069_431_844_202_973_7,
    0.330_009_478_207_571_9,
    0.669_990_521_792_428_1,
    0.930_568_155_797_026_3,
];
const GL4_W: [f64; 4] = [
    0.173_927_422_568_726_9,
    0.326_072_577_431_273_1,
    0.326_072_577_431_273_1,
    0.173_927_422_568_726_9,
];

/// Largest integral table (entries): 10^7 (80 MB), a window of 10^4 s at 1 kHz.
pub const MAX_TABLE: usize = 10_000_000;

/// A motor signal as a [`Reference`] on axis 0.
#[derive(Debug, Clone)]
pub struct MotorSignal {
    quantity: Quantity,
    signal: Signal,
    integral: Integral,
    start_pos_rad: f64,
    origins: Vec<SegmentOrigin>,
    hint: usize,
}

impl MotorSignal {
    /// The reference of `signal` in `quantity`, integrated at `period_s` where needed;
    /// `origins` names the segments (one, or one per interval of a set-point table).
    /// `Err` when an integral table would exceed [`MAX_TABLE`] entries.
    pub fn new(
        quantity: Quantity,
        signal: Signal,
        period_s: f64,
        origins: Vec<SegmentOrigin>,
    ) -> Result<Self, String> {
        let integral = match (quantity, &signal) {
            (Quantity::Position, _) => Integral::None,
            (Quantity::Velocity, Signal::Step { .. } | Signal::Ramp { .. }) => Integral::Closed,
            (Quantity::Velocity, Signal::Window { fade_s, wave, .. })
                if *fade_s == 0.0 && wave.integral(0.0).is_some() =>
            {
                Integral::Closed
            }
            (
                Quantity::Velocity,
                Signal::Window {
                    at_s, duration_s, ..
                },
            ) => {
                let n = (duration_s / period_s).ceil();
                if !(n.is_finite() && n < MAX_TABLE as f64) {
                    return Err(format!(
                        "the window of {duration_s} s needs an integral table of {n} entries at the period {period_s} s (at most {MAX_TABLE})"
                    ));
                }
                let n = n as usize;
                let mut values = Vec::with_capacity(n + 1);
                values.push(0.0);
                let mut hint = 0;
                let mut acc = 0.0;
                for k in 0..n {
                    let a = at_s + k as f64 * period_s;
                    for i in 0..4 {
                        acc +=
                            GL4_W[i] * period_s * signal.eval(a + GL4_X[i] * period_s, &mut hint).0;
                    }
                    values.push(acc);
                }
                Integral::Table {
                    h: period_s,
                    values,
                }
            }
            (Quantity::Velocity, Signal::Table(p)) => {
                let mut cum = Vec::with_capacity(p.knots().len());
                cum.push(0.0);
                for (i, poly) in p.pieces().iter().enumerate() {
                    let h = p.knots()[i + 1] - p.knots()[i];
                    cum.push(cum[i] + poly.integral(h));
                }
                Integral::Knots(cum)
            }
        };
        Ok(MotorSignal {
            quantity,
            signal,
            integral,
            start_pos_rad: 0.0,
            origins,
            hint: 0,
        })
    }

    /// `int_0^t` of a velocity signal.
    #[inline]
    fn position_of_velocity(&self, t: f64, hint: &mut usize) -> f64 {
        match (&self.signal, &self.integral) {
            (Signal::Step { at_s, amplitude }, _) => amplitude * (t - at_s).max(0.0),
            (
                Signal::Ramp {
                    at_s,
                    slope,
                    duration_s,
                },
                _,
            ) => {
                let tau = (t - at_s).max(0.0);
                if tau < *duration_s {
                    0.5 * slope * tau * tau
                } else {
                    slope * duration_s * (0.5 * duration_s + (tau - duration_s))
                }
            }
            (
                Signal::Window {
                    at_s,
                    duration_s,
                    offset,
                    wave,
                    ..
                },
                integral,
            ) => {
                let tau = t - at_s;
                let base = offset * t;
                if tau <= 0.0 {
                    return base;
                }
                let inside = tau.min(*duration_s);
                let wave_part = match integral {
                    Integral::Table { h, values } => {
                        let k = ((inside / h) as usize).min(values.len() - 1);
                        let a = k as f64 * h;
                        let rem = inside - a;
                        let mut s = values[k];
                        if rem > 0.0 {
                            for i in 0..4 {
                                let tt = at_s + a + GL4_X[i] * rem;
                                s += GL4_W[i] * rem * self.signal.eval(tt, hint).0;
                            }
                        }
                        // the table integrates offset + wave: take the offset out again
                        s - offset * inside
                    }
                    _ => wave.integral(inside).unwrap_or(0.0),
                };
                base + wave_part
            }
            (Signal::Table(p), Integral::Knots(cum)) => {
                let knots = p.knots();
                let n = knots.len() - 1;
                let first = p.pieces()[0].0[0];
                if t <= knots[0] {
                    return first * t;
                }
                let before = first * knots[0];
                if t >= knots[n] {
                    let mut h = *hint;
                    let end = p.eval(t, &mut h).f;
                    return before + cum[n] + end * (t - knots[n]);
                }
                let i = p.locate(t, *hint);
                *hint = i;
                before + cum[i] + p.pieces()[i].integral(t - knots[i])
            }
            _ => 0.0,
        }
    }
}

impl Reference for MotorSignal {
    fn axes(&self) -> usize {
        1
    }

    fn start(&mut self, measured_pos_rad: &[f64; AXES]) -> Result<(), ReferenceError> {
        self.start_pos_rad = measured_pos_rad[0];
        Ok(())
    }

    fn sample(&mut self, t_s: f64, out: &mut RefSample) -> Result<(), ReferenceError> {
        let t = t_s.max(0.0);
        let mut hint = self.hint;
        let (g, gd, gdd) = self.signal.eval(t, &mut hint);
        let (pos, vel, acc) = match self.quantity {
            Quantity::Position => (self.start_pos_rad + g, gd, gdd),
            Quantity::Velocity => (
                self.start_pos_rad + self.position_of_velocity(t, &mut hint),
                g,
                gd,
            ),
        };
        self.hint = hint;
        out.setpoint.pos_rad = [0.0; AXES];
        out.setpoint.vel_rad_s = [0.0; AXES];
        out.setpoint.acc_rad_s2 = [0.0; AXES];
        out.setpoint.pos_rad[0] = pos;
        out.setpoint.vel_rad_s[0] = vel;
        out.setpoint.acc_rad_s2[0] = acc;
        out.tool_m = [f64::NAN; 2];
        out.segment = match &self.signal {
            Signal::Table(_) => hint as u32,
            _ => 0,
        };
        if pos.is_finite() && vel.is_finite() && acc.is_finite() {
            Ok(())
        } else {
            Err(ReferenceError::NonFinite { t_s })
        }
    }

    fn motion_end_s(&self) -> f64 {
        self.signal.end_s()
    }

    fn segments(&self) -> u32 {
        self.origins.len().max(1) as u32
    }

    fn segment_origin(&self, segment: u32) -> Option<SegmentOrigin> {
        self.origins.get(segment as usize).cloned()
    }
}

/// Position moves of the motor: to each target (relative to the start position) in
/// turn with a profile, resting `dwell_s` between moves.
#[derive(Debug, Clone)]
pub struct MotorMoves {
    moves: Vec<(f64, f64, f64, Profile)>,
    start_pos_rad: f64,
    origins: Vec<SegmentOrigin>,
    hint: usize,
}

impl MotorMoves {
    /// Moves with the planned `profiles` (one per target, from the previous target) to
    /// `targets_rad`, with `dwell_s` between.
    pub fn new(
        targets_rad: &[f64],
        profiles: Vec<Profile>,
        dwell_s: f64,
        origins: Vec<SegmentOrigin>,
    ) -> Self {
        let mut moves = Vec::with_capacity(profiles.len());
        let mut t0 = 0.0;
        let mut from = 0.0;
        for (p, &to) in profiles.into_iter().zip(targets_rad) {
            moves.push((t0, from, to, p));
            t0 += p.duration_s() + dwell_s.max(0.0);
            from = to;
        }
        MotorMoves {
            moves,
            start_pos_rad: 0.0,
            origins,
            hint: 0,
        }
    }
}

impl Reference for MotorMoves {
    fn axes(&self) -> usize {
        1
    }

    fn start(&mut self, measured_pos_rad: &[f64; AXES]) -> Result<(), ReferenceError> {
        self.start_pos_rad = measured_pos_rad[0];
        Ok(())
    }

    fn sample(&mut self, t_s: f64, out: &mut RefSample) -> Result<(), ReferenceError> {
        let n = self.moves.len();
        let mut k = self.hint.min(n.saturating_sub(1));
        while k + 1 < n && t_s >= self.moves[k + 1].0 {
            k += 1;
        }
        while k > 0 && t_s < self.moves[k].0 {
            k -= 1;
        }
        self.hint = k;
        let (t0, from, to, p) = self.moves[k];
        let q = if t_s >= t0 + p.duration_s() {
            crate::profile::ProfilePoint {
                pos: to - from,
                ..Default::default()
            }
        } else {
            p.eval(t_s - t0)
        };
        let pos = if q.vel == 0.0 && q.acc == 0.0 && t_s >= t0 + p.duration_s() {
            to
        } else {
            from + q.pos
        };
        out.setpoint.pos_rad = [0.0; AXES];
        out.setpoint.vel_rad_s = [0.0; AXES];
        out.setpoint.acc_rad_s2 = [0.0; AXES];
        out.setpoint.pos_rad[0] = self.start_pos_rad + pos;
        out.setpoint.vel_rad_s[0] = q.vel;
        out.setpoint.acc_rad_s2[0] = q.acc;
        out.tool_m = [f64::NAN; 2];
        out.segment = k as u32;
        Ok(())
    }

    fn motion_end_s(&self) -> f64 {
        self.moves
            .last()
            .map_or(0.0, |(t0, _, _, p)| t0 + p.duration_s())
    }

    fn segments(&self) -> u32 {
        self.moves.len().max(1) as u32
    }

    fn segment_origin(&self, segment: u32) -> Option<SegmentOrigin> {
        self.origins.get(segment as usize).cloned()
    }
}

/// Schroeder phases for `n` components (a low crest factor): `-pi k (k - 1) / n`.
pub fn schroeder_phases(n: usize) -> Vec<f64> {
    (1..=n)
        .map(|k| -std::f64::consts::PI * (k * (k - 1)) as f64 / n as f64)
        .collect()
}

/// A set-point table of `values` at `times_s`: held, linear, or a clamped cubic.
pub fn setpoint_table(
    times_s: &[f64],
    values: &[f64],
    interpolation: Interpolation,
) -> Option<Piecewise> {
    let n = times_s.len();
    if n == 1 {
        // one set-point: held from the start
        let p = Piecewise::new(
            vec![times_s[0], times_s[0] + 1.0],
            vec![Poly5::constant(values[0])],
        );
        return Some(p.with_end_value(values[0]));
    }
    let pieces: Vec<Poly5> = match interpolation {
        Interpolation::Hold => values[..n - 1]
            .iter()
            .map(|&v| Poly5::constant(v))
            .collect(),
        Interpolation::Linear => (0..n - 1)
            .map(|i| {
                let s = (values[i + 1] - values[i]) / (times_s[i + 1] - times_s[i]);
                Poly5([values[i], s, 0.0, 0.0, 0.0, 0.0])
            })
            .collect(),
        Interpolation::Cubic => {
            return crate::spline::interpolate(
                crate::spline::SplineOrder::Cubic,
                times_s,
                values,
                (0.0, 0.0),
                (0.0, 0.0),
            );
        }
    };
    Some(Piecewise::new(times_s.to_vec(), pieces).with_end_value(values[n - 1]))
}

/// How set-points of a file are joined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum Interpolation {
    /// Each set-point held until the next (steps).
    #[default]
    Hold,
    /// Straight lines between set-points.
    Linear,
    /// A clamped cubic spline (zero slope at both ends): continuous acceleration.
    Cubic,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(r: &mut dyn Reference, t: f64) -> (f64, f64, f64) {
        let mut o = RefSample::default();
        r.sample(t, &mut o).unwrap();
        (
            o.setpoint.pos_rad[0],
            o.setpoint.vel_rad_s[0],
            o.setpoint.acc_rad_s2[0],
        )
    }

    /// For every signal, in both quantities: velocity is the derivative of position and
    /// acceleration the derivative of velocity (central differences, away from steps),
    /// and positions start at the measured start position.
    #[test]
    fn quantities_consistent() {
        let signals = vec![
            Signal::Ramp {
                at_s: 0.1,
                slope: 3.0,
                duration_s: 0.5,
            },
            Signal::Window {
                at_s: 0.05,
                duration_s: f64::INFINITY,
                fade_s: 0.0,
                offset: 1.0,
                wave: Wave::Sine {
                    amplitude: 2.0,
                    frequency_hz: 3.0,
                    phase_rad: 0.3,
                },
            },
            Signal::Window {
                at_s: 0.1,
                duration_s: 1.5,
                fade_s: 0.2,
                offset: 0.5,
                wave: Wave::Chirp {
                    amplitude: 2.0,
                    start_hz: 1.0,
                    end_hz: 20.0,
                    exponential: false,
                },
            },
            Signal::Window {
                at_s: 0.0,
                duration_s: 1.5,
                fade_s: 0.1,
                offset: 0.0,
                wave: Wave::Chirp {
                    amplitude: 1.0,
                    start_hz: 0.5,
                    end_hz: 30.0,
                    exponential: true,
                },
            },
            Signal::Window {
                at_s: 0.0,
                duration_s: 2.0,
                fade_s: 0.0,
                offset: 0.0,
                wave: Wave::Multi {
                    amplitudes: vec![1.0, 0.5, 0.25],
                    frequencies_hz: vec![1.0, 2.0, 5.0],
                    phases_rad: schroeder_phases(3),
                },
            },
            Signal::Table(
                setpoint_table(
                    &[0.0, 0.4, 0.9, 1.3],
                    &[0.0, 2.0, -1.0, 0.5],
                    Interpolation::Cubic,
                )
                .unwrap(),
            ),
        ];
        for sig in signals {
            for q in [Quantity::Position, Quantity::Velocity] {
                let mut r = MotorSignal::new(q, sig.clone(), 1e-3, vec![]).unwrap();
                r.start(&[0.7, 0.0]).unwrap();
                let h = 1e-6;
                for k in 0..180 {
                    let t = 0.0037 + k as f64 * 0.01;
                    let (p0, v0, _) = sample(&mut r, t - h);
                    let (p1, v1, _) = sample(&mut r, t + h);
                    let (_, v, a) = sample(&mut r, t);
                    let sc = 1.0 + v.abs() + a.abs() * 1e-3;
                    assert!(
                        ((p1 - p0) / (2.0 * h) - v).abs() < 1e-5 * sc,
                        "{sig:?} {q:?} v at {t}"
                    );
                    assert!(
                        ((v1 - v0) / (2.0 * h) - a).abs() < 1e-3 * (1.0 + a.abs()),
                        "{sig:?} {q:?} a at {t}"
                    );
                }
                assert_eq!(
                    sample(&mut r, 0.0).0 - 0.7,
                    if q == Quantity::Position {
                        sig.eval(0.0, &mut 0).0
                    } else {
                        0.0
                    }
                );
            }
        }
    }

    /// The integral table of a velocity chirp agrees with a fine trapezoidal sum of the
    /// velocity to 1e-9 rad after the whole window.
    #[test]
    fn chirp_integral_accurate() {
        let sig = Signal::Window {
            at_s: 0.0,
            duration_s: 2.0,
            fade_s: 0.25,
            offset: 0.3,
            wave: Wave::Chirp {
                amplitude: 5.0,
                start_hz: 1.0,
                end_hz: 50.0,
                exponential: false,
            },
        };
        let mut r = MotorSignal::new(Quantity::Velocity, sig.clone(), 1e-3, vec![]).unwrap();
        let n = 2_000_000;
        let h = 2.5 / n as f64;
        let mut sum = 0.0;
        let mut hint = 0;
        for k in 0..n {
            let a = sig.eval(k as f64 * h, &mut hint).0;
            let b = sig.eval((k + 1) as f64 * h, &mut hint).0;
            sum += 0.5 * (a + b) * h;
        }
        let (p, _, _) = sample(&mut r, 2.5);
        assert!((p - sum).abs() < 1e-9, "{p} vs {sum}");
    }

    /// The step and the held set-points: a velocity step gives a ramp in position, a
    /// hold table steps at its time stamps and holds the last value.
    #[test]
    fn steps_and_holds() {
        let mut r = MotorSignal::new(
            Quantity::Velocity,
            Signal::Step {
                at_s: 0.2,
                amplitude: 10.0,
            },
            1e-3,
            vec![],
        )
        .unwrap();
        assert_eq!(sample(&mut r, 0.1), (0.0, 0.0, 0.0));
        assert!((sample(&mut r, 0.5).0 - 3.0).abs() < 1e-12);
        let tab = setpoint_table(&[0.0, 1.0, 2.0], &[1.0, 3.0, 0.0], Interpolation::Hold).unwrap();
        let mut r = MotorSignal::new(
            Quantity::Velocity,
            Signal::Table(tab),
            1e-3,
            vec![SegmentOrigin::default(); 2],
        )
        .unwrap();
        assert_eq!(sample(&mut r, 0.5).1, 1.0);
        assert_eq!(sample(&mut r, 1.5).1, 3.0);
        assert_eq!(sample(&mut r, 2.5).1, 0.0);
        assert!((sample(&mut r, 2.5).0 - 4.0).abs() < 1e-12);
    }

    /// Position moves end exactly at each target (relative to the start) and rest there.
    #[test]
    fn moves_end_exactly() {
        use crate::profile::{ProfileLimits, ProfileShape};
        let lim = ProfileLimits {
            velocity_per_s: 10.0,
            acceleration_per_s2: 100.0,
            jerk_per_s3: 5000.0,
        };
        let targets = [1.0, -0.5, 2.0];
        let mut from = 0.0;
        let profiles: Vec<Profile> = targets
            .iter()
            .map(|&t| {
                let p = Profile::plan(t - from, ProfileShape::SCurve, lim).unwrap();
                from = t;
                p
            })
            .collect();
        let mut r = MotorMoves::new(&targets, profiles.clone(), 0.05, vec![]);
        r.start(&[3.0, 0.0]).unwrap();
        let mut t = 0.0;
        for (k, p) in profiles.iter().enumerate() {
            t += p.duration_s();
            let (pos, vel, _) = sample(&mut r, t);
            assert_eq!((pos, vel), (3.0 + targets[k], 0.0));
            t += 0.05;
        }
    }
}
