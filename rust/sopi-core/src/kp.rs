//! The Krasnosel'skii-Pokrovskii (KP) model (1.4-1.6) on a triangular grid:
//!
//!   Psi[v] = q v + sum_{i >= j} rho_ij M_ij[v],
//!
//! one kernel per node alpha = x_i >= beta = x_j of the grid x_0 < ... < x_K, in
//! `numpy.tril_indices` order (row i, then column j <= i), with the ramp of width a > 0
//!
//!   delta(s) = -1 for s < 0,  -1 + 2 s / a for 0 <= s <= a,  +1 for s > a   (1.4).
//!
//! The memory of (1.5), max(M, delta(v - alpha)) while the input rises and
//! min(M, delta(v - beta)) while it falls, is a ramp of a play operator (2.1):
//! M_ij[v] = delta(F_r[v] - c) with r = (alpha - beta) / 2 and c = (alpha + beta) / 2. So
//! the model keeps one play output per distinct half-width r, and the kernels that share
//! a play sum to a fixed piecewise-linear function of its output, tabulated once (the
//! kernel sums at its breakpoints c and c + a, exactly linear in between): a sample costs
//! one play update and one table look-up per half-width, whatever the number of kernels.
//!
//! The compensator (`KpInverse`) takes its steps itself (`Monotone::advance_inverse`):
//! each play's table segment is looked up once, at the last input, and then followed as
//! the solver's walk over the pieces of the one-step map moves the play, and the plant's
//! step at the command looks up only the plays that it moves. Command and output are the
//! generic solver's, bit for bit.
//!
//! State layout: `[z_1, ..., z_R, v_prev]`, the play outputs for the increasing distinct
//! half-widths r_1 < ... < r_R, then the last input. The zero state is all zero: every
//! kernel at delta(-(alpha + beta) / 2), the demagnetised relays averaged over the ramp.

use core::mem::MaybeUninit;

use crate::check;
use crate::error::{Error, Result};
use crate::model::Hysteresis;
use crate::prelude::*;
use crate::solve::{next_float, Monotone, OwnStep, Piece, Solved, Tolerance};

/// The least ramp width relative to the largest |level|: 64 ulps, so that a kernel's two
/// breakpoints stay apart where `tabulate` counts breakpoints 16 ulps apart as one.
pub const MIN_RAMP: f64 = 64.0 * f64::EPSILON;

/// Distances to a breakpoint below this many ulps of the input count as 0 (the walk of
/// the solver then crosses a breakpoint in one step).
const SNAP: f64 = 4.0;

/// The most plays whose table segments the compensator's step keeps (on the stack); a
/// model with more takes the generic walk.
const WALK_PLAYS: usize = 256;

/// The ramp delta of (1.4), width a.
#[inline(always)]
pub fn ramp(s: f64, a: f64) -> f64 {
    (2.0 * s / a - 1.0).clamp(-1.0, 1.0)
}

/// The kernels of one half-width as a piecewise-linear function of the play output:
/// value[s] + slope[s] (z - origin[s]) on segment s = #{breakpoints <= z}, found through
/// equal buckets over the breakpoints (a bucket holds few of them).
/// (One cache line each: a look-up reads most of it.)
#[derive(Debug, Clone, PartialEq)]
#[repr(align(64))]
struct Table {
    first: f64,
    inv_width: f64,
    /// The last bucket's index, as a float.
    top: f64,
    /// Offsets of this table's segments (m + 1 for its m breakpoints, after an entry
    /// whose upper end is -inf, so that every segment's lower end is that of the one
    /// before) and buckets.
    count: usize,
    /// The most breakpoints in one bucket: the steps of the walk.
    walk: usize,
    segments: usize,
    bucket: usize,
}

/// A segment of a table: value + slope (z - origin) for z in [the upper end of the
/// segment before, above). The upper end sits beside the line, so a look-up's comparison
/// and its value read one cache line (half of one each).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C, align(32))]
struct Segment {
    origin: f64,
    value: f64,
    slope: f64,
    above: f64,
}

impl Segment {
    fn new(origin: f64, value: f64, slope: f64, above: f64) -> Self {
        Self {
            origin,
            value,
            slope,
            above,
        }
    }
}

/// The KP model (1.4-1.6).
#[derive(Debug, Clone, PartialEq)]
pub struct Kp {
    grid: Vec<f64>,
    weights: Vec<f64>,
    a: f64,
    q: f64,
    r: Vec<f64>,
    /// Per kernel (tril order): its play's index and its centre.
    play_of: Vec<usize>,
    centre: Vec<f64>,
    tables: Vec<Table>,
    segments: Vec<Segment>,
    bucket_start: Vec<u32>,
    /// Bounds of the kernels' sum from any state, +-sum |w|, widened by far more than
    /// the rounding of the sums.
    outputs: [f64; 2],
}

/// The numerical inverse of a KP model (the generic solver on its one-step map).
pub type KpInverse = Solved<Kp>;

impl Kp {
    /// A KP model: grid finite, strictly increasing, non-empty; one finite weight per
    /// node, (K+1)(K+2)/2 in `numpy.tril_indices` order; ramp width a finite and > 0; q
    /// finite. Any sign of the weights and q (the compensator needs them >= 0).
    pub fn new(grid: Vec<f64>, weights: Vec<f64>, a: f64, q: f64) -> Result<Self> {
        check::grid(&grid, &weights)?;
        let levels = grid.len();
        check::finite_scalar("a", a)?;
        if a <= 0.0 {
            return Err(Error::InvalidParameter {
                what: "ramp width",
                reason: format!("the ramp width a must be > 0, got {a}"),
            });
        }
        check::finite_scalar("q", q)?;
        // each kernel's output is within [-1, 1]: the weights' sum bounds the output, and
        // an overflowing one would make every output an error (as the Preisach model)
        if !weights.iter().map(|w| w.abs()).sum::<f64>().is_finite() {
            return Err(Error::InvalidParameter {
                what: "weights",
                reason: "the weights are too large: their sum overflows".into(),
            });
        }
        // the centres, half-widths and ramp ends must stay finite
        let (lo, hi) = (grid[0], grid[levels - 1]);
        if !((hi - lo).is_finite() && (hi + a).is_finite() && (lo - a).is_finite()) {
            return Err(Error::InvalidParameter {
                what: "grid",
                reason: format!(
                    "the grid [{lo}, {hi}] with ramp width {a} is too wide for floating point"
                ),
            });
        }
        // A ramp narrower than the rounding of the levels cannot be tabulated (its two
        // breakpoints c and c + a count as one, as breakpoints a few ulps apart do, and
        // the sum would ramp over a whole cell instead); such a kernel is a relay: the
        // Preisach model's.
        let span = grid[0].abs().max(grid[levels - 1].abs());
        // (64 ulps of the largest |level|, or of the smallest float on a subnormal grid)
        let least = (MIN_RAMP * span).max(64.0 * f64::from_bits(1));
        if a < least {
            return Err(Error::InvalidParameter {
                what: "ramp width",
                reason: format!(
                    "the ramp width a = {a:e} is below the rounding of the grid's levels: \
                     it must be >= {least:.3e} here (64 ulps of the largest |level|, \
                     {span}); for relays that switch at once use a Preisach model"
                ),
            });
        }
        let mut half = Vec::with_capacity(weights.len());
        let mut centre = Vec::with_capacity(weights.len());
        for i in 0..levels {
            for j in 0..=i {
                half.push((grid[i] - grid[j]) / 2.0);
                centre.push(grid[i] / 2.0 + grid[j] / 2.0);
            }
        }
        // Half-widths equal but for the rounding of the grid (as on an equally spaced grid
        // of floats) share one play, the smallest of them: the kernels then differ from
        // (1.5) by that rounding only, and a sample costs one play per true half-width.
        let tol = 16.0 * f64::EPSILON * span;
        let mut r = half.clone();
        r.sort_by(f64::total_cmp);
        r.dedup_by(|later, kept| *later - *kept <= tol);
        let play_of: Vec<usize> = half
            .iter()
            .map(|h| r.partition_point(|x| x <= h) - 1)
            .collect();
        let mut m = Self {
            grid,
            weights,
            a,
            q,
            r,
            play_of,
            centre,
            tables: Vec::new(),
            segments: Vec::new(),
            bucket_start: Vec::new(),
            outputs: [0.0; 2],
        };
        let size: f64 = m.weights.iter().map(|w| w.abs()).sum();
        let slack = 1e-9 * (1.0 + size);
        m.outputs = [-size - slack, size + slack];
        m.tabulate();
        // a ramp's slope 2 rho / a beyond the float range: every output on it would be
        // NaN (inf times a zero distance), so refused here, by name
        if m.segments.iter().any(|seg| !seg.slope.is_finite()) {
            return Err(Error::InvalidParameter {
                what: "weights",
                reason: format!(
                    "the weights are too large for the ramp width a = {a:e}: a ramp's \
                     slope 2 rho / a overflows (smaller weights or a wider ramp)"
                ),
            });
        }
        Ok(m)
    }

