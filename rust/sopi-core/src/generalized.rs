//! The generalized Prandtl-Ishlinskii model (Al Janaideh, Rakheja and Su) for asymmetric
//! and saturating hysteresis, its stop form, and its exact compensator.
//!
//! The generalized play operator of threshold r follows the band
//! w_k = max(g_l(v_k) - r, min(g_r(v_k) + r, w_{k-1})) between increasing envelopes
//! g_l <= g_r. It equals the classical play F_r applied to S_0[v], the generalized play of
//! threshold 0, so the model is a classical PI model of S_0[v]:
//!
//!   y = q S_0[v] + sum_j p_j F_{r_j}[S_0[v]]   (`Generalized<PlayModel>`)
//!   y = q S_0[v] + sum_j g_j E_{s_j}[S_0[v]]   (`Generalized<StopModel>`)
//!
//! Its compensator inverts the PI part exactly (4.10-4.14, stop form), then the envelopes:
//! where the target u of S_0 rises the command is g_l^{-1}(u), where it falls g_r^{-1}(u),
//! where it stays the command holds. A target beyond a Tanh envelope's saturation gets the
//! command of the nearest level the envelope reaches (finite), as the generic solver does,
//! and the PI inverse is then stepped to the output the plant reaches with it, so that its
//! memory stays the plant's (`GeneralizedInverse`).
//!
//! State layout (model and compensator alike): `[w, v_prev, inner...]`: w the output of
//! S_0 after the last sample (for the compensator: the S_0 output it steered the plant
//! to), v_prev the last input (compensator: the last command), then the inner PI model's
//! state (the compensator's: its stop model's). All zero initially.

use crate::check;
use crate::envelope::{check_band, Envelope};
use crate::error::Result;
use crate::model::Hysteresis;
use crate::play::PlayModel;
use crate::prelude::*;
use crate::stop::StopModel;

/// Samples per block of a batch run: the envelope values are computed a block at a time
/// (vectorised), the band and the PI kernel then run over the block.
const BLOCK: usize = 1024;

/// A classical PI model (play or stop form) of S_0[v], the generalized play operator of
/// threshold 0 between the envelopes `rising` (g_l) and `falling` (g_r).
#[derive(Debug, Clone, PartialEq)]
pub struct Generalized<M> {
    rising: Envelope,
    falling: Envelope,
    inner: M,
    // g_l == g_r: a band of zero width, S_0 = g(v), one envelope to evaluate
    same: bool,
}

/// The generalized play model.
pub type GeneralizedPlay = Generalized<PlayModel>;
/// The generalized stop model.
pub type GeneralizedStop = Generalized<StopModel>;

impl<M> Generalized<M> {
    /// The model `inner` of S_0[v]; the envelopes must satisfy g_l <= g_r everywhere
    /// (`check_band`), or the band is empty somewhere.
    pub fn new(inner: M, rising: Envelope, falling: Envelope) -> Result<Self> {
        check_band(&rising, &falling)?;
        Ok(Self {
            same: rising == falling,
            rising,
            falling,
            inner,
        })
    }

    pub fn rising(&self) -> &Envelope {
        &self.rising
    }

    pub fn falling(&self) -> &Envelope {
        &self.falling
    }

    /// The classical PI model acting on S_0[v].
    pub fn inner(&self) -> &M {
        &self.inner
    }

    /// One step of S_0 from the output w. A NaN input (from an earlier stage of a
    /// series) gives NaN: the comparison that picks lo is false for it.
    #[inline(always)]
    fn band(&self, w: f64, x: f64) -> f64 {
        let lo = self.rising.eval(x);
        if self.same {
            return lo; // a band of zero width: S_0 = g(v)
        }
        let h = self.falling.eval(x);
        let c = if h < w { h } else { w };
        if lo <= c {
            c
        } else {
            lo
        }
    }

