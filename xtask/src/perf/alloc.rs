//! A counting global allocator: live and peak heap bytes of the whole `xtask` process, so that
//! `cargo xtask bench` can report the memory of a world per stone exactly (the resident set of
//! the process, which glibc does not shrink after frees, is reported next to it by
//! [`crate::perf::sys`]).
//!
//! The counters are two relaxed atomics updated on every allocation and free. That is a few
//! nanoseconds per allocation; the step loop of the simulator allocates little in steady state,
//! so timings are not affected measurably (a bed step takes milliseconds).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Bytes currently allocated.
static LIVE: AtomicUsize = AtomicUsize::new(0);
/// Largest value of [`LIVE`] since the last [`reset_peak`].
static PEAK: AtomicUsize = AtomicUsize::new(0);
/// Allocations (and reallocations) made so far.
static COUNT: AtomicUsize = AtomicUsize::new(0);

/// The system allocator with live/peak byte counters.
pub struct CountingAllocator;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[inline]
fn counted() {
    COUNT.fetch_add(1, Ordering::Relaxed);
}

#[inline]
fn grow(bytes: usize) {
    let live = LIVE.fetch_add(bytes, Ordering::Relaxed) + bytes;
    PEAK.fetch_max(live, Ordering::Relaxed);
}

#[inline]
fn shrink(bytes: usize) {
    LIVE.fetch_sub(bytes, Ordering::Relaxed);
}

// SAFETY: every method forwards to `System` with the caller's layout unchanged and only updates
// counters, so the `GlobalAlloc` contract of `System` carries over.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded with the caller's (non-zero-size) layout.
        let ptr = unsafe { System.alloc(layout) };
        if !ptr.is_null() {
            counted();
            grow(layout.size());
        }
        ptr
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: as `alloc`.
        let ptr = unsafe { System.alloc_zeroed(layout) };
        if !ptr.is_null() {
            counted();
            grow(layout.size());
        }
        ptr
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` was allocated by `System` with `layout` (through this allocator).
        unsafe { System.dealloc(ptr, layout) };
        shrink(layout.size());
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: `ptr`/`layout` come from this allocator; `new_size` is the caller's.
        let new = unsafe { System.realloc(ptr, layout, new_size) };
        if !new.is_null() {
            counted();
            if new_size >= layout.size() {
                grow(new_size - layout.size());
            } else {
                shrink(layout.size() - new_size);
            }
        }
        new
    }
}

/// Heap bytes allocated now.
pub fn live_bytes() -> usize {
    LIVE.load(Ordering::Relaxed)
}

/// Largest heap size since the last [`reset_peak`], bytes.
pub fn peak_bytes() -> usize {
    PEAK.load(Ordering::Relaxed)
}

/// Allocations and reallocations made by the whole process so far (every thread).
pub fn allocations() -> usize {
    COUNT.load(Ordering::Relaxed)
}

/// Starts a new peak measurement from the current heap size.
pub fn reset_peak() {
    PEAK.store(LIVE.load(Ordering::Relaxed), Ordering::Relaxed);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_a_large_allocation_and_its_release() {
        let before = live_bytes();
        reset_peak();
        let buffer = vec![1u8; 1 << 24];
        // Other test threads allocate too, so compare with a margin far below the 16 MiB.
        assert!(live_bytes() + (1 << 20) >= before + (1 << 24));
        assert!(peak_bytes() >= before + (1 << 23));
        drop(buffer);
        assert!(live_bytes() < before + (1 << 23));
    }
}
