//! Byte transports: the one seam between the drivers and the outside world.
//!
//! Every driver (Dynamixel bus, actuator board, IMU) is generic over [`Transport`], so the same code
//! talks to a USB-serial adapter on the robot ([`serial::SerialTransport`]) and to the simulator's mock
//! bus in tests. A transport has its own clock ([`Transport::now`]): wall time for a serial port,
//! simulated time for the mock bus, so reply deadlines mean the same thing on both.

#[cfg(feature = "sim")]
pub mod mock;
pub mod serial;

use std::time::Duration;

/// Bytes in and out with deadlines.
pub trait Transport {
    /// Queue `bytes` for sending; returns once the transport has accepted all of them.
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError>;

    /// Read whatever arrives into `buf`, waiting at most `timeout` for the first byte.
    ///
    /// Returns the number of bytes read; `Ok(0)` means the timeout passed with nothing received.
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError>;

    /// Waits until every byte written has left this machine (a serial port: `tcdrain`; its USB
    /// adapter then holds them for at most its latency timer). Transports without an output
    /// queue of their own have nothing to wait for.
    fn drain(&mut self) -> Result<(), TransportError> {
        Ok(())
    }

    /// Discard every byte received but not yet read (late replies of an earlier transaction).
    fn clear_input(&mut self) -> Result<(), TransportError>;

    /// The line rate in bit/s, from which wire times are computed.
    fn baud_rate(&self) -> u32;

    /// The transport's clock: time since an arbitrary origin, wall time or simulated time.
    fn now(&self) -> Duration;

    /// A short human-readable name (the device path) for errors and logs.
    fn name(&self) -> &str;
}

/// The time `bytes` take on a UART line at `baud_rate` with 8N1 framing (10 bits per byte).
pub fn wire_time(bytes: usize, baud_rate: u32) -> Duration {
    if baud_rate == 0 {
        return Duration::ZERO;
    }
    Duration::from_nanos((bytes as u64).saturating_mul(10_000_000_000) / u64::from(baud_rate))
}

/// What can go wrong below the protocol: opening, reading or writing the device.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// The device path does not exist (adapter unplugged, wrong name, udev rule missing).
    #[error(
        "serial device {device} not found (is the adapter plugged in and the udev rule installed?)"
    )]
    NotFound {
        /// The path that was opened.
        device: String,
    },
    /// Another process holds the device open.
    #[error("serial device {device} is busy (another process has it open)")]
    Busy {
        /// The path that was opened.
        device: String,
    },
    /// The user lacks permission (not in the `dialout` group, or DeviceAllow missing in the unit).
    #[error("permission denied opening {device} (is the user in the dialout group?)")]
    PermissionDenied {
        /// The path that was opened.
        device: String,
    },
    /// The baud rate or another setting was refused by the device or driver.
    #[error("{device}: could not configure the port: {reason}")]
    Config {
        /// The path that was opened.
        device: String,
        /// What the driver said.
        reason: String,
    },
    /// Any other I/O failure on an open device (e.g. unplugged while running).
    #[error("{device}: I/O error: {source}")]
    Io {
        /// The path of the device.
        device: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The far end is gone (mock bus shut down, pseudo-terminal closed).
    #[error("{device}: transport closed")]
    Closed {
        /// The path or name of the transport.
        device: String,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_time_is_ten_bits_per_byte() {
        assert_eq!(wire_time(100, 1_000_000), Duration::from_micros(1000));
        assert_eq!(wire_time(73, 115_200), Duration::from_nanos(6_336_805));
        assert_eq!(wire_time(5, 0), Duration::ZERO);
    }
}
