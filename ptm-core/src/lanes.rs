//! Single-precision lanes, written once and run as AVX-512 vectors of 16 or AVX2 + FMA vectors
//! of 8 (through pulp's safe wrappers, when the processor has them) or as plain arrays of 8
//! elsewhere.
//!
//! Why not plain loops that the compiler vectorises, as most of this crate's hot code is: a
//! loop whose body is a long chain of divisions and square roots (the normal solver's circle
//! maximum) keeps the one divider busy for most of its time, and only explicit vectors can use
//! the processor's approximate reciprocals instead ([`Lanes::recip`], [`Lanes::rsqrt`]: an
//! estimate and one Newton step, within 2⁻²² and 2⁻²¹ relative). Plain loops also left parts of that
//! chain scalar, since the compiler gives up on a loop it cannot prove free of aliasing.
//!
//! [`Lanes`] is the operation set, [`Portable`] the arrays with exact operations (and the
//! reference for the vector ones: the tests run them on the same inputs), `Avx2` and `Avx512`
//! the vectors.

/// The operations on N f32 lanes that the solvers need. Comparisons give masks; `max` and
/// `min` return their second operand where either is NaN, as the x86 instructions do.
pub(crate) trait Lanes: Copy {
    /// Lanes: 8 or 16, or a multiple for [`Wide`].
    const N: usize;
    /// N f32.
    type F: Copy;
    /// N booleans, one per lane.
    type M: Copy;

    fn splat(self, x: f32) -> Self::F;
    /// The first N values of `x`.
    fn load(self, x: &[f32]) -> Self::F;
    /// Into the first N values of `out`.
    fn store(self, x: Self::F, out: &mut [f32]);
    fn add(self, a: Self::F, b: Self::F) -> Self::F;
    fn sub(self, a: Self::F, b: Self::F) -> Self::F;
    fn mul(self, a: Self::F, b: Self::F) -> Self::F;
    /// a · b + c (fused where the processor has it).
    fn mul_add(self, a: Self::F, b: Self::F, c: Self::F) -> Self::F;
    fn max(self, a: Self::F, b: Self::F) -> Self::F;
    fn min(self, a: Self::F, b: Self::F) -> Self::F;
    fn abs(self, a: Self::F) -> Self::F;
    /// The magnitude of `mag` with the sign of `sign`.
    fn copysign(self, mag: Self::F, sign: Self::F) -> Self::F;
    fn sqrt(self, a: Self::F) -> Self::F;
    /// 1 / a: ±∞ for ±0, 0 for ±∞; within 2⁻²² of the exact value otherwise (denormal a may
    /// give ±∞).
    fn recip(self, a: Self::F) -> Self::F;
    /// 1 / √a for a > 0 (within 2⁻²¹ relative); NaN or ∞ elsewhere, which callers select away.
    fn rsqrt(self, a: Self::F) -> Self::F;
    fn lt(self, a: Self::F, b: Self::F) -> Self::M;
    fn le(self, a: Self::F, b: Self::F) -> Self::M;
    /// Lanes that are neither NaN nor infinite.
    fn finite(self, a: Self::F) -> Self::M;
    fn and(self, a: Self::M, b: Self::M) -> Self::M;
    fn or(self, a: Self::M, b: Self::M) -> Self::M;
    fn not(self, a: Self::M) -> Self::M;
    fn any(self, a: Self::M) -> bool;
    /// `if_true` where `mask` is set, else `if_false`.
    fn select(self, mask: Self::M, if_true: Self::F, if_false: Self::F) -> Self::F;

    #[inline(always)]
    fn gt(self, a: Self::F, b: Self::F) -> Self::M {
        self.lt(b, a)
    }
    #[inline(always)]
    fn ge(self, a: Self::F, b: Self::F) -> Self::M {
        self.le(b, a)
    }
    #[inline(always)]
    fn neg(self, a: Self::F) -> Self::F {
        self.sub(self.splat(0.0), a)
    }
}

/// Plain arrays with exact operations: every processor, and the tests' reference.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Portable;

impl Portable {
    #[inline(always)]
    fn zip(a: [f32; 8], b: [f32; 8], f: impl Fn(f32, f32) -> f32) -> [f32; 8] {
        std::array::from_fn(|i| f(a[i], b[i]))
    }
    #[inline(always)]
    fn test(a: [f32; 8], b: [f32; 8], f: impl Fn(f32, f32) -> bool) -> [bool; 8] {
        std::array::from_fn(|i| f(a[i], b[i]))
    }
}

