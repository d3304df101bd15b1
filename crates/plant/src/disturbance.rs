//! Deterministic external torque `d(t)` acting at a joint (or the motor load).
//!
//! [`Disturbance`] is the configuration (plain `Copy` data); a plant turns it into a
//! [`DisturbanceSource`] that owns whatever state a term needs (the random generator)
//! and is evaluated without allocation.
//!
//! * Deterministic terms (`Sine`, `Step`) are pure functions of time and are evaluated
//!   at the RK4 stage times, so the integrator sees them as smooth inputs.
//! * `Random` is band-limited noise: unit Gaussian white noise (own splitmix64 PRNG,
//!   Box-Muller) through a first-order low-pass with corner `bandwidth_hz`, discretised
//!   exactly: `x_{k+1} = a x_k + sqrt(1 - a^2) std w_k`, `a = exp(-2 pi f_c dt)`. That
//!   keeps the stationary standard deviation at exactly `std_nm` for any `dt`, and the
//!   process starts in its stationary distribution (no start-up transient). Its value is
//!   HELD over each plant `advance` (one control tick) and updated after it, so a given
//!   seed and tick sequence gives the same torque sequence bit for bit.

use serde::{Deserialize, Serialize};

use crate::error::{PlantError, check_finite, check_non_negative, check_positive};

/// Most terms a [`Disturbance::Sum`] can hold.
pub const MAX_DISTURBANCE_TERMS: usize = 4;

/// One elementary disturbance term (the building block of [`Disturbance::Sum`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DisturbanceTerm {
    /// No torque.
    #[default]
    None,
    /// `A sin(2 pi f t + phase)`.
    Sine {
        /// Amplitude `A`, N m.
        amplitude_nm: f64,
        /// Frequency `f`, Hz.
        frequency_hz: f64,
        /// Phase at `t = 0`, rad.
        phase_rad: f64,
    },
    /// `A` for `t >= start`, else 0.
    Step {
        /// Step height `A`, N m.
        amplitude_nm: f64,
        /// Time of the step, s.
        start_s: f64,
    },
    /// Band-limited Gaussian noise (first-order low-pass of white noise), held per tick.
    Random {
        /// Stationary standard deviation, N m.
        std_nm: f64,
        /// Corner frequency of the first-order filter, Hz.
        bandwidth_hz: f64,
        /// PRNG seed; equal seeds give identical sequences.
        seed: u64,
    },
}

/// External torque acting at a joint, N m. Configuration only; see [`DisturbanceSource`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Disturbance {
    /// No torque.
    #[default]
    None,
    /// `A sin(2 pi f t + phase)` (the paper's motor case: 15 N m at 10 or 80 Hz).
    Sine {
        /// Amplitude `A`, N m.
        amplitude_nm: f64,
        /// Frequency `f`, Hz.
        frequency_hz: f64,
        /// Phase at `t = 0`, rad.
        phase_rad: f64,
    },
    /// `A` for `t >= start`, else 0.
    Step {
        /// Step height `A`, N m.
        amplitude_nm: f64,
        /// Time of the step, s.
        start_s: f64,
    },
    /// Band-limited Gaussian noise (first-order low-pass of white noise), held per tick.
    Random {
        /// Stationary standard deviation, N m.
        std_nm: f64,
        /// Corner frequency of the first-order filter, Hz.
        bandwidth_hz: f64,
        /// PRNG seed; equal seeds give identical sequences.
        seed: u64,
    },
    /// Sum of up to [`MAX_DISTURBANCE_TERMS`] terms (unused slots `None`). In a config
    /// file, give a list of 1 to 4 terms; missing slots are filled with `None`.
    Sum {
        /// The terms.
        #[serde(with = "terms_serde")]
        #[cfg_attr(feature = "schema", schemars(with = "Vec<DisturbanceTerm>"))]
        terms: [DisturbanceTerm; MAX_DISTURBANCE_TERMS],
    },
}

impl Disturbance {
    /// A sine `A sin(2 pi f t)` with zero phase.
    pub fn sine(amplitude_nm: f64, frequency_hz: f64) -> Self {
        Disturbance::Sine {
            amplitude_nm,
            frequency_hz,
            phase_rad: 0.0,
        }
    }