    /// S_0 over a block from `w` (updated) into `s`.
    fn band_block(&self, w: &mut f64, v: &[f64], s: &mut [f64], hi: &mut [f64]) {
        self.rising.eval_into(v, s);
        if self.same {
            if let Some(&last) = s.last() {
                *w = last;
            }
            return;
        }
        self.falling.eval_into(v, hi);
        let mut z = *w;
        for (o, &h) in s.iter_mut().zip(hi.iter()) {
            // plain comparisons, one instruction each; a NaN lo (a NaN input) is kept
            let c = if h < z { h } else { z };
            z = if *o <= c { c } else { *o };
            *o = z;
        }
        *w = z;
    }
}

impl GeneralizedPlay {
    /// The same map with the PI part in stop form (2.17).
    pub fn as_stop(&self) -> Result<GeneralizedStop> {
        Ok(Generalized {
            rising: self.rising.clone(),
            falling: self.falling.clone(),
            inner: self.inner.as_stop()?,
            same: self.same,
        })
    }

    /// The exact compensator: the PI inverse in stop form, then the envelope inverses.
    /// `NotInvertible` when the PI part has no inverse.
    pub fn compensator(&self) -> Result<GeneralizedInverse> {
        let comp = self.inner.compensator()?;
        let guard = guard_levels(&self.rising, &self.falling).map(|(lo, hi)| {
            // the largest slope of the PI inverse's one-step map, with room for rounding
            let slope = comp.q().abs() + comp.weights().iter().map(|g| g.abs()).sum::<f64>();
            // |sum_j g_j E_j| <= sum_j |g_j| s_j from every state
            let width: f64 = comp
                .thresholds()
                .iter()
                .zip(comp.weights())
                .map(|(s, g)| s * g.abs())
                .sum();
            Guard {
                lo,
                hi,
                slope: slope * (1.0 + 1e-9),
                q: comp.q(),
                width: width * (1.0 + 1e-9),
            }
        });
        Ok(GeneralizedInverse {
            plant: Box::new(self.clone()),
            comp,
            guard,
        })
    }
}

impl GeneralizedStop {
    /// The exact compensator of the same map in play form.
    pub fn compensator(&self) -> Result<GeneralizedInverse> {
        self.as_play()
            .map_err(crate::inverse::out_of_range)?
            .compensator()
    }

    /// The same map with the PI part in play form (2.17).
    pub fn as_play(&self) -> Result<GeneralizedPlay> {
        Ok(Generalized {
            rising: self.rising.clone(),
            falling: self.falling.clone(),
            inner: self.inner.as_play()?,
            same: self.same,
        })
    }
}

impl<M: Hysteresis> Hysteresis for Generalized<M> {
    fn state_len(&self) -> usize {
        2 + self.inner.state_len()
    }

    fn check_state(&self, state: &[f64]) -> Result<()> {
        check::length("generalized state", self.state_len(), state.len())?;
        check::finite("generalized state", &state[..2])?;
        self.inner.check_state(&state[2..])
    }

    #[inline]
    fn advance(&self, state: &mut [f64], x: f64) -> f64 {
        let s = self.band(state[0], x);
        state[0] = s;
        state[1] = x;
        self.inner.advance(&mut state[2..], s)
    }

    #[inline]
    fn peek(&self, state: &[f64], x: f64) -> f64 {
        self.inner.peek(&state[2..], self.band(state[0], x))
    }

    fn run(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        let (head, inner) = state.split_at_mut(2);
        let mut s = [0.0; BLOCK];
        let mut hi = [0.0; BLOCK];
        for (vb, yb) in v.chunks(BLOCK).zip(y.chunks_mut(BLOCK)) {
            let n = vb.len();
            self.band_block(&mut head[0], vb, &mut s[..n], &mut hi[..n]);
            self.inner.run(inner, &s[..n], yb);
        }
        if let Some(&last) = v.last() {
            head[1] = last;
        }
    }

    fn sync_state(&self, state: &mut [f64]) {
        self.inner.sync_state(&mut state[2..]);
    }

