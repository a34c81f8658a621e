//! The rate-independent Bouc-Wen model for piezo actuators (n = 1):
//!
//!   y = d u - h,   dh/dt = alpha d du/dt - beta |du/dt| h - gamma du/dt |h|.
//!
//! Dividing by du/dt removes time: on a monotone stretch with direction sigma = sgn(du),
//! dh/du = alpha d - (beta sigma + gamma sgn(h)) h, a linear ODE in u while h keeps its sign.
//! Each input increment is therefore integrated exactly, in closed form, split where h
//! crosses zero, so the model is exactly rate independent and needs no time step.
//!
//! The compensator inverts each sample itself (`BoucWen::run_inverse`): a series for the
//! inverse of the one-step map gives a command, the plant's step there (the state update
//! in any case) checks it, and up to two Newton steps mend a miss; the generic Halley
//! solver takes what is left. The series starts from the h that the last target implies
//! (d u_prev minus it), not the plant's h, so that it need not wait for the plant's step
//! for the last sample: the compensator keeps that output (the last target less the last
//! guess's error of h).
//!
//! State layout: `[h, u_prev]`, zero initially; the compensator's `[h, u_prev, output]`,
//! the plant's state as its commands drive it and the output its next guess starts from
//! (initially the plant's output there, 0; any value but NaN is a state).

use crate::check;
use crate::error::{Error, Result};
use crate::model::Hysteresis;
use crate::prelude::*;
use crate::solve::{Monotone, Solved, Tolerance};

/// Rate-independent Bouc-Wen model with exponent n = 1.
#[derive(Debug, Clone, PartialEq)]
pub struct BoucWen {
    d: f64,
    alpha: f64,
    beta: f64,
    gamma: f64,
    // Derived once: a = alpha d; the decay rates c = beta + gamma while h has the sign
    // of the motion (or is 0) and beta - gamma against it, and the levels a / c that h
    // approaches on each branch (0 where c is 0: h then moves linearly).
    a: f64,
    c_same: f64,
    c_opp: f64,
    t_same: f64,
    t_opp: f64,
}

/// The largest hysteretic bound alpha d / (beta +- gamma) accepted: h, its bound and
/// their sums then stay finite.
const BOUND_MAX: f64 = f64::MAX / 4.0;

impl BoucWen {
    /// d > 0 (piezo coefficient), alpha >= 0, and beta + gamma > 0, beta - gamma >= 0 so
    /// that h stays bounded by alpha d / (beta + gamma) (bounded-input bounded-output).
    /// Extreme values are refused where the model's constants leave the float range: the
    /// bound alpha d / (beta - gamma) (and / (beta + gamma)) at most 4.5e307, beta + gamma
    /// finite, alpha d not underflowing to 0.
    pub fn new(d: f64, alpha: f64, beta: f64, gamma: f64) -> Result<Self> {
        for (what, x) in [("d", d), ("alpha", alpha), ("beta", beta), ("gamma", gamma)] {
            check::finite_scalar(what, x)?;
        }
        let invalid = |what, reason: String| Error::InvalidParameter { what, reason };
        if d <= 0.0 {
            return Err(invalid("d", "the piezo coefficient d must be > 0".into()));
        }
        if alpha < 0.0 {
            return Err(invalid("alpha", "alpha must be >= 0".into()));
        }
        if beta + gamma <= 0.0 || beta - gamma < 0.0 {
            return Err(invalid(
                "beta/gamma",
                "need beta + gamma > 0 and beta >= gamma for a bounded hysteresis".into(),
            ));
        }
        let (c_same, c_opp) = (beta + gamma, beta - gamma);
        if !c_same.is_finite() || !c_opp.is_finite() {
            return Err(invalid(
                "beta/gamma",
                format!("beta + gamma and beta - gamma must be finite, got {beta} and {gamma}"),
            ));
        }
        // alpha < (beta + gamma) / (2 beta); as a ratio where 2 alpha beta overflows or
        // loses its digits below the normal range
        let twice = alpha * 2.0 * beta;
        let outside = if twice.is_normal() || twice == 0.0 {
            twice >= c_same
        } else {
            alpha >= 0.5 + 0.5 * (gamma / beta)
        };
        if outside {
            return Err(invalid(
                "alpha",
                "outside the monotone range: need alpha < (beta + gamma) / (2 beta), or the \
                 output falls while the input rises and no inverse exists"
                    .into(),
            ));
        }
        let a = alpha * d; // < d: alpha < 1 in the monotone range
        if alpha > 0.0 && a == 0.0 {
            return Err(invalid(
                "alpha",
                format!("alpha d underflows to 0 (alpha = {alpha}, d = {d})"),
            ));
        }
        let (t_same, t_opp) = (a / c_same, if c_opp > 0.0 { a / c_opp } else { 0.0 });
        for (bound, c, name) in [
            (t_same, c_same, "beta + gamma"),
            (t_opp, c_opp, "beta - gamma"),
        ] {
            if bound.is_nan() || bound > BOUND_MAX {
                return Err(invalid(
                    "d/alpha/beta/gamma",
                    format!(
                        "the hysteretic bound alpha d / ({name}) = {a:e} / {c:e} overflows: it must \
                         be at most {BOUND_MAX:e} (a smaller d or alpha, a larger {name})"
                    ),
                ));
            }
        }
        Ok(Self {
            d,
            alpha,
            beta,
            gamma,
            a,
            c_same,
            c_opp,
            t_same,
            t_opp,
        })
    }

    /// This model plus b u (b >= 0): d + b, with alpha d kept (alpha becomes alpha d /
    /// (d + b)), so that h and its step are this model's bit for bit. Its least slope is
    /// this model's plus b.
    pub fn plus_linear(&self, b: f64) -> Result<Self> {
        check::finite_scalar("linear term", b)?;
        let d = self.d + b;
        if b < 0.0 || !d.is_finite() {
            return Err(Error::InvalidParameter {
                what: "linear term",
                reason: format!(
                    "must be >= 0 and keep d + b finite, got {b} (d = {})",
                    self.d
                ),
            });
        }
        Ok(Self {
            d,
            alpha: self.a / d,
            ..self.clone()
        })
    }

    pub fn d(&self) -> f64 {
        self.d
    }

    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    pub fn beta(&self) -> f64 {
        self.beta
    }

    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// The least slope dy/du over every reachable state: d (1 - 2 alpha beta / (beta +
    /// gamma)), positive in the monotone range (h stays within alpha d / (beta + gamma)).
    pub fn min_slope(&self) -> f64 {
        self.d * (1.0 - self.share())
    }

    /// The largest h' / d on reachable states, 2 alpha beta / (beta + gamma) (< 1 in the
    /// monotone range); as a ratio where 2 alpha beta leaves the normal range.
    fn share(&self) -> f64 {
        let twice = 2.0 * self.alpha * self.beta;
        if twice.is_normal() || twice == 0.0 {
            twice / (self.beta + self.gamma)
        } else {
            self.alpha * (2.0 / (1.0 + self.gamma / self.beta))
        }
    }

    /// The largest slope dy/du over every reachable state: d (h' = dh/du >= 0 there).
    pub fn max_slope(&self) -> f64 {
        self.d
    }

    /// h after the input moves by `du` from a state with hysteretic part `h`.
    ///
    /// On a monotone stretch h follows dh/du = a - k h, k = sigma c, toward sigma a / c:
    /// h(du) = h e^(-c |du|) + sigma (a / c) (1 - e^(-c |du|)). While h has the sign of
    /// the motion it stays there (one exponential). Against it, h heads for zero; only if
    /// it gets past zero within the step (its end value has the motion's sign) is the step
    /// split at the crossing, which costs a logarithm (`cross`). Both branches' factors
    /// depend on du alone, so they are computed ahead of h and the branch is a select:
    /// the direction of a noisy input changes unpredictably. du = 0 leaves h as it is; a
    /// du beyond the float range counts as the largest float.
    #[inline(always)]
    pub fn advance_h(&self, h: f64, du: f64) -> f64 {
        let x = (du.abs()).min(f64::MAX);
        let (m_same, e_same) = exp_pair(self.c_same * x);
        let (m_opp, e_opp) = exp_pair(self.c_opp * x);
        let n_same = (self.t_same * e_same).copysign(du);
        // beta = gamma: against h, h' = a (a model constant, so a predictable branch)
        let n_opp = if self.c_opp > 0.0 {
            (self.t_opp * e_opp).copysign(du)
        } else {
            (self.a * x).copysign(du)
        };
        let h_same = h * m_same + n_same;
        let h_opp = h * m_opp + n_opp;
        if crosses(h, h_opp) {
            return self.cross(h, du);
        }
        select(same_side(h, du), h_same, h_opp)
    }

