//! Real-time support for `--realtime`: the monotonic clock the pacer sleeps on, the
//! kernel's real-time status, and the process settings that cut wake-up latency.
//!
//! The pacer works without privileges (absolute-deadline sleep, then a spin on the
//! monotonic clock). Where the kernel allows it, [`prepare_realtime`] also
//! * locks all memory (`mlockall(MCL_CURRENT | MCL_FUTURE)`): no page fault, and no
//!   swapped-out page, can stall a tick;
//! * moves the loop thread to `SCHED_FIFO` at priority [`FIFO_PRIORITY`]: ordinary
//!   (CFS) tasks can no longer preempt it, which on a shared machine removes most of the
//!   long wake-up delays a spin cannot absorb;
//! * sets the thread's timer slack to 1 ns (normal threads get 50 us, which the kernel
//!   may add to every sleep; a `SCHED_FIFO` thread has none anyway).
//!
//! It says clearly, at start-up, what is and is not in force (tracing `info`/`warn`),
//! rather than silently doing without, and the returned [`RealtimeGuard`] undoes it all
//! when the loop ends (so writing the outputs runs at normal priority, unlocked).
//!
//! This is the one module of the workspace with `unsafe`: the few libc calls above.
//! Each has a `SAFETY` note; none hands Rust memory to the kernel beyond the call.
#![allow(unsafe_code)]

/// `SCHED_FIFO` priority of the loop thread (1..=99). Above the kernel's threaded
/// interrupt handlers (50) so a device interrupt's bottom half does not delay a tick,
/// below the kernel's own watchdog/migration threads (99).
pub const FIFO_PRIORITY: i32 = 80;

/// The monotonic clock, ns since an arbitrary origin (boot): `CLOCK_MONOTONIC`, the
/// clock `std::time::Instant` reads and the one [`sleep_until_monotonic_ns`] sleeps on.
#[cfg(target_os = "linux")]
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec for the duration of the call;
    // CLOCK_MONOTONIC always exists on Linux, so the call cannot fail.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleep until the monotonic clock reads `t_ns` (absolute time: a preemption between
