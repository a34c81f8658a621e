//! The rate-dependent PI model (the dissertation's future work 3): play thresholds that
//! grow with the input's rate, r_j(k) = r_j + c |v_k - v_{k-1}| fs, with c the rate gain
//! (threshold per unit/s) and fs the sample rate, a parameter of the model:
//!
//!   y_k = q v_k + sum_j p_j z_j,  z_j = max(v_k - r_j(k), min(v_k + r_j(k), z_j)).
//!
//! The threshold gaps r_j(k) - r_i(k) never shrink (they are constant). From a given
//! state each operator's next output is nondecreasing in the next input when c fs < 1
//! (its band edges move with slopes 1 +- c fs), so for q > 0 and p_j >= 0 the one-step
//! map rises with slope >= q and its inverse ([`RatePlayInverse`]) is exact; the map is
//! continuous, so targets are met to rounding.
//!
//! The compensator walks the pieces itself (`RatePlay::run_inverse`), vectorised over the
//! operators with weight (AVX2 and FMA where the CPU has them, the same bits in portable
//! lanes otherwise; the operators without weight only advance): per sample one sweep gives
//! the operators' states both ways (which the band drags, which trail it), the first
//! piece's slope for the target's side comes with its reciprocal from the last sample
//! with those states (summed anew where they are new), and the linear answer is checked
//! against the plant's own step, which moves the state. After a reversal, where operators
//! trail the band for a short way, the answer is the line past them if it lies farther
//! (the same sweep gives it). A target beyond those pieces takes one more pass for the
//! operators' breakpoints and walks the pieces between them; where rounding defeats that
//! answer, the walk over the map's own pieces and, last, a bisection over the floats.
//!
//! State layout: `[z_1, ..., z_n, v_prev]`, zero initially.

use crate::check;
use crate::error::{Error, Result};
use crate::kernel::{max, min};
use crate::model::Hysteresis;
use crate::prelude::*;
use crate::solve::{next_float, Monotone, Piece, Solved, Tolerance};

/// Operators, weights, linear term, rate gain and sample rate.
#[derive(Debug, Clone, PartialEq)]
pub struct RatePlay {
    r: Vec<f64>,
    p: Vec<f64>,
    q: f64,
    gain: f64,
    fs: f64,
    /// gain * fs: the threshold growth per unit of input change in one sample.
    k: f64,
    /// 1 / (1 - k) and 1 / (1 + k): the inverse slopes of the band edges, for the
    /// distances to the one-step map's breakpoints.
    inv_slow: f64,
    inv_fast: f64,
    /// The parameters padded to whole blocks of four for the scan of `segments` and the
    /// batch model.
    pad: Padded,
    /// The compensator's operators: those with weight, in blocks of four (see `Live`).
    live: Live,
}

/// Four operators' worth of one parameter or output: the compensator's unit of work.
type Quad = [f64; 4];

/// Thresholds, weights and the weights times the band edges' slopes, p_j (1 - k) and
/// p_j (1 + k) (what an operator dragged by its leading or trailing edge adds to the
/// slope of the one-step map), in blocks of four, the last one filled up with operators
/// that never move nor count (threshold infinite, weights 0, output 0); and `idle`, +inf
/// for an operator without weight (whose breakpoints are none of the map's) and -inf
/// for the others, a floor for the distances to breakpoints.
#[derive(Debug, Clone, PartialEq)]
struct Padded {
    r: Vec<Quad>,
    p: Vec<Quad>,
    slow: Vec<Quad>,
    fast: Vec<Quad>,
    idle: Vec<Quad>,
}

impl Padded {
    fn new(r: &[f64], p: &[f64], k: f64) -> Self {
        let quads = |v: &[f64], with: f64| -> Vec<Quad> {
            v.chunks(4)
                .map(|c| {
                    let mut q = [with; 4];
                    q[..c.len()].copy_from_slice(c);
                    q
                })
                .collect()
        };
        let scaled = |f: f64| quads(&p.iter().map(|&p| p * f).collect::<Vec<_>>(), 0.0);
        Self {
            r: quads(r, f64::INFINITY),
            p: quads(p, 0.0),
            slow: scaled(1.0 - k),
            fast: scaled(1.0 + k),
            idle: quads(
                &p.iter()
                    .map(|&p| {
                        if p == 0.0 {
                            f64::INFINITY
                        } else {
                            f64::NEG_INFINITY
                        }
                    })
                    .collect::<Vec<_>>(),
                f64::INFINITY,
            ),
        }
    }
}

/// The operators with weight, in blocks of four, each in its lane of `Padded` (operator j
/// in lane j % 4, in order), so that every lane sums the same terms in the same order
/// and the output is the model's bit for bit (a weight 0 adds an exact zero). The
/// compensator's work is for these: a fitted model has many weights at 0 (nonnegative
/// least squares leaves them there), whose operators change neither the output nor its
/// slopes. Their outputs are part of the state all the same: they fill the blocks'
/// free slots, and the rest advance with each command in blocks of their own.
#[derive(Debug, Clone, PartialEq)]
struct Live {
    pad: Padded,
    /// The operator in each slot of `pad`, `None` in a filler slot.
    slots: Vec<[Option<usize>; 4]>,
    /// The operators without weight, four to a block (filler: `None`) ...
    idle: Vec<[Option<usize>; 4]>,
    /// ... and their thresholds (filler: infinite, never moved); at least one block.
    idle_r: Vec<Quad>,
    /// By block of `pad`, the lanes of operators with weight in bits 0-3 and again in
    /// 4-7: the states (`Kept`) of the others change no slope.
    weighted: Vec<u64>,
}

impl Live {
    fn new(r: &[f64], p: &[f64], k: f64) -> Self {
        // the c-th operator with weight of each lane goes to block c of that lane
        let mut by_lane: [Vec<usize>; 4] = Default::default();
        let mut idle = Vec::new();
        for (j, &w) in p.iter().enumerate() {
            if w == 0.0 {
                idle.push(j);
            } else {
                by_lane[j % 4].push(j);
            }
        }
        let m = by_lane.iter().map(Vec::len).max().unwrap_or(0);
        let mut slots: Vec<[Option<usize>; 4]> = (0..m)
            .map(|c| core::array::from_fn(|l| by_lane[l].get(c).copied()))
            .collect();
        // Operators without weight take the slots left over first: there they advance
        // with the others and add exact zeros to every sum (their weight 0 leaves them
        // out of the slopes and, as `idle`, of the breakpoints).
        let mut rest = idle.into_iter();
        for slot in slots.iter_mut().flatten().filter(|s| s.is_none()) {
            *slot = rest.next();
        }
        let idle: Vec<usize> = rest.collect();
        // the padded parameters of the slots: a filler's are `Padded`'s own filler
        let flat = |v: &[f64], with: f64| -> Vec<f64> {
            let at = |s: &Option<usize>| s.map_or(with, |j| v[j]);
            slots.iter().flat_map(|b| b.iter().map(at)).collect()
        };
        // (weight 0 and threshold +inf: a filler never moves nor counts, as `Padded`'s)
        let pad = Padded::new(&flat(r, f64::INFINITY), &flat(p, 0.0), k);
        let mut idle: Vec<[Option<usize>; 4]> = idle
            .chunks(4)
            .map(|c| core::array::from_fn(|l| c.get(l).copied()))
            .collect();
        // at least one block, of fillers where there are none (the compensator advances
        // the first in a register, without a test)
        if idle.is_empty() {
            idle.push([None; 4]);
        }
        let idle_r = idle
            .iter()
            .map(|b| b.map(|s| s.map_or(f64::INFINITY, |j| r[j])))
            .collect();
        let weighted = pad
            .p
            .iter()
            .map(|w| {
                let lanes = (0..4)
                    .filter(|&l| w[l] != 0.0)
                    .fold(0, |bits, l| bits | 1 << l);
                lanes | lanes << 4
            })
            .collect();
        Self {
            pad,
            slots,
            idle,
            idle_r,
            weighted,
        }
    }

    /// The outputs of `slots` (of the state's operator outputs `z`) into blocks, the
    /// filler lanes 0.
    #[inline(always)]
    fn load<V: Lanes>(slots: &[[Option<usize>; 4]], z: &[f64], blocks: &mut [V]) {
        for (block, s) in blocks.iter_mut().zip(slots) {
            *block = V::load(&s.map(|s| s.map_or(0.0, |j| z[j])));
        }
    }

    /// The outputs of `slots` back from blocks into the state's `z`.
    #[inline(always)]
    fn store<V: Lanes>(slots: &[[Option<usize>; 4]], blocks: &[V], z: &mut [f64]) {
        for (block, s) in blocks.iter().zip(slots) {
            let mut quad = [0.0; 4];
            block.store(&mut quad);
            for (&s, x) in s.iter().zip(quad) {
                if let Some(j) = s {
                    z[j] = x;
                }
            }
        }
    }
}

/// Storage for the operator outputs in lanes: an array (registers) for a fixed number
/// of blocks, or a vector.
trait Buf<V: Copy>: Sized {
    fn zeros(len: usize) -> Self;
    fn get(&self) -> &[V];
    fn get_mut(&mut self) -> &mut [V];
}

impl<V: Lanes, const M: usize> Buf<V> for [V; M] {
    #[inline(always)]
    fn zeros(_: usize) -> Self {
        [V::splat(0.0); M]
    }
    #[inline(always)]
    fn get(&self) -> &[V] {
        self
    }
    #[inline(always)]
    fn get_mut(&mut self) -> &mut [V] {
        self
    }
}

impl<V: Lanes> Buf<V> for Vec<V> {
    fn zeros(len: usize) -> Self {
        vec![V::splat(0.0); len]
    }
    fn get(&self) -> &[V] {
        self
    }
    fn get_mut(&mut self) -> &mut [V] {
        self
    }
}

/// The compensator's slopes of the first piece and past the operators trailing the band
/// (`RatePlay::inverse_lanes`), their reciprocals, and the operators' states they were
/// summed for (which lead, which trail the band, by block; `known` where the states
/// fit the key).
#[derive(Clone, Copy)]
struct Kept {
    states: u64,
    known: bool,
    slope: f64,
    inv: f64,
    s2: f64,
    inv2: f64,
}

impl Kept {
    /// Nothing kept: NaN slopes (no slope is equal to them), reciprocals 1 for the
    /// guesses made before the check.
    const NONE: Self = Self {
        states: 0,
        known: false,
        slope: f64::NAN,
        inv: 1.0,
        s2: f64::NAN,
        inv2: 1.0,
    };
}

/// Blocks of a padded parameter in lanes.
#[inline(always)]
fn held<V: Lanes, B: Buf<V>>(quads: &[Quad]) -> B {
    let mut b = B::zeros(quads.len());
    for (x, q) in b.get_mut().iter_mut().zip(quads) {
        *x = V::load(q);
    }
    b
}

/// The operator outputs `z` into blocks of four lanes, the filler lanes 0.
#[inline(always)]
fn load_quads<V: Lanes>(z: &[f64], blocks: &mut [V]) {
    for (c, block) in blocks.iter_mut().enumerate() {
        let mut quad = [0.0; 4];
        let part = &z[4 * c..(4 * c + 4).min(z.len())];
        quad[..part.len()].copy_from_slice(part);
        *block = V::load(&quad);
    }
}

