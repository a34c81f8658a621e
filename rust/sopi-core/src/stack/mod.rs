//! The memory-stack kernel: a cost per sample that does not grow with the number of
//! operators.
//!
//! It evaluates a model in stop form, y = q x + sum_j g_j (x - z_j) with z_j the play
//! outputs (a stop model as it is, a play model after F = v - E, 2.17): every term is
//! bounded by |g_j| r_j whatever the size of x, so nothing overflows or cancels with x.
//!
//! With sorted thresholds the play outputs z_j form a profile over j that is
//! 1-Lipschitz in r (|z_{j+1} - z_j| <= r_{j+1} - r_j; the zero state has it and every
//! step keeps it). On a rising input x the operators in contact (x - r_j > z_j) are then
//! a prefix j < m, which becomes z_j = x - r_j; on a falling input, z_j = x + r_j. So the
//! profile is a stack of segments, each "x - r" or "x + r" for one past input x (the
//! dominant extrema, wiping-out property) or a constant, the most recent on top over the
//! smallest thresholds. A step pops the segments the input has wiped out, finds the new
//! boundary inside the next one (a few steps from its start, else from where a table of
//! the thresholds places it), and pushes one segment: amortised O(1)
//! pops plus O(log n).
//!
//! The sums are kept relative to the segments' own inputs, never to 0: entry i stores
//! `below` = sum over the operators below it of g_j (c' - z_j), c' the input of the entry
//! beneath it, computed once when the entry was pushed. A segment's own part
//! sum g_j (c - z_j) is +-(a difference of prefix sums of g r), and moving the anchor
//! from c' to c adds (c - c') times a suffix sum of g. Consecutive anchors lie within
//! twice a threshold of each other and of the input, so every term stays below about
//! 2 sum_j |g_j| r_j, however large x is; the output then costs O(1) as well.
//!
//! Most samples need none of that. The first `head_len(n)` operators (8, or 24 for
//! many operators) run densely in AVX2 registers, so reversals smaller than twice the
//! next threshold never reach the stack. While the rest (the tail) only follows the input
//! in the direction of its last move, its sum is affine in the running extremum c and
//! the input, (u - c) a + (x - c') b + k (`Cache`): a sample then costs two comparisons,
//! a max and a few multiply-adds. A move that reaches the next operator extends the top
//! segment inside the cache; the stack itself is touched only when the input reverses
//! past the head or wipes out a segment.
//!
//! Nothing is ever subtracted from a running total, so rounding does not accumulate, and
//! the z values are the same numbers as the dense kernel's (both take x - r_j or x + r_j
//! or keep z_j, decided by the same comparisons, rounding ties included: a segment
//! parallel to the input moves as a whole once the input passes its c, and a rebuilt
//! stack keeps lines as lines). The sum differs from the dense one by the rounding of
//! the prefix sums, a few ulps of sum |g| max r, and because it takes x - z_j = x - c +- r_j
//! for a segment where the dense kernel subtracts the rounded z_j: at most half an ulp of
//! |x| per operator. Models whose sums could overflow (sum |g_j| r_j > 1e300 or sum |g|
//! not finite) stay dense.
//!
//! Memory layout (after the n play outputs in a model's state):
//! `[x_last, depth, (start, c, kind, below) x (n - h + 1)]` for the tail, entry 0 at the
//! bottom, with h = `head_len(n)`; the head's outputs are z_1..z_h themselves. A depth
//! of 0 means "no stack": the next step runs densely and rebuilds it from z, which is how
//! the zero state and user-given states start.

use crate::error::Result;
use crate::kernel;
use crate::prelude::*;
use crate::{alloc, check};

#[cfg(target_arch = "x86_64")]
mod avx2;

/// From this many operators on, models use the stack kernel.
pub const MIN_OPERATORS: usize = 64;

/// Operators kept out of the stack and advanced densely on every sample (two AVX2
/// registers; six from `WIDE_FROM` operators on). Input reversals smaller than twice the
/// next threshold, such as sensor noise on a slow command, stay in them and leave the
/// stack untouched.
pub const HEAD: usize = 8;
const WIDE_HEAD: usize = 24;
const WIDE_FROM: usize = 4096;

/// The dense head's length for n operators: with many operators the thresholds lie
/// close together, and a wider head keeps more of the small reversals out of the stack.
pub fn head_len(n: usize) -> usize {
    if n >= WIDE_FROM {
        WIDE_HEAD
    } else {
        HEAD
    }
}

const DOWN: f64 = 0.0; // z_j = c - r_j: left by a rising input c
const UP: f64 = 1.0; // z_j = c + r_j: left by a falling input c
const CONST: f64 = 2.0; // z_j = c

const MEM_HEAD: usize = 2;
const ENTRY: usize = 4;

/// Length of the stack memory for n operators (the stack holds all but the dense head).
pub fn memory_len(n: usize) -> usize {
    MEM_HEAD + ENTRY * (n.saturating_sub(head_len(n)) + 1)
}

/// The model y = q x + sum g_j (x - z_j), z_j = F_{r_j}[x] (a stop model, or a play
/// model in stop form): a dense head of `head_len(n)` operators and the stack over the
/// others (the tail).
#[derive(Debug, Clone, PartialEq)]
pub struct Stack {
    r: Vec<f64>,
    g: Vec<f64>,
    q: f64,
    head: usize,
    tail: Tail,
}

/// The dense head's operators and play outputs, advanced on every sample.
pub(crate) trait Head {
    /// Advance the head to x; its sum of g_j (x - z_j) in the order of four-lane
    /// registers added from the left, then (t0 + t1) + (t2 + t3).
    fn sample(&mut self, x: f64) -> f64;
    fn store(&self, z: &mut [f64]);
}

struct ScalarHead<const H: usize> {
    r: [f64; H],
    w: [f64; H],
    z: [f64; H],
}

impl<const H: usize> Head for ScalarHead<H> {
    #[inline(always)]
    fn sample(&mut self, x: f64) -> f64 {
        let mut h = [0.0; H];
        for (((hj, zj), &rj), &wj) in h.iter_mut().zip(&mut self.z).zip(&self.r).zip(&self.w) {
            *hj = wj * kernel::op::<true>(x, rj, zj);
        }
        // lane l folds h_l, h_{4+l}, ... from the left (as AVX2 registers add), then
        // (t0 + t1) + (t2 + t3)
        let mut t = [h[0], h[1], h[2], h[3]];
        for hk in h.chunks_exact(4).skip(1) {
            for (tl, &hl) in t.iter_mut().zip(hk) {
                *tl += hl;
            }
        }
        (t[0] + t[1]) + (t[2] + t[3])
    }

    fn store(&self, z: &mut [f64]) {
        z[..H].copy_from_slice(&self.z);
    }
}

