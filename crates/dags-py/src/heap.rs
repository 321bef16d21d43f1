//! Hands the heap's free pages back to the system after each mapped keyframe (glibc only).
//!
//! Every mapping iteration allocates and frees render and gradient buffers of up to a few MB.
//! glibc raises its mmap threshold to the largest block freed, so these come from the heap
//! afterwards, and the free holes they leave between longer-lived blocks stay resident: over a
//! 2000-frame run that grew RSS by ~7 % with the engine's own state flat (docs/mapping.md,
//! budget). `malloc_trim(0)` returns those pages (madvise) at a cost of well under a
//! millisecond per keyframe. Other allocators need nothing here.

#[cfg(all(target_os = "linux", target_env = "gnu"))]
pub fn release_free_pages() {
    // SAFETY: malloc_trim takes no pointers and only walks glibc's own free lists.
    unsafe {
        libc::malloc_trim(0);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
pub fn release_free_pages() {}
