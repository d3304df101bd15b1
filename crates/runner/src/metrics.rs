//! The metrics of `summary.json`: the loop's online error statistics
//! ([`servolab_loop::metrics::ErrorStats`]) as AIAE / RMS / MAX figures (contour error,
//! lag, following error, per segment) and velocity (RMS, MAX) figures. An empty window
//! is `None` (`null` in the JSON), never zeros that would read as a perfect result.

use serde::Serialize;
use servolab_loop::metrics::ErrorStats;

/// `{rms, aiae, max}` of `s` scaled by `scale` (e.g. 1e6 for metres to micrometres);
/// `None` for an empty window (never zeros that would read as a perfect result).
pub fn contour(s: &ErrorStats, scale: f64) -> Option<ContourMetrics> {
    Some(ContourMetrics {
        rms: s.rms()? * scale,
        aiae: s.mean_abs()? * scale,
        max: s.max_abs()? * scale,
    })
}

/// `{rms, max}` of `s`; `None` for an empty window.
pub fn rms_max(s: &ErrorStats) -> Option<RmsMax> {
    Some(RmsMax {
        rms: s.rms()?,
        max: s.max_abs()?,
    })
}

/// `{rms, aiae, max}` of `s` scaled by `scale`; `None` for an empty window (the same
/// as [`contour`], for any error).
pub fn aiae_rms_max(s: &ErrorStats, scale: f64) -> Option<ErrorMetrics> {
    contour(s, scale)
}

/// AIAE, RMS and MAX of an error (the contour error in micrometres, the lag, the
/// following error in rad, ...).
pub type ErrorMetrics = ContourMetrics;

/// AIAE, RMS and MAX of an error: contour-error metrics in micrometres, and the same
/// figures of the other errors ([`ErrorMetrics`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct ContourMetrics {
    /// Root mean square.
    pub rms: f64,
    /// Average of the integral of the absolute error (time-mean of |e|).
    pub aiae: f64,
    /// Maximum.
    pub max: f64,
}

/// RMS and maximum of an error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct RmsMax {
    /// Root mean square.
    pub rms: f64,
    /// Maximum of the absolute value.
    pub max: f64,
}