impl Stack {
    /// y = q x + sum g_j (x - F_{r_j}[x]) with more than `head_len(n)` operators (models
    /// use it from `MIN_OPERATORS` on).
    ///
    /// Ok(None) when sum |g_j| r_j exceeds `check::REACH` or sum |g| overflows: the sums
    /// could then overflow where the dense kernel's terms do not, so such a model stays
    /// dense. An error when memory runs out.
    pub fn new(r: &[f64], g: &[f64], q: f64) -> Result<Option<Self>> {
        let head = head_len(r.len());
        assert!(r.len() > head && r.len() == g.len());
        let reach: f64 = r.iter().zip(g).map(|(r, g)| r * g.abs()).sum();
        let mass: f64 = g.iter().map(|g| g.abs()).sum();
        if !(reach <= check::REACH && mass.is_finite()) {
            return Ok(None);
        }
        Ok(Some(Self {
            r: alloc::copy("memory-stack thresholds", r)?,
            g: alloc::copy("memory-stack weights", g)?,
            q,
            head,
            tail: Tail::new(&r[head..], &g[head..])?,
        }))
    }

    /// The memory is consistent: depth in range, segments non-empty and ordered.
    pub fn memory_ok(&self, mem: &[f64]) -> bool {
        mem.len() == memory_len(self.r.len()) && self.tail.memory_ok(mem)
    }

    /// `memory_ok`, and the operator outputs z agree with the profile the stack holds,
    /// bit for bit: the kernel takes the tail's outputs from the stack, so a state whose z
    /// says otherwise would run on silently as another state (a user's edited array).
    pub fn state_ok(&self, z: &[f64], mem: &[f64]) -> bool {
        self.memory_ok(mem) && self.tail.profile_ok(&z[self.head..], mem)
    }

    /// Thresholds and weights of the head.
    pub(crate) fn head_parts(&self) -> (&[f64], &[f64]) {
        (&self.r[..self.head], &self.g[..self.head])
    }

    pub(crate) fn head(&self) -> usize {
        self.head
    }

    fn scalar_head<const H: usize>(&self, z: &[f64]) -> ScalarHead<H> {
        let (mut r, mut w, mut zh) = ([0.0; H], [0.0; H], [0.0; H]);
        r.copy_from_slice(&self.r[..H]);
        w.copy_from_slice(&self.g[..H]);
        zh.copy_from_slice(&z[..H]);
        ScalarHead { r, w, z: zh }
    }

    /// A sample with no stack yet (depth 0): every operator densely, then the stack is
    /// rebuilt from z (it stays at depth 0 for a state that is not a play profile).
    #[cold]
    fn dense_step<S: Store>(&self, st: &mut S, z: &mut [f64], x: f64) -> f64 {
        let y = kernel::output(self.q, x, kernel::sample::<true>(&self.r, &self.g, z, x));
        self.tail.rebuild(&z[self.head..], st, x);
        y
    }

    /// The tail's sum after a sample that moves it (the rare case): the general stack
    /// step, then a fresh cache.
    #[inline(never)]
    fn tail_step<S: Store>(&self, st: &mut S, cache: &mut Cache, x: f64) -> f64 {
        if self.tail.extend(cache, x) {
            return cache.total(x);
        }
        cache.write_back(st);
        self.tail.step_in(st, x);
        *cache = self.tail.cache(st);
        cache.total(x)
    }

    /// One sample: y = q x + sum_j g_j (x - F_{r_j}); `z` holds the head's play outputs, and
    /// the tail's only while there is no stack (depth 0).
    pub fn step(&self, z: &mut [f64], mem: &mut [f64], x: f64) -> f64 {
        let mut st = Flat(mem);
        if st.depth() == 0 {
            return self.dense_step(&mut st, z, x);
        }
        let h = if self.head == HEAD {
            self.head_step::<HEAD>(z, x)
        } else {
            self.head_step::<WIDE_HEAD>(z, x)
        };
        let mut cache = self.tail.cache(&st);
        let t = self.tail_sample(&mut st, &mut cache, x);
        cache.write_back(&mut st);
        kernel::output(self.q, x, h + t)
    }

    fn head_step<const H: usize>(&self, z: &mut [f64], x: f64) -> f64 {
        let mut head = self.scalar_head::<H>(z);
        let h = head.sample(x);
        head.store(z);
        h
    }

    /// The tail's sum after x: the cache's fast path, or the rare step.
    #[inline(always)]
    fn tail_sample<S: Store>(&self, st: &mut S, cache: &mut Cache, x: f64) -> f64 {
        if cache.moves(x) {
            self.tail_step(st, cache, x)
        } else {
            cache.advance(x);
            cache.total(x)
        }
    }

    /// A block of samples: the stack is unpacked into typed segments, the head and the
    /// tail's cache live in registers; the arithmetic is `step`'s, so the outputs are
    /// the same numbers.
    pub fn run(&self, z: &mut [f64], mem: &mut [f64], v: &[f64], y: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if crate::kernel::avx2() {
            // SAFETY: the CPU supports AVX2, checked just above.
            unsafe {
                if self.head == HEAD {
                    avx2::stack_run::<{ HEAD / 4 }>(self, z, mem, v, y)
                } else {
                    avx2::stack_run::<{ WIDE_HEAD / 4 }>(self, z, mem, v, y)
                }
            };
            return;
        }
        self.run_portable(z, mem, v, y)
    }

    /// `run` without the AVX2 head (what other CPUs run; tests compare the two).
    pub fn run_portable(&self, z: &mut [f64], mem: &mut [f64], v: &[f64], y: &mut [f64]) {
        if self.head == HEAD {
            self.run_head(|z| self.scalar_head::<HEAD>(z), z, mem, v, y)
        } else {
            self.run_head(|z| self.scalar_head::<WIDE_HEAD>(z), z, mem, v, y)
        }
    }

    /// The block loop for a given head (portable or AVX2), built from z once the stack
    /// exists.
    #[inline(always)]
    pub(crate) fn run_head<H: Head>(
        &self,
        make_head: impl FnOnce(&[f64]) -> H,
        z: &mut [f64],
        mem: &mut [f64],
        v: &[f64],
        y: &mut [f64],
    ) {
        match Typed::try_unpack(mem, v.len()) {
            Some(mut st) => {
                self.run_store(make_head, &mut st, z, v, y);
                st.pack(mem);
            }
            // no room for the typed copy: the same steps on the flat memory
            None => self.run_store(make_head, &mut Flat(mem), z, v, y),
        }
    }

    #[inline(always)]
    fn run_store<H: Head, S: Store>(
        &self,
        make_head: impl FnOnce(&[f64]) -> H,
        st: &mut S,
        z: &mut [f64],
        v: &[f64],
        y: &mut [f64],
    ) {
        let mut start = 0;
        while start < v.len() && st.depth() == 0 {
            y[start] = self.dense_step(st, z, v[start]);
            start += 1;
        }
        if start < v.len() {
            let mut head = make_head(z);
            let mut cache = self.tail.cache(st);
            let q = self.q;
            for (&x, out) in v[start..].iter().zip(&mut y[start..]) {
                let h = head.sample(x);
                let t = self.tail_sample(st, &mut cache, x);
                *out = kernel::output(q, x, h + t);
            }
            cache.write_back(st);
            head.store(z);
        }
    }

