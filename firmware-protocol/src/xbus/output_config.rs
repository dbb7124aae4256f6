//! Output configuration (Req/SetOutputConfiguration, MID C0/C1): up to 32 × {XDI u16 BE, rate u16 BE},
//! and the line bandwidth a configuration needs.

use core::fmt;

use super::frame::{EXTENDED_HEADER_LEN, MAX_STANDARD_PAYLOAD_LEN, STANDARD_HEADER_LEN};
use super::mtdata2::{DataType, Xdi, ITEM_HEADER_LEN};

/// Most settings one configuration holds.
pub const MAX_OUTPUT_SETTINGS: usize = 32;
/// Bytes per setting on the wire.
pub const OUTPUT_SETTING_LEN: usize = 4;
/// Wire value of [`OutputRate::EveryPacket`].
pub const EVERY_PACKET: u16 = 0xFFFF;

/// How often an item is output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum OutputRate {
    /// This many times per second (0 = never).
    Hz(u16),
    /// In every MTData2 message the other items cause (wire value 0xFFFF).
    EveryPacket,
}

impl OutputRate {
    /// From the wire value.
    pub fn from_wire(v: u16) -> Self {
        if v == EVERY_PACKET {
            Self::EveryPacket
        } else {
            Self::Hz(v)
        }
    }

    /// The wire value.
    pub fn to_wire(self) -> u16 {
        match self {
            Self::Hz(hz) => hz,
            Self::EveryPacket => EVERY_PACKET,
        }
    }
}

/// One requested output: an item and its rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct OutputSetting {
    /// Item identifier (type, frame and precision bits).
    pub xdi: Xdi,
    /// Output rate.
    pub rate: OutputRate,
}

impl OutputSetting {
    /// An item at `rate_hz` (`0xFFFF` means every packet).
    pub fn new(xdi: u16, rate_hz: u16) -> Self {
        Self {
            xdi: Xdi(xdi),
            rate: OutputRate::from_wire(rate_hz),
        }
    }
}

/// Why a configuration could not be built or parsed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputConfigError {
    /// More than [`MAX_OUTPUT_SETTINGS`] settings.
    TooManySettings,
    /// The payload length is not a multiple of 4.
    BadLength(usize),
}

impl fmt::Display for OutputConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::TooManySettings => write!(f, "more than {MAX_OUTPUT_SETTINGS} output settings"),
            Self::BadLength(n) => write!(
                f,
                "output configuration of {n} bytes is not a multiple of 4"
            ),
        }
    }
}

/// Why a configuration's bandwidth cannot be computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BandwidthError {
    /// An item whose size this crate does not know.
    UnknownItemSize(Xdi),
    /// Only "every packet" items: nothing sets the message rate.
    NoPeriodicOutput,
}

impl fmt::Display for BandwidthError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::UnknownItemSize(xdi) => write!(f, "unknown size of item {xdi}"),
            Self::NoPeriodicOutput => f.write_str("no item with a rate sets the message rate"),
        }
    }
}

/// What a configuration puts on the line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Bandwidth {
    /// MTData2 messages per second.
    pub messages_per_s: u64,
    /// Bytes per second, frame overhead included.
    pub bytes_per_s: u64,
}

/// Bytes per second an 8N1 serial line carries at `baud_bps` (10 bits per byte).
pub fn line_bytes_per_s(baud_bps: u32) -> u64 {
    u64::from(baud_bps) / 10
}

/// An output configuration: at most 32 settings, stored inline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OutputConfiguration {
    settings: [OutputSetting; MAX_OUTPUT_SETTINGS],
    len: usize,
}

impl Default for OutputConfiguration {
    fn default() -> Self {
        Self::new()
    }
}

/// Beyond this many distinct rates the exact message count (inclusion–exclusion, 2^n terms) is replaced
/// by the upper bound "one message per item output".
const MAX_EXACT_RATES: usize = 12;

impl OutputConfiguration {
    /// An empty configuration.
    pub fn new() -> Self {
        Self {
            settings: [OutputSetting::new(0, 0); MAX_OUTPUT_SETTINGS],
            len: 0,
        }
    }

    /// A configuration holding `settings`.
    pub fn from_settings(settings: &[OutputSetting]) -> Result<Self, OutputConfigError> {
        let mut cfg = Self::new();
        for s in settings {
            cfg.push(*s)?;
        }
        Ok(cfg)
    }

    /// Appends a setting.
    pub fn push(&mut self, setting: OutputSetting) -> Result<(), OutputConfigError> {
        let slot = self
            .settings
            .get_mut(self.len)
            .ok_or(OutputConfigError::TooManySettings)?;
        *slot = setting;
        self.len += 1;
        Ok(())
    }