    /// The tables of the kernel sums, one per half-width.
    fn tabulate(&mut self) {
        let a = self.a;
        let mut groups = vec![Vec::new(); self.r.len()];
        for (k, &p) in self.play_of.iter().enumerate() {
            groups[p].push(k);
        }
        for kernels in groups {
            // the sum of this play's kernels at z, kernel by kernel
            let direct = |z: f64| -> f64 {
                kernels
                    .iter()
                    .map(|&k| self.weights[k] * ramp(z - self.centre[k], a))
                    .sum()
            };
            // The breakpoints of the kernels that weigh: one of weight 0 adds nothing, so
            // its kinks are not the sum's (a fit leaves most weights 0, and each kink
            // would cost the solver's walk a piece). A play whose kernels all weigh 0
            // keeps one breakpoint, its table 0 on both sides.
            let mut t: Vec<f64> = kernels
                .iter()
                .filter(|&&k| self.weights[k] != 0.0)
                .flat_map(|&k| [self.centre[k], self.centre[k] + a])
                .collect();
            if t.is_empty() {
                t.push(self.centre[kernels[0]]);
            }
            t.sort_by(f64::total_cmp);
            // Breakpoints equal but for rounding (c + a of one kernel and the next one's
            // centre c on a grid of spacing a) are one: the segment between them, a few
            // ulps long, would only cost the solver's walk a step (its slope is the
            // rounding of two sums divided by a few ulps, of any sign) and a look-up a
            // second comparison.
            let tol = 16.0 * f64::EPSILON * t[0].abs().max(t[t.len() - 1].abs());
            t.dedup_by(|later, kept| *later - *kept <= tol);
            let (first, last) = (t[0], t[t.len() - 1]);
            // the entry before segment 0: its upper end, -inf, is segment 0's lower one
            let inf = f64::INFINITY;
            self.segments.push(Segment::new(0.0, 0.0, 0.0, -inf));
            let segments = self.segments.len();
            let low: f64 = kernels.iter().map(|&k| -self.weights[k]).sum();
            let high: f64 = kernels.iter().map(|&k| self.weights[k]).sum();
            self.segments.push(Segment::new(first, low, 0.0, t[0]));
            let at: Vec<f64> = t.iter().map(|&x| direct(x)).collect();
            for s in 1..t.len() {
                let slope = (at[s] - at[s - 1]) / (t[s] - t[s - 1]);
                self.segments
                    .push(Segment::new(t[s - 1], at[s - 1], slope, t[s]));
            }
            self.segments.push(Segment::new(last, high, 0.0, inf));
            // Equal buckets over the breakpoints, refined until none holds two (or 16
            // per breakpoint): the walk of a look-up is then one step.
            let mut table = Table {
                first,
                inv_width: 0.0,
                top: 0.0,
                count: t.len(),
                segments,
                bucket: self.bucket_start.len(),
                walk: t.len(),
            };
            let mut start = vec![0u32];
            if last > first {
                for per_point in [2, 4, 8, 16] {
                    // (bucket indices fit a u32, which `phi` converts to)
                    let buckets = (per_point * t.len()).min(u32::MAX as usize);
                    table.top = (buckets - 1) as f64;
                    table.inv_width = buckets as f64 / (last - first);
                    let mut held = vec![0u32; buckets];
                    for &x in &t {
                        held[table.bucket_of(x)] += 1;
                    }
                    table.walk = held.iter().copied().max().unwrap_or(0) as usize;
                    // bucket_start[b]: the breakpoints in the buckets below b, all < any z
                    // in bucket b (the bucket is monotone in z)
                    start = held
                        .iter()
                        .scan(0u32, |acc, &h| {
                            let before = *acc;
                            *acc += h;
                            Some(before)
                        })
                        .collect();
                    if table.walk <= 1 {
                        break;
                    }
                }
            }
            self.bucket_start.extend(start);
            self.tables.push(table);
        }
    }

    pub fn grid(&self) -> &[f64] {
        &self.grid
    }

    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    pub fn a(&self) -> f64 {
        self.a
    }

    pub fn q(&self) -> f64 {
        self.q
    }

    /// The distinct half-widths (alpha - beta) / 2, increasing: the plays of the state.
    pub fn half_widths(&self) -> &[f64] {
        &self.r
    }

    /// Number of kernels, (K+1)(K+2)/2.
    pub fn n(&self) -> usize {
        self.weights.len()
    }

    /// The sum of play p's kernels at play output z (its table), without branches on z:
    /// the bucket gives a lower bound on the segment, and a fixed number of steps (the
    /// most breakpoints a bucket holds) walks to it. Below the first breakpoint the
    /// bucket is 0 and the walk stays at segment 0; at or above the last, the last bucket
    /// walks past every breakpoint to segment m.
    #[inline(always)]
    fn phi(&self, p: usize, z: f64) -> f64 {
        self.value_at(p, self.locate(self.table(p), z), z)
    }

