//! The identification's own servo controller and recording sink.
//!
//! [`IdentController`] follows the [`Schedule`]: a joint in closed loop is driven by a
//! position/velocity cascade (`servolab_control::cascade`, the same industrial loop the
//! experiments use, tuned stiffer or softer by [`crate::LoopGains`]) plus the nominal
//! rigid-body feed-forward `M(q) q''_ref + C(q, q'_ref) q'_ref`, which takes the
//! inertial and coupling torques of the ramps off the loops (and the centrifugal torque
//! a moving joint puts on the held one); a joint in open loop gets the schedule's
//! torque, nothing else. It sees encoder positions only, like any controller.
//!
//! [`Recorder`] keeps, per tick, the unwrapped counts and the torque the drive really
//! applies (the DAC's quantised output), into a buffer sized before the run, so the
//! tick allocates nothing.

use std::sync::Arc;

use servolab_control::cascade::{Cascade, CascadeConfig};
use servolab_control::filter::VelocityEstimator;
use servolab_control::{AXES, ControlError, ControlOutput, Measurement, ServoController, Setpoint};
use servolab_hal::DacSpec;
use servolab_loop::sink::{Sink, TickRecord};
use servolab_plant::ArmParams;

use crate::schedule::Schedule;
use crate::settings::LoopGains;

/// The schedule-following controller (see the module docs).
#[derive(Debug, Clone)]
pub struct IdentController {
    schedule: Arc<Schedule>,
    axes: usize,
    period_s: f64,
    nominal: ArmParams,
    cascade: [Cascade; AXES],
    vel_est: [VelocityEstimator; AXES],
    open: [bool; AXES],
    release_rad: [f64; AXES],
    max_open_excursion_rad: [f64; AXES],
    tick: u64,
    hint: usize,
}

impl IdentController {
    /// A controller for `schedule` on the arm whose nominal rigid body is `nominal`
    /// (friction ignored): per joint a cascade tuned by `gains` against `M_jj` at
    /// `tuning_pose_rad`, its torque clamped to `torque_limit_nm`. A joint in open loop
    /// that moves more than `max_open_excursion_rad` (joint rad) from where it was
    /// released stops the run (the step returns an error and the loop puts the card in
    /// its safe state).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        schedule: Arc<Schedule>,
        nominal: ArmParams,
        tuning_pose_rad: [f64; AXES],
        gains: &LoopGains,
        torque_limit_nm: [f64; AXES],
        max_open_excursion_rad: [f64; AXES],
        period_s: f64,
    ) -> Result<Self, ControlError> {
        let m = nominal.mass_matrix(tuning_pose_rad);
        let mk = |j: usize| {
            let cfg = CascadeConfig::from_bandwidths(
                m[j][j],
                gains.position_bandwidth_hz,
                gains.velocity_bandwidth_hz,
                gains.velocity_filter_hz,
                torque_limit_nm[j],
                period_s,
            );
            Cascade::new(cfg)
        };
        let est = || VelocityEstimator::new(gains.velocity_filter_hz, period_s);
        Ok(IdentController {
            axes: schedule.axes().min(AXES),
            schedule,
            period_s,
            nominal,
            cascade: [mk(0)?, mk(1)?],
            vel_est: [est()?, est()?],
            open: [false; AXES],
            release_rad: [0.0; AXES],
            max_open_excursion_rad,
            tick: 0,
            hint: 0,
        })
    }

    /// The nominal rigid-body torque of the reference motion at the measured pose.
    fn feed_forward(&self, q: [f64; AXES], sp: &Setpoint) -> [f64; AXES] {
        let m = self.nominal.mass_matrix(q);
        let c = self.nominal.coriolis_matrix(q, sp.vel_rad_s);
        let (a, v) = (sp.acc_rad_s2, sp.vel_rad_s);
        [
            m[0][0] * a[0] + m[0][1] * a[1] + c[0][0] * v[0] + c[0][1] * v[1],
            m[1][0] * a[0] + m[1][1] * a[1] + c[1][0] * v[0] + c[1][1] * v[1],
        ]
    }
}

impl ServoController for IdentController {
    fn axes(&self) -> usize {
        self.axes
    }

    fn reset(&mut self, meas: &Measurement) {
        for a in 0..AXES {
            self.cascade[a].reset(meas.pos_rad[a]);
            self.vel_est[a].reset(meas.pos_rad[a]);
        }
        self.open = [false; AXES];
        self.tick = 0;
        self.hint = 0;
    }