    fn zero_state(&self) -> Vec<f64> {
        let mut s = vec![0.0; 2];
        s.extend(self.inner.zero_state());
        s
    }
}

/// Levels of S_0 strictly between which neither envelope's inverse saturates (None when
/// both are unbounded).
fn guard_levels(rising: &Envelope, falling: &Envelope) -> Option<(f64, f64)> {
    match (rising.unsaturated_levels(), falling.unsaturated_levels()) {
        (Some((a, b)), Some((c, d))) => Some((a.max(c), b.min(d))),
        (Some(x), None) | (None, Some(x)) => Some(x),
        (None, None) => None,
    }
}

/// The smallest and largest of `v` (NaN ignored), in eight independent lanes so that
/// the loop vectorises (a single running min is a chain of dependent instructions).
fn range(v: &[f64]) -> (f64, f64) {
    let mut lo = [f64::INFINITY; 8];
    let mut hi = [f64::NEG_INFINITY; 8];
    let chunks = v.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for j in 0..8 {
            lo[j] = if c[j] < lo[j] { c[j] } else { lo[j] };
            hi[j] = if c[j] > hi[j] { c[j] } else { hi[j] };
        }
    }
    for (j, &x) in rest.iter().enumerate() {
        lo[j] = if x < lo[j] { x } else { lo[j] };
        hi[j] = if x > hi[j] { x } else { hi[j] };
    }
    let l = lo.iter().fold(f64::INFINITY, |a, &b| a.min(b));
    let h = hi.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b));
    (l, h)
}

/// What rules out an S_0 target the envelopes cannot reach, cheaply: the targets lie
/// strictly between `lo` and `hi`; the PI inverse's output moves by at most `slope`
/// times its input's step, and lies within `width` of q y from any state.
#[derive(Debug, Clone, PartialEq)]
struct Guard {
    lo: f64,
    hi: f64,
    slope: f64,
    q: f64,
    width: f64,
}

/// The exact inverse of a generalized play model: desired output in, command out.
///
/// A target whose S_0 target u lies beyond a bounded (Tanh) envelope gets the saturated
/// command; the plant's S_0 then reaches only u* = S_0 of that command, and its PI part
/// remembers u*, not u. So the compensator re-steps its PI inverse, from the state before
/// the target, with the output y* whose S_0 target is u* (the one-step map is piecewise
/// linear and increasing: exact on its piece): its state stays the plant's (issue 11).
#[derive(Debug, Clone, PartialEq)]
pub struct GeneralizedInverse {
    // boxed: keeps the `Model` enum small
    plant: Box<GeneralizedPlay>,
    comp: StopModel,
    // None: both envelopes unbounded, every target reachable
    guard: Option<Guard>,
}

impl GeneralizedInverse {
    /// The plant this compensator inverts.
    pub fn plant(&self) -> &GeneralizedPlay {
        &self.plant
    }

    /// The inverse of the PI part (a stop model), whose output is the target of S_0.
    pub fn inner(&self) -> &StopModel {
        &self.comp
    }

    /// The command for the S_0 target u from the last target w and command v. A NaN
    /// target (from an earlier stage) gives a NaN command, not the last one held.
    #[inline(always)]
    fn command(&self, w: f64, v: f64, u: f64) -> f64 {
        if u > w {
            self.plant.rising.inverse_saturating(u)
        } else if u == w {
            v
        } else {
            self.plant.falling.inverse_saturating(u)
        }
    }

    /// Whether the envelope `command` inverts for u (from w) clamps it.
    #[inline(always)]
    fn saturates(&self, w: f64, u: f64) -> bool {
        if u > w {
            self.plant.rising.saturates(u)
        } else {
            u != w && self.plant.falling.saturates(u)
        }
    }

