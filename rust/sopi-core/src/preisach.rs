//! The discrete Preisach model (1.1-1.3): relays on a triangular grid of switching levels,
//!
//!   y = q v + sum_{i >= j} mu_ij gamma_{x_i, x_j}[v],
//!
//! evaluated on the memory staircase (the wiping-out property) with tabulated triangle
//! sums: a sample costs a search on the grid (started from the last extremum's level, so
//! small moves cost O(1) and large ones O(log K)) plus the extrema it wipes out.
//!
//! Conventions (as `sopi.preisach` documents them): a diagonal relay (alpha = beta) at
//! v = alpha takes the direction of the last move; the zero state is the demagnetised one
//! (a relay is +1 iff alpha + beta < 0, previous input 0), reached by running a
//! demagnetising input from all relays at -1.
//!
//! The staircase is a stack of dominant input extrema e_1 > e_2 < e_3 > ... (each strictly
//! between the two before it), the last one the current input, over a sentinel minimum at
//! -inf (all relays -1). Maxima carry the key "count of levels <= e" (the rows switched
//! on), minima "count of levels < e" (the first column switched off); extrema with the
//! same key are merged, so maxima keys fall and minima keys rise strictly along the stack
//! and it never holds more than C = 2 (K + 1) + 2 extrema for K + 1 levels.
//!
//! State layout (length 3 C + 3), canonical (unused entries are +0.0), so equal states
//! are equal bits:
//! - `[0]`: the depth d, 1 <= d <= C;
//! - `[1 ..= C]`: the extrema e_1 .. e_d, then zeros;
//! - `[C + 1 ..= 2 C + 1]`: the keys, entry 0 the sentinel's (0), then those of e_1 .. e_d;
//! - `[2 C + 2 ..= 3 C + 2]`: the relay sums at each entry, entry 0 the sentinel's
//!   (-sum mu), then the sum once the input has reached e_i.

use crate::alloc;
use crate::check;
use crate::error::{Error, Result};
use crate::prelude::*;

/// Out of memory while a buffer of relay rows grows.
fn oom(what: &'static str) -> Error {
    Error::OutOfMemory { what, bytes: 0 }
}
use crate::model::Hysteresis;
use crate::solve::{Monotone, Solved};

/// The discrete Preisach model y = q v + sum mu_ij gamma_ij[v] on a triangular grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Preisach {
    grid: Vec<f64>,
    weights: Vec<f64>,
    q: f64,
    /// gain[j0 * (n + 1) + i1] = 2 sum of mu_ij over j0 <= j <= i < i1: twice the weight
    /// of the triangle a move between two keys switches.
    gain: Vec<f64>,
    total: f64,
    zero: Vec<f64>,
    jump: f64,
}

/// Where a move to a new input leads: the stack entry it continues from, the new key and
/// the relay sum after it; `dir` is +1 (rise), -1 (fall) or 0 (no move).
#[derive(Clone, Copy)]
struct Move {
    t: usize,
    k: usize,
    r: f64,
    dir: i8,
}

/// The index of relay (i, j), i >= j, in `numpy.tril_indices` order.
#[inline]
fn tri(i: usize) -> usize {
    i * (i + 1) / 2
}

impl Preisach {
    /// A model on `grid` (finite, strictly increasing, at least one level) with one weight
    /// per relay alpha = grid[i] >= beta = grid[j] in `numpy.tril_indices` order
    /// ((K+1)(K+2)/2 values, any sign) and a linear term `q`.
    pub fn new(grid: &[f64], weights: &[f64], q: f64) -> Result<Self> {
        check::grid(grid, weights)?;
        let n = grid.len();
        check::finite_scalar("q", q)?;
        // Cumulative sums over the grid cells, in the order of the Python staircase
        // (sums from the last column down, then over the rows), no differences of sums.
        let w = n + 1;
        // table[i1 * w + j0] = sum over i < i1, j >= j0
        let mut table = alloc::zeros("Preisach tables", w * w)?;
        let mut from_col = alloc::zeros("Preisach tables", w)?;
        for i in 0..n {
            let mut acc = 0.0;
            from_col[n] = 0.0;
            for j in (0..=i).rev() {
                acc += weights[tri(i) + j];
                from_col[j] = acc;
            }
            // columns j > i hold no relay: their sums stay 0
            for c in from_col.iter_mut().take(n).skip(i + 1) {
                *c = 0.0;
            }
            for j0 in 0..w {
                table[(i + 1) * w + j0] = table[i * w + j0] + from_col[j0];
            }
        }
        let mut gain = alloc::zeros("Preisach tables", w * w)?;
        for j0 in 0..w {
            for i1 in 0..w {
                gain[j0 * w + i1] = 2.0 * table[i1 * w + j0];
            }
        }
        if gain.iter().any(|g| !g.is_finite()) {
            return Err(Error::InvalidParameter {
                what: "weights",
                reason: "the weights are too large: their sums overflow".into(),
            });
        }
        let total = table[n * w];
        // Half the largest jump on a grid line: the largest total weight of a row
        // alpha = x_k or a column beta = x_k. Two levels that are neighbouring floats
        // count as one line: no input lies between them, and a move of one float from
        // the lower to the upper (or back) switches both rows (or both columns).
        let mut jump = 0.0f64;
        let mut last = (0.0f64, 0.0f64);
        for k in 0..n {
            let row: f64 = weights[tri(k)..tri(k) + k + 1].iter().sum();
            let col: f64 = (k..n).map(|i| weights[tri(i) + k]).sum();
            jump = jump.max(row).max(col);
            if k > 0 && grid[k] == crate::solve::next_float(grid[k - 1], true) {
                jump = jump.max(last.0 + row).max(last.1 + col);
            }
            last = (row, col);
        }
        let mut m = Self {
            grid: alloc::copy("grid", grid)?,
            weights: alloc::copy("weights", weights)?,
            q,
            gain,
            total,
            zero: Vec::new(),
            jump,
        };
        let mut state = alloc::zeros("Preisach state", m.state_len())?;
        state[m.out_at(0)] = -total;
        for x in m.demagnetising_input() {
            m.advance(&mut state, x);
        }
        m.zero = state;
        Ok(m)
    }

