//! Run-time choice of AVX2 for the per-pixel loops (through `pulp`'s safe dispatch, no `unsafe`
//! here): the same plain loops, compiled once for AVX2 and once for the baseline, run as 8-lane
//! vectors on processors that have AVX2 and as SSE2 elsewhere. The loops never fuse a multiply
//! with an add (Rust does not contract them), so both compilations give the same bits.
//!
//! The work is a struct whose [`Loops::run`] is `#[inline(always)]` rather than a closure: a
//! closure called from both compilations is inlined into neither and would run as SSE2 code.

/// Work to run in the best vector context.
pub(crate) trait Loops {
    /// What the work returns.
    type Output;
    /// Does the work; implementations are `#[inline(always)]`, as is everything hot they call.
    fn run(self) -> Self::Output;
}

/// Runs `loops` compiled for AVX2 when the processor has it.
#[inline]
pub(crate) fn vectorised<L: Loops>(loops: L) -> L::Output {
    #[cfg(target_arch = "x86_64")]
    {
        pulp::Arch::new().dispatch(Context(loops))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        loops.run()
    }
}

#[cfg(target_arch = "x86_64")]
struct Context<L>(L);

#[cfg(target_arch = "x86_64")]
impl<L: Loops> pulp::WithSimd for Context<L> {
    type Output = L::Output;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> L::Output {
        self.0.run()
    }
}