    /// Whether the S_0 target for y may be unreachable, from the state before it: false
    /// only where the inverse's step from w cannot leave the guard's levels.
    #[inline(always)]
    fn may_saturate(&self, state: &[f64], y: f64) -> bool {
        let Some(g) = &self.guard else { return false };
        let y_prev = state[2 + self.comp.n()];
        let reach = g.slope * (y - y_prev).abs();
        let w = state[0];
        // NaN (a NaN target) fails both comparisons: the careful path, which keeps it
        !(w + reach < g.hi && w - reach > g.lo)
    }

    /// One step the careful way: the target of S_0 from the one-step map of the PI
    /// inverse, read from the state before y; where the command saturates, the inverse is
    /// stepped to the output whose S_0 target the plant reaches. Allocation-free.
    /// Returns the command and, where it saturated, the plant's output for it (y_star).
    #[inline(never)]
    fn advance_settled(&self, state: &mut [f64], y: f64) -> (f64, Option<f64>) {
        let (w, v_prev) = (state[0], state[1]);
        // the operator outputs current (a memory stack holds them otherwise)
        self.comp.sync_state(&mut state[2..]);
        let u = self.one_step(&state[2..], y);
        if !(y.is_finite() && self.saturates(w, u)) {
            return (self.advance_plain(state, y), None);
        }
        let v = self.command(w, v_prev, u);
        // the plant's S_0 after the saturated command: between w and u
        let reached = self.plant.band(w, v);
        let y_star = self.target_for(&state[2..], y, reached);
        self.comp.advance(&mut state[2..], y_star);
        state[0] = reached;
        state[1] = v;
        (v, Some(y_star))
    }

    /// One step with the plant's output for the command where a target beyond the
    /// envelopes' reach made it differ from the target (`None`: the target, to rounding);
    /// what a creep compensator's lags follow.
    #[inline]
    pub fn advance_reaching(&self, state: &mut [f64], y: f64) -> (f64, Option<f64>) {
        if self.may_saturate(state, y) {
            return self.advance_settled(state, y);
        }
        (self.advance_plain(state, y), None)
    }

    /// The step with every target taken as reachable.
    #[inline(always)]
    fn advance_plain(&self, state: &mut [f64], y: f64) -> f64 {
        let u = self.comp.advance(&mut state[2..], y);
        let v = self.command(state[0], state[1], u);
        state[0] = u;
        state[1] = v;
        v
    }

    /// The PI inverse's output for x from the stop state `before` (operator outputs
    /// current), without changing it: q x + sum_j g_j (x - F_j) with the companion plays.
    fn one_step(&self, before: &[f64], x: f64) -> f64 {
        let n = self.comp.n();
        let (s, g) = (self.comp.thresholds(), self.comp.weights());
        self.comp.q() * x
            + before[..n]
                .iter()
                .zip(s)
                .zip(g)
                .map(|((&z, &s), &g)| g * (x - crate::play::play(x, s, z)))
                .sum::<f64>()
    }

    /// The input between the last one (in `before`, operator outputs current) and y for
    /// which the PI inverse's one-step map from `before` gives `u`: on the map's piece that
    /// holds u, its line through the piece's ends (exact to rounding); the nearer end of
    /// [y_prev, y] if u lies outside. The pieces end at the knots z_j -+ s_j; each round
    /// evaluates the map at one knot inside the bracket (alternately the one nearest the
    /// secant's root and the one nearest the bracket's middle), so it ends.
    fn target_for(&self, before: &[f64], y: f64, u: f64) -> f64 {
        let n = self.comp.n();
        let (z, s) = (&before[..n], self.comp.thresholds());
        let y_prev = before[n];
        let (mut a, mut b) = if y_prev <= y {
            (y_prev, y)
        } else {
            (y, y_prev)
        };
        let (mut fa, mut fb) = (self.one_step(before, a), self.one_step(before, b));
        if u <= fa {
            return a;
        }
        if u >= fb {
            return b;
        }
        let mut secant = true;
        loop {
            // fa < u < fb
            let root = a + (u - fa) / (fb - fa) * (b - a);
            let aim = if secant { root } else { 0.5 * (a + b) };
            secant = !secant;
            let mut knot = None;
            let mut best = f64::INFINITY;
            for (&z, &s) in z.iter().zip(s) {
                for k in [z - s, z + s] {
                    if k > a && k < b && (k - aim).abs() < best {
                        best = (k - aim).abs();
                        knot = Some(k);
                    }
                }
            }
            let Some(k) = knot else {
                // one linear piece between a and b
                return root.clamp(a, b);
            };
            let f = self.one_step(before, k);
            if f < u {
                (a, fa) = (k, f);
            } else if f > u {
                (b, fb) = (k, f);
            } else {
                return k;
            }
        }
    }
}

