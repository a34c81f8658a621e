//! Series composition: `first` acts first, its output drives the next model, and so on.
//! Batches run in tiles of `TILE` samples: each stage processes the tile with its fast
//! kernel, in place, before the next stage takes it. Memory stays constant (one tile,
//! never a signal-length intermediate array), and the result is bit-identical to
//! stepping every sample through all stages, which the per-sample `advance` does.
//!
//! A numerical compensator followed by its own plant (a closed-loop check, the usual
//! series) is one step, not two: the compensator's check of its command already is the
//! plant's step from the same state, so while the two stages' states are equal (bit for
//! bit, as they stay from equal states) that step's output and state are the plant
//! stage's, the same bits that stepping the plant would give. (Not for plants with long
//! states, whose comparison and copy would cost more than the step.)
//!
//! State layout: the stages' states one after the other.

use crate::error::{Error, Result};
use crate::model::{Hysteresis, Model};
use crate::prelude::*;

/// Samples per tile of a batch run: two tiles stay in L1 cache.
pub const TILE: usize = 1024;

/// Models in series; nested series are flattened (composition is associative).
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    stages: Vec<Model>,
    // offsets[i]..offsets[i + 1] is stage i's part of the state.
    offsets: Vec<usize>,
    // paired[i]: stage i is the numerical compensator of stage i + 1, stepped as one
    // (`compensate`); no stage is in two pairs.
    paired: Vec<bool>,
}

/// The longest state of a pair stepped as one: comparing and copying a longer one (a
/// Preisach staircase) each sample costs more than the plant's step that it saves.
const PAIR_STATE: usize = 64;

/// The step of a numerical compensator with its plant's output there
/// (`Solved::advance_with_output`); `None` for any other model.
#[inline]
fn compensate(m: &Model, state: &mut [f64], y: f64) -> Option<(f64, f64)> {
    match m {
        Model::KpInverse(c) => Some(c.advance_with_output(state, y)),
        Model::BoucWenInverse(c) => Some(c.advance_with_output(state, y)),
        Model::RateDependentInverse(c) => Some(c.advance_with_output(state, y)),
        Model::PreisachInverse(c) => Some(c.advance_with_output(state, y)),
        _ => None,
    }
}

/// Whether `plant` is the plant of the numerical compensator `inverse`.
fn inverts(inverse: &Model, plant: &Model) -> bool {
    match (inverse, plant) {
        (Model::KpInverse(c), Model::Kp(m)) => c.plant() == m,
        (Model::BoucWenInverse(c), Model::BoucWen(m)) => c.plant() == m,
        (Model::RateDependentInverse(c), Model::RateDependent(m)) => c.plant() == m,
        (Model::PreisachInverse(c), Model::Preisach(m)) => c.plant() == m,
        _ => false,
    }
}

/// Equal bit for bit (so -0 and 0 differ, and a state with a NaN, which no check lets
/// in, would equal itself). (No early exit: the states are equal nearly always, and the
/// comparisons then run side by side.)
#[inline]
fn same_bits(a: &[f64], b: &[f64]) -> bool {
    let same = a
        .iter()
        .zip(b)
        .fold(true, |same, (x, y)| same & (x.to_bits() == y.to_bits()));
    a.len() == b.len() && same
}

impl Series {
    /// The composition stages[last] o ... o stages[0].
    pub fn new(stages: Vec<Model>) -> Result<Self> {
        let mut flat = Vec::with_capacity(stages.len());
        for stage in stages {
            match stage {
                Model::Series(inner) => flat.extend(inner.stages),
                other => flat.push(other),
            }
        }
        if flat.is_empty() {
            return Err(Error::InvalidParameter {
                what: "series",
                reason: "needs at least one model".into(),
            });
        }
        let mut offsets = Vec::with_capacity(flat.len() + 1);
        offsets.push(0);
        for stage in &flat {
            offsets.push(offsets[offsets.len() - 1] + stage.state_len());
        }
        let mut paired = vec![false; flat.len()];
        let mut i = 0;
        while i + 1 < flat.len() {
            if inverts(&flat[i], &flat[i + 1]) && flat[i + 1].state_len() <= PAIR_STATE {
                paired[i] = true;
                i += 2;
            } else {
                i += 1;
            }
        }
        Ok(Self {
            stages: flat,
            offsets,
            paired,
        })
    }

    /// The stages, first-acting first.
    pub fn stages(&self) -> &[Model] {
        &self.stages
    }

    /// Stage i's slice of a series state.
    pub fn stage_state<'a>(&self, state: &'a [f64], i: usize) -> &'a [f64] {
        &state[self.offsets[i]..self.offsets[i + 1]]
    }
}

impl Hysteresis for Series {
    fn state_len(&self) -> usize {
        self.offsets[self.offsets.len() - 1]
    }

    fn check_state(&self, state: &[f64]) -> Result<()> {
        crate::check::length("series state", self.state_len(), state.len())?;
        for (i, stage) in self.stages.iter().enumerate() {
            stage.check_state(self.stage_state(state, i))?;
        }
        Ok(())
    }