    /// `advance_h` where the side is known: the side h takes moving toward the sign of
    /// `toward`, which has du's sign (either, for du = 0, where both sides give h). One
    /// exponential instead of both sides', the same bits as `advance_h`.
    #[inline(always)]
    fn advance_on(&self, h: f64, du: f64, toward: f64) -> f64 {
        let x = (du.abs()).min(f64::MAX);
        // same_side(h, toward), by blends in the float registers (`pick_eq`)
        let hs = h.copysign(toward);
        let c = pick_eq(hs, h, self.c_same, self.c_opp);
        let (m, e) = exp_pair(c * x);
        // beta = gamma: against h, h' = a (a model constant, so a predictable branch)
        let n = if self.c_opp > 0.0 {
            pick_eq(hs, h, self.t_same, self.t_opp) * e
        } else {
            pick_eq(hs, h, self.t_same * e, self.a * x)
        };
        let h1 = h * m + n.copysign(du);
        // (on h's side h1 keeps h's sign: no test of the side, whose branch would be
        // mispredicted)
        if crosses(h, h1) {
            return self.cross(h, du);
        }
        h1
    }

    /// `advance_h` for a step against h in which h gets past zero: up to the crossing on
    /// the opposite branch, the rest on the same branch from h = 0. The distance to the
    /// crossing, ln(1 + c |h| / a) / c, by `ln_1p`: a plain logarithm of 1 + (small)
    /// loses the digits of a small c |h| / a (beta close to gamma).
    #[cold]
    #[inline(never)]
    fn cross(&self, h: f64, du: f64) -> f64 {
        let c = self.c_opp;
        let to_zero = if c > 0.0 {
            (c * h.abs() / self.a).ln_1p() / c
        } else {
            h.abs() / self.a
        };
        let x = (du.abs()).min(f64::MAX);
        if !(to_zero.is_finite() && to_zero < x) {
            return 0.0; // rounding put the crossing at the end of the step
        }
        let (_, e) = exp_pair(self.c_same * (x - to_zero));
        (self.t_same * e).copysign(du)
    }

    /// y, dy/du and d^2y/du^2 at the input `x` from the state (h, u_prev), derivatives
    /// taken on the side of x away from u_prev (`rising` decides at x = u_prev): h' =
    /// a - k h and h'' = -k h' on the branch that holds at x.
    #[inline]
    fn derivatives(&self, h: f64, u_prev: f64, x: f64, rising: bool) -> [f64; 3] {
        let du = x - u_prev;
        let h1 = if du == 0.0 { h } else { self.advance_h(h, du) };
        let up = if du == 0.0 { rising } else { du > 0.0 };
        let same = h1 == 0.0 || (h1 > 0.0) == up;
        let c = if same { self.c_same } else { self.c_opp };
        let k = if up { c } else { -c };
        let dh = self.a - k * h1;
        [self.d * x - h1, self.d - dh, k * dh]
    }

    /// The compensator's block loop ([`Monotone::run_inverse`]). Per sample, from the
    /// state (h, v, last): the h that the output `last` at v implies, hg = d v - last
    /// (last: the last target less the last guess's error of h, so hg is h to about one
    /// rounding; after a mend or the generic solver the output reached), the branch the
    /// target's side takes from there, the slope s = d - h' of the one-step map at v and
    /// y = d / s, and from them the inverse series of that branch, u = sum b_n D^n in D =
    /// k delta / s with b_n polynomials in y (`series`), accurate to rounding for the
    /// usual small steps. The plant's step there from its own h (on the guess's side:
    /// one exponential) is the state update if its output meets the target (`meets`);
    /// else up to two Newton steps from it (`mend`), each checked by the plant's step.
    /// What misses still (the generic solver's) ends the block. The command waits for
    /// the last command only, not for the plant's step (the check runs beside the next
    /// sample's series).
    #[inline(always)]
    fn inverse_body(
        &self,
        state: &mut [f64],
        targets: &[f64],
        commands: &mut [f64],
        tol: Tolerance,
    ) -> usize {
        let (d, a) = (self.d, self.a);
        let rd = 1.0 / d;
        let (mut h, mut v, mut last) = (state[0], state[1], state[2]);
        let mut done = 0;
        for (&target, out) in targets.iter().zip(commands.iter_mut()) {
            // The guess starts from the h that the output `last` at v implies, hg = d v -
            // last, h to about one rounding: it is known with the last command, not only
            // after the plant's step for it, so the guess and that step (for the check)
            // run side by side.
            let hg = d.mul_add(v, -last);
            // within the tolerance the command stays at v: a step of 0 (x = v + 0, so
            // +0 for v = -0), by a select on delta, known early, not on x at the chain's
            // end
            let delta = target - last;
            let delta = if delta.abs() <= tol.abs { 0.0 } else { delta };
            // blends, not branches: the side changes unpredictably with a noisy target
            // same_side(hg, delta), by a blend in the float registers (`pick_eq`)
            let side = hg.copysign(delta);
            // k = +-c on that side; the slope s = d - h' at v there (h' = a - k hg) and
            // y = d / s: both sides' quotients, from |hg| alone (k hg is c_same |hg| on
            // h's side, -c_opp |hg| against it), so that the divisions need not wait for
            // the side's test. The series' coefficients are polynomials in y itself, so
            // that they start as the division ends (in lambda = h' / s = y - 1 they
            // waited for one more operation on the chain from command to command).
            let c = pick_eq(side, hg, self.c_same, self.c_opp);
            let (y_same, y_opp) = (
                d / self.c_same.mul_add(hg.abs(), d - a),
                d / (-self.c_opp).mul_add(hg.abs(), d - a),
            );
            let y = pick_eq(side, hg, y_same, y_opp);
            // delta / s and D = k delta / s = c |delta| / s (k has delta's sign, s > 0),
            // as y / d times what is known before the division; x = v + scaled (1 +
            // lambda D q) as (v + scaled) + (scaled lambda D) q: the terms beside the
            // series run beside it
            let scaled = (delta * rd) * y;
            let (l, dd) = (y - 1.0, ((c * delta.abs()) * rd) * y);
            let x = (scaled * (l * dd)).mul_add(series(dd, y), v + scaled);
            // the plant's step there, on the side the guess took (the only one that
            // step can take unless rounding put x on the other side of v)
            let h1 = if (x - v) * delta >= 0.0 {
                self.advance_on(h, x - v, delta)
            } else {
                self.advance_h(h, x - v)
            };
            // The next guess's output at this command: the target less this guess's error
            // of h, which the output misses by about as much (its h moves on from h's
            // error times e^(-c |x - v|), about 1), so that the next error of h is this
            // sample's rounding, not the sum of all since the last mend. After a mend,
            // the output reached.
            // (a far-off guess from an odd state can overflow it to +-inf, never to NaN:
            // the next guess is then NaN, and the check sends it to the mend)
            let (x, h1, next) = if self.meets(tol, x, h1, target) {
                (x, h1, target - (h - hg))
            } else {
                match self.mend(h, v, x, h1, target, tol) {
                    Some((x, h1)) => (x, h1, d * x - h1),
                    None => break, // the generic solver's
                }
            };
            h = h1;
            v = x;
            last = next;
            *out = x;
            done += 1;
        }
        state[0] = h;
        state[1] = v;
        state[2] = last;
        done
    }

    /// The slope d - h' of the one-step map from the last input v at x, where h is h1.
    #[inline(always)]
    fn slope_after(&self, v: f64, h1: f64, x: f64) -> f64 {
        let c = select(same_side(h1, x - v), self.c_same, self.c_opp);
        self.d - (self.a - c.copysign(x - v) * h1)
    }

