//! Client of DyRET's linear-actuator board: a Dynamixel 2.0 device on the servo bus (factory ID 20)
//! whose control table is specified in `firmware-protocol/README.md`.
//!
//! [`ActuatorBoard`] holds only the board's ID and its length limits; every call takes the shared
//! [`DynamixelBus`], so the servos and the board share one bus without locking games:
//!
//! - [`ActuatorBoard::connect`]: ping (checks the model number), read the per-channel length limits;
//! - [`ActuatorBoard::home`]: enable and home one channel, several or all ([`ChannelSet`]);
//! - [`ActuatorBoard::set_length_mm`] / [`ActuatorBoard::set_lengths_mm`]: goals in mm, refused
//!   outside the channel's limits ([`ActuatorError::OutOfLimits`]), or
//!   [`ActuatorBoard::set_length_mm_clamped`];
//! - [`ActuatorBoard::read_status`]: the whole state block (lengths, PWM, state of all 8 channels,
//!   homed bits, hardware errors, voltage, temperature) in ONE read of 128 × 47 bytes;
//!   [`BoardStatus::check`] turns stuck and faulted channels into typed errors.
//!
//! A board with a fault sets the alert bit in every status; the client does not fail on it but
//! reports the fault through [`BoardStatus`] (whose `hardware_error` says what it is).

use dyret_firmware_protocol::control_table::actuator_board::{
    self as ab, BoardState, Channel, ChannelState, HardwareError, CHANNELS,
};
use dyret_firmware_protocol::control_table::units;
use dyret_firmware_protocol::dynamixel::ErrorNumber;

use crate::dynamixel::{BusError, DeviceModel, DynamixelBus};
use crate::transport::Transport;

/// A set of channels (bit i = channel i, as in Homing Command and Homed).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ChannelSet(pub u8);

impl ChannelSet {
    /// No channel.
    pub const NONE: ChannelSet = ChannelSet(0);
    /// All 8 channels.
    pub const ALL: ChannelSet = ChannelSet(0xFF);

    /// One channel.
    #[must_use]
    pub const fn one(channel: Channel) -> Self {
        Self(channel.bit())
    }

    /// The channels listed.
    #[must_use]
    pub fn of(channels: &[Channel]) -> Self {
        Self(channels.iter().fold(0, |acc, c| acc | c.bit()))
    }

    /// Whether `channel` is in the set.
    #[must_use]
    pub const fn contains(self, channel: Channel) -> bool {
        self.0 & channel.bit() != 0
    }

    /// Whether the set is empty.
    #[must_use]
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The channels in the set, in channel order.
    pub fn iter(self) -> impl Iterator<Item = Channel> {
        Channel::ALL.into_iter().filter(move |c| self.contains(*c))
    }
}

impl std::fmt::Display for ChannelSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut first = true;
        for c in self.iter() {
            if !first {
                f.write_str(", ")?;
            }
            first = false;
            write!(f, "{}", c.name())?;
        }
        if first {
            f.write_str("none")?;
        }
        Ok(())
    }
}

/// What can go wrong with the actuator board.
#[derive(Debug, thiserror::Error)]
pub enum ActuatorError {
    /// The bus failed (timeout, corrupt reply, transport…).
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The device at the ID is not an actuator board.
    #[error("device {id} is not an actuator board (model number {model_number:#06x})")]
    NotABoard {
        /// The device.
        id: u8,
        /// What it reported.
        model_number: u16,
    },
    /// A goal length outside the channel's Min/Max Length Limit (nothing was sent).
    #[error("{}: {length_mm} mm outside {min_mm}..={max_mm} mm", channel.name())]
    OutOfLimits {
        /// The channel.
        channel: Channel,
        /// The length asked for (may be NaN).
        length_mm: f64,
        /// Its lower limit.
        min_mm: f64,
        /// Its upper limit.
        max_mm: f64,
    },
    /// The board refused a command: Result Fail (channel not homed, not enabled, or in Error), or
    /// another error number.
    #[error("actuator board refused the command for {channels}: {}", error.name())]
    Rejected {
        /// The channels the command was for.
        channels: ChannelSet,
        /// The board's error number.
        error: ErrorNumber,
    },
    /// Channels stuck (full PWM without motion); cleared by the next command to the channel.
    #[error("actuator channels stuck: {channels}")]
    Stuck {
        /// The stuck channels.
        channels: ChannelSet,
    },
    /// Channels in Error (encoder, driver or limit-switch fault); only a Reboot clears them.
    #[error("actuator channels in error: {channels} (hardware error 0x{hardware_error:02X})")]
    ChannelFault {
        /// The faulted channels.
        channels: ChannelSet,
        /// The board's Hardware Error Status.
        hardware_error: u8,
    },
    /// A board-wide fault with every motor off (input voltage or temperature).
    #[error("actuator board fault, hardware error 0x{hardware_error:02X}")]
    BoardFault {
        /// The board's Hardware Error Status.
        hardware_error: u8,
    },
    /// The state block read back had the wrong size.
    #[error("actuator board state block malformed")]
    BadStateBlock,
}

