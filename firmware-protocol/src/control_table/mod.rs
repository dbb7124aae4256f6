//! Typed control tables: the MX-64(2.0) and MX-106(2.0) servos and the linear-actuator board.
//!
//! A [`Field`] says where an item lives, how wide it is, who may write it, whether it is EEPROM
//! (locked while torque / a channel is enabled) and its valid raw range; [`units`] converts raw values.

pub mod actuator_board;
pub mod mx;
pub mod units;

/// Who may access an item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Read only.
    R,
    /// Read and write.
    RW,
}

/// Where an item is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Area {
    /// Non-volatile; writable only while torque (every channel) is off.
    Eeprom,
    /// Volatile; reset at power-up and reboot.
    Ram,
}

/// The unit of an item's raw value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unit {
    /// A plain number, code or bit set.
    Raw,
    /// Position ticks: 4096 per revolution.
    Ticks,
    /// 0.229 rpm.
    Rpm0229,
    /// 214.577 rev/min².
    RevPerMin2,
    /// 3.36 mA.
    Milliamp336,
    /// 0.1 V.
    Decivolt,
    /// °C.
    Celsius,
    /// 0.113 % (servo PWM).
    Pwm0113,
    /// 2 µs.
    Microsecond2,
    /// 20 ms.
    Millisecond20,
    /// 1 ms.
    Millisecond,
    /// 0.01 mm (actuator lengths).
    HundredthMm,
    /// 0.1 % (actuator PWM).
    Permille,
}

/// One control-table item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    /// Name as in the e-manual (or the board spec).
    pub name: &'static str,
    /// First address.
    pub address: u16,
    /// Width in bytes (1, 2 or 4; little-endian).
    pub size: u8,
    /// Access.
    pub access: Access,
    /// EEPROM or RAM.
    pub area: Area,
    /// Whether the raw value is two's-complement signed.
    pub signed: bool,
    /// Valid raw range, inclusive.
    pub min: i64,
    /// Valid raw range, inclusive.
    pub max: i64,
    /// Value after factory reset, if the item has one.
    pub default: Option<i64>,
    /// Unit of the raw value.
    pub unit: Unit,
}

impl Field {
    /// One past the last address.
    #[must_use]
    pub const fn end(&self) -> u16 {
        self.address + self.size as u16
    }

    /// Decodes the raw value from `bytes` read at this field's address (first `size` bytes used).
    #[must_use]
    pub fn decode(&self, bytes: &[u8]) -> Option<i64> {
        let b = bytes.get(..usize::from(self.size))?;
        Some(match (self.size, self.signed) {
            (1, false) => i64::from(b[0]),
            (1, true) => i64::from(b[0] as i8),
            (2, false) => i64::from(u16::from_le_bytes([b[0], b[1]])),
            (2, true) => i64::from(i16::from_le_bytes([b[0], b[1]])),
            (4, false) => i64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            (4, true) => i64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            _ => return None,
        })
    }

    /// Encodes `value` into `out` (its first `size` bytes); `None` if out of range or `out` is short.
    #[must_use]
    pub fn encode(&self, value: i64, out: &mut [u8]) -> Option<usize> {
        if !self.in_range(value) {
            return None;
        }
        let n = usize::from(self.size);
        let bytes = value.to_le_bytes();
        out.get_mut(..n)?.copy_from_slice(&bytes[..n]);
        Some(n)
    }

    /// Whether `value` is within the item's raw range.
    #[must_use]
    pub const fn in_range(&self, value: i64) -> bool {
        value >= self.min && value <= self.max
    }

    /// Decodes this field out of a block read starting at `block_address`.
    #[must_use]
    pub fn decode_in(&self, block_address: u16, block: &[u8]) -> Option<i64> {
        let at = usize::from(self.address.checked_sub(block_address)?);
        self.decode(block.get(at..)?)
    }
}

/// Builds a [`Field`] (short form for the tables).
#[allow(clippy::too_many_arguments)]
pub(crate) const fn field(
    name: &'static str,
    address: u16,
    size: u8,
    access: Access,
    area: Area,
    min: i64,
    max: i64,
    default: Option<i64>,
    unit: Unit,
) -> Field {
    Field {
        name,
        address,
        size,
        access,
        area,
        signed: min < 0,
        min,
        max,
        default,
        unit,
    }
}

/// The field covering `address` in `table`, if any.
#[must_use]
pub fn field_at(table: &[Field], address: u16) -> Option<&Field> {
    table
        .iter()
        .find(|f| f.address <= address && address < f.end())
}