    pub fn grid(&self) -> &[f64] {
        &self.grid
    }

    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    pub fn q(&self) -> f64 {
        self.q
    }

    /// The number of relays, (K+1)(K+2)/2.
    pub fn relays(&self) -> usize {
        self.weights.len()
    }

    /// The stack's capacity C (extrema).
    pub fn capacity(&self) -> usize {
        2 * self.grid.len() + 2
    }

    #[inline]
    fn key_at(&self, i: usize) -> usize {
        self.capacity() + 1 + i
    }

    #[inline]
    fn out_at(&self, i: usize) -> usize {
        2 * self.capacity() + 2 + i
    }

    /// Extrema that leave the relays in the zero state (+1 iff alpha + beta < 0) when run
    /// from all relays at -1: for each negative level x_j a maximum that switches on the
    /// rows alpha < -x_j, then a minimum just above x_j, finally a fall to 0. Maxima sit
    /// 2/3 and minima 1/3 into a grid cell, so every move goes the intended way.
    fn demagnetising_input(&self) -> Vec<f64> {
        let x = &self.grid;
        let last = x[x.len() - 1];
        let mut top = last.max(0.0) + (last - x[0]).max(1.0);
        if !top.is_finite() {
            top = f64::MAX; // a grid near the float range: any finite input above it
        }
        let negative: Vec<f64> = x.iter().copied().filter(|&e| e < 0.0).collect();
        let mut seq = Vec::new();
        for (j, &xj) in negative.iter().enumerate() {
            let c = x.partition_point(|&e| e < -xj);
            seq.push(if c == x.len() {
                top
            } else {
                between(x[c - 1], x[c], 2.0 / 3.0)
            });
            if j + 1 < negative.len() {
                seq.push(between(xj, negative[j + 1], 1.0 / 3.0));
            }
        }
        if negative.is_empty() {
            seq.push(top);
        }
        seq.push(0.0);
        seq
    }

    /// The count of levels <= s, at least `from` (which is known to be <= the answer).
    #[inline]
    fn key_up(&self, s: f64, from: usize) -> usize {
        let x = &self.grid;
        let n = x.len();
        let mut k = from;
        // a few steps on: small moves cross few levels
        for _ in 0..4 {
            if k < n && x[k] <= s {
                k += 1;
            } else {
                return k;
            }
        }
        k + x[k..].partition_point(|&e| e <= s)
    }

    /// The count of levels < s, at most `from` (which is known to be >= the answer).
    #[inline]
    fn key_down(&self, s: f64, from: usize) -> usize {
        let x = &self.grid;
        let mut k = from;
        for _ in 0..4 {
            if k > 0 && x[k - 1] >= s {
                k -= 1;
            } else {
                return k;
            }
        }
        x[..k].partition_point(|&e| e < s)
    }

    /// The move to `s` from `state`, without changing it.
    #[inline(always)]
    fn locate(&self, state: &[f64], s: f64) -> Move {
        let w = self.grid.len() + 1;
        let ko = self.key_at(0);
        let oo = self.out_at(0);
        let key = |i: usize| state[ko + i] as usize;
        let mut t = state[0] as usize;
        let top = if t == 0 { f64::NEG_INFINITY } else { state[t] };
        let hint = key(t);
        if s > top {
            t -= t & 1; // rise from the minimum below a growing maximum
            let k = self.key_up(s, hint);
            t = wipe_maxima(&key, t, k);
            let r = state[oo + t] + self.gain[key(t) * w + k];
            Move { t, k, r, dir: 1 }
        } else if s < top {
            t -= 1 - (t & 1);
            let k = self.key_down(s, hint);
            t = wipe_minima(&key, t, k);
            let r = state[oo + t] - self.gain[k * w + key(t)];
            Move { t, k, r, dir: -1 }
        } else {
            Move {
                t,
                k: hint,
                r: state[oo + t],
                dir: 0,
            }
        }
    }

    /// Push the result of a move onto the stack (popped entries back to zeros).
    #[inline(always)]
    fn commit(&self, state: &mut [f64], mv: Move, s: f64) {
        let ko = self.key_at(0);
        let oo = self.out_at(0);
        let depth = state[0] as usize;
        let new = mv.t + 1;
        for i in new + 1..=depth {
            state[i] = 0.0;
            state[ko + i] = 0.0;
            state[oo + i] = 0.0;
        }
        state[new] = s;
        state[ko + new] = mv.k as f64;
        state[oo + new] = mv.r;
        state[0] = new as f64;
    }

