//! Dense kernels shared by the play and stop models: every operator is advanced on every
//! sample, branch-free, with the weighted sum kept in `LANES` independent accumulators so
//! the compiler can vectorise across operators.
//!
//! The summation order is fixed: operator j adds into lane j % 16, and the 16 lanes are
//! combined as four AVX2 registers of four (see `combine`). So the portable kernels, the
//! AVX2 kernels (`kernel/avx2.rs`, picked at run time) and the per-sample step all give
//! bit-identical results, and no fused multiply-add is used. The wheel stays portable:
//! no `target-cpu=native` at build time.

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2;

/// Whether the AVX2 builds may run here: the CPU is asked at run time with std; without
/// std (no feature detection in core) only a build for AVX2 (`-C target-feature=+avx2`)
/// uses them. Both builds give the same numbers.
#[cfg(target_arch = "x86_64")]
#[inline]
pub(crate) fn avx2() -> bool {
    #[cfg(feature = "std")]
    return std::is_x86_feature_detected!("avx2");
    #[cfg(not(feature = "std"))]
    return cfg!(target_feature = "avx2");
}

/// Whether the CPU fuses multiply-adds in hardware (asked as for `avx2`). Code that
/// calls `mul_add` gives the same numbers either way (it is correctly rounded without the
/// hardware too, only slower); this picks the build that inlines it.
#[cfg(target_arch = "x86_64")]
#[inline]
pub(crate) fn fma() -> bool {
    #[cfg(feature = "std")]
    return std::is_x86_feature_detected!("fma");
    #[cfg(not(feature = "std"))]
    return cfg!(target_feature = "fma");
}

/// Accumulator lanes: four AVX2 registers, enough independent sums to hide the latency
/// of the additions.
pub const LANES: usize = 16;