/// The board's state, in SI units: one read of the state block.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardStatus {
    /// Board time, ms (wraps at 65535).
    pub realtime_tick_ms: u16,
    /// Present length per channel, mm from the homed end.
    pub length_mm: [f64; CHANNELS],
    /// Present PWM per channel, percent (+ extends).
    pub pwm_percent: [f64; CHANNELS],
    /// State per channel (`None`: an undefined raw value).
    pub state: [Option<ChannelState>; CHANNELS],
    /// Channels homed since power-up.
    pub homed: ChannelSet,
    /// Hardware Error Status bits ([`HardwareError`]).
    pub hardware_error: u8,
    /// Input voltage, V.
    pub input_voltage_v: f64,
    /// Board temperature, °C.
    pub temperature_c: f64,
    /// The alert bit of the reply.
    pub alert: bool,
}

impl BoardStatus {
    fn from_state(s: &BoardState, alert: bool) -> Self {
        Self {
            realtime_tick_ms: s.realtime_tick_ms,
            length_mm: s.present_length.map(units::length_raw_to_mm),
            pwm_percent: s.present_pwm.map(|p| f64::from(p) * 0.1),
            state: s.state,
            homed: ChannelSet(s.homed),
            hardware_error: s.hardware_error,
            input_voltage_v: units::voltage_raw_to_v(s.input_voltage),
            temperature_c: units::temperature_raw_to_c(s.temperature_c),
            alert,
        }
    }

    fn with_state(&self, wanted: ChannelState) -> ChannelSet {
        ChannelSet(
            Channel::ALL
                .iter()
                .filter(|c| self.state[c.index()] == Some(wanted))
                .fold(0, |acc, c| acc | c.bit()),
        )
    }

    /// Channels in state Stuck.
    #[must_use]
    pub fn stuck(&self) -> ChannelSet {
        self.with_state(ChannelState::Stuck)
    }

    /// Channels in state Error.
    #[must_use]
    pub fn faulted(&self) -> ChannelSet {
        self.with_state(ChannelState::Error)
    }

    /// Channels homing.
    #[must_use]
    pub fn homing(&self) -> ChannelSet {
        self.with_state(ChannelState::Homing)
    }

    /// Channels moving towards their goal.
    #[must_use]
    pub fn moving(&self) -> ChannelSet {
        self.with_state(ChannelState::Moving)
    }

    /// `Ok` unless a channel is in Error, stuck, or the board has a board-wide fault (in that order).
    pub fn check(&self) -> Result<(), ActuatorError> {
        let faulted = self.faulted();
        if !faulted.is_empty() {
            return Err(ActuatorError::ChannelFault {
                channels: faulted,
                hardware_error: self.hardware_error,
            });
        }
        let stuck = self.stuck();
        if !stuck.is_empty() {
            return Err(ActuatorError::Stuck { channels: stuck });
        }
        if self.hardware_error & (HardwareError::INPUT_VOLTAGE | HardwareError::OVERHEATING) != 0 {
            return Err(ActuatorError::BoardFault {
                hardware_error: self.hardware_error,
            });
        }
        Ok(())
    }
}

/// Client of one actuator board. See the [module docs](self).
#[derive(Debug, Clone, PartialEq)]
pub struct ActuatorBoard {
    id: u8,
    min_raw: [i16; CHANNELS],
    max_raw: [i16; CHANNELS],
}

impl ActuatorBoard {
    /// A client for the board at `id` assuming the factory limits (femur 0–50 mm, tibia 0–95 mm);
    /// [`Self::connect`] reads the real ones.
    #[must_use]
    pub fn new(id: u8) -> Self {
        Self {
            id,
            min_raw: [0; CHANNELS],
            max_raw: Channel::ALL.map(|c| (c.stroke_mm() * 100.0) as i16),
        }
    }

