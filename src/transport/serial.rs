//! [`Transport`] on a real serial port (USB-serial adapters on the robot, pseudo-terminals in tests).

use std::io::{ErrorKind, Read, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use serialport::{ClearBuffer, DataBits, FlowControl, Parity, SerialPort, StopBits, TTYPort};

use super::{Transport, TransportError};

/// How long a write may wait for room in the output buffer (a 1 KiB packet takes 10 ms at 1 Mbaud).
const WRITE_TIMEOUT: Duration = Duration::from_millis(100);

/// A serial port opened 8N1, exclusively, at a fixed baud rate.
pub struct SerialTransport {
    port: TTYPort,
    device: String,
    baud_rate: u32,
    origin: Instant,
}

impl std::fmt::Debug for SerialTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialTransport")
            .field("device", &self.device)
            .field("baud_rate", &self.baud_rate)
            .finish()
    }
}

impl SerialTransport {
    /// Open `device` at `baud_rate`, 8N1, no flow control, exclusive.
    ///
    /// On Linux, a USB-serial adapter whose latency timer is above 1 ms gets a warning: every read then
    /// waits for the timer, which ruins a 100 Hz control loop (see `systemd/99-dyret.rules`).
    pub fn open(device: &str, baud_rate: u32) -> Result<Self, TransportError> {
        if !Path::new(device).exists() {
            return Err(TransportError::NotFound {
                device: device.to_owned(),
            });
        }
        let builder = serialport::new(device, baud_rate)
            .data_bits(DataBits::Eight)
            .parity(Parity::None)
            .stop_bits(StopBits::One)
            .flow_control(FlowControl::None)
            .timeout(Duration::from_millis(10));
        let mut port = TTYPort::open(&builder).map_err(|e| open_error(device, e))?;
        port.set_exclusive(true)
            .map_err(|e| open_error(device, e))?;
        // Bytes that arrived before our settings took effect may be garbled.
        port.clear(ClearBuffer::Input)
            .map_err(|e| open_error(device, e))?;
        if let Some(ms) = latency_timer_ms(device) {
            if ms > 1 {
                tracing::warn!(
                    device,
                    latency_timer_ms = ms,
                    "USB-serial latency timer above 1 ms: replies will arrive late; set it to 1"
                );
            }
        }
        Ok(Self {
            port,
            device: device.to_owned(),
            baud_rate,
            origin: Instant::now(),
        })
    }

    /// Change the line rate of the open port (devices whose rate is switched at run time, e.g. the MTi).
    pub fn set_baud_rate(&mut self, baud_rate: u32) -> Result<(), TransportError> {
        self.port
            .set_baud_rate(baud_rate)
            .map_err(|e| open_error(&self.device, e))?;
        self.baud_rate = baud_rate;
        Ok(())
    }

    fn io_error(&self, source: std::io::Error) -> TransportError {
        TransportError::Io {
            device: self.device.clone(),
            source,
        }
    }
}

fn open_error(device: &str, e: serialport::Error) -> TransportError {
    let device = device.to_owned();
    match e.kind() {
        // serialport reports EBUSY (TIOCEXCL or flock held by another process) as NoDevice.
        serialport::ErrorKind::NoDevice => TransportError::Busy { device },
        serialport::ErrorKind::Io(ErrorKind::NotFound) => TransportError::NotFound { device },
        serialport::ErrorKind::Io(ErrorKind::PermissionDenied) => {
            TransportError::PermissionDenied { device }
        }
        _ => TransportError::Config {
            device,
            reason: e.description,
        },
    }
}

/// The FTDI/USB-serial latency timer of `device` in ms, read from sysfs (None if not a USB adapter).
pub fn latency_timer_ms(device: &str) -> Option<u32> {
    let real = std::fs::canonicalize(device).ok()?;
    let tty = real.file_name()?.to_str()?;
    let path = format!("/sys/bus/usb-serial/devices/{tty}/latency_timer");
    std::fs::read_to_string(path).ok()?.trim().parse().ok()
}

impl Transport for SerialTransport {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        // The port has one timeout for both directions; the last read may have left it at a few
        // µs, which would fail a write whenever the output buffer is momentarily full.
        self.port
            .set_timeout(WRITE_TIMEOUT)
            .map_err(|e| open_error(&self.device, e))?;
        self.port.write_all(bytes).map_err(|e| self.io_error(e))
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        if buf.is_empty() {
            return Ok(0);
        }
        // A zero timeout would mean "block forever" to some drivers; poll for at least 1 µs.
        let timeout = timeout.max(Duration::from_micros(1));
        self.port
            .set_timeout(timeout)
            .map_err(|e| open_error(&self.device, e))?;
        match self.port.read(buf) {
            Ok(0) => Err(TransportError::Closed {
                device: self.device.clone(),
            }),
            Ok(n) => Ok(n),
            Err(e) if e.kind() == ErrorKind::TimedOut || e.kind() == ErrorKind::WouldBlock => Ok(0),
            Err(e) if e.kind() == ErrorKind::Interrupted => Ok(0),
            Err(e) => Err(self.io_error(e)),
        }
    }

    fn drain(&mut self) -> Result<(), TransportError> {
        self.port
            .set_timeout(WRITE_TIMEOUT)
            .map_err(|e| open_error(&self.device, e))?;
        self.port.flush().map_err(|e| self.io_error(e))
    }

    fn clear_input(&mut self) -> Result<(), TransportError> {
        self.port
            .clear(ClearBuffer::Input)
            .map_err(|e| open_error(&self.device, e))
    }

    fn baud_rate(&self) -> u32 {
        self.baud_rate
    }

    fn now(&self) -> Duration {
        self.origin.elapsed()
    }

    fn name(&self) -> &str {
        &self.device
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_device_is_named() {
        let err = SerialTransport::open("/dev/does-not-exist-dyret", 1_000_000).unwrap_err();
        assert!(matches!(err, TransportError::NotFound { .. }));
        assert!(err.to_string().contains("/dev/does-not-exist-dyret"));
    }

    #[test]
    fn talks_through_a_pseudo_terminal() {
        let (mut master, slave) = TTYPort::pair().unwrap();
        let path = slave.name().unwrap();
        let mut t = SerialTransport::open(&path, 1_000_000).unwrap();
        t.write_all(&[1, 2, 3]).unwrap();
        let mut got = [0u8; 3];
        master.set_timeout(Duration::from_secs(2)).unwrap();
        master.read_exact(&mut got).unwrap();
        assert_eq!(got, [1, 2, 3]);
        master.write_all(&[9, 8]).unwrap();
        let mut buf = [0u8; 8];
        let mut n = 0;
        for _ in 0..100 {
            n += t.read(&mut buf[n..], Duration::from_millis(20)).unwrap();
            if n == 2 {
                break;
            }
        }
        assert_eq!(&buf[..n], &[9, 8]);
        // Nothing more: a read times out with Ok(0).
        assert_eq!(t.read(&mut buf, Duration::from_millis(5)).unwrap(), 0);
        // The line rate can be changed on the open port (the MTi's BaudSwitch uses this).
        t.set_baud_rate(921_600).unwrap();
        assert_eq!(t.baud_rate(), 921_600);
        // A second exclusive open of the same device is refused as busy.
        let err = SerialTransport::open(&path, 1_000_000).unwrap_err();
        assert!(matches!(err, TransportError::Busy { .. }), "{err}");
        drop(slave);
    }
}