    /// The segment of table `t` that holds z: #{breakpoints <= z}, in 0..=m.
    #[inline(always)]
    fn locate(&self, t: &Table, z: f64) -> usize {
        let f = t.bucket_float(z);
        // the walk compares with z short of +inf, which then counts every breakpoint but
        // not the +inf after them (computed beside the bucket, not after it)
        let z = least(z, f64::MAX);
        // SAFETY: f is in [0, top] and not NaN (`bucket_float`), so the cast is exact and
        // b < buckets (`tabulate` lays out that many from t.bucket); bucket_start[..] <= m
        let mut s = unsafe {
            let b = f.to_int_unchecked::<u32>() as usize;
            *self.bucket_start.get_unchecked(t.bucket + b) as usize
        };
        // the walk stops at segment m, whose upper end is +inf: s stays in 0..=m (every
        // table walks at least one step, the first without a loop around it)
        s += (self.above(t, s) <= z) as usize;
        for _ in 1..t.walk {
            s += (self.above(t, s) <= z) as usize;
        }
        s
    }

    // The accessors of the tables below index without bounds checks (a third of the
    // compensator's instructions were the checks). Their arguments are in range by
    // construction: p < the number of plays (the loops over the state), and a segment
    // index s of table t in 0..=m (m = t.count), as `locate` and `seek` give it.

    /// Play p's table.
    #[inline(always)]
    fn table(&self, p: usize) -> &Table {
        debug_assert!(p < self.tables.len());
        // SAFETY: p < the number of plays (above)
        unsafe { self.tables.get_unchecked(p) }
    }

    /// Segment s of table t, for s in -1..=m given as s + 1 (the entry before segment 0
    /// at 0).
    #[inline(always)]
    fn entry(&self, t: &Table, s1: usize) -> &Segment {
        debug_assert!(s1 <= t.count + 1 && t.segments >= 1);
        // SAFETY: s1 - 1 in -1..=m, and `tabulate` lays out the entry before segment 0
        // and the m + 1 segments from t.segments - 1
        unsafe { self.segments.get_unchecked(t.segments + s1 - 1) }
    }

    /// Segment s of table t.
    #[inline(always)]
    fn segment_of(&self, t: &Table, s: usize) -> &Segment {
        self.entry(t, s + 1)
    }

    /// Play p's kernel sum at z on its table's segment s (`phi`'s value where s is
    /// `locate`'s).
    #[inline(always)]
    fn value_at(&self, p: usize, s: usize, z: f64) -> f64 {
        let g = self.segment_of(self.table(p), s);
        g.value + g.slope * (z - g.origin)
    }

    /// The ends of segment s of table t: the breakpoints below and above it (-inf below
    /// segment 0, +inf above segment m).
    #[inline(always)]
    fn below(&self, t: &Table, s: usize) -> f64 {
        self.entry(t, s).above
    }

    #[inline(always)]
    fn above(&self, t: &Table, s: usize) -> f64 {
        self.segment_of(t, s).above
    }

    /// `locate` from a segment s near z: #{breakpoints <= z}, walked to from s (a few
    /// steps where z has moved little; the infinite ends stop the walk).
    #[inline(always)]
    fn seek(&self, t: &Table, mut s: usize, z: f64) -> usize {
        // (stays in 0..=m: no z is below the -inf, and the count stops an infinite z)
        while s < t.count && self.above(t, s) <= z {
            s += 1;
        }
        while self.below(t, s) > z {
            s -= 1;
        }
        s
    }

    /// Play p's share of the piece of the one-step map from x, rising if `RISING`, its
    /// output zn at x (from zp before) on its table segment s (`locate`'s): the slope it
    /// adds (0 while it stands) and how far the piece may reach for it. Selects, not
    /// branches, on whether the input drags it: that changes from sample to sample.
    #[inline(always)]
    fn share<const RISING: bool>(
        &self,
        t: &Table,
        s: usize,
        (zp, zn, r): (f64, f64, f64),
        x: f64,
        snap: f64,
    ) -> (f64, f64) {
        // the stored output ahead of x (> 0) or behind it, in the walk's direction
        let d = if RISING { zp - x } else { x - zp };
        let (ahead, past) = (d + r, d - r);
        // dragged by the input (or by the band's far edge, in a state no input leaves,
        // until that edge passes it), the play moves with slope 1 along its table
        let dragged = (ahead <= snap) | (past > snap);
        let far = if past > snap { past } else { f64::INFINITY };
        let (slope, dist) = if RISING {
            // segment s spans [below, above)
            (self.segment_of(t, s).slope, self.above(t, s) - zn)
        } else {
            // at a breakpoint, the segment below it (segment 0 for a z at -inf)
            let s = s - (s > 0 && self.below(t, s) == zn) as usize;
            (self.segment_of(t, s).slope, zn - self.below(t, s))
        };
        (
            pick(dragged, slope, 0.0),
            pick(dragged, least(dist, far), ahead),
        )
    }

    /// The piece of the one-step map from x, rising if `RISING` (`Monotone::segment`),
    /// with each play's table segment at its output found by `find` (as `locate` finds
    /// it).
    #[inline(always)]
    fn piece<const RISING: bool>(&self, state: &[f64], x: f64, find: &mut impl Find) -> Piece {
        let nr = self.r.len();
        let snap = SNAP * f64::EPSILON * x.abs();
        let mut acc = [0.0; 4];
        let (mut slope, mut reach) = (0.0, f64::INFINITY);
        for (p, (&zp, &r)) in state[..nr].iter().zip(&self.r).enumerate() {
            let zn = play(x, r, zp);
            let s = find.find(self, p, zn);
            acc[p & 3] += self.value_at(p, s, zn);
            let (ds, dr) = self.share::<RISING>(self.table(p), s, (zp, zn, r), x, snap);
            slope += ds;
            reach = least(reach, dr);
        }
        Piece {
            y: self.q * x + ((acc[0] + acc[1]) + (acc[2] + acc[3])),
            slope: self.q + slope,
            reach,
        }
    }

    /// Whether `target` lies beyond every output of the model from any state, by more
    /// than the rounding of its sums (q = 0: every kernel is in [-1, 1]): no walk over
    /// the pieces reaches it.
    #[inline(always)]
    fn out_of_reach(&self, target: f64) -> bool {
        let [lo, hi] = self.outputs;
        self.q == 0.0 && !(lo..=hi).contains(&target)
    }

    /// Both pieces from x, falling then rising (`Monotone::segments`), with one table
    /// look-up per play.
    #[inline(always)]
    fn pair(&self, state: &[f64], x: f64) -> [Piece; 2] {
        let nr = self.r.len();
        let snap = SNAP * f64::EPSILON * x.abs();
        let mut acc = [0.0; 4];
        let (mut up, mut above) = (0.0, f64::INFINITY);
        let (mut down, mut below) = (0.0, f64::INFINITY);
        for (p, (&zp, &r)) in state[..nr].iter().zip(&self.r).enumerate() {
            let zn = play(x, r, zp);
            let t = self.table(p);
            let s = self.locate(t, zn);
            acc[p & 3] += self.value_at(p, s, zn);
            let (ds, dr) = self.share::<true>(t, s, (zp, zn, r), x, snap);
            up += ds;
            above = least(above, dr);
            let (ds, dr) = self.share::<false>(t, s, (zp, zn, r), x, snap);
            down += ds;
            below = least(below, dr);
        }
        let y = self.q * x + ((acc[0] + acc[1]) + (acc[2] + acc[3]));
        [
            Piece::new(y, self.q + down, below),
            Piece::new(y, self.q + up, above),
        ]
    }