    /// The settings.
    pub fn settings(&self) -> &[OutputSetting] {
        &self.settings[..self.len]
    }

    /// Parses the payload of a C0/C1 message.
    pub fn parse(payload: &[u8]) -> Result<Self, OutputConfigError> {
        if !payload.len().is_multiple_of(OUTPUT_SETTING_LEN) {
            return Err(OutputConfigError::BadLength(payload.len()));
        }
        let mut cfg = Self::new();
        for c in payload.chunks_exact(OUTPUT_SETTING_LEN) {
            cfg.push(OutputSetting::new(
                u16::from_be_bytes([c[0], c[1]]),
                u16::from_be_bytes([c[2], c[3]]),
            ))?;
        }
        Ok(cfg)
    }

    /// Bytes of the payload.
    pub fn payload_len(&self) -> usize {
        self.len * OUTPUT_SETTING_LEN
    }

    /// Writes the payload into `out`, which must hold [`payload_len`](Self::payload_len) bytes.
    pub(crate) fn write_payload(&self, out: &mut [u8]) {
        for (s, c) in self
            .settings()
            .iter()
            .zip(out.chunks_exact_mut(OUTPUT_SETTING_LEN))
        {
            c[..2].copy_from_slice(&s.xdi.0.to_be_bytes());
            c[2..].copy_from_slice(&s.rate.to_wire().to_be_bytes());
        }
    }

    /// Messages and bytes per second this configuration sends.
    ///
    /// Items at rate r are due at instants k/r; the device sends one MTData2 per distinct instant with
    /// every item due then, plus the "every packet" items. The number of distinct instants per second of
    /// rates r1…rn is |∪ Ai| with |Ai ∩ Aj ∩ …| = gcd(ri, rj, …) (inclusion–exclusion). Frame overhead
    /// is 5 bytes per message, or 7 if all items together would need an extended length.
    pub fn bandwidth(&self) -> Result<Bandwidth, BandwidthError> {
        let mut periodic_bytes = 0u64;
        let mut every_packet_len = 0u64;
        let mut all_items_len = 0usize;
        let mut rates = [0u16; MAX_OUTPUT_SETTINGS];
        let mut n_rates = 0;
        for s in self.settings() {
            let ty = DataType::from_type_id(s.xdi.type_id())
                .ok_or(BandwidthError::UnknownItemSize(s.xdi))?;
            let item_len = ITEM_HEADER_LEN + ty.data_len(s.xdi.precision());
            all_items_len += item_len;
            match s.rate {
                OutputRate::EveryPacket => every_packet_len += item_len as u64,
                OutputRate::Hz(0) => {}
                OutputRate::Hz(hz) => {
                    periodic_bytes += u64::from(hz) * item_len as u64;
                    if !rates[..n_rates].contains(&hz) {
                        rates[n_rates] = hz;
                        n_rates += 1;
                    }
                }
            }
        }
        if n_rates == 0 {
            return Err(BandwidthError::NoPeriodicOutput);
        }
        let messages_per_s = distinct_instants_per_s(&rates[..n_rates]);
        let overhead = if all_items_len > MAX_STANDARD_PAYLOAD_LEN {
            EXTENDED_HEADER_LEN + 1
        } else {
            STANDARD_HEADER_LEN + 1
        } as u64;
        Ok(Bandwidth {
            messages_per_s,
            bytes_per_s: periodic_bytes + messages_per_s * (every_packet_len + overhead),
        })
    }

    /// True if an 8N1 line at `baud_bps` carries this configuration.
    pub fn fits(&self, baud_bps: u32) -> Result<bool, BandwidthError> {
        Ok(self.bandwidth()?.bytes_per_s <= line_bytes_per_s(baud_bps))
    }
}

/// Number of distinct instants per second at which at least one of the (distinct, non-zero) `rates` is
/// due; an upper bound (the sum) beyond [`MAX_EXACT_RATES`] rates.
pub fn distinct_instants_per_s(rates: &[u16]) -> u64 {
    if rates.len() > MAX_EXACT_RATES {
        return rates.iter().map(|&r| u64::from(r)).sum();
    }
    let mut total: i64 = 0;
    for subset in 1u32..(1 << rates.len()) {
        let mut g = 0u16;
        for (i, &r) in rates.iter().enumerate() {
            if subset & (1 << i) != 0 {
                g = gcd(g, r);
            }
        }
        if subset.count_ones() % 2 == 1 {
            total += i64::from(g);
        } else {
            total -= i64::from(g);
        }
    }
    total.max(0) as u64
}

fn gcd(mut a: u16, mut b: u16) -> u16 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}
