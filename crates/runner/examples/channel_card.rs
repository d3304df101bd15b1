//! A motion card that lives in another thread, reached by messages: the shape of a
//! driver whose device is owned by an I/O thread (a fieldbus master, a network card, a
//! vendor SDK with its own callback thread). It runs bundled servolab experiments
//! through the public API.
//!
//! The "device" here is the simulated card, moved into the thread; a real driver puts
//! its hardware access there instead. Two pacings:
//! * **lock-step**: every trait call is one request and one reply; the device ticks when
//!   the host asks. Deterministic: the run's `timeseries.csv` is byte-identical to the
//!   in-process `sim` backend's.
//! * **free-running**: the device ticks on its own wall clock at the servo period; a host
//!   that comes late gets the newest tick with `missed_ticks` set, as a real card does.
//!
//! ```text
//! cargo run --release -p servolab --example channel_card -- [lockstep|free] [CONFIG]
//! ```
//!
//! The glue a driver needs to run any experiment is [`run_experiment`]: about ten lines.

#![allow(dead_code)] // the integration test includes this file and uses part of it

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use servolab::backend::SimTruth;
use servolab::experiment::{Experiment, SimBackendCard};
use servolab::run::{RunError, RunOptions, RunResult};
use servolab_hal::{
    Capabilities, CardConfig, CardState, Command, ErrorKind, Feedback, MotionCard, TickInfo,
};
use servolab_hal_sim::{SimCard, SimError};
use servolab_loop::truth::{TrueState, TruthProbe};
use servolab_plant::Plant;

/// How the device thread paces its ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// The device ticks when the host calls `wait_tick`.
    LockStep,
    /// The device ticks on its own wall clock.
    FreeRunning,
}

/// Host stalls to inject (a host without a real-time kernel, preempted now and then):
/// before every `every`-th `wait_tick` the host sleeps 1 to 5 ms, in a fixed sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HostStalls {
    /// Ticks between stalls.
    pub every: u64,
}

impl HostStalls {
    /// The length of the `k`-th stall: 1..=5 ms.
    pub fn stall(&self, k: u64) -> Duration {
        Duration::from_millis(1 + (k * 7919) % 5)
    }
}

/// A request from the host to the device thread.
enum Request {
    Configure(CardConfig),
    Enable,
    Start,
    WaitTick,
    Read,
    Write(Command),
    Disable,
    SafeState,
    ResetFault,
    Stop,
}

/// The device thread's reply: the result, and what the host caches (state, feedback, the
/// simulator's truth after the call).
struct Reply {
    result: Result<Option<TickInfo>, ChannelError>,
    state: CardState,
    feedback: Feedback,
    truth: TrueState,
}

/// The channel card's error: the device's, or a broken channel.
#[derive(Debug, Clone, Copy, thiserror::Error)]
pub enum ChannelError {
    /// The device reported an error.
    #[error(transparent)]
    Device(#[from] SimError),
    /// The device thread is gone.
    #[error("the device thread does not answer")]
    Disconnected,
}

impl servolab_hal::Error for ChannelError {
    fn kind(&self) -> ErrorKind {
        match self {
            ChannelError::Device(e) => servolab_hal::Error::kind(e),
            ChannelError::Disconnected => ErrorKind::Communication,
        }
    }
}

/// The host side: implements `MotionCard` by messages to the device thread.
pub struct ChannelCard {
    tx: SyncSender<Request>,
    rx: Receiver<Reply>,
    caps: Capabilities,
    state: CardState,
    feedback: Feedback,
    truth: TrueState,
    thread: Option<JoinHandle<()>>,
    stalls: Option<HostStalls>,
    host_ticks: u64,
    /// The host stalls injected so far, and their total length.
    pub stalled: (u64, Duration),
}

impl ChannelCard {
    /// Inject host stalls (see [`HostStalls`]).
    pub fn with_host_stalls(mut self, stalls: HostStalls) -> Self {
        self.stalls = Some(stalls);
        self
    }

    /// Move `device` into its own thread, paced as `pacing`.
    pub fn spawn<P: Plant + Send + 'static>(device: SimCard<P>, pacing: Pacing) -> Self {
        // Bounded channels of one slot: no allocation per message.
        let (tx, device_rx) = sync_channel::<Request>(1);
        let (device_tx, rx) = sync_channel::<Reply>(1);
        let caps = device.capabilities();
        let thread = std::thread::Builder::new()
            .name("channel-card".into())
            .spawn(move || serve(device, pacing, device_rx, device_tx))
            .ok();
        ChannelCard {
            tx,
            rx,
            caps,
            state: CardState::Unconfigured,
            feedback: Feedback::default(),
            truth: TrueState::default(),
            thread,
            stalls: None,
            host_ticks: 0,
            stalled: (0, Duration::ZERO),
        }
    }

