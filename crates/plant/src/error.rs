//! Errors raised when a plant is built from bad parameters.

use thiserror::Error;

/// A plant or model could not be built: a parameter is out of its valid range.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum PlantError {
    /// A parameter is non-finite or outside its valid range.
    #[error("invalid plant parameter `{field}`: {problem}")]
    InvalidParameter {
        /// Dotted path of the offending field, e.g. `drives[1].friction.sigma0_nm_per_rad`.
        field: String,
        /// What is wrong with it, including the value seen.
        problem: String,
    },
}

impl PlantError {
    /// Shorthand constructor.
    pub(crate) fn invalid(field: impl Into<String>, problem: impl Into<String>) -> Self {
        PlantError::InvalidParameter {
            field: field.into(),
            problem: problem.into(),
        }
    }

    /// The same error with `prefix.` put in front of the field path (used when a
    /// sub-structure is validated as part of a larger one).
    pub(crate) fn within(self, prefix: &str) -> Self {
        match self {
            PlantError::InvalidParameter { field, problem } => PlantError::InvalidParameter {
                field: format!("{prefix}.{field}"),
                problem,
            },
        }
    }
}

/// `Ok` if `value` is finite and `> 0`.
pub(crate) fn check_positive(field: &str, value: f64) -> Result<(), PlantError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(PlantError::invalid(
            field,
            format!("must be finite and > 0, got {value}"),
        ))
    }
}

/// `Ok` if `value` is finite and `>= 0`.
pub(crate) fn check_non_negative(field: &str, value: f64) -> Result<(), PlantError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(PlantError::invalid(
            field,
            format!("must be finite and >= 0, got {value}"),
        ))
    }
}

/// `Ok` if `value` is finite.
pub(crate) fn check_finite(field: &str, value: f64) -> Result<(), PlantError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(PlantError::invalid(
            field,
            format!("must be finite, got {value}"),
        ))
    }
}
