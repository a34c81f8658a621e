//! The exact inverse of a play model whose weights change while it runs: the adaptive
//! compensator behind `OnlineFit`. It keeps the plant's own memory, the play outputs z_j of
//! the commands it sent (fixed thresholds, so this memory does not depend on the weights),
//! and per sample solves q u + sum_j p_j F_j(u) = target from that memory, where each
//! F_j(u) = clamp(z_j, u - r_j, u + r_j) is piecewise linear in u. New weights take effect
//! at once and the memory carries over: no inverse state to rebuild at a refresh.
//!
//! The solve walks the breakpoints z_j + r_j (rising) or z_j - r_j (falling) in threshold
//! order, which is their order in every reachable state (|z_i - z_j| <= |r_i - r_j|), with
//! the slope q + p_1 + ... + p_j after the j-th: the model's slopes, all > 0 for an
//! invertible model. The result equals the Krejci-Kuhnen inverse (4.10-4.14) to rounding.

use crate::check;
use crate::error::{Error, Result};
use crate::play::play;
use crate::prelude::*;

/// 2^-64: the scale of the solve's second try, where values overflowed at scale 1.
const SCALE: f64 = 1.0 / 18_446_744_073_709_551_616.0;

/// An adaptive exact compensator of a play model with fixed thresholds.
#[derive(Debug, Clone)]
pub struct AdaptiveInverse {
    r: Vec<f64>,
    p: Vec<f64>,
    q: f64,
    input_offset: f64,
    output_offset: f64,
    lo: f64,
    hi: f64,
    // the plant's memory: play outputs of the commands sent, and the last command (both
    // as deviations from the input offset)
    z: Vec<f64>,
    u: f64,
}

impl AdaptiveInverse {
    /// Thresholds r (> 0, strictly increasing), the model's slopes (one more than r, all
    /// > 0), its offsets, and rails [lo, hi] for the command (absolute units).
    pub fn new(
        thresholds: Vec<f64>,
        slopes: &[f64],
        input_offset: f64,
        output_offset: f64,
        lo: f64,
        hi: f64,
    ) -> Result<Self> {
        check::thresholds("thresholds", &thresholds, false)?;
        check::finite_scalar("input offset", input_offset)?;
        check::rails(lo, hi)?;
        let n = thresholds.len();
        let mut m = Self {
            r: thresholds,
            p: vec![0.0; n],
            q: 1.0,
            input_offset,
            output_offset: 0.0,
            lo,
            hi,
            z: vec![0.0; n],
            u: 0.0,
        };
        m.set_model(slopes, output_offset)?;
        Ok(m)
    }

    /// New slopes (all > 0) and output offset; the memory carries over.
    pub fn set_model(&mut self, slopes: &[f64], output_offset: f64) -> Result<()> {
        check::length("slopes", self.r.len() + 1, slopes.len())?;
        check::finite("slopes", slopes)?;
        check::finite_scalar("output offset", output_offset)?;
        if let Some((j, a)) = slopes.iter().enumerate().find(|(_, a)| **a <= 0.0) {
            return Err(Error::NotInvertible {
                reason: format!("slope a_{j} = {a} must be > 0 for an exact inverse"),
            });
        }
        self.q = slopes[0];
        for (j, w) in slopes.windows(2).enumerate() {
            self.p[j] = w[1] - w[0];
        }
        self.output_offset = output_offset;
        Ok(())
    }

    /// The memory: play outputs of the commands sent, then the last command (deviations
    /// from the input offset).
    pub fn memory(&self) -> (&[f64], f64) {
        (&self.z, self.u)
    }

    /// The command for the desired output `target`.
    pub fn step(&mut self, target: f64) -> Result<f64> {
        check::finite_scalar("target", target)?;
        Ok(self.advance(target))
    }