    /// The extrema of a state (oldest first; the last is the current input).
    pub fn extrema<'a>(&self, state: &'a [f64]) -> &'a [f64] {
        &state[1..=state[0] as usize]
    }

    /// The state whose staircase has the extrema `extrema` (oldest first, a maximum first,
    /// each strictly between the two before it): they are run from all relays at -1, so
    /// extrema that no grid level separates are merged.
    pub fn state_from_extrema(&self, extrema: &[f64]) -> Result<Vec<f64>> {
        check::finite("extrema", extrema)?;
        if extrema.is_empty() {
            return Err(Error::InvalidParameter {
                what: "extrema",
                reason: "a staircase holds at least the current input".into(),
            });
        }
        check_alternating(extrema)?;
        let mut state = alloc::zeros("Preisach state", self.state_len())?;
        state[self.out_at(0)] = -self.total;
        for &e in extrema {
            self.advance(&mut state, e);
        }
        Ok(state)
    }

    /// Each relay's output (+1/-1) after each sample of `v` from `state` (advanced), as
    /// rows of `relays()` values in `numpy.tril_indices` order, into `out`
    /// (len(v) x relays). Unchecked: the caller validates; an error only when memory runs
    /// out.
    pub fn relay_outputs(&self, state: &mut [f64], v: &[f64], out: &mut [f64]) -> Result<()> {
        let n = self.relays();
        let mut g = self.pattern(state)?;
        for (&s, row) in v.iter().zip(out.chunks_exact_mut(n)) {
            if let Some(region) = self.step_region(state, s) {
                region.for_each(|a| g[a] = region.value);
            }
            row.copy_from_slice(&g);
        }
        Ok(())
    }

    /// Like `relay_outputs`, but one row per run of samples with the same relay outputs:
    /// `starts` gets the first sample of each run (the first is 0), `rows` its outputs.
    pub fn relay_runs(
        &self,
        state: &mut [f64],
        v: &[f64],
        rows: &mut Vec<f64>,
        starts: &mut Vec<usize>,
    ) -> Result<()> {
        let mut g = self.pattern(state)?;
        for (k, &s) in v.iter().enumerate() {
            let mut changed = false;
            if let Some(region) = self.step_region(state, s) {
                region.for_each(|a| {
                    changed |= g[a] != region.value;
                    g[a] = region.value;
                });
            }
            if changed || k == 0 {
                starts.try_reserve(1).map_err(|_| oom("relay runs"))?;
                starts.push(k);
                rows.try_reserve(g.len()).map_err(|_| oom("relay runs"))?;
                rows.extend_from_slice(&g);
            }
        }
        Ok(())
    }

    /// The sums a least-squares fit on the relay outputs G (samples x relays) needs, over
    /// the samples from `warmup` on, accumulated without forming G: a pair's product
    /// g_a g_b is credited for the stretch since either last switched whenever one of
    /// them switches, so a sample costs O(relays) per relay it switches, not relays^2.
    /// `u` drives the relays from `state` (advanced); `targets` are signals of the same
    /// length (the measured output, the input for a linear term) for G^T x. An error when
    /// memory runs out (G^T G has relays^2 values).
    pub fn relay_gram(
        &self,
        state: &mut [f64],
        u: &[f64],
        targets: &[&[f64]],
        warmup: usize,
    ) -> Result<Gram> {
        let n = self.relays();
        let used = u.len().saturating_sub(warmup);
        let gg = alloc::zeros("Gram matrix", alloc::product("Gram matrix", n, n)?)?;
        // prefix sums of each target over the used samples, indexed by used time
        let prefix: Vec<Vec<f64>> = targets
            .iter()
            .map(|x| {
                let mut p = alloc::with_capacity("target sums", used + 1)?;
                p.push(0.0);
                let mut acc = 0.0;
                for &v in &x[warmup.min(x.len())..] {
                    acc += v;
                    p.push(acc);
                }
                Ok(p)
            })
            .collect::<Result<_>>()?;
        let mut g = self.pattern(state)?;
        let mut last = alloc::zeros("relay times", n)?; // used time since which g_a holds
        let mut gram = Gram {
            gg,
            gx: targets
                .iter()
                .map(|_| alloc::zeros("Gram sums", n))
                .collect::<Result<_>>()?,
            g1: alloc::zeros("Gram sums", n)?,
            switched: alloc::filled("relay flags", n, false)?,
            used,
        };
        let credit = |gram: &mut Gram, g: &[f64], last: &mut [f64], a: usize, tk: usize| {
            let t = tk as f64;
            let (ga, ta) = (g[a], last[a]);
            let row = &mut gram.gg[a * n..(a + 1) * n];
            for ((r, &gb), &tb) in row.iter_mut().zip(g).zip(last.iter()) {
                *r += ga * gb * (t - ta.max(tb));
            }
            for (gx, p) in gram.gx.iter_mut().zip(&prefix) {
                gx[a] += ga * (p[tk] - p[ta as usize]);
            }
            gram.g1[a] += ga * (t - ta);
            last[a] = t;
        };
        for (k, &s) in u.iter().enumerate() {
            let Some(region) = self.step_region(state, s) else {
                continue;
            };
            let tk = k.saturating_sub(warmup);
            region.for_each(|a| {
                if g[a] != region.value {
                    if tk > 0 {
                        credit(&mut gram, &g, &mut last, a, tk);
                        gram.switched[a] = true;
                    }
                    g[a] = region.value;
                }
            });
        }
        for a in 0..n {
            credit(&mut gram, &g, &mut last, a, used);
        }
        // each pair was credited to one of its two entries
        for a in 0..n {
            for b in 0..a {
                let sum = gram.gg[a * n + b] + gram.gg[b * n + a];
                gram.gg[a * n + b] = sum;
                gram.gg[b * n + a] = sum;
            }
            gram.gg[a * n + a] = used as f64;
        }
        Ok(gram)
    }

    /// The relay outputs of a state: all -1, then each extremum's triangle switched.
    fn pattern(&self, state: &[f64]) -> Result<Vec<f64>> {
        let mut g = alloc::filled("relay outputs", self.relays(), -1.0)?;
        let ko = self.key_at(0);
        let d = state[0] as usize;
        let n = self.grid.len();
        for i in 1..=d {
            let (a, b) = (state[ko + i - 1] as usize, state[ko + i] as usize);
            let region = if i & 1 == 1 {
                Region::new(a, b, a, n, 1.0)
            } else {
                Region::new(b, a, b, n, -1.0)
            };
            region.for_each(|x| g[x] = region.value);
        }
        Ok(g)
    }

    /// Advance the state by `s`; the relays the move may switch (all of them to
    /// `value`): the triangle from the entry it continues from, or only the part beyond
    /// the last extremum when it extends that one.
    #[inline]
    fn step_region(&self, state: &mut [f64], s: f64) -> Option<Region> {
        let mv = self.locate(state, s);
        if mv.dir == 0 {
            return None;
        }
        let ko = self.key_at(0);
        let depth = state[0] as usize;
        let from = state[ko + mv.t] as usize;
        let top = state[ko + depth] as usize;
        let extends = mv.t + 1 == depth;
        let n = self.grid.len();
        self.commit(state, mv, s);
        Some(if mv.dir > 0 {
            // rows i < k, columns j >= the minimum's key
            Region::new(if extends { top } else { from }, mv.k, from, n, 1.0)
        } else {
            // rows i < the maximum's key, columns j >= k
            Region::new(mv.k, from, mv.k, if extends { top } else { n }, -1.0)
        })
    }
}