    /// A sum of the given terms; `Err` if there are more than [`MAX_DISTURBANCE_TERMS`].
    pub fn sum(terms: &[DisturbanceTerm]) -> Result<Self, PlantError> {
        if terms.len() > MAX_DISTURBANCE_TERMS {
            return Err(PlantError::invalid(
                "terms",
                format!("at most {MAX_DISTURBANCE_TERMS} terms, got {}", terms.len()),
            ));
        }
        let mut t = [DisturbanceTerm::None; MAX_DISTURBANCE_TERMS];
        t[..terms.len()].copy_from_slice(terms);
        Ok(Disturbance::Sum { terms: t })
    }

    /// The elementary terms (padded with `None`).
    pub fn terms(&self) -> [DisturbanceTerm; MAX_DISTURBANCE_TERMS] {
        let mut t = [DisturbanceTerm::None; MAX_DISTURBANCE_TERMS];
        t[0] = match *self {
            Disturbance::None => DisturbanceTerm::None,
            Disturbance::Sine {
                amplitude_nm,
                frequency_hz,
                phase_rad,
            } => DisturbanceTerm::Sine {
                amplitude_nm,
                frequency_hz,
                phase_rad,
            },
            Disturbance::Step {
                amplitude_nm,
                start_s,
            } => DisturbanceTerm::Step {
                amplitude_nm,
                start_s,
            },
            Disturbance::Random {
                std_nm,
                bandwidth_hz,
                seed,
            } => DisturbanceTerm::Random {
                std_nm,
                bandwidth_hz,
                seed,
            },
            Disturbance::Sum { terms } => return terms,
        };
        t
    }

    /// Check every term; the error names the field.
    pub fn validate(&self) -> Result<(), PlantError> {
        let multi = matches!(self, Disturbance::Sum { .. });
        for (i, term) in self.terms().iter().enumerate() {
            let r = validate_term(term);
            if let Err(e) = r {
                return Err(if multi {
                    e.within(&format!("terms[{i}]"))
                } else {
                    e
                });
            }
        }
        Ok(())
    }
}

fn validate_term(t: &DisturbanceTerm) -> Result<(), PlantError> {
    match *t {
        DisturbanceTerm::None => Ok(()),
        DisturbanceTerm::Sine {
            amplitude_nm,
            frequency_hz,
            phase_rad,
        } => {
            check_finite("amplitude_nm", amplitude_nm)?;
            check_non_negative("frequency_hz", frequency_hz)?;
            check_finite("phase_rad", phase_rad)
        }
        DisturbanceTerm::Step {
            amplitude_nm,
            start_s,
        } => {
            check_finite("amplitude_nm", amplitude_nm)?;
            check_finite("start_s", start_s)
        }
        DisturbanceTerm::Random {
            std_nm,
            bandwidth_hz,
            ..
        } => {
            check_non_negative("std_nm", std_nm)?;
            check_positive("bandwidth_hz", bandwidth_hz)
        }
    }
}

/// splitmix64: a tiny, well-mixed 64-bit generator; enough for test noise and
/// deterministic across platforms.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1]: 53 random bits, never 0 (the log in Box-Muller needs that).
    fn next_open01(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal sample (Box-Muller, one of the pair).
    fn next_gaussian(&mut self) -> f64 {
        let u1 = self.next_open01();
        let u2 = self.next_open01();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// Per-term runtime state.
#[derive(Debug, Clone, Copy, PartialEq)]
enum TermState {
    None,
    Sine {
        a_nm: f64,
        w_rad_s: f64,
        phase_rad: f64,
    },
    Step {
        a_nm: f64,
        start_s: f64,
    },
    Random {
        std_nm: f64,
        corner_rad_s: f64,
        rng: SplitMix64,
        value_nm: f64,
    },
}

/// A disturbance with its runtime state, evaluable at any time without allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisturbanceSource {
    config: Disturbance,
    terms: [TermState; MAX_DISTURBANCE_TERMS],
    /// The rotation `(dt, sin w dt, cos w dt)` of each sine term for the last `dt` a
    /// sampler stepped by ([`DisturbanceSource::sampler_cached`]): the plants step by the
    /// same `dt` every tick, so its `sin_cos` is taken once, not per tick.
    rotation: [(f64, f64, f64); MAX_DISTURBANCE_TERMS],
    /// What the terms add up to, found once at construction: the sampler of a source
    /// with no term, or with one sine alone, skips the per-slot dispatch.
    shape: Shape,
    /// Whether a term is random (only those change in [`DisturbanceSource::end_tick`]).
    has_random: bool,
}

/// The terms of a source, as its sampler takes them.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    /// Every slot `None`: always zero.
    Zero,
    /// One sine in this slot, every other slot `None`.
    OneSine(usize),
    /// Anything else: slot by slot.
    General,
}

