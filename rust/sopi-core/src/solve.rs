//! One inverse solver for every model without a closed-form inverse (Bouc-Wen, the
//! rate-dependent PI model, Preisach, KP).
//!
//! From a given state, a hysteresis model's next output is a function g of its next input
//! alone: the one-step map. For the models here g is nondecreasing, so a compensator's
//! command for a desired output is the root of g(x) = target, found from the current
//! state before the plant's state is advanced by that command. The solver brackets the
//! root (at once from a lower bound on the slope, else by a doubling search bounded by
//! the model's saturation), then refines it by the Illinois variant of regula falsi,
//! safeguarded by bisection whenever the bracket does not halve in two steps: superlinear
//! on smooth maps, and still certain on maps that jump (a Preisach model's relays). The
//! iteration count is bounded, and where g jumps over the target the nearer side wins.
//! A plant that gives the map's derivatives (`Monotone::peek_derivatives`, Bouc-Wen) is
//! solved by Halley steps instead (`solve_smooth`), which stop on a proven error bound
//! of the Newton step: usually one evaluation per sample.
//!
//! A plant whose one-step map is piecewise linear with breakpoints computable from the
//! state (`Monotone::segment`: the rate-dependent PI model, KP) is solved by a walk over
//! its pieces: from the last input, on to the end of each piece while the target lies
//! beyond it, then the linear answer on the piece that holds the target, checked by one
//! evaluation (in `advance`, the plant's own step on a kept copy of the state) and handed
//! to the bracketing solver should it miss by more than rounding. Unreachable targets,
//! flat pieces and walks longer than `max_iter` pieces go to that solver too.

use core::mem::MaybeUninit;

use crate::check;
use crate::error::{Error, Result};
use crate::kernel::{max, min};
use crate::model::Hysteresis;
use crate::prelude::*;

/// How closely a numerical compensator meets its target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    /// Stop once |g(x) - target| <= abs (output units); 0 refines to the last bit of x.
    pub abs: f64,
    /// At most this many evaluations of g while refining (the bracket costs more only
    /// where no slope bound is known).
    pub max_iter: u32,
}

impl Default for Tolerance {
    fn default() -> Self {
        Self {
            abs: 0.0,
            max_iter: 100,
        }
    }
}

impl Tolerance {
    /// Whether output `y` at the linear answer `x` (on a piece of slope `slope`) meets
    /// `target`: within the tolerance, or off by no more than a few ulps of the target or
    /// of what a few ulps of x change (rounding).
    #[inline(always)]
    pub fn meets(&self, x: f64, y: f64, target: f64, slope: f64) -> bool {
        let miss = (y - target).abs();
        // scaled term by term: |target| + |x| slope itself overflows near the float range
        let ulp = ROUNDING * f64::EPSILON;
        // `|`, not `||`: which bound holds varies from sample to sample (a branch on it
        // is mispredicted)
        (miss <= self.abs) | (miss <= ulp * target.abs() + ulp * x.abs() * slope)
    }

    /// `meets`, and the miss finite (a command whose output overflows never meets, however
    /// large its bound), for a finite `abs` (as `new` and `Solved::new` ensure), by
    /// `admits`.
    #[inline(always)]
    pub fn meets_finite(&self, x: f64, y: f64, target: f64, slope: f64) -> bool {
        let ulp = ROUNDING * f64::EPSILON;
        self.admits(
            (y - target).abs(),
            ulp * target.abs() + ulp * x.abs() * slope,
        )
    }

    /// Whether `miss` is within the tolerance or within `rounding` (a bound the caller
    /// computes), and finite (for a finite `abs`): one comparison with the larger bound,
    /// capped at the largest float, so that the only branch is on the outcome (the
    /// compiler makes one of each comparison of `(a <= b) | (a <= c)` otherwise, and which
    /// bound holds varies from sample to sample). A NaN `rounding` leaves the tolerance
    /// alone, as in `meets` (MAX first, then the bound); a NaN miss never passes.
    #[inline(always)]
    pub fn admits(&self, miss: f64, rounding: f64) -> bool {
        miss <= max(min(f64::MAX, rounding), self.abs)
    }

    /// A tolerance, checked: abs finite and >= 0, max_iter >= 1.
    pub fn new(abs: f64, max_iter: u32) -> Result<Self> {
        check::finite_scalar("tolerance", abs)?;
        if abs < 0.0 || max_iter == 0 {
            return Err(Error::InvalidParameter {
                what: "tolerance",
                reason: format!(
                    "need an absolute tolerance >= 0 and at least one iteration, got {abs} \
                     and {max_iter}"
                ),
            });
        }
        Ok(Self { abs, max_iter })
    }
}

/// A model whose next output is nondecreasing in its next input, from every state it can
/// reach: the plants that the generic compensator [`Solved`] inverts.
pub trait Monotone: Hysteresis {
    /// The input of the last sample, stored in the state (0 in the zero state).
    fn last_input(&self, state: &[f64]) -> f64;

    /// A lower bound on the slope (g(x) - g(x0)) / (x - x0) of the one-step map over every
    /// state and pair of inputs; 0 when none is known (a relay model without linear term).
    fn min_slope(&self) -> f64 {
        0.0
    }

    /// An upper bound on that slope over every state (infinite when none is known).
    fn max_slope(&self) -> f64 {
        f64::INFINITY
    }

    /// The one-step map g at `x` from `state` with its first and second derivative,
    /// taken on the side of x away from the last input (`rising` picks the side where x
    /// is the last input): lets the solver take Halley steps instead of secants. `None`
    /// (the default) where the model has no cheap derivatives.
    fn peek_derivatives(&self, _state: &[f64], _x: f64, _rising: bool) -> Option<[f64; 3]> {
        None
    }

    /// A bound on |g''| on either side of the last input over every state (a Lipschitz
    /// constant of the slope): with `min_slope` it bounds the error of a Newton step, so
    /// the solver stops without a last evaluation. Infinite when none is known.
    fn max_curvature(&self) -> f64 {
        f64::INFINITY
    }

    /// `max_curvature / min_slope`, the solver's use of the two, computed where each
    /// alone leaves the float range (both of order d for a Bouc-Wen model with d =
    /// 1e-200, whose curvature bound d 2 alpha beta then underflowed to 0 and the solver
    /// took the map for linear).
    fn curvature_per_slope(&self) -> f64 {
        self.max_curvature() / self.min_slope()
    }

    /// Inputs below `lo` or above `hi` change the output only through its linear part
    /// (the relays or kernels saturate): where the doubling search may stop when the slope
    /// bound is 0. `None`: no such levels.
    fn saturation(&self) -> Option<(f64, f64)> {
        None
    }

