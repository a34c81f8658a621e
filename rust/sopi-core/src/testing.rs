//! Deterministic test signals for the unit tests (no external crates).

/// A small linear congruential generator: uniform numbers in [0, 1).
pub struct Lcg(u64);

impl Lcg {
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(6364136223846793005).wrapping_add(1))
    }

    pub fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A piecewise-monotone input with random extrema, plateaus, and a non-zero start.
pub fn random_input(seed: u64, len: usize, amplitude: f64) -> Vec<f64> {
    let mut rng = Lcg::new(seed);
    let mut v = Vec::with_capacity(len);
    let mut x = amplitude * (2.0 * rng.uniform() - 1.0);
    while v.len() < len {
        let target = amplitude * (2.0 * rng.uniform() - 1.0);
        let steps = 1 + (rng.uniform() * 40.0) as usize;
        for k in 1..=steps {
            v.push(x + (target - x) * k as f64 / steps as f64);
        }
        x = target;
        if rng.uniform() < 0.2 {
            v.extend(std::iter::repeat_n(x, 5)); // a plateau
        }
    }
    v.truncate(len);
    v
}

/// Random strictly increasing positive thresholds and positive weights.
pub fn random_model(seed: u64, n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut rng = Lcg::new(seed);
    let mut r = Vec::with_capacity(n);
    let mut acc = 0.0;
    for _ in 0..n {
        acc += 0.05 + rng.uniform();
        r.push(acc);
    }
    let p = (0..n).map(|_| 0.01 + rng.uniform()).collect();
    (r, p)
}

pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// The linear pieces a model reports (`Monotone::segment(s)`) agree with its one-step map
/// from `state`: at x (bit for bit), from both directions, and half way along each piece.
pub fn check_pieces<M: crate::solve::Monotone>(m: &M, state: &[f64], x: f64) {
    for rising in [true, false] {
        let sign = if rising { 1.0 } else { -1.0 };
        let piece = m.segment(state, x, rising).unwrap();
        assert_eq!(piece.y.to_bits(), m.peek(state, x).to_bits());
        let both = m.segments(state, x).unwrap();
        assert_eq!(both[rising as usize], piece);
        assert!(piece.slope >= m.min_slope() && piece.reach >= 0.0);
        let t = if piece.reach.is_finite() {
            0.5 * piece.reach
        } else {
            1.0
        };
        let want = piece.y + sign * piece.slope * t;
        let got = m.peek(state, x + sign * t);
        assert!(
            (got - want).abs() <= 1e-12 * (1.0 + want.abs()),
            "{got} {want}"
        );
    }
}
