//! `dyret decode`: turn captured bus bytes into one JSON object per line per packet, plus one line
//! per dropped span, for hardware developers sniffing the servo bus or the IMU line.
//!
//! Input is hex (whitespace, line breaks and commas anywhere, optional `0x` before a byte) or raw
//! bytes. Each protocol module offers `decode_all(bytes, emit)` with the same "dropped" line format:
//! `{"kind":"dropped","offset":N,"length":N,"reason":"bad_crc"|…,"bytes":[…]}`.

pub mod dynamixel;
pub mod xbus;

use std::io::Write;

/// Which wire format the bytes are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    /// Dynamixel 2.0 (servo bus, both directions).
    Dynamixel,
    /// Xbus (the Xsens MTi-30).
    Xbus,
}

/// Why hex text could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HexError {
    /// A character that is not a hex digit, whitespace, a comma or a `0x` prefix.
    #[error("bad hex digit {found:?} at line {line}, column {column} (character {index})")]
    BadDigit {
        /// The character found.
        found: char,
        /// 1-based line.
        line: usize,
        /// 1-based column (in characters).
        column: usize,
        /// 0-based index in characters from the start of the input.
        index: usize,
    },
    /// The input ends in the middle of a byte.
    #[error("odd number of hex digits: the last byte, starting at line {line}, column {column}, has one digit")]
    OddDigits {
        /// 1-based line of the lone digit.
        line: usize,
        /// 1-based column of the lone digit.
        column: usize,
    },
}

/// Why `dyret decode` failed.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// The hex input is malformed.
    #[error("reading hex input: {0}")]
    Hex(#[from] HexError),
    /// Writing the output failed.
    #[error("writing output: {0}")]
    Io(#[from] std::io::Error),
}

/// Parses hex text: whitespace, line breaks and commas are ignored anywhere (even inside a byte);
/// `0x`/`0X` is skipped where a byte starts.
pub fn parse_hex(text: &str) -> Result<Vec<u8>, HexError> {
    let mut out = Vec::with_capacity(text.len() / 2);
    let mut high: Option<(u8, usize, usize)> = None;
    let (mut line, mut column) = (1usize, 0usize);
    let mut chars = text.chars().enumerate().peekable();
    while let Some((index, c)) = chars.next() {
        column += 1;
        if c == '\n' {
            line += 1;
            column = 0;
            continue;
        }
        if c.is_whitespace() || c == ',' {
            continue;
        }
        if c == '0' && high.is_none() && matches!(chars.peek(), Some((_, 'x' | 'X'))) {
            chars.next();
            column += 1;
            continue;
        }
        let Some(digit) = c.to_digit(16) else {
            return Err(HexError::BadDigit {
                found: c,
                line,
                column,
                index,
            });
        };
        // to_digit(16) is below 16, so it fits a nibble.
        let digit = digit as u8;
        match high.take() {
            None => high = Some((digit, line, column)),
            Some((h, _, _)) => out.push(h << 4 | digit),
        }
    }
    match high {
        Some((_, line, column)) => Err(HexError::OddDigits { line, column }),
        None => Ok(out),
    }
}

/// Decodes `input` (hex text unless `raw`) and writes one JSON line per packet or dropped span.
/// Returns the number of lines written.
pub fn run(
    protocol: Protocol,
    raw: bool,
    input: &[u8],
    out: &mut dyn Write,
) -> Result<usize, DecodeError> {
    let bytes = if raw {
        input.to_vec()
    } else {
        parse_hex(&String::from_utf8_lossy(input))?
    };
    let mut lines = 0usize;
    let mut io_error = None;
    let mut emit = |value: serde_json::Value| {
        if io_error.is_some() {
            return;
        }
        let result = serde_json::to_writer(&mut *out, &value)
            .map_err(std::io::Error::from)
            .and_then(|()| out.write_all(b"\n"));
        match result {
            Ok(()) => lines += 1,
            Err(e) => io_error = Some(e),
        }
    };
    match protocol {
        Protocol::Dynamixel => dynamixel::decode_all(&bytes, &mut emit),
        Protocol::Xbus => xbus::decode_all(&bytes, &mut emit),
    }
    if let Some(e) = io_error {
        return Err(e.into());
    }
    out.flush()?;
    Ok(lines)
}

/// The "dropped" line shared by every protocol.
pub fn dropped_line(offset: u64, reason: &str, bytes: &[u8]) -> serde_json::Value {
    serde_json::json!({
        "kind": "dropped",
        "offset": offset,
        "length": bytes.len(),
        "reason": reason,
        "bytes": bytes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_with_whitespace_prefixes_and_breaks_anywhere() {
        assert_eq!(
            parse_hex("FF FF FD 00\n01 03 00 01 19 4E\n"),
            Ok(vec![0xFF, 0xFF, 0xFD, 0, 1, 3, 0, 1, 0x19, 0x4E])
        );
        assert_eq!(parse_hex("0xff,0XfF 0x0a"), Ok(vec![0xFF, 0xFF, 0x0A]));
        assert_eq!(parse_hex("f\nf  f\tf"), Ok(vec![0xFF, 0xFF]));
        assert_eq!(parse_hex("FFFD00"), Ok(vec![0xFF, 0xFD, 0x00]));
        assert_eq!(parse_hex("00 00"), Ok(vec![0, 0]));
        assert_eq!(parse_hex(" \n "), Ok(vec![]));
    }

    #[test]
    fn bad_digit_names_its_position() {
        let err = parse_hex("FF FF\nFD 0G").unwrap_err();
        assert_eq!(
            err,
            HexError::BadDigit {
                found: 'G',
                line: 2,
                column: 5,
                index: 10
            }
        );
        assert_eq!(
            err.to_string(),
            "bad hex digit 'G' at line 2, column 5 (character 10)"
        );
        // "0x" only counts where a byte starts.
        assert!(matches!(
            parse_hex("F0x1"),
            Err(HexError::BadDigit {
                found: 'x',
                column: 3,
                ..
            })
        ));
        assert_eq!(
            parse_hex("FF F"),
            Err(HexError::OddDigits { line: 1, column: 4 })
        );
    }

    #[test]
    fn xbus_goes_through_the_same_frame() {
        let mut out = Vec::new();
        // GoToConfig, then two bytes of noise.
        let lines = run(Protocol::Xbus, false, b"FA FF 30 00 D1 00 13", &mut out).unwrap();
        assert_eq!(lines, 2);
        let text = String::from_utf8(out).unwrap();
        let mut it = text
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap());
        let frame = it.next().unwrap();
        assert_eq!(frame["kind"], "frame");
        assert_eq!(frame["mid"], 0x30);
        assert_eq!(frame["message"], "go_to_config");
        let dropped = it.next().unwrap();
        assert_eq!(dropped["kind"], "dropped");
        assert_eq!(dropped["offset"], 5);
        assert_eq!(dropped["bytes"], serde_json::json!([0, 0x13]));
    }
}
