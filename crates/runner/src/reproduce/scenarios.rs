//! The bundled paper scenarios, parsed and ordered.

use crate::bundled;
use crate::config::{CircleExperiment, Config, DisturbanceSection, MotorExperiment};

use super::{CIRCLE_SCHEMES, MOTOR_SCHEMES, ReproduceError};

/// A bundled paper scenario, parsed.
pub(super) struct Scenario {
    pub(super) name: String,
    pub(super) label: String,
    pub(super) cfg: Config,
}

impl Scenario {
    pub(super) fn motor(&self) -> Option<&MotorExperiment> {
        self.cfg.motor.as_ref()
    }
    pub(super) fn circle(&self) -> Option<&CircleExperiment> {
        self.cfg.circle.as_ref()
    }
    pub(super) fn scheme(&self) -> &'static str {
        match (&self.cfg.motor, &self.cfg.circle) {
            (Some(m), _) => m.scheme.as_str(),
            (None, Some(c)) => c.scheme.as_str(),
            (None, None) => "",
        }
    }
}

pub(super) fn sine_hz(d: &DisturbanceSection) -> Option<f64> {
    match d {
        DisturbanceSection::Sine { frequency_hz, .. } => Some(*frequency_hz),
        _ => None,
    }
}

pub(super) fn scheme_rank(list: &[&str], s: &str) -> usize {
    list.iter().position(|x| *x == s).unwrap_or(list.len())
}

/// Every bundled config, parsed, motor first (by disturbance frequency, then scheme),
/// then the circle (by scheme).
pub(super) fn paper_scenarios() -> Result<Vec<Scenario>, ReproduceError> {
    let mut v = Vec::new();
    for (name, _) in bundled::BUNDLED {
        let cfg = match bundled::load(name) {
            Some(Ok(c)) => c,
            Some(Err(e)) => {
                return Err(ReproduceError::Config {
                    name: name.to_string(),
                    source: e,
                });
            }
            None => continue,
        };
        v.push(Scenario {
            name: name.to_string(),
            label: bundled::label(name),
            cfg,
        });
    }
    let key = |s: &Scenario| -> (u8, i64, usize, String) {
        match (s.motor(), s.circle()) {
            (Some(m), _) => (
                0,
                (sine_hz(&m.disturbance).unwrap_or(f64::INFINITY) * 1e3) as i64,
                scheme_rank(&MOTOR_SCHEMES, m.scheme.as_str()),
                s.name.clone(),
            ),
            (None, Some(c)) => (
                1,
                0,
                scheme_rank(&CIRCLE_SCHEMES, c.scheme.as_str()),
                s.name.clone(),
            ),
            (None, None) => (2, 0, 0, s.name.clone()),
        }
    };
    v.sort_by_key(key);
    Ok(v)
}

/// The distinct sine-disturbance frequencies of the motor scenarios, sorted.
pub(super) fn motor_cases(scenarios: &[Scenario]) -> Vec<f64> {
    let mut f: Vec<f64> = scenarios
        .iter()
        .filter_map(|s| s.motor().and_then(|m| sine_hz(&m.disturbance)))
        .collect();
    f.sort_by(f64::total_cmp);
    f.dedup();
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every bundled config is found and ordered motor (by frequency, scheme) then circle.
    #[test]
    fn scenario_order() {
        let s = paper_scenarios().unwrap();
        assert_eq!(s.len(), bundled::BUNDLED.len());
        let first_circle = s.iter().position(|x| x.circle().is_some()).unwrap();
        assert!(s[..first_circle].iter().all(|x| x.motor().is_some()));
        assert_eq!(s[first_circle].scheme(), "pi");
    }
}