    /// Where the guess x (with h1 the plant's h there) misses `target`: Newton steps from
    /// the plant's output, two at most (a step that takes h across zero leaves the
    /// series' branch), each checked by the plant's step; None where they still miss.
    /// A guess that is not finite is replaced by the last command (see below). Then, for
    /// a target so far from the output that the step takes h to its bound
    /// (c_same |x - v| > 40: h then rounds to +-a / c_same), the answer of the map's
    /// linear part there, (target +- a / c_same) / d: a jump of 1e300 had defeated the
    /// series, Newton's steps and the generic solver's bracket alike. Out of line, so
    /// that the loop keeps its registers (no fused operations: the same bits in every
    /// build).
    #[cold]
    #[inline(never)]
    fn mend(
        &self,
        h: f64,
        v: f64,
        x: f64,
        h1: f64,
        target: f64,
        tol: Tolerance,
    ) -> Option<(f64, f64)> {
        // An estimate of h rounded past its bound (at a least slope of a few ulps) can
        // take the slope against h to 0 and the guess to NaN, a step of 0 included:
        // then the last command, checked as the loop checks (it meets a repeated
        // target), and Newton's steps from there.
        let (x, h1) = if x.is_finite() {
            (x, h1)
        } else if self.meets(tol, v, h, target) {
            return Some((v, h));
        } else {
            (v, h)
        };
        let up = target > self.d * v - h;
        let mut far = (target + if up { self.t_same } else { -self.t_same }) / self.d;
        if !(self.d * far).is_finite() {
            // d (target / d) rounded up past the float range (or target / d past it): an
            // ulp nearer 0, by the bits (the largest float for an infinite one)
            far = f64::from_bits(far.to_bits() - 1);
        }
        if self.c_same * (far - v).abs() > 40.0 {
            let h_far = self.advance_h(h, far - v);
            let slope = self.slope_after(v, h_far, far);
            if self.close(tol, far, self.d * far - h_far, target, slope, h_far) {
                return Some((far, h_far));
            }
        }
        let (mut x, mut h1) = (x, h1);
        for _ in 0..2 {
            x -= ((self.d * x - h1) - target) / self.slope_after(v, h1, x);
            h1 = self.advance_h(h, x - v);
            let slope = self.slope_after(v, h1, x);
            if self.close(tol, x, self.d * x - h1, target, slope, h1) {
                return Some((x, h1));
            }
        }
        None
    }

    /// The block loop's check of the output d x - h at the command x against `target`:
    /// within the tolerance or within two ulps of |d x| + |h|, the terms whose rounding
    /// the output carries (and so of the target, which is their difference to rounding,
    /// and of what an ulp of x changes, at a slope <= d); never for a command or output
    /// that is not finite. `close` without the slope: a sample it leaves goes to `mend`.
    #[inline(always)]
    fn meets(&self, tol: Tolerance, x: f64, h: f64, target: f64) -> bool {
        let dx = self.d * x;
        let miss = ((dx - h) - target).abs();
        let bound = (2.0 * f64::EPSILON) * (dx.abs() + h.abs());
        // (a command that is not finite has an output that is not: the miss is not
        // finite either, and `admits` refuses it)
        tol.admits(miss, bound)
    }

    /// Whether output `y` = d x - h at the command x meets `target`: within the tolerance,
    /// or off by no more than two ulps of the target and of what two ulps of x change, or
    /// of |d x| + |h|, the terms whose rounding the output carries; never for a command
    /// or output that is not finite.
    #[inline(always)]
    fn close(&self, tol: Tolerance, x: f64, y: f64, target: f64, slope: f64, h: f64) -> bool {
        // two ulps (the generic solver's Newton bound gets that close): a miss takes one
        // more evaluation, not a worse answer
        let miss = (y - target).abs();
        let ulp = 1.0 * f64::EPSILON;
        let rounding = ulp * target.abs() + ulp * x.abs() * slope;
        // non-short-circuit: which bound holds varies from sample to sample, and a branch
        // on each would be mispredicted
        x.is_finite()
            & (miss < f64::INFINITY)
            & ((miss <= tol.abs)
                | (miss <= rounding)
                | (miss <= ulp * (self.d * x).abs() + ulp * h.abs()))
    }
}

/// The inverse series of one branch of the one-step map, u / D = 1 + sum_{n >= 2} b_n
/// D^(n-1), for D = k u + lambda (e^(-k u) - 1 + k u) (the map's equation in the scaled
/// step k du and target k delta / s, lambda = h' / s), to D^7: b_n = lambda P_n(lambda)
/// with P_n polynomials (series reversion, exact rationals), here written in y = d / s
/// = 1 + lambda, R_n(y) = P_n(y - 1), whose coefficients are exact rationals too. The
/// error, about b_9 D^8 (b_9 grows like lambda^7), is below rounding for lambda D up to
/// about 0.005 (D = 0.02, a step of 0.6 at beta + gamma = 0.03, at the lambda of about
/// 0.3 of a fitted piezo; to D^5, one sample in five of a noisy command missed) and
/// leaves one Newton step from the plant's own output where it is not. Returns q =
/// sum_{n >= 2} R_n(y) D^(n-2): u / D = 1 + lambda D q (the caller adds the 1 and the
/// factor beside the series).
#[inline(always)]
fn series(dd: f64, y: f64) -> f64 {
    // the R_n by Estrin in y with fused multiply-adds, then sum_n R_n D^(n-2), Estrin in
    // D. (Near y = 1, the small lambda, R_n's terms cancel to P_n(0): a few ulps of their
    // sizes, at most about 2^n, lost in a term of order D^(n-2).)
    let f = |a: f64, b: f64, c: f64| a.mul_add(b, c);
    let (y2, y4) = (y * y, y * y * (y * y));
    let p2 = -0.5;
    let p3 = f(y, 1.0 / 2.0, -1.0 / 3.0);
    let p4 = f(y2, -5.0 / 8.0, f(y, 5.0 / 6.0, -1.0 / 4.0));
    let p5 = f(
        y2,
        f(y, 7.0 / 8.0, -7.0 / 4.0),
        f(y, 13.0 / 12.0, -1.0 / 5.0),
    );
    let p6 = f(
        y4,
        -21.0 / 16.0,
        f(
            y2,
            f(y, 7.0 / 2.0, -119.0 / 36.0),
            f(y, 77.0 / 60.0, -1.0 / 6.0),
        ),
    );
    let p7 = f(
        y4,
        f(y, 33.0 / 16.0, -55.0 / 8.0),
        f(
            y2,
            f(y, 35.0 / 4.0, -236.0 / 45.0),
            f(y, 29.0 / 20.0, -1.0 / 7.0),
        ),
    );
    let p8 = f(
        y4,
        f(y2, -429.0 / 128.0, f(y, 429.0 / 32.0, -1375.0 / 64.0)),
        f(
            y2,
            f(y, 2519.0 / 144.0, -241.0 / 32.0),
            f(y, 223.0 / 140.0, -1.0 / 8.0),
        ),
    );
    let (d2, d4) = (dd * dd, dd * dd * (dd * dd));
    f(
        d4,
        f(d2, p8, f(dd, p7, p6)),
        f(d2, f(dd, p5, p4), f(dd, p3, p2)),
    )
}

/// Whether h has the sign of the motion du or is 0 (h moves on the branch of decay rate
/// beta + gamma): one float comparison, so that a select on it compiles to a blend, not
/// to a branch (the direction of a noisy input changes unpredictably). For du = 0 either
/// answer gives h.
#[inline(always)]
fn same_side(h: f64, du: f64) -> bool {
    h.copysign(du) == h
}

/// Whether a step against h (whose end on that branch is `h_opp`) takes h past zero:
/// both nonzero and of opposite signs, by their bits (no product to underflow). A step
/// with h on the motion's side never does: its h_opp keeps h's sign. The signs first,
/// one rare branch (the compiler made the three tests combined into several).
#[inline(always)]
fn crosses(h: f64, h_opp: f64) -> bool {
    let (a, b) = (h.to_bits(), h_opp.to_bits());
    ((a ^ b) as i64) < 0 && (a << 1 != 0) & (b << 1 != 0)
}

/// `a` where `x == y`, else `b`. On x86_64 by a comparison mask and bit operations in
/// the SSE registers (SSE2: every x86_64 CPU), which the compiler keeps as they are: a
/// select of two constants on a comparison went through the integer registers there (a
/// conditional move and transfers, about ten cycles on the chain of dependent steps).
#[inline(always)]
fn pick_eq(x: f64, y: f64, a: f64, b: f64) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        use core::arch::x86_64::{
            _mm_and_pd, _mm_andnot_pd, _mm_cmpeq_sd, _mm_cvtsd_f64, _mm_or_pd, _mm_set_sd,
        };
        // SAFETY: SSE2 is part of every x86_64 CPU (the target's baseline).
        unsafe {
            let m = _mm_cmpeq_sd(_mm_set_sd(x), _mm_set_sd(y));
            _mm_cvtsd_f64(_mm_or_pd(
                _mm_and_pd(m, _mm_set_sd(a)),
                _mm_andnot_pd(m, _mm_set_sd(b)),
            ))
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    if x == y {
        a
    } else {
        b
    }
}