    /// A typical input scale, for the first step of the doubling search.
    fn input_scale(&self) -> f64 {
        1.0
    }

    /// The bound on |g(command) - target| that the model's own jumps leave for reachable
    /// targets (0 for a continuous one-step map: the solver then meets targets to rounding).
    fn jump_accuracy(&self) -> f64 {
        0.0
    }

    /// An input strictly between `lo` and `hi` where the one-step map may jump (a relay
    /// model's grid levels; best the middle one of several), for the solver to probe;
    /// `None` for a continuous map (the default).
    fn jump_inside(&self, _lo: f64, _hi: f64) -> Option<f64> {
        None
    }

    /// The linear piece of the one-step map from `state` that starts at `x` and runs in
    /// the direction of `rising` (up from x if true, down if false): g(x) (best `peek`'s
    /// value bit for bit), the slope dg/dx just beyond x in that direction, and the
    /// distance from x to the piece's far end (the next breakpoint; infinite if none).
    /// For a map that is piecewise linear with breakpoints computable from the state
    /// (play-based models: each operator moves past its own breakpoint): the solver then
    /// walks from piece to piece and solves the last one linearly, checking the answer
    /// with one evaluation. `None` (the default): no such pieces.
    fn segment(&self, _state: &[f64], _x: f64, _rising: bool) -> Option<Piece> {
        None
    }

    /// Both pieces from `x`, falling then rising, where the model computes them together
    /// for less than two calls of `segment` (the walk's first step, before it knows its
    /// direction). `None` (the default): the walk calls `segment`.
    fn segments(&self, _state: &[f64], _x: f64) -> Option<[Piece; 2]> {
        None
    }

    /// Whether a compensator exists: the one-step map is nondecreasing everywhere. The
    /// error names the reason.
    fn check_monotone(&self) -> Result<()>;

    /// Whether the plant inverts blocks itself ([`Monotone::run_inverse`]); `false` (the
    /// default) leaves every sample to the generic solver without a call.
    const OWN_INVERSE: bool = false;

    /// How many values the plant's own inverse keeps after the plant's state in the
    /// compensator's (0, the default: the compensator's state is the plant's). Bouc-Wen's
    /// keeps the output from which its next command's guess starts before the plant's
    /// step for the last one is done.
    const INVERSE_SLOTS: usize = 0;

    /// The values of those slots that go with the plant state `state`: in the zero state,
    /// and after each sample the generic solver takes (the default has none to set).
    fn inverse_slots(&self, _state: &[f64], _slots: &mut [f64]) {}

    /// The plant's own inverse over a block, for a plant with one faster than the generic
    /// solver: from `state` (the plant's, then its [`Monotone::INVERSE_SLOTS`]), the commands for `targets` into `commands`, the
    /// state advanced by each as `advance` would, for as many samples as it answers to
    /// rounding ([`Tolerance::meets`]) or, for a target no finite command reaches, with the command
    /// of the nearest reachable output. Returns that count, stopping before the first
    /// sample it leaves to the generic solver (the state as after the samples done). Each
    /// command must depend on the state and its target alone, so blocks, streams and
    /// channels agree bit for bit. The default answers none.
    fn run_inverse(
        &self,
        _state: &mut [f64],
        _targets: &[f64],
        _commands: &mut [f64],
        _tol: Tolerance,
    ) -> usize {
        0
    }

    /// The plant's output for the last sample from the state that sample left, `advance`'s
    /// bit for bit: with [`Monotone::run_inverse`], the output a series of compensator and
    /// plant takes without stepping the plant again. The default peeks at the last input,
    /// right for a plant whose state holds no more than its output needs there (Bouc-Wen);
    /// a plant whose step to the same input moves its state (a widened band) says.
    fn output_after(&self, state: &[f64]) -> f64 {
        self.peek(state, self.last_input(state))
    }

    /// [`Solved`]'s step done by the plant itself, where it can share work between the
    /// walk and the plant's own step: the command that the walk over `segments`' and
    /// `segment`'s pieces gives for `target`, bit for bit, with `state` advanced by it and
    /// the plant's output there ([`OwnStep::Done`]), when the walk ends on the target's
    /// piece and that output meets it ([`Tolerance::meets`]); else, with `state` left as
    /// it is, [`OwnStep::Bracket`] where that walk would fail or miss (out of reach, too
    /// many pieces) or [`OwnStep::Generic`] (the default) for the generic walk.
    fn advance_inverse(&self, _state: &mut [f64], _target: f64, _tol: Tolerance) -> OwnStep {
        OwnStep::Generic
    }

    /// Calls `f` with the one-step map from `state` (`peek`'s values, bit for bit), for
    /// the solver's many evaluations from one state: a model whose evaluations share work
    /// (parts that most inputs leave as they are) prepares it once here.
    fn with_one_step<R>(&self, state: &[f64], f: impl FnOnce(&dyn Fn(f64) -> f64) -> R) -> R {
        f(&|x| self.peek(state, x))
    }
}

/// What a plant's own compensator step ([`Monotone::advance_inverse`]) did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OwnStep {
    /// The command and the plant's output there; the state is advanced by the command.
    Done(f64, f64),
    /// Nothing (the state as it was): the walk would fail or miss, so the bracketing
    /// solver's case.
    Bracket,
    /// Nothing (the state as it was): the generic walk's case.
    Generic,
}

/// A linear piece of a one-step map ([`Monotone::segment`]): from x, g(x + t) =
/// y + slope t (rising) or y - slope t (falling) for 0 <= t <= reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Piece {
    /// g at the piece's start.
    pub y: f64,
    /// dg/dx on the piece (>= 0 for a monotone map).
    pub slope: f64,
    /// The piece's length in the input (>= 0, infinite for the last one).
    pub reach: f64,
}

impl Piece {
    pub fn new(y: f64, slope: f64, reach: f64) -> Self {
        Self { y, slope, reach }
    }
}

/// A root found by [`solve`]: the command, its output, and the evaluations it took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Root {
    pub x: f64,
    pub y: f64,
    pub evaluations: u32,
}

/// The input x that brings the nondecreasing map `g` closest to `target`, given g(x0) = y0
/// (the current input and output). `slope`: a lower bound on g's slope (0 if unknown);
/// `saturation`: levels beyond which g is flat when `slope` is 0 (an unreachable target
/// then gets the nearest saturation level, never an unbounded command); `scale`: the
/// first step of a doubling search.
pub fn solve<G: Fn(f64) -> f64>(
    g: G,
    target: f64,
    (x0, y0): (f64, f64),
    slope: f64,
    saturation: Option<(f64, f64)>,
    scale: f64,
    tol: Tolerance,
) -> Root {
    solve_with_jumps(
        g,
        |_, _| None,
        target,
        (x0, y0),
        slope,
        saturation,
        scale,
        tol,
    )
}

