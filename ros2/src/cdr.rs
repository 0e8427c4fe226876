//! OMG CDR (XCDR1) little-endian, as ROS 2 puts it on the wire: a 4-byte
//! encapsulation header (`00 01 00 00` = CDR_LE), then the fields in order,
//! each primitive aligned to its size (at most 8) counted from the end of
//! the header; strings are a `u32` length including the terminating NUL,
//! the bytes and the NUL; sequences a `u32` count and the elements; fixed
//! arrays the elements only.
//!
//! The reader faces the network: every length is checked against what is
//! left before anything is allocated, and every error names the field.

/// The CDR_LE encapsulation header.
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Why bytes are not the message they claim to be.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    #[error("{len} bytes are too short for the 4-byte CDR encapsulation header")]
    NoHeader { len: usize },
    #[error(
        "encapsulation {0:02x?} is not CDR little-endian (00 01); big-endian and XCDR2 payloads are not supported"
    )]
    Encapsulation([u8; 2]),
    #[error("truncated at `{field}`: needs {need} bytes at offset {offset}, {have} left")]
    Truncated {
        field: &'static str,
        offset: usize,
        need: usize,
        have: usize,
    },
    #[error("`{field}` is not a valid string: {why}")]
    BadString {
        field: &'static str,
        why: &'static str,
    },
    #[error("`{field}` = {value}: {why}")]
    Invalid {
        field: &'static str,
        value: String,
        why: String,
    },
}

/// Writes one CDR_LE message.
#[derive(Debug, Clone)]
pub struct Writer {
    buf: Vec<u8>,
}

impl Default for Writer {
    fn default() -> Self {
        Self::with_capacity(64)
    }
}

