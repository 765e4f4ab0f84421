//! Process probes on Linux: on-CPU time of the calling thread, the load average and the memory
//! lines of `/proc/self/status`. Each returns `None` where the file is unavailable, so the
//! benchmarks still run (with wall-clock times only) elsewhere.

use std::time::Instant;

/// Nanoseconds the calling thread has spent on a CPU (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`).
/// Unlike wall-clock time this does not count time spent waiting for a core, which on a shared
/// machine is the difference between a measurement and noise. (`/proc/thread-self/schedstat`
/// has the same counter but is only brought up to date at scheduler ticks, 4 ms apart.)
#[cfg(target_os = "linux")]
pub fn thread_cpu_ns() -> Option<u64> {
    #[repr(C)]
    struct Timespec {
        seconds: i64,
        nanoseconds: i64,
    }
    unsafe extern "C" {
        fn clock_gettime(clock: i32, out: *mut Timespec) -> i32;
    }
    const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
    let mut out = Timespec {
        seconds: 0,
        nanoseconds: 0,
    };
    // SAFETY: `clock_gettime` writes one `struct timespec` (two 64-bit fields on 64-bit Linux)
    // to the valid pointer it is given and reads nothing else.
    let status = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut out) };
    (status == 0).then(|| out.seconds as u64 * 1_000_000_000 + out.nanoseconds as u64)
}

/// Not available off Linux: the benchmarks fall back to wall-clock time.
#[cfg(not(target_os = "linux"))]
pub fn thread_cpu_ns() -> Option<u64> {
    None
}

/// A stopwatch of both wall-clock and on-CPU time of the calling thread.
#[derive(Debug, Clone, Copy)]
pub struct Stopwatch {
    wall: Instant,
    cpu: Option<u64>,
}

impl Stopwatch {
    /// Starts now.
    pub fn start() -> Self {
        Self {
            wall: Instant::now(),
            cpu: thread_cpu_ns(),
        }
    }

    /// Wall-clock seconds since the start.
    pub fn wall(&self) -> f64 {
        self.wall.elapsed().as_secs_f64()
    }

    /// On-CPU seconds of this thread since the start (wall-clock seconds if unavailable).
    pub fn cpu(&self) -> f64 {
        match (self.cpu, thread_cpu_ns()) {
            (Some(a), Some(b)) => (b.saturating_sub(a)) as f64 * 1e-9,
            _ => self.wall(),
        }
    }
}

/// The 1-minute load average (`/proc/loadavg`).
pub fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// A `/proc/self/status` line in KiB, e.g. `VmHWM` (peak resident set) or `VmRSS`.
pub fn status_kib(field: &str) -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    text.lines()
        .find_map(|line| line.strip_prefix(field)?.strip_prefix(':'))?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// On-CPU time of the calling thread since a start, falling back to wall-clock time where the
/// thread clock is unavailable: the clock of the stage breakdowns, which on a loaded machine
/// must not count the time the thread waited for a core.
#[derive(Debug, Clone, Copy)]
pub struct CpuClock {
    wall: Instant,
    cpu: Option<u64>,
}

impl CpuClock {
    /// Starts now.
    #[inline]
    pub fn start() -> Self {
        Self {
            cpu: thread_cpu_ns(),
            wall: Instant::now(),
        }
    }

    /// Wall-clock seconds since the start.
    #[inline]
    pub fn wall_seconds(&self) -> f64 {
        self.wall.elapsed().as_secs_f64()
    }

    /// Seconds on the CPU since the start.
    #[inline]
    pub fn seconds(&self) -> f64 {
        match (self.cpu, thread_cpu_ns()) {
            (Some(a), Some(b)) => b.saturating_sub(a) as f64 * 1e-9,
            _ => self.wall.elapsed().as_secs_f64(),
        }
    }
}
