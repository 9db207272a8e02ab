//! OMG CDR (XCDR version 1, plain), as ROS 2 serializes messages: a 4-byte encapsulation
//! header (`00 01 00 00`: CDR little endian), then the fields in order, each primitive aligned
//! to its size relative to the start of the data after the header, strings as a `u32` length
//! counting the terminating NUL, the bytes and the NUL, sequences as a `u32` count and the
//! elements. The writer appends to a reused buffer; the reader checks every bound.

/// The encapsulation header of CDR little endian.
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// The encapsulation header of CDR big endian.
pub const CDR_BE: [u8; 4] = [0x00, 0x00, 0x00, 0x00];

/// Longest string the reader takes (bytes).
pub const MAX_STRING: usize = 4096;

/// Appends CDR little endian to a buffer.
pub struct CdrWriter<'a> {
    out: &'a mut Vec<u8>,
    origin: usize,
}

impl<'a> CdrWriter<'a> {
    /// Clears `out` and writes the encapsulation header.
    pub fn new(out: &'a mut Vec<u8>) -> Self {
        out.clear();
        out.extend_from_slice(&CDR_LE);
        Self { out, origin: 4 }
    }

    fn align(&mut self, n: usize) {
        let pos = self.out.len() - self.origin;
        let pad = (n - pos % n) % n;
        self.out.resize(self.out.len() + pad, 0);
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    /// A `string`.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.out.extend_from_slice(s.as_bytes());
        self.out.push(0);
    }

    /// A `float64[]`.
    pub fn f64_seq(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        for x in v {
            self.f64(*x);
        }
    }
}

/// Why CDR data could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    /// Shorter than the encapsulation header.
    #[error("{0} bytes: shorter than the 4-byte CDR header")]
    NoHeader(usize),
    /// An encapsulation other than plain CDR (little or big endian).
    #[error("encapsulation {0:02x?} is not plain CDR (00 00 or 00 01)")]
    Encapsulation([u8; 2]),
    /// The data ends inside a field.
    #[error("the data ends at byte {at} inside {what}")]
    Truncated {
        /// Where.
        at: usize,
        /// Which field.
        what: &'static str,
    },
    /// A string is too long, has no NUL, or is not UTF-8.
    #[error("bad string in {0}")]
    BadString(&'static str),
}

/// Reads CDR (either byte order).
pub struct CdrReader<'a> {
    data: &'a [u8],
    pos: usize,
    little: bool,
}

impl<'a> CdrReader<'a> {
    /// Checks the encapsulation header.
    pub fn new(data: &'a [u8]) -> Result<Self, CdrError> {
        if data.len() < 4 {
            return Err(CdrError::NoHeader(data.len()));
        }
        let little = match [data[0], data[1]] {
            [0x00, 0x01] => true,
            [0x00, 0x00] => false,
            other => return Err(CdrError::Encapsulation(other)),
        };
        Ok(Self {
            data: &data[4..],
            pos: 0,
            little,
        })
    }

    fn take<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], CdrError> {
        self.pos = self.pos.div_ceil(N) * N;
        let end = self.pos + N;
        let bytes = self.data.get(self.pos..end).ok_or(CdrError::Truncated {
            at: self.pos + 4,
            what,
        })?;
        self.pos = end;
        let mut b = [0u8; N];
        b.copy_from_slice(bytes);
        if !self.little {
            b.reverse();
        }
        Ok(b)
    }

    /// An `int32`.
    pub fn i32(&mut self, what: &'static str) -> Result<i32, CdrError> {
        self.take::<4>(what).map(i32::from_le_bytes)
    }

    /// A `uint32`.
    pub fn u32(&mut self, what: &'static str) -> Result<u32, CdrError> {
        self.take::<4>(what).map(u32::from_le_bytes)
    }

    /// A `float64`.
    pub fn f64(&mut self, what: &'static str) -> Result<f64, CdrError> {
        self.take::<8>(what).map(f64::from_le_bytes)
    }

    /// A `string` (at most [`MAX_STRING`] bytes).
    pub fn string(&mut self, what: &'static str) -> Result<&'a str, CdrError> {
        let n = self.u32(what)? as usize;
        if n == 0 || n > MAX_STRING + 1 {
            return Err(CdrError::BadString(what));
        }
        let bytes = self
            .data
            .get(self.pos..self.pos + n)
            .ok_or(CdrError::Truncated {
                at: self.pos + 4,
                what,
            })?;
        self.pos += n;
        let (text, nul) = bytes.split_at(n - 1);
        if nul != [0] {
            return Err(CdrError::BadString(what));
        }
        std::str::from_utf8(text).map_err(|_| CdrError::BadString(what))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_aligned_from_the_end_of_the_header() {
        let mut buf = Vec::new();
        let mut w = CdrWriter::new(&mut buf);
        w.i32(-2);
        w.string("ab"); // length 3, then "ab\0": the data ends at 4 + 4 + 3 = 11
        w.f64(1.5); // aligned to 16 (counted from the end of the header)
        assert_eq!(
            buf,
            [
                0, 1, 0, 0, // header
                0xfe, 0xff, 0xff, 0xff, // -2
                3, 0, 0, 0, b'a', b'b', 0, // "ab"
                0, 0, 0, 0, 0, // pad: the data is at 11, a float64 goes at 16
                0, 0, 0, 0, 0, 0, 0xf8, 0x3f, // 1.5
            ]
        );
        let mut r = CdrReader::new(&buf).expect("header");
        assert_eq!(r.i32("a").expect("i32"), -2);
        assert_eq!(r.string("b").expect("string"), "ab");
        assert_eq!(r.f64("c").expect("f64"), 1.5);
    }

    #[test]
    fn big_endian_is_read_too() {
        let mut be = CDR_BE.to_vec();
        be.extend_from_slice(&7u32.to_be_bytes());
        be.extend_from_slice(&[0; 4]);
        be.extend_from_slice(&2.5f64.to_be_bytes());
        let mut r = CdrReader::new(&be).expect("header");
        assert_eq!(r.u32("n").expect("u32"), 7);
        assert_eq!(r.f64("x").expect("f64"), 2.5);
    }

    #[test]
    fn bad_data_is_refused_not_panicked_on() {
        assert_eq!(CdrReader::new(&[0, 1]).err(), Some(CdrError::NoHeader(2)));
        assert!(matches!(
            CdrReader::new(&[0, 7, 0, 0]).err(),
            Some(CdrError::Encapsulation(_))
        ));
        let mut r = CdrReader::new(&[0, 1, 0, 0, 1, 2]).expect("header");
        assert!(matches!(r.u32("x"), Err(CdrError::Truncated { .. })));
        // A string whose length runs past the data, one without its NUL, a huge one.
        for body in [
            &[9u8, 0, 0, 0, b'a'][..],
            &[2, 0, 0, 0, b'a', b'b'][..],
            &[0xff, 0xff, 0xff, 0x7f][..],
            &[0, 0, 0, 0][..],
        ] {
            let mut d = CDR_LE.to_vec();
            d.extend_from_slice(body);
            let mut r = CdrReader::new(&d).expect("header");
            assert!(r.string("s").is_err(), "{body:?}");
        }
    }
}
