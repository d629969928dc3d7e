//! The run-time choice of vector unit that the hot loops of every crate share: AVX-512 or AVX2
//! with FMA on x86-64 processors that have them, found once per process, through `pulp`'s safe
//! wrappers (no `unsafe` here). Plain loops run in that context through [`vectorised`], which
//! compiles them once for AVX-512, once for AVX2 and once for the baseline (SSE2 on x86-64, the
//! target's own vectors elsewhere, such as the web build's), and tells them which ([`Vectors`]).
//! It is the one place where the host's crates (ptm-core, ptm-transforms, ptm-fit) enter a
//! vector context; the plugin API, which plugins build without ptm-core, has its own.
//!
//! Rust never fuses a multiply with an add on its own, and a plain loop's lanes do the same
//! operations whatever their number, so a plain loop gives the same bits in every compilation;
//! loops that want FMA use `mul_add` where [`Vectors::fused`] says so, or pulp's vector
//! operations on the [`Vectors::avx2`] or [`Vectors::avx512`] token.
//!
//! AVX-512 is used only where its 512-bit instructions run at full speed: processors with
//! AVX-512 VBMI2 (Intel from Ice Lake, AMD from Zen 4). The first processors with AVX-512
//! (Intel's Skylake-SP and Cascade Lake, which lack VBMI2) lower their clock for heavy 512-bit
//! work, so there the AVX2 compilation runs, as before. The environment variable `PTM_VECTORS`
//! (`avx2` or `baseline`) caps the choice, for measuring one unit against another.
//!
//! Loops over a pixel's terms are compiled once per term count of the built-in bases, so that
//! the terms' factors stay in registers: [`for_term_count!`](crate::for_term_count) picks the
//! instance.

/// The widest vector unit that `PTM_VECTORS` allows: 2 (AVX-512), 1 (AVX2) or 0 (baseline).
#[cfg(target_arch = "x86_64")]
fn allowed() -> u8 {
    match std::env::var("PTM_VECTORS").as_deref() {
        Ok("baseline") => 0,
        Ok("avx2") => 1,
        _ => 2,
    }
}

/// The vector unit that [`vectorised`] compiles for and runs with on x86-64: the one place that
/// orders the choice.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
enum Unit {
    Avx512(pulp::x86::V4),
    Avx2(pulp::x86::V3),
}

#[cfg(target_arch = "x86_64")]
impl Unit {
    /// The tokens that loops run with in this unit's context: AVX-512's includes AVX2's.
    fn vectors(self) -> Vectors {
        match self {
            Unit::Avx512(v4) => Vectors { v3: Some(*v4), v4: Some(v4) },
            Unit::Avx2(v3) => Vectors { v3: Some(v3), v4: None },
        }
    }
}

/// This processor's unit (see the module notes), `None` for the baseline. Detected once: the
/// test covers a dozen features and costs more than a span of pixels' work.
#[cfg(target_arch = "x86_64")]
fn unit() -> Option<Unit> {
    static UNIT: std::sync::OnceLock<Option<Unit>> = std::sync::OnceLock::new();
    *UNIT.get_or_init(|| {
        let allowed = allowed();
        let full_speed = std::arch::is_x86_feature_detected!("avx512vbmi2");
        match pulp::x86::V4::try_new() {
            Some(v4) if full_speed && allowed >= 2 => Some(Unit::Avx512(v4)),
            _ => pulp::x86::V3::try_new().filter(|_| allowed >= 1).map(Unit::Avx2),
        }
    })
}

/// The vector unit that [`vectorised`] runs loops with on this processor: "AVX-512", "AVX2" or
/// "baseline" (for benchmarks' headers).
pub fn unit_name() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    match unit() {
        Some(Unit::Avx512(_)) => return "AVX-512",
        Some(Unit::Avx2(_)) => return "AVX2",
        None => {}
    }
    "baseline"
}