/// `a` if `cond`, else `b`, by bit mask (no branch).
#[inline(always)]
fn select(cond: bool, a: f64, b: f64) -> f64 {
    let mask = (cond as u64).wrapping_neg();
    f64::from_bits((a.to_bits() & mask) | (b.to_bits() & !mask))
}

/// Arguments up to this go to the short series of `exp_pair`.
const SMALL: f64 = 1.0 / 16.0;

/// e^(-w) and 1 - e^(-w) for w >= 0 (+inf included), each to a few ulps, inline and
/// without a libm call. Up to w = 1/16 (the usual step) 1 - e^(-w) = w (1 - w / 2 +
/// w^2 / 6 - ...) to w^9 (remainder below 3e-20 of it), e^(-w) as 1 minus that; beyond,
/// the table reduction of `one_minus_exp_neg`.
#[inline(always)]
fn exp_pair(w: f64) -> (f64, f64) {
    if w <= SMALL {
        exp_series(w)
    } else {
        exp_table(w)
    }
}

/// The series of `exp_pair`, for 0 <= w <= 1/16.
#[inline(always)]
fn exp_series(w: f64) -> (f64, f64) {
    {
        // Estrin: pairs of terms, then w^2 and w^4 ahead of them
        const C: [f64; 10] = [
            1.0,
            -1.0 / 2.0,
            1.0 / 6.0,
            -1.0 / 24.0,
            1.0 / 120.0,
            -1.0 / 720.0,
            1.0 / 5040.0,
            -1.0 / 40320.0,
            1.0 / 362880.0,
            -1.0 / 3628800.0,
        ];
        let (w2, w4) = (w * w, w * w * (w * w));
        let p01 = C[0] + w * C[1];
        let p23 = C[2] + w * C[3];
        let p45 = C[4] + w * C[5];
        let p67 = C[6] + w * C[7];
        let p89 = C[8] + w * C[9];
        let low = p01 + w2 * p23;
        let high = (p45 + w2 * p67) + w4 * p89;
        let e = w * (low + w4 * high);
        (1.0 - e, e)
    }
}

/// 2^(j/64), j = 0..63, as a rounded value and the rest (bit patterns).
const EXP2_TABLE: [[u64; 2]; 64] = [
    [0x3ff0000000000000, 0x0000000000000000],
    [0x3ff02c9a3e778061, 0xbc719083535b085d],
    [0x3ff059b0d3158574, 0x3c8d73e2a475b465],
    [0x3ff0874518759bc8, 0x3c6186be4bb284ff],
    [0x3ff0b5586cf9890f, 0x3c98a62e4adc610b],
    [0x3ff0e3ec32d3d1a2, 0x3c403a1727c57b53],
    [0x3ff11301d0125b51, 0xbc96c51039449b3a],
    [0x3ff1429aaea92de0, 0xbc932fbf9af1369e],
    [0x3ff172b83c7d517b, 0xbc819041b9d78a76],
    [0x3ff1a35beb6fcb75, 0x3c8e5b4c7b4968e4],
    [0x3ff1d4873168b9aa, 0x3c9e016e00a2643c],
    [0x3ff2063b88628cd6, 0x3c8dc775814a8495],
    [0x3ff2387a6e756238, 0x3c99b07eb6c70573],
    [0x3ff26b4565e27cdd, 0x3c82bd339940e9d9],
    [0x3ff29e9df51fdee1, 0x3c8612e8afad1255],
    [0x3ff2d285a6e4030b, 0x3c90024754db41d5],
    [0x3ff306fe0a31b715, 0x3c86f46ad23182e4],
    [0x3ff33c08b26416ff, 0x3c932721843659a6],
    [0x3ff371a7373aa9cb, 0xbc963aeabf42eae2],
    [0x3ff3a7db34e59ff7, 0xbc75e436d661f5e3],
    [0x3ff3dea64c123422, 0x3c8ada0911f09ebc],
    [0x3ff4160a21f72e2a, 0xbc5ef3691c309278],
    [0x3ff44e086061892d, 0x3c489b7a04ef80d0],
    [0x3ff486a2b5c13cd0, 0x3c73c1a3b69062f0],
    [0x3ff4bfdad5362a27, 0x3c7d4397afec42e2],
    [0x3ff4f9b2769d2ca7, 0xbc94b309d25957e3],
    [0x3ff5342b569d4f82, 0xbc807abe1db13cad],
    [0x3ff56f4736b527da, 0x3c99bb2c011d93ad],
    [0x3ff5ab07dd485429, 0x3c96324c054647ad],
    [0x3ff5e76f15ad2148, 0x3c9ba6f93080e65e],
    [0x3ff6247eb03a5585, 0xbc9383c17e40b497],
    [0x3ff6623882552225, 0xbc9bb60987591c34],
    [0x3ff6a09e667f3bcd, 0xbc9bdd3413b26456],
    [0x3ff6dfb23c651a2f, 0xbc6bbe3a683c88ab],
    [0x3ff71f75e8ec5f74, 0xbc816e4786887a99],
    [0x3ff75feb564267c9, 0xbc90245957316dd3],
    [0x3ff7a11473eb0187, 0xbc841577ee04992f],
    [0x3ff7e2f336cf4e62, 0x3c705d02ba15797e],
    [0x3ff82589994cce13, 0xbc9d4c1dd41532d8],
    [0x3ff868d99b4492ed, 0xbc9fc6f89bd4f6ba],
    [0x3ff8ace5422aa0db, 0x3c96e9f156864b27],
    [0x3ff8f1ae99157736, 0x3c85cc13a2e3976c],
    [0x3ff93737b0cdc5e5, 0xbc675fc781b57ebc],
    [0x3ff97d829fde4e50, 0xbc9d185b7c1b85d1],
    [0x3ff9c49182a3f090, 0x3c7c7c46b071f2be],
    [0x3ffa0c667b5de565, 0xbc9359495d1cd533],
    [0x3ffa5503b23e255d, 0xbc9d2f6edb8d41e1],
    [0x3ffa9e6b5579fdbf, 0x3c90fac90ef7fd31],
    [0x3ffae89f995ad3ad, 0x3c97a1cd345dcc81],
    [0x3ffb33a2b84f15fb, 0xbc62805e3084d708],
    [0x3ffb7f76f2fb5e47, 0xbc75584f7e54ac3b],
    [0x3ffbcc1e904bc1d2, 0x3c823dd07a2d9e84],
    [0x3ffc199bdd85529c, 0x3c811065895048dd],
    [0x3ffc67f12e57d14b, 0x3c92884dff483cad],
    [0x3ffcb720dcef9069, 0x3c7503cbd1e949db],
    [0x3ffd072d4a07897c, 0xbc9cbc3743797a9c],
    [0x3ffd5818dcfba487, 0x3c82ed02d75b3707],
    [0x3ffda9e603db3285, 0x3c9c2300696db532],
    [0x3ffdfc97337b9b5f, 0xbc91a5cd4f184b5c],
    [0x3ffe502ee78b3ff6, 0x3c839e8980a9cc8f],
    [0x3ffea4afa2a490da, 0xbc9e9c23179c2893],
    [0x3ffefa1bee615a27, 0x3c9dc7f486a4b6b0],
    [0x3fff50765b6e4540, 0x3c99d3e12dd8a18b],
    [0x3fffa7c1819e90d8, 0x3c874853f3a5931e],
];