    /// `Solved::walk` toward `target` from the last input x0 (output y0, the plays' table
    /// segments there in `at`), rising if `RISING`, over `piece`'s pieces (the first one
    /// `segments`' that way, its sums in its order): the linear answer on the piece that
    /// holds the target and that piece's slope; `None` where the walk fails (out of
    /// reach, too many pieces, a piece not usable).
    #[inline(always)]
    fn walk<const RISING: bool>(
        &self,
        state: &[f64],
        (target, y0): (f64, f64),
        at: &mut [u32],
        tol: Tolerance,
    ) -> Option<(f64, f64)> {
        let nr = self.r.len();
        let x0 = state[nr];
        // the plays stand where x0 left them, on the segments in `at`
        let snap = SNAP * f64::EPSILON * x0.abs();
        let (mut slope, mut reach) = (0.0, f64::INFINITY);
        for (p, ((&k, &z), &r)) in at.iter().zip(&state[..nr]).zip(&self.r).enumerate() {
            let (ds, dr) = self.share::<RISING>(self.table(p), k as usize, (z, z, r), x0, snap);
            slope += ds;
            reach = least(reach, dr);
        }
        let mut piece = Piece::new(y0, self.q + slope, reach);
        let find = &mut Follow(at);
        let sign = if RISING { 1.0 } else { -1.0 };
        let (mut x, mut steps) = (x0, 0u32);
        loop {
            if !(piece.slope >= 0.0 && piece.slope.is_finite() && piece.reach >= 0.0) {
                return None;
            }
            if piece.slope > 0.0 {
                let dx = (target - piece.y) / piece.slope;
                if sign * dx <= piece.reach {
                    let x = x + dx;
                    return x.is_finite().then_some((x, piece.slope));
                }
            } else if sign * (target - piece.y) <= 0.0 {
                return Some((x, 0.0));
            }
            if !piece.reach.is_finite() || steps >= tol.max_iter {
                return None;
            }
            let mut next = x + sign * piece.reach;
            if next == x {
                next = next_float(x, RISING);
            }
            if !next.is_finite() {
                return None;
            }
            x = next;
            steps += 1;
            piece = self.piece::<RISING>(state, x, find);
        }
    }

    /// The output for input x with the play outputs z already advanced to x. Four
    /// partial sums, in one fixed order for `run`, `advance` and `peek` (the same bits),
    /// keep the additions from waiting on each other.
    #[inline(always)]
    fn output(&self, z: impl Iterator<Item = f64>, x: f64) -> f64 {
        let mut acc = [0.0; 4];
        for (p, zp) in z.enumerate() {
            acc[p & 3] += self.phi(p, zp);
        }
        self.q * x + ((acc[0] + acc[1]) + (acc[2] + acc[3]))
    }

    /// Each kernel's output M_ij in [-1, 1] over `v` from `state` (updated), row-major
    /// (samples x kernels, kernels in tril order) into `out`: the design matrix of a fit.
    pub fn operators_into(&self, v: &[f64], state: &mut [f64], out: &mut [f64]) -> Result<()> {
        self.check_state(state)?;
        check::finite("input", v)?;
        let n = self.n();
        check::length("kernel output buffer", v.len() * n, out.len())?;
        let nr = self.r.len();
        for (&x, row) in v.iter().zip(out.chunks_exact_mut(n.max(1))) {
            for (zp, &r) in state.iter_mut().zip(&self.r) {
                *zp = play(x, r, *zp);
            }
            for ((o, &p), &c) in row.iter_mut().zip(&self.play_of).zip(&self.centre) {
                *o = ramp(state[p] - c, self.a);
            }
        }
        if let Some(&x) = v.last() {
            state[nr] = x;
        }
        Ok(())
    }
}

impl Table {
    #[inline(always)]
    fn bucket_of(&self, z: f64) -> usize {
        self.bucket_float(z) as usize
    }

    /// The bucket of z as a float in [0, top], never NaN: monotone in z, so a breakpoint
    /// in a lower bucket is below z (the selects, shorter than `max` and `min`, also map
    /// a NaN product, 0 * inf, to 0).
    #[inline(always)]
    fn bucket_float(&self, z: f64) -> f64 {
        let f = (z - self.first) * self.inv_width;
        let f = if f > 0.0 { f } else { 0.0 };
        if f < self.top {
            f
        } else {
            self.top
        }
    }
}

impl Hysteresis for Kp {
    fn state_len(&self) -> usize {
        self.r.len() + 1
    }

    fn check_state(&self, state: &[f64]) -> Result<()> {
        check::length("KP state", self.state_len(), state.len())?;
        check::finite("KP state", state)
    }

    #[inline]
    fn advance(&self, state: &mut [f64], x: f64) -> f64 {
        let nr = self.r.len();
        let (z, last) = state.split_at_mut(nr);
        for (zp, &r) in z.iter_mut().zip(&self.r) {
            *zp = play(x, r, *zp);
        }
        last[0] = x;
        self.output(z.iter().copied(), x)
    }

    #[inline]
    fn peek(&self, state: &[f64], x: f64) -> f64 {
        let z = state.iter().zip(&self.r).map(|(&zp, &r)| play(x, r, zp));
        self.output(z, x)
    }

    fn run(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        let nr = self.r.len();
        let (z, last) = state.split_at_mut(nr);
        // Each play's kernel sum, looked up again only when its output moves (most plays
        // stand still on most samples of a noisy or slowly varying input). The sums are
        // the look-up's values, added in `output`'s order: the same bits as `advance`.
        let mut phi: Vec<f64> = z
            .iter()
            .enumerate()
            .map(|(p, &zp)| self.phi(p, zp))
            .collect();
        for (&x, out) in v.iter().zip(y.iter_mut()) {
            let mut acc = [0.0; 4];
            for (p, ((zp, &r), f)) in z.iter_mut().zip(&self.r).zip(phi.iter_mut()).enumerate() {
                let zn = play(x, r, *zp);
                if zn != *zp {
                    *zp = zn;
                    *f = self.phi(p, zn);
                }
                acc[p & 3] += *f;
            }
            *out = self.q * x + ((acc[0] + acc[1]) + (acc[2] + acc[3]));
        }
        if let Some(&x) = v.last() {
            last[0] = x;
        }
    }
}

impl Monotone for Kp {
    fn last_input(&self, state: &[f64]) -> f64 {
        state[self.r.len()]
    }

    /// Each kernel is nondecreasing in the input, so the slope is at least q.
    fn min_slope(&self) -> f64 {
        self.q
    }

    /// Below x_0 every kernel is at -1, above x_K + a at +1: each by a few ulps of the
    /// largest |level| farther out, the rounding of the kernels' centres, half-widths and
    /// play outputs (at x_K + a itself a kernel could still be an ulp short of +1, and a
    /// target at the full output then missed by that ulp's share of the ramp, 3e-5).
    fn saturation(&self) -> Option<(f64, f64)> {
        let (lo, hi) = (self.grid[0], self.grid[self.grid.len() - 1] + self.a);
        let margin = 8.0 * f64::EPSILON * lo.abs().max(hi.abs());
        Some((lo - margin, hi + margin))
    }