    /// Write the profile held by the stack into z (no-op without a stack).
    pub fn materialise(&self, z: &mut [f64], mem: &mut [f64]) {
        self.tail.materialise(&mut z[self.head..], mem);
    }

    /// Forget the stack (after z was changed by another kernel).
    pub fn invalidate(mem: &mut [f64]) {
        mem.fill(0.0);
    }
}

/// What the next sample does to the tail while it does not move the tail's first
/// operator out of its band nor reach a new operator, in mirrored coordinates u = d x
/// (d = +1 after a rising tail input, -1 after a falling one, so both directions are
/// "rising"; rounding is symmetric, so mirroring is exact).
///
/// The top segment [0, k) of the tail follows the running extremum c (z_j = c - r_j in
/// mirrored coordinates); everything from k on is frozen. The tail's sum of
/// g_j (x - z_j) is then (u - c) a + (x - anchor) b + k0: the top's operators give
/// (x - c_real) sum_{j<k} g_j +- sum_{j<k} g_j r_j, the frozen ones their sum relative
/// to the input of the segment below the top (`anchor`) plus (x - anchor) sum_{j>=k} g_j.
/// Both differences stay within twice a threshold. The tail moves when operator 0 is
/// pushed back, fl(u + r_0) < z_0 = fl(c - r_0), or operator k is reached,
/// fl(u - r_k) > z_k: the same comparisons the dense kernel makes. Without a following
/// segment (the top is a constant one, after a rebuild), a = 0, the anchor is the top's
/// value, and the same two tests watch operator 0 from both sides.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Cache {
    d: f64,
    active: bool,
    c: f64,
    r0: f64,
    z0: f64,
    rk: f64,
    zk: f64,
    a: f64,
    anchor: f64,
    b: f64,
    k0: f64,
    // The segment S = [k, e) just below the top, (s_c, s_kind, s_below) as stored, and
    // s_rest = sum_{j >= e} g_j (s_c - z_j); `ext` when a forward move can extend the top
    // into it in place (`Tail::extend`), and `dirty` once it has: S's start and the top's
    // `below` (t_below) then wait for `write_back`.
    ext: bool,
    dirty: bool,
    k: usize,
    e: usize,
    s_c: f64,
    s_kind: f64,
    s_below: f64,
    s_rest: f64,
    t_below: f64,
}

impl Cache {
    #[inline(always)]
    fn moves(&self, x: f64) -> bool {
        let u = self.d * x;
        (u + self.r0 < self.z0) | (u - self.rk > self.zk)
    }

    /// The top segment follows u (a no-op for the sum when nothing follows: a = 0).
    #[inline(always)]
    fn advance(&mut self, x: f64) {
        let u = self.d * x;
        self.c = kernel::max(self.c, u);
        self.z0 = kernel::max(self.z0, u - self.r0);
    }

    /// The tail's sum of g_j (x - z_j) at the input x.
    #[inline(always)]
    fn total(&self, x: f64) -> f64 {
        (self.d * x - self.c) * self.a + ((x - self.anchor) * self.b + self.k0)
    }

    /// Store the running extremum in the top segment, which is where the stack keeps it
    /// (and after an extension, the new boundary).
    #[inline(always)]
    fn write_back<S: Store>(&self, st: &mut S) {
        if self.active {
            let top = st.depth() - 1;
            if self.dirty {
                let kind = if self.d > 0.0 { DOWN } else { UP };
                st.set(top - 1, self.k, self.s_c, self.s_kind, self.s_below);
                st.set(top, 0, self.d * self.c, kind, self.t_below);
            } else {
                st.set_c(top, self.d * self.c);
            }
            st.set_last(self.d * self.c);
        }
    }
}

/// The stack over the tail's operators, with prefix sums of g and g r and suffix sums
/// of g (each sum that multiplies a difference of inputs is a direct one, not a
/// difference of two large ones).
#[derive(Debug, Clone, PartialEq)]
struct Tail {
    r: Vec<f64>,
    pg: Vec<f64>,
    sg: Vec<f64>,
    pgr: Vec<f64>,
    // Where a threshold value falls: bucket i of width 1 / inv_h from r_0 holds the
    // first j with r_j >= r_0 + i / inv_h. A guess for the searches, O(1) for evenly
    // spread thresholds.
    bucket: Vec<u32>,
    inv_h: f64,
}

impl Tail {
    fn new(r: &[f64], g: &[f64]) -> Result<Self> {
        let n = r.len();
        let mut pg = alloc::zeros("memory-stack sums", n + 1)?;
        let mut sg = alloc::zeros("memory-stack sums", n + 1)?;
        let mut pgr = alloc::zeros("memory-stack sums", n + 1)?;
        for j in 0..n {
            pg[j + 1] = pg[j] + g[j];
            pgr[j + 1] = pgr[j] + g[j] * r[j];
        }
        for j in (0..n).rev() {
            sg[j] = sg[j + 1] + g[j];
        }
        let span = r[n - 1] - r[0];
        let inv_h = if span > 0.0 { n as f64 / span } else { 0.0 };
        let mut bucket = alloc::with_capacity::<u32>("memory-stack table", n)?;
        let mut j = 0;
        for i in 0..n {
            let edge = r[0] + i as f64 / inv_h.max(f64::MIN_POSITIVE);
            while j < n - 1 && r[j] < edge {
                j += 1;
            }
            bucket.push(j as u32);
        }
        Ok(Self {
            r: alloc::copy("memory-stack thresholds", r)?,
            pg,
            sg,
            pgr,
            bucket,
            inv_h,
        })
    }

    /// About the first j with r_j >= theta (a starting point for `partition`).
    #[inline(always)]
    fn locate(&self, theta: f64) -> usize {
        // the cast saturates: negative and NaN give 0, huge values the last bucket
        let i = ((theta - self.r[0]) * self.inv_h) as usize;
        self.bucket[i.min(self.bucket.len() - 1)] as usize
    }

