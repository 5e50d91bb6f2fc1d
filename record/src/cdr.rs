//! OMG CDR, little endian, as ROS 2 serialises messages: a 4-byte encapsulation header
//! (`00 01 00 00`), then each primitive aligned to its own size counted from the end of the
//! header; strings and sequences are a `u32` length first (a string's counts its NUL).

/// Encodes one message into a reused buffer (no allocation once it has grown).
pub struct CdrWriter<'a> {
    buf: &'a mut Vec<u8>,
}

const HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

impl<'a> CdrWriter<'a> {
    /// Clears `buf` and starts a message in it.
    pub fn new(buf: &'a mut Vec<u8>) -> Self {
        buf.clear();
        buf.extend_from_slice(&HEADER);
        CdrWriter { buf }
    }

    fn align(&mut self, n: usize) {
        let at = self.buf.len() - HEADER.len();
        self.buf.resize(self.buf.len() + (n - at % n) % n, 0);
    }

    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn f32(&mut self, v: f32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }

    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.u8(u8::from(v))
    }

    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }

    /// A sequence's length; its elements follow.
    pub fn len(&mut self, n: usize) -> &mut Self {
        self.u32(n as u32)
    }
}

/// Reads the `float64`s of a message whose body is nothing else (a record channel's).
pub fn read_f64s(msg: &[u8], out: &mut Vec<f64>) -> Result<(), CdrError> {
    let body = msg.strip_prefix(&HEADER).ok_or(CdrError::Header)?;
    if body.len() % 8 != 0 {
        return Err(CdrError::Length(body.len()));
    }
    out.clear();
    out.extend(body.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().expect("chunks of 8"))));
    Ok(())
}

/// A message that is not a little-endian CDR body of `float64`s.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CdrError {
    #[error("not a little-endian CDR message (encapsulation header)")]
    Header,
    #[error("CDR body of {0} bytes is not a whole number of float64")]
    Length(usize),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_are_aligned_from_the_end_of_the_header() {
        let mut buf = Vec::new();
        CdrWriter::new(&mut buf).u8(7).f64(1.5).string("ab").u32(3);
        let mut want = vec![0, 1, 0, 0, 7, 0, 0, 0, 0, 0, 0, 0];
        want.extend_from_slice(&1.5f64.to_le_bytes());
        want.extend_from_slice(&[3, 0, 0, 0, b'a', b'b', 0, 0]);
        want.extend_from_slice(&[3, 0, 0, 0]);
        assert_eq!(buf, want);
    }

    #[test]
    fn float64_bodies_read_back() {
        let mut buf = Vec::new();
        CdrWriter::new(&mut buf).f64(1.0).f64(f64::NAN).f64(-0.0);
        let mut v = Vec::new();
        read_f64s(&buf, &mut v).unwrap();
        assert_eq!(v.len(), 3);
        assert!(v[1].is_nan() && v[2].to_bits() == (-0.0f64).to_bits());
        assert_eq!(read_f64s(&buf[1..], &mut v), Err(CdrError::Header));
        assert_eq!(read_f64s(&buf[..9], &mut v), Err(CdrError::Length(5)));
    }
}