/// [`solve`] for a map that may jump only at known inputs: `jumps(lo, hi)` names one of
/// them strictly inside (lo, hi), if any (best the middle one). The refinement probes
/// such a point, and then the float next to it, before any secant step, so a target
/// inside a jump is bracketed by adjacent floats in a few evaluations instead of a
/// bisection down to the last bit.
#[allow(clippy::too_many_arguments)]
pub fn solve_with_jumps<G: Fn(f64) -> f64, J: Fn(f64, f64) -> Option<f64>>(
    g: G,
    jumps: J,
    target: f64,
    (x0, y0): (f64, f64),
    slope: f64,
    saturation: Option<(f64, f64)>,
    scale: f64,
    tol: Tolerance,
) -> Root {
    let mut evaluations = 0u32;
    let mut eval = |x: f64| {
        evaluations += 1;
        g(x)
    };
    if (target - y0).abs() <= tol.abs {
        return Root {
            x: x0,
            y: y0,
            evaluations: 0,
        };
    }
    let up = target > y0;
    // Work in mirrored coordinates for a falling target, so the bracket search is one
    // loop: u = sign (x - x0) >= 0, and G(u) = sign (g - target) rises to >= 0.
    let sign = if up { 1.0 } else { -1.0 };
    let residual = |y: f64| sign * (y - target);
    let scale = if scale.is_finite() && scale > 0.0 {
        scale
    } else {
        1.0
    };
    // Bracket: a (x, residual < 0) and b (x, residual >= 0).
    let (mut a, mut ra) = (x0, residual(y0));
    let mut b;
    let mut rb;
    // The first probe: the nearer of the point that the slope bound guarantees and the
    // saturation level (beyond which only the linear part moves the output), so a tiny
    // slope bound never sends the command far past where the plant saturates.
    let has_slope = slope > 0.0 && slope.is_finite();
    let by_slope = has_slope.then(|| ((target - y0) / slope).abs());
    let to_edge = saturation
        .map(|(lo, hi)| sign * ((if up { hi } else { lo }) - x0))
        .filter(|d| *d > 0.0);
    let mut step = match (by_slope, to_edge) {
        (Some(s), Some(e)) => s.min(e),
        (Some(s), None) => s,
        (None, Some(e)) => e,
        (None, None) => scale,
    };
    if !(step.is_finite() && step > 0.0) {
        // a distance beyond the float range (a target 1e308 from the output) still has its
        // command within it: probe the farthest float (below)
        step = if by_slope == Some(f64::INFINITY) {
            f64::INFINITY
        } else {
            scale
        };
    }
    let mut tries = 0;
    loop {
        b = x0 + sign * step;
        if !b.is_finite() {
            let far = sign * f64::MAX;
            if a == far {
                // No finite input reaches the target: the farthest finite one tried.
                return Root {
                    x: a,
                    y: g(a),
                    evaluations,
                };
            }
            b = far;
        }
        let yb = eval(b);
        rb = residual(yb);
        if rb >= 0.0 {
            break;
        }
        let flat_beyond =
            !has_slope && saturation.is_some_and(|(lo, hi)| if up { b >= hi } else { b <= lo });
        tries += 1;
        if flat_beyond {
            // Out of reach: the plant saturates. The command of the nearest reachable
            // output is the saturation level itself (where it does as well as b) or, from
            // beyond the level already, the last input: never a step on from it, which a
            // sustained target would repeat every sample (a command growing without bound).
            let edge = saturation.map_or(b, |(lo, hi)| if up { hi } else { lo });
            if sign * (x0 - edge) >= 0.0 && residual(y0) >= rb {
                return Root {
                    x: x0,
                    y: y0,
                    evaluations,
                };
            }
            let at_edge = eval(edge);
            let (x, y) = if sign * (x0 - edge) < 0.0 && residual(at_edge) >= rb {
                (edge, at_edge)
            } else {
                (b, yb)
            };
            return Root { x, y, evaluations };
        }
        if tries >= 64 {
            // the search gave up: the farthest command tried
            return Root {
                x: b,
                y: yb,
                evaluations,
            };
        }
        a = b;
        ra = rb;
        // From b the slope bound says how much farther the target lies at most; without
        // one (or when rounding leaves that step no progress) the step doubles.
        let further = if has_slope { -rb / slope } else { 0.0 };
        step = if further > step * 1e-9 && further.is_finite() {
            step + further
        } else if further == f64::INFINITY {
            f64::INFINITY // beyond the float range: the farthest float next
        } else {
            2.0 * step
        };
    }
    if rb == 0.0 {
        return Root {
            x: b,
            y: target,
            evaluations,
        };
    }
    // Refine: Illinois regula falsi with a bisection safeguard.
    // half widths and midpoints by halves first: the same bits as 0.5 (b - a) for any
    // bracket of normal floats that fits the float range, and finite for one that does
    // not (-MAX, MAX)
    let half = |a: f64, b: f64| (0.5 * b - 0.5 * a).abs();
    let mut side = 0i8; // which end was kept last: -1 a, +1 b
    let mut width = half(a, b);
    let mut iter = 0;
    let mut jumped: Option<f64> = None; // the jump point probed last
    while iter < tol.max_iter {
        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
        let mid = lo + (0.5 * hi - 0.5 * lo);
        if !(lo < mid && mid < hi) {
            break; // adjacent floats
        }
        if ra.abs().min(rb.abs()) <= tol.abs {
            break;
        }
        // secant point, unless the bracket has not halved in the last two steps
        let mut x = a - ra * (b - a) / (rb - ra);
        if iter % 2 == 1 && half(a, b) > 0.5 * width {
            x = mid;
        }
        if iter % 2 == 1 {
            width = half(a, b);
        }
        // A secant point at (or next to) an end, as when one residual is already tiny:
        // probe a few ulps inside from the better end instead, which either brackets the
        // root that tightly or moves that end.
        let delta = 4.0 * f64::EPSILON * lo.abs().max(hi.abs()).max(f64::MIN_POSITIVE);
        if !(x > lo + delta && x < hi - delta) {
            let (near, far) = if ra.abs() < rb.abs() { (a, b) } else { (b, a) };
            x = near + (far - near).signum() * delta;
            if !(x > lo && x < hi) {
                x = mid;
            }
        }
        // Where the map jumps at known points, split the bracket at one inside it first
        // (a secant is exact only on a continuous piece); once such a point is an end,
        // probe the float next to it inside the bracket, which closes a target in the
        // jump.
        if let Some(j) = jumped.take() {
            let next = next_float(j, j == lo);
            if (j == lo || j == hi) && lo < next && next < hi {
                x = next;
            }
        } else if let Some(j) = jumps(lo, hi).filter(|&j| lo < j && j < hi) {
            x = j;
            jumped = Some(j);
        }
        let r = residual(eval(x));
        iter += 1;
        if r == 0.0 {
            return Root {
                x,
                y: target,
                evaluations,
            };
        }
        if r < 0.0 {
            a = x;
            ra = r;
            if side == -1 {
                rb *= 0.5; // Illinois: the stale end's weight halves
            }
            side = -1;
        } else {
            b = x;
            rb = r;
            if side == 1 {
                ra *= 0.5;
            }
            side = 1;
        }
    }
    // The scaled residuals of Illinois are not the outputs: evaluate the two ends again.
    let (ya, yb) = (eval(a), eval(b));
    if (ya - target).abs() <= (yb - target).abs() {
        Root {
            x: a,
            y: ya,
            evaluations,
        }
    } else {
        Root {
            x: b,
            y: yb,
            evaluations,
        }
    }
}