    /// The fast-path cache of the current stack (depth > 0).
    #[inline(always)]
    fn cache<S: Store>(&self, st: &S) -> Cache {
        let n = self.n();
        let top = st.depth() - 1;
        let (_, c, kind, below) = st.get(top);
        let k = self.end(st, top);
        let r0 = self.r[0];
        let mut cache = Cache {
            d: 1.0,
            active: false,
            c: 0.0,
            r0,
            z0: c,
            rk: r0,
            zk: c,
            a: 0.0,
            anchor: c,
            b: self.sg[0],
            k0: 0.0,
            ext: false,
            dirty: false,
            k,
            e: n,
            s_c: 0.0,
            s_kind: CONST,
            s_below: 0.0,
            s_rest: 0.0,
            t_below: below,
        };
        if kind == CONST {
            // nothing follows the input: the whole tail relative to the top's value
            cache.k0 = self.rel_total(st, top);
            return cache;
        }
        let d = if kind == DOWN { 1.0 } else { -1.0 };
        cache.d = d;
        cache.active = true;
        cache.c = d * c;
        // fl(c - r0) mirrored: -(c + r0) for a falling top
        cache.z0 = if kind == DOWN { c - r0 } else { -(c + r0) };
        cache.anchor = 0.0; // no frozen operators: b = 0
        cache.b = 0.0;
        // the first frozen operator, from the segment below the top
        if k < n {
            let (_, c2, kind2, below2) = st.get(top - 1);
            cache.e = self.end(st, top - 1);
            (cache.s_c, cache.s_kind, cache.s_below) = (c2, kind2, below2);
            cache.anchor = c2;
            cache.b = self.sg[k];
            let opposite = if kind == DOWN { UP } else { DOWN };
            cache.ext = kind2 == CONST || kind2 == opposite;
            if cache.ext {
                cache.s_rest = self.rebase(st, top - 1, below2, c2);
            }
            if kind2 == kind {
                // A segment parallel to the top (x - r below x - r): the input moves its
                // operators once it passes c2, all of them (`step_in`). Operator k alone
                // would not do: fl(x - r_j) > fl(c2 - r_j) is not monotone in j when
                // x is within rounding of c2. So the test is u - 0 > d c2.
                cache.rk = 0.0;
                cache.zk = d * c2;
            } else {
                cache.rk = self.r[k];
                cache.zk = d * self.value(k, c2, kind2);
            }
        } else {
            cache.rk = 0.0;
            cache.zk = f64::INFINITY;
        }
        cache.a = d * self.pg[k];
        cache.k0 = d * self.pgr[k] + below;
        cache
    }

    /// A forward move that reaches operator k but not the end of the segment below: the
    /// top extends into it, and the cache becomes what `step_in` followed by `cache`
    /// would give (the same predicates and sums), without touching the stack. False
    /// when the move is a reversal or wipes the segment out (the general step then runs).
    #[inline(always)]
    fn extend(&self, cache: &mut Cache, x: f64) -> bool {
        let u = cache.d * x;
        if !cache.ext || u - cache.rk <= cache.zk {
            return false;
        }
        let (k, e, c2, kind2) = (cache.k, cache.e, cache.s_c, cache.s_kind);
        let k2 = self.contact(k, e, c2, kind2, x, cache.d > 0.0);
        if k2 == e {
            return false;
        }
        let d = cache.d;
        cache.c = u;
        cache.z0 = u - cache.r0;
        cache.k = k2;
        cache.t_below = self.own(k2, e, kind2) + cache.s_rest;
        cache.a = d * self.pg[k2];
        cache.b = self.sg[k2];
        cache.k0 = d * self.pgr[k2] + cache.t_below;
        cache.rk = self.r[k2];
        cache.zk = d * self.value(k2, c2, kind2);
        cache.dirty = true;
        true
    }

    fn n(&self) -> usize {
        self.r.len()
    }

    /// The memory is consistent: depth in range, segments non-empty and ordered.
    fn memory_ok(&self, mem: &[f64]) -> bool {
        let n = self.n();
        if mem.len() != MEM_HEAD + ENTRY * (n + 1) {
            return false;
        }
        let depth = mem[1];
        if !(depth >= 0.0 && depth <= (n + 1) as f64 && depth.fract() == 0.0) {
            return false;
        }
        let mut end = n as f64;
        let mut below = 0.0;
        let mut c_prev = 0.0;
        for i in 0..depth as usize {
            let e = &mem[MEM_HEAD + ENTRY * i..MEM_HEAD + ENTRY * (i + 1)];
            let ok_kind = e[2] == DOWN || e[2] == UP || e[2] == CONST;
            if !(ok_kind && e[0].fract() == 0.0 && e[0] >= 0.0 && e[0] < end) {
                return false;
            }
            // each entry's sum of what lies below it, as the kernel computes it
            if e[3] != below {
                return false;
            }
            let (start, stop) = (e[0] as usize, end as usize);
            below = self.own(start, stop, e[2]) + self.moved(below, e[1], c_prev, stop);
            c_prev = e[1];
            end = e[0];
        }
        if depth > 0.0 {
            // a top that follows the input holds the tail's last input
            let top = MEM_HEAD + ENTRY * (depth as usize - 1);
            if mem[top + 2] != CONST && mem[top + 1] != mem[0] {
                return false;
            }
        }
        depth == 0.0 || end == 0.0
    }

    #[inline(always)]
    fn value(&self, j: usize, c: f64, kind: f64) -> f64 {
        let r = self.r[j];
        if kind == DOWN {
            c - r
        } else if kind == UP {
            c + r
        } else {
            c
        }
    }

    /// sum_{a <= j < b} g_j (c - z_j) for a segment with input c: +-sum g_j r_j, whatever
    /// c is.
    #[inline(always)]
    fn own(&self, a: usize, b: usize, kind: f64) -> f64 {
        if kind == DOWN {
            self.pgr[b] - self.pgr[a]
        } else if kind == UP {
            self.pgr[a] - self.pgr[b]
        } else {
            0.0
        }
    }

    /// sum_{j >= end} g_j (c - z_j) from `below`, the same sum relative to c_prev: the
    /// anchor moves by c - c_prev over the operators from `end` on (none for the bottom
    /// entry, end = n, whose c_prev does not exist).
    #[inline(always)]
    fn moved(&self, below: f64, c: f64, c_prev: f64, end: usize) -> f64 {
        if end == self.n() {
            below
        } else {
            below + (c - c_prev) * self.sg[end]
        }
    }

    /// sum_{j >= end_i} g_j (c_i - z_j) for entry i with `below` and input c_i.
    #[inline(always)]
    fn rebase<S: Store>(&self, st: &S, i: usize, below: f64, c: f64) -> f64 {
        if i == 0 {
            return below;
        }
        let (start_prev, c_prev, _, _) = st.get(i - 1);
        self.moved(below, c, c_prev, start_prev)
    }

    /// sum_{j >= start_i} g_j (c_i - z_j): entry i's segment and everything below it,
    /// relative to its own input (what an entry pushed onto it stores as `below`).
    #[inline(always)]
    fn rel_total<S: Store>(&self, st: &S, i: usize) -> f64 {
        let (a, c, kind, below) = st.get(i);
        self.own(a, self.end(st, i), kind) + self.rebase(st, i, below, c)
    }

    #[inline(always)]
    fn end<S: Store>(&self, st: &S, i: usize) -> usize {
        if i == 0 {
            self.n()
        } else {
            st.start(i - 1)
        }
    }

