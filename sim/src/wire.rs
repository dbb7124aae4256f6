//! A UART line in one direction: bytes queued with the simulated time at which each one arrives.

use std::collections::VecDeque;
use std::time::Duration;

use crate::clock::SimTime;

/// The time one byte takes on the line at `baud_rate` (8N1: 10 bits).
pub fn byte_time(baud_rate: u32) -> Duration {
    Duration::from_nanos(10_000_000_000 / u64::from(baud_rate.max(1)))
}

/// How a USB-serial adapter hands the bytes it receives from the line to the host.
///
/// The model of an FTDI FT232R/FT232H with its latency timer (the Linux `ftdi_sio` default is
/// 16 ms; DyRET's udev rule sets 1 ms): the chip collects received bytes into a USB bulk-IN
/// packet of 64 bytes, 2 of them modem status, so `payload_bytes` = 62 payload bytes. Rule, in
/// simulated time, per packet:
///
/// - a packet opens with the first byte that arrives on the line while none is open;
/// - it is handed to the host, all its bytes at once, at the arrival of its `payload_bytes`-th
///   byte (full), or at `latency` after the arrival of its first byte, whichever comes first;
/// - a byte that arrives at or after that deadline opens the next packet.
///
/// Simplifications: the real latency timer runs from the last transfer to the host, so a packet
/// that is not full goes out between 0 and `latency` after its first byte; the model takes the
/// upper bound (the worst case a driver must tolerate). USB frame scheduling (the host polls a
/// full-speed device every 1 ms frame, several packets per frame) adds nothing beyond that, and
/// the host → device direction is not delayed (a host write goes on the line at once).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UsbDelivery {
    /// Payload bytes per USB packet (FTDI: 62).
    pub payload_bytes: usize,
    /// Latency timer: the longest a byte waits in a packet that does not fill.
    pub latency: Duration,
}

impl UsbDelivery {
    /// An FTDI adapter with its latency timer at 1 ms (62 payload bytes per packet).
    pub const FTDI_1MS: Self = Self {
        payload_bytes: 62,
        latency: Duration::from_millis(1),
    };
}

impl Default for UsbDelivery {
    fn default() -> Self {
        Self::FTDI_1MS
    }
}

/// The USB packet being filled: line arrival time of its first byte and its byte count.
#[derive(Debug, Clone, Copy)]
struct OpenPacket {
    first: SimTime,
    count: usize,
}

/// Bytes in flight towards a receiver, each with the time it reaches the receiver.
///
/// A burst sent at `start` puts byte `i` on the line at `start + (i + 1) · byte_time`. Without
/// [`UsbDelivery`] that is when the receiver gets it: a reader polling mid-burst sees part of a
/// packet, exactly as on a real UART. With it, the receiver (the host, behind a USB-serial
/// adapter) gets the bytes in USB packets, see [`UsbDelivery`].
#[derive(Debug, Default)]
pub struct Line {
    /// (time the receiver gets the byte, byte).
    bytes: VecDeque<(SimTime, u8)>,
    /// Line arrival time of the last byte sent (the UART is busy until then).
    last_on_line: SimTime,
    usb: Option<UsbDelivery>,
    open: Option<OpenPacket>,
}

impl Line {
    /// An empty line.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty line whose receiver sits behind a USB-serial adapter.
    pub fn with_usb(usb: Option<UsbDelivery>) -> Self {
        Self {
            usb,
            ..Self::default()
        }
    }

    /// Changes the delivery model (for bytes sent from now on).
    pub fn set_usb(&mut self, usb: Option<UsbDelivery>) {
        self.usb = usb;
        self.open = None;
    }

    /// The delivery model.
    pub fn usb(&self) -> Option<UsbDelivery> {
        self.usb
    }

    /// Send `data` starting at `start` at `baud_rate`; returns the time the last byte arrives on
    /// the line (before any USB delivery delay).
    ///
    /// A burst that starts before the previous one has finished is queued behind it (one UART).
    pub fn send(&mut self, start: SimTime, data: &[u8], baud_rate: u32) -> SimTime {
        let step = byte_time(baud_rate);
        let mut t = if self.last_on_line > start && !self.bytes.is_empty() {
            self.last_on_line
        } else {
            start
        };
        match self.usb {
            None => {
                for &b in data {
                    t = t.after(step);
                    self.bytes.push_back((t, b));
                }
            }
            Some(usb) => {
                for &b in data {
                    t = t.after(step);
                    self.push_usb(usb, t, b);
                }
            }
        }
        if !data.is_empty() {
            self.last_on_line = t;
        }
        t
    }