/// A root at a jump point j of the map (within a few ulps: a target inside the jump)
/// moved to j +- JUMP_MARGIN * max(scale, |j|) on its own side, if the output there
/// misses the target by no more than the root's output or the compensator's stated
/// `accuracy`. At j itself the plant's switches sit on the edge: a command that goes
/// through an offset and back (a fit's command path, x0 + x - x0) can round to the other
/// side and cost the whole jump. The margin is far above such rounding and, on a usual
/// grid, far below its spacing; where another jump lies within it (levels closer than
/// the margin, neighbouring floats among them) the root stays where it is.
///
/// Between its jumps the map is linear with slope `slope` (the Preisach staircase plus q
/// v), so the output on the root's side is the root's plus slope times the move, without
/// another evaluation. A root at j itself belongs to the side whose output it has: for
/// relays that switch on reaching their level (`relays`: Some(rising), the input moving
/// up to j or down to it) the side beyond j, else the one `g` tells (above first).
pub(crate) fn off_the_jump<G: Fn(f64) -> f64, J: Fn(f64, f64) -> Option<f64>>(
    g: G,
    jumps: J,
    root: Root,
    (target, accuracy): (f64, f64),
    (scale, slope): (f64, f64),
    relays: Option<bool>,
) -> Root {
    let x = root.x;
    if !(x.is_finite() && scale.is_finite() && scale > 0.0) {
        return root;
    }
    let near = 8.0 * f64::EPSILON * x.abs().max(scale);
    let Some(j) = jumps(x - near, x + near) else {
        return root;
    };
    // relative to the jump's own level where that is the larger: the move must stay far
    // above the rounding of the command there (a grid 0.002 wide at 1000 would move by
    // less than an ulp, onto the jump)
    let margin = JUMP_MARGIN * scale.max(j.abs());
    let allowed = (root.y - target).abs().max(accuracy);
    let known = x != j || relays.is_some();
    let sides: &[f64] = if x > j || (x == j && relays == Some(true)) {
        &[1.0]
    } else if x < j || relays == Some(false) {
        &[-1.0]
    } else {
        &[1.0, -1.0]
    };
    let mut evaluations = root.evaluations;
    for &side in sides {
        let moved = j + side * margin;
        // no other jump between (levels closer than the margin: the root stays), and
        // strictly on the root's side of j: the move stays on the piece the root found
        if !(moved.is_finite() && (moved - j) * side > 0.0)
            || jumps(moved.min(j), moved.max(j)).is_some()
        {
            continue;
        }
        let y = if known {
            root.y + slope * (moved - x)
        } else {
            evaluations += 1;
            g(moved)
        };
        if y.is_finite() && (y - target).abs() <= allowed {
            return Root {
                x: moved,
                y,
                evaluations,
            };
        }
    }
    Root {
        evaluations,
        ..root
    }
}

/// How far [`off_the_jump`] moves a command from a jump point, relative to the input's
/// scale (or to the jump's level where that is larger): 2^-36 (about 1.5e-11), some
/// seventy times the rounding of an offset a thousand times the input's scale added and
/// taken off, and far below a usual grid's spacing.
pub(crate) const JUMP_MARGIN: f64 = 1.0 / (1u64 << 36) as f64;

/// The float next to the finite `x`, above it if `up`, else below.
pub(crate) fn next_float(x: f64, up: bool) -> f64 {
    if x == 0.0 {
        let tiny = f64::from_bits(1);
        return if up { tiny } else { -tiny };
    }
    let bits = x.to_bits();
    f64::from_bits(if (x > 0.0) == up { bits + 1 } else { bits - 1 })
}