impl Hysteresis for GeneralizedInverse {
    fn state_len(&self) -> usize {
        2 + self.comp.state_len()
    }

    fn check_state(&self, state: &[f64]) -> Result<()> {
        check::length(
            "generalized compensator state",
            self.state_len(),
            state.len(),
        )?;
        check::finite("generalized compensator state", &state[..2])?;
        self.comp.check_state(&state[2..])
    }

    #[inline]
    fn advance(&self, state: &mut [f64], y: f64) -> f64 {
        self.advance_reaching(state, y).0
    }

    #[inline]
    fn peek(&self, state: &[f64], y: f64) -> f64 {
        // the command does not depend on how the state settles afterwards
        self.command(state[0], state[1], self.comp.peek(&state[2..], y))
    }

    fn run(&self, state: &mut [f64], y: &[f64], out: &mut [f64]) {
        let same = self.plant.same;
        let mut up = [0.0; BLOCK];
        let mut down = [0.0; BLOCK];
        for (yb, ob) in y.chunks(BLOCK).zip(out.chunks_mut(BLOCK)) {
            let n = yb.len();
            if let Some(g) = &self.guard {
                // the PI inverse's outputs lie within g.width of q y from any state: where
                // that rules out a target beyond the envelopes, the block loop below;
                // otherwise `advance` sample by sample, which settles such targets
                let (lo, hi) = range(yb);
                let (a, b) = (g.q * lo, g.q * hi);
                let (a, b) = if a <= b { (a, b) } else { (b, a) };
                if !(a - g.width > g.lo && b + g.width < g.hi) {
                    for (o, &t) in ob.iter_mut().zip(yb) {
                        *o = self.advance(state, t);
                    }
                    continue;
                }
            }
            let (head, inner) = state.split_at_mut(2);
            let (mut w, mut v) = (head[0], head[1]);
            self.comp.run(inner, yb, ob);
            // the targets of S_0 in `ob`, their inverses on both envelopes, then the
            // choice by direction (the same numbers `command` gives)
            let (rising, falling) = (&self.plant.rising, &self.plant.falling);
            if !same && Envelope::directed_inverse_into(rising, falling, w, ob, &mut up[..n]) {
                // one inverse per sample, of the envelope the direction picks
                for (o, &a) in ob.iter_mut().zip(&up[..n]) {
                    let u = *o;
                    v = if u != w { a } else { v };
                    w = u;
                    *o = v;
                }
                head[0] = w;
                head[1] = v;
                continue;
            }
            rising.inverse_into(ob, &mut up[..n]);
            let down = if same {
                &up[..n]
            } else {
                falling.inverse_into(ob, &mut down[..n]);
                &down[..n]
            };
            for ((o, &a), &b) in ob.iter_mut().zip(&up[..n]).zip(down) {
                let u = *o;
                // as `command`: a NaN target takes the falling branch, whose value is NaN
                v = if u > w {
                    a
                } else if u == w {
                    v
                } else {
                    b
                };
                w = u;
                *o = v;
            }
            head[0] = w;
            head[1] = v;
        }
    }

    fn sync_state(&self, state: &mut [f64]) {
        self.comp.sync_state(&mut state[2..]);
    }