/// Work to run in the best vector context.
///
/// The work is a value whose [`Loops::run`] is `#[inline(always)]` rather than a closure: a
/// closure called from both compilations is inlined into neither and would run as baseline
/// code.
pub trait Loops {
    /// What the work returns.
    type Output;
    /// Does the work with the vector unit [`vectorised`] chose; implementations are
    /// `#[inline(always)]`, as is everything hot they call.
    fn run(self, vectors: Vectors) -> Self::Output;
}

/// The vector unit a [`Loops`] runs with, as [`vectorised`] found it: loops that call vector
/// operations themselves (pulp's, on the AVX2 or AVX-512 token) or fuse multiply-adds (one
/// instruction only with FMA) take the choice from here, so that it is made once, where the
/// context is entered, and always agrees with the code the context was compiled for.
#[derive(Clone, Copy, Debug)]
pub struct Vectors {
    #[cfg(target_arch = "x86_64")]
    v3: Option<pulp::x86::V3>,
    /// Set only in the AVX-512 context (and then `v3` too: AVX-512 includes AVX2).
    #[cfg(target_arch = "x86_64")]
    v4: Option<pulp::x86::V4>,
}

// The tokens are zero-sized proofs that the processor has the features: two values are the
// same unit when both have the same tokens.
impl PartialEq for Vectors {
    fn eq(&self, other: &Self) -> bool {
        #[cfg(target_arch = "x86_64")]
        return self.v3.is_some() == other.v3.is_some() && self.v4.is_some() == other.v4.is_some();
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = other;
            true
        }
    }
}

impl Eq for Vectors {}

impl Vectors {
    /// The baseline's: no AVX2 (SSE2 on x86-64, the target's own vectors elsewhere).
    pub const BASELINE: Self = Self {
        #[cfg(target_arch = "x86_64")]
        v3: None,
        #[cfg(target_arch = "x86_64")]
        v4: None,
    };

    /// What [`vectorised`] would choose on this processor, for code handed a unit outside a
    /// vectorised context, such as a test of a loop's vector path: there the token's operations
    /// are calls rather than inlined instructions, but give the same results.
    pub fn detected() -> Self {
        #[cfg(target_arch = "x86_64")]
        return unit().map_or(Self::BASELINE, Unit::vectors);
        #[cfg(not(target_arch = "x86_64"))]
        Self::BASELINE
    }

    /// These tokens without AVX-512's: for tests of the AVX2 path on a processor that has
    /// both.
    #[cfg(test)]
    pub(crate) fn without_avx512(self) -> Self {
        Self {
            #[cfg(target_arch = "x86_64")]
            v4: None,
            ..self
        }
    }

    /// Whether `mul_add` is one instruction here (AVX2 with FMA); elsewhere it is a library
    /// call per lane, and loops add the product instead.
    #[inline(always)]
    pub fn fused(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        return self.v3.is_some();
        #[cfg(not(target_arch = "x86_64"))]
        false
    }

    /// Asks the processor to bring `bytes` into its first-level cache ahead of their use, a
    /// cache line at a time (a hint: nothing is read, and nothing happens without AVX2 here).
    /// For loops that read many streams at once, each of which the hardware prefetcher would
    /// take up again cold at every visit.
    #[inline(always)]
    pub fn prefetch(self, bytes: &[u8]) {
        #[cfg(target_arch = "x86_64")]
        if let Some(v3) = self.v3 {
            for line in bytes.chunks(64) {
                v3.sse._mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(line.as_ptr().cast());
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = bytes;
    }

    /// The AVX2 and FMA token, when the work runs in the context compiled for them.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    pub fn avx2(self) -> Option<pulp::x86::V3> {
        self.v3
    }

    /// The AVX-512 token, when the work runs in the context compiled for AVX-512: for loops
    /// that call 16-lane operations themselves.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    pub fn avx512(self) -> Option<pulp::x86::V4> {
        self.v4
    }
}

/// `acc + x · w`, fused into one rounding when `FMA`: for loops compiled twice, once with
/// `FMA = vectors.fused()` true (where `mul_add` is one instruction) and once false (where it
/// would be a library call per lane).
#[inline(always)]
pub fn madd<const FMA: bool>(x: f32, w: f32, acc: f32) -> f32 {
    if FMA { x.mul_add(w, acc) } else { acc + x * w }
}