/// The root of g(x) = target for a nondecreasing map with derivatives: `g3(x)` gives
/// [g, g', g''] and `at_x0` is g3 at x0 (the current input). Halley steps from x0, kept
/// inside the bracket that the evaluations build (bisection where a step leaves it); it
/// stops once the Newton step's error bound M r^2 / (2 m^2 g') (m the least slope, M the
/// bound on |g''|, given as M / m, r = g - target) is below the last bit of x, so a
/// smooth map needs no evaluation at the root itself, whose output is then given as the
/// target. Falls back to the secant solver [`solve`] when the derivatives fail (not
/// finite, slope <= 0).
pub fn solve_smooth<G: Fn(f64) -> [f64; 3]>(
    g3: G,
    target: f64,
    (x0, at_x0): (f64, [f64; 3]),
    (m, curvature_per_m): (f64, f64),
    tol: Tolerance,
) -> Root {
    let [y0, ..] = at_x0;
    if (target - y0).abs() <= tol.abs {
        return Root {
            x: x0,
            y: y0,
            evaluations: 0,
        };
    }
    let fallback = |evaluations: u32| {
        let mut root = solve(|x| g3(x)[0], target, (x0, y0), m, None, 1.0, tol);
        root.evaluations += evaluations;
        root
    };
    // a: the largest x known below the root, b: the smallest known above it
    let (mut a, mut b) = if y0 < target {
        (x0, f64::INFINITY)
    } else {
        (f64::NEG_INFINITY, x0)
    };
    let (mut x, [mut y, mut s, mut c]) = (x0, at_x0);
    let mut evaluations = 0u32;
    // divisions are slow: 1 / m once, 1 / s once a step (for the bound, Newton and Halley)
    let (half_m_over_m, inv_m) = (0.5 * curvature_per_m, 1.0 / m);
    loop {
        if !(y.is_finite() && s.is_finite() && s > 0.0 && c.is_finite()) {
            return fallback(evaluations);
        }
        let r = y - target;
        let inv_s = 1.0 / s;
        let newton = x - r * inv_s;
        let inside = |t: f64| t > a && t < b;
        // |root - newton| <= M r^2 / (2 m^2 s): g' >= m between x and the root. As
        // (M / 2m) (|r| / m) (|r| / s), each factor near the scale of x or of the map:
        // r^2 underflowed to 0 for |r| < 1e-162 (outputs of a model at the scale 1e-201)
        // and m^2 overflowed for m > 1e154 (a least slope of 1e276), and either way the
        // bound passed a step that had not converged.
        let bound = (half_m_over_m * (r.abs() * inv_m)) * (r.abs() * inv_s);
        if bound <= f64::EPSILON * newton.abs() && inside(newton) {
            return Root {
                x: newton,
                y: target,
                evaluations,
            };
        }
        if newton == x {
            // Newton's step is below half an ulp of x: x is the root to rounding, where
            // the bound (from the least slope, which can be 1e-14 of this one) is far
            // too loose to say so; going on, the bracket's open end took the solver to
            // its fallback, which started over and ran out of steps
            return Root { x, y, evaluations };
        }
        if evaluations >= tol.max_iter {
            break;
        }
        // Halley, x - (r / s) / (1 - (r / s) (c / s) / 2): in ratios to s, not as
        // 2 r s / (2 s^2 - r c), whose s^2 overflowed for s > 1e154 (then the step was
        // NaN and Newton's overshoot took the solver to where the output overflows)
        let step = r * inv_s;
        let denom = 1.0 - 0.5 * step * (c * inv_s);
        let mut next = if denom > 0.0 {
            x - step / denom
        } else {
            newton
        };
        if !inside(next) {
            next = if inside(newton) {
                newton
            } else if a.is_finite() && b.is_finite() {
                a + 0.5 * (b - a)
            } else {
                return fallback(evaluations);
            };
        }
        if !inside(next) {
            break; // a and b are adjacent floats
        }
        x = next;
        [y, s, c] = g3(x);
        evaluations += 1;
        let r = y - target;
        if r == 0.0 || r.abs() <= tol.abs {
            return Root { x, y, evaluations };
        }
        if r < 0.0 {
            a = x;
        } else {
            b = x;
        }
    }
    Root { x, y, evaluations }
}

/// The numerical compensator of a monotone plant: desired output in, plant input out.
/// Its state is the plant's, as the commands drive it, so a compensator and its plant
/// in series stay in step exactly; then, for a plant whose own inverse keeps some
/// ([`Monotone::INVERSE_SLOTS`]), that inverse's values.
#[derive(Debug, Clone, PartialEq)]
pub struct Solved<M> {
    plant: M,
    tol: Tolerance,
}

impl<M: Monotone> Solved<M> {
    /// The compensator of `plant`; `NotInvertible` when the plant is not monotone, and
    /// `InvalidParameter` for a tolerance that `Tolerance::new` refuses (its fields are
    /// public: a literal can hold a NaN or a negative `abs`, or no iteration).
    pub fn new(plant: M, tol: Tolerance) -> Result<Self> {
        plant.check_monotone()?;
        Tolerance::new(tol.abs, tol.max_iter)?;
        Ok(Self { plant, tol })
    }

    pub fn plant(&self) -> &M {
        &self.plant
    }

    pub fn tolerance(&self) -> Tolerance {
        self.tol
    }

    /// The stated accuracy: |plant(command) - target| for reachable targets is at most
    /// this, plus rounding (the tolerance, or the plant's jumps if larger).
    pub fn accuracy(&self) -> f64 {
        self.tol.abs.max(self.plant.jump_accuracy())
    }

    /// The command for `target` from `state` (the compensator's), without changing it.
    /// A plant with linear pieces ([`Monotone::segment`]) is solved by walking them and
    /// checking the linear answer with one evaluation; where that answer misses by more
    /// than rounding, or the plant has no pieces, by [`Solved::command_bracketed`].
    #[inline]
    pub fn command(&self, state: &[f64], target: f64) -> Root {
        if M::OWN_INVERSE {
            // the plant's own inverse on a copy of the state (on the stack when small)
            let mut x = [0.0];
            let mut small = [0.0; KEEP];
            let mut large = Vec::new();
            let copy = if state.len() <= KEEP {
                &mut small[..state.len()]
            } else {
                large.extend_from_slice(state);
                &mut large[..]
            };
            copy.copy_from_slice(state);
            if self.plant.run_inverse(copy, &[target], &mut x, self.tol) == 1 {
                return Root {
                    x: x[0],
                    y: self.plant.peek(self.of_plant(state), x[0]),
                    evaluations: 1,
                };
            }
        }
        let state = self.of_plant(state);
        match self.walk(state, target) {
            Walk::Done(root) => return root,
            Walk::Linear { x, slope, steps } => {
                let y = self.plant.peek(state, x);
                if self.meets(x, y, target, slope) {
                    return Root {
                        x,
                        y,
                        evaluations: steps + 1,
                    };
                }
            }
            Walk::Unsupported | Walk::Failed => {}
        }
        self.command_bracketed(state, target)
    }

    /// One step of the compensator: the command for `target`, with `state` advanced by
    /// it, and the plant's output there (what the plant itself gives for that command
    /// from the state before, bit for bit, as a series of compensator and plant uses).
    /// The linear answer of the walk is checked by advancing the plant with it (the
    /// output is `peek`'s), on a copy of the state kept to return to should it miss: the
    /// check costs no evaluation of its own. A plant may take the whole step itself
    /// ([`Monotone::advance_inverse`]).
    #[inline]
    pub fn advance_with_output(&self, state: &mut [f64], target: f64) -> (f64, f64) {
        if M::OWN_INVERSE {
            let mut x = [0.0];
            if self.plant.run_inverse(state, &[target], &mut x, self.tol) == 1 {
                return (x[0], self.plant.output_after(self.of_plant(state)));
            }
        }
        self.advance_generic(state, target)
    }

