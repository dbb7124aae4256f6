//! A bounds-checked little-endian reader over a message's bytes.

use super::NatNetError;

/// Reads little-endian fields from a byte slice; every read past the end is a typed error.
#[derive(Debug, Clone, Copy)]
pub struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// A reader at the start of `bytes`.
    #[must_use]
    pub const fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, pos: 0 }
    }

    /// Bytes read so far.
    #[must_use]
    pub const fn position(&self) -> usize {
        self.pos
    }

    /// Bytes not read yet.
    #[must_use]
    pub const fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    /// The next `n` bytes.
    ///
    /// # Errors
    /// Fewer than `n` left.
    pub fn bytes(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], NatNetError> {
        let rest = &self.bytes[self.pos..];
        if rest.len() < n {
            return Err(NatNetError::Truncated {
                what,
                at: self.pos,
                needed: n - rest.len(),
            });
        }
        self.pos += n;
        Ok(&rest[..n])
    }

    /// Skips `n` bytes.
    ///
    /// # Errors
    /// Fewer than `n` left.
    pub fn skip(&mut self, n: usize, what: &'static str) -> Result<(), NatNetError> {
        self.bytes(n, what).map(|_| ())
    }

    fn array<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], NatNetError> {
        let b = self.bytes(N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(b);
        Ok(a)
    }

    /// A `u8`.
    ///
    /// # Errors
    /// The end of the message.
    pub fn u8(&mut self, what: &'static str) -> Result<u8, NatNetError> {
        Ok(self.array::<1>(what)?[0])
    }

    /// A `u16`.
    ///
    /// # Errors
    /// The end of the message.
    pub fn u16(&mut self, what: &'static str) -> Result<u16, NatNetError> {
        self.array(what).map(u16::from_le_bytes)
    }

    /// An `i16`.
    ///
    /// # Errors
    /// The end of the message.
    pub fn i16(&mut self, what: &'static str) -> Result<i16, NatNetError> {
        self.array(what).map(i16::from_le_bytes)
    }

    /// A `u32`.
    ///
    /// # Errors
    /// The end of the message.
    pub fn u32(&mut self, what: &'static str) -> Result<u32, NatNetError> {
        self.array(what).map(u32::from_le_bytes)
    }

    /// An `i32`.
    ///
    /// # Errors
    /// The end of the message.
    pub fn i32(&mut self, what: &'static str) -> Result<i32, NatNetError> {
        self.array(what).map(i32::from_le_bytes)
    }

    /// A `u64`.
    ///
    /// # Errors
    /// The end of the message.
    pub fn u64(&mut self, what: &'static str) -> Result<u64, NatNetError> {
        self.array(what).map(u64::from_le_bytes)
    }

    /// An `f32`.
    ///
    /// # Errors
    /// The end of the message.
    pub fn f32(&mut self, what: &'static str) -> Result<f32, NatNetError> {
        self.array(what).map(f32::from_le_bytes)
    }

    /// An `f64`.
    ///
    /// # Errors
    /// The end of the message.
    pub fn f64(&mut self, what: &'static str) -> Result<f64, NatNetError> {
        self.array(what).map(f64::from_le_bytes)
    }

    /// `N` `f32`s.
    ///
    /// # Errors
    /// The end of the message.
    pub fn f32s<const N: usize>(&mut self, what: &'static str) -> Result<[f32; N], NatNetError> {
        let mut out = [0f32; N];
        for v in &mut out {
            *v = self.f32(what)?;
        }
        Ok(out)
    }

    /// A NUL-terminated string's bytes (without the NUL).
    ///
    /// # Errors
    /// No NUL before the end.
    pub fn cstr(&mut self, what: &'static str) -> Result<&'a [u8], NatNetError> {
        let rest = &self.bytes[self.pos..];
        let n = rest
            .iter()
            .position(|&b| b == 0)
            .ok_or(NatNetError::Unterminated { what })?;
        self.pos += n + 1;
        Ok(&rest[..n])
    }

    /// A count (`i32`) of entries of at least `min_entry_bytes` each: refused if negative or if
    /// the rest of the message could not hold that many.
    ///
    /// # Errors
    /// The end of the message, or a count that cannot be.
    pub fn count(
        &mut self,
        min_entry_bytes: usize,
        what: &'static str,
    ) -> Result<usize, NatNetError> {
        let count = self.i32(what)?;
        let n = usize::try_from(count).map_err(|_| NatNetError::BadCount { what, count })?;
        if n.saturating_mul(min_entry_bytes.max(1)) > self.remaining() {
            return Err(NatNetError::BadCount { what, count });
        }
        Ok(n)
    }

    /// Fails unless every byte was read.
    ///
    /// # Errors
    /// [`NatNetError::TrailingBytes`].
    pub fn finish(&self) -> Result<(), NatNetError> {
        match self.remaining() {
            0 => Ok(()),
            count => Err(NatNetError::TrailingBytes { count }),
        }
    }
}