/// Runs `loops` compiled for AVX-512 or for AVX2 and FMA when the processor has them (see the
/// module notes), else as compiled for the baseline ([`Vectors::BASELINE`]).
#[inline]
pub fn vectorised<L: Loops>(loops: L) -> L::Output {
    #[cfg(target_arch = "x86_64")]
    {
        // Both contexts hand the loops the AVX2 token: AVX-512 includes AVX2, so the loops that
        // call AVX2 operations themselves run them unchanged, and the plain loops around them
        // are compiled with 512-bit vectors. The AVX-512 context adds its own token for loops
        // with 16-lane operations of their own.
        match unit() {
            Some(u @ Unit::Avx512(v4)) => return pulp::Simd::vectorize(v4, Context(loops, u.vectors())),
            Some(u @ Unit::Avx2(v3)) => return pulp::Simd::vectorize(v3, Context(loops, u.vectors())),
            None => {}
        }
    }
    loops.run(Vectors::BASELINE)
}

#[cfg(target_arch = "x86_64")]
struct Context<L>(L, Vectors);

#[cfg(target_arch = "x86_64")]
impl<L: Loops> pulp::WithSimd for Context<L> {
    type Output = L::Output;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> L::Output {
        self.0.run(self.1)
    }
}

/// The term counts that per-pixel loops are compiled for, with the count as a constant: every
/// PTM (1 and 6 terms) and HSH (4, 9, 16) map.
pub fn compiled_term_count(terms: usize) -> bool {
    matches!(terms, 1 | 4 | 6 | 9 | 16)
}

/// Calls `$call::<K, …>(…)` with the constant `K` equal to `$terms` when that is one of
/// [`compiled_term_count`](crate::simd::compiled_term_count)'s, and `K = 16` for any other
/// count: callers that may meet other counts check first, or have the 16-term instance refuse
/// them. Extra generic arguments (types or constants) follow `K`.
#[macro_export]
macro_rules! for_term_count {
    ($terms:expr, $call:ident :: <K $(, $extra:tt)*> ($($arg:expr),* $(,)?)) => {
        match $terms {
            1 => $call::<1 $(, $extra)*>($($arg),*),
            4 => $call::<4 $(, $extra)*>($($arg),*),
            6 => $call::<6 $(, $extra)*>($($arg),*),
            9 => $call::<9 $(, $extra)*>($($arg),*),
            _ => $call::<16 $(, $extra)*>($($arg),*),
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Sum<'a>(&'a [f32]);

    impl Loops for Sum<'_> {
        type Output = f32;
        #[inline(always)]
        fn run(self, _: Vectors) -> f32 {
            self.0.iter().sum()
        }
    }

    /// Every compilation adds in the same order, so the context does not change the bits.
    #[test]
    fn vectorised_loops_give_the_plain_loops_bits() {
        let values: Vec<f32> = (0..1000).map(|i| (i as f32 * 0.37).sin() * 1e3).collect();
        let plain = Sum(&values).run(Vectors::BASELINE).to_bits();
        assert_eq!(vectorised(Sum(&values)).to_bits(), plain);
        #[cfg(target_arch = "x86_64")]
        {
            // Each context this processor has, whichever `vectorised` prefers.
            if let Some(v3) = pulp::x86::V3::try_new() {
                let vectors = Unit::Avx2(v3).vectors();
                assert_eq!(pulp::Simd::vectorize(v3, Context(Sum(&values), vectors)).to_bits(), plain);
            }
            if let Some(v4) = pulp::x86::V4::try_new() {
                let vectors = Unit::Avx512(v4).vectors();
                assert_eq!(pulp::Simd::vectorize(v4, Context(Sum(&values), vectors)).to_bits(), plain);
            }
            if allowed() >= 1 {
                assert_eq!(Vectors::detected().avx2().is_some(), pulp::x86::V3::try_new().is_some());
            }
        }
        assert!(["AVX-512", "AVX2", "baseline"].contains(&unit_name()));
    }
}