    /// The plant's part of a compensator state.
    #[inline(always)]
    pub fn of_plant<'a>(&self, state: &'a [f64]) -> &'a [f64] {
        &state[..state.len() - M::INVERSE_SLOTS]
    }

    /// The generic step on the plant's part of `state`, then the own inverse's slots for
    /// the state it leaves.
    #[inline]
    fn advance_generic(&self, state: &mut [f64], target: f64) -> (f64, f64) {
        let n = state.len() - M::INVERSE_SLOTS;
        let (plant, slots) = state.split_at_mut(n);
        let answer = self.advance_plant(plant, target);
        if M::INVERSE_SLOTS > 0 {
            self.plant.inverse_slots(plant, slots);
        }
        answer
    }

    /// The generic step with the plant's output: the plant's own step
    /// ([`Monotone::advance_inverse`]) where it takes it, else the walk over linear pieces,
    /// its linear answer checked by advancing the plant with it, else the bracketing or
    /// Halley solver.
    #[inline]
    fn advance_plant(&self, state: &mut [f64], target: f64) -> (f64, f64) {
        if target.is_nan() {
            // a NaN target (from an earlier stage of a series) has no command: it must
            // reach the output, not become whatever the search stops at
            return (f64::NAN, f64::NAN);
        }
        let walk = match self.plant.advance_inverse(state, target, self.tol) {
            OwnStep::Done(x, y) => return (x, y),
            OwnStep::Bracket => Walk::Failed,
            OwnStep::Generic => self.walk(state, target),
        };
        match walk {
            Walk::Done(root) => {
                let out = self.plant.advance(state, root.x);
                return (root.x, out);
            }
            Walk::Linear { x, slope, .. } => {
                let n = state.len();
                if n <= KEEP {
                    // (not zeroed: a memset per sample would cost more than the copy)
                    let mut kept = [MaybeUninit::<f64>::uninit(); KEEP];
                    for (k, &s) in kept.iter_mut().zip(state.iter()) {
                        k.write(s);
                    }
                    let out = self.plant.advance(state, x);
                    if self.meets(x, out, target, slope) {
                        return (x, out);
                    }
                    for (s, k) in state.iter_mut().zip(&kept) {
                        // SAFETY: the first n slots were written just above
                        *s = unsafe { k.assume_init() };
                    }
                } else if self.meets(x, self.plant.peek(state, x), target, slope) {
                    let out = self.plant.advance(state, x);
                    return (x, out);
                }
            }
            Walk::Unsupported | Walk::Failed => {}
        }
        let x = self.command_bracketed(state, target).x;
        let out = self.plant.advance(state, x);
        (x, out)
    }

    /// The command without the walk over linear pieces: Halley steps for a plant with
    /// derivatives, else the bracket and regula falsi of [`solve_with_jumps`]. `state` is
    /// the plant's.
    pub fn command_bracketed(&self, state: &[f64], target: f64) -> Root {
        let p = &self.plant;
        let x0 = p.last_input(state);
        if let Some(above) = p.peek_derivatives(state, x0, true) {
            let rising = target > above[0];
            let at_x0 = match rising {
                true => above,
                false => p.peek_derivatives(state, x0, false).unwrap_or(above),
            };
            return solve_smooth(
                |x| {
                    p.peek_derivatives(state, x, rising)
                        .unwrap_or([f64::NAN; 3])
                },
                target,
                (x0, at_x0),
                (p.min_slope(), p.curvature_per_slope()),
                self.tol,
            );
        }
        p.with_one_step(state, |g| {
            let jumps = |lo, hi| p.jump_inside(lo, hi);
            let root = solve_with_jumps(
                g,
                jumps,
                target,
                (x0, g(x0)),
                p.min_slope(),
                p.saturation(),
                p.input_scale(),
                self.tol,
            );
            let (accuracy, slope) = (self.accuracy(), p.min_slope());
            // the staircase's relays switch on reaching their level (a rising input at a
            // level holds what it holds above it); a root at the last input: ask g
            let relays = (root.x != x0).then_some(root.x > x0);
            let scales = (p.input_scale(), slope);
            off_the_jump(g, jumps, root, (target, accuracy), scales, relays)
        })
    }

    #[inline(always)]
    fn meets(&self, x: f64, y: f64, target: f64, slope: f64) -> bool {
        self.tol.meets(x, y, target, slope)
    }

    /// The walk over the plant's linear pieces from its last input toward `target`: from
    /// piece to piece while the target lies beyond the current one, then the linear
    /// answer on the piece that holds it (at most `max_iter` pieces).
    #[inline(always)]
    fn walk(&self, state: &[f64], target: f64) -> Walk {
        let p = &self.plant;
        let x0 = p.last_input(state);
        let pair = p.segments(state, x0);
        let Some(up) = pair
            .map(|[_, up]| up)
            .or_else(|| p.segment(state, x0, true))
        else {
            return Walk::Unsupported;
        };
        if (target - up.y).abs() <= self.tol.abs {
            return Walk::Done(Root {
                x: x0,
                y: up.y,
                evaluations: 0,
            });
        }
        if !target.is_finite() {
            return Walk::Failed;
        }
        let rising = target > up.y;
        let mut piece = if rising {
            up
        } else if let Some([down, _]) = pair {
            down
        } else {
            match p.segment(state, x0, false) {
                Some(piece) => piece,
                None => return Walk::Failed,
            }
        };
        let sign = if rising { 1.0 } else { -1.0 };
        let (mut x, mut steps) = (x0, 0u32);
        loop {
            if !(piece.slope >= 0.0 && piece.slope.is_finite() && piece.reach >= 0.0) {
                return Walk::Failed;
            }
            if piece.slope > 0.0 {
                let dx = (target - piece.y) / piece.slope;
                if sign * dx <= piece.reach {
                    let x = x + dx;
                    if !x.is_finite() {
                        return Walk::Failed;
                    }
                    return Walk::Linear {
                        x,
                        slope: piece.slope,
                        steps,
                    };
                }
            } else if sign * (target - piece.y) <= 0.0 {
                return Walk::Linear {
                    x,
                    slope: 0.0,
                    steps,
                };
            }
            if !piece.reach.is_finite() || steps >= self.tol.max_iter {
                return Walk::Failed; // out of reach (saturation), or too many pieces
            }
            let mut next = x + sign * piece.reach;
            if next == x {
                next = next_float(x, rising);
            }
            if !next.is_finite() {
                return Walk::Failed;
            }
            x = next;
            steps += 1;
            piece = match p.segment(state, x, rising) {
                Some(piece) => piece,
                None => return Walk::Failed,
            };
        }
    }
}

/// A linear answer may miss its target by this many ulps (of the target, or of the
/// command times the slope).
const ROUNDING: f64 = 4.0;

/// States up to this length are kept on the stack while a linear answer is checked.
const KEEP: usize = 32;

/// The states the walk over linear pieces ends in.
enum Walk {
    /// The plant has no pieces.
    Unsupported,
    /// The target is met at the last input.
    Done(Root),
    /// The linear answer on the piece that holds the target, after `steps` pieces.
    Linear { x: f64, slope: f64, steps: u32 },
    /// Out of reach, too many pieces, or a piece not usable: the bracketing solver's case.
    Failed,
}