    fn step(
        &mut self,
        meas: &Measurement,
        setpoint: &Setpoint,
        _applied_nm: &[f64; AXES],
        out: &mut ControlOutput,
    ) -> Result<(), ControlError> {
        #![allow(clippy::needless_range_loop)] // axis-indexed parallel arrays
        // The loop's tick k happens at t = k T (the reference is sampled there too).
        self.tick += 1;
        let t = self.tick as f64 * self.period_s;
        let cmd = self.schedule.at(t, &mut self.hint);
        let ff = self.feed_forward(meas.pos_rad, setpoint);
        *out = ControlOutput::default();
        for a in 0..self.axes {
            out.vel_est_rad_s[a] = self.vel_est[a].update(meas.pos_rad[a]);
            let torque = match cmd.open_loop_nm[a] {
                Some(u) => {
                    if !self.open[a] {
                        self.release_rad[a] = meas.pos_rad[a];
                        self.open[a] = true;
                    }
                    let moved = (meas.pos_rad[a] - self.release_rad[a]).abs();
                    if !crate::at_most(moved, self.max_open_excursion_rad[a]) {
                        return Err(ControlError::InvalidParameter {
                            field: "presliding_max_excursion_motor_rad",
                            problem: format!(
                                "axis {number} moved {moved:.5} joint rad in open loop, more than the {:.5} allowed: the joint slid (lower presliding_torque_fraction)",
                                self.max_open_excursion_rad[a],
                                number = a + 1
                            ),
                        });
                    }
                    u
                }
                None => {
                    if self.open[a] {
                        // Back to closed loop at rest: start the cascade from here.
                        self.cascade[a].reset(meas.pos_rad[a]);
                        self.open[a] = false;
                    }
                    let lim = self.cascade[a].config().torque_limit_nm;
                    let c = self.cascade[a].step_within(
                        setpoint.pos_rad[a],
                        setpoint.vel_rad_s[a],
                        meas.pos_rad[a],
                        -lim - ff[a],
                        lim - ff[a],
                    );
                    out.ff_nm[a] = ff[a];
                    let dither = if cmd.dither_nm[a] == 0.0 {
                        0.0
                    } else {
                        cmd.dither_nm[a] * prbs_sign(self.tick, a)
                    };
                    // the dither is an additive torque outside the feedback: reported
                    // as the output's compensation term (torque = u + ff - comp)
                    out.comp_nm[a] = -dither;
                    (c.torque_nm + ff[a] + dither).clamp(-lim, lim)
                }
            };
            out.u_nm[a] = torque - out.ff_nm[a] + out.comp_nm[a];
            out.torque_nm[a] = torque;
        }
        Ok(())
    }

    fn missed_periods(&mut self, periods: u64) {
        self.tick += periods;
        for a in 0..AXES {
            self.cascade[a].skip_periods(periods);
            self.vel_est[a].skip_periods(periods);
        }
    }
}

/// The binary dither's sign at `tick` for `axis`: a bit of a 64-bit mix of both
/// (splitmix64's finaliser), so the sequence is white, deterministic and the same on
/// every run.
fn prbs_sign(tick: u64, axis: usize) -> f64 {
    let mut z = tick
        .wrapping_add((axis as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15))
        .wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 30)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    if z & 1 == 0 { 1.0 } else { -1.0 }
}

/// One recorded tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Row {
    /// Tick sequence number (time `seq T`).
    pub seq: u64,
    /// Unwrapped encoder counts per axis.
    pub counts: [i64; AXES],
    /// Torque the drive applies over the coming period, joint N m: the DAC's quantised
    /// output (zero in a fault row).
    pub applied_nm: [f64; AXES],
    /// The latency experiment's dither in the command, joint N m (0 elsewhere).
    pub dither_nm: [f64; AXES],
}

/// The recording sink (see the module docs).
#[derive(Debug, Clone)]
pub struct Recorder {
    rows: Vec<Row>,
    dac: DacSpec,
    volts_per_nm: [f64; AXES],
}

impl Recorder {
    /// A recorder for up to `ticks` ticks of a card with `dac`, `volts_per_nm` per axis.
    pub fn new(ticks: u64, dac: DacSpec, volts_per_nm: [f64; AXES]) -> Self {
        Recorder {
            rows: Vec::with_capacity(usize::try_from(ticks).unwrap_or(0).saturating_add(1)),
            dac,
            volts_per_nm,
        }
    }

    /// The rows recorded, in tick order.
    pub fn rows(&self) -> &[Row] {
        &self.rows
    }
}

impl Sink for Recorder {
    fn record(&mut self, rec: &mut TickRecord) -> std::io::Result<()> {
        let mut applied = [0.0; AXES];
        for (a, x) in applied.iter_mut().enumerate() {
            let vpn = self.volts_per_nm[a];
            if vpn > 0.0 {
                *x = self.dac.quantise_v(rec.dac_v[a]) / vpn;
            }
        }
        self.rows.push(Row {
            seq: rec.seq,
            counts: rec.counts,
            applied_nm: applied,
            dither_nm: rec.out.comp_nm.map(|c| -c),
        });
        Ok(())
    }
}
