//! CAN frames and the cannelloni codec: validated constructors, the test vector of
//! docs/protocols.md, Test vectors, encode → decode round trips from a deterministic generator,
//! malformed packets refused.

use cohort_io::can::cannelloni::{decode_packet, encode_packet, CannelloniError, PacketHeader};
use cohort_io::can::frame::{CAN_EFF_FLAG, CAN_ERR_FLAG, CAN_RTR_FLAG};
use cohort_io::can::{fuzz_cannelloni, CanFrame, FrameError};

/// xorshift64*: deterministic, no dependency.
struct Gen(u64);
impl Gen {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next() as u8).collect()
    }
    fn frame(&mut self) -> CanFrame {
        const FD_LENS: [usize; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];
        let classic_len = self.below(9) as usize;
        let data = self.bytes(classic_len);
        match self.below(6) {
            0 | 1 => CanFrame::new(self.below(0x800) as u16, &data).unwrap(),
            2 => CanFrame::new_extended(self.below(0x2000_0000) as u32, &data).unwrap(),
            3 => CanFrame::new_remote(self.below(0x800) as u32, self.below(2) == 1, self.below(9) as u8).unwrap(),
            4 => CanFrame::new_error(self.below(0x2000_0000) as u32, &self.bytes(8)).unwrap(),
            _ => {
                let len = FD_LENS[self.below(16) as usize];
                CanFrame::new_fd(self.below(0x800) as u32, self.below(2) == 1, &self.bytes(len), self.below(4) as u8).unwrap()
            }
        }
    }
}

#[test]
fn frame_constructors_validate() {
    assert_eq!(CanFrame::new(0x800, &[]), Err(FrameError::IdOutOfRange(0x800)));
    assert_eq!(CanFrame::new(0x7FF, &[0; 9]), Err(FrameError::TooLong(9)));
    assert!(CanFrame::new(0x7FF, &[0; 8]).is_ok());
    assert_eq!(CanFrame::new_extended(0x2000_0000, &[]), Err(FrameError::IdOutOfRange(0x2000_0000)));
    assert_eq!(CanFrame::new_remote(0x123, false, 9), Err(FrameError::InvalidRemote));
    assert_eq!(CanFrame::new_fd(0x123, false, &[0; 9], 0), Err(FrameError::InvalidFdLength(9)));
    assert_eq!(CanFrame::new_fd(0x123, false, &[0; 65], 0), Err(FrameError::TooLong(65)));
    assert_eq!(CanFrame::new_fd(0x123, false, &[0; 12], 0x04), Err(FrameError::InvalidFdFlags(0x04)));
    assert_eq!(CanFrame::from_id_word(CAN_RTR_FLAG | CAN_ERR_FLAG, &[]), Err(FrameError::ConflictingFlags));

    let f = CanFrame::new_extended(0x1234_5678, &[1, 2, 3]).unwrap();
    assert_eq!((f.id(), f.id_word(), f.is_extended(), f.data()), (0x1234_5678, 0x9234_5678, true, &[1u8, 2, 3][..]));
    assert_eq!(f.std_id(), None);
    let r = CanFrame::new_remote(0x601, false, 8).unwrap();
    assert_eq!((r.is_remote(), r.len(), r.data().len(), r.id_word()), (true, 8, 0, 0x601 | CAN_RTR_FLAG));
    let d = CanFrame::new_fd(0x10, true, &[7; 64], 0x01).unwrap();
    assert_eq!((d.is_fd(), d.len(), d.fd_flags(), d.id_word()), (true, 64, 1, 0x10 | CAN_EFF_FLAG));
    assert_eq!(CanFrame::new(0x181, &[1]).unwrap().std_id(), Some(0x181));
}

#[test]
fn cannelloni_test_vector() {
    let f = CanFrame::new(0x123, &[0x11, 0x22]).unwrap();
    let mut bytes = Vec::new();
    encode_packet(0, &[f], &mut bytes).unwrap();
    assert_eq!(bytes, [0x02, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x01, 0x23, 0x02, 0x11, 0x22]);
    let mut back = Vec::new();
    assert_eq!(decode_packet(&bytes, &mut back), Ok(PacketHeader { seq_no: 0, count: 1 }));
    assert_eq!(back, [f]);
}

#[test]
fn cannelloni_fd_rtr_and_extended_layout() {
    let fd = CanFrame::new_fd(0x42, false, &[0xAA; 12], 0x01).unwrap();
    let rtr = CanFrame::new_remote(0x1ABCDE, true, 4).unwrap();
    let mut bytes = Vec::new();
    encode_packet(7, &[fd, rtr], &mut bytes).unwrap();
    let mut want = vec![0x02, 0x00, 0x07, 0x00, 0x02, 0x00, 0x00, 0x00, 0x42, 0x80 | 12, 0x01];
    want.extend_from_slice(&[0xAA; 12]);
    // RTR: id word with EFF | RTR, length 4, no data section.
    want.extend_from_slice(&[0xC0, 0x1A, 0xBC, 0xDE, 0x04]);
    assert_eq!(bytes, want);
    let mut back = Vec::new();
    decode_packet(&bytes, &mut back).unwrap();
    assert_eq!(back, [fd, rtr]);
    // The kernel's CANFD_FDF bit in the flags byte is accepted and dropped.
    let mut with_fdf = bytes.clone();
    with_fdf[10] |= 0x04;
    let mut again = Vec::new();
    decode_packet(&with_fdf, &mut again).unwrap();
    assert_eq!(again, [fd, rtr]);
}