impl Lanes for Portable {
    const N: usize = 8;
    type F = [f32; 8];
    type M = [bool; 8];

    #[inline(always)]
    fn splat(self, x: f32) -> [f32; 8] {
        [x; 8]
    }
    #[inline(always)]
    fn load(self, x: &[f32]) -> [f32; 8] {
        x[..8].try_into().expect("eight lanes")
    }
    #[inline(always)]
    fn store(self, x: [f32; 8], out: &mut [f32]) {
        out[..8].copy_from_slice(&x);
    }
    #[inline(always)]
    fn add(self, a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        Self::zip(a, b, |a, b| a + b)
    }
    #[inline(always)]
    fn sub(self, a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        Self::zip(a, b, |a, b| a - b)
    }
    #[inline(always)]
    fn mul(self, a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        Self::zip(a, b, |a, b| a * b)
    }
    #[inline(always)]
    fn mul_add(self, a: [f32; 8], b: [f32; 8], c: [f32; 8]) -> [f32; 8] {
        std::array::from_fn(|i| a[i] * b[i] + c[i])
    }
    #[inline(always)]
    fn max(self, a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        Self::zip(a, b, |a, b| if a > b { a } else { b })
    }
    #[inline(always)]
    fn min(self, a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        Self::zip(a, b, |a, b| if a < b { a } else { b })
    }
    #[inline(always)]
    fn abs(self, a: [f32; 8]) -> [f32; 8] {
        a.map(f32::abs)
    }
    #[inline(always)]
    fn copysign(self, mag: [f32; 8], sign: [f32; 8]) -> [f32; 8] {
        Self::zip(mag, sign, f32::copysign)
    }
    #[inline(always)]
    fn sqrt(self, a: [f32; 8]) -> [f32; 8] {
        a.map(f32::sqrt)
    }
    #[inline(always)]
    fn recip(self, a: [f32; 8]) -> [f32; 8] {
        a.map(|a| 1.0 / a)
    }
    #[inline(always)]
    fn rsqrt(self, a: [f32; 8]) -> [f32; 8] {
        a.map(|a| 1.0 / a.sqrt())
    }
    #[inline(always)]
    fn lt(self, a: [f32; 8], b: [f32; 8]) -> [bool; 8] {
        Self::test(a, b, |a, b| a < b)
    }
    #[inline(always)]
    fn le(self, a: [f32; 8], b: [f32; 8]) -> [bool; 8] {
        Self::test(a, b, |a, b| a <= b)
    }
    #[inline(always)]
    fn finite(self, a: [f32; 8]) -> [bool; 8] {
        a.map(f32::is_finite)
    }
    #[inline(always)]
    fn and(self, a: [bool; 8], b: [bool; 8]) -> [bool; 8] {
        std::array::from_fn(|i| a[i] & b[i])
    }
    #[inline(always)]
    fn or(self, a: [bool; 8], b: [bool; 8]) -> [bool; 8] {
        std::array::from_fn(|i| a[i] | b[i])
    }
    #[inline(always)]
    fn not(self, a: [bool; 8]) -> [bool; 8] {
        a.map(|a| !a)
    }
    #[inline(always)]
    fn any(self, a: [bool; 8]) -> bool {
        a.iter().any(|&a| a)
    }
    #[inline(always)]
    fn select(self, mask: [bool; 8], if_true: [f32; 8], if_false: [f32; 8]) -> [f32; 8] {
        std::array::from_fn(|i| if mask[i] { if_true[i] } else { if_false[i] })
    }
}

/// AVX2 and FMA vectors; the token proves the processor has them, so pulp's wrappers are safe.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy, Debug)]
pub(crate) struct Avx2(pub(crate) pulp::x86::V3);

#[cfg(target_arch = "x86_64")]
impl Lanes for Avx2 {
    const N: usize = 8;
    type F = pulp::f32x8;
    type M = pulp::m32x8;