/// Sums over the used samples for a least-squares fit on relay outputs G: `gg` = G^T G
/// (relays x relays, row-major), `gx` = G^T x for each target x, `g1` = column sums,
/// `switched`: whether a relay changes within the used samples, `used`: their count.
#[derive(Debug, Clone, PartialEq)]
pub struct Gram {
    pub gg: Vec<f64>,
    pub gx: Vec<Vec<f64>>,
    pub g1: Vec<f64>,
    pub switched: Vec<bool>,
    pub used: usize,
}

/// The Cholesky factor L (lower triangular, row-major) of the symmetric positive definite
/// n x n matrix `a` (row-major), for the fit's normal equations; `None` when `a` is not
/// numerically positive definite. Single-threaded on purpose: the fit's matrices are a
/// few hundred wide, where a threaded LAPACK only contends for the cores. An error when
/// memory runs out.
pub fn cholesky(a: &[f64], n: usize) -> Result<Option<Vec<f64>>> {
    if Some(a.len()) != n.checked_mul(n) {
        return Ok(None);
    }
    let mut l = alloc::zeros("Cholesky factor", a.len())?;
    for i in 0..n {
        for j in 0..=i {
            let (ri, rj) = (&l[i * n..i * n + j], &l[j * n..j * n + j]);
            let dot: f64 = ri.iter().zip(rj).map(|(x, y)| x * y).sum();
            let sum = a[i * n + j] - dot;
            if i == j {
                if !(sum > 0.0 && sum.is_finite()) {
                    return Ok(None);
                }
                l[i * n + i] = sum.sqrt();
            } else {
                l[i * n + j] = sum / l[j * n + j];
            }
        }
    }
    Ok(Some(l))
}

/// z with L z = b for a lower triangular L (row-major, n x n, nonzero diagonal).
pub fn forward_solve(l: &[f64], b: &[f64]) -> Vec<f64> {
    let n = b.len();
    let mut z = vec![0.0; n];
    for i in 0..n {
        let dot: f64 = l[i * n..i * n + i].iter().zip(&z).map(|(x, y)| x * y).sum();
        z[i] = (b[i] - dot) / l[i * n + i];
    }
    z
}

/// The relays with rows r0 <= i < r1 and columns c0 <= j < c1 (and j <= i).
#[derive(Clone, Copy)]
struct Region {
    r0: usize,
    r1: usize,
    c0: usize,
    c1: usize,
    value: f64,
}

impl Region {
    fn new(r0: usize, r1: usize, c0: usize, c1: usize, value: f64) -> Self {
        Self {
            r0,
            r1,
            c0,
            c1,
            value,
        }
    }

    #[inline]
    fn for_each(&self, mut f: impl FnMut(usize)) {
        for i in self.r0..self.r1 {
            let hi = self.c1.min(i + 1);
            for j in self.c0..hi {
                f(tri(i) + j);
            }
        }
    }
}

/// The point a fraction f of the way from a to b (a < b), without overflow.
fn between(a: f64, b: f64, f: f64) -> f64 {
    let x = a + (b - a) * f;
    if x.is_finite() {
        x
    } else {
        a * (1.0 - f) + b * f
    }
}

/// A rise to key k from the minimum at (even) index t: the minimum it continues from once
/// the maxima whose keys it reaches are wiped out (with their minima). Maxima keys fall
/// strictly along the stack, so after a few steps a binary search finishes the job.
#[inline(always)]
fn wipe_maxima(key: &impl Fn(usize) -> usize, mut t: usize, k: usize) -> usize {
    for _ in 0..4 {
        if t >= 2 && k >= key(t - 1) {
            t -= 2;
        } else {
            return t;
        }
    }
    if !(t >= 2 && k >= key(t - 1)) {
        return t;
    }
    // pred(j): the maximum below minimum 2 j survives (j = 0: the sentinel)
    let (mut lo, mut hi) = (0, t / 2);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if k < key(2 * mid - 1) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    2 * lo
}

