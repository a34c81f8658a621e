//! Multi-channel runs: one model over many channels (a multi-axis stage, batch
//! identification), or a bank of models, one per channel. Signals are row-major,
//! channels first (`channels x samples`, C-contiguous); each channel has its own state.
//! With the `parallel` feature the channels run on rayon's threads.

use crate::check;
use crate::error::Result;
use crate::model::Hysteresis;

/// Run `model` over every channel of `v` (`channels x samples`) from the states in
/// `states` (`channels x state_len`, updated), writing `y` (`channels x samples`).
pub fn simulate_channels<M: Hysteresis + Sync>(
    model: &M,
    v: &[f64],
    (channels, samples): (usize, usize),
    states: &mut [f64],
    y: &mut [f64],
) -> Result<()> {
    let len = model.state_len();
    check::length("input (channels x samples)", channels * samples, v.len())?;
    check::length("output buffer", v.len(), y.len())?;
    check::length(
        "states (channels x state length)",
        channels * len,
        states.len(),
    )?;
    check::finite("input", v)?;
    for s in states.chunks(len.max(1)) {
        model.check_state(s)?;
    }
    let job = |(vc, (yc, sc)): (&[f64], (&mut [f64], &mut [f64]))| {
        model.run(sc, vc, yc);
        model.sync_state(sc);
    };
    if samples == 0 {
        return Ok(());
    }
    let state_chunks: Vec<&mut [f64]> = if len == 0 {
        (0..channels).map(|_| &mut [][..]).collect()
    } else {
        states.chunks_mut(len).collect()
    };
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        v.par_chunks(samples)
            .zip(y.par_chunks_mut(samples).zip(state_chunks.into_par_iter()))
            .for_each(job);
    }
    #[cfg(not(feature = "parallel"))]
    v.chunks(samples)
        .zip(y.chunks_mut(samples).zip(state_chunks))
        .for_each(job);
    Ok(())
}

/// A bank: `models[c]` runs on channel c from `states[c]` (updated).
pub fn simulate_bank<M: Hysteresis + Sync>(
    models: &[M],
    v: &[f64],
    samples: usize,
    states: &mut [Vec<f64>],
    y: &mut [f64],
) -> Result<()> {
    let channels = models.len();
    check::length("input (channels x samples)", channels * samples, v.len())?;
    check::length("output buffer", v.len(), y.len())?;
    check::length("states", channels, states.len())?;
    check::finite("input", v)?;
    for (m, s) in models.iter().zip(states.iter()) {
        m.check_state(s)?;
    }
    if samples == 0 {
        return Ok(());
    }
    type Task<'a, M> = ((&'a M, &'a [f64]), (&'a mut [f64], &'a mut Vec<f64>));
    let job = |((m, vc), (yc, sc)): Task<'_, M>| {
        m.run(sc, vc, yc);
        m.sync_state(sc);
    };
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        models
            .par_iter()
            .zip(v.par_chunks(samples))
            .zip(y.par_chunks_mut(samples).zip(states.par_iter_mut()))
            .for_each(job);
    }
    #[cfg(not(feature = "parallel"))]
    models
        .iter()
        .zip(v.chunks(samples))
        .zip(y.chunks_mut(samples).zip(states.iter_mut()))
        .for_each(job);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::play::PlayModel;
    use crate::testing::{random_input, random_model};

    #[test]
    fn channels_equal_separate_runs() {
        let (r, p) = random_model(3, 200);
        let m = PlayModel::new(r, p, 0.2).unwrap();
        let samples = 700;
        let v: Vec<f64> = (0..3)
            .flat_map(|c| random_input(c, samples, 50.0))
            .collect();
        let mut states = vec![0.0; 3 * m.state_len()];
        let mut y = vec![0.0; v.len()];
        simulate_channels(&m, &v, (3, samples), &mut states, &mut y).unwrap();
        for c in 0..3 {
            let one = m.simulate(&v[c * samples..(c + 1) * samples]).unwrap();
            assert_eq!(&y[c * samples..(c + 1) * samples], &one[..]);
        }
        let mut bad = vec![0.0; 2];
        assert!(simulate_channels(&m, &v, (3, samples), &mut bad, &mut y).is_err());
    }

    #[test]
    fn bank_equals_separate_runs() {
        let models: Vec<PlayModel> = (0..4)
            .map(|k| {
                let (r, p) = random_model(k, 5 + 40 * k as usize);
                PlayModel::new(r, p, 0.5).unwrap()
            })
            .collect();
        let samples = 500;
        let v: Vec<f64> = (0..4)
            .flat_map(|c| random_input(c + 9, samples, 20.0))
            .collect();
        let mut states: Vec<Vec<f64>> = models.iter().map(|m| m.zero_state()).collect();
        let mut y = vec![0.0; v.len()];
        simulate_bank(&models, &v, samples, &mut states, &mut y).unwrap();
        for (c, m) in models.iter().enumerate() {
            let one = m.simulate(&v[c * samples..(c + 1) * samples]).unwrap();
            assert_eq!(&y[c * samples..(c + 1) * samples], &one[..]);
        }
    }
}