    #[inline(always)]
    fn splat(self, x: f32) -> Self::F {
        self.0.splat_f32x8(x)
    }
    #[inline(always)]
    fn load(self, x: &[f32]) -> Self::F {
        pulp::cast::<[f32; 8], _>(x[..8].try_into().expect("eight lanes"))
    }
    #[inline(always)]
    fn store(self, x: Self::F, out: &mut [f32]) {
        out[..8].copy_from_slice(&pulp::cast::<_, [f32; 8]>(x));
    }
    #[inline(always)]
    fn add(self, a: Self::F, b: Self::F) -> Self::F {
        self.0.add_f32x8(a, b)
    }
    #[inline(always)]
    fn sub(self, a: Self::F, b: Self::F) -> Self::F {
        self.0.sub_f32x8(a, b)
    }
    #[inline(always)]
    fn mul(self, a: Self::F, b: Self::F) -> Self::F {
        self.0.mul_f32x8(a, b)
    }
    #[inline(always)]
    fn mul_add(self, a: Self::F, b: Self::F, c: Self::F) -> Self::F {
        self.0.mul_add_f32x8(a, b, c)
    }
    #[inline(always)]
    fn max(self, a: Self::F, b: Self::F) -> Self::F {
        self.0.max_f32x8(a, b)
    }
    #[inline(always)]
    fn min(self, a: Self::F, b: Self::F) -> Self::F {
        self.0.min_f32x8(a, b)
    }
    #[inline(always)]
    fn abs(self, a: Self::F) -> Self::F {
        self.0.abs_f32x8(a)
    }
    #[inline(always)]
    fn copysign(self, mag: Self::F, sign: Self::F) -> Self::F {
        let bit = self.0.splat_f32x8(-0.0);
        self.0.or_f32x8(self.0.andnot_f32x8(bit, mag), self.0.and_f32x8(bit, sign))
    }
    #[inline(always)]
    fn sqrt(self, a: Self::F) -> Self::F {
        self.0.sqrt_f32x8(a)
    }
    #[inline(always)]
    fn recip(self, a: Self::F) -> Self::F {
        // The estimate (12 bits) and one Newton step y + y (1 − a y), which doubles the bits;
        // where the step is NaN (a = ±0 gives y = ±∞, a = ±∞ gives y = 0) the estimate is
        // already the exact answer.
        let y = self.0.approx_reciprocal_f32x8(a);
        let e = self.0.negate_mul_add_f32x8(a, y, self.0.splat_f32x8(1.0));
        let refined = self.0.mul_add_f32x8(y, e, y);
        self.0.select_f32x8(self.0.is_nan_f32x8(refined), y, refined)
    }
    #[inline(always)]
    fn rsqrt(self, a: Self::F) -> Self::F {
        // y (1.5 − 0.5 a y²): one Newton step on the estimate.
        let y = self.0.approx_reciprocal_sqrt_f32x8(a);
        let half_a_y = self.0.mul_f32x8(self.0.mul_f32x8(a, self.0.splat_f32x8(0.5)), y);
        let t = self.0.negate_mul_add_f32x8(half_a_y, y, self.0.splat_f32x8(1.5));
        self.0.mul_f32x8(y, t)
    }
    #[inline(always)]
    fn lt(self, a: Self::F, b: Self::F) -> Self::M {
        self.0.cmp_lt_f32x8(a, b)
    }
    #[inline(always)]
    fn le(self, a: Self::F, b: Self::F) -> Self::M {
        self.0.cmp_le_f32x8(a, b)
    }
    #[inline(always)]
    fn finite(self, a: Self::F) -> Self::M {
        // |a| < ∞ is false for NaN and for ±∞.
        self.0.cmp_lt_f32x8(self.0.abs_f32x8(a), self.0.splat_f32x8(f32::INFINITY))
    }
    #[inline(always)]
    fn and(self, a: Self::M, b: Self::M) -> Self::M {
        self.0.and_m32x8(a, b)
    }
    #[inline(always)]
    fn or(self, a: Self::M, b: Self::M) -> Self::M {
        self.0.or_m32x8(a, b)
    }
    #[inline(always)]
    fn not(self, a: Self::M) -> Self::M {
        self.0.not_m32x8(a)
    }
    #[inline(always)]
    fn any(self, a: Self::M) -> bool {
        let bits: [u32; 8] = pulp::cast(a);
        bits.iter().any(|&b| b != 0)
    }
    #[inline(always)]
    fn select(self, mask: Self::M, if_true: Self::F, if_false: Self::F) -> Self::F {
        self.0.select_f32x8(mask, if_true, if_false)
    }
}

