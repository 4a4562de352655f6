//! CPU wake-up latency requests (Linux PM QoS, `/dev/cpu_dma_latency`).
//!
//! A lockstep step is a chain of thread wake-ups on both ends of the link.
//! When a CPU idles between steps, the kernel puts it in an idle state, and
//! waking it costs more than the round trip itself — on a virtual machine,
//! where idle means halting the virtual CPU, several times more (measured on
//! a 2-core VM: TCP loopback ping-pong 77 µs median, 12 µs with a 0 µs
//! request held). Holding a request keeps idle CPUs in shallow states for as
//! long as the request lives, the way real-time Linux set-ups and
//! `cyclictest` do. It costs power: idle CPUs poll instead of sleeping.
//!
//! The other half is Zenoh's own thread hops: [`ZENOH_RUNTIME`] is the
//! runtime layout of the `hetbo` binary unless the environment sets one.
//! The Python bridges keep Zenoh's default: there it measured no faster.

use crate::error::{LinkError, Result};
use std::fs::File;
use std::io::Write;
use std::sync::Mutex;

/// The `ZENOH_RUNTIME` layout of hetbo's processes: network tasks hand over
/// to the receive runtime, which has one worker, so a request is read,
/// served and answered without changing threads. Measured cross-process on
/// a 2-core VM with `cpu_dma_latency_us = 0`: step round trip 52 µs median
/// against 88–104 µs with Zenoh's default layout. The transmit runtime stays
/// separate: handing it over too stalls replies larger than the transmit
/// queue (a 3 MB rollout reply failed).
pub const ZENOH_RUNTIME: &str = "(net: (handover: rx), rx: (worker_threads: 1))";

/// Sets `ZENOH_RUNTIME` to [`ZENOH_RUNTIME`] unless the environment has one.
///
/// Call it first thing in `main`, before any thread starts and before any
/// Zenoh session opens: Zenoh reads the variable once.
pub fn default_zenoh_runtime() {
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        std::env::set_var("ZENOH_RUNTIME", ZENOH_RUNTIME);
    }
}

/// The PM QoS device: a request lives as long as the file stays open.
pub const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";

/// A held CPU wake-up latency request; dropping it withdraws the request.
#[derive(Debug)]
pub struct CpuLatencyRequest {
    _file: File,
    us: u32,
}

impl CpuLatencyRequest {
    /// Asks the kernel to keep every CPU's wake-up latency ≤ `us` µs.
    ///
    /// Needs write access to [`CPU_DMA_LATENCY`] (root, or a udev rule).
    pub fn new(us: u32) -> Result<Self> {
        let fail = |what: String| LinkError::CpuLatency { us, message: what };
        // The device takes a native-endian i32; larger values mean "no limit".
        let value = i32::try_from(us)
            .map_err(|_| fail(format!("{us} µs does not fit the kernel's i32")))?;
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .open(CPU_DMA_LATENCY)
            .map_err(|e| {
                fail(format!(
                    "cannot open {CPU_DMA_LATENCY} for writing ({e}); run as root, grant write \
                     access (a udev rule), or remove session.cpu_dma_latency_us from pubsub.toml"
                ))
            })?;
        file.write_all(&value.to_ne_bytes())
            .map_err(|e| fail(format!("cannot write to {CPU_DMA_LATENCY}: {e}")))?;
        Ok(Self { _file: file, us })
    }

    /// The requested latency in µs.
    pub fn us(&self) -> u32 {
        self.us
    }

    /// Tightens the request to `us` if that is lower than the current one.
    fn tighten(&mut self, us: u32) -> Result<()> {
        if us < self.us {
            *self = Self::new(us)?;
        }
        Ok(())
    }
}

/// The request of this process made by [`hold_for_process`].
static PROCESS: Mutex<Option<CpuLatencyRequest>> = Mutex::new(None);

/// Holds a request of `us` µs until the process exits (the lowest of all
/// calls wins). [`crate::open_session`] calls it when `pubsub.toml` sets
/// `session.cpu_dma_latency_us`.
pub fn hold_for_process(us: u32) -> Result<()> {
    let mut held = PROCESS.lock().unwrap_or_else(|p| p.into_inner());
    match held.as_mut() {
        Some(r) => r.tighten(us),
        None => {
            *held = Some(CpuLatencyRequest::new(us)?);
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_back() -> Option<i32> {
        // Reading the device gives the current system-wide target.
        let b = std::fs::read(CPU_DMA_LATENCY).ok()?;
        Some(i32::from_ne_bytes(b.get(..4)?.try_into().ok()?))
    }

    #[test]
    fn a_request_sets_the_system_target_while_it_lives() {
        let before = match read_back() {
            Some(v) if v > 7 => v,
            _ => return, // no PM QoS device here, or someone holds a tighter one
        };
        match CpuLatencyRequest::new(7) {
            Ok(r) => {
                assert_eq!(read_back(), Some(7));
                assert_eq!(r.us(), 7);
                drop(r);
                assert_eq!(read_back(), Some(before));
            }
            Err(e) => {
                // Not root: the error names the device and the way out.
                let m = e.to_string();
                assert!(
                    m.contains(CPU_DMA_LATENCY) && m.contains("cpu_dma_latency_us"),
                    "{m}"
                );
            }
        }
    }
}
