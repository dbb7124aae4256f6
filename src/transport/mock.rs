//! The simulator's ports as transports: the mock bus that replaces the serial port in tests.
//!
//! ```
//! use dyret::transport::Transport;
//! use std::time::Duration;
//!
//! // Drivers are generic over Transport; the simulator's port is one.
//! fn ping_reply<T: Transport>(bus: &mut T) -> Vec<u8> {
//!     bus.write_all(&[0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x03, 0x00, 0x01, 0x19, 0x4E]).unwrap();
//!     let mut reply = Vec::new();
//!     let mut buf = [0u8; 64];
//!     while let Ok(n @ 1..) = bus.read(&mut buf, Duration::from_millis(2)) {
//!         reply.extend_from_slice(&buf[..n]);
//!     }
//!     reply
//! }
//! let robot = dyret_sim::SimRobot::dyret();
//! let reply = ping_reply(&mut robot.servo_port());
//! assert_eq!(reply.len(), 14);
//! assert_eq!(&reply[9..11], &321u16.to_le_bytes()); // MX-106 at ID 1
//! ```
//!
//! `SimPort` also has inherent methods of the same names (infallible: `read` returns `usize`); with
//! the port's concrete type in scope, call the trait's as `Transport::read(&mut port, …)`.
//!
//! Time is simulated: `read` advances the robot's clock (stepping the plant) instead of sleeping,
//! and [`Transport::now`] is that clock.

use std::time::Duration;

use dyret_sim::SimPort;

use super::{Transport, TransportError};

pub use dyret_sim::{Fault, SimConfig, SimRobot};

impl Transport for SimPort {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        SimPort::write_all(self, bytes);
        Ok(())
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        Ok(SimPort::read(self, buf, timeout))
    }

    fn clear_input(&mut self) -> Result<(), TransportError> {
        SimPort::clear_input(self);
        Ok(())
    }

    fn baud_rate(&self) -> u32 {
        SimPort::baud_rate(self)
    }

    fn now(&self) -> Duration {
        SimPort::now(self).as_duration()
    }

    fn name(&self) -> &str {
        SimPort::name(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_then_read_through_the_trait() {
        fn ping<T: Transport>(t: &mut T) -> Vec<u8> {
            // Ping ID 0 (an MX-64).
            let mut req = [0u8; 16];
            let n = dyret_firmware_protocol::dynamixel::encode_ping(&mut req, 0).unwrap();
            t.write_all(&req[..n]).unwrap();
            let mut out = Vec::new();
            let mut buf = [0u8; 32];
            loop {
                let got = t.read(&mut buf, Duration::from_millis(2)).unwrap();
                if got == 0 {
                    return out;
                }
                out.extend_from_slice(&buf[..got]);
            }
        }
        let robot = SimRobot::dyret();
        let mut port = robot.servo_port();
        let t0 = Transport::now(&port);
        let reply = ping(&mut port);
        assert_eq!(reply.len(), 14);
        assert_eq!(&reply[9..12], &[0x37, 0x01, 45]); // model 311, firmware 45
                                                      // 10 bytes out + 500 µs return delay + the first reply byte at 1 Mbaud; the 14-byte
                                                      // reply is one partial USB packet, handed over 1 ms after that byte (the
                                                      // adapter's latency timer); then a 2 ms timeout.
        assert_eq!(
            Transport::now(&port) - t0,
            Duration::from_micros(100 + 500 + 10 + 1000 + 2000)
        );
        assert_eq!(Transport::baud_rate(&port), 1_000_000);
        assert_eq!(Transport::name(&port), "sim:servo_bus");
    }
}