/// The operator outputs back from blocks of four lanes.
#[inline(always)]
fn store_quads<V: Lanes>(blocks: &[V], z: &mut [f64]) {
    let n = z.len();
    for (c, block) in blocks.iter().enumerate() {
        let mut quad = [0.0; 4];
        block.store(&mut quad);
        let part = &mut z[4 * c..(4 * c + 4).min(n)];
        let len = part.len();
        part.copy_from_slice(&quad[..len]);
    }
}

/// Four f64 lanes with the operations of the compensator's kernel, portable ([`Quad`])
/// or AVX2: the same IEEE operations lane by lane, the fused multiply-add only through
/// `fma` (hardware in the AVX2 build, correctly rounded `mul_add` in portable lanes), so
/// the same bits on every path.
trait Lanes: Copy {
    fn load(q: &Quad) -> Self;
    fn store(self, q: &mut Quad);
    fn splat(x: f64) -> Self;
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn neg(self) -> Self;
    fn abs(self) -> Self;
    /// `self < o ? self : o`, as `kernel::min`.
    fn min(self, o: Self) -> Self;
    /// `self > o ? self : o`, as `kernel::max`.
    fn max(self, o: Self) -> Self;
    /// All ones where `self <= o`, else zeros.
    fn le(self, o: Self) -> Self;
    /// All ones where `self > o`, else zeros.
    fn gt(self, o: Self) -> Self;
    fn and(self, o: Self) -> Self;
    fn or(self, o: Self) -> Self;
    /// `a` where `mask` is all ones, else `b`.
    fn blend(mask: Self, a: Self, b: Self) -> Self;
    /// (l0 + l2) + (l1 + l3), the order of `lanes`.
    fn sum(self) -> f64;
    /// The least lane, as min(min(l0, l2), min(l1, l3)).
    fn least(self) -> f64;
    /// `sum` in every lane.
    fn all_sum(self) -> Self;
    /// Lane 0.
    fn first(self) -> f64;
    /// The sign bits of the lanes (of a mask: which lanes are set), lane l in bit l.
    fn bits(self) -> u64;
    /// self * b + c, rounded once (`f64::mul_add` lane by lane).
    fn fma(self, b: Self, c: Self) -> Self;
}

impl Lanes for Quad {
    #[inline(always)]
    fn load(q: &Quad) -> Self {
        *q
    }
    #[inline(always)]
    fn store(self, q: &mut Quad) {
        *q = self;
    }
    #[inline(always)]
    fn splat(x: f64) -> Self {
        [x; 4]
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        core::array::from_fn(|l| self[l] + o[l])
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        core::array::from_fn(|l| self[l] - o[l])
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        core::array::from_fn(|l| self[l] * o[l])
    }
    #[inline(always)]
    fn neg(self) -> Self {
        core::array::from_fn(|l| -self[l])
    }
    #[inline(always)]
    fn abs(self) -> Self {
        core::array::from_fn(|l| self[l].abs())
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        core::array::from_fn(|l| min(self[l], o[l]))
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        core::array::from_fn(|l| max(self[l], o[l]))
    }
    #[inline(always)]
    fn le(self, o: Self) -> Self {
        core::array::from_fn(|l| f64::from_bits(((self[l] <= o[l]) as u64).wrapping_neg()))
    }
    #[inline(always)]
    fn gt(self, o: Self) -> Self {
        core::array::from_fn(|l| f64::from_bits(((self[l] > o[l]) as u64).wrapping_neg()))
    }
    #[inline(always)]
    fn and(self, o: Self) -> Self {
        core::array::from_fn(|l| f64::from_bits(self[l].to_bits() & o[l].to_bits()))
    }
    #[inline(always)]
    fn or(self, o: Self) -> Self {
        core::array::from_fn(|l| f64::from_bits(self[l].to_bits() | o[l].to_bits()))
    }
    #[inline(always)]
    fn blend(mask: Self, a: Self, b: Self) -> Self {
        core::array::from_fn(|l| {
            let m = mask[l].to_bits();
            f64::from_bits((a[l].to_bits() & m) | (b[l].to_bits() & !m))
        })
    }
    #[inline(always)]
    fn sum(self) -> f64 {
        lanes(self)
    }
    #[inline(always)]
    fn least(self) -> f64 {
        min(min(self[0], self[2]), min(self[1], self[3]))
    }
    #[inline(always)]
    fn all_sum(self) -> Self {
        [lanes(self); 4]
    }
    #[inline(always)]
    fn first(self) -> f64 {
        self[0]
    }
    #[inline(always)]
    fn bits(self) -> u64 {
        (0..4).map(|l| (self[l].to_bits() >> 63) << l).sum()
    }
    #[inline(always)]
    fn fma(self, b: Self, c: Self) -> Self {
        core::array::from_fn(|l| self[l].mul_add(b[l], c[l]))
    }
}

#[cfg(target_arch = "x86_64")]
mod avx {
    use super::{Lanes, Quad};
    use core::arch::x86_64::*;

    /// Four lanes in one AVX register; only built inside functions compiled for AVX2.
    #[derive(Clone, Copy)]
    pub(super) struct Avx(__m256d);

