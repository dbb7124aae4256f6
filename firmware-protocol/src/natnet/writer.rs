//! A little-endian writer into a caller's buffer, for the encoders.

use super::{NatNetError, HEADER_LEN, MAX_DATAGRAM};

/// Writes little-endian fields into a byte buffer; a write past its end is a typed error.
#[derive(Debug)]
pub struct Writer<'a> {
    buf: &'a mut [u8],
    pos: usize,
}

impl<'a> Writer<'a> {
    /// A writer at the start of `buf`.
    pub fn new(buf: &'a mut [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    /// Bytes written.
    #[must_use]
    pub const fn position(&self) -> usize {
        self.pos
    }

    /// Writes `b`.
    ///
    /// # Errors
    /// The buffer is full.
    pub fn bytes(&mut self, b: &[u8]) -> Result<(), NatNetError> {
        let end = self.pos + b.len();
        let dst = self
            .buf
            .get_mut(self.pos..end)
            .ok_or(NatNetError::BufferTooSmall { needed: end })?;
        dst.copy_from_slice(b);
        self.pos = end;
        Ok(())
    }

    /// Writes `n` zero bytes.
    ///
    /// # Errors
    /// The buffer is full.
    pub fn zeros(&mut self, n: usize) -> Result<(), NatNetError> {
        for _ in 0..n {
            self.bytes(&[0])?;
        }
        Ok(())
    }

    /// A `u8`.
    ///
    /// # Errors
    /// The buffer is full.
    pub fn u8(&mut self, v: u8) -> Result<(), NatNetError> {
        self.bytes(&[v])
    }
    /// A `u16`.
    ///
    /// # Errors
    /// The buffer is full.
    pub fn u16(&mut self, v: u16) -> Result<(), NatNetError> {
        self.bytes(&v.to_le_bytes())
    }
    /// An `i16`.
    ///
    /// # Errors
    /// The buffer is full.
    pub fn i16(&mut self, v: i16) -> Result<(), NatNetError> {
        self.bytes(&v.to_le_bytes())
    }
    /// A `u32`.
    ///
    /// # Errors
    /// The buffer is full.
    pub fn u32(&mut self, v: u32) -> Result<(), NatNetError> {
        self.bytes(&v.to_le_bytes())
    }
    /// An `i32`.
    ///
    /// # Errors
    /// The buffer is full.
    pub fn i32(&mut self, v: i32) -> Result<(), NatNetError> {
        self.bytes(&v.to_le_bytes())
    }
    /// A `u64`.
    ///
    /// # Errors
    /// The buffer is full.
    pub fn u64(&mut self, v: u64) -> Result<(), NatNetError> {
        self.bytes(&v.to_le_bytes())
    }
    /// An `f32`.
    ///
    /// # Errors
    /// The buffer is full.
    pub fn f32(&mut self, v: f32) -> Result<(), NatNetError> {
        self.bytes(&v.to_le_bytes())
    }
    /// An `f64`.
    ///
    /// # Errors
    /// The buffer is full.
    pub fn f64(&mut self, v: f64) -> Result<(), NatNetError> {
        self.bytes(&v.to_le_bytes())
    }
    /// `f32`s.
    ///
    /// # Errors
    /// The buffer is full.
    pub fn f32s(&mut self, v: &[f32]) -> Result<(), NatNetError> {
        v.iter().try_for_each(|x| self.f32(*x))
    }
    /// A string and its NUL.
    ///
    /// # Errors
    /// The buffer is full.
    pub fn cstr(&mut self, s: &[u8]) -> Result<(), NatNetError> {
        self.bytes(s)?;
        self.u8(0)
    }

    /// Reserves an `i32` to be patched later (a section's byte size); returns its offset.
    ///
    /// # Errors
    /// The buffer is full.
    pub fn reserve_i32(&mut self) -> Result<usize, NatNetError> {
        let at = self.pos;
        self.i32(0)?;
        Ok(at)
    }

    /// Writes the bytes since `at + 4` as the `i32` reserved at `at`.
    pub fn patch_size(&mut self, at: usize) {
        let size = i32::try_from(self.pos - at - 4).unwrap_or(i32::MAX);
        self.buf[at..at + 4].copy_from_slice(&size.to_le_bytes());
    }

    /// Writes a message header with `id` (its length patched by
    /// [`finish_message`](Self::finish_message)).
    ///
    /// # Errors
    /// The buffer is full.
    pub fn header(&mut self, id: u16) -> Result<(), NatNetError> {
        self.u16(id)?;
        self.u16(0)
    }

    /// Patches the header's payload length (the header is at the start); returns the
    /// message's length.
    ///
    /// # Errors
    /// A payload longer than a `u16` or a datagram holds.
    pub fn finish_message(self) -> Result<usize, NatNetError> {
        let payload = self.pos - HEADER_LEN;
        let len = u16::try_from(payload)
            .ok()
            .filter(|_| self.pos <= MAX_DATAGRAM)
            .ok_or(NatNetError::Oversized {
                len: self.pos,
                max: MAX_DATAGRAM,
            })?;
        self.buf[2..4].copy_from_slice(&len.to_le_bytes());
        Ok(self.pos)
    }
}
