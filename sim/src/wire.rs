//! A UART line in one direction: bytes queued with the simulated time at which each one arrives.

use std::collections::VecDeque;
use std::time::Duration;

use crate::clock::SimTime;

/// The time one byte takes on the line at `baud_rate` (8N1: 10 bits).
pub fn byte_time(baud_rate: u32) -> Duration {
    Duration::from_nanos(10_000_000_000 / u64::from(baud_rate.max(1)))
}

/// Bytes in flight towards a receiver, each with its arrival time.
///
/// A burst sent at `start` delivers byte `i` at `start + (i + 1) · byte_time`: a reader polling
/// mid-burst sees part of a packet, exactly as on a real line.
#[derive(Debug, Default)]
pub struct Line {
    bytes: VecDeque<(SimTime, u8)>,
}

impl Line {
    /// An empty line.
    pub fn new() -> Self {
        Self::default()
    }

    /// Send `data` starting at `start` at `baud_rate`; returns the time the last byte arrives.
    ///
    /// A burst that starts before the previous one has finished is queued behind it (one UART).
    pub fn send(&mut self, start: SimTime, data: &[u8], baud_rate: u32) -> SimTime {
        let step = byte_time(baud_rate);
        let mut t = match self.bytes.back() {
            Some(&(last, _)) if last > start => last,
            _ => start,
        };
        for &b in data {
            t = t.after(step);
            self.bytes.push_back((t, b));
        }
        t
    }

    /// The arrival time of the next byte not yet read.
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
    fn overlapping_bursts_queue_behind_each_other() {
        let mut line = Line::new();
        let first = line.send(SimTime(0), &[0; 10], 1_000_000);
        let second = line.send(SimTime(5_000), &[0; 2], 1_000_000);
        assert_eq!(second, first.after(Duration::from_micros(20)));
    }
}