    fn input_scale(&self) -> f64 {
        self.grid[self.grid.len() - 1] - self.grid[0] + self.a
    }

    /// The kernel sums at the current play outputs, looked up once: an evaluation looks
    /// up again only the plays that its input moves (near the current input, the few of
    /// small half-width), and adds the sums in `output`'s order, so the values are
    /// `peek`'s bit for bit.
    fn with_one_step<R>(&self, state: &[f64], f: impl FnOnce(&dyn Fn(f64) -> f64) -> R) -> R {
        const MAX: usize = 256;
        let nr = self.r.len();
        if nr > MAX {
            return f(&|x| self.peek(state, x));
        }
        let z = &state[..nr];
        let mut now = [0.0; MAX];
        for (p, (slot, &zp)) in now.iter_mut().zip(z).enumerate() {
            *slot = self.phi(p, zp);
        }
        f(&|x| {
            let mut acc = [0.0; 4];
            for (p, ((&zp, &r), &cached)) in z.iter().zip(&self.r).zip(&now).enumerate() {
                let zn = play(x, r, zp);
                acc[p & 3] += if zn != zp { self.phi(p, zn) } else { cached };
            }
            self.q * x + ((acc[0] + acc[1]) + (acc[2] + acc[3]))
        })
    }

    /// Each play moves with slope 1 once the input drags it (and then its table is linear
    /// between knots), and stands still until then: the pieces end where a play starts
    /// to move or a moving one reaches a knot of its table. The output is `peek`'s, bit
    /// for bit.
    #[inline]
    fn segment(&self, state: &[f64], x: f64, rising: bool) -> Option<Piece> {
        Some(match rising {
            true => self.piece::<true>(state, x, &mut Lookup),
            false => self.piece::<false>(state, x, &mut Lookup),
        })
    }

    /// The compensator's step with each play's table segment and kernel sum looked up
    /// once, at the last input: the walk follows the segments from piece to piece as it
    /// moves the plays, and the plant's step at the command looks up only the plays that
    /// the command moves. The pieces are `segments`' and `segment`'s and the walk is
    /// `Solved::walk`'s, step for step, so the command is the generic walk's bit for bit,
    /// and the output is `advance`'s. A target beyond every output the plant reaches
    /// (q = 0) goes to the bracketing solver at once, without the walk to where the
    /// kernels saturate that would fail.
    fn advance_inverse(&self, state: &mut [f64], target: f64, tol: Tolerance) -> OwnStep {
        let nr = self.r.len();
        if nr > WALK_PLAYS {
            return OwnStep::Generic;
        }
        let x0 = state[nr];
        // (not zeroed, which would cost more than the step: the first nr slots of each
        // are written before any is read)
        let mut at = [MaybeUninit::<u32>::uninit(); WALK_PLAYS];
        let mut sums = [MaybeUninit::<f64>::uninit(); WALK_PLAYS];
        let mut next = [MaybeUninit::<f64>::uninit(); WALK_PLAYS];
        // Each play's segment and sum where it stands, looked up without waiting for its
        // step to x0, which leaves it there (play(x0, r, z) is z, bit for bit, exactly
        // when z is in [x0 - r, x0 + r]): so `advance` leaves the plays, and a state
        // where one is not (one that no input leaves) takes the generic walk.
        let band = |still: bool, (&z, &r): (&f64, &f64)| still & (x0 - r <= z) & (z <= x0 + r);
        if !state[..nr].iter().zip(&self.r).fold(true, band) {
            return OwnStep::Generic;
        }
        let mut acc = [0.0; 4];
        for (p, ((s, y), &z)) in at.iter_mut().zip(&mut sums).zip(&state[..nr]).enumerate() {
            let t = self.table(p);
            let k = self.locate(t, z);
            s.write(k as u32);
            acc[p & 3] += *y.write(self.value_at(p, k, z));
        }
        // SAFETY: the loop above wrote slots 0..nr
        let (at, sums) = unsafe { (init(&mut at[..nr]), init(&mut sums[..nr])) };
        // the output at x0, `segments`' (the same sums in the same order)
        let y0 = self.q * x0 + ((acc[0] + acc[1]) + (acc[2] + acc[3]));
        // the command, and the slope of its piece where its output is to be checked
        let (x, slope) = if (target - y0).abs() <= tol.abs {
            (x0, None)
        } else if !target.is_finite() || self.out_of_reach(target) {
            return OwnStep::Bracket;
        } else {
            let walk = match target > y0 {
                true => self.walk::<true>(state, (target, y0), at, tol),
                false => self.walk::<false>(state, (target, y0), at, tol),
            };
            match walk {
                Some((x, slope)) => (x, Some(slope)),
                None => return OwnStep::Bracket,
            }
        };
        // the plant's step: a play that the command leaves where it stood keeps its sum
        let mut acc = [0.0; 4];
        let z = &state[..nr];
        for (p, ((slot, &zp), &r)) in next.iter_mut().zip(z).zip(&self.r).enumerate() {
            let zn = play(x, r, zp);
            slot.write(zn);
            acc[p & 3] += if zn.to_bits() == zp.to_bits() {
                sums[p]
            } else {
                let s = Follow(at).find(self, p, zn);
                self.value_at(p, s, zn)
            };
        }
        let y = self.q * x + ((acc[0] + acc[1]) + (acc[2] + acc[3]));
        if slope.is_some_and(|slope| !tol.meets(x, y, target, slope)) {
            return OwnStep::Bracket;
        }
        // SAFETY: slots 0..nr were written in the loop above
        state[..nr].copy_from_slice(unsafe { init(&mut next[..nr]) });
        state[nr] = x;
        OwnStep::Done(x, y)
    }

    /// Both pieces with one table look-up per play.
    #[inline]
    fn segments(&self, state: &[f64], x: f64) -> Option<[Piece; 2]> {
        Some(self.pair(state, x))
    }

    fn check_monotone(&self) -> Result<()> {
        if self.q < 0.0 || self.weights.iter().any(|&w| w < 0.0) {
            return Err(Error::NotInvertible {
                reason: "the KP model is not monotone (negative weights or q < 0), so it has \
                         no inverse"
                    .into(),
            });
        }
        Ok(())
    }
}

/// The play operator's step f_r(v, z) = max(v - r, min(v + r, z)) (2.2), as
/// `play::play` but with compare-and-select for min and max: shorter than `f64::min` and
/// `f64::max`, which also handle NaN (inputs and states are finite here; a NaN v leaves
/// z as it is), on the chain from a play's output to its table look-up; and on a tie it
/// keeps z, or the min (the same bits every time, where those leave the sign of a zero
/// open). Every KP path steps its plays with it.
#[inline(always)]
fn play(v: f64, r: f64, z: f64) -> f64 {
    most(least(z, v + r), v - r)
}

