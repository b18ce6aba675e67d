//! The learner's heap: glibc's `malloc` told to keep what the process frees.
//!
//! Every TRPO update allocates and frees the same batch-sized buffers (observations, the
//! policy's outputs, log-probabilities, the Fisher product's kept activations): 8,000 Door rows
//! are several MiB. With glibc's defaults a freed buffer above the mmap threshold goes back
//! to the kernel, and so does free memory at the top of the heap beyond the trim threshold,
//! so the next update takes its pages again through page faults that zero them. On this
//! project's Door update that was about a fifth of the learner's time
//! (`dail bench --only trpo/update/door`: ≈ 20 % less on two threads, 23 % on one;
//! BENCHMARKS.md, "the learner keeps freed heap memory").
//!
//! [`keep_freed_memory`] raises both thresholds once at process start. It changes where
//! buffers live, never what is computed in them: results are the same to the bit. The cost
//! is that the process holds on to its peak heap until it exits (the learner's peak is tens
//! of MiB). On other C libraries it does nothing.

/// Requests at or below this size come from the heap, never from a fresh `mmap`.
pub const MMAP_THRESHOLD_BYTES: i32 = 256 << 20;
/// Free memory at the top of the heap is returned to the kernel only beyond this.
pub const TRIM_THRESHOLD_BYTES: i32 = 1 << 30;

/// Makes `malloc` keep freed memory for reuse (see the module docs); call once at process
/// start, before the first update. Returns whether the C library took both settings (`false`
/// where it has no `mallopt`).
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only changes malloc's tunables; both values are in its range.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

#[cfg(all(test, target_os = "linux", target_env = "gnu"))]
mod tests {
    use super::*;

    /// Minor page faults of the calling thread so far.
    fn thread_minor_faults() -> i64 {
        // SAFETY: getrusage writes one `rusage` into the zeroed struct it is given.
        let mut u: libc::rusage = unsafe { std::mem::zeroed() };
        assert_eq!(unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut u) }, 0);
        u.ru_minflt
    }

    /// 40 MiB buffers are above glibc's largest automatic mmap threshold (32 MiB), so by
    /// default each one is mapped afresh and every page faults again; once the heap keeps
    /// freed memory, the second and later buffers reuse the first one's pages.
    #[test]
    fn a_freed_batch_buffer_is_reused_without_page_faults() {
        assert!(keep_freed_memory());
        const BYTES: usize = 40 << 20;
        let pages = (BYTES / 4096) as i64;
        let mut faults = vec![];
        for round in 0..4u8 {
            let before = thread_minor_faults();
            let mut v: Vec<u8> = Vec::with_capacity(BYTES);
            v.resize(BYTES, round + 1);
            std::hint::black_box(&v);
            drop(v);
            faults.push(thread_minor_faults() - before);
        }
        assert!(
            faults[0] > pages / 2,
            "the first buffer takes fresh pages: {faults:?}"
        );
        assert!(
            faults[1..].iter().all(|&f| f < pages / 20),
            "later buffers reuse them: {faults:?} faults for {pages} pages a buffer"
        );
    }
}
