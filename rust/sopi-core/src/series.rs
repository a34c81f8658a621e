//! Series composition: `first` acts first, its output drives the next model, and so on.
//! Batches run in tiles of `TILE` samples: each stage processes the tile with its fast
//! kernel, in place, before the next stage takes it. Memory stays constant (one tile,
//! never a signal-length intermediate array), and the result is bit-identical to
//! stepping every sample through all stages, which the per-sample `advance` does.
//!
//! State layout: the stages' states one after the other.

use crate::error::{Error, Result};
use crate::model::{Hysteresis, Model};

/// Samples per tile of a batch run: two tiles stay in L1 cache.
pub const TILE: usize = 1024;

/// Models in series; nested series are flattened (composition is associative).
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    stages: Vec<Model>,
    // offsets[i]..offsets[i + 1] is stage i's part of the state.
    offsets: Vec<usize>,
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
        Ok(Self {
            stages: flat,
            offsets,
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
        for (stage, bounds) in self.stages.iter().zip(self.offsets.windows(2)) {
            u = stage.advance(&mut state[bounds[0]..bounds[1]], u);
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
            for (i, (stage, bounds)) in self.stages.iter().zip(self.offsets.windows(2)).enumerate()
            {
                let st = &mut state[bounds[0]..bounds[1]];
                match (i == 0, i == last) {
                    (true, true) => stage.run(st, vin, yout),
                    (true, false) => stage.run(st, vin, &mut dst[..len]),
                    (false, true) => stage.run(st, &src[..len], yout),
                    (false, false) => stage.run(st, &src[..len], &mut dst[..len]),
                }
                std::mem::swap(&mut src, &mut dst);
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