    /// Pings `id`, checks it is an actuator board, reads its length limits.
    pub fn connect<T: Transport>(bus: &mut DynamixelBus<T>, id: u8) -> Result<Self, ActuatorError> {
        let info = bus.ping(id)?;
        if info.model() != DeviceModel::ActuatorBoard {
            return Err(ActuatorError::NotABoard {
                id,
                model_number: info.model_number,
            });
        }
        let mut board = Self::new(id);
        board.refresh_limits(bus)?;
        Ok(board)
    }

    /// The board's ID.
    #[must_use]
    pub const fn id(&self) -> u8 {
        self.id
    }

    /// Reads Min and Max Length Limit of every channel (one read of 32 bytes).
    pub fn refresh_limits<T: Transport>(
        &mut self,
        bus: &mut DynamixelBus<T>,
    ) -> Result<(), ActuatorError> {
        let data = bus.read_reply(self.id, ab::MIN_LENGTH_LIMIT, 32)?.data;
        let i16_at = |at: usize| -> Option<i16> {
            Some(i16::from_le_bytes([*data.get(at)?, *data.get(at + 1)?]))
        };
        for c in Channel::ALL {
            let i = c.index();
            let (Some(min), Some(max)) = (i16_at(2 * i), i16_at(16 + 2 * i)) else {
                return Err(ActuatorError::BadStateBlock);
            };
            self.min_raw[i] = min;
            self.max_raw[i] = max;
        }
        Ok(())
    }

    /// The length limits of `channel`, mm.
    #[must_use]
    pub fn limits_mm(&self, channel: Channel) -> (f64, f64) {
        let i = channel.index();
        (
            units::length_raw_to_mm(self.min_raw[i]),
            units::length_raw_to_mm(self.max_raw[i]),
        )
    }

    fn map_status(err: BusError, channels: ChannelSet) -> ActuatorError {
        match err {
            BusError::Status { error, .. } => ActuatorError::Rejected { channels, error },
            other => ActuatorError::Bus(other),
        }
    }

    /// Writes and ignores the alert bit (faults are reported by [`Self::read_status`]).
    fn write<T: Transport>(
        &self,
        bus: &mut DynamixelBus<T>,
        address: u16,
        data: &[u8],
        channels: ChannelSet,
    ) -> Result<(), ActuatorError> {
        bus.write_reply(self.id, address, data)
            .map(|_| ())
            .map_err(|e| Self::map_status(e, channels))
    }

    /// Enables (drives) or disables (coasts) `channels`; the others keep their setting.
    pub fn enable<T: Transport>(
        &self,
        bus: &mut DynamixelBus<T>,
        channels: ChannelSet,
        on: bool,
    ) -> Result<(), ActuatorError> {
        let mut enables = [0u8; CHANNELS];
        if channels != ChannelSet::ALL {
            let now = bus
                .read_reply(self.id, ab::CHANNEL_ENABLE, CHANNELS as u16)?
                .data;
            if now.len() != CHANNELS {
                return Err(ActuatorError::BadStateBlock);
            }
            enables.copy_from_slice(now);
        }
        for c in channels.iter() {
            enables[c.index()] = u8::from(on);
        }
        self.write(bus, ab::CHANNEL_ENABLE, &enables, channels)
    }

    /// Enables `channels` and starts homing them (retract to the limit switch; that point becomes
    /// 0 mm). Poll [`Self::read_status`] for the end (`homing()` empty, `homed` set).
    pub fn home<T: Transport>(
        &self,
        bus: &mut DynamixelBus<T>,
        channels: ChannelSet,
    ) -> Result<(), ActuatorError> {
        if channels.is_empty() {
            return Ok(());
        }
        self.enable(bus, channels, true)?;
        self.write(bus, ab::HOMING_COMMAND, &[channels.0], channels)
    }

    fn goal_raw(&self, channel: Channel, length_mm: f64) -> Result<i16, ActuatorError> {
        let i = channel.index();
        let (min_mm, max_mm) = self.limits_mm(channel);
        let refused = ActuatorError::OutOfLimits {
            channel,
            length_mm,
            min_mm,
            max_mm,
        };
        match units::mm_to_length_raw(length_mm) {
            Some(raw) if (self.min_raw[i]..=self.max_raw[i]).contains(&raw) => Ok(raw),
            _ => Err(refused),
        }
    }

    /// Sets the goal length of `channel`; refused (nothing sent) outside its limits or if not finite.
    pub fn set_length_mm<T: Transport>(
        &self,
        bus: &mut DynamixelBus<T>,
        channel: Channel,
        length_mm: f64,
    ) -> Result<(), ActuatorError> {
        let raw = self.goal_raw(channel, length_mm)?;
        self.write(
            bus,
            channel.address(ab::GOAL_LENGTH, 2),
            &raw.to_le_bytes(),
            ChannelSet::one(channel),
        )
    }

