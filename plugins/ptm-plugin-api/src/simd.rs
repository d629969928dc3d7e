//! Runs the author helpers' pixel loops compiled for AVX2 and FMA when the processor has them,
//! so that an author's per-pixel closure is vectorised as wide as the host's built-in effects
//! are (plugins are otherwise built for the baseline x86-64, 4 lanes). The one `unsafe` here is
//! the call into the AVX2-compiled copy, after the run-time check that makes it sound.
#![allow(unsafe_code)]

/// A pixel loop. Implementations mark [`PixelLoop::run`] `#[inline(always)]`, so that it is
/// compiled inside each copy [`dispatch`] makes (a closure called from two such copies is
/// inlined into neither).
pub(crate) trait PixelLoop {
    /// Runs the loop.
    fn run(self);
}

/// Runs `work`, compiled for AVX2 and FMA where the processor has them.
#[inline(always)]
pub(crate) fn dispatch(work: impl PixelLoop) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the processor has AVX2 and FMA (checked just above), which is all that
        // calling a function compiled for them requires.
        unsafe { run_avx2(work) };
        return;
    }
    work.run();
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn run_avx2(work: impl PixelLoop) {
    work.run();
}
