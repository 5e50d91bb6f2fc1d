//! A lock-free single-producer single-consumer ring of fixed-width rows of `f64`: the control
//! loop pushes a row without allocating, locking or a system call; a writer thread drains it.
//! A full ring drops the row and counts it — the loop never waits for the disk.

use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

struct Shared {
    width: usize,
    rows: usize,
    slots: Box<[UnsafeCell<f64>]>,
    /// Rows pushed and rows popped so far (64-bit: they never wrap); `head − tail` wait.
    head: AtomicU64,
    tail: AtomicU64,
    dropped: AtomicU64,
    closed: AtomicBool,
}

// SAFETY: there is exactly one producer and one consumer (`row_ring` makes one of each; neither
// is `Clone`, and `push`/`pop` take `&mut self`). A slot is written only by the producer while
// it is free (`head − tail < rows`), and read only by the consumer after the producer
// published it (`head` stored with Release, loaded with Acquire); the consumer frees it by
// storing `tail` with Release, which the producer loads with Acquire. The counters are
// 64-bit and never wrap.
unsafe impl Sync for Shared {}

/// The loop's end of the ring.
pub struct RowProducer(Arc<Shared>);

/// The writer's end of the ring.
pub struct RowConsumer(Arc<Shared>);

/// A ring of `rows` rows of `width` values, allocated once.
pub fn row_ring(width: usize, rows: usize) -> (RowProducer, RowConsumer) {
    let rows = rows.max(1);
    let slots = (0..width * rows).map(|_| UnsafeCell::new(0.0)).collect();
    let shared = Arc::new(Shared {
        width,
        rows,
        slots,
        head: AtomicU64::new(0),
        tail: AtomicU64::new(0),
        dropped: AtomicU64::new(0),
        closed: AtomicBool::new(false),
    });
    (RowProducer(shared.clone()), RowConsumer(shared))
}

impl RowProducer {
    /// Queues `row` (its first `width` values; missing ones are NaN). `false`: the ring was
    /// full and the row was dropped (counted). Never blocks, never allocates.
    pub fn push(&mut self, row: &[f64]) -> bool {
        let ok = self.push_or_keep(row);
        if !ok {
            self.0.dropped.fetch_add(1, Ordering::Relaxed);
        }
        ok
    }

    /// As [`RowProducer::push`], but a full ring is not counted as a drop: the caller keeps
    /// the row and tries again.
    pub fn push_or_keep(&mut self, row: &[f64]) -> bool {
        let s = &*self.0;
        let head = s.head.load(Ordering::Relaxed);
        if head - s.tail.load(Ordering::Acquire) >= s.rows as u64 {
            return false;
        }
        let base = (head % s.rows as u64) as usize * s.width;
        for k in 0..s.width {
            // SAFETY: the slot is free (see `Shared`), and only this producer writes it.
            unsafe { *s.slots[base + k].get() = row.get(k).copied().unwrap_or(f64::NAN) };
        }
        s.head.store(head + 1, Ordering::Release);
        true
    }

    /// Counts a row the caller could not queue at all.
    pub fn count_dropped(&self) {
        self.0.dropped.fetch_add(1, Ordering::Relaxed);
    }

    /// No more rows will come: the consumer ends once it has drained the ring.
    pub fn close(&self) {
        self.0.closed.store(true, Ordering::Release);
    }

    pub fn dropped(&self) -> u64 {
        self.0.dropped.load(Ordering::Relaxed)
    }
}

impl Drop for RowProducer {
    fn drop(&mut self) {
        self.close();
    }
}

impl RowConsumer {
    pub fn width(&self) -> usize {
        self.0.width
    }

    /// Takes the oldest waiting row into `out` (at least `width` long); `false`: none waiting.
    pub fn pop(&mut self, out: &mut [f64]) -> bool {
        let s = &*self.0;
        let tail = s.tail.load(Ordering::Relaxed);
        if tail == s.head.load(Ordering::Acquire) {
            return false;
        }
        let base = (tail % s.rows as u64) as usize * s.width;
        for (k, o) in out.iter_mut().enumerate().take(s.width) {
            // SAFETY: the producer published this slot (Acquire above) and will not touch it
            // until `tail` moves past it.
            *o = unsafe { *s.slots[base + k].get() };
        }
        s.tail.store(tail + 1, Ordering::Release);
        true
    }

    /// The producer closed the ring (or is gone) and every row was taken.
    pub fn finished(&self) -> bool {
        let s = &*self.0;
        s.closed.load(Ordering::Acquire) && s.tail.load(Ordering::Relaxed) == s.head.load(Ordering::Acquire)
    }

    pub fn dropped(&self) -> u64 {
        self.0.dropped.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_come_out_in_order_and_a_full_ring_drops_and_counts() {
        let (mut p, mut c) = row_ring(2, 3);
        for k in 0..3 {
            assert!(p.push(&[k as f64, -(k as f64)]));
        }
        assert!(!p.push(&[9.0, 9.0]), "full");
        assert_eq!(p.dropped(), 1);
        let mut out = [0.0; 2];
        for k in 0..3 {
            assert!(c.pop(&mut out));
            assert_eq!(out, [k as f64, -(k as f64)]);
        }
        assert!(!c.pop(&mut out));
        assert!(p.push(&[5.0]), "room again; a short row is padded with NaN");
        assert!(c.pop(&mut out) && out[0] == 5.0 && out[1].is_nan());
        assert!(!c.finished());
        drop(p);
        assert!(c.finished(), "closed and drained");
    }

    #[test]
    fn a_producer_and_a_consumer_on_two_threads_lose_nothing_that_fits() {
        let (mut p, mut c) = row_ring(3, 64);
        let n = 200_000u64;
        let writer = std::thread::spawn(move || {
            let mut k = 0u64;
            while k < n {
                if p.push(&[k as f64, 2.0 * k as f64, 3.0 * k as f64]) {
                    k += 1;
                } else {
                    std::hint::spin_loop();
                }
            }
            p.dropped()
        });
        let mut out = [0.0; 3];
        let mut next = 0u64;
        while !c.finished() {
            if c.pop(&mut out) {
                assert_eq!(out, [next as f64, 2.0 * next as f64, 3.0 * next as f64], "row {next} torn or out of order");
                next += 1;
            }
        }
        let dropped = writer.join().unwrap();
        assert_eq!(next, n);
        assert_eq!(dropped, c.dropped());
    }
}