/// a if c, else b, without a branch (either may be any float).
#[inline(always)]
fn pick(c: bool, a: f64, b: f64) -> f64 {
    let mask = (c as u64).wrapping_neg();
    f64::from_bits((a.to_bits() & mask) | (b.to_bits() & !mask))
}

/// The larger of a and b, neither NaN (a on a tie).
#[inline(always)]
fn most(a: f64, b: f64) -> f64 {
    if b > a {
        b
    } else {
        a
    }
}

/// The smaller of a and b, neither NaN (a compare and a select, where `f64::min` also
/// handles NaN).
#[inline(always)]
fn least(a: f64, b: f64) -> f64 {
    if b < a {
        b
    } else {
        a
    }
}

/// How `Kp::piece` finds a play's table segment at its output.
trait Find {
    fn find(&mut self, kp: &Kp, p: usize, z: f64) -> usize;
}

/// A fresh look-up (`Kp::locate`).
struct Lookup;

impl Find for Lookup {
    #[inline(always)]
    fn find(&mut self, kp: &Kp, p: usize, z: f64) -> usize {
        kp.locate(kp.table(p), z)
    }
}

/// From each play's last segment (`Kp::seek`), which it then keeps: a few steps where the
/// output moved little.
struct Follow<'a>(&'a mut [u32]);

impl Find for Follow<'_> {
    #[inline(always)]
    fn find(&mut self, kp: &Kp, p: usize, z: f64) -> usize {
        let s = kp.seek(kp.table(p), self.0[p] as usize, z);
        self.0[p] = s as u32;
        s
    }
}