impl DisturbanceSource {
    /// Validate `config` and build its runtime state (random terms start in their
    /// stationary distribution).
    pub fn new(config: Disturbance) -> Result<Self, PlantError> {
        config.validate()?;
        let mut terms = [TermState::None; MAX_DISTURBANCE_TERMS];
        for (slot, term) in terms.iter_mut().zip(config.terms()) {
            *slot = match term {
                DisturbanceTerm::None => TermState::None,
                DisturbanceTerm::Sine {
                    amplitude_nm,
                    frequency_hz,
                    phase_rad,
                } => TermState::Sine {
                    a_nm: amplitude_nm,
                    w_rad_s: std::f64::consts::TAU * frequency_hz,
                    phase_rad,
                },
                DisturbanceTerm::Step {
                    amplitude_nm,
                    start_s,
                } => TermState::Step {
                    a_nm: amplitude_nm,
                    start_s,
                },
                DisturbanceTerm::Random {
                    std_nm,
                    bandwidth_hz,
                    seed,
                } => {
                    let mut rng = SplitMix64(seed);
                    let value_nm = std_nm * rng.next_gaussian();
                    TermState::Random {
                        std_nm,
                        corner_rad_s: std::f64::consts::TAU * bandwidth_hz,
                        rng,
                        value_nm,
                    }
                }
            };
        }
        let mut used = (0..MAX_DISTURBANCE_TERMS).filter(|&i| !matches!(terms[i], TermState::None));
        let shape = match (used.next(), used.next()) {
            (None, _) => Shape::Zero,
            (Some(i), None) if matches!(terms[i], TermState::Sine { .. }) => Shape::OneSine(i),
            _ => Shape::General,
        };
        let has_random = terms.iter().any(|t| matches!(t, TermState::Random { .. }));
        Ok(Self {
            config,
            terms,
            rotation: [(f64::NAN, 0.0, 1.0); MAX_DISTURBANCE_TERMS],
            shape,
            has_random,
        })
    }

    /// The configuration this source was built from.
    pub fn config(&self) -> &Disturbance {
        &self.config
    }

    /// True if the configuration has no terms (always zero torque).
    pub fn is_none(&self) -> bool {
        self.terms.iter().all(|t| matches!(t, TermState::None))
    }

    /// Torque at time `t_s`, N m: deterministic terms at `t_s`, random terms at their
    /// held value for the current tick.
    #[inline]
    pub fn torque_nm(&self, t_s: f64) -> f64 {
        let mut d = 0.0;
        for term in &self.terms {
            d += match *term {
                TermState::None => 0.0,
                TermState::Sine {
                    a_nm,
                    w_rad_s,
                    phase_rad,
                } => a_nm * (w_rad_s * t_s + phase_rad).sin(),
                TermState::Step { a_nm, start_s } => {
                    if t_s >= start_s {
                        a_nm
                    } else {
                        0.0
                    }
                }
                TermState::Random { value_nm, .. } => value_nm,
            };
        }
        d
    }

    /// Advance the random terms' held value by one tick of `dt_s` seconds (the plant
    /// calls this after each `advance`). No effect for `dt_s <= 0` or non-finite.
    #[inline]
    pub fn end_tick(&mut self, dt_s: f64) {
        // Inlined into the plant's step: a source without random terms (every bundled
        // one) returns here without a call.
        if self.has_random {
            self.end_tick_random(dt_s);
        }
    }