    /// The stages' zero states, end to end (not all of them are zeros: a Preisach
    /// model's is its demagnetised staircase).
    fn zero_state(&self) -> Vec<f64> {
        self.stages
            .iter()
            .flat_map(Hysteresis::zero_state)
            .collect()
    }

    #[inline]
    fn advance(&self, state: &mut [f64], x: f64) -> f64 {
        let mut u = x;
        let mut i = 0;
        while i < self.stages.len() {
            let (lo, mid) = (self.offsets[i], self.offsets[i + 1]);
            if self.paired[i] {
                let (inverse, plant) = state[lo..self.offsets[i + 2]].split_at_mut(mid - lo);
                if same_bits(&inverse[..plant.len()], plant) {
                    if let Some((_, y)) = compensate(&self.stages[i], inverse, u) {
                        plant.copy_from_slice(&inverse[..plant.len()]);
                        u = y;
                        i += 2;
                        continue;
                    }
                }
            }
            u = self.stages[i].advance(&mut state[lo..mid], u);
            i += 1;
        }
        u
    }

    fn sync_state(&self, state: &mut [f64]) {
        for (stage, bounds) in self.stages.iter().zip(self.offsets.windows(2)) {
            stage.sync_state(&mut state[bounds[0]..bounds[1]]);
        }
    }