/// A fall to key k from the maximum at (odd) index t: the maximum it continues from once
/// the minima whose keys it reaches are wiped out (minima keys rise strictly).
#[inline(always)]
fn wipe_minima(key: &impl Fn(usize) -> usize, mut t: usize, k: usize) -> usize {
    for _ in 0..4 {
        if t >= 3 && k <= key(t - 1) {
            t -= 2;
        } else {
            return t;
        }
    }
    if !(t >= 3 && k <= key(t - 1)) {
        return t;
    }
    let (mut lo, mut hi) = (0, (t - 1) / 2);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if k > key(2 * mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    2 * lo + 1
}

/// Extrema alternate maximum, minimum, ... and contract.
fn check_alternating(e: &[f64]) -> Result<()> {
    for k in 1..e.len() {
        let (lo, hi) = if k == 1 {
            (f64::NEG_INFINITY, e[0])
        } else {
            let (a, b) = (e[k - 2], e[k - 1]);
            (a.min(b), a.max(b))
        };
        if !(lo < e[k] && e[k] < hi) {
            return Err(Error::InvalidParameter {
                what: "state",
                reason: format!(
                    "the extrema must alternate maximum, minimum, ... and contract (each \
                     strictly between the two before it), but extremum {k} = {} is not \
                     between {lo} and {hi}",
                    e[k]
                ),
            });
        }
    }
    Ok(())
}

impl Hysteresis for Preisach {
    fn state_len(&self) -> usize {
        3 * self.capacity() + 3
    }

    /// Validates a state in full: depth, the extrema's order, every key against the grid,
    /// the merging (keys strictly monotone), every relay sum bit for bit, zeros beyond.
    fn check_state(&self, state: &[f64]) -> Result<()> {
        check::length("Preisach state", self.state_len(), state.len())?;
        check::finite("Preisach state", state)?;
        let cap = self.capacity();
        let bad = |reason: String| Error::InvalidParameter {
            what: "Preisach state",
            reason,
        };
        let d = state[0];
        if !(d >= 1.0 && d <= cap as f64 && d.fract() == 0.0) {
            return Err(bad(format!("the depth {d} is not an integer in 1..={cap}")));
        }
        let d = d as usize;
        check_alternating(&state[1..=d])?;
        let (ko, oo) = (self.key_at(0), self.out_at(0));
        let w = self.grid.len() + 1;
        if state[ko].to_bits() != 0 || state[oo].to_bits() != (-self.total).to_bits() {
            return Err(bad("the sentinel entry does not match the model".into()));
        }
        for i in 1..=d {
            let e = state[i];
            let key = if i & 1 == 1 {
                self.grid.partition_point(|&x| x <= e)
            } else {
                self.grid.partition_point(|&x| x < e)
            };
            if state[ko + i].to_bits() != (key as f64).to_bits() {
                return Err(bad(format!("key {i} does not match extremum {e}")));
            }
            if i >= 3 {
                let older = state[ko + i - 2] as usize;
                let merged = if i & 1 == 1 {
                    key >= older
                } else {
                    key <= older
                };
                if merged {
                    return Err(bad(format!(
                        "extrema {} and {i} are not separated by a grid level (they merge)",
                        i - 2
                    )));
                }
            }
            let prev = state[ko + i - 1] as usize;
            let r = if i & 1 == 1 {
                state[oo + i - 1] + self.gain[prev * w + key]
            } else {
                state[oo + i - 1] - self.gain[key * w + prev]
            };
            if state[oo + i].to_bits() != r.to_bits() {
                return Err(bad(format!(
                    "the relay sum at extremum {i} is inconsistent"
                )));
            }
        }
        for i in d + 1..=cap {
            if state[i].to_bits() != 0
                || state[ko + i].to_bits() != 0
                || state[oo + i].to_bits() != 0
            {
                return Err(bad(format!(
                    "entry {i} lies beyond the depth {d} but is not 0"
                )));
            }
        }
        Ok(())
    }

    #[inline]
    fn advance(&self, state: &mut [f64], x: f64) -> f64 {
        let mv = self.locate(state, x);
        if mv.dir != 0 {
            self.commit(state, mv, x);
        }
        self.q * x + mv.r
    }

    #[inline]
    fn peek(&self, state: &[f64], x: f64) -> f64 {
        self.q * x + self.locate(state, x).r
    }

    fn zero_state(&self) -> Vec<f64> {
        self.zero.clone()
    }

    /// `advance` on a working copy of the stack with integer keys, written back once:
    /// the same operations, so the same bits.
    fn run(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        let cap = self.capacity();
        let (ko, oo) = (self.key_at(0), self.out_at(0));
        let w = self.grid.len() + 1;
        let mut d = state[0] as usize;
        let mut vals = state[..=cap].to_vec();
        vals[0] = f64::NEG_INFINITY; // the sentinel minimum
        let mut keys: Vec<usize> = state[ko..=ko + cap].iter().map(|&k| k as usize).collect();
        let mut outs = state[oo..=oo + cap].to_vec();
        let (gain, q) = (&self.gain[..], self.q);
        for (&s, out) in v.iter().zip(y.iter_mut()) {
            let top = vals[d];
            let mut t = d;
            let (k, r) = if s > top {
                t -= t & 1;
                let k = self.key_up(s, keys[d]);
                t = wipe_maxima(&|i| keys[i], t, k);
                (k, outs[t] + gain[keys[t] * w + k])
            } else if s < top {
                t -= 1 - (t & 1);
                let k = self.key_down(s, keys[d]);
                t = wipe_minima(&|i| keys[i], t, k);
                (k, outs[t] - gain[k * w + keys[t]])
            } else {
                *out = q * s + outs[d];
                continue;
            };
            d = t + 1;
            vals[d] = s;
            keys[d] = k;
            outs[d] = r;
            *out = q * s + r;
        }
        state[0] = d as f64;
        for i in 1..=cap {
            let live = i <= d;
            state[i] = if live { vals[i] } else { 0.0 };
            state[ko + i] = if live { keys[i] as f64 } else { 0.0 };
            state[oo + i] = if live { outs[i] } else { 0.0 };
        }
    }
}

impl Monotone for Preisach {
    fn last_input(&self, state: &[f64]) -> f64 {
        state[state[0] as usize]
    }

    fn min_slope(&self) -> f64 {
        self.q
    }

    /// Beyond the outer levels every relay is saturated.
    fn saturation(&self) -> Option<(f64, f64)> {
        Some((self.grid[0], self.grid[self.grid.len() - 1]))
    }

    fn input_scale(&self) -> f64 {
        let span = self.grid[self.grid.len() - 1] - self.grid[0];
        if span > 0.0 {
            span
        } else {
            self.grid[0].abs().max(1.0)
        }
    }

    /// Half the largest jump: the largest total weight on one grid line (two levels
    /// that are neighbouring floats counting as one).
    fn jump_accuracy(&self) -> f64 {
        self.jump
    }

    /// The middle grid level strictly between lo and hi: the output jumps only where the
    /// input crosses a level.
    fn jump_inside(&self, lo: f64, hi: f64) -> Option<f64> {
        let i0 = self.grid.partition_point(|&x| x <= lo);
        let i1 = self.grid.partition_point(|&x| x < hi);
        (i0 < i1).then(|| self.grid[(i0 + i1 - 1) / 2])
    }

    fn check_monotone(&self) -> Result<()> {
        if self.q < 0.0 || self.weights.iter().any(|&w| w < 0.0) {
            return Err(Error::NotInvertible {
                reason: "the Preisach model is not monotone (negative weights or q < 0), so \
                         it has no inverse"
                    .into(),
            });
        }
        Ok(())
    }
}

/// The numerical compensator of a Preisach model (the generic solver on its one-step
/// map): it meets reachable targets to within half the largest jump on a grid line (two
/// levels that are neighbouring floats making one line).
pub type PreisachInverse = Solved<Preisach>;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{random_input, Lcg};

    /// (1.1)-(1.3) relay by relay: zero state +1 iff alpha + beta < 0, previous input 0,
    /// a diagonal relay at v = alpha takes the direction of the move.
    fn brute_force(m: &Preisach, v: &[f64]) -> Vec<f64> {
        let x = m.grid();
        let nodes: Vec<(f64, f64)> = (0..x.len())
            .flat_map(|i| (0..=i).map(move |j| (x[i], x[j])))
            .collect();
        let mut g: Vec<f64> = nodes
            .iter()
            .map(|&(a, b)| if a + b < 0.0 { 1.0 } else { -1.0 })
            .collect();
        let mut prev = 0.0;
        v.iter()
            .map(|&s| {
                for (k, &(a, b)) in nodes.iter().enumerate() {
                    let (up, down) = (s >= a, s <= b);
                    if up && down {
                        if s > prev {
                            g[k] = 1.0;
                        } else if s < prev {
                            g[k] = -1.0;
                        }
                    } else if up {
                        g[k] = 1.0;
                    } else if down {
                        g[k] = -1.0;
                    }
                }
                prev = s;
                m.q() * s + m.weights().iter().zip(&g).map(|(w, g)| w * g).sum::<f64>()
            })
            .collect()
    }

    fn random_model(seed: u64, levels: usize, positive: bool, q: f64) -> Preisach {
        let mut rng = Lcg::new(seed);
        let mut grid = vec![-5.0 + 10.0 * rng.uniform() / levels as f64];
        for _ in 1..levels {
            let last = grid[grid.len() - 1];
            grid.push(last + (0.2 + rng.uniform()) * 10.0 / levels as f64);
        }
        let w: Vec<f64> = (0..tri(levels))
            .map(|_| {
                let u = rng.uniform();
                if positive {
                    u
                } else {
                    2.0 * u - 1.0
                }
            })
            .collect();
        Preisach::new(&grid, &w, q).unwrap()
    }

    /// Inputs that hit the levels exactly, repeat, and wander beyond the grid.
    fn input(m: &Preisach, seed: u64, len: usize) -> Vec<f64> {
        let mut rng = Lcg::new(seed);
        let mut v = random_input(seed, len, 7.0);
        for x in v.iter_mut() {
            let u = rng.uniform();
            if u < 0.2 {
                *x = m.grid()[(rng.uniform() * m.grid().len() as f64) as usize];
            } else if u < 0.3 {
                *x = 0.0;
            }
        }
        for k in (1..v.len()).step_by(7) {
            v[k] = v[k - 1];
        }
        v
    }

    #[test]
    fn staircase_equals_relays_one_by_one() {
        for (seed, levels) in [(1, 1), (2, 2), (3, 5), (4, 9), (5, 16)] {
            for positive in [true, false] {
                let m = random_model(seed, levels, positive, 0.3);
                let v = input(&m, seed + 10, 1500);
                let y = m.simulate(&v).unwrap();
                let r = brute_force(&m, &v);
                let scale = 1.0 + m.weights().iter().map(|w| w.abs()).sum::<f64>();
                for (a, b) in y.iter().zip(&r) {
                    assert!((a - b).abs() <= 1e-12 * scale * 8.0, "{a} vs {b}");
                }
            }
        }
    }

    #[test]
    fn deep_staircases_wiped_out_at_once() {
        // decaying oscillations build deep stacks; big moves then wipe many extrema
        let m = random_model(12, 40, false, 0.2);
        let mut v = Vec::new();
        for round in 0..6 {
            let centre = [0.0, 1.3, -2.1, 0.4, -0.7, 2.2][round];
            for k in 0..40 {
                let a = 6.0 * 0.9f64.powi(k);
                v.push(centre + if k % 2 == 0 { a } else { -a });
            }
            v.push(if round % 2 == 0 { 9.0 } else { -9.0 });
        }
        let y = m.simulate(&v).unwrap();
        let r = brute_force(&m, &v);
        let mut s = m.zero_state();
        let mut deepest = 0;
        for (k, &x) in v.iter().enumerate() {
            assert!((y[k] - r[k]).abs() < 1e-10, "{} vs {}", y[k], r[k]);
            assert_eq!(m.peek(&s, x), y[k]);
            assert_eq!(m.advance(&mut s, x), y[k]);
            deepest = deepest.max(s[0] as usize);
        }
        assert!(deepest > 12, "{deepest}");
    }

    #[test]
    fn states_are_canonical_and_checked() {
        let m = random_model(7, 8, false, 0.1);
        let v = input(&m, 17, 3000);
        let mut state = m.zero_state();
        m.check_state(&state).unwrap();
        for &x in &v {
            m.advance(&mut state, x);
            m.check_state(&state).unwrap();
            assert!(state[0] as usize <= m.capacity());
            // the state rebuilt from its extrema is the same bits
            let again = m.state_from_extrema(m.extrema(&state)).unwrap();
            assert_eq!(
                again.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                state.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
            );
        }
        // hand edits are refused
        let ko = m.key_at(0);
        let oo = m.out_at(0);
        let d = state[0] as usize;
        assert!(d >= 3 && d < m.capacity());
        for edit in [0, ko + d, oo + d, d + 1, ko + d + 1, oo + d + 1, oo, ko] {
            let mut s = state.clone();
            s[edit] += 0.5;
            assert!(m.check_state(&s).is_err(), "edit at {edit} accepted");
        }
        // the last extremum moved outside the two before it
        let mut s = state.clone();
        s[d] = s[d - 2] + (s[d - 2] - s[d - 1]);
        assert!(m.check_state(&s).is_err());
        let mut s = state.clone();
        s[0] = f64::NAN;
        assert!(m.check_state(&s).is_err());
        assert!(m.check_state(&state[1..]).is_err());
        // extrema no grid level separates are merged on conversion
        let g = m.grid();
        let e = [g[5] + 0.01, g[1], g[5] + 0.001];
        let s = m.state_from_extrema(&e).unwrap();
        assert_eq!(m.extrema(&s), &[g[5] + 0.001]);
        assert!(m.state_from_extrema(&[1.0, 2.0]).is_err());
        assert!(m.state_from_extrema(&[]).is_err());
    }

    #[test]
    fn a_nan_target_gives_a_nan_command() {
        // (the solver used to return a finite command for it, silently)
        let m = random_model(9, 6, true, 0.3);
        let c = Solved::new(m, crate::solve::Tolerance::default()).unwrap();
        let mut s = c.zero_state();
        c.advance(&mut s, 0.7);
        let before = s.clone();
        assert!(c.peek(&s, f64::NAN).is_nan());
        assert!(c.advance(&mut s, f64::NAN).is_nan());
        assert_eq!(s, before);
        assert!(c.simulate(&[0.5, f64::NAN]).is_err());
    }

    #[test]
    fn peek_run_and_relay_outputs_agree() {
        let m = random_model(8, 7, false, -0.2);
        let v = input(&m, 18, 2000);
        let y = m.simulate(&v).unwrap();
        let mut state = m.zero_state();
        let mut rel = vec![0.0; v.len() * m.relays()];
        m.relay_outputs(&mut state, &v, &mut rel).unwrap();
        let mut st = m.zero_state();
        let mut rows = Vec::new();
        let mut starts = Vec::new();
        m.relay_runs(&mut st, &v, &mut rows, &mut starts).unwrap();
        assert_eq!(st, state);
        let mut s = m.zero_state();
        let mut run = 0;
        for (k, &x) in v.iter().enumerate() {
            assert_eq!(m.peek(&s, x), y[k]);
            assert_eq!(m.advance(&mut s, x), y[k]);
            let row = &rel[k * m.relays()..(k + 1) * m.relays()];
            let sum: f64 = row.iter().zip(m.weights()).map(|(g, w)| g * w).sum();
            assert!((sum + m.q() * x - y[k]).abs() < 1e-11);
            if run + 1 < starts.len() && starts[run + 1] == k {
                run += 1;
            }
            assert_eq!(&rows[run * m.relays()..(run + 1) * m.relays()], row);
        }
        assert!(starts.len() < v.len());
        // the batch kernel ends in the same state, bit for bit
        let mut batch = m.zero_state();
        let mut out = vec![0.0; v.len()];
        m.simulate_into(&v, &mut batch, &mut out).unwrap();
        assert_eq!(out, y);
        assert_eq!(
            batch.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            s.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        for k in [0, 1, 999, 1999] {
            let mut a = m.zero_state();
            let mut ya = vec![0.0; v.len()];
            m.run(&mut a, &v[..k], &mut ya[..k]);
            m.run(&mut a, &v[k..], &mut ya[k..]);
            assert_eq!(ya, y);
            assert_eq!(a, s);
        }
    }

    #[test]
    fn gram_equals_the_dense_products() {
        let m = random_model(11, 9, true, 0.0);
        let u = input(&m, 21, 1200);
        let y = random_input(22, 1200, 3.0);
        let n = m.relays();
        let mut dense = vec![0.0; u.len() * n];
        m.relay_outputs(&mut m.zero_state(), &u, &mut dense)
            .unwrap();
        for warmup in [0, 1, 100, 1199, 1200, 1500] {
            let gram = m
                .relay_gram(&mut m.zero_state(), &u, &[&y], warmup)
                .unwrap();
            let rows: Vec<&[f64]> = dense.chunks(n).skip(warmup).collect();
            assert_eq!(gram.used, rows.len());
            for a in 0..n {
                let col = |b: usize| rows.iter().map(move |r| r[b]);
                let g1: f64 = col(a).sum();
                let gy: f64 = col(a)
                    .zip(&y[warmup.min(u.len())..])
                    .map(|(g, y)| g * y)
                    .sum();
                assert_eq!(gram.g1[a], g1);
                assert!((gram.gx[0][a] - gy).abs() < 1e-9, "{} {gy}", gram.gx[0][a]);
                let lo = col(a).fold(f64::INFINITY, f64::min);
                let hi = col(a).fold(f64::NEG_INFINITY, f64::max);
                assert_eq!(gram.switched[a], lo < hi);
                for b in 0..n {
                    let gg: f64 = col(a).zip(col(b)).map(|(x, y)| x * y).sum();
                    assert_eq!(gram.gg[a * n + b], gg);
                }
            }
        }
    }

    #[test]
    fn zero_state_is_demagnetised() {
        for grid in [
            vec![-3.0, -1.0, 0.0, 0.5, 2.0],
            vec![1.0, 2.0],
            vec![-2.0, -1.0],
            vec![0.0],
            vec![-1.0, 2.0],
        ] {
            let n = tri(grid.len());
            let m = Preisach::new(&grid, &vec![1.0; n], 0.0).unwrap();
            let g = m.pattern(&m.zero_state()).unwrap();
            let mut k = 0;
            for i in 0..grid.len() {
                for j in 0..=i {
                    let on = grid[i] + grid[j] < 0.0;
                    assert_eq!(g[k], if on { 1.0 } else { -1.0 });
                    k += 1;
                }
            }
            assert_eq!(m.last_input(&m.zero_state()), 0.0);
        }
    }

    #[test]
    fn compensator_within_its_accuracy() {
        for q in [0.0, 0.5] {
            let plant = random_model(9, 12, true, q);
            let inv = PreisachInverse::new(plant.clone(), Default::default()).unwrap();
            let total: f64 = plant.weights().iter().sum();
            let y_d = random_input(19, 3000, 0.9 * total);
            let u = inv.simulate(&y_d).unwrap();
            let y = plant.simulate(&u).unwrap();
            for (a, b) in y.iter().zip(&y_d) {
                assert!((a - b).abs() <= inv.accuracy() + 1e-9 * total, "{a} vs {b}");
            }
            // targets inside a jump close at a grid level, not by bisecting to the last bit
            let mut s = inv.zero_state();
            let mut evaluations = 0;
            for &t in &y_d {
                evaluations += inv.command(&s, t).evaluations;
                inv.advance(&mut s, t);
            }
            let mean = evaluations as f64 / y_d.len() as f64;
            assert!(mean < 16.0, "{mean} evaluations per sample");
        }
        let m = random_model(10, 4, false, 0.2);
        assert!(PreisachInverse::new(m, Default::default()).is_err());
        let m = random_model(10, 4, true, -0.2);
        assert!(PreisachInverse::new(m, Default::default()).is_err());
    }

    /// Two levels that are neighbouring floats: no input lies between them, so the jump
    /// across both is one, and the stated accuracy is half of it (it was half of the
    /// larger line's alone, which a target between the two outputs missed).
    #[test]
    fn neighbouring_levels_make_one_jump() {
        let g0 = -0.789_320_181_618_479_f64;
        let g1 = f64::from_bits(g0.to_bits() - 1); // the float above (g0 < 0)
        assert!(g1 > g0 && g1 == crate::solve::next_float(g0, true));
        // weight on the two diagonal relays only (tril order: (0,0), (1,0), (1,1), ...)
        let w = [0.875, 0.0, 0.5, 0.0, 0.0, 0.0];
        let plant = Preisach::new(&[g0, g1, 0.45], &w, 0.0).unwrap();
        let inv = PreisachInverse::new(plant.clone(), Default::default()).unwrap();
        assert_eq!(inv.accuracy(), 1.375);
        // rising to g1 switches both rows on; the next float down, g0, both columns off
        let mut s = plant.zero_state();
        assert_eq!(plant.advance(&mut s, -1.0), -1.375);
        assert_eq!(plant.advance(&mut s, g1), 1.375);
        assert_eq!(plant.peek(&s, g0), -1.375);
        for t in [-1.0, -0.0135, 0.0, 0.5, 1.0] {
            let x = inv.command(&s, t).x;
            let y = plant.peek(&s, x);
            assert!((y - t).abs() <= inv.accuracy(), "target {t}: {y} at {x}");
        }
        // levels further apart do not merge
        let apart = Preisach::new(&[g0, 0.0, 0.45], &w, 0.0).unwrap();
        let inv = PreisachInverse::new(apart, Default::default()).unwrap();
        assert_eq!(inv.accuracy(), 0.875);
    }

    #[test]
    fn cholesky_factors_and_solves() {
        let n = 7;
        let mut rng = Lcg::new(5);
        let b: Vec<f64> = (0..n * n).map(|_| rng.uniform() - 0.5).collect();
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = (0..n).map(|k| b[i * n + k] * b[j * n + k]).sum::<f64>();
            }
            a[i * n + i] += 0.1;
        }
        let l = cholesky(&a, n).unwrap().unwrap();
        for i in 0..n {
            for j in 0..n {
                let llt: f64 = (0..n).map(|k| l[i * n + k] * l[j * n + k]).sum();
                assert!((llt - a[i * n + j]).abs() < 1e-12);
            }
        }
        let rhs: Vec<f64> = (0..n).map(|i| i as f64 - 3.0).collect();
        let z = forward_solve(&l, &rhs);
        for i in 0..n {
            let lz: f64 = (0..n).map(|k| l[i * n + k] * z[k]).sum();
            assert!((lz - rhs[i]).abs() < 1e-12);
        }
        a[0] = -1.0;
        assert!(cholesky(&a, n).unwrap().is_none());
        assert!(cholesky(&a, n + 1).unwrap().is_none());
    }

    #[test]
    fn bad_parameters() {
        assert!(Preisach::new(&[], &[], 0.0).is_err());
        assert!(Preisach::new(&[0.0, 0.0], &[1.0; 3], 0.0).is_err());
        assert!(Preisach::new(&[0.0, f64::NAN], &[1.0; 3], 0.0).is_err());
        assert!(Preisach::new(&[0.0, 1.0], &[1.0; 2], 0.0).is_err());
        assert!(Preisach::new(&[0.0, 1.0], &[1.0, f64::INFINITY, 1.0], 0.0).is_err());
        assert!(Preisach::new(&[0.0, 1.0], &[1.0; 3], f64::NAN).is_err());
        assert!(Preisach::new(&[0.0, 1.0], &[f64::MAX; 3], 0.0).is_err());
        // a grid spanning the float range still has a finite, valid zero state
        let m = Preisach::new(&[-f64::MAX, -1e300, 0.0, f64::MAX], &[1.0; 10], 0.0).unwrap();
        m.check_state(&m.zero_state()).unwrap();
        let y = m.simulate(&[1e308, -1e308, 0.0]).unwrap();
        assert_eq!(y, brute_force(&m, &[1e308, -1e308, 0.0]));
    }
}
