//! Carry a pure CAN state machine (master or drives) over a [`CanTransport`]: drain what
//! arrived, step, send, flush. One call per control period.

use crate::can::{CanFrame, CanTransport, TransportError};
use std::time::Duration;

/// Reusable buffers for [`exchange`].
#[derive(Debug, Default)]
pub struct LinkBuffers {
    pub rx: Vec<CanFrame>,
    pub tx: Vec<CanFrame>,
}

/// Drain `transport` into `bufs.rx`, call `step(now, rx, tx)`, send `tx` and flush. Returns
/// the number of frames received. A send error stops the sends of this period (the
/// transport counts what it dropped) and is returned.
pub fn exchange<T, F>(transport: &mut T, now: Duration, bufs: &mut LinkBuffers, step: F) -> Result<usize, TransportError>
where
    T: CanTransport + ?Sized,
    F: FnOnce(Duration, &[CanFrame], &mut Vec<CanFrame>),
{
    exchange_observed(transport, now, bufs, |_, _| {}, step)
}

/// [`exchange`], handing every frame received to `observe` with the transport it came from,
/// as it is read (to take the transport's receive time of it, say).
pub fn exchange_observed<T, O, F>(
    transport: &mut T,
    now: Duration,
    bufs: &mut LinkBuffers,
    mut observe: O,
    step: F,
) -> Result<usize, TransportError>
where
    T: CanTransport + ?Sized,
    O: FnMut(&T, &CanFrame),
    F: FnOnce(Duration, &[CanFrame], &mut Vec<CanFrame>),
{
    bufs.rx.clear();
    bufs.tx.clear();
    while let Some(f) = transport.try_recv()? {
        observe(transport, &f);
        bufs.rx.push(f);
    }
    step(now, &bufs.rx, &mut bufs.tx);
    for f in &bufs.tx {
        transport.send(f)?;
    }
    transport.flush()?;
    Ok(bufs.rx.len())
}
