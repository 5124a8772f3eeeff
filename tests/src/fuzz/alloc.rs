//! The worker's allocator: the system's, counting live heap bytes and their peak, and refusing
//! (so the process aborts, a crash the driver sees) any allocation that would take the live
//! heap past twice the harness's memory limit, before the machine runs out.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
static BASE: AtomicUsize = AtomicUsize::new(0);
const REFUSE_ABOVE_BYTES: usize = 2 * super::MEMORY_LIMIT_BYTES;

/// Install with `#[global_allocator] static A: Counting = Counting;` in the binary.
pub struct Counting;

// SAFETY: every call goes to the system allocator unchanged; only the counters are added, and
// a refused allocation returns null as the contract allows.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        counted(layout, || unsafe { System.alloc(layout) })
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        counted(layout, || unsafe { System.alloc_zeroed(layout) })
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let old = layout.size();
        if new_size > old && !reserve(new_size - old) {
            return std::ptr::null_mut();
        }
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if p.is_null() {
            if new_size > old {
                LIVE.fetch_sub(new_size - old, Ordering::Relaxed);
            }
        } else if new_size < old {
            LIVE.fetch_sub(old - new_size, Ordering::Relaxed);
        }
        p
    }
}

/// Runs a system allocation of `layout` if the live heap may grow by it, counting it.
fn counted(layout: Layout, allocate: impl FnOnce() -> *mut u8) -> *mut u8 {
    if !reserve(layout.size()) {
        return std::ptr::null_mut();
    }
    let p = allocate();
    if p.is_null() {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }
    p
}

/// Counts `bytes` more as live unless that passes the refusal line.
fn reserve(bytes: usize) -> bool {
    let before = LIVE.fetch_add(bytes, Ordering::Relaxed);
    let now = before.saturating_add(bytes);
    if now > REFUSE_ABOVE_BYTES || before.checked_add(bytes).is_none() {
        LIVE.fetch_sub(bytes, Ordering::Relaxed);
        PEAK.fetch_max(now, Ordering::Relaxed);
        return false;
    }
    PEAK.fetch_max(now, Ordering::Relaxed);
    true
}

/// Starts a new peak from the heap live now.
pub fn reset_peak() {
    let live = LIVE.load(Ordering::Relaxed);
    BASE.store(live, Ordering::Relaxed);
    PEAK.store(live, Ordering::Relaxed);
}

/// How far the live heap rose above where it was at the last [`reset_peak`] (a refused
/// request included).
pub fn peak_bytes() -> usize {
    PEAK.load(Ordering::Relaxed).saturating_sub(BASE.load(Ordering::Relaxed))
}
