//! CRC-16 of Dynamixel 2.0: polynomial 0x8005, initial value 0, no reflection, no final XOR.

/// Lookup table for the byte-at-a-time CRC, built at compile time.
const TABLE: [u16; 256] = build_table();

const fn build_table() -> [u16; 256] {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x8005
            } else {
                crc << 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
}

/// Continues a CRC over `bytes`, starting from `crc` (0 for a new packet).
///
/// Running the CRC in pieces gives the same value as one pass over the concatenation, which the Fast
/// Sync Read reply relies on: each device's block ends with the CRC of everything before it.
#[must_use]
pub fn crc16_update(mut crc: u16, bytes: &[u8]) -> u16 {
    for &byte in bytes {
        let index = usize::from((crc >> 8) as u8 ^ byte);
        crc = (crc << 8) ^ TABLE[index];
    }
    crc
}

/// The CRC-16 of `bytes` (header through last parameter, after stuffing).
#[must_use]
pub fn crc16(bytes: &[u8]) -> u16 {
    crc16_update(0, bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bit-at-a-time reference, to cross-check the table.
    fn crc16_bitwise(bytes: &[u8]) -> u16 {
        let mut crc: u16 = 0;
        for &b in bytes {
            crc ^= u16::from(b) << 8;
            for _ in 0..8 {
                crc = if crc & 0x8000 != 0 {
                    (crc << 1) ^ 0x8005
                } else {
                    crc << 1
                };
            }
        }
        crc
    }

    #[test]
    fn table_matches_bitwise_for_every_single_byte_and_a_ramp() {
        for b in 0..=255u8 {
            assert_eq!(crc16(&[b]), crc16_bitwise(&[b]));
        }
        let ramp: [u8; 300] = core::array::from_fn(|i| (i * 7 + 3) as u8);
        assert_eq!(crc16(&ramp), crc16_bitwise(&ramp));
    }

    #[test]
    fn e_manual_ping_crc() {
        // FF FF FD 00 01 03 00 01 → CRC 0x4E19, sent 19 4E.
        assert_eq!(
            crc16(&[0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x03, 0x00, 0x01]),
            0x4E19
        );
    }

    #[test]
    fn split_update_equals_one_pass() {
        let data = [0xFF, 0xFF, 0xFD, 0x00, 0xFE, 0x09, 0x00, 0x82, 0x84, 0x00];
        for cut in 0..=data.len() {
            let (a, b) = data.split_at(cut);
            assert_eq!(crc16_update(crc16(a), b), crc16(&data));
        }
    }
}