    /// The command (a deviation from the input offset) whose model output is `target`,
    /// from the memory, computed on every value times `s` (a power of two).
    fn solve(&self, target: f64, s: f64) -> f64 {
        let t = target * s - self.output_offset * s;
        let (u0, z, r) = (self.u * s, &self.z, &self.r);
        // the model's output at the last command: every F_j is z_j there
        let mut value = self.q * u0 + self.p.iter().zip(z).map(|(p, z)| p * (z * s)).sum::<f64>();
        let mut u = u0;
        let mut slope = self.q;
        let n = r.len();
        if t >= value {
            // rising: operator j moves once u passes z_j + r_j
            let mut j = 0;
            while j < n && z[j] * s + r[j] * s <= u {
                slope += self.p[j];
                j += 1;
            }
            loop {
                let next = if j < n {
                    z[j] * s + r[j] * s
                } else {
                    f64::INFINITY
                };
                let reach = value + slope * (next - u);
                if t <= reach || j >= n {
                    u += (t - value) / slope;
                    break;
                }
                value = reach;
                u = next;
                slope += self.p[j];
                j += 1;
            }
        } else {
            let mut j = 0;
            while j < n && z[j] * s - r[j] * s >= u {
                slope += self.p[j];
                j += 1;
            }
            loop {
                let next = if j < n {
                    z[j] * s - r[j] * s
                } else {
                    f64::NEG_INFINITY
                };
                let reach = value + slope * (next - u);
                if t >= reach || j >= n {
                    u += (t - value) / slope;
                    break;
                }
                value = reach;
                u = next;
                slope += self.p[j];
                j += 1;
            }
        }
        u
    }

    fn advance(&mut self, target: f64) -> f64 {
        let mut u = self.solve(target, 1.0);
        if !u.is_finite() {
            // The model's output at the last command, or the step to the target,
            // overflowed (commands near the float range's end): the same walk on values
            // scaled by 2^-64 (exact, powers of two) finds what fits; a command beyond
            // the range is clamped below, as a finite one past the rails is.
            u = self.solve(target, SCALE) / SCALE;
        }
        if u.is_nan() {
            // (weights near the float range's end overflow even so): hold the command
            u = self.u;
        }
        // what the stage receives is the clamped command: the memory follows it
        let command = (self.input_offset + u).clamp(self.lo, self.hi);
        let u = (command - self.input_offset).clamp(-f64::MAX, f64::MAX);
        for (z, &r) in self.z.iter_mut().zip(&self.r) {
            *z = play(u, r, *z);
        }
        self.u = u;
        command
    }

