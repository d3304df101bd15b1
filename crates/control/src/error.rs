//! Errors of the control crate.

/// A control-law configuration or input problem.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// A configuration field is out of its valid range; names the field.
    #[error("invalid parameter `{field}`: {problem}")]
    InvalidParameter {
        /// Field name, as in the config struct.
        field: &'static str,
        /// What is wrong with it.
        problem: String,
    },
    /// A matrix that must be Hurwitz (all eigenvalues in the open left half-plane) is not.
    #[error("matrix is not Hurwitz: {0}")]
    NotHurwitz(String),
    /// A matrix that must be symmetric positive definite is not.
    #[error("matrix is not symmetric positive definite: {0}")]
    NotPositiveDefinite(String),
    /// A linear system could not be solved (singular).
    #[error("singular system: {0}")]
    Singular(String),
    /// A step received a non-finite input; the state was left unchanged.
    #[error("non-finite input `{0}`")]
    NonFiniteInput(&'static str),
}
