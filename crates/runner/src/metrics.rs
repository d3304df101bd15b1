//! The metrics of `summary.json`: the loop's online error statistics
//! ([`servolab_loop::metrics::ErrorStats`]) as contour (AIAE, RMS, MAX) and velocity
//! (RMS, MAX) figures.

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

/// Contour-error metrics, micrometres.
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
