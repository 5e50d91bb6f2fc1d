//! What one ping or pong carries: a sequence number and three `CLOCK_MONOTONIC` stamps, written
//! into the fields of a real runtime message, so that our path moves exactly the bytes a run
//! moves. The raw iceoryx2 path and UDP move the same number of bytes (and, for UDP, the very
//! same bytes); only where the stamps sit differs.

use cohort_msgs::{CommandMsg, SensorMsg, TickMsg};
use iceoryx2::prelude::ZeroCopySend;

/// The stamps of one round trip. The pinger fills `seq` and `sent`; the echo adds when it
/// received the ping and when it sent the pong.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stamps {
    pub seq: u64,
    pub sent: u64,
    pub echo_received: u64,
    pub echo_sent: u64,
}

/// A runtime message type the benchmark can carry its stamps in.
pub trait Wire: std::fmt::Debug + Copy + ZeroCopySend + 'static {
    /// The type's name, for the report.
    const NAME: &'static str;
    fn put(m: &mut Self, s: &Stamps);
    fn get(m: &Self) -> Stamps;

    /// The all-zero message (valid for every message type: `#[repr(C)]` integers and floats).
    fn zeroed() -> Self {
        // SAFETY: every message type is plain `#[repr(C)]` data of integers and floats, for
        // which all-zero bits are a valid value (the runtime's `Outlet::send_with` relies on
        // the same fact).
        unsafe { std::mem::zeroed() }
    }
}

/// `CommandMsg`, the agent's answer: the stamps go where a run puts them (`sensor_stamp_ns` is
/// what it answers, `stamp_ns` when it was sent, `compute_ns` the time in between).
impl Wire for CommandMsg {
    const NAME: &'static str = "CommandMsg";
    fn put(m: &mut Self, s: &Stamps) {
        m.tick = s.seq;
        m.sensor_stamp_ns = s.sent;
        m.stamp_ns = s.echo_sent;
        m.compute_ns = s.echo_sent.saturating_sub(s.echo_received);
    }
    fn get(m: &Self) -> Stamps {
        Stamps { seq: m.tick, sent: m.sensor_stamp_ns, echo_received: m.stamp_ns.saturating_sub(m.compute_ns), echo_sent: m.stamp_ns }
    }
}

/// `SensorMsg`, the plant's sensing (the largest message): `stamp_ns` carries the ping's stamp,
/// the echo's two go bit for bit into the first sensed values.
impl Wire for SensorMsg {
    const NAME: &'static str = "SensorMsg";
    fn put(m: &mut Self, s: &Stamps) {
        m.tick = s.seq;
        m.stamp_ns = s.sent;
        m.sensed[0] = f64::from_bits(s.echo_received);
        m.sensed[1] = f64::from_bits(s.echo_sent);
    }
    fn get(m: &Self) -> Stamps {
        Stamps { seq: m.tick, sent: m.stamp_ns, echo_received: m.sensed[0].to_bits(), echo_sent: m.sensed[1].to_bits() }
    }
}

/// `TickMsg`, the scheduler's release (the smallest message): the release stamp, then the masks.
impl Wire for TickMsg {
    const NAME: &'static str = "TickMsg";
    fn put(m: &mut Self, s: &Stamps) {
        m.tick = s.seq;
        m.release_ns = s.sent;
        m.safe_mask = s.echo_received;
        m.apply_mask = s.echo_sent;
    }
    fn get(m: &Self) -> Stamps {
        Stamps { seq: m.tick, sent: m.release_ns, echo_received: m.safe_mask, echo_sent: m.apply_mask }
    }
}

/// The raw iceoryx2 payload: as many bytes as the message, 8-aligned like it, stamps first.
pub type RawPayload<const WORDS: usize> = [u64; WORDS];

pub fn put_raw<const W: usize>(p: &mut RawPayload<W>, s: &Stamps) {
    p[0] = s.seq;
    p[1] = s.sent;
    p[2] = s.echo_received;
    p[3] = s.echo_sent;
}

pub fn get_raw<const W: usize>(p: &RawPayload<W>) -> Stamps {
    Stamps { seq: p[0], sent: p[1], echo_received: p[2], echo_sent: p[3] }
}

/// The bytes of a message, as UDP sends them.
pub fn bytes<T: Wire>(m: &T) -> &[u8] {
    // SAFETY: `T` is `#[repr(C)]` plain data without implicit padding (every message declares
    // its `_pad` fields), so all `size_of::<T>()` bytes are initialised.
    unsafe { std::slice::from_raw_parts((m as *const T).cast::<u8>(), std::mem::size_of::<T>()) }
}

/// The bytes of a message, as UDP receives into them.
pub fn bytes_mut<T: Wire>(m: &mut T) -> &mut [u8] {
    // SAFETY: as in [`bytes`]; any bit pattern is a valid value of integers and floats.
    unsafe { std::slice::from_raw_parts_mut((m as *mut T).cast::<u8>(), std::mem::size_of::<T>()) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<T: Wire>() {
        let s = Stamps { seq: 7, sent: 1_000, echo_received: 2_500, echo_sent: 3_000 };
        let mut m = T::zeroed();
        T::put(&mut m, &s);
        assert_eq!(T::get(&m), s, "{}", T::NAME);
        // UDP moves the bytes: a copy through them reads back the same.
        let mut n = T::zeroed();
        bytes_mut(&mut n).copy_from_slice(bytes(&m));
        assert_eq!(T::get(&n), s);
    }

    #[test]
    fn stamps_survive_every_message_type() {
        round_trip::<CommandMsg>();
        round_trip::<SensorMsg>();
        round_trip::<TickMsg>();
        let mut r: RawPayload<22> = [0; 22];
        let s = Stamps { seq: 1, sent: 2, echo_received: 3, echo_sent: 4 };
        put_raw(&mut r, &s);
        assert_eq!(get_raw(&r), s);
    }

    #[test]
    fn messages_have_no_implicit_padding() {
        // Sum of the fields' sizes equals the type's size, so `bytes` reads initialised memory.
        assert_eq!(
            std::mem::size_of::<CommandMsg>(),
            4 * 8 + 2 * 4 + 4 * 8 + 4 * 4 + 8 + std::mem::size_of::<cohort_msgs::PublicationMsg>()
        );
        assert_eq!(std::mem::size_of::<cohort_msgs::PublicationMsg>(), 8 + 9 * 8 + 2 * 4);
        assert_eq!(std::mem::size_of::<SensorMsg>(), 2 * 8 + 2 * 4 + 16 * 8 + 3 * 8 + 2 * 4);
        assert_eq!(std::mem::size_of::<TickMsg>(), 6 * 8 + 2 * 4);
    }
}
