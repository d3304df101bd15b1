//! A fixed-length delay line of joint torques, for models that must see a command
//! path's known latency (the observer's nominal model on a card with transport delay).

use crate::servo::AXES;

/// Most ticks of delay a [`DelayLine`] holds.
pub const MAX_DELAY_TICKS: usize = 16;

/// A fixed-length delay line of joint torques (no allocation): `push(u_k)` returns
/// `u_{k-d}`, zero before the first `d` pushes (the plant got no torque before start).
#[derive(Debug, Clone, Copy)]
pub struct DelayLine {
    buf: [[f64; AXES]; MAX_DELAY_TICKS + 1],
    delay: usize,
    head: usize,
}

impl DelayLine {
    /// A line of `delay_ticks` (clamped to [`MAX_DELAY_TICKS`]).
    pub fn new(delay_ticks: usize) -> Self {
        DelayLine {
            buf: [[0.0; AXES]; MAX_DELAY_TICKS + 1],
            delay: delay_ticks.min(MAX_DELAY_TICKS),
            head: 0,
        }
    }

    /// The delay, ticks.
    pub fn delay_ticks(&self) -> usize {
        self.delay
    }

    /// Forget the history (all zero).
    pub fn reset(&mut self) {
        *self = DelayLine::new(self.delay);
    }

    /// What [`DelayLine::push`] of `x` would return, without pushing (so that a caller
    /// can commit the push only once its step succeeded, without copying the line).
    #[inline]
    pub fn peek_push(&self, x: [f64; AXES]) -> [f64; AXES] {
        if self.delay == 0 {
            x
        } else {
            let n = self.buf.len();
            self.buf[(self.head + n - self.delay) % n]
        }
    }

    /// Store `x` and return the value pushed `delay` ticks ago.
    pub fn push(&mut self, x: [f64; AXES]) -> [f64; AXES] {
        let n = self.buf.len();
        self.buf[self.head] = x;
        let out = self.buf[(self.head + n - self.delay) % n];
        self.head = (self.head + 1) % n;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `push(u_k)` returns `u_{k-d}`: zero for the first `d` ticks (no torque before the
    /// start), then the input exactly `d` ticks late; `d = 0` passes the input through.
    #[test]
    fn delay_line_delays_by_exactly_d_ticks() {
        for d in [0usize, 1, 2, 5, MAX_DELAY_TICKS] {
            let mut line = DelayLine::new(d);
            for k in 0..40usize {
                let x = [k as f64 + 1.0, -(k as f64) - 1.0];
                let peeked = line.peek_push(x);
                let y = line.push(x);
                assert_eq!(peeked, y, "peek_push foresees push: d={d} k={k}");
                if k < d {
                    assert_eq!(y, [0.0, 0.0], "d={d} k={k}");
                } else {
                    assert_eq!(y, [(k - d) as f64 + 1.0, -((k - d) as f64) - 1.0]);
                }
            }
            line.reset();
            assert_eq!(
                line.push([7.0, 7.0]),
                if d == 0 { [7.0, 7.0] } else { [0.0; 2] }
            );
        }
        assert_eq!(
            DelayLine::new(1000).delay_ticks(),
            MAX_DELAY_TICKS,
            "clamped"
        );
    }
}
