//! A global allocator for stage processes that keeps the 1 kHz path off the heap.
//!
//! iceoryx2 0.10 allocates one small reference-counted block (48 bytes, an `Rc` in
//! `ChunkMutSharedState::new`) for every sample a publisher loans, and frees it when the sample
//! is sent. Everything else on the cyclic path of a stage allocates nothing. [`CyclicAlloc`]
//! recycles such small blocks through a per-thread free list in front of the system allocator:
//! after warm-up the per-cycle loan takes a block from the list and the send puts it back, so
//! the cycle never reaches `malloc` (no lock, no system call, no page fault, O(1)).
//!
//! It also counts the calls that do reach the system allocator, which is how the
//! no-allocation tests measure: `CyclicAlloc::system_allocations()` must not move during
//! cycles after warm-up.
//!
//! ```ignore
//! #[global_allocator]
//! static ALLOC: touchplan_runtime::alloc::CyclicAlloc = touchplan_runtime::alloc::CyclicAlloc;
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

/// Blocks up to this size (and alignment up to 16) are recycled.
pub const SMALL_BLOCK: usize = 64;
const SMALL_ALIGN: usize = 16;
const CACHE_LEN: usize = 32;

static SYSTEM_ALLOCS: AtomicU64 = AtomicU64::new(0);
static RECYCLED: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // Const-initialised and without destructors: accessing them never allocates. Blocks left
    // in the cache of an ending thread are leaked (at most CACHE_LEN * 64 bytes per thread).
    static CACHE: Cell<[*mut u8; CACHE_LEN]> = const { Cell::new([std::ptr::null_mut(); CACHE_LEN]) };
    static CACHED: Cell<usize> = const { Cell::new(0) };
    static THREAD_SYSTEM_ALLOCS: Cell<u64> = const { Cell::new(0) };
    static THREAD_ALLOCS: Cell<u64> = const { Cell::new(0) };
}

fn count_request() {
    THREAD_ALLOCS.set(THREAD_ALLOCS.get() + 1);
}

fn count_system() {
    SYSTEM_ALLOCS.fetch_add(1, Ordering::Relaxed);
    THREAD_SYSTEM_ALLOCS.set(THREAD_SYSTEM_ALLOCS.get() + 1);
}

fn small_layout() -> Layout {
    // SAFETY: 64 is non-zero, 16 is a power of two, and 64 is a multiple of 16.
    unsafe { Layout::from_size_align_unchecked(SMALL_BLOCK, SMALL_ALIGN) }
}

fn is_small(layout: &Layout) -> bool {
    layout.size() <= SMALL_BLOCK && layout.align() <= SMALL_ALIGN
}

/// The recycling, counting allocator (see the module docs).
#[derive(Debug, Default, Clone, Copy)]
pub struct CyclicAlloc;

impl CyclicAlloc {
    /// Calls that reached the system allocator (alloc and realloc) since start.
    pub fn system_allocations() -> u64 {
        SYSTEM_ALLOCS.load(Ordering::Relaxed)
    }

    /// Calls from the calling thread that reached the system allocator (what a test of one
    /// thread's cyclic path counts: other threads, e.g. a test harness's, do not disturb it).
    pub fn thread_system_allocations() -> u64 {
        THREAD_SYSTEM_ALLOCS.get()
    }

    /// Every allocation request (alloc and realloc) from the calling thread, recycled or not:
    /// what a library's no-allocation test counts (a library allocates nothing at all, not even
    /// a block this allocator would recycle).
    pub fn thread_allocations() -> u64 {
        THREAD_ALLOCS.get()
    }

    /// Small allocations served from the free list since start.
    pub fn recycled_allocations() -> u64 {
        RECYCLED.load(Ordering::Relaxed)
    }
}

// SAFETY: small blocks are always obtained from and returned to `System` with the same
// `small_layout()`, whichever thread frees them; every other request is forwarded unchanged.
unsafe impl GlobalAlloc for CyclicAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_request();
        if is_small(&layout) {
            let n = CACHED.get();
            if n > 0 {
                let mut cache = CACHE.get();
                let p = cache[n - 1];
                cache[n - 1] = std::ptr::null_mut();
                CACHE.set(cache);
                CACHED.set(n - 1);
                RECYCLED.fetch_add(1, Ordering::Relaxed);
                return p;
            }
            count_system();
            // SAFETY: non-zero size layout.
            return unsafe { System.alloc(small_layout()) };
        }
        count_system();
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if is_small(&layout) {
            let n = CACHED.get();
            if n < CACHE_LEN {
                let mut cache = CACHE.get();
                cache[n] = ptr;
                CACHE.set(cache);
                CACHED.set(n + 1);
                return;
            }
            // SAFETY: small blocks were allocated with small_layout().
            unsafe { System.dealloc(ptr, small_layout()) };
            return;
        }
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: new_size is non-zero and does not overflow when rounded (caller's contract).
        let new_layout = unsafe { Layout::from_size_align_unchecked(new_size, layout.align()) };
        if is_small(&layout) || is_small(&new_layout) {
            // Moving between the two worlds: allocate, copy, free.
            // SAFETY: both layouts valid; regions do not overlap.
            unsafe {
                let new = self.alloc(new_layout);
                if !new.is_null() {
                    std::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size));
                    self.dealloc(ptr, layout);
                }
                return new;
            }
        }
        count_request();
        count_system();
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}
