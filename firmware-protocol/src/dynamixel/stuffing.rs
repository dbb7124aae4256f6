//! Byte stuffing: inside the instruction's parameters every `FF FF FD` is followed by an extra `FD`,
//! so a header can never appear inside a packet.

/// Tracks how much of the `FF FF FD` pattern the last bytes formed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct Pattern(u8);

impl Pattern {
    /// Feeds one (unstuffed) byte; returns true when it completed `FF FF FD`.
    #[inline]
    pub(crate) fn feed(&mut self, byte: u8) -> bool {
        self.0 = match (self.0, byte) {
            (1 | 2, 0xFF) => 2,
            (_, 0xFF) => 1,
            (2, 0xFD) => 3,
            _ => 0,
        };
        if self.0 == 3 {
            self.0 = 0;
            true
        } else {
            false
        }
    }
}

/// Number of bytes `data` occupies on the wire once stuffed.
#[must_use]
pub fn stuffed_len(data: &[u8]) -> usize {
    let mut pattern = Pattern::default();
    data.len() + data.iter().filter(|&&b| pattern.feed(b)).count()
}

/// Un-stuffs `bytes` in place and returns the unstuffed length (never longer than the input).
///
/// Every `FD` that directly follows an `FF FF FD` is removed. A missing stuffing byte (a sender that
/// did not stuff) is tolerated: the bytes are kept as they are.
pub fn unstuff_in_place(bytes: &mut [u8]) -> usize {
    let mut pattern = Pattern::default();
    let mut after_pattern = false;
    let mut out = 0;
    for read in 0..bytes.len() {
        let byte = bytes[read];
        if after_pattern && byte == 0xFD {
            after_pattern = false;
            continue;
        }
        after_pattern = pattern.feed(byte);
        bytes[out] = byte;
        out += 1;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stuff(data: &[u8], out: &mut [u8]) -> usize {
        let mut pattern = Pattern::default();
        let mut n = 0;
        for &b in data {
            out[n] = b;
            n += 1;
            if pattern.feed(b) {
                out[n] = 0xFD;
                n += 1;
            }
        }
        n
    }

    #[test]
    fn reference_cases() {
        let cases: [(&[u8], &[u8]); 5] = [
            (&[0xFF, 0xFF, 0xFD, 0x00], &[0xFF, 0xFF, 0xFD, 0xFD, 0x00]),
            (&[0xFF, 0xFF, 0xFD, 0xFD], &[0xFF, 0xFF, 0xFD, 0xFD, 0xFD]),
            (&[0xFF, 0xFF, 0xFF, 0xFD], &[0xFF, 0xFF, 0xFF, 0xFD, 0xFD]),
            (
                &[0xFF, 0xFF, 0xFD, 0xFF, 0xFF, 0xFD],
                &[0xFF, 0xFF, 0xFD, 0xFD, 0xFF, 0xFF, 0xFD, 0xFD],
            ),
            (&[0xFF, 0xFD, 0xFD, 0x01], &[0xFF, 0xFD, 0xFD, 0x01]),
        ];
        for (plain, wire) in cases {
            let mut out = [0u8; 16];
            let n = stuff(plain, &mut out);
            assert_eq!(&out[..n], wire);
            assert_eq!(stuffed_len(plain), wire.len());
            let mut back = [0u8; 16];
            back[..n].copy_from_slice(wire);
            let m = unstuff_in_place(&mut back[..n]);
            assert_eq!(&back[..m], plain);
        }
    }

    #[test]
    fn exhaustive_round_trip_over_a_small_alphabet() {
        // Every sequence of up to 7 bytes from {00, FD, FF}: stuff then unstuff is the identity.
        let alphabet = [0x00u8, 0xFD, 0xFF];
        for len in 0..=7u32 {
            for code in 0..3usize.pow(len) {
                let mut plain = [0u8; 7];
                let mut c = code;
                for slot in plain.iter_mut().take(len as usize) {
                    *slot = alphabet[c % 3];
                    c /= 3;
                }
                let plain = &plain[..len as usize];
                let mut wire = [0u8; 16];
                let n = stuff(plain, &mut wire);
                // No header pattern survives on the wire.
                assert!(!wire[..n].windows(4).any(|w| w == [0xFF, 0xFF, 0xFD, 0x00]));
                let m = unstuff_in_place(&mut wire[..n]);
                assert_eq!(&wire[..m], plain);
            }
        }
    }
}