    fn run(&self, state: &mut [f64], v: &[f64], y: &mut [f64]) {
        // Two tiles, ping-pong: each stage reads one and writes the other.
        let (mut a, mut b) = ([0.0; TILE], [0.0; TILE]);
        let last = self.stages.len() - 1;
        for (vin, yout) in v.chunks(TILE).zip(y.chunks_mut(TILE)) {
            let len = vin.len();
            // the first stage reads the input, the last writes the output, and the ones
            // between pass the tile back and forth between two buffers (swapping the
            // references, not the arrays)
            let (mut src, mut dst) = (&mut a, &mut b);
            let mut i = 0;
            while i < self.stages.len() {
                let (lo, mid) = (self.offsets[i], self.offsets[i + 1]);
                // a pair of compensator and plant takes the tile in one stage: the
                // compensator's steps with the plant's outputs (as in `advance`)
                let pair = self.paired[i] && {
                    let (inverse, plant) = state[lo..self.offsets[i + 2]].split_at(mid - lo);
                    same_bits(&inverse[..plant.len()], plant)
                };
                let (end, from) = if pair {
                    (i + 1, self.offsets[i + 2])
                } else {
                    (i, mid)
                };
                let st = &mut state[lo..from];
                let stage = &self.stages[i];
                let input: &[f64] = if i == 0 { vin } else { &src[..len] };
                let output: &mut [f64] = if end == last {
                    &mut *yout
                } else {
                    &mut dst[..len]
                };
                if pair {
                    let (inverse, plant) = st.split_at_mut(mid - lo);
                    for (&x, out) in input.iter().zip(output.iter_mut()) {
                        *out = match compensate(stage, inverse, x) {
                            Some((_, y)) => y,
                            // (not a compensator after all: the two steps, which keep
                            // the two states equal as well)
                            None => self.stages[i + 1].advance(plant, stage.advance(inverse, x)),
                        };
                    }
                    plant.copy_from_slice(&inverse[..plant.len()]);
                } else {
                    stage.run(st, input, output);
                }
                core::mem::swap(&mut src, &mut dst);
                i = end + 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::play::PlayModel;
    use crate::stop::StopModel;
    use crate::stream::Stream;
    use crate::testing::random_input;

    fn chain() -> Series {
        let a = Model::Stop(StopModel::new(vec![1.0, 2.0], vec![0.5, 0.2], 0.3).unwrap());
        let b = Model::Play(PlayModel::new(vec![0.5], vec![0.4], 1.1).unwrap());
        let inner = Series::new(vec![a.clone(), b.clone()]).unwrap();
        Series::new(vec![Model::Series(inner), a]).unwrap()
    }

    #[test]
    fn flattens_and_lays_out_state() {
        let s = chain();
        assert_eq!(s.stages().len(), 3);
        assert_eq!(s.state_len(), 3 + 1 + 3);
        assert!(Series::new(vec![]).is_err());
    }

    #[test]
    fn equals_stage_by_stage_evaluation() {
        let s = chain();
        let v = random_input(50, 3000, 5.0);
        let mut u = v.clone();
        for stage in s.stages() {
            u = stage.simulate(&u).unwrap();
        }
        assert_eq!(s.simulate(&v).unwrap(), u);
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// Stage by stage, each over the whole signal (no pairing).
    fn by_stages(stages: &[Model], v: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let (mut u, mut state) = (v.to_vec(), Vec::new());
        for stage in stages {
            let mut st = stage.zero_state();
            let mut y = vec![0.0; u.len()];
            stage.simulate_into(&u, &mut st, &mut y).unwrap();
            state.extend(st);
            u = y;
        }
        (u, state)
    }

    #[test]
    fn a_compensator_and_its_plant_step_as_one() {
        use crate::bouc_wen::BoucWen;
        use crate::kp::Kp;
        use crate::solve::Tolerance;
        let grid: Vec<f64> = (0..8).map(|k| -4.0 + k as f64).collect();
        let w: Vec<f64> = (0..36).map(|k| 0.1 + 0.01 * k as f64).collect();
        let kp = Model::Kp(Kp::new(grid.clone(), w.clone(), 1.0, 0.05).unwrap());
        let other = Model::Kp(Kp::new(grid, w, 1.0, 0.06).unwrap());
        let bw = Model::BoucWen(BoucWen::new(1.0, 0.35, 0.02, 0.006).unwrap());
        let levels: Vec<f64> = (0..30).map(|k| -3.0 + 0.2 * k as f64).collect();
        let mu = vec![0.01; 30 * 31 / 2];
        let pm = Model::Preisach(crate::preisach::Preisach::new(&levels, &mu, 0.1).unwrap());
        assert!(pm.state_len() > PAIR_STATE);
        let tol = Tolerance::default();
        let (kc, bc) = (kp.compensator(tol).unwrap(), bw.compensator(tol).unwrap());
        let pc = pm.compensator(tol).unwrap();
        let play = Model::Play(PlayModel::new(vec![0.5], vec![0.4], 1.1).unwrap());
        for (stages, paired) in [
            (vec![kc.clone(), kp.clone()], vec![true, false]),
            (vec![bc.clone(), bw.clone()], vec![true, false]),
            (
                vec![play.clone(), kc.clone(), kp.clone()],
                vec![false, true, false],
            ),
            (
                vec![kc.clone(), kp.clone(), kc.clone(), kp.clone()],
                vec![true, false, true, false],
            ),
            (vec![kc.clone(), other.clone()], vec![false, false]),
            (vec![kp.clone(), kc.clone()], vec![false, false]),
            // a long state: stepped stage by stage
            (vec![pc.clone(), pm.clone()], vec![false, false]),
        ] {
            let s = Series::new(stages.clone()).unwrap();
            assert_eq!(s.paired, paired);
            let v = random_input(52, 5000, 3.0);
            let (want, want_state) = by_stages(&stages, &v);
            let mut st = s.zero_state();
            let mut y = vec![0.0; v.len()];
            s.simulate_into(&v[..777], &mut st, &mut y[..777]).unwrap();
            s.simulate_into(&v[777..], &mut st, &mut y[777..]).unwrap();
            assert_eq!(bits(&y), bits(&want));
            assert_eq!(bits(&st), bits(&want_state));
            let mut stream = Stream::new(s.clone(), None).unwrap();
            let stepped: Vec<f64> = v.iter().map(|&x| stream.step(x).unwrap()).collect();
            assert_eq!(bits(&stepped), bits(&want));
        }
        // a pair whose two states differ (set by hand) is stepped stage by stage
        let s = Series::new(vec![kc.clone(), kp.clone()]).unwrap();
        let v = random_input(53, 2000, 3.0);
        let mut start = s.zero_state();
        let half = start.len() / 2;
        start[half - 1] = 0.7; // the compensator's last input
        let mut st = start.clone();
        let y = {
            let mut y = vec![0.0; v.len()];
            s.simulate_into(&v, &mut st, &mut y).unwrap();
            y
        };
        let (mut a, mut b) = (start[..half].to_vec(), start[half..].to_vec());
        let want: Vec<f64> = v
            .iter()
            .map(|&x| kp.advance(&mut b, kc.advance(&mut a, x)))
            .collect();
        assert_eq!(bits(&y), bits(&want));
        assert_eq!(bits(&st[..half]), bits(&a));
        assert_eq!(bits(&st[half..]), bits(&b));
        let mut stream = Stream::new(s, Some(start)).unwrap();
        let stepped: Vec<f64> = v.iter().map(|&x| stream.step(x).unwrap()).collect();
        assert_eq!(bits(&stepped), bits(&want));
    }

    #[test]
    fn stream_matches_batch_and_rejects_nan_untouched() {
        let s = chain();
        let v = random_input(51, 1000, 5.0);
        let batch = s.simulate(&v).unwrap();
        let mut st = Stream::new(s.clone(), None).unwrap();
        let stepped: Vec<f64> = v.iter().map(|&x| st.step(x).unwrap()).collect();
        assert_eq!(stepped, batch);
        let before = st.state().to_vec();
        assert!(st.step(f64::NAN).is_err());
        let mut y = vec![0.0; 2];
        assert!(st.process(&[1.0, f64::INFINITY], &mut y).is_err());
        assert_eq!(st.state(), &before[..]);
        assert!(Stream::new(s, Some(vec![0.0; 2])).is_err());
    }
}