/// e^(-w) and 1 - e^(-w) for w > 1/16 (+inf included), to a few ulps (e^(-w) stays at
/// e^(-700) beyond w = 700, where 1 - e^(-w) is 1: h e^(-w) is then below 1e-304 of the
/// other term of the step, which is all the model needs). Reduction w =
/// (64 k + j) ln2/64 - r with |r| <= ln2/128, a degree-6 expm1 polynomial for r (error
/// below 1e-19), and 2^k 2^(j/64) (1 + q) as s + (s_lo + s q), s + s_lo = 2^k 2^(j/64)
/// to twice the precision, with 1 minus it as (1 - s) - (s_lo + s q) (1 - s exact).
#[inline(always)]
fn exp_table(w: f64) -> (f64, f64) {
    const SHIFT: f64 = 6755399441055744.0; // 1.5 * 2^52: adding it rounds to an integer
    const INV_L: f64 = 92.33248261689366; // 64 / ln 2
    const L_HI: f64 = 0.010830424667801708; // ln2 / 64, its 24 low bits zero
    const L_LO: f64 = 2.8447437476627285e-11;
    // below -700 the exponential is < 1e-304, so 1 - e is 1 exactly
    let x = -(if w < 700.0 { w } else { 700.0 });
    let t = x * INV_L + SHIFT;
    let kf = t - SHIFT; // round(x 64 / ln 2), an integer in [-64634, 0]
    let bits = t.to_bits();
    // the mantissa of t holds 2^51 + kf; kf = 64 k + j
    let k = (((bits & ((1 << 52) - 1)) >> 6) as i64 - (1 << 45) + 1023) as u64;
    let scale = f64::from_bits(k << 52);
    let [t_hi, t_lo] = EXP2_TABLE[(bits & 63) as usize];
    let (s, s_lo) = (scale * f64::from_bits(t_hi), scale * f64::from_bits(t_lo));
    let r = (x - kf * L_HI) - kf * L_LO;
    // Estrin's scheme: a shorter dependency chain than Horner's
    let r2 = r * r;
    let low = 1.0 / 2.0 + r * (1.0 / 6.0);
    let high = (1.0 / 24.0 + r * (1.0 / 120.0)) + r2 * (1.0 / 720.0);
    let q = r + r2 * (low + r2 * high);
    let rest = s_lo + s * q;
    (s + rest, (1.0 - s) - rest)
}

impl Hysteresis for BoucWen {
    fn state_len(&self) -> usize {
        2
    }

    /// Finite, with h within the reachable bound alpha d / (beta + gamma) (to rounding).
    fn check_state(&self, state: &[f64]) -> Result<()> {
        check::length("Bouc-Wen state", 2, state.len())?;
        check::finite("Bouc-Wen state", state)?;
        let bound = self.t_same * (1.0 + 1e-9);
        if state[0].abs() > bound {
            return Err(Error::InvalidParameter {
                what: "Bouc-Wen state",
                reason: format!(
                    "the hysteretic part h = {} lies beyond the bound alpha d / (beta + \
                     gamma) = {} that the model's h never leaves",
                    state[0], self.t_same
                ),
            });
        }
        Ok(())
    }

    #[inline]
    fn advance(&self, state: &mut [f64], x: f64) -> f64 {
        let h = self.advance_h(state[0], x - state[1]);
        state[0] = h;
        state[1] = x;
        self.d * x - h
    }