/// AVX-512 vectors of 16 lanes (F, BW, CD, DQ, VL); the token proves the processor has them.
/// Masks are the mask registers' 16 bits.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy, Debug)]
pub(crate) struct Avx512(pub(crate) pulp::x86::V4);

#[cfg(target_arch = "x86_64")]
impl Lanes for Avx512 {
    const N: usize = 16;
    type F = pulp::f32x16;
    type M = pulp::b16;

    #[inline(always)]
    fn splat(self, x: f32) -> Self::F {
        self.0.splat_f32x16(x)
    }
    #[inline(always)]
    fn load(self, x: &[f32]) -> Self::F {
        pulp::cast::<[f32; 16], _>(x[..16].try_into().expect("sixteen lanes"))
    }
    #[inline(always)]
    fn store(self, x: Self::F, out: &mut [f32]) {
        out[..16].copy_from_slice(&pulp::cast::<_, [f32; 16]>(x));
    }
    #[inline(always)]
    fn add(self, a: Self::F, b: Self::F) -> Self::F {
        self.0.add_f32x16(a, b)
    }
    #[inline(always)]
    fn sub(self, a: Self::F, b: Self::F) -> Self::F {
        self.0.sub_f32x16(a, b)
    }
    #[inline(always)]
    fn mul(self, a: Self::F, b: Self::F) -> Self::F {
        self.0.mul_f32x16(a, b)
    }
    #[inline(always)]
    fn mul_add(self, a: Self::F, b: Self::F, c: Self::F) -> Self::F {
        self.0.mul_add_f32x16(a, b, c)
    }
    #[inline(always)]
    fn max(self, a: Self::F, b: Self::F) -> Self::F {
        self.0.max_f32x16(a, b)
    }
    #[inline(always)]
    fn min(self, a: Self::F, b: Self::F) -> Self::F {
        self.0.min_f32x16(a, b)
    }
    #[inline(always)]
    fn abs(self, a: Self::F) -> Self::F {
        self.0.abs_f32x16(a)
    }
    #[inline(always)]
    fn copysign(self, mag: Self::F, sign: Self::F) -> Self::F {
        let bit = self.0.splat_f32x16(-0.0);
        self.0.or_f32x16(self.0.andnot_f32x16(bit, mag), self.0.and_f32x16(bit, sign))
    }
    #[inline(always)]
    fn sqrt(self, a: Self::F) -> Self::F {
        self.0.sqrt_f32x16(a)
    }
    #[inline(always)]
    fn recip(self, a: Self::F) -> Self::F {
        // The estimate (14 bits) and one Newton step, as [`Avx2::recip`]; the step is NaN
        // where the estimate is exact (a = ±0, ±∞).
        let y: pulp::f32x16 = pulp::cast(self.0.avx512f._mm512_rcp14_ps(pulp::cast(a)));
        let e = self.0.negate_mul_add_f32x16(a, y, self.0.splat_f32x16(1.0));
        let refined = self.0.mul_add_f32x16(y, e, y);
        self.0.select_f32x16(self.0.is_nan_f32x16(refined), y, refined)
    }
    #[inline(always)]
    fn rsqrt(self, a: Self::F) -> Self::F {
        // y (1.5 − 0.5 a y²): one Newton step on the 14-bit estimate.
        let y: pulp::f32x16 = pulp::cast(self.0.avx512f._mm512_rsqrt14_ps(pulp::cast(a)));
        let half_a_y = self.0.mul_f32x16(self.0.mul_f32x16(a, self.0.splat_f32x16(0.5)), y);
        let t = self.0.negate_mul_add_f32x16(half_a_y, y, self.0.splat_f32x16(1.5));
        self.0.mul_f32x16(y, t)
    }
    #[inline(always)]
    fn lt(self, a: Self::F, b: Self::F) -> Self::M {
        self.0.cmp_lt_f32x16(a, b)
    }
    #[inline(always)]
    fn le(self, a: Self::F, b: Self::F) -> Self::M {
        self.0.cmp_le_f32x16(a, b)
    }
    #[inline(always)]
    fn finite(self, a: Self::F) -> Self::M {
        // |a| < ∞ is false for NaN and for ±∞.
        self.0.cmp_lt_f32x16(self.0.abs_f32x16(a), self.0.splat_f32x16(f32::INFINITY))
    }
    #[inline(always)]
    fn and(self, a: Self::M, b: Self::M) -> Self::M {
        pulp::b16(a.0 & b.0)
    }
    #[inline(always)]
    fn or(self, a: Self::M, b: Self::M) -> Self::M {
        pulp::b16(a.0 | b.0)
    }
    #[inline(always)]
    fn not(self, a: Self::M) -> Self::M {
        pulp::b16(!a.0)
    }
    #[inline(always)]
    fn any(self, a: Self::M) -> bool {
        a.0 != 0
    }
    #[inline(always)]
    fn select(self, mask: Self::M, if_true: Self::F, if_false: Self::F) -> Self::F {
        self.0.select_f32x16(mask, if_true, if_false)
    }
}