#[test]
fn cannelloni_round_trip_generated() {
    let mut g = Gen(0x9E37_79B9_7F4A_7C15);
    let mut bytes = Vec::new();
    let mut back = Vec::new();
    let mut total = 0;
    for packet in 0..2000u32 {
        let frames: Vec<CanFrame> = (0..g.below(40)).map(|_| g.frame()).collect();
        encode_packet(packet as u8, &frames, &mut bytes).unwrap();
        back.clear();
        let h = decode_packet(&bytes, &mut back).unwrap();
        assert_eq!(h, PacketHeader { seq_no: packet as u8, count: frames.len() as u16 });
        assert_eq!(back, frames, "packet {packet}");
        total += frames.len();
    }
    assert!(total > 30_000);
}

#[test]
fn cannelloni_malformed_rejected() {
    let good = {
        let mut b = Vec::new();
        encode_packet(1, &[CanFrame::new(0x123, &[0x11, 0x22]).unwrap(), CanFrame::new(0x7FF, &[]).unwrap()], &mut b).unwrap();
        b
    };
    let sentinel = CanFrame::new(0x1, &[9]).unwrap();
    let cases: Vec<(Vec<u8>, CannelloniError)> = vec![
        (vec![], CannelloniError::TooShort(0)),
        (vec![2, 0, 0, 0], CannelloniError::TooShort(4)),
        (
            {
                let mut b = good.clone();
                b[0] = 1;
                b
            },
            CannelloniError::BadVersion(1),
        ),
        (
            {
                let mut b = good.clone();
                b[1] = 1;
                b
            },
            CannelloniError::BadOpCode(1),
        ),
        (good[..good.len() - 1].to_vec(), CannelloniError::Truncated { frame: 1 }),
        (good[..8].to_vec(), CannelloniError::Truncated { frame: 0 }),
        (
            {
                let mut b = good.clone();
                b[4] = 3;
                b
            },
            CannelloniError::Truncated { frame: 2 },
        ),
        (
            {
                let mut b = good.clone();
                b.push(0);
                b
            },
            CannelloniError::TrailingBytes(1),
        ),
        (
            {
                let mut b = good.clone();
                b[4] = 1;
                b
            },
            CannelloniError::TrailingBytes(5),
        ),
        // Classic length 9.
        (vec![2, 0, 0, 0, 1, 0, 0, 1, 0x23, 9, 0, 0, 0, 0, 0, 0, 0, 0, 0], CannelloniError::BadLength { frame: 0, len: 9 }),
        // FD length 13 (no DLC encodes it), FD length 65.
        (
            {
                let mut b = vec![2, 0, 0, 0, 1, 0, 0, 1, 0x23, 0x80 | 13, 0];
                b.extend([0; 13]);
                b
            },
            CannelloniError::BadLength { frame: 0, len: 0x8D },
        ),
        (
            {
                let mut b = vec![2, 0, 0, 0, 1, 0, 0, 1, 0x23, 0x80 | 65, 0];
                b.extend([0; 65]);
                b
            },
            CannelloniError::BadLength { frame: 0, len: 0xC1 },
        ),
        // Standard id over 0x7FF.
        (vec![2, 0, 0, 0, 1, 0, 0, 0x08, 0x00, 0], CannelloniError::BadFrame { frame: 0, error: FrameError::IdOutOfRange(0x800) }),
        // RTR + ERR.
        (vec![2, 0, 0, 0, 1, 0x60, 0, 0, 1, 0], CannelloniError::BadFrame { frame: 0, error: FrameError::ConflictingFlags }),
        // FD with RTR.
        (vec![2, 0, 0, 0, 1, 0x40, 0, 0, 1, 0x80, 0], CannelloniError::BadFrame { frame: 0, error: FrameError::InvalidRemote }),
        // Unknown FD flag bit.
        (vec![2, 0, 0, 0, 1, 0, 0, 0, 1, 0x80, 0x10], CannelloniError::BadFrame { frame: 0, error: FrameError::InvalidFdFlags(0x10) }),
    ];
    for (bytes, want) in cases {
        let mut out = vec![sentinel];
        assert_eq!(decode_packet(&bytes, &mut out), Err(want), "{bytes:02X?}");
        assert_eq!(out, [sentinel], "a refused packet adds no frames");
    }
    // An empty DATA packet is valid (cannelloni ignores it).
    let mut out = Vec::new();
    assert_eq!(decode_packet(&[2, 0, 5, 0, 0], &mut out), Ok(PacketHeader { seq_no: 5, count: 0 }));
}

#[test]
fn fuzz_cannelloni_never_panics() {
    let mut g = Gen(12345);
    let mut bytes = Vec::new();
    for i in 0..20_000 {
        let data = if i % 2 == 0 {
            let n = g.below(80) as usize;
            let mut b = g.bytes(n);
            if b.len() >= 2 {
                b[0] = 2;
                b[1] = 0;
            }
            b
        } else {
            // Mutate a valid packet: flip a byte, cut, or extend.
            let frames: Vec<CanFrame> = (0..g.below(5)).map(|_| g.frame()).collect();
            encode_packet(g.next() as u8, &frames, &mut bytes).unwrap();
            let mut b = bytes.clone();
            match g.below(3) {
                0 if !b.is_empty() => {
                    let k = g.below(b.len() as u64) as usize;
                    b[k] ^= 1 << g.below(8);
                }
                1 => b.truncate(g.below(b.len() as u64 + 1) as usize),
                _ => b.push(g.next() as u8),
            }
            b
        };
        fuzz_cannelloni(&data);
    }
}