// For finite inputs (validated before any kernel runs) these equal f64::min/max but
// compile to single min/max instructions without NaN handling.
#[inline(always)]
pub(crate) fn min(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

#[inline(always)]
pub(crate) fn max(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// Advance one play operator (2.2) and return what it contributes to a model: the play
/// output, or for a stop operator E = v - F (2.17) from the new play output. v - F is
/// exact when F lies within a factor two of v (Sterbenz), so E carries only the rounding
/// of F itself, whatever the size of v; it can exceed s by that rounding (the
/// operators' own outputs, `stop_output`, are clamped exactly).
#[inline(always)]
pub(crate) fn op<const STOP: bool>(x: f64, r: f64, z: &mut f64) -> f64 {
    let old = *z;
    let next = max(x - r, min(x + r, old));
    *z = next;
    if STOP {
        x - next
    } else {
        next
    }
}

/// One stop operator's own output E = e_s(v - z) (2.14, 2.15) from the previous play
/// output z, advancing z: bounded by s exactly, and equal to v - F in exact arithmetic.
#[inline(always)]
pub(crate) fn stop_output(x: f64, r: f64, z: &mut f64) -> f64 {
    let old = *z;
    *z = max(x - r, min(x + r, old));
    min(max(x - old, -r), r)
}

/// y = q x + s, a zero as +0.0 on every path: the paths add exact zeros in different
/// places (padding lanes, skipped registers), which only the sign of a zero could show.
#[inline(always)]
pub(crate) fn output(q: f64, x: f64, s: f64) -> f64 {
    (q * x + s) + 0.0
}

/// The canonical reduction: registers first, (a0 + a1) + (a2 + a3) lane-wise, then the
/// four lanes of the result as (t0 + t1) + (t2 + t3).
#[inline(always)]
pub(crate) fn combine(acc: [f64; LANES]) -> f64 {
    let mut t = [0.0; 4];
    for (l, tl) in t.iter_mut().enumerate() {
        *tl = (acc[l] + acc[4 + l]) + (acc[8 + l] + acc[12 + l]);
    }
    (t[0] + t[1]) + (t[2] + t[3])
}

/// One sample through every operator: sum_j w_j op_j in the canonical order.
#[inline(always)]
pub fn sample<const STOP: bool>(r: &[f64], w: &[f64], z: &mut [f64], x: f64) -> f64 {
    let mut acc = [0.0; LANES];
    let full = r.len() / LANES * LANES;
    let (z_head, z_tail) = z.split_at_mut(full);
    for ((zc, rc), wc) in z_head
        .chunks_exact_mut(LANES)
        .zip(r.chunks_exact(LANES))
        .zip(w.chunks_exact(LANES))
    {
        for l in 0..LANES {
            acc[l] += wc[l] * op::<STOP>(x, rc[l], &mut zc[l]);
        }
    }
    for (l, ((zj, &rj), &wj)) in z_tail
        .iter_mut()
        .zip(&r[full..])
        .zip(&w[full..])
        .enumerate()
    {
        acc[l] += wj * op::<STOP>(x, rj, zj);
    }
    combine(acc)
}

/// Up to `LANES` operators in fixed-size arrays, padded with inert ones (threshold
/// f64::MAX never moves, weight 0 adds +0.0).
#[inline(always)]
pub(crate) fn padded(r: &[f64], w: &[f64], z: &[f64]) -> [[f64; LANES]; 3] {
    let n = r.len();
    let (mut rr, mut ww, mut zz) = ([f64::MAX; LANES], [0.0; LANES], [0.0; LANES]);
    rr[..n].copy_from_slice(r);
    ww[..n].copy_from_slice(w);
    zz[..n].copy_from_slice(z);
    [rr, ww, zz]
}

/// Small n: thresholds, weights and state padded to `LANES` (`padded`), one lane each.
#[inline(always)]
fn run_small<const STOP: bool>(
    r: &[f64],
    w: &[f64],
    q: f64,
    z: &mut [f64],
    v: &[f64],
    y: &mut [f64],
) {
    let n = r.len();
    let [rr, ww, mut zz] = padded(r, w, z);
    for (&x, out) in v.iter().zip(y.iter_mut()) {
        let mut acc = [0.0; LANES];
        for j in 0..LANES {
            acc[j] = ww[j] * op::<STOP>(x, rr[j], &mut zz[j]);
        }
        *out = output(q, x, combine(acc));
    }
    z.copy_from_slice(&zz[..n]);
}

#[inline(always)]
fn run_generic<const STOP: bool>(
    r: &[f64],
    w: &[f64],
    q: f64,
    z: &mut [f64],
    v: &[f64],
    y: &mut [f64],
) {
    match r.len() {
        0 => {
            for (&x, out) in v.iter().zip(y.iter_mut()) {
                *out = output(q, x, combine([0.0; LANES]));
            }
        }
        1..=LANES => run_small::<STOP>(r, w, q, z, v, y),
        _ => {
            for (&x, out) in v.iter().zip(y.iter_mut()) {
                *out = output(q, x, sample::<STOP>(r, w, z, x));
            }
        }
    }
}

/// y_k = q v_k + sum_j w_j op_j(v_k) over a block, updating the play state z
/// (`STOP = false`: play model; `true`: stop model). Picks the AVX2 build at run time.
pub fn run<const STOP: bool>(
    r: &[f64],
    w: &[f64],
    q: f64,
    z: &mut [f64],
    v: &[f64],
    y: &mut [f64],
) {
    #[cfg(target_arch = "x86_64")]
    if crate::kernel::avx2() {
        // SAFETY: the CPU supports AVX2, checked just above.
        unsafe { avx2::run::<STOP>(r, w, q, z, v, y) };
        return;
    }
    run_generic::<STOP>(r, w, q, z, v, y)
}

/// The portable build only (for tests and benchmarks against the dispatched one).
pub fn run_portable<const STOP: bool>(
    r: &[f64],
    w: &[f64],
    q: f64,
    z: &mut [f64],
    v: &[f64],
    y: &mut [f64],
) {
    run_generic::<STOP>(r, w, q, z, v, y)
}

/// Each operator's output over a block, row-major into `out` (`v.len()` rows of n).
pub fn operators<const STOP: bool>(r: &[f64], z: &mut [f64], v: &[f64], out: &mut [f64]) {
    let n = r.len();
    if n == 0 {
        return;
    }
    for (&x, row) in v.iter().zip(out.chunks_exact_mut(n)) {
        for ((zj, &rj), o) in z.iter_mut().zip(r).zip(row) {
            *o = if STOP {
                stop_output(x, rj, zj)
            } else {
                op::<false>(x, rj, zj)
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{random_input, random_model};

    /// The plain definition: sequential sum, library min/max.
    fn simple<const STOP: bool>(r: &[f64], w: &[f64], q: f64, v: &[f64]) -> Vec<f64> {
        let mut z = vec![0.0; r.len()];
        v.iter()
            .map(|&x| {
                let mut acc = q * x;
                for j in 0..r.len() {
                    z[j] = (x - r[j]).max((x + r[j]).min(z[j]));
                    let out = if STOP {
                        (x - z[j]).max(-r[j]).min(r[j])
                    } else {
                        z[j]
                    };
                    // (the definition, e_s(v - F) with the new F; the kernels take v - F)
                    acc += w[j] * out;
                }
                acc
            })
            .collect()
    }

    fn check<const STOP: bool>() {
        for n in [0, 1, 3, 4, 5, 10, 16, 17, 40, 131] {
            let (r, mut w) = random_model(n as u64 + 7, n);
            for (j, wj) in w.iter_mut().enumerate() {
                if j % 3 == 0 {
                    *wj = -*wj;
                }
            }
            let v = random_input(n as u64, 3000, 20.0);
            let expected = simple::<STOP>(&r, &w, 0.3, &v);
            let scale: f64 = 1.0 + w.iter().map(|x| x.abs()).sum::<f64>() * 20.0;
            let (mut y1, mut y2, mut y3) = (vec![0.0; v.len()], vec![0.0; v.len()], vec![]);
            let (mut z1, mut z2, mut z3) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            run::<STOP>(&r, &w, 0.3, &mut z1, &v, &mut y1);
            run_portable::<STOP>(&r, &w, 0.3, &mut z2, &v, &mut y2);
            for &x in &v {
                y3.push(output(0.3, x, sample::<STOP>(&r, &w, &mut z3, x)));
            }
            assert_eq!(y1, y2, "n = {n}: dispatched and portable builds differ");
            assert_eq!(y1, y3, "n = {n}: block and per-sample paths differ");
            assert_eq!(z1, z3);
            for (a, b) in y1.iter().zip(&expected) {
                assert!((a - b).abs() <= 1e-13 * scale, "n = {n}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn zero_outputs_have_one_sign_on_every_path() {
        // -0.0 inputs and negative weights make signed zeros; the paths add exact zeros
        // in different places, and the outputs must still be the same bits
        let bits = |y: &[f64]| y.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for n in [0, 1, 4, 5, 16, 17, 40] {
            let r: Vec<f64> = (1..=n).map(|j| j as f64).collect();
            let w = vec![-1.0; n];
            let v = [-0.0, 0.0, -0.0, -0.0, 0.0];
            for q in [1.0, -1.0, 0.0] {
                let (mut y1, mut y2) = (vec![0.0; v.len()], vec![0.0; v.len()]);
                let (mut z1, mut z2, mut z3) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
                run::<false>(&r, &w, q, &mut z1, &v, &mut y1);
                run_portable::<false>(&r, &w, q, &mut z2, &v, &mut y2);
                let y3: Vec<f64> = v
                    .iter()
                    .map(|&x| output(q, x, sample::<false>(&r, &w, &mut z3, x)))
                    .collect();
                assert_eq!(bits(&y1), bits(&y2), "n = {n}, q = {q}");
                assert_eq!(bits(&y1), bits(&y3), "n = {n}, q = {q}");
            }
        }
    }

    #[test]
    fn play_kernels_agree_with_the_definition() {
        check::<false>();
    }

    #[test]
    fn stop_kernels_agree_with_the_definition() {
        check::<true>();
    }
}