    /// Rebuild the stack from a materialised z (after a dense step to x). Runs that are
    /// lines z_j = c -+ r_j become DOWN/UP segments (c = x for the operators the step
    /// just moved, else c recovered from the run and verified on every value), runs of
    /// equal values constant ones. Lines matter for exactness: a constant segment per
    /// operator would make the search stop at a rounding tie that the dense kernel
    /// resolves operator by operator. False when z is not a 1-Lipschitz profile (a
    /// state given by hand), for which only the dense kernel is right.
    fn rebuild<S: Store>(&self, z: &[f64], st: &mut S, x: f64) -> bool {
        let n = self.n();
        for j in 1..n {
            let gap = self.r[j] - self.r[j - 1];
            // a margin of rounding (the profile is built from rounded x -+ r values),
            // summed so that it cannot overflow
            let margin = 1e-12 * gap + 1e-12 * z[j].abs() + 1e-12 * z[j - 1].abs();
            if (z[j] - z[j - 1]).abs() > gap + margin {
                st.set_depth(0);
                return false;
            }
        }
        let (mut depth, mut end, mut below) = (0, n, 0.0);
        let mut last = x;
        let mut c_prev = 0.0;
        while end > 0 {
            let (start, c, kind) = self.run_at(z, end, x);
            st.set(depth, start, c, kind, below);
            // what the next entry stores: this one's sums relative to its input
            below = self.own(start, end, kind) + self.moved(below, c, c_prev, end);
            c_prev = c;
            depth += 1;
            end = start;
            // A line on top stands for the input it follows: `step_in` tells the
            // direction of a move from it (any move of operator 0 is past c).
            last = if kind == CONST { x } else { c };
        }
        st.set_last(last);
        st.set_depth(depth);
        st.clear_from(depth);
        true
    }

    /// The longest segment that ends at `end` and reproduces z exactly.
    fn run_at(&self, z: &[f64], end: usize, x: f64) -> (usize, f64, f64) {
        let last = end - 1;
        let extent = |c: f64, kind: f64| {
            if self.value(last, c, kind) != z[last] {
                return end;
            }
            let mut start = last;
            while start > 0 && self.value(start - 1, c, kind) == z[start - 1] {
                start -= 1;
            }
            start
        };
        let (r, zl) = (self.r[last], z[last]);
        let candidates = [
            (zl, CONST),
            (x, DOWN),
            (x, UP),
            (zl + r, DOWN),
            (zl - r, UP),
        ];
        let mut best = (last, zl, CONST);
        for (c, kind) in candidates {
            let start = extent(c, kind);
            if start < best.0 {
                best = (start, c, kind);
            }
        }
        best
    }

    /// The end of contact of a rising (or falling) input x inside the segment [a, b) with
    /// (c, kind): the operators a..k move with x, the rest keep their values, decided
    /// by the dense kernel's comparisons. A segment parallel to the input's own moves
    /// as a whole once x passes c (its comparisons are not monotone in j at rounding
    /// ties, and taking x -+ r_j for all of them gives the dense kernel's numbers).
    /// Each case has its own predicate, so the searches carry no kind tests.
    #[inline(always)]
    fn contact(&self, a: usize, b: usize, c: f64, kind: f64, x: f64, rising: bool) -> usize {
        let rs = &self.r[a..b];
        let len = rs.len();
        let g = |theta: f64| move || self.locate(theta).saturating_sub(a);
        a + if rising {
            if kind == DOWN {
                if x > c {
                    len
                } else {
                    0
                }
            } else if kind == UP {
                partition(len, g(0.5 * (x - c)), |t| x - rs[t] > c + rs[t])
            } else {
                partition(len, g(x - c), |t| x - rs[t] > c)
            }
        } else if kind == UP {
            if x < c {
                len
            } else {
                0
            }
        } else if kind == DOWN {
            partition(len, g(0.5 * (c - x)), |t| x + rs[t] < c - rs[t])
        } else {
            partition(len, g(c - x), |t| x + rs[t] < c)
        }
    }

    /// The general step of a stack (depth > 0) to x: pop the segments x wipes out,
    /// find the new boundary inside the next one, push one segment.
    #[inline(always)]
    fn step_in<S: Store>(&self, st: &mut S, x: f64) {
        let mut depth = st.depth();
        let last = st.last();
        if x != last {
            let rising = x > last;
            let mut m = self.n();
            while depth > 0 {
                let i = depth - 1;
                let (a, c, kind, below) = st.get(i);
                let b = self.end(st, i);
                let k = self.contact(a, b, c, kind, x, rising);
                if k == b {
                    depth -= 1; // wiped out
                    st.clear(depth);
                    continue;
                }
                if k > a {
                    st.set(i, k, c, kind, below);
                }
                m = k;
                break;
            }
            if m > 0 {
                let below = if depth == 0 {
                    0.0
                } else {
                    self.rel_total(st, depth - 1)
                };
                let kind = if rising { DOWN } else { UP };
                st.set(depth, 0, x, kind, below);
                depth += 1;
            }
            st.set_last(x);
            st.set_depth(depth);
        }
    }

    /// Whether z holds the profile held by the stack (`materialise`'s values; true for
    /// depth 0, where the next step rebuilds the stack from z). `mem` passed
    /// `memory_ok`.
    fn profile_ok(&self, z: &[f64], mem: &[f64]) -> bool {
        // entry i covers the operators from its start to the start of the one beneath it
        // (the bottom one to n), as `memory_ok` walks them
        let mut end = self.n();
        for i in 0..mem[1] as usize {
            let e = &mem[MEM_HEAD + ENTRY * i..MEM_HEAD + ENTRY * (i + 1)];
            let (start, c, kind) = (e[0] as usize, e[1], e[2]);
            if !(start..end).all(|j| z[j].to_bits() == self.value(j, c, kind).to_bits()) {
                return false;
            }
            end = start;
        }
        true
    }

    /// Write the profile held by the stack into z (no-op without a stack).
    fn materialise(&self, z: &mut [f64], mem: &mut [f64]) {
        let st = Flat(mem);
        for i in 0..st.depth() {
            let (a, c, kind, _) = st.get(i);
            for (j, zj) in z.iter_mut().enumerate().take(self.end(&st, i)).skip(a) {
                *zj = self.value(j, c, kind);
            }
        }
    }
}

/// Where the stack lives: the flat f64 memory of a state, or typed segments during a run.
trait Store {
    fn depth(&self) -> usize;
    fn set_depth(&mut self, depth: usize);
    fn last(&self) -> f64;
    fn set_last(&mut self, x: f64);
    /// (start, c, kind, below) of entry i.
    fn get(&self, i: usize) -> (usize, f64, f64, f64);
    fn start(&self, i: usize) -> usize;
    fn set(&mut self, i: usize, start: usize, c: f64, kind: f64, below: f64);
    fn set_c(&mut self, i: usize, c: f64);
    /// Entry i was popped; in the flat memory it reads as zeros again, so that a state
    /// is one sequence of bits however it was computed.
    fn clear(&mut self, i: usize);
    /// Every entry from i on is dead (after a rebuild).
    fn clear_from(&mut self, i: usize);
}

struct Flat<'a>(&'a mut [f64]);