    /// The body of [`Self::end_tick`] for a source with random terms.
    fn end_tick_random(&mut self, dt_s: f64) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        for term in &mut self.terms {
            if let TermState::Random {
                std_nm,
                corner_rad_s,
                rng,
                value_nm,
            } = term
            {
                let a = (-*corner_rad_s * dt_s).exp();
                let b = (1.0 - a * a).max(0.0).sqrt();
                *value_nm = a * *value_nm + b * *std_nm * rng.next_gaussian();
            }
        }
    }
}

/// Successive samples `d(t0 + k dt)`, `k = 0, 1, 2, ...`, of a [`DisturbanceSource`]
/// within one tick, without a `sin` per sample: each sine term is rotated by the fixed
/// angle `w dt` (angle-addition recurrence, seeded with an exact `sin_cos` at `t0`), so
/// a tick of `n` RK4 sub-steps costs one `sin_cos` per sine term instead of `2n`.
/// The recurrence's rounding grows by ~1e-16 per sample and restarts exactly every tick.
#[derive(Debug, Clone, Copy)]
pub struct DisturbanceSampler(SamplerKind);

/// A sampler by the shape of its source: the same sums, without visiting empty slots
/// (adding the `0.0` of an empty slot to a sum that started at `0.0` never changes it,
/// so every shape gives the bits of the slot-by-slot sum).
#[derive(Debug, Clone, Copy)]
enum SamplerKind {
    Zero,
    OneSine(SineRotation),
    General {
        terms: [SamplerTerm; MAX_DISTURBANCE_TERMS],
        t0_s: f64,
        dt_s: f64,
        k: u32,
    },
}

/// One sine term rotated by a fixed angle per sample.
#[derive(Debug, Clone, Copy)]
struct SineRotation {
    a_nm: f64,
    sin: f64,
    cos: f64,
    rot_sin: f64,
    rot_cos: f64,
}

impl SineRotation {
    /// The sample at the current angle, then rotate by one step.
    #[inline(always)]
    fn next_nm(&mut self) -> f64 {
        let value = self.a_nm * self.sin;
        let (s, c) = (self.sin, self.cos);
        self.sin = s * self.rot_cos + c * self.rot_sin;
        self.cos = c * self.rot_cos - s * self.rot_sin;
        value
    }
}

#[derive(Debug, Clone, Copy)]
enum SamplerTerm {
    Zero,
    Constant(f64),
    Sine(SineRotation),
    Step { a_nm: f64, start_s: f64 },
}

impl DisturbanceSampler {
    /// The sample at `t0 + k dt` for the current `k`, then advance `k`.
    #[inline(always)]
    pub fn next_nm(&mut self) -> f64 {
        let (terms, t0_s, dt_s, k) = match &mut self.0 {
            SamplerKind::Zero => return 0.0,
            // `0.0 + x`, as the slot-by-slot sum starts (it turns a -0.0 into 0.0).
            SamplerKind::OneSine(s) => return 0.0 + s.next_nm(),
            SamplerKind::General {
                terms,
                t0_s,
                dt_s,
                k,
            } => (terms, *t0_s, *dt_s, k),
        };
        let t = t0_s + f64::from(*k) * dt_s;
        *k += 1;
        let mut d = 0.0;
        for term in terms {
            d += match term {
                SamplerTerm::Zero => 0.0,
                SamplerTerm::Constant(v) => *v,
                SamplerTerm::Sine(s) => s.next_nm(),
                SamplerTerm::Step { a_nm, start_s } => {
                    if t >= *start_s {
                        *a_nm
                    } else {
                        0.0
                    }
                }
            };
        }
        d
    }
}

impl DisturbanceSource {
    /// A sampler yielding `d(t0_s + k dt_s)` for `k = 0, 1, 2, ...` (random terms at
    /// their held value). Use it within one tick; build a new one each tick.
    #[inline]
    pub fn sampler(&self, t0_s: f64, dt_s: f64) -> DisturbanceSampler {
        let mut rotation = [(f64::NAN, 0.0, 1.0); MAX_DISTURBANCE_TERMS];
        Self::sampler_with(&self.terms, t0_s, dt_s, &mut rotation, self.shape)
    }