/// K sets of lanes side by side, each operation done on all K: independent chains of
/// operations that the processor overlaps. A chain of divisions, square roots and their
/// approximations on one vector waits on itself most of the time (each step needs the last
/// one's result, 4 to 18 cycles later); K of them keep the execution units busy.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Wide<L, const K: usize>(pub(crate) L);

impl<L: Lanes, const K: usize> Wide<L, K> {
    // Plain loops over K, not `array::map` or `array::from_fn`: those were not inlined, and
    // every vector operation became a function call outside the AVX2 context.
    #[inline(always)]
    fn map(self, mut a: [L::F; K], f: impl Fn(L, L::F) -> L::F) -> [L::F; K] {
        for a in &mut a {
            *a = f(self.0, *a);
        }
        a
    }
    #[inline(always)]
    fn zip(self, mut a: [L::F; K], b: [L::F; K], f: impl Fn(L, L::F, L::F) -> L::F) -> [L::F; K] {
        for k in 0..K {
            a[k] = f(self.0, a[k], b[k]);
        }
        a
    }
    #[inline(always)]
    fn test(self, a: [L::F; K], b: [L::F; K], f: impl Fn(L, L::F, L::F) -> L::M) -> [L::M; K] {
        let mut m = [f(self.0, a[0], b[0]); K];
        for k in 1..K {
            m[k] = f(self.0, a[k], b[k]);
        }
        m
    }
    #[inline(always)]
    fn masks(self, mut a: [L::M; K], b: [L::M; K], f: impl Fn(L, L::M, L::M) -> L::M) -> [L::M; K] {
        for k in 0..K {
            a[k] = f(self.0, a[k], b[k]);
        }
        a
    }
}

impl<L: Lanes, const K: usize> Lanes for Wide<L, K> {
    const N: usize = L::N * K;
    type F = [L::F; K];
    type M = [L::M; K];