impl Writer {
    /// A writer with room for `n` bytes of payload.
    pub fn with_capacity(n: usize) -> Self {
        let mut buf = Vec::with_capacity(n + 4);
        buf.extend_from_slice(&CDR_LE);
        Self { buf }
    }

    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - 4;
        let pad = (n - pos % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    pub fn i8(&mut self, v: i8) {
        self.buf.push(v as u8);
    }
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }
    pub fn u16(&mut self, v: u16) {
        self.align(2);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn i64(&mut self, v: i64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// A sequence's element count.
    pub fn len(&mut self, n: usize) {
        self.u32(n as u32);
    }
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    /// `uint8[]` / `byte[]`.
    pub fn bytes(&mut self, b: &[u8]) {
        self.len(b.len());
        self.buf.extend_from_slice(b);
    }
    /// `uint8[N]`.
    pub fn raw(&mut self, b: &[u8]) {
        self.buf.extend_from_slice(b);
    }
    /// `float64[]`.
    pub fn f64s(&mut self, v: &[f64]) {
        self.len(v.len());
        for x in v {
            self.f64(*x);
        }
    }
    /// `float64[N]`.
    pub fn f64_array(&mut self, v: &[f64]) {
        for x in v {
            self.f64(*x);
        }
    }
    /// `string[]`.
    pub fn strings(&mut self, v: &[String]) {
        self.len(v.len());
        for s in v {
            self.string(s);
        }
    }
    /// The message, header included.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// Reads one CDR_LE message.
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    /// The payload after the header.
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// Checks the encapsulation header.
    pub fn new(bytes: &'a [u8]) -> Result<Self, CdrError> {
        if bytes.len() < 4 {
            return Err(CdrError::NoHeader { len: bytes.len() });
        }
        if bytes[0..2] != CDR_LE[0..2] {
            return Err(CdrError::Encapsulation([bytes[0], bytes[1]]));
        }
        Ok(Self {
            buf: &bytes[4..],
            pos: 0,
        })
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn take(&mut self, field: &'static str, n: usize) -> Result<&'a [u8], CdrError> {
        let have = self.remaining();
        if n > have {
            return Err(CdrError::Truncated {
                field,
                offset: self.pos + 4,
                need: n,
                have,
            });
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn align(&mut self, field: &'static str, n: usize) -> Result<(), CdrError> {
        let pad = (n - self.pos % n) % n;
        self.take(field, pad).map(|_| ())
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], CdrError> {
        self.align(field, N.min(8))?;
        let s = self.take(field, N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }

    pub fn u8(&mut self, field: &'static str) -> Result<u8, CdrError> {
        Ok(self.take(field, 1)?[0])
    }
    pub fn i8(&mut self, field: &'static str) -> Result<i8, CdrError> {
        Ok(self.take(field, 1)?[0] as i8)
    }
    pub fn bool(&mut self, field: &'static str) -> Result<bool, CdrError> {
        match self.u8(field)? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(CdrError::Invalid {
                field,
                value: v.to_string(),
                why: "a bool is 0 or 1".into(),
            }),
        }
    }
    pub fn u16(&mut self, field: &'static str) -> Result<u16, CdrError> {
        self.array::<2>(field).map(u16::from_le_bytes)
    }
    pub fn u32(&mut self, field: &'static str) -> Result<u32, CdrError> {
        self.array::<4>(field).map(u32::from_le_bytes)
    }
    pub fn i32(&mut self, field: &'static str) -> Result<i32, CdrError> {
        self.array::<4>(field).map(i32::from_le_bytes)
    }
    pub fn i64(&mut self, field: &'static str) -> Result<i64, CdrError> {
        self.array::<8>(field).map(i64::from_le_bytes)
    }
    pub fn f64(&mut self, field: &'static str) -> Result<f64, CdrError> {
        self.array::<8>(field).map(f64::from_le_bytes)
    }

    /// A sequence's element count, checked against the bytes left
    /// (`min_size`: the smallest encoding of one element).
    pub fn len(&mut self, field: &'static str, min_size: usize) -> Result<usize, CdrError> {
        let n = self.u32(field)? as usize;
        let need = n.saturating_mul(min_size.max(1));
        if need > self.remaining() && min_size > 0 {
            return Err(CdrError::Truncated {
                field,
                offset: self.pos + 4,
                need,
                have: self.remaining(),
            });
        }
        Ok(n)
    }

    pub fn string(&mut self, field: &'static str) -> Result<String, CdrError> {
        let n = self.u32(field)? as usize;
        if n == 0 {
            // Some writers send an empty string as length 0.
            return Ok(String::new());
        }
        let s = self.take(field, n)?;
        let (body, nul) = s.split_at(n - 1);
        if nul[0] != 0 {
            return Err(CdrError::BadString {
                field,
                why: "no terminating NUL",
            });
        }
        String::from_utf8(body.to_vec()).map_err(|_| CdrError::BadString {
            field,
            why: "not UTF-8",
        })
    }

    /// `uint8[]`, borrowed.
    pub fn bytes(&mut self, field: &'static str) -> Result<&'a [u8], CdrError> {
        let n = self.len(field, 1)?;
        self.take(field, n)
    }
    /// `uint8[N]`.
    pub fn raw<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], CdrError> {
        let s = self.take(field, N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }
    /// `float64[]`.
    pub fn f64s(&mut self, field: &'static str) -> Result<Vec<f64>, CdrError> {
        let n = self.len(field, 8)?;
        (0..n).map(|_| self.f64(field)).collect()
    }
    /// `float64[N]`.
    pub fn f64_array<const N: usize>(&mut self, field: &'static str) -> Result<[f64; N], CdrError> {
        let mut a = [0.0; N];
        for x in &mut a {
            *x = self.f64(field)?;
        }
        Ok(a)
    }
    /// `string[]`.
    pub fn strings(&mut self, field: &'static str) -> Result<Vec<String>, CdrError> {
        let n = self.len(field, 4)?;
        (0..n).map(|_| self.string(field)).collect()
    }
    /// A sequence of `n` nested elements read by `f`.
    pub fn seq<T>(
        &mut self,
        field: &'static str,
        min_size: usize,
        mut f: impl FnMut(&mut Self) -> Result<T, CdrError>,
    ) -> Result<Vec<T>, CdrError> {
        let n = self.len(field, min_size)?;
        (0..n).map(|_| f(self)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_align_to_their_size_after_the_header() {
        let mut w = Writer::default();
        w.u8(7);
        w.f64(1.5);
        w.string("ab");
        w.u16(3);
        let b = w.finish();
        assert_eq!(&b[..4], &CDR_LE);
        // u8 at 0, padding to 8, f64 at 8..16, u32 len 3 at 16, "ab\0" at 20..23, pad, u16 at 24.
        assert_eq!(b.len(), 4 + 26);
        assert_eq!(b[4], 7);
        assert_eq!(&b[12..20], &1.5f64.to_le_bytes());
        assert_eq!(&b[20..24], &3u32.to_le_bytes());
        assert_eq!(&b[24..27], b"ab\0");
        let mut r = Reader::new(&b).expect("header");
        assert_eq!(r.u8("a").expect("u8"), 7);
        assert_eq!(r.f64("b").expect("f64"), 1.5);
        assert_eq!(r.string("c").expect("string"), "ab");
        assert_eq!(r.u16("d").expect("u16"), 3);
        assert_eq!(r.remaining(), 0);
    }

    #[test]
    fn lengths_beyond_the_payload_are_refused_before_allocating() {
        let mut w = Writer::default();
        w.u32(u32::MAX);
        let b = w.finish();
        let err = Reader::new(&b).and_then(|mut r| r.f64s("Image.data"));
        assert!(
            matches!(
                err,
                Err(CdrError::Truncated {
                    field: "Image.data",
                    ..
                })
            ),
            "{err:?}"
        );
        assert!(matches!(
            Reader::new(&[0, 0, 0, 0]),
            Err(CdrError::Encapsulation([0, 0]))
        ));
        assert!(matches!(
            Reader::new(&[0, 1]),
            Err(CdrError::NoHeader { len: 2 })
        ));
    }

    #[test]
    fn strings_need_their_nul_and_utf8() {
        for (bytes, why) in [
            (&[2u8, 0, 0, 0, b'a', b'b'][..], "no terminating NUL"),
            (&[2u8, 0, 0, 0, 0xff, 0][..], "not UTF-8"),
        ] {
            let mut b = CDR_LE.to_vec();
            b.extend_from_slice(bytes);
            let e = Reader::new(&b).and_then(|mut r| r.string("name"));
            assert_eq!(e, Err(CdrError::BadString { field: "name", why }));
        }
    }
}