/// computing the deadline and going to sleep cannot make the wake-up later). Returns at
/// once if `t_ns` has passed; resumes the sleep after a signal.
#[cfg(target_os = "linux")]
pub fn sleep_until_monotonic_ns(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec read by the kernel during the call; the
        // remaining-time pointer may be null with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        // clock_nanosleep returns the error number itself (not -1/errno).
        if rc != libc::EINTR {
            return;
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn origin() -> std::time::Instant {
    static ORIGIN: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();
    *ORIGIN.get_or_init(std::time::Instant::now)
}

/// The monotonic clock, ns since the first call (portable fallback on `Instant`).
#[cfg(not(target_os = "linux"))]
pub fn monotonic_ns() -> u64 {
    origin().elapsed().as_nanos() as u64
}

/// Sleep until [`monotonic_ns`] reads `t_ns` (portable fallback: a relative sleep).
#[cfg(not(target_os = "linux"))]
pub fn sleep_until_monotonic_ns(t_ns: u64) {
    let now = monotonic_ns();
    if t_ns > now {
        std::thread::sleep(std::time::Duration::from_nanos(t_ns - now));
    }
}

/// What [`prepare_realtime`] found and put in force.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RealtimeStatus {
    /// Kernel release (`/proc/sys/kernel/osrelease`).
    pub kernel: String,
    /// Kernel build flags (`/proc/sys/kernel/version`, e.g. `#1 SMP PREEMPT_DYNAMIC`).
    pub kernel_version: String,
    /// A PREEMPT_RT kernel (`/sys/kernel/realtime` reads 1).
    pub preempt_rt: bool,
    /// Real-time throttling budget per second, us (`-1`: unthrottled).
    pub sched_rt_runtime_us: String,
    /// CPUs isolated from the scheduler (`isolcpus`), empty when none.
    pub isolated_cpus: String,
    /// The clock source behind `CLOCK_MONOTONIC` (tsc is the cheap, precise one).
    pub clocksource: String,
    /// Memory is locked.
    pub mlockall: bool,
    /// The loop thread runs `SCHED_FIFO` at [`FIFO_PRIORITY`].
    pub sched_fifo: bool,
    /// The thread's timer slack was set to 1 ns.
    pub timer_slack_1ns: bool,
}

/// Undoes [`prepare_realtime`] when dropped: the previous scheduling policy and timer
/// slack are restored and memory is unlocked.
#[derive(Debug)]
pub struct RealtimeGuard {
    /// What was found and put in force.
    pub status: RealtimeStatus,
    #[cfg(target_os = "linux")]
    restore: Option<(i32, libc::sched_param)>,
    #[cfg(target_os = "linux")]
    old_slack: Option<i32>,
}

fn read_trim(path: &str) -> String {
    std::fs::read_to_string(path)
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

fn kernel_status() -> RealtimeStatus {
    RealtimeStatus {
        kernel: read_trim("/proc/sys/kernel/osrelease"),
        kernel_version: read_trim("/proc/sys/kernel/version"),
        preempt_rt: read_trim("/sys/kernel/realtime") == "1",
        sched_rt_runtime_us: read_trim("/proc/sys/kernel/sched_rt_runtime_us"),
        isolated_cpus: read_trim("/sys/devices/system/cpu/isolated"),
        clocksource: read_trim("/sys/devices/system/clocksource/clocksource0/current_clocksource"),
        ..RealtimeStatus::default()
    }
}

/// Touch 128 KiB of stack now, so the loop's deepest call chain never takes a first-use
/// page fault (with memory locked, the pages then stay).
#[inline(never)]
fn prefault_stack() {
    let mut probe = [0u8; 128 * 1024];
    for i in (0..probe.len()).step_by(4096) {
        probe[i] = 1;
    }
    std::hint::black_box(&mut probe);
}

/// Report the kernel's real-time status at start-up and put in force what it permits
/// on the calling thread (the loop's): memory locking, `SCHED_FIFO`, 1 ns timer slack.
/// What is refused is said with a `warn` naming the reason; the run goes on either way.
#[cfg(target_os = "linux")]
pub fn prepare_realtime() -> RealtimeGuard {
    let mut status = kernel_status();
    tracing::info!(
        kernel = %status.kernel,
        version = %status.kernel_version,
        preempt_rt = status.preempt_rt,
        sched_rt_runtime_us = %status.sched_rt_runtime_us,
        isolated_cpus = %status.isolated_cpus,
        clocksource = %status.clocksource,
        "realtime: absolute deadlines on CLOCK_MONOTONIC, sleep then spin"
    );
    if !status.preempt_rt {
        tracing::warn!(
            kernel = %status.kernel_version,
            "realtime: the kernel is not PREEMPT_RT; expect occasional long stalls from the host, counted in loop.overruns and the jitter tail, not hidden"
        );
    }

    // SAFETY: mlockall takes flags only and touches no Rust memory.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        status.mlockall = true;
        prefault_stack();
    } else {
        let e = std::io::Error::last_os_error();
        tracing::warn!(
            "realtime: mlockall not permitted ({e}); page faults may stall ticks (needs CAP_IPC_LOCK or a large RLIMIT_MEMLOCK)"
        );
    }

    // SAFETY: pid 0 = the calling thread; `old` is a valid, writable sched_param.
    let old_policy = unsafe { libc::sched_getscheduler(0) };
    let mut old = libc::sched_param { sched_priority: 0 };
    // SAFETY: as above.
    let have_old = old_policy >= 0 && unsafe { libc::sched_getparam(0, &mut old) } == 0;
    let fifo = libc::sched_param {
        sched_priority: FIFO_PRIORITY,
    };
    // SAFETY: pid 0 = the calling thread (Linux applies the policy per thread); `fifo`
    // is a valid sched_param read during the call.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &fifo) };
    let mut restore = None;
    if rc == 0 {
        status.sched_fifo = true;
        if have_old {
            restore = Some((old_policy, old));
        }
    } else {
        let e = std::io::Error::last_os_error();
        tracing::warn!(
            "realtime: SCHED_FIFO not permitted ({e}); the loop runs at normal priority and other tasks can preempt it (needs CAP_SYS_NICE or RLIMIT_RTPRIO >= {FIFO_PRIORITY})"
        );
    }

    // SAFETY: PR_GET_TIMERSLACK takes no pointer; it returns the slack in ns.
    let slack = unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) };
    // SAFETY: PR_SET_TIMERSLACK takes the new slack by value, ns (1 = the minimum).
    let rc = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
    status.timer_slack_1ns = rc == 0;
    let old_slack = (rc == 0 && slack > 0).then_some(slack);

    tracing::info!(
        mlockall = status.mlockall,
        sched_fifo = status.sched_fifo,
        priority = FIFO_PRIORITY,
        timer_slack_1ns = status.timer_slack_1ns,
        "realtime: in force"
    );
    RealtimeGuard {
        status,
        restore,
        old_slack,
    }
}

/// Report the kernel's real-time status (portable fallback: nothing can be put in
/// force; says so).
#[cfg(not(target_os = "linux"))]
pub fn prepare_realtime() -> RealtimeGuard {
    let status = kernel_status();
    tracing::warn!(
        "realtime: memory locking and SCHED_FIFO are only implemented on Linux; the loop runs at normal priority"
    );
    RealtimeGuard { status }
}

#[cfg(target_os = "linux")]
impl Drop for RealtimeGuard {
    fn drop(&mut self) {
        if let Some((policy, param)) = self.restore.take() {
            // SAFETY: pid 0 = the calling thread; `param` is a valid sched_param read
            // during the call. Failure leaves the thread at FIFO, which is harmless.
            unsafe { libc::sched_setscheduler(0, policy, &param) };
        }
        if let Some(slack) = self.old_slack.take() {
            // SAFETY: PR_SET_TIMERSLACK takes the slack by value.
            unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, slack as libc::c_ulong, 0, 0, 0) };
        }
        if self.status.mlockall {
            // SAFETY: takes no arguments; unlocking cannot invalidate any memory.
            unsafe { libc::munlockall() };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The monotonic clock never goes backwards, and an absolute sleep never returns
    /// before its deadline (no upper bound: the machine is shared).
    #[test]
    fn absolute_sleep_never_returns_early() {
        let mut last = monotonic_ns();
        for _ in 0..20 {
            let target = monotonic_ns() + 200_000;
            sleep_until_monotonic_ns(target);
            let now = monotonic_ns();
            assert!(now >= target);
            assert!(now >= last);
            last = now;
        }
        // a past deadline returns at once (no hang)
        sleep_until_monotonic_ns(0);
    }
}