    /// Sets the goal length of `channel` clamped into its limits; returns the length set, mm.
    /// A non-finite length is refused.
    pub fn set_length_mm_clamped<T: Transport>(
        &self,
        bus: &mut DynamixelBus<T>,
        channel: Channel,
        length_mm: f64,
    ) -> Result<f64, ActuatorError> {
        let (min_mm, max_mm) = self.limits_mm(channel);
        if !length_mm.is_finite() {
            return Err(ActuatorError::OutOfLimits {
                channel,
                length_mm,
                min_mm,
                max_mm,
            });
        }
        let clamped = length_mm.clamp(min_mm, max_mm);
        self.set_length_mm(bus, channel, clamped)?;
        Ok(clamped)
    }

    /// Sets all 8 goal lengths in one write; every value is checked first (all or nothing).
    pub fn set_lengths_mm<T: Transport>(
        &self,
        bus: &mut DynamixelBus<T>,
        lengths_mm: &[f64; CHANNELS],
    ) -> Result<(), ActuatorError> {
        let mut bytes = [0u8; 2 * CHANNELS];
        for c in Channel::ALL {
            let raw = self.goal_raw(c, lengths_mm[c.index()])?;
            bytes[2 * c.index()..2 * c.index() + 2].copy_from_slice(&raw.to_le_bytes());
        }
        self.write(bus, ab::GOAL_LENGTH, &bytes, ChannelSet::ALL)
    }

    /// Reads the whole state block in one read (alerts are reported in the status, not as errors).
    pub fn read_status<T: Transport>(
        &self,
        bus: &mut DynamixelBus<T>,
    ) -> Result<BoardStatus, ActuatorError> {
        let reply = bus.read_reply(self.id, ab::STATE_BLOCK_ADDRESS, ab::STATE_BLOCK_LEN)?;
        let state = BoardState::decode(reply.data).ok_or(ActuatorError::BadStateBlock)?;
        Ok(BoardStatus::from_state(&state, reply.alert))
    }

    /// Decodes a state block obtained otherwise (a Bulk Read entry of 128 × 47).
    pub fn decode_status(block: &[u8], alert: bool) -> Result<BoardStatus, ActuatorError> {
        let state = BoardState::decode(block).ok_or(ActuatorError::BadStateBlock)?;
        Ok(BoardStatus::from_state(&state, alert))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channel_sets() {
        let s = ChannelSet::of(&[Channel::FlFemur, Channel::BlTibia]);
        assert_eq!(s.0, 0x81);
        assert!(s.contains(Channel::BlTibia));
        assert_eq!(s.iter().count(), 2);
        assert_eq!(s.to_string(), "fl_femur, bl_tibia");
        assert_eq!(ChannelSet::NONE.to_string(), "none");
    }

    #[test]
    fn limits_are_checked_before_sending() {
        let board = ActuatorBoard::new(20);
        assert_eq!(board.goal_raw(Channel::FlFemur, 25.0).unwrap(), 2500);
        assert_eq!(board.goal_raw(Channel::FlTibia, 95.0).unwrap(), 9500);
        for (c, mm) in [
            (Channel::FlFemur, 50.01),
            (Channel::FrTibia, -0.01),
            (Channel::BrFemur, f64::NAN),
            (Channel::BlTibia, f64::INFINITY),
        ] {
            assert!(matches!(
                board.goal_raw(c, mm),
                Err(ActuatorError::OutOfLimits { channel, .. }) if channel == c
            ));
        }
    }

    #[test]
    fn status_checks() {
        let mut block = [0u8; 47];
        block[162 - 128 + 3] = 3; // FR tibia stuck
        block[171 - 128] = HardwareError::STUCK;
        block[130 - 128..132 - 128].copy_from_slice(&2500i16.to_le_bytes());
        let s = ActuatorBoard::decode_status(&block, true).unwrap();
        assert_eq!(s.length_mm[0], 25.0);
        assert_eq!(s.stuck(), ChannelSet::one(Channel::FrTibia));
        assert!(matches!(s.check(), Err(ActuatorError::Stuck { channels }) if channels.0 == 0x08));
        block[162 - 128 + 5] = 4;
        let s = ActuatorBoard::decode_status(&block, true).unwrap();
        assert!(matches!(s.check(), Err(ActuatorError::ChannelFault { .. })));
        assert!(ActuatorBoard::decode_status(&block[..46], false).is_err());
    }
}
