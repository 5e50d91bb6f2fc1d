//! Counts heap allocations per thread (a thread-local add each), so each role can report what
//! its steady-state loop thread allocated: the launch tests hold it to exactly what iceoryx2
//! 0.10 itself allocates (one small block per loaned sample), i.e. nothing of ours. Other
//! threads (the record writer) are not the loop, and are not counted.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

pub struct Counting;

thread_local! {
    // Const-initialised, no destructor: usable from inside the allocator.
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: forwards every call to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Allocations so far on this thread.
pub fn allocations() -> u64 {
    ALLOCATIONS.try_with(Cell::get).unwrap_or(0)
}

/// A steady-state window: allocations and samples sent between `start` and `finish`.
#[derive(Debug, Default, Clone, Copy)]
pub struct Window {
    start: Option<u64>,
    end: Option<u64>,
    pub ticks: u64,
    pub sends: u64,
}

/// The steady state starts after the warm-up (first samples, lazily sized buffers).
pub const STEADY_FROM: u64 = 20;

impl Window {
    /// Tick `k` of a process loop that sends `sends` samples per tick: the window opens at
    /// [`STEADY_FROM`] and counts from there.
    pub fn tick(&mut self, k: u64, sends: u64) {
        if k == STEADY_FROM {
            self.start = Some(allocations());
        }
        if self.start.is_some() {
            self.ticks += 1;
            self.sends += sends;
        }
    }

    /// The steady state is over (the loop ended): what came after is not counted.
    pub fn close(&mut self) {
        if self.end.is_none() {
            self.end = Some(allocations());
        }
    }

    /// Writes `alloc_<role>.json` into `dir`: ticks, samples sent, allocations (up to
    /// [`close`](Self::close), or now).
    pub fn write(&self, dir: &std::path::Path, role: &str) {
        let allocs = self.start.map_or(0, |s| self.end.unwrap_or_else(allocations) - s);
        let v = serde_json::json!({"role": role, "ticks": self.ticks, "sends": self.sends, "allocations": allocs});
        let _ = std::fs::write(dir.join(format!("alloc_{role}.json")), v.to_string());
    }
}