    // SAFETY (every method): reached only from `RatePlay::inverse_avx2`, which runs
    // once the CPU's AVX2 support is checked; the loads and stores go through references.
    impl Lanes for Avx {
        #[inline(always)]
        fn load(q: &Quad) -> Self {
            Self(unsafe { _mm256_loadu_pd(q.as_ptr()) })
        }
        #[inline(always)]
        fn store(self, q: &mut Quad) {
            unsafe { _mm256_storeu_pd(q.as_mut_ptr(), self.0) }
        }
        #[inline(always)]
        fn splat(x: f64) -> Self {
            Self(unsafe { _mm256_set1_pd(x) })
        }
        #[inline(always)]
        fn add(self, o: Self) -> Self {
            Self(unsafe { _mm256_add_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn sub(self, o: Self) -> Self {
            Self(unsafe { _mm256_sub_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn mul(self, o: Self) -> Self {
            Self(unsafe { _mm256_mul_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn neg(self) -> Self {
            Self(unsafe { _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)) })
        }
        #[inline(always)]
        fn abs(self) -> Self {
            Self(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            // MINPD gives its second operand unless the first is less: kernel::min
            Self(unsafe { _mm256_min_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            Self(unsafe { _mm256_max_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn le(self, o: Self) -> Self {
            Self(unsafe { _mm256_cmp_pd::<_CMP_LE_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        fn gt(self, o: Self) -> Self {
            Self(unsafe { _mm256_cmp_pd::<_CMP_GT_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        fn and(self, o: Self) -> Self {
            Self(unsafe { _mm256_and_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn or(self, o: Self) -> Self {
            Self(unsafe { _mm256_or_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn blend(mask: Self, a: Self, b: Self) -> Self {
            Self(unsafe { _mm256_blendv_pd(b.0, a.0, mask.0) })
        }
        #[inline(always)]
        fn least(self) -> f64 {
            // min(l0, l2), min(l1, l3) in both halves, then their min: the portable
            // order (in registers, not through memory: it is on the walk's chain)
            let m = self.min(Self(unsafe { _mm256_permute2f128_pd::<1>(self.0, self.0) }));
            m.min(Self(unsafe { _mm256_permute_pd::<0b0101>(m.0) }))
                .first()
        }
        #[inline(always)]
        fn all_sum(self) -> Self {
            unsafe {
                // l0 + l2, l1 + l3 in both halves, then their sum (either order: the same)
                let s = _mm256_add_pd(self.0, _mm256_permute2f128_pd::<1>(self.0, self.0));
                Self(_mm256_add_pd(s, _mm256_permute_pd::<0b0101>(s)))
            }
        }
        #[inline(always)]
        fn first(self) -> f64 {
            unsafe { _mm256_cvtsd_f64(self.0) }
        }
        #[inline(always)]
        fn bits(self) -> u64 {
            unsafe { _mm256_movemask_pd(self.0) as u32 as u64 }
        }
        #[inline(always)]
        fn fma(self, b: Self, c: Self) -> Self {
            Self(unsafe { _mm256_fmadd_pd(self.0, b.0, c.0) })
        }
        #[inline(always)]
        fn sum(self) -> f64 {
            unsafe {
                let lo = _mm256_castpd256_pd128(self.0);
                let hi = _mm256_extractf128_pd::<1>(self.0);
                let s = _mm_add_pd(lo, hi); // l0 + l2, l1 + l3
                _mm_cvtsd_f64(s) + _mm_cvtsd_f64(_mm_unpackhi_pd(s, s))
            }
        }
    }
}

/// The running sum `acc` of block terms with block `c`'s term `t`: the first block's
/// term itself (see the scan in `inverse_lanes`).
#[inline(always)]
fn join<V: Lanes>(c: usize, acc: V, t: V) -> V {
    if c == 0 {
        t
    } else {
        acc.add(t)
    }
}

/// `a` if `cond`, else `b` (a blend in the vectorised scan).
#[inline(always)]
fn select(cond: bool, a: f64, b: f64) -> f64 {
    if cond {
        a
    } else {
        b
    }
}

// The weighted sum of one sample over every operator, in a fixed order: operator j adds
// into lane j % 4, the lanes combined as (0 + 2) + (1 + 3), so `run`, `advance` and
// `peek` agree bit for bit. Blocks of four without bounds checks let the compiler
// vectorise across operators.

/// Distances to a breakpoint below this many ulps of the input count as 0.
const SNAP: f64 = 4.0;

/// One operator's next output: z clamped to the band [x - rk, x + rk].
#[inline(always)]
fn clamp(x: f64, rk: f64, z: f64) -> f64 {
    max(x - rk, min(x + rk, z))
}

#[inline(always)]
fn lanes(acc: [f64; 4]) -> f64 {
    (acc[0] + acc[2]) + (acc[1] + acc[3])
}

/// Whether output `y` at the command `x` (on a piece of slope `slope`) meets `target`:
/// [`Tolerance::meets_finite`], or off by no more than a few ulps of `size`, the sum of the terms whose
/// rounding the output carries (a small output from large operator terms cannot be
/// computed closer than that, whatever the command). `size` only runs when `meets`
/// fails. A command or output that is not finite never passes: the output at a command
/// that is not finite is not finite either (q x is infinite or NaN, q > 0, and adding
/// the operators' sum leaves it so), so the miss tells both.
#[inline(always)]
fn close(
    tol: Tolerance,
    x: f64,
    y: f64,
    target: f64,
    slope: f64,
    size: impl FnOnce() -> f64,
) -> bool {
    let miss = (y - target).abs();
    tol.meets_finite(x, y, target, slope)
        || (miss < f64::INFINITY && miss <= SNAP * f64::EPSILON * min(size(), f64::MAX))
}

/// The floats as integers in the same order (-0 and +0 one apart), for bisection.
fn key(x: f64) -> i64 {
    let b = x.to_bits() as i64;
    if b < 0 {
        i64::MIN - b - 1
    } else {
        b
    }
}

fn unkey(k: i64) -> f64 {
    f64::from_bits(if k < 0 {
        (i64::MIN - k - 1) as u64
    } else {
        k as u64
    })
}

/// The sum for the next input `x` from the operator outputs `z`, which are left as they are.
#[inline(always)]
fn sweep(r: &[f64], p: &[f64], z: &[f64], x: f64, extra: f64) -> f64 {
    let mut acc = [0.0f64; 4];
    let (rc, pc, zc) = (r.chunks_exact(4), p.chunks_exact(4), z.chunks_exact(4));
    let (rt, pt, zt) = (rc.remainder(), pc.remainder(), zc.remainder());
    for ((r, p), z) in rc.zip(pc).zip(zc) {
        for l in 0..4 {
            acc[l] += p[l] * clamp(x, r[l] + extra, z[l]);
        }
    }
    for (l, ((&r, &p), &z)) in rt.iter().zip(pt).zip(zt).enumerate() {
        acc[l] += p * clamp(x, r + extra, z);
    }
    lanes(acc)
}

/// sum_j p_j z_j in `sweep`'s order: the output's sum once the outputs are advanced.
#[inline(always)]
fn dot(p: &[f64], z: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (pc, zc) = (p.chunks_exact(4), z.chunks_exact(4));
    let (pt, zt) = (pc.remainder(), zc.remainder());
    for (p, z) in pc.zip(zc) {
        for l in 0..4 {
            acc[l] += p[l] * z[l];
        }
    }
    for (l, (&p, &z)) in pt.iter().zip(zt).enumerate() {
        acc[l] += p * z;
    }
    lanes(acc)
}

/// The same sum, advancing the operator outputs `z`.
#[inline(always)]
fn sweep_mut(r: &[f64], p: &[f64], z: &mut [f64], x: f64, extra: f64) -> f64 {
    let mut acc = [0.0f64; 4];
    let (rc, pc) = (r.chunks_exact(4), p.chunks_exact(4));
    let (rt, pt) = (rc.remainder(), pc.remainder());
    let mut zc = z.chunks_exact_mut(4);
    for ((r, p), z) in rc.zip(pc).zip(&mut zc) {
        for l in 0..4 {
            z[l] = clamp(x, r[l] + extra, z[l]);
            acc[l] += p[l] * z[l];
        }
    }
    for (l, ((&r, &p), z)) in rt.iter().zip(pt).zip(zc.into_remainder()).enumerate() {
        *z = clamp(x, r + extra, *z);
        acc[l] += p * *z;
    }
    lanes(acc)
}

impl RatePlay {
    /// Thresholds r (finite, strictly increasing, >= 0), weights p (finite, any sign), a
    /// linear term q, the rate gain (>= 0, threshold per unit/s) and the sample rate fs
    /// (Hz, finite and > 0).
    pub fn new(r: Vec<f64>, p: Vec<f64>, q: f64, gain: f64, fs: f64) -> Result<Self> {
        check::thresholds("thresholds", &r, true)?;
        check::length("weights", r.len(), p.len())?;
        check::finite("weights", &p)?;
        check::finite_scalar("q", q)?;
        check::finite_scalar("rate_gain", gain)?;
        if gain < 0.0 {
            return Err(Error::InvalidParameter {
                what: "rate_gain",
                reason: format!("must be >= 0, got {gain}"),
            });
        }
        if !(fs.is_finite() && fs > 0.0) {
            return Err(Error::InvalidParameter {
                what: "fs",
                reason: format!("the sample rate must be finite and > 0 Hz, got {fs}"),
            });
        }
        let k = gain * fs;
        if !k.is_finite() {
            return Err(Error::InvalidParameter {
                what: "rate_gain",
                reason: format!("rate_gain * fs overflows ({gain} * {fs})"),
            });
        }
        let pad = Padded::new(&r, &p, k);
        let live = Live::new(&r, &p, k);
        Ok(Self {
            r,
            p,
            q,
            gain,
            fs,
            k,
            inv_slow: 1.0 / (1.0 - k),
            inv_fast: 1.0 / (1.0 + k),
            pad,
            live,
        })
    }

    /// Number of play operators.
    pub fn n(&self) -> usize {
        self.r.len()
    }

    pub fn thresholds(&self) -> &[f64] {
        &self.r
    }

    pub fn weights(&self) -> &[f64] {
        &self.p
    }

    pub fn q(&self) -> f64 {
        self.q
    }

    pub fn rate_gain(&self) -> f64 {
        self.gain
    }

    pub fn fs(&self) -> f64 {
        self.fs
    }

    /// The same model at another sample rate.
    pub fn at(&self, fs: f64) -> Result<Self> {
        Self::new(self.r.clone(), self.p.clone(), self.q, self.gain, fs)
    }

    /// The threshold growth k |x - v| for the next input x after v; a difference beyond
    /// the float range counts as the largest float, so that k = 0 gives 0, not NaN.
    #[inline(always)]
    fn growth(&self, x: f64, v: f64) -> f64 {
        self.k * min((x - v).abs(), f64::MAX)
    }

    #[inline(always)]
    fn extra(&self, state: &[f64], x: f64) -> f64 {
        self.growth(x, state[self.r.len()])
    }

    /// The one-step map from the operator outputs `z` (in blocks of four) and last input
    /// `v` at x, and its linear pieces from x down and up (see `segment`), in one
    /// branch-free sweep over the operators, vectorised across them. y is `peek`'s, bit
    /// for bit (the filler operators add exact zeros, and the final + 0 clears the sign
    /// of a zero sum either way).
    #[inline(always)]
    fn scan(&self, z: &[Quad], v: f64, x: f64) -> (f64, [Piece; 2]) {
        let extra = self.growth(x, v);
        // Distances within rounding of 0 count as reached: the walk then crosses a
        // breakpoint in one step, not in one more of an ulp.
        let snap = SNAP * f64::EPSILON * x.abs();
        // Moving away from v the band widens: the leading edge (the one that drags an
        // output along) moves with slope 1 - k and the trailing one with 1 + k; moving
        // back toward v the other way round, and the slopes change at v itself.
        let back = v - x; // the distance to v going up (going down: -back)
        let toward = [-back > snap, back > snap];
        let reach0 = [
            if toward[0] { -back } else { f64::INFINITY },
            if toward[1] { back } else { f64::INFINITY },
        ];
        let pad = &self.pad;
        let edges = |t: bool| {
            if t {
                (&pad.fast, &pad.slow, self.inv_fast, self.inv_slow)
            } else {
                (&pad.slow, &pad.fast, self.inv_slow, self.inv_fast)
            }
        };
        let (dl, dt, di_l, di_t) = edges(toward[0]);
        let (ul, ut, ui_l, ui_t) = edges(toward[1]);
        let mut acc = [0.0f64; 4];
        let (mut slope_d, mut slope_u) = ([0.0f64; 4], [0.0f64; 4]);
        let (mut reach_d, mut reach_u) = ([f64::INFINITY; 4], [f64::INFINITY; 4]);
        for c in 0..z.len() {
            let (zc, rc, pc) = (&z[c], &pad.r[c], &pad.p[c]);
            let (dlc, dtc, ulc, utc) = (&dl[c], &dt[c], &ul[c], &ut[c]);
            for l in 0..4 {
                let rk = rc[l] + extra;
                acc[l] += pc[l] * clamp(x, rk, zc[l]);
                let dz = zc[l] - x;
                // up: the stored output ahead of x (> 0) or behind it; down: mirrored
                let (ahead_u, past_u) = (dz + rk, dz - rk);
                let (ahead_d, past_d) = (-dz + rk, -dz - rk);
                let (drag_u, drag_d) = (ahead_u <= snap, ahead_d <= snap);
                let (behind_u, behind_d) = (past_u > snap, past_d > snap);
                slope_u[l] += select(drag_u, ulc[l], select(behind_u, utc[l], 0.0));
                slope_d[l] += select(drag_d, dlc[l], select(behind_d, dtc[l], 0.0));
                let dist_u = select(behind_u, past_u * ui_t, ahead_u * ui_l);
                let dist_d = select(behind_d, past_d * di_t, ahead_d * di_l);
                let idle = pad.idle[c][l];
                reach_u[l] = min(max(select(drag_u, f64::INFINITY, dist_u), idle), reach_u[l]);
                reach_d[l] = min(max(select(drag_d, f64::INFINITY, dist_d), idle), reach_d[l]);
            }
        }
        let y = self.q * x + lanes(acc) + 0.0;
        let least = |[a, b, c, e]: [f64; 4], r0: f64| min(min(min(a, b), min(c, e)), r0);
        (
            y,
            [
                Piece::new(y, self.q + lanes(slope_d), least(reach_d, reach0[0])),
                Piece::new(y, self.q + lanes(slope_u), least(reach_u, reach0[1])),
            ],
        )
    }

    /// The compensator's block loop ([`Monotone::run_inverse`]), four operators at a time
    /// in lanes `V`, the blocks of `Live` (the operators with weight, and those without
    /// in their free slots) in buffers `B` (registers for up to four blocks); `RATE`
    /// false for rate_gain 0, where the band never narrows and w is z.
    /// Per sample: the output at v (from w, the band at v clamping the outputs z, summed
    /// by the last sample's step), and from z the operators' states both ways as bits;
    /// the answers of both sides with the reciprocals kept for them, one picked by a lane
    /// mask (the side changes unpredictably, so not by a branch); the slope kept for the
    /// target's side and its states, else summed (`first_slopes`); and the linear answer
    /// checked against the plant's own output. (The states, not the slopes, are what the
    /// sweep computes: bits in integer registers, where the sums had taken the vector
    /// units that the loop is short of.) After
    /// a reversal the answer past the operators trailing the band may replace it (see
    /// below). A miss (the target lies beyond those pieces) goes to the walk over further
    /// pieces (`walk_events`, then `walk_on`). The next z is computed from the old z into
    /// a spare buffer, copied in once the answer passes; the output at the new input (w,
    /// the band there clamping the old z: the narrower band of the two, bit for bit) is
    /// summed in the same pass. The operators without weight left over advance once the
    /// command is known.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // one counter over several arrays of blocks
    fn inverse_lanes<V: Lanes, B: Buf<V>, const RATE: bool>(
        &self,
        state: &mut [f64],
        targets: &[f64],
        commands: &mut [f64],
        tol: Tolerance,
    ) -> usize {
        let n = self.r.len();
        let live = &self.live;
        let pad = &live.pad;
        let m = pad.r.len();
        let (q, mut v) = (self.q, state[n]);
        let mut z = B::zeros(m);
        let mut z_next = B::zeros(m);
        Live::load(&live.slots, &state[..n], z.get_mut());
        // The parameters as values before the loop, not loaded from `pad` in it: the
        // compiler keeps such loads only as long as registers last, then spills them to
        // the stack for later use (a store a sample), where a value of the function's
        // own is spilled once
        let (rs, ps) = (held::<V, B>(&pad.r), held::<V, B>(&pad.p));
        let rp = (rs.get(), ps.get());
        // the operators without weight left over: advanced with each command, off the
        // chain from one command to the next; the first block in a register, the rest on
        // the stack for up to 16 more (a stream calls this for every sample)
        let (idle_r0, mut idle0) = (V::load(&live.idle_r[0]), [V::splat(0.0)]);
        Live::load(&live.idle[..1], &state[..n], &mut idle0);
        let [mut idle0] = idle0;
        let more = live.idle.len() - 1;
        let (mut stack, mut heap) = ([V::splat(0.0); 4], Vec::new());
        let idle: &mut [V] = if more <= stack.len() {
            &mut stack[..more]
        } else {
            heap.resize(more, V::splat(0.0));
            &mut heap
        };
        Live::load(&live.idle[1..], &state[..n], idle);
        // The slope of the first piece and 1 / it (with RATE also the slope past the
        // trailing operators, s2, and 1 / s2), kept by previous direction and direction
        // with the operators' states that decide them (`Kept`): the states mostly repeat,
        // and then neither the sums over the blocks nor the division run. The same states
        // give the same slopes bit for bit, and a new state whose slope is bitwise the
        // same reuses its reciprocal, so the commands do not depend on what is kept.
        let mut kept = [Kept::NONE; 4];
        // (the states of up to 8 blocks fit the key; beyond, the sums run every sample)
        let keyed = m <= 8;
        let mut was_up = 0usize;
        let mut done = 0;
        let zero = V::splat(0.0);
        let mut vv = V::splat(v);
        // The output at v in every lane, as `step_lanes` carries it from one sample to
        // the next: here its step to v itself (no growth, so the band at v) from the state
        let (_, at_v, _) = self.step_lanes::<V, RATE>(z.get(), z_next.get_mut(), v, vv, rp);
        let mut y_at_v = V::splat(q).mul(vv).add(at_v.all_sum());
        for (&target, out) in targets.iter().zip(commands.iter_mut()) {
            if target.is_nan() {
                break; // the generic step's: a NaN command
            }
            // Distances within rounding of 0 count as reached (as in `scan`).
            let snap = SNAP * f64::EPSILON * v.abs();
            let (above, below) = (V::splat(snap), V::splat(-snap));
            let zs = z.get();
            // The operators' states both ways, eight bits a block in a key (which lead,
            // which trail), and with RATE what the trailing ones add once their trailing
            // edge has passed them (see below). (Each sum from its first block's term,
            // not from 0 + it: x + 0 is not x for x = -0, so the compiler keeps every
            // such addition.)
            let (mut key_up, mut key_down) = (0u64, 0u64);
            let (mut up_b, mut down_b) = (zero, zero);
            for c in 0..zs.len() {
                let (shift, weighted) = (8 * (c % 8) as u32, live.weighted[c]);
                let (r, p) = (rs.get()[c], ps.get()[c]);
                let (a, b, up_lead, down_lead) = Self::leads(zs[c], vv, r, above, below);
                if RATE {
                    let (up_trail, down_trail) = (b.gt(above), below.gt(a));
                    key_up |= ((up_lead.bits() | up_trail.bits() << 4) & weighted) << shift;
                    key_down |= ((down_lead.bits() | down_trail.bits() << 4) & weighted) << shift;
                    up_b = join(c, up_b, p.mul(b).and(up_trail));
                    down_b = join(c, down_b, p.mul(a).and(down_trail));
                } else {
                    key_up |= (up_lead.bits() & weighted) << shift;
                    key_down |= (down_lead.bits() & weighted) << shift;
                }
            }
            // the command in every lane: both sides' answers, the one on delta's side, each
            // v + delta / slope by one fused multiply-add (a shorter chain of dependent
            // steps from one sample's command to the next)
            let delta = V::splat(target).sub(y_at_v);
            let rising = delta.gt(zero);
            let key = [was_up << 1, was_up << 1 | 1];
            let x_up = delta.fma(V::splat(kept[key[1]].inv), vv);
            let x_down = delta.fma(V::splat(kept[key[0]].inv), vv);
            let mut xv = V::blend(rising, x_up, x_down);
            let d = delta.first();
            let up = (d > 0.0) as usize;
            let states = if up == 1 { key_up } else { key_down };
            let at = &mut kept[key[up]];
            if !(keyed & at.known & (at.states == states)) || d.abs() <= tol.abs {
                // new states (or a target met at v): the slopes from the sums, and where
                // the first piece's is new, the answer anew
                let (slope, s2) = self.first_slopes::<V, RATE>(zs, vv, above, below, up == 1);
                (at.states, at.known) = (states, keyed);
                if at.slope != slope || d.abs() <= tol.abs {
                    (at.slope, at.inv) = (slope, 1.0 / slope);
                    let x = if d.abs() <= tol.abs {
                        v
                    } else {
                        d.mul_add(at.inv, v)
                    };
                    xv = V::splat(x);
                }
                if RATE && at.s2 != s2 {
                    (at.s2, at.inv2) = (s2, 1.0 / s2);
                }
            }
            let at = kept[key[up]];
            let mut slope = at.slope;
            // (trailing operators: bits 4-7 of a block's states; where none trails, the
            // line below is the first piece, and skipping it, a branch, measured faster
            // than its work: 2-3 % on the benchmark's noisy targets)
            if RATE && d.abs() > tol.abs && states & 0xf0f0_f0f0_f0f0_f0f0 != 0 {
                // Operators behind the trailing edge (after a reversal: the last step's
                // band was wider by its growth) follow that edge for a short way, then
                // stay. Past them the map is the line y(v) + s2 (x - v) + B, s2 the
                // slope without them and B the sum of p_j times the distance their
                // outputs lie behind the band at v; before, it is the first piece, which
                // starts at y(v), short of that line in the direction of travel. The map
                // is the nearer of the two, so its inverse is the farther of their
                // answers, while no other breakpoint intervenes (the check below tells).
                let (s2, off) = (at.s2, V::blend(rising, up_b, down_b).sum());
                let x2 = (d - off).mul_add(at.inv2, v);
                let x1 = xv.first();
                // a select, not a branch: which answer lies farther changes from one
                // reversal of a noisy target to the next
                let past = (x2 - x1) * d > 0.0;
                xv = V::splat(select(past, x2, x1));
                slope = select(past, s2, slope);
            }
            let x = xv.first();
            let (mut y, mut at_x, mut extra) =
                self.step_lanes::<V, RATE>(zs, z_next.get_mut(), v, xv, rp);
            let (x, xv) = if close(tol, x, y, target, slope, || self.size(x, z_next.get())) {
                (x, xv)
            } else {
                // beyond those pieces: the walk over the operators' breakpoints, else
                // (rounding) the full walk
                let y0 = target - d;
                let (x2, slope2) =
                    self.walk_events::<V, B>(zs, v, y0, target, up == 1, tol.max_iter);
                (y, at_x, extra) =
                    self.step_lanes::<V, RATE>(zs, z_next.get_mut(), v, V::splat(x2), rp);
                if x2.is_finite()
                    && close(tol, x2, y, target, slope2, || self.size(x2, z_next.get()))
                {
                    (x2, V::splat(x2))
                } else {
                    let x = self.walk_on::<V, B, RATE>(zs, v, target, up == 1, tol);
                    (_, at_x, extra) =
                        self.step_lanes::<V, RATE>(zs, z_next.get_mut(), v, V::splat(x), rp);
                    (x, V::splat(x))
                }
            };
            // the output at x as the next sample sees it (from the band at x), in every
            // lane
            y_at_v = V::splat(q).mul(xv).add(at_x.all_sum());
            // (a copy, not a swap: swapped arrays of vectors are carried through general
            // registers)
            z.get_mut().copy_from_slice(z_next.get());
            // (the threshold growth of the last step, the one to x)
            let rk = idle_r0.add(extra);
            idle0 = xv.sub(rk).max(xv.add(rk).min(idle0));
            for (zc, r) in idle.iter_mut().zip(&live.idle_r[1..]) {
                let rk = V::load(r).add(extra);
                *zc = xv.sub(rk).max(xv.add(rk).min(*zc));
            }
            v = x;
            vv = xv;
            *out = x;
            was_up = up;
            done += 1;
        }
        Live::store(&live.slots, z.get(), &mut state[..n]);
        Live::store(&live.idle[..1], &[idle0], &mut state[..n]);
        Live::store(&live.idle[1..], idle, &mut state[..n]);
        state[n] = v;
        done
    }

    /// From the outputs `z` of a block, the last input v (`vv`) and the thresholds `r`:
    /// z - v + r and z - v - r (the outputs' distances above the band's lower and upper
    /// edge), and the masks of the outputs that the band's leading edge drags going up
    /// and going down (distances within rounding of 0, `above` and `below`, count as
    /// reached).
    #[inline(always)]
    fn leads<V: Lanes>(z: V, vv: V, r: V, above: V, below: V) -> (V, V, V, V) {
        let dz = z.sub(vv);
        let (a, b) = (dz.add(r), dz.sub(r));
        (a, b, a.le(above), below.le(b))
    }

    /// The slope of the one-step map's first piece from v in the direction `up`, and
    /// with `RATE` the slope past the operators trailing the band (without theirs): q
    /// plus what the operators dragged by the leading edge add (p (1 - k)), and for the
    /// first the trailing ones (p (1 + k)), summed over the blocks in their order. Where
    /// the band never narrows (rate gain 0), no output lies behind it from a reachable
    /// state (a state that does fails the check and walks), and both are the first.
    #[inline(always)]
    fn first_slopes<V: Lanes, const RATE: bool>(
        &self,
        z: &[V],
        vv: V,
        above: V,
        below: V,
        up: bool,
    ) -> (f64, f64) {
        let pad = &self.live.pad;
        let (mut lead, mut trail) = (V::splat(0.0), V::splat(0.0));
        for (c, &zc) in z.iter().enumerate() {
            let r = V::load(&pad.r[c]);
            let (a, b, up_lead, down_lead) = Self::leads(zc, vv, r, above, below);
            let (leads, trails) = if up {
                (up_lead, b.gt(above))
            } else {
                (down_lead, below.gt(a))
            };
            if RATE {
                lead = join(c, lead, V::load(&pad.slow[c]).and(leads));
                trail = join(c, trail, V::load(&pad.fast[c]).and(trails));
            } else {
                lead = join(c, lead, V::load(&pad.p[c]).and(leads));
            }
        }
        let first = self.q + if RATE { lead.add(trail) } else { lead }.sum();
        (first, self.q + lead.sum())
    }

    /// The plant's step to x (in every lane of `xv`) from z (blocks of four) and last
    /// input v: the next operator outputs into `z_next`. Returns the threshold growth of
    /// the step (last, for the operators advanced apart), and before it the output, `advance`'s
    /// bit for bit but for the sign of a zero (the filler lanes add exact zeros;
    /// `advance` adds a final + 0), for the check; and, lane by lane, sum_j p_j w_j for
    /// w the band at x clamping z (with `RATE`; without, that is z_next), the next
    /// sample's output at its last input (the loop's first sample takes it from a step to
    /// v itself). (Summed here: kept as a buffer, those outputs had taken registers the
    /// loop spilled for.)
    #[inline(always)]
    fn step_lanes<V: Lanes, const RATE: bool>(
        &self,
        z: &[V],
        z_next: &mut [V],
        v: f64,
        xv: V,
        (rs, ps): (&[V], &[V]),
    ) -> (f64, V, V) {
        let x = xv.first();
        let extra = V::splat(if RATE { self.growth(x, v) } else { 0.0 });
        let (mut acc, mut at_x) = (V::splat(0.0), V::splat(0.0));
        for c in 0..z.len() {
            let (r, p) = (rs[c], ps[c]);
            let rk = if RATE { r.add(extra) } else { r };
            z_next[c] = xv.sub(rk).max(xv.add(rk).min(z[c]));
            let w = if RATE {
                xv.sub(r).max(xv.add(r).min(z[c]))
            } else {
                z_next[c]
            };
            // from the first block's term, not from 0: one addition less (on the chain
            // from one command to the next, for at_x)
            acc = join(c, acc, p.mul(z_next[c]));
            at_x = join(c, at_x, p.mul(w));
        }
        (self.q * x + acc.sum(), at_x, extra)
    }

    /// The linear answer on the piece of the one-step map from the last input v in the
    /// direction `up` that holds `target` (where the first piece, from y0 = g(v), and
    /// the line past the operators trailing the band end short of it), and that piece's
    /// slope: the operators' breakpoints (`breakpoints`)
    /// from one pass, then the pieces between them in order, each for a least distance
    /// over the blocks, not a sweep of the map. The output at the answer is not known
    /// here: the caller checks it, and a target beyond every breakpoint takes the last
    /// piece's answer.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // one counter over several arrays of blocks
    fn walk_events<V: Lanes, B: Buf<V>>(
        &self,
        z: &[V],
        v: f64,
        y0: f64,
        target: f64,
        up: bool,
        max_iter: u32,
    ) -> (f64, f64) {
        let pad = &self.live.pad;
        let m = z.len();
        let vv = V::splat(v);
        // the walk's direction by a multiplication by +-1 (exact), not a branch per block
        let flip = V::splat(if up { 1.0 } else { -1.0 });
        let snap = V::splat(SNAP * f64::EPSILON * v.abs());
        let inf = V::splat(f64::INFINITY);
        let (mut first, mut second) = (B::zeros(m), B::zeros(m));
        let mut slope = V::splat(0.0);
        for c in 0..m {
            let r = V::load(&pad.r[c]);
            let (s, f, e) = self.breakpoints(z[c], r, c, vv, flip, snap);
            slope = slope.add(s);
            (first.get_mut()[c], second.get_mut()[c]) = (f, e);
        }
        // in the walk's frame: distance t from v, output gain g above y0, both rising
        let sign = if up { 1.0 } else { -1.0 };
        let goal = sign * (target - y0);
        let (mut t, mut g, mut s) = (0.0, 0.0, self.q + slope.sum());
        // every piece passes at least one breakpoint (at most 2 n of them); at most
        // `max_iter` pieces are walked, as by `walk_on`, beyond which the answer is NaN
        // (the caller's full walk saturates)
        let mut walked = 0;
        loop {
            let mut next = inf;
            for c in 0..m {
                next = next.min(first.get()[c].min(second.get()[c]));
            }
            let at = next.least();
            let end = g + s * (at - t);
            if end >= goal || end.is_nan() {
                break; // on this piece (the last one's end is infinite)
            }
            walked += 1;
            if walked > max_iter {
                return (f64::NAN, s);
            }
            (t, g) = (at, end);
            let (atv, mut change) = (V::splat(at), V::splat(0.0));
            for c in 0..m {
                let (slow, fast) = (V::load(&pad.slow[c]), V::load(&pad.fast[c]));
                let (f, e) = (first.get()[c], second.get()[c]);
                let (hit_f, hit_e) = (f.le(atv), e.le(atv));
                change = change.add(fast.neg().and(hit_f)).add(slow.and(hit_e));
                first.get_mut()[c] = V::blend(hit_f, inf, f);
                second.get_mut()[c] = V::blend(hit_e, inf, e);
            }
            s += change.sum();
        }
        (v + sign * (t + (goal - g) / s), s)
    }

    /// The operators of block `c` (outputs `z`, thresholds `rk`) on the one-step map at
    /// the input in `xv`, moving in the direction `flip` (+-1): what they add to its slope
    /// there (an output dragged by its leading edge, p (1 - k), or behind its trailing
    /// edge, p (1 + k)), and the distances to their breakpoints (infinite where there is
    /// none). One between its band's edges has one, where its leading edge reaches it and
    /// drags it on (the slope gains p (1 - k)); one behind its trailing edge has two, the
    /// edge passing it (the slope loses p (1 + k)) and later the leading edge dragging
    /// it: `first` is the former, `second` the latter. An operator without weight has
    /// none (it changes nothing, and a fitted model has many: nonnegative least squares
    /// leaves weights at 0).
    #[inline(always)]
    fn breakpoints<V: Lanes>(&self, z: V, rk: V, c: usize, xv: V, flip: V, snap: V) -> (V, V, V) {
        let pad = &self.live.pad;
        let (slow, fast) = (V::load(&pad.slow[c]), V::load(&pad.fast[c]));
        let (inf, idle) = (V::splat(f64::INFINITY), V::load(&pad.idle[c]));
        // the stored output ahead of the input (> 0) or behind it, in the walk's direction
        let d = z.sub(xv).mul(flip);
        let (ahead, past) = (d.add(rk), d.sub(rk));
        let dragged = ahead.le(snap);
        let behind = past.gt(snap);
        let slope = slow.and(dragged).or(fast.and(behind));
        let first = V::blend(behind, past.mul(V::splat(self.inv_fast)), inf).max(idle);
        let second = V::blend(dragged, inf, ahead.mul(V::splat(self.inv_slow))).max(idle);
        (slope, first, second)
    }

    /// The plant's output at the command x from z and v, and whether it meets `target`
    /// (`close`).
    #[inline(always)]
    fn try_command<V: Lanes, B: Buf<V>, const RATE: bool>(
        &self,
        z: &[V],
        v: f64,
        x: f64,
        target: f64,
        slope: f64,
        tol: Tolerance,
    ) -> (f64, bool) {
        let mut a = B::zeros(z.len());
        let pad = &self.live.pad;
        let (r, p) = (held::<V, B>(&pad.r), held::<V, B>(&pad.p));
        let (y, _, _) =
            self.step_lanes::<V, RATE>(z, a.get_mut(), v, V::splat(x), (r.get(), p.get()));
        (y, close(tol, x, y, target, slope, || self.size(x, a.get())))
    }

    /// q |x| + sum_j |p_j z_j| for the outputs z (blocks of four): the size of the terms
    /// whose rounding the plant's output carries.
    #[inline(always)]
    fn size<V: Lanes>(&self, x: f64, z: &[V]) -> f64 {
        let mut acc = V::splat(0.0);
        for (zc, p) in z.iter().zip(&self.live.pad.p) {
            acc = acc.add(V::load(p).mul(*zc).abs());
        }
        (self.q * x).abs() + acc.sum()
    }

    /// The linear piece of the one-step map from x (on the side of the last input v
    /// that the walk moves away from) in the direction `up`: as `segment`, in lanes.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // one counter over several arrays of blocks
    fn piece_lanes<V: Lanes>(&self, z: &[V], v: f64, x: f64, up: bool) -> Piece {
        let pad = &self.live.pad;
        let (xv, extra) = (V::splat(x), V::splat(self.growth(x, v)));
        // the walk's direction by a multiplication by +-1 (exact), not a branch per block
        let flip = V::splat(if up { 1.0 } else { -1.0 });
        let snap = V::splat(SNAP * f64::EPSILON * x.abs());
        let mut acc = V::splat(0.0);
        let (mut slope, mut reach) = (acc, V::splat(f64::INFINITY));
        for c in 0..z.len() {
            let rk = V::load(&pad.r[c]).add(extra);
            acc = acc.add(V::load(&pad.p[c]).mul(xv.sub(rk).max(xv.add(rk).min(z[c]))));
            // (the first breakpoint, where there are two, is the nearer)
            let (s, first, second) = self.breakpoints(z[c], rk, c, xv, flip, snap);
            slope = slope.add(s);
            reach = first.min(second).min(reach);
        }
        let y = self.q * x + acc.sum() + 0.0;
        Piece::new(y, self.q + slope.sum(), reach.least())
    }

    /// The walk over the linear pieces of the one-step map from the last input v toward
    /// `target`: piece by piece until one holds the target (at most `max_iter` pieces),
    /// then its linear answer, corrected once by the output there where rounding (the
    /// walk adds up the pieces' lengths) leaves it short of the target. Where that still
    /// misses (cancellation near the float range), the walk is too long, or the target
    /// lies beyond every finite command's output, the bisection of `saturate` answers.
    // inlined into the block loop so that it is compiled for the same lanes (AVX2)
    #[inline(always)]
    fn walk_on<V: Lanes, B: Buf<V>, const RATE: bool>(
        &self,
        z: &[V],
        v: f64,
        target: f64,
        up: bool,
        tol: Tolerance,
    ) -> f64 {
        let sign = if up { 1.0 } else { -1.0 };
        let mut x = v;
        let mut piece = self.piece_lanes(z, v, x, up);
        for _ in 0..=tol.max_iter {
            let dx = (target - piece.y) / piece.slope;
            if sign * dx <= piece.reach {
                let (answer, slope) = (x + dx, piece.slope);
                if !(answer.is_finite() && piece.y.is_finite()) {
                    break;
                }
                let (y, passes) = self.try_command::<V, B, RATE>(z, v, answer, target, slope, tol);
                if passes {
                    return answer;
                }
                let better = answer + (target - y) / slope;
                let (_, passes) = self.try_command::<V, B, RATE>(z, v, better, target, slope, tol);
                if passes {
                    return better;
                }
                break;
            }
            if !piece.reach.is_finite() {
                break; // the last piece: its linear answer overflowed
            }
            let mut next = x + sign * piece.reach;
            if next == x {
                next = next_float(x, up);
            }
            if !next.is_finite() {
                break;
            }
            x = next;
            piece = self.piece_lanes(z, v, x, up);
        }
        self.saturate(z, v, target)
    }

    /// Where the walk gives no answer: the command whose output is nearest `target` among
    /// the finite commands with a finite output, by bisection over all floats on whether
    /// the output g(x) exceeds the target (the map is continuous and rises with slope >=
    /// q > 0; an overflowed output counts as above or below every target, by its sign).
    /// A reachable target ends between two adjacent floats, and the nearer one is the
    /// answer; one beyond every finite command's finite output saturates: the command of
    /// the nearest output a finite command reaches (at the largest float, or where the
    /// output starts to overflow).
    #[inline(always)]
    fn saturate<V: Lanes>(&self, z: &[V], v: f64, target: f64) -> f64 {
        let g = |x: f64| self.piece_lanes(z, v, x, true).y;
        let above = |x: f64| {
            let y = g(x);
            y > target || y.is_nan()
        };
        let (bottom, top) = (-f64::MAX, f64::MAX);
        if above(bottom) {
            return bottom; // every output exceeds the target
        }
        if !above(top) {
            return top; // every output falls short of it
        }
        // keys ordered as the floats: lo not above the target, hi above it (their span
        // across both signs exceeds i64: counted unsigned)
        let (mut lo, mut hi) = (key(bottom), key(top));
        loop {
            let span = hi.wrapping_sub(lo) as u64;
            if span <= 1 {
                break;
            }
            let mid = lo.wrapping_add((span / 2) as i64);
            if above(unkey(mid)) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        let (below, over) = (unkey(lo), unkey(hi));
        let (y_below, y_over) = (g(below), g(over));
        let nearer = |a: f64, b: f64| (a - target).abs() < (b - target).abs();
        if y_over.is_finite() && (!y_below.is_finite() || nearer(y_over, y_below)) {
            over
        } else {
            below
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn inverse_avx2(
        &self,
        state: &mut [f64],
        targets: &[f64],
        commands: &mut [f64],
        tol: Tolerance,
    ) -> usize {
        self.inverse_sized::<avx::Avx>(state, targets, commands, tol)
    }

    /// `inverse_lanes` with the operator outputs in registers for up to four blocks.
    #[inline(always)]
    fn inverse_sized<V: Lanes>(
        &self,
        state: &mut [f64],
        targets: &[f64],
        commands: &mut [f64],
        tol: Tolerance,
    ) -> usize {
        let (s, t, c) = (state, targets, commands);
        match (self.live.pad.r.len(), self.k > 0.0) {
            (1, false) => self.inverse_lanes::<V, [V; 1], false>(s, t, c, tol),
            (2, false) => self.inverse_lanes::<V, [V; 2], false>(s, t, c, tol),
            (3, false) => self.inverse_lanes::<V, [V; 3], false>(s, t, c, tol),
            (4, false) => self.inverse_lanes::<V, [V; 4], false>(s, t, c, tol),
            (_, false) => self.inverse_lanes::<V, Vec<V>, false>(s, t, c, tol),
            (1, true) => self.inverse_lanes::<V, [V; 1], true>(s, t, c, tol),
            (2, true) => self.inverse_lanes::<V, [V; 2], true>(s, t, c, tol),
            (3, true) => self.inverse_lanes::<V, [V; 3], true>(s, t, c, tol),
            (4, true) => self.inverse_lanes::<V, [V; 4], true>(s, t, c, tol),
            (_, true) => self.inverse_lanes::<V, Vec<V>, true>(s, t, c, tol),
        }
    }

    /// The batch loop; `inline(always)` so the AVX2 copy below compiles the same
    /// arithmetic (no fused multiply-add) with wider registers.
    #[inline(always)]
    fn run_body(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        let n = self.r.len();
        let (z, prev) = state.split_at_mut(n);
        let mut last = prev[0];
        for (&x, out) in v.iter().zip(y.iter_mut()) {
            let extra = self.growth(x, last);
            let s = sweep_mut(&self.r, &self.p, z, x, extra);
            *out = self.q * x + s + 0.0;
            last = x;
        }
        prev[0] = last;
    }

    /// The batch loop in lanes `V`, the operator outputs in buffers `B` (registers for
    /// up to 16 operators): `run_body` bit for bit (the filler lanes add exact zeros and
    /// the final + 0 clears the sign of a zero sum either way).
    #[inline(always)]
    fn run_lanes<V: Lanes, B: Buf<V>>(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        let n = self.r.len();
        let pad = &self.pad;
        let mut z = B::zeros(n.div_ceil(4));
        load_quads(&state[..n], z.get_mut());
        let mut last = state[n];
        for (&x, out) in v.iter().zip(y.iter_mut()) {
            let (xv, extra) = (V::splat(x), V::splat(self.growth(x, last)));
            let mut acc = V::splat(0.0);
            for (zc, (r, p)) in z.get_mut().iter_mut().zip(pad.r.iter().zip(&pad.p)) {
                let rk = V::load(r).add(extra);
                *zc = xv.sub(rk).max(xv.add(rk).min(*zc));
                acc = acc.add(V::load(p).mul(*zc));
            }
            *out = self.q * x + acc.sum() + 0.0;
            last = x;
        }
        store_quads(z.get(), &mut state[..n]);
        state[n] = last;
    }

    /// `run_lanes` with the operator outputs in registers for up to four blocks.
    #[inline(always)]
    fn run_sized<V: Lanes>(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        match self.pad.r.len() {
            1 => self.run_lanes::<V, [V; 1]>(state, v, y),
            2 => self.run_lanes::<V, [V; 2]>(state, v, y),
            3 => self.run_lanes::<V, [V; 3]>(state, v, y),
            4 => self.run_lanes::<V, [V; 4]>(state, v, y),
            _ => self.run_body(state, v, y),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        self.run_sized::<avx::Avx>(state, v, y)
    }

    /// Each operator's output, row-major (`v.len()` rows of n), from `state` (updated).
    pub fn operators_into(&self, v: &[f64], state: &mut [f64], out: &mut [f64]) -> Result<()> {
        self.check_state(state)?;
        check::finite("input", v)?;
        let n = self.r.len();
        check::length("operator output buffer", v.len() * n, out.len())?;
        for (k, &x) in v.iter().enumerate() {
            self.advance(state, x);
            out[k * n..(k + 1) * n].copy_from_slice(&state[..n]);
        }
        Ok(())
    }
}

impl Hysteresis for RatePlay {
    fn state_len(&self) -> usize {
        self.r.len() + 1
    }

    fn check_state(&self, state: &[f64]) -> Result<()> {
        check::length("rate-dependent state", self.r.len() + 1, state.len())?;
        check::finite("rate-dependent state", state)
    }

    #[inline]
    fn advance(&self, state: &mut [f64], x: f64) -> f64 {
        let n = self.r.len();
        let extra = self.extra(state, x);
        let s = sweep_mut(&self.r, &self.p, &mut state[..n], x, extra);
        state[n] = x;
        self.q * x + s + 0.0
    }

    #[inline]
    fn peek(&self, state: &[f64], x: f64) -> f64 {
        let extra = self.extra(state, x);
        let s = sweep(&self.r, &self.p, &state[..self.r.len()], x, extra);
        self.q * x + s + 0.0
    }

    fn run(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if crate::kernel::avx2() {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { self.run_avx2(state, v, y) };
        }
        self.run_body(state, v, y)
    }
}

impl Monotone for RatePlay {
    fn last_input(&self, state: &[f64]) -> f64 {
        state[self.r.len()]
    }

    const OWN_INVERSE: bool = true;

    /// q v + sum p z, `advance`'s sum (a step to v again would narrow a widened band).
    #[inline]
    fn output_after(&self, state: &[f64]) -> f64 {
        let n = self.r.len();
        self.q * state[n] + dot(&self.p, &state[..n]) + 0.0
    }

    /// The first piece both ways from one scan, its linear answer with a kept reciprocal
    /// of its slope (after a reversal, the line past the operators trailing the band),
    /// the walk beyond them where needed, and saturation for targets beyond
    /// every finite command's output; each answer checked against the plant's output.
    fn run_inverse(
        &self,
        state: &mut [f64],
        targets: &[f64],
        commands: &mut [f64],
        tol: Tolerance,
    ) -> usize {
        if self.k >= 1.0 || self.q <= 0.0 {
            return 0; // not invertible (`Solved::new` refuses such a plant)
        }
        #[cfg(target_arch = "x86_64")]
        if crate::kernel::avx2() && crate::kernel::fma() {
            // SAFETY: the CPU supports AVX2 and FMA (checked just above).
            return unsafe { self.inverse_avx2(state, targets, commands, tol) };
        }
        // (an x86 CPU without FMA, before 2013, fuses the answer's multiply-add in
        // software here: the same commands, more slowly)
        self.inverse_sized::<Quad>(state, targets, commands, tol)
    }

    /// Every operator's next output is nondecreasing in the next input, so the map rises
    /// at least as fast as its linear part.
    fn min_slope(&self) -> f64 {
        self.q
    }

    fn input_scale(&self) -> f64 {
        self.r.last().copied().filter(|&r| r > 0.0).unwrap_or(1.0)
    }

    /// From x, each operator's output is its band edge or its stored value: in the
    /// direction of the walk the leading edge (the one that drags the output along) moves
    /// with slope 1 - e and the trailing one with 1 + e, where e = k while the input moves
    /// away from the last input and -k while it moves back toward it (the band widens,
    /// then narrows). An operator on its leading edge moves for good; one on its trailing
    /// edge (a state left by a fast sample) until the edge passes its value; one inside
    /// the band until the leading edge reaches it; and at the last input itself the
    /// slopes change. The output is `peek`'s, bit for bit.
    #[inline]
    fn segment(&self, state: &[f64], x: f64, rising: bool) -> Option<Piece> {
        self.segments(state, x).map(|pair| pair[rising as usize])
    }

    /// Both pieces from one sweep of the outputs.
    #[inline]
    fn segments(&self, state: &[f64], x: f64) -> Option<[Piece; 2]> {
        if self.k >= 1.0 {
            return None;
        }
        let n = self.r.len();
        let z: Vec<Quad> = state[..n]
            .chunks(4)
            .map(|c| {
                let mut q = [0.0; 4];
                q[..c.len()].copy_from_slice(c);
                q
            })
            .collect();
        Some(self.scan(&z, state[n], x).1)
    }

    fn check_monotone(&self) -> Result<()> {
        let reason = if self.q <= 0.0 {
            Some(format!("needs q > 0, here q = {}", self.q))
        } else if let Some((j, p)) = self.p.iter().enumerate().find(|(_, &p)| p < 0.0) {
            Some(format!("needs weights >= 0, here weight {j} = {p}"))
        } else if self.k >= 1.0 {
            Some(format!(
                "needs rate_gain * fs < 1, here {} * {} = {}",
                self.gain, self.fs, self.k
            ))
        } else {
            None
        };
        match reason {
            None => Ok(()),
            Some(reason) => Err(Error::NotInvertible {
                reason: format!("the rate-dependent model cannot be inverted: it {reason}"),
            }),
        }
    }
}

/// The compensator of a rate-dependent plant: desired output in, input out, by the
/// plant's own inverse (`Monotone::run_inverse`: the linear pieces of its one-step map,
/// four operators at a time). Its state is the plant's, as the commands drive it. With
/// q > 0 every target whose output a finite command reaches is met to rounding (of the
/// target, or of the operator terms the output sums); a target beyond them (only near
/// the float range, |y| ~ 1e308) saturates: the command of the nearest output a finite
/// command reaches, finite and with a finite output, never a silent 0.
pub type RatePlayInverse = Solved<RatePlay>;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{max_abs_diff, random_input, random_model};
    use crate::{Model, PlayModel, Tolerance};

    /// From the definition, sample by sample, written independently of the kernel.
    fn reference(r: &[f64], p: &[f64], q: f64, gain: f64, fs: f64, v: &[f64]) -> Vec<f64> {
        let mut z = vec![0.0; r.len()];
        let mut prev = 0.0;
        v.iter()
            .map(|&x| {
                let extra = gain * fs * (x - prev).abs();
                let mut y = q * x;
                for j in 0..r.len() {
                    let rk = r[j] + extra;
                    z[j] = (x - rk).max((x + rk).min(z[j]));
                    y += p[j] * z[j];
                }
                prev = x;
                y
            })
            .collect()
    }

    #[test]
    fn equals_the_definition() {
        for n in [1, 3, 4, 10, 13] {
            let (r, p) = random_model(90 + n as u64, n);
            let m = RatePlay::new(r.clone(), p.clone(), 0.3, 2e-4, 1e3).unwrap();
            let v = random_input(91, 3000, 10.0);
            let y = m.simulate(&v).unwrap();
            let want = reference(&r, &p, 0.3, 2e-4, 1e3, &v);
            assert!(max_abs_diff(&y, &want) < 1e-11);
        }
    }

    #[test]
    fn zero_gain_is_the_classical_model() {
        let (r, p) = random_model(80, 8);
        let m = RatePlay::new(r.clone(), p.clone(), 0.5, 0.0, 1e3).unwrap();
        let v = random_input(81, 1000, 10.0);
        let y = m.simulate(&v).unwrap();
        let classic = PlayModel::new(r, p, 0.5).unwrap().simulate(&v).unwrap();
        assert!(max_abs_diff(&y, &classic) < 1e-12);
    }

    #[test]
    fn chunked_equals_whole_equals_per_sample() {
        let (r, p) = random_model(84, 10);
        let m = RatePlay::new(r, p, 0.4, 3e-4, 1e3).unwrap();
        let v = random_input(85, 4000, 8.0);
        let whole = m.simulate(&v).unwrap();
        let mut st = m.zero_state();
        let mut y = vec![0.0; v.len()];
        let (a, b) = v.split_at(1234);
        let (ya, yb) = y.split_at_mut(1234);
        m.simulate_into(a, &mut st, ya).unwrap();
        m.simulate_into(b, &mut st, yb).unwrap();
        assert_eq!(whole, y);
        let mut st2 = m.zero_state();
        let mut st3 = m.zero_state();
        for (k, &x) in v.iter().enumerate() {
            assert_eq!(m.peek(&st2, x).to_bits(), whole[k].to_bits());
            assert_eq!(m.advance(&mut st2, x).to_bits(), whole[k].to_bits());
            m.run(&mut st3, &[x], &mut [0.0]);
        }
        assert_eq!(st, st2);
        assert_eq!(st, st3);
    }

    #[test]
    fn inverse_cancels_the_plant() {
        let (r, p) = random_model(82, 10);
        let m = RatePlay::new(r, p, 0.4, 5e-4, 1e3).unwrap();
        let model = Model::RateDependent(m.clone());
        let comp = model.compensator(Tolerance::default()).unwrap();
        assert_eq!(comp.kind(), "rate-dependent-inverse");
        assert_eq!(comp.accuracy(), 0.0);
        let y_d = random_input(83, 20_000, 8.0);
        let (mut s_inv, mut s_plant) = (comp.zero_state(), m.zero_state());
        let mut v = vec![0.0; y_d.len()];
        comp.simulate_into(&y_d, &mut s_inv, &mut v).unwrap();
        let y = m.simulate(&v).unwrap();
        m.simulate_into(&v, &mut s_plant, &mut vec![0.0; v.len()])
            .unwrap();
        for (a, b) in y.iter().zip(&y_d) {
            assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()), "{a} vs {b}");
        }
        assert_eq!(s_inv, s_plant);
        // far targets: finite commands that still meet them
        let inv = RatePlayInverse::new(m.clone(), Tolerance::default()).unwrap();
        let st = m.zero_state();
        for target in [1e12, -1e12, 1e300] {
            let root = inv.command(&st, target);
            assert!(root.x.is_finite() && root.x != 0.0);
        }
    }

    /// Noisy samples around a random walk: reversals, and fast steps that leave
    /// operators beyond their trailing band edge.
    fn noisy(seed: u64, len: usize, amplitude: f64) -> Vec<f64> {
        let mut rng = crate::testing::Lcg::new(seed);
        random_input(seed, len, amplitude)
            .iter()
            .map(|x| x + 0.3 * amplitude * (rng.uniform() - 0.5).powi(3))
            .collect()
    }

    #[test]
    fn segments_agree_with_peek() {
        let mut rng = crate::testing::Lcg::new(5);
        for (n, gain) in [(1, 0.0), (4, 3e-4), (10, 5e-4), (13, 9e-4)] {
            let (r, p) = random_model(70 + n as u64, n);
            let m = RatePlay::new(r, p, 0.4, gain, 1e3).unwrap();
            let mut st = m.zero_state();
            for &x in &noisy(71, 3000, 8.0) {
                m.advance(&mut st, x);
                let v = m.last_input(&st);
                for x in [v, v + 4.0 * (rng.uniform() - 0.5)] {
                    crate::testing::check_pieces(&m, &st, x);
                }
            }
        }
    }

    #[test]
    fn operators_without_weight_end_no_piece() {
        // r = 1, 2, 3, the middle one without weight: going up from the zero state the
        // map bends where (1 - k) x reaches 1 and 3 only, not at 2
        for gain in [0.0, 2e-4] {
            let m =
                RatePlay::new(vec![1.0, 2.0, 3.0], vec![0.5, 0.0, 0.5], 0.4, gain, 1e3).unwrap();
            let slow = 1.0 - gain * 1e3;
            let st = m.zero_state();
            let x = 1.5 / slow;
            let piece = m.segment(&st, x, true).unwrap();
            assert!(
                (piece.reach - 1.5 / slow).abs() < 1e-12,
                "{gain}: {piece:?}"
            );
            assert!(
                (piece.slope - (0.4 + 0.5 * slow)).abs() < 1e-15,
                "{gain}: {piece:?}"
            );
            crate::testing::check_pieces(&m, &st, x);
            // and the compensator walks across it: targets past the bend at 3 are met
            let inv = RatePlayInverse::new(m.clone(), Tolerance::default()).unwrap();
            meets_each(
                &m,
                &inv,
                &[0.2, 1.5, 2.9, 0.1, -2.5, 3.0],
                1e-14,
                &format!("{gain}"),
            );
        }
    }

    /// The compensator's commands for `targets`, step by step, meet them on the plant to
    /// `within`, and leave the compensator in the plant's state.
    fn meets_each(m: &RatePlay, inv: &RatePlayInverse, targets: &[f64], within: f64, case: &str) {
        let (mut s, mut plant) = (m.zero_state(), m.zero_state());
        for &t in targets {
            let u = inv.advance(&mut s, t);
            let y = m.advance(&mut plant, u);
            assert!((y - t).abs() <= within, "{case}: {y} vs {t}");
        }
        assert_eq!(s, plant, "{case}");
    }

    #[test]
    fn walks_longer_than_max_iter_pieces_still_meet_the_target() {
        // 40 operators crossed by one step from the zero state, a walk of 3 pieces
        // allowed: the bisection answers, exactly as well
        for gain in [0.0, 3e-4] {
            let r: Vec<f64> = (1..=40).map(|j| 0.5 * j as f64).collect();
            let m = RatePlay::new(r, vec![0.02; 40], 0.5, gain, 1e3).unwrap();
            for max_iter in [3, 100] {
                let tol = Tolerance::new(0.0, max_iter).unwrap();
                let inv = RatePlayInverse::new(m.clone(), tol).unwrap();
                let case = format!("{gain} {max_iter}");
                meets_each(&m, &inv, &[30.0, -25.0, 12.0], 1e-13, &case);
            }
        }
    }

    #[test]
    fn walk_equals_the_bracketing_solver_and_cancels_the_plant() {
        let (r, p) = random_model(72, 10);
        let m = RatePlay::new(r, p, 0.5, 5e-4, 1e3).unwrap();
        let inv = RatePlayInverse::new(m.clone(), Tolerance::default()).unwrap();
        let target = m.simulate(&noisy(73, 20_000, 8.0)).unwrap();
        let (mut si, mut sp) = (m.zero_state(), m.zero_state());
        let mut evaluations = 0;
        for &t in &target {
            let root = inv.command(&si, t);
            let old = inv.command_bracketed(&si, t);
            assert!(
                (root.x - old.x).abs() <= 1e-13 * (1.0 + old.x.abs()),
                "{root:?} {old:?}"
            );
            evaluations += root.evaluations;
            let u = inv.advance(&mut si, t);
            assert_eq!(u.to_bits(), root.x.to_bits());
            let y = m.advance(&mut sp, u);
            assert!((y - t).abs() <= 1e-13 * (1.0 + t.abs()), "{y} vs {t}");
        }
        assert_eq!(si, sp);
        // the walk: about two evaluations per sample, not the bracket's four
        assert!(evaluations < 3 * target.len() as u32, "{evaluations}");
    }

    #[test]
    fn reversals_after_fast_steps_meet_targets_past_the_trailing_operators() {
        // A fast step leaves the dragged operators behind the band at its end by its
        // growth; the way back first drags them along the trailing edge, then leaves
        // them. Targets before, at and past that bend, and far past the next operators'
        // breakpoints, after steps of either sign and size: each command is the
        // bracketing solver's to rounding and meets its target on the plant.
        let r = vec![0.5, 1.0, 1.5, 2.0, 2.5];
        let p = vec![0.3, 0.0, 0.2, 0.25, 0.1];
        for k in [0.05, 0.2, 0.6] {
            let m = RatePlay::new(r.clone(), p.clone(), 0.4, k / 1e3, 1e3).unwrap();
            let inv = RatePlayInverse::new(m.clone(), Tolerance::default()).unwrap();
            for (first, step) in [(0.0, 3.0), (1.0, -4.0), (-2.0, 0.7), (2.0, 6.0)] {
                let mut st = m.zero_state();
                m.advance(&mut st, first);
                let y_from = m.advance(&mut st, first + step);
                let back = -step.signum();
                for reach in [0.05, 0.3, 0.8, 1.5, 4.0, 9.0] {
                    // the output a plain play model would lose going back by `reach`
                    let target = y_from + back * reach * 0.6;
                    let root = inv.command(&st, target);
                    let old = inv.command_bracketed(&st, target);
                    let case = format!("k {k}, step {first} -> {step}, reach {reach}");
                    assert!(
                        (root.x - old.x).abs() <= 1e-13 * (1.0 + old.x.abs()),
                        "{case}: {root:?} {old:?}"
                    );
                    let mut plant = st.clone();
                    let (mut comp, u) = (st.clone(), root.x);
                    assert_eq!(
                        inv.advance(&mut comp, target).to_bits(),
                        u.to_bits(),
                        "{case}"
                    );
                    let y = m.advance(&mut plant, u);
                    assert!(
                        (y - target).abs() <= 1e-13 * (1.0 + target.abs()),
                        "{case}: {y}"
                    );
                    assert_eq!(comp, plant, "{case}");
                }
            }
        }
    }

    /// The plant's outputs for the commands `u` from the zero state, and its final state.
    fn drive(m: &RatePlay, u: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let mut st = m.zero_state();
        let y = u.iter().map(|&x| m.advance(&mut st, x)).collect();
        (y, st)
    }

    #[test]
    fn own_inverse_agrees_on_every_path_bit_for_bit() {
        // n up to 24 (past the 16 operators kept in registers), with and without rate
        // gain, on the plant's own outputs and on targets it never produced; every
        // weight positive, and some, most or all of them 0 (operators the compensator
        // advances in free slots of the blocks, and past them in blocks of their own,
        // more than 16 of those too)
        let mut rng = crate::testing::Lcg::new(17);
        let cases = [
            (1, 0.0),
            (3, 3e-4),
            (4, 0.0),
            (10, 9e-4),
            (13, 0.0),
            (17, 3e-4),
            (24, 0.0),
        ];
        type Zeros = fn(usize, f64) -> bool;
        let zeros: [Zeros; 5] = [
            |_, _| false,
            |j, _| j % 4 == 0,
            |_, u| u < 0.5,
            |j, _| j != 5,
            |_, _| true,
        ];
        for ((n, gain), zero) in cases.into_iter().flat_map(|c| zeros.map(|z| (c, z))) {
            let (r, mut p) = random_model(40 + n as u64, n);
            for (j, p) in p.iter_mut().enumerate() {
                if zero(j, rng.uniform()) {
                    *p = 0.0;
                }
            }
            let m = RatePlay::new(r, p, 0.4, gain, 1e3).unwrap();
            let inv = RatePlayInverse::new(m.clone(), Tolerance::default()).unwrap();
            let comp = Model::RateDependentInverse(inv.clone());
            let mut targets = m.simulate(&noisy(41, 3000, 8.0)).unwrap();
            targets.extend((0..1000).map(|_| 20.0 * (rng.uniform() - 0.5)));
            let block = comp.simulate(&targets).unwrap();
            // per sample, and the command without a step, through the solver
            let mut st = m.zero_state();
            for (k, &t) in targets.iter().enumerate() {
                assert_eq!(
                    inv.command(&st, t).x.to_bits(),
                    block[k].to_bits(),
                    "{n} {k}"
                );
                assert_eq!(
                    inv.advance(&mut st, t).to_bits(),
                    block[k].to_bits(),
                    "{n} {k}"
                );
            }
            // the portable lanes, as a machine without AVX2 runs them
            let mut portable = m.zero_state();
            let mut c = vec![0.0; targets.len()];
            let done =
                m.inverse_sized::<Quad>(&mut portable, &targets, &mut c, Tolerance::default());
            assert_eq!(done, targets.len());
            assert_eq!(c, block);
            // the commands drive the plant into the compensator's state and meet the
            // targets to rounding
            let (y, plant_state) = drive(&m, &block);
            assert_eq!(plant_state, st);
            assert_eq!(portable, st);
            for (a, b) in y.iter().zip(&targets) {
                assert!((a - b).abs() <= 1e-13 * (1.0 + b.abs()), "{n}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn unreachable_targets_saturate_at_the_reachable_bound() {
        // q > 0 reaches every output below what the largest float command gives; beyond
        // that the command is the one of the nearest reachable output: finite, with a
        // finite output, never 0, and no finite command further out does better
        let (r, p) = random_model(50, 6);
        for gain in [0.0, 5e-4] {
            let m = RatePlay::new(r.clone(), p.clone(), 0.6, gain, 1e3).unwrap();
            let inv = RatePlayInverse::new(m.clone(), Tolerance::default()).unwrap();
            let targets = [
                1e300,
                1.79e308,
                -1.79e308,
                1.0,
                f64::MAX,
                -f64::MAX,
                2.0,
                -3.0,
            ];
            let mut st = m.zero_state();
            for &t in &targets {
                let before = st.clone();
                let x = inv.advance(&mut st, t);
                let y = m.peek(&before, x);
                assert!(
                    x.is_finite() && x != 0.0 && y.is_finite(),
                    "{gain} {t}: {x} {y}"
                );
                let size: f64 = p.iter().zip(&st).map(|(p, z)| (p * z).abs()).sum::<f64>();
                let met = (y - t).abs() <= 1e-12 * (t.abs() + size);
                if !met {
                    // saturated: short of the target, at the largest float or where the
                    // next float's output overflows
                    let up = t > y;
                    let next = next_float(x, up);
                    let beyond = m.peek(&before, next);
                    assert!(
                        x.abs() == f64::MAX || !beyond.is_finite(),
                        "{gain} {t}: {x} {y} {beyond}"
                    );
                }
            }
        }
    }

    #[test]
    fn rejects_bad_parameters_and_non_invertible_plants() {
        let (r, p) = random_model(86, 4);
        assert!(RatePlay::new(r.clone(), p.clone(), 0.5, -1.0, 1e3).is_err());
        assert!(RatePlay::new(r.clone(), p.clone(), 0.5, 1e-3, 0.0).is_err());
        assert!(RatePlay::new(r.clone(), p.clone(), 0.5, 1e-3, f64::NAN).is_err());
        assert!(RatePlay::new(r.clone(), p.clone(), 0.5, 1e300, 1e300).is_err());
        let tol = Tolerance::default();
        let fast = RatePlay::new(r.clone(), p.clone(), 0.5, 2e-4, 1e4).unwrap();
        let e = Solved::new(fast, tol).unwrap_err().to_string();
        assert!(e.contains("rate_gain * fs < 1") && e.contains("= 2"), "{e}");
        let flat = RatePlay::new(r.clone(), p.clone(), 0.0, 0.0, 1e3).unwrap();
        assert!(Solved::new(flat, tol)
            .unwrap_err()
            .to_string()
            .contains("q = 0"));
        let mut neg = p.clone();
        neg[2] = -0.1;
        let bad = RatePlay::new(r, neg, 0.5, 0.0, 1e3).unwrap();
        assert!(Solved::new(bad, tol)
            .unwrap_err()
            .to_string()
            .contains("weight 2"));
    }

    /// Random models (n 1 to 40, weights 0 in patterns: none, all, all but one, one lane,
    /// all lanes but one, halves, most; +0 and -0; a first threshold of 0 or -0), rate
    /// gains with k = gain fs in [0, 0.99], scales 1e-100 to 1e100, initial states zero
    /// or arbitrary, targets from the plant, random, a sine, holds, near repeats, zeros,
    /// some beyond reach and some NaN: the block through `Model`, the step by step
    /// commands (`advance`, `command`), random chunks and the portable lanes agree bit for
    /// bit, their states are the plant's driven by the commands bit for bit, and the
    /// plant meets every reachable target to rounding.
    #[test]
    fn fuzzed_inverse_paths_agree_bit_for_bit() {
        use crate::model::Hysteresis as _;
        let mut rng = crate::testing::Lcg::new(61);
        let mut u = move || rng.uniform();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        // (a few hundred thousand samples in release; fewer in a debug build)
        let cases = if cfg!(debug_assertions) { 40 } else { 300 };
        let mut samples = 0;
        for case in 0..cases {
            let n = 1 + (u() * 40.0) as usize;
            let scale = 10f64.powf(-100.0 + 200.0 * u());
            let mut r = vec![[0.0, -0.0, scale * 0.3 * u()][(u() * 3.0) as usize]];
            for j in 1..n {
                r.push(r[j - 1] + scale * (0.01 + u()));
            }
            let spread = u() < 0.3;
            let mut p: Vec<f64> = (0..n)
                .map(|_| {
                    if spread {
                        10f64.powf(-6.0 * u())
                    } else {
                        0.01 + u()
                    }
                })
                .collect();
            let (pattern, lane) = ((u() * 10.0) as u32, (u() * 4.0) as usize);
            let (one, frac, sign) = ((u() * n as f64) as usize, u(), (u() * 3.0) as u32);
            for (j, w) in p.iter_mut().enumerate() {
                let zero = match pattern {
                    0 => false,
                    1 => true,
                    2 => j != one,
                    3 => u() < frac,
                    4 => j % 4 == lane,
                    5 => j % 4 != lane,
                    6 => j < n / 2,
                    7 => j >= n / 2,
                    8 => u() < 0.9,
                    _ => j == one,
                };
                if zero {
                    let negative = sign == 1 || (sign == 2 && u() < 0.5);
                    *w = if negative { -0.0 } else { 0.0 };
                }
            }
            let q = 0.01 + 2.0 * u();
            let k = match (u() * 5.0) as u32 {
                0 | 1 => 0.0,
                2 => 1e-6 * u(),
                3 => 0.99,
                _ => 0.99 * u(),
            };
            let fs = [1.0, 1e3, 48e3, 1e6][(u() * 4.0) as usize];
            let m = RatePlay::new(r, p.clone(), q, k / fs, fs).unwrap();
            let tol = match (u() * 8.0) as u32 {
                0 => Tolerance::new(1e-9 * scale * u(), 100).unwrap(),
                1 => Tolerance::new(0.0, 1 + (u() * 3.0) as u32).unwrap(),
                _ => Tolerance::default(),
            };
            let inv = RatePlayInverse::new(m.clone(), tol).unwrap();
            let amp = scale * (0.3 + 30.0 * u());
            let big = amp * (q + p.iter().sum::<f64>());
            let len = 200 + (u() * 3000.0) as usize;
            let nan_rate = if u() < 0.2 { 0.003 } else { 0.0 };
            let mut targets: Vec<f64> = Vec::with_capacity(len + 300);
            while targets.len() < len {
                let seg = 1 + (u() * 300.0) as usize;
                match (u() * 6.4) as u32 {
                    0 | 1 => {
                        let mut st = m.zero_state();
                        let mut x = amp * (2.0 * u() - 1.0);
                        for _ in 0..seg {
                            if u() < 0.1 {
                                x = amp * (2.0 * u() - 1.0);
                            }
                            x += 0.05 * amp * (2.0 * u() - 1.0) + 0.02 * amp * (u() - 0.5).powi(3);
                            targets.push(m.advance(&mut st, x));
                        }
                    }
                    2 => targets.extend((0..seg).map(|_| big * (2.0 * u() - 1.0))),
                    3 => {
                        let (w, phase, a) = (0.001 + 0.2 * u(), 6.3 * u(), big * u());
                        targets.extend((0..seg).map(|i| a * (w * i as f64 + phase).sin()));
                    }
                    4 => {
                        let t = big * (2.0 * u() - 1.0);
                        targets.extend(core::iter::repeat_n(t, seg.min(20)));
                    }
                    5 => {
                        let t = big * (2.0 * u() - 1.0);
                        targets.extend((0..seg).map(|_| t * (1.0 + 1e-15 * (2.0 * u() - 1.0))));
                    }
                    6 => {
                        let far = [1e300, -1e300, f64::MAX, -f64::MAX, 1.7e308, 1e307, -1e306];
                        targets.push(far[(u() * far.len() as f64) as usize]);
                    }
                    _ => {
                        let zeros = [0.0, -0.0, 5e-324, -5e-324, f64::MIN_POSITIVE];
                        let pick = |x: f64| zeros[(x * zeros.len() as f64) as usize];
                        targets.extend((0..seg.min(10)).map(|_| pick(u())));
                    }
                }
            }
            for t in targets.iter_mut() {
                if u() < nan_rate {
                    *t = f64::NAN;
                }
            }
            let mut start = m.zero_state();
            if u() < 0.25 {
                start.iter_mut().for_each(|s| *s = amp * (2.0 * u() - 1.0));
            }
            let case = format!("case {case}: n {n}, scale {scale:e}, k {k}, zeros {pattern}");
            // the block, through the model
            let (mut sa, mut ca) = (start.clone(), vec![0.0; targets.len()]);
            Model::RateDependentInverse(inv.clone()).run(&mut sa, &targets, &mut ca);
            // step by step, and the command without a step
            let mut sb = start.clone();
            for (i, &t) in targets.iter().enumerate() {
                if !t.is_nan() {
                    let x = inv.command(&sb, t).x;
                    assert_eq!(x.to_bits(), ca[i].to_bits(), "{case}: command {i}");
                }
                let x = inv.advance(&mut sb, t);
                assert_eq!(x.to_bits(), ca[i].to_bits(), "{case}: advance {i}");
            }
            // random chunks
            let (mut sc, mut cc) = (start.clone(), vec![0.0; targets.len()]);
            let mut i = 0;
            while i < targets.len() {
                let size = 1 + (u() * if u() < 0.5 { 8.0 } else { 500.0 }) as usize;
                let end = (i + size).min(targets.len());
                inv.run(&mut sc, &targets[i..end], &mut cc[i..end]);
                i = end;
            }
            assert_eq!(bits(&cc), bits(&ca), "{case}: chunks");
            // the portable lanes, a NaN target as the generic step takes it
            let (mut sd, mut cd) = (start.clone(), vec![0.0; targets.len()]);
            let mut i = 0;
            while i < targets.len() {
                i += m.inverse_sized::<Quad>(&mut sd, &targets[i..], &mut cd[i..], tol);
                if i < targets.len() {
                    assert!(targets[i].is_nan(), "{case}: portable stopped at {i}");
                    cd[i] = f64::NAN;
                    i += 1;
                }
            }
            assert_eq!(bits(&cd), bits(&ca), "{case}: portable");
            // the plant driven by the commands (a NaN target: no command, no step)
            let mut plant = start.clone();
            for (i, (&x, &t)) in ca.iter().zip(&targets).enumerate() {
                if t.is_nan() {
                    assert!(x.is_nan(), "{case}: {i}");
                    continue;
                }
                let y = m.advance(&mut plant, x);
                let size = (q * x).abs()
                    + p.iter()
                        .zip(&plant[..n])
                        .map(|(p, z)| (p * z).abs())
                        .sum::<f64>();
                assert!(
                    t.abs() > 1e250 || (y - t).abs() <= tol.abs + 1e-12 * (t.abs() + size),
                    "{case}: at {i} {y} vs {t} (command {x})"
                );
            }
            for (path, s) in [
                ("block", &sa),
                ("steps", &sb),
                ("chunks", &sc),
                ("portable", &sd),
            ] {
                assert_eq!(bits(s), bits(&plant), "{case}: {path}'s state");
            }
            samples += targets.len();
        }
        assert!(samples > 1500 * cases, "{samples}");
    }
}