impl<M: Monotone> Hysteresis for Solved<M> {
    fn state_len(&self) -> usize {
        self.plant.state_len() + M::INVERSE_SLOTS
    }

    /// The plant's state, then slots that are not NaN (any other values are a state,
    /// infinite ones too: they steer the own inverse's first guess only, which its check
    /// against the plant's state then sends to the mend or the generic solver).
    fn check_state(&self, state: &[f64]) -> Result<()> {
        check::length("compensator state", self.state_len(), state.len())?;
        let n = state.len() - M::INVERSE_SLOTS;
        self.plant.check_state(&state[..n])?;
        match state[n..].iter().position(|x| x.is_nan()) {
            None => Ok(()),
            Some(i) => Err(Error::InvalidParameter {
                what: "compensator state",
                reason: format!(
                    "element {} is NaN: the values after the plant's state may be any \
                     number, infinite too, but not NaN",
                    n + i
                ),
            }),
        }
    }

    fn zero_state(&self) -> Vec<f64> {
        let mut state = self.plant.zero_state();
        let n = state.len();
        state.resize(n + M::INVERSE_SLOTS, 0.0);
        let (plant, slots) = state.split_at_mut(n);
        self.plant.inverse_slots(plant, slots);
        state
    }

    /// The plant's own inverse where it has one ([`Monotone::run_inverse`]), else (or
    /// where it leaves the sample) the generic step.
    #[inline]
    fn advance(&self, state: &mut [f64], y: f64) -> f64 {
        if M::OWN_INVERSE {
            let mut x = [0.0];
            if self.plant.run_inverse(state, &[y], &mut x, self.tol) == 1 {
                return x[0];
            }
        }
        self.advance_generic(state, y).0
    }

    /// Blocks through the plant's own inverse, each sample it leaves by the generic step.
    fn run(&self, state: &mut [f64], y: &[f64], out: &mut [f64]) {
        let mut k = 0;
        while k < y.len() {
            if M::OWN_INVERSE {
                k += self
                    .plant
                    .run_inverse(state, &y[k..], &mut out[k..], self.tol);
                if k == y.len() {
                    break;
                }
            }
            out[k] = self.advance_generic(state, y[k]).0;
            k += 1;
        }
    }

    fn peek(&self, state: &[f64], y: f64) -> f64 {
        if y.is_nan() {
            return f64::NAN;
        }
        self.command(state, y).x
    }