    /// One byte reaching the adapter at `t`: into the open packet, or the first of a new one.
    fn push_usb(&mut self, usb: UsbDelivery, t: SimTime, b: u8) {
        let payload = usb.payload_bytes.max(1);
        let open = self
            .open
            .filter(|p| t < p.first.after(usb.latency) && p.count < payload);
        let mut p = open.unwrap_or(OpenPacket { first: t, count: 0 });
        p.count += 1;
        self.bytes.push_back((p.first.after(usb.latency), b));
        if p.count >= payload {
            // Full: the whole packet goes to the host with this byte.
            let n = p.count.min(self.bytes.len());
            let len = self.bytes.len();
            for e in self.bytes.range_mut(len - n..) {
                e.0 = t;
            }
            self.open = None;
        } else {
            self.open = Some(p);
        }
    }

    /// The time the receiver gets the next byte not yet read.
    pub fn next_arrival(&self) -> Option<SimTime> {
        self.bytes.front().map(|&(t, _)| t)
    }

    /// Move every byte that has arrived by `now` into `buf` (as many as fit); returns the count.
    pub fn receive(&mut self, now: SimTime, buf: &mut [u8]) -> usize {
        let mut n = 0;
        while n < buf.len() {
            match self.bytes.front() {
                Some(&(t, b)) if t <= now => {
                    buf[n] = b;
                    n += 1;
                    self.bytes.pop_front();
                }
                _ => break,
            }
        }
        n
    }

    /// Drop every byte that has arrived by `now` (a receiver flushing its input buffer).
    pub fn clear_arrived(&mut self, now: SimTime) {
        while matches!(self.bytes.front(), Some(&(t, _)) if t <= now) {
            self.bytes.pop_front();
        }
    }

    /// Bytes still queued (arrived or not).
    pub fn len(&self) -> usize {
        self.bytes.len()
    }

    /// Whether nothing is queued.
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_arrive_one_byte_time_apart() {
        let mut line = Line::new();
        let end = line.send(SimTime(1_000), &[1, 2, 3], 1_000_000);
        assert_eq!(end, SimTime(1_000 + 30_000));
        let mut buf = [0u8; 8];
        assert_eq!(line.receive(SimTime(10_999), &mut buf), 0);
        assert_eq!(line.receive(SimTime(21_000), &mut buf), 2);
        assert_eq!(&buf[..2], &[1, 2]);
        assert_eq!(line.next_arrival(), Some(SimTime(31_000)));
        assert_eq!(line.receive(SimTime(40_000), &mut buf), 1);
        assert_eq!(buf[0], 3);
        assert!(line.is_empty());
    }

    #[test]
    fn usb_packets_go_when_full_or_one_latency_after_their_first_byte() {
        let usb = UsbDelivery {
            payload_bytes: 4,
            latency: Duration::from_micros(100),
        };
        let mut line = Line::with_usb(Some(usb));
        // 10 µs per byte: bytes at 10, 20, …, 60 µs: a full packet at 40 µs, two more at 150 µs.
        let end = line.send(SimTime(0), &[1, 2, 3, 4, 5, 6], 1_000_000);
        assert_eq!(end, SimTime(60_000));
        assert_eq!(line.next_arrival(), Some(SimTime(40_000)));
        let mut buf = [0u8; 8];
        assert_eq!(line.receive(SimTime(39_999), &mut buf), 0);
        assert_eq!(line.receive(SimTime(40_000), &mut buf), 4);
        assert_eq!(&buf[..4], &[1, 2, 3, 4]);
        assert_eq!(line.next_arrival(), Some(SimTime(150_000)));
        // A byte before the deadline joins the open packet (and fills it at 80 µs)…
        line.send(SimTime(60_000), &[7, 8], 1_000_000);
        assert_eq!(line.next_arrival(), Some(SimTime(80_000)));
        assert_eq!(line.receive(SimTime(80_000), &mut buf), 4);
        assert_eq!(&buf[..4], &[5, 6, 7, 8]);
        // …one at or after the deadline opens the next.
        line.send(SimTime(200_000), &[9], 1_000_000);
        assert_eq!(line.next_arrival(), Some(SimTime(310_000)));
        line.send(SimTime(300_000), &[10], 1_000_000);
        assert_eq!(line.receive(SimTime(310_000), &mut buf), 1);
        assert_eq!(line.next_arrival(), Some(SimTime(410_000)));
    }

    #[test]
    fn overlapping_bursts_queue_behind_each_other() {
        let mut line = Line::new();
        let first = line.send(SimTime(0), &[0; 10], 1_000_000);
        let second = line.send(SimTime(5_000), &[0; 2], 1_000_000);
        assert_eq!(second, first.after(Duration::from_micros(20)));
    }
}
