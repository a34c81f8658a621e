//! Timing of the generic compensator on the rate-dependent PI and KP models:
//! `cargo run --release -p sopi-core --example pwl_timing`.

use sopi_core::{
    Hysteresis, Kp, KpInverse, Monotone, RatePlay, RatePlayInverse, Solved, Tolerance,
};
use std::time::Instant;

struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
}

fn wave(len: usize, fs: f64, rng: &mut Rng) -> Vec<f64> {
    let tau = 2.0 * std::f64::consts::PI;
    (0..len)
        .map(|k| {
            let t = k as f64 / fs;
            25.0 * (tau * 3.0 * t).sin() + 10.0 * (tau * 17.0 * t).sin() + 0.16 * rng.normal()
        })
        .collect()
}

/// Best of a few runs, in Msamples/s.
fn rate_of(len: usize, mut f: impl FnMut()) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..7 {
        let t0 = Instant::now();
        f();
        best = best.min(t0.elapsed().as_secs_f64());
    }
    len as f64 / best / 1e6
}

fn report<M: Monotone + Clone>(name: &str, plant: &M, comp: &Solved<M>, v: &[f64]) {
    let target = plant.simulate(v).unwrap();
    let mut y = vec![0.0; v.len()];
    let model = rate_of(v.len(), || {
        let mut s = plant.zero_state();
        plant.run(&mut s, v, &mut y);
    });
    let mut u = vec![0.0; v.len()];
    let compensator = rate_of(v.len(), || {
        let mut s = comp.zero_state();
        comp.run(&mut s, &target, &mut u);
    });
    let back = plant.simulate(&u).unwrap();
    let err = back
        .iter()
        .zip(&target)
        .map(|(a, b)| (a - b).abs() / (1.0 + b.abs()))
        .fold(0.0, f64::max);
    let mut s = plant.zero_state();
    let mut evaluations = 0u64;
    for &t in &target {
        let root = comp.command(&s, t);
        evaluations += root.evaluations as u64;
        plant.advance(&mut s, root.x);
    }
    let per = evaluations as f64 / v.len() as f64;
    println!(
        "{name}: {per:.2} evaluations per sample, model {model:.1} Ms/s, compensator {compensator:.2} Ms/s, \
         max rel err {err:.1e}"
    );
}

fn main() {
    let fs = 1e4;
    let len = 400_000;
    let mut rng = Rng(7);
    let v = wave(len, fs, &mut rng);

    let which = std::env::args().nth(1).unwrap_or_default();
    let n = 10;
    let r: Vec<f64> = (0..n).map(|j| 3.0 * j as f64).collect();
    let p: Vec<f64> = (0..n).map(|_| 0.05 + rng.uniform()).collect();
    let rate = RatePlay::new(r, p, 0.5, 0.5 / fs, fs).unwrap();
    let rate_inv = RatePlayInverse::new(rate.clone(), Tolerance::default()).unwrap();
    if which != "kp" {
        report("rate n=10", &rate, &rate_inv, &v);
    }

    let levels = 20;
    let grid: Vec<f64> = (0..levels)
        .map(|k| -32.0 + 64.0 * k as f64 / (levels - 1) as f64)
        .collect();
    let w: Vec<f64> = (0..levels * (levels + 1) / 2)
        .map(|_| 0.01 + rng.uniform())
        .collect();
    let kp = Kp::new(grid, w, 64.0 / 19.0, 0.2).unwrap();
    let kp_inv = KpInverse::new(kp.clone(), Tolerance::default()).unwrap();
    if which != "rate" {
        report("KP 20 levels", &kp, &kp_inv, &v);
    }
}