    #[inline(always)]
    fn splat(self, x: f32) -> Self::F {
        [self.0.splat(x); K]
    }
    #[inline(always)]
    fn load(self, x: &[f32]) -> Self::F {
        let mut out = [self.0.load(x); K];
        for (k, out) in out.iter_mut().enumerate().skip(1) {
            *out = self.0.load(&x[k * L::N..]);
        }
        out
    }
    #[inline(always)]
    fn store(self, x: Self::F, out: &mut [f32]) {
        for (k, x) in x.into_iter().enumerate() {
            self.0.store(x, &mut out[k * L::N..]);
        }
    }
    #[inline(always)]
    fn add(self, a: Self::F, b: Self::F) -> Self::F {
        self.zip(a, b, L::add)
    }
    #[inline(always)]
    fn sub(self, a: Self::F, b: Self::F) -> Self::F {
        self.zip(a, b, L::sub)
    }
    #[inline(always)]
    fn mul(self, a: Self::F, b: Self::F) -> Self::F {
        self.zip(a, b, L::mul)
    }
    #[inline(always)]
    fn mul_add(self, mut a: Self::F, b: Self::F, c: Self::F) -> Self::F {
        for k in 0..K {
            a[k] = self.0.mul_add(a[k], b[k], c[k]);
        }
        a
    }
    #[inline(always)]
    fn max(self, a: Self::F, b: Self::F) -> Self::F {
        self.zip(a, b, L::max)
    }
    #[inline(always)]
    fn min(self, a: Self::F, b: Self::F) -> Self::F {
        self.zip(a, b, L::min)
    }
    #[inline(always)]
    fn abs(self, a: Self::F) -> Self::F {
        self.map(a, L::abs)
    }
    #[inline(always)]
    fn copysign(self, mag: Self::F, sign: Self::F) -> Self::F {
        self.zip(mag, sign, L::copysign)
    }
    #[inline(always)]
    fn sqrt(self, a: Self::F) -> Self::F {
        self.map(a, L::sqrt)
    }
    #[inline(always)]
    fn recip(self, a: Self::F) -> Self::F {
        self.map(a, L::recip)
    }
    #[inline(always)]
    fn rsqrt(self, a: Self::F) -> Self::F {
        self.map(a, L::rsqrt)
    }
    #[inline(always)]
    fn lt(self, a: Self::F, b: Self::F) -> Self::M {
        self.test(a, b, L::lt)
    }
    #[inline(always)]
    fn le(self, a: Self::F, b: Self::F) -> Self::M {
        self.test(a, b, L::le)
    }
    #[inline(always)]
    fn finite(self, a: Self::F) -> Self::M {
        self.test(a, a, |l, a, _| l.finite(a))
    }
    #[inline(always)]
    fn and(self, a: Self::M, b: Self::M) -> Self::M {
        self.masks(a, b, L::and)
    }
    #[inline(always)]
    fn or(self, a: Self::M, b: Self::M) -> Self::M {
        self.masks(a, b, L::or)
    }
    #[inline(always)]
    fn not(self, a: Self::M) -> Self::M {
        self.masks(a, a, |l, a, _| l.not(a))
    }
    #[inline(always)]
    fn any(self, a: Self::M) -> bool {
        let mut any = a[0];
        for m in &a[1..] {
            any = self.0.or(any, *m);
        }
        self.0.any(any)
    }
    #[inline(always)]
    fn select(self, mask: Self::M, mut if_true: Self::F, if_false: Self::F) -> Self::F {
        for k in 0..K {
            if_true[k] = self.0.select(mask[k], if_true[k], if_false[k]);
        }
        if_true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values that exercise every special case: zeros of both signs, infinities, NaN, tiny and
    /// huge normals, and ordinary values.
    fn awkward() -> Vec<[f32; 8]> {
        let mut rng = crate::synthetic::SeededRng::new(5);
        let mut out = vec![
            [0.0, -0.0, f32::INFINITY, f32::NEG_INFINITY, f32::NAN, 1e-30, -1e30, 1.0],
            [f32::MIN_POSITIVE, -f32::MIN_POSITIVE, 3.0e38, -2.5, 0.5, 1e-18, 7.0, -1e-7],
        ];
        for _ in 0..2000 {
            out.push(std::array::from_fn(|_| (rng.unit() * 2.0 - 1.0) * 10f32.powf(rng.unit() * 20.0 - 10.0)));
        }
        out
    }

    /// Every operation of `v` against [`Portable`]'s on the same values, eight lanes of the
    /// reference at a time; masks are compared through `select`.
    fn check_against_the_arrays<L: Lanes>(v: L) {
        let p = Portable;
        let close = |got: f32, want: f32, rel: f32| -> bool {
            (got.is_nan() && want.is_nan()) || got == want || (got - want).abs() <= rel * want.abs()
        };
        let values: Vec<f32> = awkward().concat();
        let shifted: Vec<f32> = (0..values.len()).map(|i| values[(i * 7 + 3) % values.len()]).collect();
        let st = |x: L::F| -> Vec<f32> {
            let mut out = vec![0.0; L::N];
            v.store(x, &mut out);
            out
        };
        let bits =
            |m: L::M| -> Vec<bool> { st(v.select(m, v.splat(1.0), v.splat(0.0))).iter().map(|&b| b == 1.0).collect() };
        for at in (0..values.len() - L::N).step_by(L::N) {
            let (a, b) = (&values[at..at + L::N], &shifted[at..at + L::N]);
            let (va, vb) = (v.load(a), v.load(b));
            // The reference's answer for lane i: Portable on the eight values around it.
            let want = |f: &dyn Fn([f32; 8], [f32; 8]) -> [f32; 8]| -> Vec<f32> {
                a.chunks(8)
                    .zip(b.chunks(8))
                    .flat_map(|(a, b)| f(a.try_into().unwrap(), b.try_into().unwrap()))
                    .collect()
            };
            let want_mask = |f: &dyn Fn([f32; 8], [f32; 8]) -> [bool; 8]| -> Vec<bool> {
                a.chunks(8)
                    .zip(b.chunks(8))
                    .flat_map(|(a, b)| f(a.try_into().unwrap(), b.try_into().unwrap()))
                    .collect()
            };
            let exact = |got: Vec<f32>, want: Vec<f32>, what: &str| {
                for i in 0..L::N {
                    assert!(close(got[i], want[i], 0.0), "{what}({}, {}): {} against {}", a[i], b[i], got[i], want[i]);
                }
            };
            exact(st(v.add(va, vb)), want(&|a, b| p.add(a, b)), "add");
            exact(st(v.sub(va, vb)), want(&|a, b| p.sub(a, b)), "sub");
            exact(st(v.mul(va, vb)), want(&|a, b| p.mul(a, b)), "mul");
            exact(st(v.max(va, vb)), want(&|a, b| p.max(a, b)), "max");
            exact(st(v.min(va, vb)), want(&|a, b| p.min(a, b)), "min");
            exact(st(v.abs(va)), want(&|a, _| p.abs(a)), "abs");
            exact(st(v.copysign(va, vb)), want(&|a, b| p.copysign(a, b)), "copysign");
            exact(st(v.sqrt(va)), want(&|a, _| p.sqrt(a)), "sqrt");
            assert_eq!(bits(v.lt(va, vb)), want_mask(&|a, b| p.lt(a, b)));
            assert_eq!(bits(v.le(va, vb)), want_mask(&|a, b| p.le(a, b)));
            assert_eq!(bits(v.finite(va)), want_mask(&|a, _| p.finite(a)));
            assert_eq!(bits(v.and(v.lt(va, vb), v.finite(vb))), want_mask(&|a, b| p.and(p.lt(a, b), p.finite(b))));
            assert_eq!(bits(v.or(v.lt(va, vb), v.finite(vb))), want_mask(&|a, b| p.or(p.lt(a, b), p.finite(b))));
            assert_eq!(bits(v.not(v.lt(va, vb))), want_mask(&|a, b| p.not(p.lt(a, b))));
            assert_eq!(v.any(v.lt(va, vb)), want_mask(&|a, b| p.lt(a, b)).contains(&true));
            exact(st(v.select(v.lt(va, vb), va, vb)), want(&|a, b| p.select(p.lt(a, b), a, b)), "select");
            // The approximations: within 2⁻²² (the reciprocal) and 2⁻²¹ (the reciprocal square
            // root) where the exact answer is a normal number, the exact value at zeros and
            // infinities.
            let (r, want_r) = (st(v.recip(va)), want(&|a, _| p.recip(a)));
            for i in 0..L::N {
                if a[i].abs() >= f32::MIN_POSITIVE && want_r[i].abs() >= f32::MIN_POSITIVE
                    || !a[i].is_finite()
                    || a[i] == 0.0
                {
                    assert!(close(r[i], want_r[i], 2.4e-7), "recip({}): {} against {}", a[i], r[i], want_r[i]);
                }
            }
            let (r, want_r) = (st(v.rsqrt(va)), want(&|a, _| p.rsqrt(a)));
            for i in 0..L::N {
                if a[i] >= f32::MIN_POSITIVE && a[i].is_finite() {
                    assert!(close(r[i], want_r[i], 4.8e-7), "rsqrt({}): {} against {}", a[i], r[i], want_r[i]);
                }
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn vectors_match_the_arrays() {
        match pulp::x86::V3::try_new() {
            Some(v3) => check_against_the_arrays(Avx2(v3)),
            None => eprintln!("no AVX2 on this processor: nothing to compare"),
        }
        match pulp::x86::V4::try_new() {
            Some(v4) => check_against_the_arrays(Avx512(v4)),
            None => eprintln!("no AVX-512 on this processor: nothing to compare"),
        }
        // Two sets side by side give each set's answers.
        if let Some(v3) = pulp::x86::V3::try_new() {
            check_against_the_arrays(Wide::<_, 2>(Avx2(v3)));
        }
    }
}