    /// A block of targets into `commands`; checked in full first.
    pub fn process(&mut self, targets: &[f64], commands: &mut [f64]) -> Result<()> {
        check::length("commands", targets.len(), commands.len())?;
        check::finite("targets", targets)?;
        for (t, c) in targets.iter().zip(commands.iter_mut()) {
            *c = self.advance(*t);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Hysteresis;
    use crate::play::PlayModel;
    use crate::testing::random_input;

    fn slopes(m: &PlayModel) -> Vec<f64> {
        let mut a = vec![m.q()];
        for p in m.weights() {
            a.push(a[a.len() - 1] + p);
        }
        a
    }

    #[test]
    fn is_the_exact_inverse_of_a_fixed_model() {
        let plant = PlayModel::exponential(3.548, 0.097, 0.034, 0.65, 10).unwrap();
        let mut inv = AdaptiveInverse::new(
            plant.thresholds().to_vec(),
            &slopes(&plant),
            50.0,
            3.0,
            -1e300,
            1e300,
        )
        .unwrap();
        let target: Vec<f64> = random_input(1, 5000, 30.0)
            .iter()
            .map(|y| y + 3.0)
            .collect();
        let mut command = vec![0.0; target.len()];
        inv.process(&target, &mut command).unwrap();
        let u: Vec<f64> = command.iter().map(|c| c - 50.0).collect();
        let y = plant.simulate(&u).unwrap();
        for (a, b) in y.iter().zip(&target) {
            assert!((a + 3.0 - b).abs() < 1e-10, "{a} {b}");
        }
        // the same as the closed-form exact inverse
        let exact = plant.compensator().unwrap();
        let shifted: Vec<f64> = target.iter().map(|t| t - 3.0).collect();
        let want = exact.simulate(&shifted).unwrap();
        for (c, w) in u.iter().zip(&want) {
            assert!((c - w).abs() < 1e-9 * (1.0 + w.abs()));
        }
    }

    #[test]
    fn follows_new_weights_at_once_and_keeps_its_memory() {
        let a = PlayModel::exponential(3.548, 0.097, 0.034, 0.65, 10).unwrap();
        let b = PlayModel::new(
            a.thresholds().to_vec(),
            a.weights().iter().map(|p| 1.3 * p).collect(),
            0.5,
        )
        .unwrap();
        let mut inv =
            AdaptiveInverse::new(a.thresholds().to_vec(), &slopes(&a), 0.0, 0.0, -1e9, 1e9)
                .unwrap();
        let target = random_input(2, 4000, 25.0);
        let mut u = vec![0.0; 4000];
        inv.process(&target[..2000], &mut u[..2000]).unwrap();
        inv.set_model(&slopes(&b), 0.0).unwrap();
        inv.process(&target[2000..], &mut u[2000..]).unwrap();
        // plant a for the first half, then b with the same play memory
        let mut state = a.zero_state();
        let mut y = vec![0.0; 4000];
        a.simulate_into(&u[..2000], &mut state, &mut y[..2000])
            .unwrap();
        b.simulate_into(&u[2000..], &mut state, &mut y[2000..])
            .unwrap();
        for (y, t) in y.iter().zip(&target) {
            assert!((y - t).abs() < 1e-9);
        }
    }

    #[test]
    fn clamps_commands_and_refuses_non_invertible_slopes() {
        let plant = PlayModel::new(vec![1.0], vec![0.5], 1.0).unwrap();
        let mut inv =
            AdaptiveInverse::new(vec![1.0], &slopes(&plant), 0.0, 0.0, -2.0, 2.0).unwrap();
        assert_eq!(inv.step(100.0).unwrap(), 2.0);
        assert_eq!(inv.step(-100.0).unwrap(), -2.0);
        assert!(inv.set_model(&[1.0, -0.1], 0.0).is_err());
        assert!(inv.step(f64::NAN).is_err());
    }

    #[test]
    fn targets_near_the_float_range_end_do_not_lock_the_commands() {
        // q = 1, p = (1, 1): far from the thresholds a command u gives 3 u. Targets
        // -1e308 after 1e308 overflowed the step (-2e308): the command went to the rail
        // -f64::MAX, whose output overflowed in turn, and from there every command
        // alternated between the rails (found by audit).
        let plant = PlayModel::new(vec![1.0, 2.0], vec![1.0, 1.0], 1.0).unwrap();
        let big = f64::MAX;
        let mut inv =
            AdaptiveInverse::new(vec![1.0, 2.0], &slopes(&plant), 0.0, 0.0, -big, big).unwrap();
        for t in [1e308, -1e308, 6e307, -1e308] {
            let c = inv.step(t).unwrap();
            assert!((c - t / 3.0).abs() <= 1e-15 * t.abs(), "{t}: {c}");
        }
        // and back to ordinary targets: from far below, 3 u - 3 = 0 (the memory holds
        // u + r_j rounded to u, so the answer is that to the state's rounding)
        let c = inv.step(0.0).unwrap();
        assert!((c - 1.0).abs() <= 1.0, "{c}");
        // the largest targets, whose output at the last command overflows
        for t in [big, -big, big, -1e308] {
            let c = inv.step(t).unwrap();
            assert!((c - t / 3.0).abs() <= 1e-15 * t.abs(), "{t}: {c}");
        }
    }
}