impl Store for Flat<'_> {
    #[inline(always)]
    fn clear(&mut self, i: usize) {
        self.0[MEM_HEAD + ENTRY * i..MEM_HEAD + ENTRY * (i + 1)].fill(0.0);
    }
    fn clear_from(&mut self, i: usize) {
        self.0[MEM_HEAD + ENTRY * i..].fill(0.0);
    }
    #[inline(always)]
    fn set_c(&mut self, i: usize, c: f64) {
        self.0[MEM_HEAD + ENTRY * i + 1] = c;
    }
    #[inline(always)]
    fn depth(&self) -> usize {
        self.0[1] as usize
    }
    #[inline(always)]
    fn set_depth(&mut self, depth: usize) {
        self.0[1] = depth as f64;
    }
    #[inline(always)]
    fn last(&self) -> f64 {
        self.0[0]
    }
    #[inline(always)]
    fn set_last(&mut self, x: f64) {
        self.0[0] = x;
    }
    #[inline(always)]
    fn get(&self, i: usize) -> (usize, f64, f64, f64) {
        let e = &self.0[MEM_HEAD + ENTRY * i..MEM_HEAD + ENTRY * (i + 1)];
        (e[0] as usize, e[1], e[2], e[3])
    }
    #[inline(always)]
    fn start(&self, i: usize) -> usize {
        self.0[MEM_HEAD + ENTRY * i] as usize
    }
    #[inline(always)]
    fn set(&mut self, i: usize, start: usize, c: f64, kind: f64, below: f64) {
        let e = &mut self.0[MEM_HEAD + ENTRY * i..MEM_HEAD + ENTRY * (i + 1)];
        e[0] = start as f64;
        e[1] = c;
        e[2] = kind;
        e[3] = below;
    }
}

#[derive(Clone, Copy, Default)]
struct Seg {
    start: usize,
    c: f64,
    kind: f64,
    below: f64,
}

struct Typed {
    segs: Vec<Seg>,
    depth: usize,
    last: f64,
    // entries of the flat memory below this index may hold popped segments; `pack`
    // zeroes them
    dirty_to: usize,
}

impl Typed {
    /// The live entries of `mem` with room for a run of `samples` (each pushes one entry
    /// at most, and there are never more than the memory's entries), so that the run
    /// allocates nothing; None when that room cannot be had, or without a stack (a
    /// rebuild may fill every entry: that run stays on the flat memory).
    fn try_unpack(mem: &mut [f64], samples: usize) -> Option<Self> {
        let flat = Flat(mem);
        if flat.depth() == 0 {
            return None;
        }
        let entries = (flat.0.len() - MEM_HEAD) / ENTRY;
        // only the live entries: a block of a large model should not cost O(n)
        let room = flat.depth().saturating_add(samples).min(entries);
        let mut segs = Vec::new();
        segs.try_reserve_exact(room).ok()?;
        for i in 0..flat.depth() {
            let (start, c, kind, below) = flat.get(i);
            segs.push(Seg {
                start,
                c,
                kind,
                below,
            });
        }
        Some(Self {
            segs,
            depth: flat.depth(),
            last: flat.last(),
            dirty_to: flat.depth(),
        })
    }

    fn pack(&self, mem: &mut [f64]) {
        let entries = (mem.len() - MEM_HEAD) / ENTRY;
        let mut flat = Flat(mem);
        for (i, s) in self.segs.iter().enumerate().take(self.depth) {
            flat.set(i, s.start, s.c, s.kind, s.below);
        }
        for i in self.depth..self.dirty_to.min(entries) {
            flat.clear(i);
        }
        flat.set_depth(self.depth);
        flat.set_last(self.last);
    }
}

impl Store for Typed {
    #[inline(always)]
    fn clear(&mut self, _i: usize) {}
    fn clear_from(&mut self, _i: usize) {
        self.dirty_to = usize::MAX;
    }
    #[inline(always)]
    fn set_c(&mut self, i: usize, c: f64) {
        self.segs[i].c = c;
    }
    #[inline(always)]
    fn depth(&self) -> usize {
        self.depth
    }
    #[inline(always)]
    fn set_depth(&mut self, depth: usize) {
        self.depth = depth;
    }
    #[inline(always)]
    fn last(&self) -> f64 {
        self.last
    }
    #[inline(always)]
    fn set_last(&mut self, x: f64) {
        self.last = x;
    }
    #[inline(always)]
    fn get(&self, i: usize) -> (usize, f64, f64, f64) {
        let s = self.segs[i];
        (s.start, s.c, s.kind, s.below)
    }
    #[inline(always)]
    fn start(&self, i: usize) -> usize {
        self.segs[i].start
    }
    #[inline(always)]
    fn set(&mut self, i: usize, start: usize, c: f64, kind: f64, below: f64) {
        if i >= self.segs.len() {
            self.segs.resize(i + 1, Seg::default());
        }
        self.segs[i] = Seg {
            start,
            c,
            kind,
            below,
        };
    }
}