    fn zero_state(&self) -> Vec<f64> {
        // The plant starts at S_0 = 0. A first target that keeps S_0 there holds the last
        // command, so that command must lie where the band holds 0: between g_r^{-1}(0)
        // and g_l^{-1}(0), which excludes 0 when the band at v = 0 does.
        let lo = self.plant.falling.inverse_saturating(0.0);
        let hi = self.plant.rising.inverse_saturating(0.0);
        let v0 = if lo > 0.0 {
            lo
        } else if hi < 0.0 {
            hi
        } else {
            0.0
        };
        let mut s = vec![0.0, v0];
        s.extend(self.comp.zero_state());
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{random_input, random_model};

    /// The definition, operator by operator, with the platform's tanh:
    /// w_k = max(g_l(v_k) - r, min(g_r(v_k) + r, w_{k-1})), y = q S_0 + sum p_j S_{r_j}.
    fn direct(v: &[f64], r: &[f64], p: &[f64], q: f64, gl: &Envelope, gr: &Envelope) -> Vec<f64> {
        let g = |e: &Envelope, x: f64| match *e {
            Envelope::Tanh { a0, a1, a2, a3 } => a0 * (a1 * x + a2).tanh() + a3,
            _ => e.eval(x),
        };
        let mut w = vec![0.0f64; r.len() + 1];
        v.iter()
            .map(|&x| {
                let (lo, hi) = (g(gl, x), g(gr, x));
                for (j, wj) in w.iter_mut().enumerate() {
                    let rj = if j == 0 { 0.0 } else { r[j - 1] };
                    *wj = wj.min(hi + rj).max(lo - rj);
                }
                q * w[0] + p.iter().zip(&w[1..]).map(|(p, w)| p * w).sum::<f64>()
            })
            .collect()
    }

    fn pairs() -> Vec<(Envelope, Envelope)> {
        let t = |a0, a1, a2, a3| Envelope::tanh(a0, a1, a2, a3).unwrap();
        let g = t(40.0, 1.0 / 30.0, 0.2, -40.0 * 0.2f64.tanh());
        vec![
            (g.clone(), g),
            (
                Envelope::linear(1.0, -1.5).unwrap(),
                Envelope::linear(1.0, 1.5).unwrap(),
            ),
            (t(40.0, 1.0 / 25.0, 0.0, 0.0), t(40.0, 1.0 / 25.0, 0.1, 1.0)),
            (
                Envelope::table(vec![-50.0, 0.0, 10.0, 50.0], vec![-30.0, 0.0, 8.0, 20.0]).unwrap(),
                Envelope::table(vec![-50.0, 0.0, 10.0, 50.0], vec![-29.0, 1.0, 9.5, 22.0]).unwrap(),
            ),
        ]
    }

    #[test]
    fn equals_the_definition_in_both_forms() {
        for (i, (gl, gr)) in pairs().into_iter().enumerate() {
            for n in [3, 40] {
                let (r, p) = random_model(20 + i as u64, n);
                let r: Vec<f64> = r.iter().map(|x| x * 3.0).collect();
                let m = Generalized::new(
                    PlayModel::new(r.clone(), p.clone(), 0.6).unwrap(),
                    gl.clone(),
                    gr.clone(),
                )
                .unwrap();
                let v = random_input(30 + i as u64, 5000, 45.0);
                let y = m.simulate(&v).unwrap();
                let reference = direct(&v, &r, &p, 0.6, &gl, &gr);
                for (a, b) in y.iter().zip(&reference) {
                    assert!((a - b).abs() <= 1e-11 * (1.0 + b.abs()), "{a} vs {b}");
                }
                let stop = m.as_stop().unwrap();
                let ys = stop.simulate(&v).unwrap();
                for (a, b) in ys.iter().zip(&y) {
                    assert!((a - b).abs() <= 1e-11 * (1.0 + b.abs()));
                }
                // whole == per sample == chunked, bit for bit
                let mut state = m.zero_state();
                let stepped: Vec<f64> = v.iter().map(|&x| m.step(&mut state, x).unwrap()).collect();
                assert_eq!(stepped, y);
                let mut st = m.zero_state();
                let mut out = vec![0.0; v.len()];
                let (a, b) = out.split_at_mut(1234);
                m.simulate_into(&v[..1234], &mut st, a).unwrap();
                m.simulate_into(&v[1234..], &mut st, b).unwrap();
                assert_eq!(out, y);
                assert_eq!(st[1], *v.last().unwrap());
            }
        }
    }

    #[test]
    fn compensator_reproduces_the_target() {
        for (i, (gl, gr)) in pairs().into_iter().enumerate() {
            let (r, p) = random_model(40 + i as u64, 8);
            let m = Generalized::new(PlayModel::new(r, p, 0.5).unwrap(), gl, gr).unwrap();
            let comp = m.compensator().unwrap();
            let y_d = m
                .simulate(&random_input(50 + i as u64, 6000, 40.0))
                .unwrap();
            let v = comp.simulate(&y_d).unwrap();
            let out = m.simulate(&v).unwrap();
            let scale = y_d.iter().fold(1.0f64, |a, b| a.max(b.abs()));
            for (a, b) in out.iter().zip(&y_d) {
                assert!((a - b).abs() <= 1e-10 * scale, "{a} vs {b}");
            }
            let mut state = comp.zero_state();
            let stepped: Vec<f64> = y_d
                .iter()
                .map(|&y| comp.step(&mut state, y).unwrap())
                .collect();
            assert_eq!(stepped, v);
            let mut st = comp.zero_state();
            assert_eq!(comp.peek(&st, y_d[0]), v[0]);
            let mut out = vec![0.0; y_d.len()];
            let (a, b) = out.split_at_mut(777);
            comp.simulate_into(&y_d[..777], &mut st, a).unwrap();
            comp.simulate_into(&y_d[777..], &mut st, b).unwrap();
            assert_eq!(out, v);
        }
    }

    #[test]
    fn after_unreachable_targets_the_compensator_keeps_the_plant_s_state() {
        // issue 11: the PI inverse's memory ran on with the S_0 targets beyond the Tanh
        // envelopes, and reachable targets afterwards were missed (by 0.167 here)
        let t = |a3| Envelope::tanh(10.0, 0.1, 0.0, a3).unwrap();
        let small = || PlayModel::new(vec![0.0, 1.0, 2.5, 4.0], vec![0.6, 0.3, 0.2, 0.1], 0.0);
        // 90 operators: the inverse runs the memory-stack kernel
        let r: Vec<f64> = (0..90).map(|j| 0.05 * j as f64).collect();
        let p: Vec<f64> = (0..90).map(|j| 0.6 / (1.0 + j as f64)).collect();
        let large = PlayModel::new(r, p, 0.1).unwrap();
        let mut q_pos = small().unwrap();
        q_pos = PlayModel::new(q_pos.thresholds().to_vec(), q_pos.weights().to_vec(), 0.3).unwrap();
        for (gl, gr, play) in [
            (t(-0.5), t(0.5), small().unwrap()),
            (t(0.0), t(0.0), q_pos),
            (t(-0.5), t(0.5), large),
        ] {
            let m = Generalized::new(play, gl, gr).unwrap();
            let comp = m.compensator().unwrap();
            assert_eq!(comp.inner().uses_stack(), m.inner().n() == 90);
            let lin = |a: f64, b: f64, n: usize| -> Vec<f64> {
                (0..n)
                    .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
                    .collect()
            };
            for far in [1e3, -1e3, 12.0] {
                let mut y_d = lin(0.0, 5.0, 50);
                y_d.extend(vec![far; 1000]);
                y_d.extend(lin(5.0, -5.0, 100));
                y_d.extend(vec![-far; 30]);
                y_d.extend(lin(-5.0, 3.0, 100));
                let v = comp.simulate(&y_d).unwrap();
                assert!(v.iter().all(|x| x.is_finite()));
                let out = m.simulate(&v).unwrap();
                for (k, (a, b)) in out.iter().zip(&y_d).enumerate() {
                    if b.abs() <= 5.0 {
                        assert!((a - b).abs() <= 1e-9, "sample {k}: {a} vs {b}");
                    }
                }
                // the per-sample path and chunked runs agree with the block run
                let mut state = comp.zero_state();
                let stepped: Vec<f64> = y_d
                    .iter()
                    .map(|&y| {
                        let p = comp.peek(&state, y);
                        let x = comp.step(&mut state, y).unwrap();
                        assert_eq!(p.to_bits(), x.to_bits());
                        x
                    })
                    .collect();
                assert_eq!(stepped, v);
                let mut st = comp.zero_state();
                let mut chunked = vec![0.0; y_d.len()];
                let (a, b) = chunked.split_at_mut(1030);
                comp.simulate_into(&y_d[..1030], &mut st, a).unwrap();
                comp.simulate_into(&y_d[1030..], &mut st, b).unwrap();
                assert_eq!(chunked, v);
                // the states (a memory stack may be laid out differently) act the same
                let more = lin(3.0, -4.0, 40);
                let mut a = vec![0.0; more.len()];
                let mut b = vec![0.0; more.len()];
                comp.simulate_into(&more, &mut st, &mut a).unwrap();
                comp.simulate_into(&more, &mut state, &mut b).unwrap();
                assert_eq!(a, b);
            }
        }
    }

    #[test]
    fn a_band_that_excludes_zero_at_rest_is_met_from_the_first_sample() {
        // g_l(v) = v - 2, g_r(v) = v - 1: at v = 0 the band is [-2, -1], so the zero
        // state's S_0 = 0 is held only by commands in [1, 2], not by 0
        let l = |c| Envelope::linear(1.0, c).unwrap();
        for inner in [
            PlayModel::new(vec![], vec![], 1.0).unwrap(),
            PlayModel::new(vec![0.5, 2.0], vec![0.4, 0.2], 0.6).unwrap(),
        ] {
            let m = Generalized::new(inner, l(-2.0), l(-1.0)).unwrap();
            let comp = m.compensator().unwrap();
            let target = [0.0, 0.0, 1.0, 1.0, -3.0, -3.0, 0.5];
            let v = comp.simulate(&target).unwrap();
            let y = m.simulate(&v).unwrap();
            for (a, b) in y.iter().zip(&target) {
                assert!((a - b).abs() < 1e-12, "{y:?} for {target:?}");
            }
            let mut s = comp.zero_state();
            let stepped: Vec<f64> = target.iter().map(|&t| comp.advance(&mut s, t)).collect();
            assert_eq!(stepped, v);
        }
    }

    #[test]
    fn unreachable_targets_saturate_and_bad_states_are_refused() {
        let g = Envelope::tanh(1.0, 1.0, 0.0, 0.0).unwrap();
        let m = Generalized::new(
            PlayModel::new(vec![0.5], vec![1.0], 0.5).unwrap(),
            g.clone(),
            g,
        )
        .unwrap();
        let comp = m.compensator().unwrap();
        let v = comp.simulate(&[0.0, 5.0, -5.0]).unwrap();
        assert!(v.iter().all(|x| x.is_finite()));
        assert!(v[1] > 10.0 && v[2] < -10.0);
        assert!(m.simulate_into(&[0.0], &mut [0.0; 3], &mut [0.0]).is_ok());
        assert!(m
            .simulate_into(&[0.0], &mut [f64::NAN, 0.0, 0.0], &mut [0.0])
            .is_err());
        assert!(m.simulate_into(&[0.0], &mut [0.0; 2], &mut [0.0]).is_err());
        assert!(m.simulate(&[f64::INFINITY]).is_err());
        let l = |c| Envelope::linear(1.0, c).unwrap();
        assert!(Generalized::new(
            PlayModel::new(vec![], vec![], 1.0).unwrap(),
            l(1.0),
            l(-1.0)
        )
        .is_err());
    }
}