    #[inline]
    fn peek(&self, state: &[f64], x: f64) -> f64 {
        self.d * x - self.advance_h(state[0], x - state[1])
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

/// Samples per block of the batch loop's first pass.
const BLOCK: usize = 256;

impl BoucWen {
    /// The batch loop, `advance` bit for bit: per block, first both branches' factors of
    /// every sample (they depend on the input alone: four samples at a time, the same
    /// arithmetic as `exp_pair`, the table's rare large steps one by one), then h through
    /// the block, a multiply-add and a select per sample.
    #[inline(always)]
    fn run_body(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        let (mut h, mut last) = (state[0], state[1]);
        let mut du = [0.0f64; BLOCK];
        let mut f = [[0.0f64; BLOCK]; 4]; // m_same, n_same, m_opp, n_opp
        for (vb, yb) in v.chunks(BLOCK).zip(y.chunks_mut(BLOCK)) {
            let len = vb.len();
            for (k, &x) in vb.iter().enumerate() {
                du[k] = x - last;
                last = x;
            }
            self.factors(&du[..len], &mut f);
            for k in 0..len {
                let d = du[k];
                let h_opp = h * f[2][k] + f[3][k];
                h = if crosses(h, h_opp) {
                    self.cross(h, d)
                } else {
                    select(same_side(h, d), h * f[0][k] + f[1][k], h_opp)
                };
                yb[k] = self.d * vb[k] - h;
            }
        }
        state[0] = h;
        state[1] = last;
    }

    /// Both branches' factors of `advance_h` for the input steps `du`: e^(-c x) and the
    /// signed step sigma t (1 - e^(-c x)) (a x against h where c is 0), x = |du|.
    #[inline(always)]
    fn factors(&self, du: &[f64], f: &mut [[f64; BLOCK]; 4]) {
        let len = du.len();
        let mut large = false;
        for (k, &d) in du.iter().enumerate() {
            let x = d.abs().min(f64::MAX);
            let (ws, wo) = (self.c_same * x, self.c_opp * x);
            large |= (ws > SMALL) | (wo > SMALL);
            let (ms, es) = exp_series(ws);
            let (mo, eo) = exp_series(wo);
            f[0][k] = ms;
            f[1][k] = (self.t_same * es).copysign(d);
            f[2][k] = mo;
            f[3][k] = if self.c_opp > 0.0 {
                (self.t_opp * eo).copysign(d)
            } else {
                (self.a * x).copysign(d)
            };
        }
        if large {
            // the steps beyond the series, by the table (as `exp_pair` would)
            for (k, &d) in du.iter().enumerate().take(len) {
                let x = d.abs().min(f64::MAX);
                let (ws, wo) = (self.c_same * x, self.c_opp * x);
                if ws > SMALL {
                    let (ms, es) = exp_table(ws);
                    f[0][k] = ms;
                    f[1][k] = (self.t_same * es).copysign(d);
                }
                if wo > SMALL {
                    let (mo, eo) = exp_table(wo);
                    f[2][k] = mo;
                    f[3][k] = (self.t_opp * eo).copysign(d);
                }
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        self.run_body(state, v, y)
    }

    /// `inverse_body` with AVX2's three-operand encoding and the guess's fused
    /// multiply-adds in hardware: the same bits as the portable build, whose `mul_add` is
    /// correctly rounded too (the plant's step has no fused operation in either).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn inverse_avx2(
        &self,
        state: &mut [f64],
        targets: &[f64],
        commands: &mut [f64],
        tol: Tolerance,
    ) -> usize {
        self.inverse_body(state, targets, commands, tol)
    }
}

impl Monotone for BoucWen {
    fn last_input(&self, state: &[f64]) -> f64 {
        state[1]
    }

    /// y(u) = d u - h(u) rises with a slope in [min_slope, d] from every state.
    fn min_slope(&self) -> f64 {
        self.min_slope()
    }

    fn max_slope(&self) -> f64 {
        self.max_slope()
    }

    /// |y''| = |k h'| <= (beta + gamma) 2 alpha d beta / (beta + gamma) on reachable
    /// states, where 0 <= h' <= 2 alpha d beta / (beta + gamma).
    fn max_curvature(&self) -> f64 {
        2.0 * self.a * self.beta
    }

    /// 2 alpha beta / (1 - 2 alpha beta / (beta + gamma)): d cancels, which alone leaves
    /// the float range (d = 1e-200 with beta = 1e-200 underflowed the curvature bound
    /// to 0). beta / (1 - share) first: it is normal where beta is, and 2 alpha <= 2.
    fn curvature_per_slope(&self) -> f64 {
        (2.0 * self.alpha) * (self.beta / (1.0 - self.share()))
    }

    #[inline]
    fn peek_derivatives(&self, state: &[f64], x: f64, rising: bool) -> Option<[f64; 3]> {
        Some(self.derivatives(state[0], state[1], x, rising))
    }

    const OWN_INVERSE: bool = true;

    /// The output the next guess starts from (see `inverse_body`).
    const INVERSE_SLOTS: usize = 1;

    /// The output at the last input, d u_prev - h: the target a sample that met it
    /// would have had (+-inf where d u_prev overflows).
    fn inverse_slots(&self, state: &[f64], slots: &mut [f64]) {
        slots[0] = self.d * state[1] - state[0];
    }

    /// The inverse series from the state's derivatives, checked by the plant's step, one
    /// Newton step where it misses (see `inverse_body`).
    fn run_inverse(
        &self,
        state: &mut [f64],
        targets: &[f64],
        commands: &mut [f64],
        tol: Tolerance,
    ) -> usize {
        #[cfg(target_arch = "x86_64")]
        if crate::kernel::avx2() && crate::kernel::fma() {
            // SAFETY: the CPU supports AVX2 and FMA (checked just above).
            return unsafe { self.inverse_avx2(state, targets, commands, tol) };
        }
        self.inverse_body(state, targets, commands, tol)
    }

    /// `new` admits only the monotone range; the least slope must not underflow.
    fn check_monotone(&self) -> Result<()> {
        let m = self.min_slope();
        if !(m.is_normal() && m > 0.0) {
            return Err(Error::NotInvertible {
                reason: format!(
                    "the Bouc-Wen model cannot be inverted: its least slope d (1 - 2 alpha \
                     beta / (beta + gamma)) = {m} underflows"
                ),
            });
        }
        Ok(())
    }
}

/// The exact inverse of a Bouc-Wen plant as a model: desired output in, input out. Its
/// state is the plant's, `[h, u_prev]`, tracked as the plant would see the commands,
/// then the output at u_prev where its next guess starts; the one-step map is continuous
/// and increasing, so targets are met to rounding.
pub type BoucWenInverse = Solved<BoucWen>;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::random_input;

    /// Fine explicit integration of the ODE, for comparison.
    fn euler(m: &BoucWen, v: &[f64], substeps: usize) -> Vec<f64> {
        let (mut h, mut prev) = (0.0, 0.0);
        v.iter()
            .map(|&x| {
                let du = (x - prev) / substeps as f64;
                for _ in 0..substeps {
                    h += m.alpha * m.d * du - m.beta * du.abs() * h - m.gamma * du * h.abs();
                }
                prev = x;
                m.d * x - h
            })
            .collect()
    }

    #[test]
    fn matches_fine_integration() {
        let m = BoucWen::new(1.2, 0.4, 0.03, 0.01).unwrap();
        let v = random_input(60, 2000, 40.0);
        let exact = m.simulate(&v).unwrap();
        let approx = euler(&m, &v, 2000);
        for (a, b) in exact.iter().zip(&approx) {
            assert!((a - b).abs() < 1e-3 * (1.0 + a.abs()), "{a} {b}");
        }
    }

    #[test]
    fn exp_pair_is_accurate() {
        assert_eq!(exp_pair(0.0), (1.0, 0.0));
        assert_eq!(exp_pair(1e3).1, 1.0);
        assert_eq!(exp_pair(f64::INFINITY).1, 1.0);
        let mut y: f64 = 1e-12;
        while y < 800.0 {
            let (m, e) = exp_pair(y);
            let (want_m, want_e) = ((-y).exp(), -(-y).exp_m1());
            assert!(
                (e - want_e).abs() <= 4.0 * f64::EPSILON * want_e,
                "{y}: {e} {want_e}"
            );
            if y < 700.0 {
                assert!(
                    (m - want_m).abs() <= 4.0 * f64::EPSILON * want_m,
                    "{y}: {m} {want_m}"
                );
            } else {
                // beyond, e^(-w) stays at e^(-700): h e^(-w) is then below 1e-304 of the
                // step's other term, t (1 - e^(-w))
                assert!(m <= 1e-303, "{y}: {m}");
            }
            y *= 1.0137;
        }
        // both sides of the switch from the series to the table
        for y in [SMALL * (1.0 - 1e-15), SMALL, SMALL * (1.0 + 1e-15)] {
            let (m, e) = exp_pair(y);
            assert!((e - -(-y).exp_m1()).abs() <= 2.0 * f64::EPSILON * e);
            assert!((m - (-y).exp()).abs() <= 2.0 * f64::EPSILON * m);
        }
    }

    /// The series in lambda = y - 1, as it was written first (P_n(lambda)), for the test.
    fn series_in_lambda(dd: f64, l: f64) -> f64 {
        let f = |a: f64, b: f64, c: f64| a.mul_add(b, c);
        let (l2, l4) = (l * l, l * l * (l * l));
        let p = [
            -0.5,
            f(0.5, l, 1.0 / 6.0),
            -f(l2, 5.0 / 8.0, f(l, 5.0 / 12.0, 1.0 / 24.0)),
            f(
                l2,
                f(l, 7.0 / 8.0, 7.0 / 8.0),
                f(l, 5.0 / 24.0, 1.0 / 120.0),
            ),
            -f(
                l2,
                f(l2, 21.0 / 16.0, f(l, 7.0 / 4.0, 49.0 / 72.0)),
                f(l, 7.0 / 90.0, 1.0 / 720.0),
            ),
            f(
                l4,
                f(l, 33.0 / 16.0, 55.0 / 16.0),
                f(
                    l2,
                    f(l, 15.0 / 8.0, 137.0 / 360.0),
                    f(l, 17.0 / 720.0, 1.0 / 5040.0),
                ),
            ),
            -f(
                l4,
                f(l2, 429.0 / 128.0, f(l, 429.0 / 64.0, 605.0 / 128.0)),
                f(
                    l2,
                    f(l, 407.0 / 288.0, 65.0 / 384.0),
                    f(l, 41.0 / 6720.0, 1.0 / 40320.0),
                ),
            ),
        ];
        p.iter().rev().fold(0.0, |acc, &pn| f(acc, dd, pn))
    }

    /// The inverse series solves the one-step map's scaled equation
    /// D = w + lambda (e^(-w) - 1 + w) for w = k u: to rounding for small lambda D,
    /// beyond it to its truncation (about b_9 D^9, b_9 = lambda P_9(lambda), which leaves
    /// a miss to the mend), over the lambda of monotone models (y = d / s = 1 + lambda,
    /// 1 to 5 here); and its coefficients in y are those in lambda, P_n(y - 1), to
    /// rounding.
    #[test]
    fn inverse_series_solves_the_scaled_map() {
        for lam in [0.0, 1e-3, 0.1, 0.35, 0.6, 1.0, 2.0, 4.0] {
            let y = 1.0 + lam;
            for dd in [1e-6, 1e-4, 1e-3, 4e-3, 0.01, 0.02] {
                let w = dd * (1.0 + lam * dd * series(dd, y));
                let map = w + lam * ((-w).exp_m1() + w);
                // to rounding where lambda D <= 0.005, as `series` states
                let allowed = if lam * dd <= 0.005 {
                    4.0 * f64::EPSILON * dd
                } else {
                    4.0 * f64::EPSILON * dd + 40.0 * lam * (1.0 + lam).powi(6) * dd.powi(9)
                };
                assert!(
                    (map - dd).abs() <= allowed,
                    "lambda {lam}, D {dd}: map {map}, off by {:e}",
                    map - dd
                );
                let w_lambda = dd * (1.0 + lam * dd * series_in_lambda(dd, lam));
                assert!(
                    (w - w_lambda).abs() <= 4.0 * f64::EPSILON * w,
                    "lambda {lam}, D {dd}: {w} in y, {w_lambda} in lambda"
                );
            }
        }
        // to rounding over a finer grid of lambda D <= 0.005
        for i in 0..=80 {
            let lam = 0.05 * f64::from(i);
            for j in 0..=40 {
                let dd = 1e-5 * 2000f64.powf(f64::from(j) / 40.0); // 1e-5 to 0.02
                if lam * dd > 0.005 {
                    continue;
                }
                let w = dd * (1.0 + lam * dd * series(dd, 1.0 + lam));
                let miss = w + lam * ((-w).exp_m1() + w) - dd;
                assert!(
                    miss.abs() <= 4.0 * f64::EPSILON * dd,
                    "{lam} {dd}: {miss:e}"
                );
            }
        }
        // a step with lambda D = 0.002 (D = 0.02, lambda 0.1) is met to rounding
        let (lam, dd) = (0.1, 0.02);
        let w = dd * (1.0 + lam * dd * series(dd, 1.0 + lam));
        assert!((w + lam * ((-w).exp_m1() + w) - dd).abs() <= 4.0 * f64::EPSILON * dd);
    }

    #[test]
    fn derivatives_match_differences_and_bounds_hold() {
        let m = BoucWen::new(1.06, 0.2, 0.04, 0.02).unwrap();
        let v = random_input(63, 3000, 40.0);
        let mut state = m.zero_state();
        for (k, &x) in v.iter().enumerate() {
            m.advance(&mut state, x);
            let step = if k % 2 == 0 { 0.7 } else { -0.3 };
            let at = x + step;
            let [y, s, c] = m.peek_derivatives(&state, at, step > 0.0).unwrap();
            assert_eq!(y, m.peek(&state, at));
            let hd = 1e-6;
            let [yp, sp, _] = m.peek_derivatives(&state, at + hd, step > 0.0).unwrap();
            let [ym, sm, _] = m.peek_derivatives(&state, at - hd, step > 0.0).unwrap();
            assert!(((yp - ym) / (2.0 * hd) - s).abs() < 1e-6, "{k}");
            // g'' jumps where h crosses zero; elsewhere it is the slope's derivative
            let fd = (sp - sm) / (2.0 * hd);
            assert!((fd - c).abs() < 1e-5 || (fd - c).abs() <= 2.0 * m.max_curvature());
            assert!(s >= m.min_slope() - 1e-12 && s <= Monotone::max_slope(&m) + 1e-12);
            assert!(c.abs() <= m.max_curvature() + 1e-12, "{c}");
        }
    }

    /// At the largest accepted alpha the least slope is a few ulps; an estimate of h
    /// rounded past its bound takes the slope against h to 0 there, and the guess to
    /// NaN. A repeated target from that state is still met by the loop, at the last
    /// command (it went to the generic solver).
    #[test]
    fn a_slope_rounded_to_zero_still_meets_a_repeated_target() {
        let m = BoucWen::new(1.0, 0.75 - 2f64.powi(-53), 0.5, 0.25).unwrap();
        let target = 1.5 + 2f64.powi(-51);
        let mut state = [-(1.0 - 2f64.powi(-53)), 0.5, target];
        // the estimate d v - last = -(1 + 2^-51) is past h's bound: the slope against
        // it, d - a - c_opp |hg|, rounds to 0
        let hg = m.d * state[1] - state[2];
        assert_eq!((-m.c_opp).mul_add(hg.abs(), m.d - m.a), 0.0);
        let mut command = [f64::NAN];
        let done = m.run_inverse(&mut state, &[target], &mut command, Tolerance::default());
        assert_eq!((done, command[0]), (1, 0.5));
    }

    #[test]
    fn rate_independent() {
        // Splitting every increment into ten leaves the outputs unchanged.
        let m = BoucWen::new(1.0, 0.3, 0.02, 0.005).unwrap();
        let v = random_input(61, 500, 30.0);
        let mut fine = Vec::new();
        let mut prev = 0.0;
        for &x in &v {
            for k in 1..=10 {
                fine.push(prev + (x - prev) * k as f64 / 10.0);
            }
            prev = x;
        }
        let coarse = m.simulate(&v).unwrap();
        let y = m.simulate(&fine).unwrap();
        for (k, c) in coarse.iter().enumerate() {
            assert!((y[10 * k + 9] - c).abs() < 1e-9, "{} {}", y[10 * k + 9], c);
        }
    }

    #[test]
    fn stays_bounded_and_rejects_bad_parameters() {
        let m = BoucWen::new(1.0, 0.3, 0.02, 0.005).unwrap();
        let bound = 0.3 / (0.02 + 0.005) + 1e-9;
        let v = random_input(62, 5000, 200.0);
        let mut state = m.zero_state();
        for &x in &v {
            m.advance(&mut state, x);
            assert!(state[0].abs() <= bound);
        }
        assert!(BoucWen::new(0.0, 0.3, 0.02, 0.0).is_err());
        assert!(BoucWen::new(1.0, 0.3, 0.01, 0.02).is_err());
        assert!(BoucWen::new(1.0, f64::NAN, 0.01, 0.0).is_err());
        // alpha at (beta + gamma) / (2 beta) = 0.75 is outside the monotone range
        assert!(BoucWen::new(1.0, 0.75, 0.04, 0.02).is_err());
    }

    /// Plateaus (du = 0), steps past the short series (the table), reversals that take h
    /// across zero, from a noisy random walk.
    fn rough(seed: u64, len: usize, amplitude: f64) -> Vec<f64> {
        let mut rng = crate::testing::Lcg::new(seed);
        let mut v = random_input(seed, len, amplitude);
        for (k, x) in v.iter_mut().enumerate() {
            *x += match k % 97 {
                0 => 30.0 * (rng.uniform() - 0.5), // a large step
                1..=3 => 0.0,
                _ => 0.5 * (rng.uniform() - 0.5),
            };
        }
        for k in (50..len).step_by(211) {
            v[k] = v[k - 1]; // a repeated input
        }
        v
    }

    const MODELS: [(f64, f64, f64, f64); 4] = [
        (1.06, 0.2, 0.04, 0.02),
        (1.0, 0.3, 0.02, 0.02), // beta = gamma: h moves linearly against its sign
        (0.8, 0.15, 0.05, -0.03), // gamma < 0
        (2.0, 0.45, 0.3, 0.1),  // wide steps in c |du|
    ];

    #[test]
    fn block_loop_equals_steps_and_peek_bit_for_bit() {
        for &(d, a, b, g) in &MODELS {
            let m = BoucWen::new(d, a, b, g).unwrap();
            let v = rough(64, 5000, 40.0);
            let y = m.simulate(&v).unwrap(); // the dispatched block loop (AVX2 here)
            let mut portable = vec![0.0; v.len()];
            let mut st_block = m.zero_state();
            m.run_body(&mut st_block, &v, &mut portable);
            assert_eq!(portable, y);
            let mut st = m.zero_state();
            for (k, &x) in v.iter().enumerate() {
                assert_eq!(m.peek(&st, x).to_bits(), y[k].to_bits(), "{k}");
                assert_eq!(m.advance(&mut st, x).to_bits(), y[k].to_bits(), "{k}");
            }
            assert_eq!(st, st_block);
        }
    }

    #[test]
    fn compensator_paths_agree_bit_for_bit_and_meet_their_targets() {
        for &(d, a, b, g) in &MODELS {
            let plant = BoucWen::new(d, a, b, g).unwrap();
            let inv = BoucWenInverse::new(plant.clone(), Default::default()).unwrap();
            let comp = crate::Model::BoucWenInverse(inv.clone());
            let mut targets = plant.simulate(&rough(65, 3000, 40.0)).unwrap();
            targets.extend(rough(66, 2000, 30.0)); // targets the plant did not produce
            let block = comp.simulate(&targets).unwrap();
            let mut st = inv.zero_state();
            for (k, &t) in targets.iter().enumerate() {
                assert_eq!(inv.command(&st, t).x.to_bits(), block[k].to_bits(), "{k}");
                assert_eq!(inv.advance(&mut st, t).to_bits(), block[k].to_bits(), "{k}");
            }
            let mut plant_state = plant.zero_state();
            for (&x, &t) in block.iter().zip(&targets) {
                let y = plant.advance(&mut plant_state, x);
                let h = plant_state[0];
                let rounding = 4.0 * f64::EPSILON * (t.abs() + (d * x).abs() + h.abs());
                assert!((y - t).abs() <= rounding, "{y} vs {t}");
            }
            // the compensator's state: the plant's, then the output the next guess takes
            assert_eq!(plant_state[..], st[..2]);
            // (the last target to about one rounding of h)
            let (last, t) = (st[2], targets[targets.len() - 1]);
            assert!((last - t).abs() <= 8.0 * f64::EPSILON * (t.abs() + st[0].abs()));
        }
    }

    #[test]
    fn extreme_parameters_are_refused_naming_the_limit_or_computed_finitely() {
        for (d, a, b, g, needle) in [
            (1e308, 0.35, 0.02, 0.006, "alpha d / (beta + gamma)"),
            (1.0, 0.35, 1e-310, 0.0, "alpha d / (beta + gamma)"),
            (1.0, 0.3, 1.7e308, 1.7e308, "finite"),
            (1e-300, 1e-30, 0.02, 0.0, "underflows"),
        ] {
            let e = BoucWen::new(d, a, b, g).unwrap_err().to_string();
            assert!(e.contains(needle), "{d} {a} {b} {g}: {e}");
        }
        // huge but representable: finite outputs and an exact compensator
        let v = rough(67, 2000, 1e3);
        for &(d, a, b, g) in &[(1e300, 0.35, 0.02, 0.006), (1.0, 0.35, 1e300, 1e299)] {
            let m = BoucWen::new(d, a, b, g).unwrap();
            let y = m.simulate(&v).unwrap();
            assert!(y.iter().all(|y| y.is_finite()));
            let inv = BoucWenInverse::new(m.clone(), Default::default()).unwrap();
            let u = crate::Model::BoucWenInverse(inv).simulate(&y).unwrap();
            let back = m.simulate(&u).unwrap();
            for (a, b) in back.iter().zip(&y) {
                assert!((a - b).abs() <= 1e-12 * b.abs().max(d), "{a} {b}");
            }
        }
    }

    #[test]
    fn targets_a_float_range_apart_are_met() {
        // a jump of 1e300 or more takes h to its bound, where the map is linear: the
        // series, Newton's steps and the generic solver's bracket had all missed (the
        // command for -1e-5 after 1e300 came out as -7e270)
        for &(d, a, b, g) in &MODELS {
            let plant = BoucWen::new(d, a, b, g).unwrap();
            let comp = crate::Model::BoucWenInverse(
                BoucWenInverse::new(plant.clone(), Default::default()).unwrap(),
            );
            // (f64::MAX is reachable where d >= 1)
            let top = if d >= 1.0 { f64::MAX } else { 1e308 };
            let targets = [
                1e300, -1e-5, 3.0, 1e308, 3.0, -1e308, 1e-300, top, -2.5, -top, 7.0,
            ];
            let commands = comp.simulate(&targets).unwrap();
            let mut st = plant.zero_state();
            for (&x, &t) in commands.iter().zip(&targets) {
                let y = plant.advance(&mut st, x);
                let bound = 4.0 * f64::EPSILON * ((d * x).abs() + st[0].abs());
                assert!((y - t).abs() <= bound, "{d} {a} {b} {g}: {y} for {t}");
            }
        }
    }

    #[test]
    fn the_generic_solver_converges_at_extreme_scales() {
        // outputs at 1e-201 (beta = 1e200): the Newton bound's r^2 underflowed to 0 and
        // passed an unconverged step (-3.2e-201 for -2.5e-201); a least slope of 1e276
        // (d = 1e292, alpha at the monotone limit): s^2 overflowed in Halley's step and
        // the solver ran out of steps at an output 4 times short (9.8e291 for 4e292); d
        // = beta = 1e-200: the curvature bound 2 alpha d beta underflowed to 0 (25 % off)
        let near_limit = 0.999_999_999_999_997;
        const BETA: f64 = 1.069_610_290_812_597_5e-112;
        let cases: [(f64, f64, f64, f64, &[f64]); 4] = [
            (1.0, 0.25, 1e200, 0.0, &[2.5e-201, -2.5e-201, 1.25e-201]),
            // a least slope 3e-15 of d: Halley's steps reached the root to rounding, the
            // bound from that slope never said so, and the solver started over
            (
                0.210_509_741_584_457_48,
                near_limit,
                BETA,
                BETA,
                &[1.310_098_639_885_514_6e109],
            ),
            // d beta underflowed in the curvature bound: the map taken for linear
            (1e-200, 0.25, 1e-200, 0.0, &[3.0, -2.0, 5.0]),
            (
                1e292,
                1.0 - f64::EPSILON / 2.0,
                5.457e-6,
                5.457e-6,
                &[0.0, 4e292],
            ),
        ];
        for (d, a, b, g, targets) in cases {
            let plant = BoucWen::new(d, a, b, g).unwrap();
            let comp = crate::Model::BoucWenInverse(
                BoucWenInverse::new(plant.clone(), Default::default()).unwrap(),
            );
            let commands = comp.simulate(targets).unwrap();
            let mut st = plant.zero_state();
            for (&x, &t) in commands.iter().zip(targets) {
                let y = plant.advance(&mut st, x);
                // rounding of the output's terms, and of what an ulp of x changes
                let slope = plant.max_slope();
                let bound = 4.0 * f64::EPSILON * ((d * x).abs() + st[0].abs() + x.abs() * slope);
                assert!(
                    (y - t).abs() <= bound,
                    "{d:e} {a} {b:e} {g:e}: {y:e} for {t:e}"
                );
            }
        }
    }

    #[test]
    fn narrow_loops_cross_zero_where_they_should() {
        // beta + gamma tiny: h' = a all but exactly, so y = (d - a) u
        let m = BoucWen::new(1.0, 0.35, 1e-300, 1e-301).unwrap();
        let v = rough(68, 2000, 50.0);
        for (y, x) in m.simulate(&v).unwrap().iter().zip(&v) {
            assert!((y - 0.65 * x).abs() <= 1e-13 * (1.0 + x.abs()), "{y} {x}");
        }
        // beta - gamma tiny: against h, h' = a + (beta - gamma) |h| differs from beta = gamma's
        // h' = a by a relative 1e-11 at most; a plain logarithm of 1 + (tiny) misplaced the
        // zero crossing by a relative 1e-4 (found by review)
        let (b, g) = (0.02, 0.02 * (1.0 - 2e-12));
        let near = BoucWen::new(1.0, 0.3, b, g).unwrap();
        let equal = BoucWen::new(1.0, 0.3, b, b).unwrap();
        let v = rough(69, 3000, 40.0);
        let (y1, y0) = (near.simulate(&v).unwrap(), equal.simulate(&v).unwrap());
        for (a, c) in y1.iter().zip(&y0) {
            assert!((a - c).abs() <= 1e-9 * (1.0 + c.abs()), "{a} vs {c}");
        }
    }

    #[test]
    fn portable_and_fused_compensator_builds_agree_bit_for_bit() {
        // the portable loop (software fused multiply-adds where the CPU has none) and the
        // build run_inverse picks here, on a noisy command and on targets never produced
        for &(d, a, b, g) in &MODELS {
            let plant = BoucWen::new(d, a, b, g).unwrap();
            let mut targets = plant.simulate(&random_input(71, 4000, 40.0)).unwrap();
            targets.extend(rough(72, 2000, 30.0));
            let tol = Tolerance::default();
            let inv = BoucWenInverse::new(plant.clone(), tol).unwrap();
            let (mut s1, mut s2) = (inv.zero_state(), inv.zero_state());
            let (mut c1, mut c2) = (vec![0.0; targets.len()], vec![0.0; targets.len()]);
            let (mut k, mut own) = (0, 0);
            while k < targets.len() {
                let n1 = plant.inverse_body(&mut s1, &targets[k..], &mut c1[k..], tol);
                let n2 = plant.run_inverse(&mut s2, &targets[k..], &mut c2[k..], tol);
                assert_eq!(n1, n2, "at {k}");
                (k, own) = (k + n1, own + n1);
                if k < targets.len() {
                    // a sample the loop leaves: the generic step, on both
                    c1[k] = inv.advance(&mut s1, targets[k]);
                    c2[k] = inv.advance(&mut s2, targets[k]);
                    k += 1;
                }
            }
            assert!(own > targets.len() * 9 / 10, "{own}");
            for k in 0..targets.len() {
                assert_eq!(c1[k].to_bits(), c2[k].to_bits(), "{k}");
            }
            assert_eq!(s1, s2);
        }
    }

    #[test]
    fn one_sided_step_is_the_plants_bit_for_bit() {
        // the compensator's one-exponential step against the plant's: both signs of h
        // and du, zeros, steps across zero, large steps (the table), beta = gamma
        let mut r = crate::testing::Lcg::new(70);
        for (d, alpha, beta, gamma) in [
            (1.0, 0.35, 0.02, 0.006),
            (0.97, 0.36, 0.021, 0.011),
            (1.0, 0.3, 0.02, 0.02),
            (2.0, 0.1, 0.5, -0.3),
        ] {
            let m = BoucWen::new(d, alpha, beta, gamma).unwrap();
            for k in 0..20_000 {
                let h = (2.0 * r.uniform() - 1.0) * m.t_same * [1.0, 1e-3, 0.0][k % 3];
                let scale = [0.01, 1.0, 100.0, 0.0][k % 4];
                let du = (2.0 * r.uniform() - 1.0) * scale;
                for (h, du) in [(h, du), (-0.0, du), (h, -0.0)] {
                    let plant = m.advance_h(h, du);
                    let one = m.advance_on(h, du, du);
                    assert_eq!(plant.to_bits(), one.to_bits(), "h {h} du {du}");
                }
            }
        }
    }

    #[test]
    fn states_beyond_the_bound_are_refused() {
        let m = BoucWen::new(1.0, 0.3, 0.02, 0.005).unwrap(); // |h| <= 12
        assert!(m.check_state(&[11.99, 3.0]).is_ok());
        let e = m.check_state(&[12.5, 3.0]).unwrap_err().to_string();
        assert!(e.contains("beyond the bound"), "{e}");
        assert!(m.step(&mut [-1e300, 0.0], 1.0).is_err());
    }

    #[test]
    fn inverse_cancels_the_plant() {
        for (d, a, b, g) in [
            (1.06, 0.2, 0.04, 0.02),
            (2.0, 0.6, 0.05, 0.01),
            (0.5, 0.3, 0.1, 0.0),
        ] {
            let plant = BoucWen::new(d, a, b, g).unwrap();
            let inv = BoucWenInverse::new(plant.clone(), Default::default()).unwrap();
            let y_d = random_input(70, 20_000, 40.0);
            let mut s_inv = inv.zero_state();
            let mut s_plant = plant.zero_state();
            for &y in &y_d {
                let u = inv.advance(&mut s_inv, y);
                let out = plant.advance(&mut s_plant, u);
                assert!((out - y).abs() <= 1e-9 * (1.0 + y.abs()), "{out} vs {y}");
            }
        }
    }
}
