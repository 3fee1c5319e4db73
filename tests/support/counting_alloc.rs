//! Counting global allocator shared by the test binaries that prove code does not
//! allocate (included with `#[path]`: `crates/fpr-core/tests/common`,
//! `crates/fpr-sim/tests/flight.rs`). Counts the calls made on the current thread.
#![allow(dead_code, unsafe_code)]

/// The allocator: forwards to the system allocator, counts `alloc` and `realloc`.
pub struct Counting;

thread_local! {
    static ALLOCS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts calls on this thread.
unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: std::alloc::Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        unsafe { std::alloc::System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: std::alloc::Layout, n: usize) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        unsafe { std::alloc::System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made on this thread so far.
pub fn count() -> u64 {
    ALLOCS.with(|c| c.get())
}

/// Number of allocations `f` makes on this thread.
pub fn allocations<F: FnMut()>(mut f: F) -> u64 {
    let before = count();
    f();
    count() - before
}