    /// [`DisturbanceSource::sampler`] that keeps each sine term's rotation by `dt_s`
    /// from the last call with the same `dt_s` (the same values, computed once).
    #[inline(always)]
    pub fn sampler_cached(&mut self, t0_s: f64, dt_s: f64) -> DisturbanceSampler {
        Self::sampler_with(&self.terms, t0_s, dt_s, &mut self.rotation, self.shape)
    }

    #[inline(always)]
    fn sampler_with(
        terms_in: &[TermState; MAX_DISTURBANCE_TERMS],
        t0_s: f64,
        dt_s: f64,
        rotation: &mut [(f64, f64, f64); MAX_DISTURBANCE_TERMS],
        shape: Shape,
    ) -> DisturbanceSampler {
        match shape {
            Shape::Zero => return DisturbanceSampler(SamplerKind::Zero),
            Shape::OneSine(i) => {
                if let Some(s) = Self::sine_rotation(&terms_in[i], t0_s, dt_s, &mut rotation[i]) {
                    return DisturbanceSampler(SamplerKind::OneSine(s));
                }
            }
            Shape::General => {}
        }
        let mut terms = [SamplerTerm::Zero; MAX_DISTURBANCE_TERMS];
        for ((out, term), rot) in terms.iter_mut().zip(terms_in).zip(rotation.iter_mut()) {
            *out = match *term {
                TermState::None => SamplerTerm::Zero,
                TermState::Sine { .. } => match Self::sine_rotation(term, t0_s, dt_s, rot) {
                    Some(s) => SamplerTerm::Sine(s),
                    None => SamplerTerm::Zero,
                },
                TermState::Step { a_nm, start_s } => SamplerTerm::Step { a_nm, start_s },
                TermState::Random { value_nm, .. } => SamplerTerm::Constant(value_nm),
            };
        }
        DisturbanceSampler(SamplerKind::General {
            terms,
            t0_s,
            dt_s,
            k: 0,
        })
    }

    /// The rotation state of a sine term at `t0_s`, stepping by `dt_s` (`rot` keeps
    /// `sin_cos(w dt)` for the last `dt`); `None` for a term that is not a sine.
    #[inline(always)]
    fn sine_rotation(
        term: &TermState,
        t0_s: f64,
        dt_s: f64,
        rot: &mut (f64, f64, f64),
    ) -> Option<SineRotation> {
        let TermState::Sine {
            a_nm,
            w_rad_s,
            phase_rad,
        } = *term
        else {
            return None;
        };
        let (sin, cos) = (w_rad_s * t0_s + phase_rad).sin_cos();
        if rot.0 != dt_s {
            let (rs, rc) = (w_rad_s * dt_s).sin_cos();
            *rot = (dt_s, rs, rc);
        }
        Some(SineRotation {
            a_nm,
            sin,
            cos,
            rot_sin: rot.1,
            rot_cos: rot.2,
        })
    }
}

/// Serde for the fixed-size term array: a list of 1..=4 terms, padded with `None`.
mod terms_serde {
    use super::{DisturbanceTerm, MAX_DISTURBANCE_TERMS};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(
        terms: &[DisturbanceTerm; MAX_DISTURBANCE_TERMS],
        s: S,
    ) -> Result<S::Ok, S::Error> {
        let used = terms
            .iter()
            .rposition(|t| *t != DisturbanceTerm::None)
            .map_or(0, |i| i + 1);
        terms[..used].serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(
        d: D,
    ) -> Result<[DisturbanceTerm; MAX_DISTURBANCE_TERMS], D::Error> {
        let v = Vec::<DisturbanceTerm>::deserialize(d)?;
        if v.len() > MAX_DISTURBANCE_TERMS {
            return Err(serde::de::Error::custom(format!(
                "at most {MAX_DISTURBANCE_TERMS} disturbance terms, got {}",
                v.len()
            )));
        }
        let mut t = [DisturbanceTerm::None; MAX_DISTURBANCE_TERMS];
        t[..v.len()].copy_from_slice(&v);
        Ok(t)
    }
}