    fn sync_state(&self, state: &mut [f64]) {
        let n = state.len() - M::INVERSE_SLOTS;
        self.plant.sync_state(&mut state[..n])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tol() -> Tolerance {
        Tolerance::default()
    }

    #[test]
    fn compensators_refuse_a_tolerance_that_new_refuses() {
        let plant = crate::rate::RatePlay::new(vec![0.0, 1.0], vec![0.5, 0.5], 1.0, 0.0, 1e3);
        let plant = plant.unwrap();
        for (abs, max_iter) in [
            (f64::NAN, 100),
            (f64::INFINITY, 100),
            (-1e-9, 100),
            (0.0, 0),
        ] {
            let bad = Tolerance { abs, max_iter };
            let err = Solved::new(plant.clone(), bad).unwrap_err();
            assert!(
                err.to_string().contains("tolerance"),
                "{abs} {max_iter}: {err}"
            );
        }
        assert!(Solved::new(plant, Tolerance::new(1e-9, 1).unwrap()).is_ok());
    }

    #[test]
    fn meets_finite_is_meets_with_a_finite_miss() {
        let specials = [0.0, -0.0, 1e-300, 1.0, -3.5, 1e300, f64::MAX, f64::INFINITY];
        let mut values: Vec<f64> = specials.iter().flat_map(|&x| [x, -x]).collect();
        values.extend([f64::NAN, 1.0 + f64::EPSILON, 1.0 - 1e-15, 2e-12]);
        for tol in [Tolerance::default(), Tolerance::new(0.0, 8).unwrap()] {
            for &x in &values {
                for &y in &values {
                    for &target in &values {
                        for slope in [0.5, 1.0, 1e300, f64::INFINITY] {
                            let miss = (y - target).abs();
                            assert_eq!(
                                tol.meets_finite(x, y, target, slope),
                                tol.meets(x, y, target, slope) && miss < f64::INFINITY,
                                "{x} {y} {target} {slope}"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn smooth_map_to_the_last_bit() {
        let g = |x: f64| x * x * x + x;
        for target in [-50.0, -1.0, 0.3, 2.0, 1e3] {
            let r = solve(g, target, (0.0, 0.0), 1.0, None, 1.0, tol());
            assert!((g(r.x) - target).abs() <= 4.0 * f64::EPSILON * target.abs().max(1.0));
            assert!(r.evaluations < 60, "{} evaluations", r.evaluations);
        }
    }

    #[test]
    fn smooth_solver_to_the_last_bit_and_its_fallback() {
        let eps = f64::EPSILON;
        let cubic = |x: f64| [x * x * x + x, 3.0 * x * x + 1.0, 6.0 * x];
        for target in [-50.0, -1.0, 0.3, 2.0, 1e3] {
            let r = solve_smooth(
                cubic,
                target,
                (0.0, cubic(0.0)),
                (1.0, f64::INFINITY),
                tol(),
            );
            let err = (cubic(r.x)[0] - target).abs();
            assert!(err <= 8.0 * eps * target.abs().max(1.0), "{target}: {err}");
            assert!(r.evaluations < 30, "{}", r.evaluations);
        }
        // |g''| <= 0.02: stops on the Newton bound after few evaluations
        let soft = |x: f64| {
            [
                x + 0.01 * x * x.abs(),
                1.0 + 0.02 * x.abs(),
                0.02 * x.signum(),
            ]
        };
        let mut x0 = 0.0;
        for k in 0..200 {
            let target = 3.0 * (k as f64 * 0.37).sin();
            let r = solve_smooth(soft, target, (x0, soft(x0)), (1.0, 0.02), tol());
            assert!((soft(r.x)[0] - target).abs() <= 4.0 * eps * target.abs().max(1.0));
            assert!(r.evaluations <= 4, "{}", r.evaluations);
            x0 = r.x;
        }
        // derivatives that fail hand over to the secant solver
        let broken = |x: f64| [2.0 * x, f64::NAN, 0.0];
        let r = solve_smooth(broken, 5.0, (0.0, [0.0, 2.0, 0.0]), (2.0, 0.0), tol());
        assert!((r.x - 2.5).abs() <= 4.0 * eps * 2.5, "{}", r.x);
    }

    #[test]
    fn doubling_search_without_slope_bound() {
        let g = |x: f64| (x - 3.0).max(0.0).powi(2);
        let r = solve(g, 400.0, (0.0, 0.0), 0.0, None, 1e-3, tol());
        assert!((r.x - 23.0).abs() < 1e-12, "{}", r.x);
    }

    #[test]
    fn jumps_give_the_nearer_side_and_saturation_stops_the_command() {
        // a staircase of unit steps at the integers, flat beyond +-5
        let g = |x: f64| x.floor().clamp(-5.0, 5.0);
        let r = solve(g, 2.4, (0.5, 0.0), 0.0, Some((-5.0, 5.0)), 1.0, tol());
        assert_eq!(g(r.x), 2.0);
        let r = solve(g, 2.6, (0.5, 0.0), 0.0, Some((-5.0, 5.0)), 1.0, tol());
        assert_eq!(g(r.x), 3.0);
        let r = solve(g, 100.0, (0.5, 0.0), 0.0, Some((-5.0, 5.0)), 1.0, tol());
        assert_eq!(r.x, 5.0);
        let r = solve(g, -100.0, (0.5, 0.0), 0.0, Some((-5.0, 5.0)), 1.0, tol());
        assert_eq!(r.x, -5.0);
    }

    #[test]
    fn a_sustained_unreachable_target_keeps_the_command_at_the_level() {
        // issue 11: each sample from the last command, a target beyond saturation gave
        // that command plus the search's first step (114, 186, 258, ...)
        let g = |x: f64| x.floor().clamp(-5.0, 5.0);
        let sat = Some((-5.0, 5.0));
        for (target, level) in [(100.0, 5.0), (-100.0, -5.0)] {
            let mut x0 = 0.5;
            for _ in 0..1000 {
                let r = solve(g, target, (x0, g(x0)), 0.0, sat, 72.0, tol());
                assert_eq!(r.x, level);
                assert_eq!(r.y, g(level));
                x0 = r.x;
            }
            // from beyond the level already: the last input, which does as well
            let beyond = 3.0 * level;
            let r = solve(g, target, (beyond, g(beyond)), 0.0, sat, 72.0, tol());
            assert_eq!(r.x, beyond);
        }
    }

    /// A staircase of unit steps at the integers, saturating at +-5, and its jumps: the
    /// middle integer strictly inside (lo, hi).
    fn staircase(x: f64) -> f64 {
        x.floor().clamp(-5.0, 5.0)
    }

    fn staircase_jumps(lo: f64, hi: f64) -> Option<f64> {
        let (a, b) = (lo.floor() + 1.0, hi.ceil() - 1.0);
        (a <= b)
            .then(|| ((a + b) / 2.0).floor())
            .filter(|&j| lo < j && j < hi)
    }

    #[test]
    fn known_jumps_close_in_a_few_steps() {
        // targets inside a jump
        let (g, jumps) = (staircase, staircase_jumps);
        for target in [2.4, 2.6, -3.3, 0.5] {
            let sat = Some((-5.0, 5.0));
            let plain = solve(g, target, (0.5, 0.0), 0.0, sat, 1.0, tol());
            let fast = solve_with_jumps(g, jumps, target, (0.5, 0.0), 0.0, sat, 1.0, tol());
            assert_eq!(g(fast.x), g(plain.x), "{target}");
            assert!(fast.evaluations < 12, "{} evaluations", fast.evaluations);
        }
    }

    #[test]
    fn a_root_at_a_jump_moves_off_it_on_its_own_side() {
        // a target inside a jump of the staircase has its root at (or next to) the
        // integer where g jumps; moved off it by the margin, with the same output, so
        // that x0 + x - x0 (an offset's rounding) cannot cross the jump
        let (g, jumps) = (staircase, staircase_jumps);
        let sat = Some((-5.0, 5.0));
        for target in [2.4, 2.6, -3.3, 3.0, -0.5] {
            let root = solve_with_jumps(g, jumps, target, (0.5, 0.0), 0.0, sat, 1.0, tol());
            // (the staircase has no memory: at an integer it holds what it holds above)
            let moved = off_the_jump(g, jumps, root, (target, 0.5), (1.0, 0.0), None);
            assert_eq!(moved.y, root.y, "{target}");
            assert_eq!(g(moved.x), g(root.x), "{target}");
            // the margin relative to the scale (1) or the jump's level, the larger
            let margin = JUMP_MARGIN * moved.x.round().abs().max(1.0);
            assert_eq!(
                (moved.x - moved.x.round()).abs(),
                margin,
                "{target}: {}",
                moved.x
            );
            for x0 in [50.0, -123.25, 1000.0] {
                assert_eq!(g((x0 + moved.x) - x0), moved.y, "{target} via {x0}");
            }
        }
        // a root away from every jump stays where it is
        let g = |x: f64| 0.5 * x;
        let root = solve_with_jumps(g, jumps, 1.3, (0.5, 0.25), 0.5, None, 1.0, tol());
        let kept = off_the_jump(g, jumps, root, (1.3, 0.0), (1.0, 0.5), None);
        assert_eq!(kept.x, root.x);
    }

    #[test]
    fn a_tiny_slope_bound_does_not_send_the_command_past_saturation() {
        // a saturating ramp on [0, 3] plus a linear part of slope 1e-129: the target is
        // reached at x = 2, and the bracket comes from the saturation level, not from
        // (target - y0) / slope = 1e129 (found by hypothesis on a KP model)
        let q = 1e-129;
        let g = |x: f64| x.clamp(0.0, 3.0) * 0.5 + q * x;
        let r = solve(g, 1.0, (0.0, 0.0), q, Some((0.0, 3.0)), 1.0, tol());
        assert!((r.x - 2.0).abs() < 1e-12, "{}", r.x);
    }

    #[test]
    fn tolerance_and_iteration_bound() {
        let g = |x: f64| x.exp();
        let loose = Tolerance::new(1e-3, 100).unwrap();
        let r = solve(g, 5.0, (0.0, 1.0), 1.0, None, 1.0, loose);
        assert!((g(r.x) - 5.0).abs() <= 1e-3);
        let short = Tolerance::new(0.0, 3).unwrap();
        let r = solve(g, 5.0, (0.0, 1.0), 1.0, None, 1.0, short);
        assert!(r.evaluations <= 3 + 1 + 2);
        assert!(Tolerance::new(-1.0, 10).is_err());
        assert!(Tolerance::new(f64::NAN, 10).is_err());
        assert!(Tolerance::new(0.0, 0).is_err());
    }
}
