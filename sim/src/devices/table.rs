//! Control-table memory and the structural write rules shared by every emulated device.
//!
//! A write must cover whole items, touch no read-only or reserved byte, leave EEPROM alone while it
//! is locked and keep every value inside its item's raw range; it is checked completely before any
//! byte changes (all or nothing). Device-specific rules (limits, states) come on top.

use dyret_firmware_protocol::control_table::{Access, Area, Field};
use dyret_firmware_protocol::dynamixel::ErrorNumber;

/// Looks an item up by any address it covers.
pub type Lookup = fn(u16) -> Option<Field>;

/// One item touched by a write, with the raw value the write gives it.
#[derive(Debug, Clone, Copy)]
pub struct Item {
    /// The item.
    pub field: Field,
    /// The value written (decoded with the item's sign).
    pub value: i64,
}

/// Calls `each` for every item a write of `data` at `address` covers, in address order, after the
/// structural checks; `range` may override an item's raw range (`None`: the table's range).
///
/// Errors, first failure in address order: Data Length Error (5) for an empty write or one covering
/// part of an item; Access Error (7) for a byte past `memory_len`, a reserved byte, a read-only
/// item, or EEPROM while `eeprom_locked`; Data Range Error (4) for a value outside the range.
pub fn check_write(
    lookup: Lookup,
    memory_len: u16,
    address: u16,
    data: &[u8],
    eeprom_locked: bool,
    range: impl Fn(&Field) -> Option<(i64, i64)>,
    mut each: impl FnMut(Item) -> Result<(), ErrorNumber>,
) -> Result<(), ErrorNumber> {
    if data.is_empty() {
        return Err(ErrorNumber::DataLengthError);
    }
    let end = usize::from(address) + data.len();
    if end > usize::from(memory_len) {
        return Err(ErrorNumber::AccessError);
    }
    let mut at = usize::from(address);
    while at < end {
        // `at < memory_len <= u16::MAX`.
        let addr = at as u16;
        let field = lookup(addr).ok_or(ErrorNumber::AccessError)?;
        if field.access == Access::R || (field.area == Area::Eeprom && eeprom_locked) {
            return Err(ErrorNumber::AccessError);
        }
        if field.address != addr || usize::from(field.end()) > end {
            return Err(ErrorNumber::DataLengthError);
        }
        let offset = at - usize::from(address);
        let value = field
            .decode(&data[offset..])
            .ok_or(ErrorNumber::DataLengthError)?;
        let (min, max) = range(&field).unwrap_or((field.min, field.max));
        if value < min || value > max {
            return Err(ErrorNumber::DataRangeError);
        }
        each(Item { field, value })?;
        at += usize::from(field.size);
    }
    Ok(())
}

/// Checks a read range: non-empty and inside the table, else the given errors.
pub fn check_read(memory_len: u16, address: u16, length: usize) -> Result<(), ErrorNumber> {
    if length == 0 {
        return Err(ErrorNumber::DataLengthError);
    }
    if usize::from(address) + length > usize::from(memory_len) {
        return Err(ErrorNumber::AccessError);
    }
    Ok(())
}

/// Little-endian helpers on a control-table byte array (no bounds surprises: out of range reads 0
/// and writes are dropped, so callers never panic on odd addresses).
pub trait Memory {
    /// The bytes.
    fn bytes(&self) -> &[u8];
    /// The bytes, mutable.
    fn bytes_mut(&mut self) -> &mut [u8];

    /// The byte at `address`.
    fn u8_at(&self, address: u16) -> u8 {
        self.bytes().get(usize::from(address)).copied().unwrap_or(0)
    }
    /// The u16 at `address`.
    fn u16_at(&self, address: u16) -> u16 {
        u16::from_le_bytes([self.u8_at(address), self.u8_at(address + 1)])
    }
    /// The i16 at `address`.
    fn i16_at(&self, address: u16) -> i16 {
        self.u16_at(address) as i16
    }
    /// The u32 at `address`.
    fn u32_at(&self, address: u16) -> u32 {
        u32::from(self.u16_at(address)) | (u32::from(self.u16_at(address + 2)) << 16)
    }
    /// The i32 at `address`.
    fn i32_at(&self, address: u16) -> i32 {
        self.u32_at(address) as i32
    }
    /// Stores the low `size` bytes of `value` at `address`.
    fn put(&mut self, address: u16, size: u8, value: i64) {
        let bytes = value.to_le_bytes();
        let mem = self.bytes_mut();
        for (i, b) in bytes.iter().take(usize::from(size)).enumerate() {
            if let Some(slot) = mem.get_mut(usize::from(address) + i) {
                *slot = *b;
            }
        }
    }
    /// Stores `field`'s value.
    fn set(&mut self, field: &Field, value: i64) {
        self.put(field.address, field.size, value);
    }
    /// Reads `field`'s value.
    fn get(&self, field: &Field) -> i64 {
        let at = usize::from(field.address);
        self.bytes()
            .get(at..)
            .and_then(|b| field.decode(b))
            .unwrap_or(0)
    }
}

impl<const N: usize> Memory for [u8; N] {
    fn bytes(&self) -> &[u8] {
        self
    }
    fn bytes_mut(&mut self) -> &mut [u8] {
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dyret_firmware_protocol::control_table::{field_at, mx};

    fn lookup(a: u16) -> Option<Field> {
        field_at(&mx::MX64_TABLE, a).copied()
    }

    fn check(address: u16, data: &[u8], locked: bool) -> Result<usize, ErrorNumber> {
        let mut n = 0;
        check_write(
            lookup,
            252,
            address,
            data,
            locked,
            |_| None,
            |_| {
                n += 1;
                Ok(())
            },
        )?;
        Ok(n)
    }

    #[test]
    fn structural_rules() {
        assert_eq!(check(116, &[0, 2, 0, 0], false), Ok(1));
        assert_eq!(
            check(116, &[0, 2], false),
            Err(ErrorNumber::DataLengthError)
        );
        assert_eq!(
            check(117, &[0, 2, 0, 0], false),
            Err(ErrorNumber::DataLengthError)
        );
        assert_eq!(
            check(116, &[0, 0x10, 0, 0], false),
            Err(ErrorNumber::DataRangeError)
        );
        assert_eq!(
            check(132, &[0, 0, 0, 0], false),
            Err(ErrorNumber::AccessError)
        );
        assert_eq!(check(7, &[3], true), Err(ErrorNumber::AccessError));
        assert_eq!(check(7, &[3], false), Ok(1));
        assert_eq!(check(14, &[0], false), Err(ErrorNumber::AccessError));
        assert_eq!(check(250, &[0, 0, 0], false), Err(ErrorNumber::AccessError));
        assert_eq!(check(64, &[], false), Err(ErrorNumber::DataLengthError));
        assert_eq!(check(64, &[1, 0], false), Ok(2));
        let mut m = [0u8; 8];
        m.put(2, 4, -2);
        assert_eq!(m.i32_at(2), -2);
        assert_eq!(m.u16_at(7), 0); // past the end reads 0
    }
}