/// First t in 0..len where `pred` is false, for a predicate true on a prefix.
///
/// The first few t are tried in turn (a smooth input moves the boundary by a few
/// operators per sample); past them the search starts from `guess()`, gallops away from
/// it and bisects, so its cost grows with the log of the guess's error only.
#[inline(always)]
fn partition(len: usize, guess: impl FnOnce() -> usize, pred: impl Fn(usize) -> bool) -> usize {
    const NEAR: usize = 3;
    for t in 0..NEAR.min(len) {
        if !pred(t) {
            return t;
        }
    }
    if len <= NEAR {
        return len;
    }
    let g = guess().clamp(NEAR, len - 1);
    let (mut lo, mut hi);
    let mut step = 1;
    if pred(g) {
        // the answer is in (g, len]
        lo = g + 1;
        let mut p = lo;
        while p < len && pred(p) {
            lo = p + 1;
            p += step;
            step *= 2;
        }
        hi = p.min(len);
    } else {
        // the answer is in [NEAR, g]
        hi = g;
        lo = NEAR;
        let mut p = g;
        while p > NEAR {
            let q = p - 1;
            if pred(q) {
                lo = q + 1;
                break;
            }
            hi = q;
            p = q.saturating_sub(step - 1).max(NEAR);
            step *= 2;
        }
    }
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if pred(mid) {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{random_input, random_model, Lcg};

    /// The dense kernel of the same stop form, y = q x + sum g_j (x - z_j).
    fn dense(r: &[f64], g: &[f64], q: f64, z: &mut [f64], v: &[f64]) -> Vec<f64> {
        v.iter()
            .map(|&x| q * x + kernel::sample::<true>(r, g, z, x))
            .collect()
    }

    fn stack(r: &[f64], g: &[f64], q: f64) -> Stack {
        Stack::new(r, g, q).unwrap().unwrap()
    }

    fn lazy(s: &Stack, z: &mut [f64], mem: &mut [f64], v: &[f64]) -> Vec<f64> {
        // half by single steps on the flat memory, half by the typed block run
        let half = v.len() / 2;
        let mut y: Vec<f64> = v[..half].iter().map(|&x| s.step(z, mem, x)).collect();
        let mut rest = vec![0.0; v.len() - half];
        s.run(z, mem, &v[half..], &mut rest);
        y.extend(rest);
        s.materialise(z, mem);
        y
    }

    #[test]
    fn equals_the_dense_kernel() {
        for (seed, n) in [
            (1, HEAD + 1),
            (2, HEAD + 2),
            (3, 20),
            (4, 50),
            (5, 300),
            (6, 3000),
            (7, WIDE_FROM + 1), // the wide head
        ] {
            let (r, mut w) = random_model(seed, n);
            let mut rng = Lcg::new(seed);
            for wj in w.iter_mut() {
                if rng.uniform() < 0.3 {
                    *wj = -*wj * 0.2;
                }
            }
            let scale = 1.0 + w.iter().map(|x| x.abs()).sum::<f64>() * 40.0;
            let s = stack(&r, &w, 0.4);
            let mut v = random_input(seed + 10, 20_000, 0.6 * r[n - 1] + 1.0);
            // then a slow wave under noise that reverses the input most samples, in and
            // beyond the dense head's band
            let mut noise = Lcg::new(seed + 20);
            let amp = 0.5 * r[n - 1];
            v.extend((0..20_000).map(|k| {
                let level = [0.01, 0.3, 3.0][(k / 2000) % 3];
                amp * (k as f64 * 3e-4).sin() + level * (noise.uniform() - 0.5)
            }));
            let (mut zd, mut zl) = (vec![0.0; n], vec![0.0; n]);
            let mut mem = vec![0.0; memory_len(n)];
            let yd = dense(&r, &w, 0.4, &mut zd, &v);
            let yl = lazy(&s, &mut zl, &mut mem, &v);
            assert_eq!(yd.len(), yl.len());
            for (a, b) in yd.iter().zip(&yl) {
                assert!((a - b).abs() <= 1e-12 * scale, "n = {n}: {a} vs {b}");
            }
            assert_eq!(zd, zl, "n = {n}: the play outputs must be the same numbers");
            assert!(s.memory_ok(&mem));
        }
    }

    #[test]
    fn extreme_inputs_agree_with_the_dense_kernel() {
        // Far from 0 the sums must neither overflow nor cancel with x: the stack may
        // differ from the dense kernel only by the rounding of z (half an ulp of |x| per
        // operator, where the dense kernel subtracts the rounded z) and of its sums.
        for (seed, n) in [(31, 70), (32, 300), (33, WIDE_FROM + 1)] {
            let (r, mut g) = random_model(seed, n);
            g.iter_mut().step_by(3).for_each(|x| *x *= -0.3);
            let reach: f64 = r.iter().zip(&g).map(|(r, g)| r * g.abs()).sum();
            let mass: f64 = g.iter().map(|g| g.abs()).sum();
            let s = stack(&r, &g, 0.25);
            for centre in [0.0, 1e16, -3e17, 1e300, 1e307, -1.7e308] {
                let mut v = random_input(seed, 4000, 0.7 * r[n - 1]);
                let mut noise = Lcg::new(seed + 1);
                for x in v.iter_mut() {
                    // rounding of centre + x can move it by an ulp of the centre only
                    *x = centre + *x * (1.0 + noise.uniform());
                }
                let (mut zd, mut zl) = (vec![0.0; n], vec![0.0; n]);
                let mut mem = vec![0.0; memory_len(n)];
                let yd = dense(&r, &g, 0.25, &mut zd, &v);
                let yl = lazy(&s, &mut zl, &mut mem, &v);
                let vmax = v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
                let tol = f64::EPSILON * (mass * vmax + 16.0 * reach);
                for (k, (a, b)) in yd.iter().zip(&yl).enumerate() {
                    assert!(
                        a.is_finite() && b.is_finite(),
                        "n = {n}, centre {centre}: {a} vs {b}"
                    );
                    let lin = 0.25 * v[k];
                    let d = (a - b).abs();
                    assert!(
                        d <= tol + f64::EPSILON * lin.abs(),
                        "n = {n}, centre {centre}, k = {k}: {a} vs {b}"
                    );
                }
                assert_eq!(zd, zl, "n = {n}, centre {centre}");
            }
        }
        // the stop form at 1e16: sum g_j (x - z_j) = sum s_j = 5050 up to the head's
        // rounding of z (one per operator in the dense head), not 4992
        let r: Vec<f64> = (1..=100).map(f64::from).collect();
        let s = stack(&r, &[1.0; 100], 0.0);
        let (mut z, mut mem) = (vec![0.0; 100], vec![0.0; memory_len(100)]);
        for x in [1e16, 1e16] {
            let mut y = [0.0];
            s.run(&mut z, &mut mem, &[x], &mut y);
            assert!((y[0] - 5050.0).abs() <= HEAD as f64, "{x}: {}", y[0]);
        }
        // at 1e307 every threshold is below half an ulp of x: the dense kernel's z_j is x
        // itself (y = 0), the stack's segment x - r_j gives the exact 5050 but for the
        // head; both lie within that rounding (and were NaN before)
        let y = s.step(&mut z, &mut mem, 1e307);
        assert!((0.0..=5050.0).contains(&y), "{y}");
    }

    /// z after `v` from z0 by the dense recurrence and by the stack (step and run, from
    /// a fresh memory, so the stack is rebuilt from z0): all bit-equal.
    fn assert_same_z(r: &[f64], w: &[f64], z0: &[f64], v: &[f64]) {
        let n = r.len();
        let s = stack(r, w, 0.0);
        let mut zd = z0.to_vec();
        dense(r, w, 0.0, &mut zd, v);
        let (mut z1, mut m1) = (z0.to_vec(), vec![0.0; memory_len(n)]);
        for &x in v {
            s.step(&mut z1, &mut m1, x);
        }
        s.materialise(&mut z1, &mut m1);
        let (mut z2, mut m2) = (z0.to_vec(), vec![0.0; memory_len(n)]);
        s.run(&mut z2, &mut m2, v, &mut vec![0.0; v.len()]);
        s.materialise(&mut z2, &mut m2);
        assert_eq!(z1, zd, "step: {v:?}");
        assert_eq!(z2, zd, "run: {v:?}");
        assert!(s.memory_ok(&m1) && s.memory_ok(&m2));
    }

    #[test]
    fn parallel_segments_resolve_rounding_ties_like_the_dense_kernel() {
        // Rising to within an ulp of an earlier peak puts a segment x - r over another;
        // whether fl(x - r_j) > fl(c - r_j) then depends on j.
        let r: Vec<f64> = (1..=64).map(|j| 0.1 * j as f64).collect();
        let w = vec![1.0; 64];
        let zero = vec![0.0; 64];
        let v = [-12.0, 0.75, -6.0, 0.0, 0.75, 0.75 + f64::EPSILON];
        assert_same_z(&r, &w, &zero, &v);
        assert_same_z(&r, &w, &zero, &v.map(|x| -x));
        let mut rng = Lcg::new(3);
        for _ in 0..300 {
            let peak = 0.1 + 0.9 * rng.uniform();
            let low = -4.0 - 2.0 * rng.uniform();
            let mut v = vec![-12.0, peak, low, peak - 0.1 * (peak - low), peak];
            for _ in 0..3 {
                v.push(v[v.len() - 1].next_up());
            }
            assert_same_z(&r, &w, &zero, &v);
        }
    }

    #[test]
    fn rebuilt_states_resolve_rounding_ties_like_the_dense_kernel() {
        // a state given as operator outputs: the stack is rebuilt from them
        let r: Vec<f64> = (1..=64).map(|j| 0.1 * j as f64).collect();
        let w = vec![1.0; 64];
        let mut z0 = vec![0.0; 64];
        dense(&r, &w, 0.0, &mut z0, &[-12.0, 0.75]);
        assert_same_z(&r, &w, &z0, &[0.75, 0.75 + f64::EPSILON]);
        assert_same_z(&r, &w, &z0, &[0.7, 0.75 + f64::EPSILON, 0.75]);
        // a threshold below the input's ulp
        let mut r: Vec<f64> = (1..=8).map(|j| j as f64 * 1e-20).collect();
        r.push(f64::EPSILON);
        r.extend((0..60).map(|j| 2.0 + 0.25 * j as f64));
        let w = vec![1.0; r.len()];
        assert_same_z(
            &r,
            &w,
            &vec![0.0; r.len()],
            &[3.0, 3.0 + 2.0 * f64::EPSILON],
        );
    }

    #[test]
    fn edited_stack_memory_is_refused() {
        let (r, w) = random_model(4, 100);
        let s = stack(&r, &w, 0.0);
        let (mut z, mut mem) = (vec![0.0; 100], vec![0.0; memory_len(100)]);
        let v = random_input(4, 500, 40.0);
        s.run(&mut z, &mut mem, &v, &mut vec![0.0; v.len()]);
        assert!(s.memory_ok(&mem) && mem[1] >= 2.0);
        let mut bad = mem.clone();
        bad[MEM_HEAD + ENTRY + 3] += 1.0; // a sum below
        assert!(!s.memory_ok(&bad));
        let mut bad = mem.clone();
        let top = MEM_HEAD + ENTRY * (mem[1] as usize - 1);
        assert_ne!(mem[top + 2], CONST);
        bad[top + 1] += 1.0; // the top's input, no longer the last one
        assert!(!s.memory_ok(&bad));
    }

    #[test]
    fn thresholds_too_large_for_prefix_sums_stay_dense() {
        let r: Vec<f64> = (0..100).map(|j| 1e306 * (1.0 + j as f64)).collect();
        assert!(Stack::new(&r, &[1.0; 100], 0.0).unwrap().is_none());
        assert!(Stack::new(&r[..99], &[1e-12; 99], 0.0).unwrap().is_some());
        let mut g = vec![1.0; 100];
        (g[3], g[4]) = (f64::MAX, f64::MAX);
        let r: Vec<f64> = (0..100).map(|j| 1e-300 * (1.0 + j as f64)).collect();
        assert!(Stack::new(&r, &g, 0.0).unwrap().is_none()); // sum |g| overflows
    }

    #[test]
    fn steps_and_runs_are_bit_identical() {
        // a noisy wave: extensions, reversals inside and past the head, plateaus
        for (seed, n) in [(21, 70), (22, 700), (23, WIDE_FROM + 10)] {
            let (r, w) = random_model(seed, n);
            let s = stack(&r, &w, 0.2);
            let mut noise = Lcg::new(seed);
            let v: Vec<f64> = (0..6000)
                .map(|k| {
                    let level = [0.0, 0.2, 2.0][(k / 500) % 3];
                    0.4 * r[n - 1] * (k as f64 * 2e-3).sin() + level * (noise.uniform() - 0.5)
                })
                .collect();
            let (mut z1, mut m1) = (vec![0.0; n], vec![0.0; memory_len(n)]);
            let stepped: Vec<f64> = v.iter().map(|&x| s.step(&mut z1, &mut m1, x)).collect();
            let (mut z2, mut m2) = (vec![0.0; n], vec![0.0; memory_len(n)]);
            let mut ran = vec![0.0; v.len()];
            for (vc, yc) in v.chunks(777).zip(ran.chunks_mut(777)) {
                s.run(&mut z2, &mut m2, vc, yc);
            }
            assert_eq!(stepped, ran, "n = {n}");
            let (mut z3, mut m3) = (vec![0.0; n], vec![0.0; memory_len(n)]);
            let mut portable = vec![0.0; v.len()];
            s.run_portable(&mut z3, &mut m3, &v, &mut portable);
            assert_eq!(portable, ran, "n = {n}: the portable head differs");
            assert_eq!(m1, m2, "n = {n}: the same stack memory, dead entries zero");
            s.materialise(&mut z1, &mut m1);
            s.materialise(&mut z2, &mut m2);
            assert_eq!(z1, z2);
        }
    }

    #[test]
    fn chunked_runs_are_bit_identical() {
        let (r, w) = random_model(9, 200);
        let s = stack(&r, &w, 0.1);
        let v = random_input(19, 5000, 120.0);
        let (mut z, mut mem) = (vec![0.0; 200], vec![0.0; memory_len(200)]);
        let whole = lazy(&s, &mut z, &mut mem, &v);
        let (mut z2, mut mem2) = (vec![0.0; 200], vec![0.0; memory_len(200)]);
        let mut parts = lazy(&s, &mut z2, &mut mem2, &v[..1234]);
        parts.extend(lazy(&s, &mut z2, &mut mem2, &v[1234..]));
        assert_eq!(whole, parts);
        assert_eq!(z, z2);
    }

    #[test]
    fn partition_finds_the_boundary_from_any_guess() {
        for len in 1..40 {
            for answer in 0..=len {
                for g in 0..len {
                    let found = partition(len, || g, |t| t < answer);
                    assert_eq!(found, answer, "{len} {answer} {g}");
                }
            }
        }
    }

    #[test]
    fn locate_guesses_within_the_thresholds() {
        let t = Tail::new(&[0.5, 0.6, 3.0, 3.1, 9.0], &[1.0; 5]).unwrap();
        for (theta, first) in [
            (-1.0, 0),
            (0.5, 0),
            (0.55, 1),
            (2.0, 2),
            (3.05, 3),
            (50.0, 4),
        ] {
            let g = t.locate(theta);
            assert!(
                g < 5 && (g as i64 - first as i64).abs() <= 2,
                "{theta}: {g}"
            );
        }
        assert_eq!(Tail::new(&[2.0], &[1.0]).unwrap().locate(7.0), 0);
    }

    #[test]
    fn non_lipschitz_states_are_refused() {
        let s = Tail::new(&[1.0, 1.5], &[1.0, 1.0]).unwrap();
        let mut mem = vec![0.0; MEM_HEAD + ENTRY * 3];
        assert!(!s.rebuild(&[5.0, -5.0], &mut Flat(&mut mem), 0.0));
        assert!(s.rebuild(&[0.25, 0.5], &mut Flat(&mut mem), 0.0));
        assert!(s.memory_ok(&mem));
        let mut bad = mem.clone();
        bad[1] = 7.0;
        assert!(!s.memory_ok(&bad));
    }
}