    fn call(&mut self, req: Request) -> Result<Option<TickInfo>, ChannelError> {
        self.tx.send(req).map_err(|_| ChannelError::Disconnected)?;
        let reply = self.rx.recv().map_err(|_| ChannelError::Disconnected)?;
        self.state = reply.state;
        self.feedback = reply.feedback;
        self.truth = reply.truth;
        reply.result
    }
}

impl Drop for ChannelCard {
    fn drop(&mut self) {
        let _ = self.safe_state();
        let _ = self.tx.send(Request::Stop);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl MotionCard for ChannelCard {
    type Error = ChannelError;
    fn capabilities(&self) -> Capabilities {
        self.caps
    }
    fn state(&self) -> CardState {
        self.state
    }
    fn configure(&mut self, config: &CardConfig) -> Result<(), ChannelError> {
        self.call(Request::Configure(*config)).map(|_| ())
    }
    fn enable(&mut self) -> Result<(), ChannelError> {
        self.call(Request::Enable).map(|_| ())
    }
    fn start(&mut self) -> Result<(), ChannelError> {
        self.call(Request::Start).map(|_| ())
    }
    fn wait_tick(&mut self) -> Result<TickInfo, ChannelError> {
        self.host_ticks += 1;
        if let Some(p) = self.stalls
            && self.host_ticks.is_multiple_of(p.every)
        {
            let d = p.stall(self.stalled.0);
            std::thread::sleep(d);
            self.stalled = (self.stalled.0 + 1, self.stalled.1 + d);
        }
        self.call(Request::WaitTick)?
            .ok_or(ChannelError::Disconnected)
    }
    fn read(&mut self, feedback: &mut Feedback) -> Result<(), ChannelError> {
        self.call(Request::Read)?;
        *feedback = self.feedback;
        Ok(())
    }
    fn write(&mut self, command: &Command) -> Result<(), ChannelError> {
        self.call(Request::Write(*command)).map(|_| ())
    }
    fn disable(&mut self) -> Result<(), ChannelError> {
        self.call(Request::Disable).map(|_| ())
    }
    fn safe_state(&mut self) -> Result<(), ChannelError> {
        self.call(Request::SafeState).map(|_| ())
    }
    fn reset_fault(&mut self) -> Result<(), ChannelError> {
        self.call(Request::ResetFault).map(|_| ())
    }
}

/// The simulator's true state, as the device thread last reported it.
pub struct ChannelTruth;

impl TruthProbe<ChannelCard> for ChannelTruth {
    fn true_state(&self, card: &ChannelCard, out: &mut TrueState) -> bool {
        *out = card.truth;
        true
    }
}

/// What the host was last told about: the feedback and the simulator's truth latched
/// when the device answered the host's last `wait_tick`.
#[derive(Clone, Copy)]
struct Snapshot {
    feedback: Feedback,
    truth: TrueState,
}

fn snapshot<P: Plant>(card: &mut SimCard<P>, tick: Option<TickInfo>) -> Snapshot {
    let mut feedback = Feedback::default();
    let _ = card.read(&mut feedback);
    if let Some(t) = tick {
        feedback.tick = t;
    }
    let mut truth = TrueState::default();
    SimTruth.true_state(card, &mut truth);
    Snapshot { feedback, truth }
}

/// The device thread: owns the card, answers requests, ticks as paced.
fn serve<P: Plant>(
    mut card: SimCard<P>,
    pacing: Pacing,
    rx: Receiver<Request>,
    tx: SyncSender<Reply>,
) {
    let mut period = Duration::from_millis(1);
    // Free-running: the device's own tick grid and the newest tick it produced.
    let mut next = Instant::now();
    let mut newest: Option<Result<TickInfo, SimError>> = None;
    let mut reported_seq = 0u64;
    let mut running = false;
    let mut snap: Option<Snapshot> = None;
    loop {
        let req = if pacing == Pacing::FreeRunning && running {
            // Tick on the wall clock while waiting for the host.
            let now = Instant::now();
            if now >= next {
                newest = Some(card.wait_tick());
                next += period;
                continue;
            }
            match rx.recv_timeout(next - now) {
                Ok(r) => r,
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => continue,
                Err(_) => return,
            }
        } else {
            match rx.recv() {
                Ok(r) => r,
                Err(_) => return,
            }
        };
        let result = match req {
            Request::Stop => return,
            Request::Configure(c) => {
                period = Duration::from_nanos(c.period_ns);
                snap = None;
                card.configure(&c).map(|_| None)
            }
            Request::Enable => card.enable().map(|_| None),
            Request::Start => {
                let r = card.start().map(|_| None);
                running = r.is_ok();
                next = Instant::now() + period;
                newest = None;
                reported_seq = 0;
                snap = None;
                r
            }
            Request::WaitTick => {
                let r = match pacing {
                    Pacing::LockStep => card.wait_tick(),
                    Pacing::FreeRunning => {
                        // Block until the device has a tick newer than the last one
                        // reported, then report the newest: the ticks in between were
                        // missed by the host (it was late), as a real card reports them.
                        while running
                            && !matches!(newest, Some(Ok(t)) if t.seq > reported_seq)
                            && !matches!(newest, Some(Err(_)))
                        {
                            std::thread::sleep(next.saturating_duration_since(Instant::now()));
                            newest = Some(card.wait_tick());
                            next += period;
                        }
                        match newest {
                            Some(Ok(t)) => Ok(TickInfo {
                                missed_ticks: t.seq - reported_seq - 1,
                                ..t
                            }),
                            Some(Err(e)) => Err(e),
                            None => card.wait_tick(),
                        }
                    }
                };
                if let Ok(t) = r {
                    reported_seq = t.seq;
                }
                snap = Some(snapshot(&mut card, r.ok()));
                r.map(Some)
            }
            Request::Read => match snap {
                Some(_) => Ok(None),
                None => {
                    // Before the first tick (the bumpless start reads the encoders while
                    // the amplifiers are off): a live read, with its error if any.
                    let mut probe = Feedback::default();
                    let result = card
                        .read(&mut probe)
                        .map(|_| None)
                        .map_err(ChannelError::from);
                    let live = snapshot(&mut card, None);
                    let reply = Reply {
                        result,
                        state: card.state(),
                        feedback: live.feedback,
                        truth: live.truth,
                    };
                    if tx.send(reply).is_err() {
                        return;
                    }
                    continue;
                }
            },
            Request::Write(c) => card.write(&c).map(|_| None),
            Request::Disable => {
                running = false;
                card.disable().map(|_| None)
            }
            Request::SafeState => {
                running = false;
                card.safe_state().map(|_| None)
            }
            Request::ResetFault => card.reset_fault().map(|_| None),
        };
        let view = snap.unwrap_or_else(|| snapshot(&mut card, None));
        let reply = Reply {
            result: result.map_err(ChannelError::from),
            state: card.state(),
            feedback: view.feedback,
            truth: view.truth,
        };
        if tx.send(reply).is_err() {
            return;
        }
    }
}

/// The glue a driver author writes to run any servolab experiment on their card: build
/// the experiment from a config, open the card, run it with the outputs.
pub fn run_experiment(
    cfg: &servolab::config::Config,
    file: &str,
    pacing: Pacing,
    stalls: Option<HostStalls>,
    opts: &RunOptions,
) -> Result<RunResult, RunError> {
    // The command line's overrides (duration, seed) go into the config first.
    let cfg = servolab::run::effective_config(cfg, opts);
    let mut exp = Experiment::from_config(&cfg, file)?;
    if pacing == Pacing::FreeRunning && cfg.supervisor.max_missed_ticks.is_none() {
        // A wall-clock card on a host without a real-time kernel: tolerate late wake-ups
        // (the config's own budgets win when it sets them).
        exp.plan.missed = servolab_loop::MissedTickPolicy::tolerant(cfg.scenario.rate_hz);
    }
    let mut card = match exp.sim_card()? {
        SimBackendCard::Arm(device) => ChannelCard::spawn(device, pacing),
        SimBackendCard::Motor(device) => ChannelCard::spawn(device, pacing),
    };
    if let Some(s) = stalls {
        card = card.with_host_stalls(s);
    }
    exp.run_on(card, Some(&ChannelTruth), opts, &|| false)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let pacing = match args.get(1).map(String::as_str) {
        Some("free") => Pacing::FreeRunning,
        _ => Pacing::LockStep,
    };
    let name = args
        .get(2)
        .map_or("circle-pi-friction-proposed", String::as_str);
    let cfg = servolab::bundled::load(name).ok_or("not a bundled config")??;
    let opts = RunOptions::new(format!("out/channel-card-{name}"));
    let stalls = (pacing == Pacing::FreeRunning).then_some(HostStalls { every: 500 });
    let r = run_experiment(&cfg, &servolab::bundled::label(name), pacing, stalls, &opts)?;
    println!("{}", r.summary.human());
    Ok(())
}