/// The slice of written slots.
///
/// # Safety
/// Every slot of `slots` has been written.
#[inline(always)]
unsafe fn init<T: Copy>(slots: &mut [MaybeUninit<T>]) -> &mut [T] {
    // SAFETY: MaybeUninit<T> has T's layout, and the caller vouches for the values
    unsafe { &mut *(slots as *mut [MaybeUninit<T>] as *mut [T]) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::Tolerance;
    use crate::testing::{random_input, Lcg};

    /// (1.4)-(1.6) as written, kernel by kernel, from the zero state.
    fn literal(grid: &[f64], w: &[f64], a: f64, q: f64, v: &[f64]) -> Vec<f64> {
        let delta = |s: f64| {
            if s < 0.0 {
                -1.0
            } else if s > a {
                1.0
            } else {
                -1.0 + 2.0 * s / a
            }
        };
        let mut nodes = Vec::new();
        for i in 0..grid.len() {
            for j in 0..=i {
                nodes.push((grid[i], grid[j]));
            }
        }
        let mut m: Vec<f64> = nodes
            .iter()
            .map(|&(al, be)| delta(-(al + be) / 2.0))
            .collect();
        let mut prev = 0.0;
        v.iter()
            .map(|&s| {
                for (mk, &(al, be)) in m.iter_mut().zip(&nodes) {
                    if s > prev {
                        *mk = mk.max(delta(s - al));
                    } else if s < prev {
                        *mk = mk.min(delta(s - be));
                    }
                }
                prev = s;
                q * s + w.iter().zip(&m).map(|(a, b)| a * b).sum::<f64>()
            })
            .collect()
    }

    fn random_kp(seed: u64, levels: usize, uniform: bool, positive: bool) -> Kp {
        let mut rng = Lcg::new(seed);
        let grid: Vec<f64> = if uniform {
            (0..levels)
                .map(|k| -9.5 + 19.0 * k as f64 / levels as f64)
                .collect()
        } else {
            let mut g = Vec::new();
            let mut x = -10.0;
            for _ in 0..levels {
                x += 0.1 + 2.0 * rng.uniform();
                g.push(x);
            }
            g
        };
        let n = levels * (levels + 1) / 2;
        let w = (0..n)
            .map(|_| {
                let u = rng.uniform();
                if positive {
                    u
                } else {
                    2.0 * u - 1.0
                }
            })
            .collect();
        let a = 0.2 + 3.0 * rng.uniform();
        Kp::new(grid, w, a, if positive { 0.3 } else { -0.2 }).unwrap()
    }

    #[test]
    fn a_ramp_below_the_levels_rounding_is_refused() {
        // at a = 3e-14 on levels 10 and 11 the kernel sums ramped over the whole cell
        // (c and c + a counted as one breakpoint): refused, naming the least width
        let err = Kp::new(vec![10.0, 11.0], vec![1.0; 3], 3e-14, 0.0).unwrap_err();
        assert!(err.to_string().contains("ramp width a = 3e-14"), "{err}");
        let least = MIN_RAMP * 11.0;
        assert!(Kp::new(vec![10.0, 11.0], vec![1.0; 3], least / 2.0, 0.0).is_err());
        // on a subnormal grid, 64 of the smallest floats
        assert!(Kp::new(vec![-1e-323, 1e-323], vec![1.0; 3], 5e-324, 0.0).is_err());
        // weights whose ramp slope overflows (NaN outputs on the ramp): refused
        let err = Kp::new(vec![-2.66, -2.0], vec![1e296; 3], 1e-13, 0.0).unwrap_err();
        assert!(
            err.to_string().contains("slope 2 rho / a overflows"),
            "{err}"
        );
        // at the least width the table holds both ends of every ramp
        let m = Kp::new(vec![10.0, 11.0], vec![1.0; 3], least, 0.0).unwrap();
        let mut s = m.zero_state();
        assert_eq!(m.advance(&mut s, 9.0), -3.0);
        // past kernel (0, 0)'s ramp at 10 (and short of the others at 10.5 and 11)
        assert!((m.advance(&mut s, 10.25) + 1.0).abs() < 1e-9);
    }

    #[test]
    fn matches_the_kernels_of_1_5() {
        for (seed, levels, uniform, positive) in [
            (1, 1, true, true),
            (2, 5, true, false),
            (3, 12, true, true),
            (4, 9, false, false),
            (5, 20, true, true),
        ] {
            let m = random_kp(seed, levels, uniform, positive);
            let v = random_input(seed + 10, 3000, 14.0);
            let want = literal(m.grid(), m.weights(), m.a(), m.q(), &v);
            let got = m.simulate(&v).unwrap();
            let scale = 1.0 + m.weights().iter().map(|w| w.abs()).sum::<f64>();
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() <= 1e-12 * scale * 30.0, "{g} {w}");
            }
            // the kernel matrix gives the same sums
            let mut st = m.zero_state();
            let mut ops = vec![0.0; v.len() * m.n()];
            m.operators_into(&v, &mut st, &mut ops).unwrap();
            for (k, row) in ops.chunks(m.n()).enumerate() {
                let y = m.q() * v[k] + row.iter().zip(m.weights()).map(|(a, b)| a * b).sum::<f64>();
                assert!((y - want[k]).abs() <= 1e-12 * scale * 30.0);
            }
            assert_eq!(st, {
                let mut s = m.zero_state();
                m.run(&mut s, &v, &mut vec![0.0; v.len()]);
                s
            });
        }
    }

    #[test]
    fn run_advance_and_peek_agree_bit_for_bit() {
        let m = random_kp(7, 15, true, true);
        let v = random_input(8, 5000, 12.0);
        let whole = m.simulate(&v).unwrap();
        let mut s = m.zero_state();
        for (k, &x) in v.iter().enumerate() {
            assert_eq!(m.peek(&s, x), whole[k]);
            for dx in [0.0, 1e-9, -0.3, 2.0] {
                let fast = m.with_one_step(&s, |g| g(x + dx));
                assert_eq!(fast, m.peek(&s, x + dx));
            }
            assert_eq!(m.advance(&mut s, x), whole[k]);
        }
        let mut s = m.zero_state();
        let mut y = vec![0.0; v.len()];
        m.run(&mut s, &v[..1234], &mut y[..1234]);
        m.run(&mut s, &v[1234..], &mut y[1234..]);
        assert_eq!(y, whole);
    }

    #[test]
    fn inverse_cancels_the_plant() {
        for (seed, q) in [(11, 0.0), (12, 0.5)] {
            let mut m = random_kp(seed, 10, seed == 11, true);
            m = Kp::new(m.grid.clone(), m.weights.clone(), m.a, q).unwrap();
            let inv = KpInverse::new(m.clone(), Tolerance::default()).unwrap();
            let total: f64 = m.weights().iter().sum();
            let y_d = random_input(seed + 1, 5000, 0.9 * total);
            let (mut si, mut sp) = (inv.zero_state(), m.zero_state());
            for &y in &y_d {
                let u = inv.advance(&mut si, y);
                let out = m.advance(&mut sp, u);
                assert!((out - y).abs() <= 1e-12 * (1.0 + total), "{out} vs {y}");
            }
            assert_eq!(si, sp);
            // out of reach with q = 0: the saturation levels, a few ulps farther out
            if q == 0.0 {
                let s = m.zero_state();
                let (lo, hi) = (m.grid[0], m.grid[m.grid.len() - 1] + m.a);
                let ulps = 8.0 * f64::EPSILON * lo.abs().max(hi.abs());
                let (up, down) = (inv.peek(&s, 2.0 * total), inv.peek(&s, -2.0 * total));
                assert!(hi < up && up <= hi + ulps, "{up} beyond {hi}");
                assert!(lo - ulps <= down && down < lo, "{down} below {lo}");
                let (mut s_up, mut s_down) = (s.clone(), s);
                assert!((m.advance(&mut s_up, up) - total).abs() <= 1e-12 * total);
                assert!((m.advance(&mut s_down, down) + total).abs() <= 1e-12 * total);
            }
        }
        let m = random_kp(13, 4, true, false);
        assert!(matches!(
            KpInverse::new(m, Tolerance::default()),
            Err(Error::NotInvertible { .. })
        ));
    }

    #[test]
    fn segments_agree_with_peek() {
        let mut rng = Lcg::new(21);
        for (seed, levels, uniform) in [(22, 1, true), (23, 6, false), (24, 20, true)] {
            let m = random_kp(seed, levels, uniform, true);
            let mut st = m.zero_state();
            for &x in &random_input(seed + 1, 3000, 12.0) {
                let x = x + 0.5 * (rng.uniform() - 0.5);
                m.advance(&mut st, x);
                for x in [x, x + 6.0 * (rng.uniform() - 0.5)] {
                    crate::testing::check_pieces(&m, &st, x);
                }
            }
        }
    }

    #[test]
    fn walk_equals_the_bracketing_solver() {
        for (seed, q) in [(25, 0.0), (26, 0.2)] {
            let m = random_kp(seed, 20, true, true);
            let m = Kp::new(m.grid.clone(), m.weights.clone(), m.a, q).unwrap();
            let inv = KpInverse::new(m.clone(), Tolerance::default()).unwrap();
            let mut rng = Lcg::new(seed);
            let v: Vec<f64> = random_input(seed + 1, 5000, 12.0)
                .iter()
                .map(|x| x + 0.5 * (rng.uniform() - 0.5))
                .collect();
            let target = m.simulate(&v).unwrap();
            let total: f64 = m.weights().iter().sum();
            let (mut si, mut sp) = (m.zero_state(), m.zero_state());
            let mut evaluations = 0;
            for &t in &target {
                let root = inv.command(&si, t);
                let old = inv.command_bracketed(&si, t);
                // equal outputs (where q = 0 a flat piece leaves the command free)
                let (y_new, y_old) = (m.peek(&si, root.x), m.peek(&si, old.x));
                assert!(
                    (y_new - y_old).abs() <= 1e-12 * (1.0 + total),
                    "{root:?} {old:?}"
                );
                if q > 0.0 {
                    assert!((root.x - old.x).abs() <= 1e-12 * (1.0 + old.x.abs()));
                }
                evaluations += root.evaluations;
                let u = inv.advance(&mut si, t);
                assert_eq!(u.to_bits(), root.x.to_bits());
                let y = m.advance(&mut sp, u);
                assert!((y - t).abs() <= 1e-12 * (1.0 + total), "{y} vs {t}");
            }
            assert_eq!(si, sp);
            // (large steps here: many pieces per sample)
            assert!(evaluations < 4 * target.len() as u32, "{evaluations}");
        }
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn own_step_is_the_generic_walk_bit_for_bit() {
        for (seed, levels, uniform, q, abs) in [
            (31, 1, true, 0.0, 0.0),
            (32, 6, false, 0.1, 0.0),
            (33, 20, true, 0.0, 0.0),
            (34, 12, false, 0.0, 0.0),
            (35, 20, true, 0.3, 0.0),
            (36, 9, true, 0.0, 1e-3),
        ] {
            let m = random_kp(seed, levels, uniform, true);
            let m = Kp::new(m.grid.clone(), m.weights.clone(), m.a, q).unwrap();
            let tol = Tolerance::new(abs, 100).unwrap();
            let inv = KpInverse::new(m.clone(), tol).unwrap();
            let total: f64 = m.weights().iter().sum();
            let mut rng = Lcg::new(seed);
            // reachable targets with noise, some far out of reach (with q = 0), and
            // repeats of the last output (met where the walk starts)
            let mut targets = Vec::new();
            for t in random_input(seed + 1, 4000, 0.95 * total) {
                let u = rng.uniform();
                targets.push(match u {
                    u if u < 0.02 => 3.0 * total * (2.0 * rng.uniform() - 1.0),
                    u if u < 0.05 => f64::NAN, // the last output, filled in below
                    _ => t + 0.01 * total * (rng.uniform() - 0.5),
                });
            }
            let (mut st, mut last, mut own, mut bracket) = (m.zero_state(), 0.0, 0, 0);
            for &t in &targets {
                let t = if t.is_nan() { last } else { t };
                let root = inv.command(&st, t); // the generic walk, or the bracketing solver
                let mut fast = st.clone();
                match m.advance_inverse(&mut fast, t, tol) {
                    OwnStep::Done(x, y) => {
                        own += 1;
                        assert_eq!(x.to_bits(), root.x.to_bits(), "{t} from {st:?}");
                        let mut plant = st.clone();
                        assert_eq!(y.to_bits(), m.advance(&mut plant, x).to_bits());
                        assert_eq!(bits(&fast), bits(&plant));
                    }
                    OwnStep::Bracket => {
                        // the generic walk fails or misses there too
                        assert_eq!(root, inv.command_bracketed(&st, t));
                        assert_eq!(bits(&fast), bits(&st));
                        bracket += 1;
                    }
                    OwnStep::Generic => panic!("a state that advance leaves"),
                }
                let (x, y) = inv.advance_with_output(&mut st, t);
                assert_eq!(x.to_bits(), root.x.to_bits());
                last = y;
            }
            // the own step takes all but the out-of-reach targets and the rare misses
            assert!(own > targets.len() * 9 / 10, "{own} of {}", targets.len());
            if q == 0.0 {
                assert!(bracket > 0);
            }
        }
    }

    #[test]
    fn a_state_no_input_leaves_takes_the_generic_walk() {
        let m = random_kp(41, 6, true, true);
        let inv = KpInverse::new(m.clone(), Tolerance::default()).unwrap();
        let nr = m.half_widths().len();
        // every play far above its band around the last input 0
        let mut st = vec![0.0; nr + 1];
        for (z, &r) in st.iter_mut().zip(m.half_widths()) {
            *z = r + 3.0;
        }
        let total: f64 = m.weights().iter().sum();
        for t in [-0.5 * total, 0.0, 0.3 * total] {
            let mut fast = st.clone();
            let own = m.advance_inverse(&mut fast, t, Tolerance::default());
            assert_eq!(own, OwnStep::Generic);
            assert_eq!(fast, st);
            let root = inv.command(&st, t);
            let mut s = st.clone();
            assert_eq!(inv.advance(&mut s, t).to_bits(), root.x.to_bits());
            assert!((m.peek(&st, root.x) - t).abs() <= 1e-12 * (1.0 + total));
        }
    }

    #[test]
    fn look_ups_count_the_breakpoints_below_any_z() {
        for (seed, levels, uniform) in [(42, 1, true), (43, 7, false), (44, 20, true)] {
            let m = random_kp(seed, levels, uniform, true);
            let mut rng = Lcg::new(seed);
            for t in &m.tables {
                let pts: Vec<f64> = (0..t.count).map(|s| m.above(t, s)).collect();
                let mut zs: Vec<f64> = pts.to_vec();
                zs.extend(pts.iter().map(|&p| p - 1e-9));
                zs.extend((0..200).map(|_| 30.0 * (rng.uniform() - 0.5)));
                zs.extend([f64::MAX, -f64::MAX, f64::INFINITY, f64::NEG_INFINITY]);
                for &z in &zs {
                    let want = pts.iter().filter(|&&p| p <= z).count();
                    assert_eq!(m.locate(t, z), want, "{z}");
                    for from in 0..=t.count {
                        assert_eq!(m.seek(t, from, z), want);
                    }
                }
                // NaN: some segment, in range
                assert!(m.locate(t, f64::NAN) <= t.count);
                assert!(m.seek(t, t.count, f64::NAN) <= t.count);
            }
        }
    }

    #[test]
    fn breakpoints_equal_but_for_rounding_are_one() {
        // the grid of a fit: equally spaced, ramp width the spacing, so the end of one
        // kernel's ramp and the next one's centre differ by rounding only
        let h = 3.935896043254137;
        let grid: Vec<f64> = (0..20).map(|k| -47.30606945 + h * k as f64).collect();
        let n = 20 * 21 / 2;
        let mut rng = Lcg::new(45);
        let w: Vec<f64> = (0..n).map(|_| rng.uniform()).collect();
        let m = Kp::new(grid.clone(), w.clone(), h, 0.0).unwrap();
        for t in &m.tables {
            let pts: Vec<f64> = (0..t.count).map(|s| m.above(t, s)).collect();
            assert!(pts.windows(2).all(|p| p[1] - p[0] > 1e-9), "{pts:?}");
            assert_eq!(t.walk, 1);
        }
        let v = random_input(46, 3000, 60.0);
        let want = literal(&grid, &w, h, 0.0, &v);
        let scale = 1.0 + w.iter().sum::<f64>();
        for (g, w) in m.simulate(&v).unwrap().iter().zip(&want) {
            assert!((g - w).abs() <= 1e-12 * scale * 30.0, "{g} {w}");
        }
    }

    #[test]
    fn kernels_of_weight_zero_give_no_breakpoints() {
        let m = random_kp(47, 9, false, true);
        let mut rng = Lcg::new(47);
        // most weights 0, as a fit leaves them; the play of half-width 0 all 0
        let w: Vec<f64> = (0..m.n())
            .map(|k| match m.play_of[k] {
                0 => 0.0,
                _ if rng.uniform() < 0.7 => 0.0,
                _ => rng.uniform(),
            })
            .collect();
        let m = Kp::new(m.grid.clone(), w.clone(), m.a, 0.1).unwrap();
        for (p, t) in m.tables.iter().enumerate() {
            let live = (0..m.n())
                .filter(|&k| m.play_of[k] == p && w[k] != 0.0)
                .count();
            assert!(t.count <= (2 * live).max(1), "{p}: {} {live}", t.count);
        }
        assert_eq!(m.tables[0].count, 1);
        let v = random_input(48, 3000, 14.0);
        let want = literal(m.grid(), &w, m.a(), m.q(), &v);
        let scale = 1.0 + w.iter().sum::<f64>();
        for (g, w) in m.simulate(&v).unwrap().iter().zip(&want) {
            assert!((g - w).abs() <= 1e-12 * scale * 30.0, "{g} {w}");
        }
        let mut st = m.zero_state();
        for &x in &v {
            m.advance(&mut st, x);
            crate::testing::check_pieces(&m, &st, x);
        }
    }

    #[test]
    fn rejects_bad_parameters_and_states() {
        let w = vec![1.0; 3];
        assert!(Kp::new(vec![0.0, 1.0], w.clone(), 0.0, 0.0).is_err());
        assert!(Kp::new(vec![0.0, 1.0], w.clone(), f64::INFINITY, 0.0).is_err());
        assert!(Kp::new(vec![1.0, 0.0], w.clone(), 1.0, 0.0).is_err());
        assert!(Kp::new(vec![], vec![], 1.0, 0.0).is_err());
        assert!(Kp::new(vec![0.0, 1.0], vec![1.0; 4], 1.0, 0.0).is_err());
        assert!(Kp::new(vec![0.0, 1.0], vec![1.0, f64::NAN, 1.0], 1.0, 0.0).is_err());
        assert!(Kp::new(vec![-1e308, 1e308], w.clone(), 1.0, 0.0).is_err());
        assert!(Kp::new(vec![0.0, 1e308], w.clone(), 1e308, 0.0).is_err());
        let m = Kp::new(vec![0.0, 1.0], w, 1.0, 0.0).unwrap();
        assert_eq!(m.half_widths(), &[0.0, 0.5]);
        assert!(m.check_state(&[0.0, 0.0]).is_err());
        assert!(m.check_state(&[0.0, f64::NAN, 0.0]).is_err());
        assert!(m.check_state(&[0.0, 0.0, 0.0]).is_ok());
    }
}
