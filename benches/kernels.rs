//! Criterion benchmarks of the core kernels: `cargo bench -p sopi-core`.
//! Throughput is reported in input samples per second.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use sopi_core::{Hysteresis, Model, PlayModel, Series, StopModel, Stream};
use std::hint::black_box;

const SAMPLES: usize = 100_000;

fn input() -> Vec<f64> {
    (0..SAMPLES)
        .map(|k| {
            let t = k as f64 * 1e-4;
            5.0 * (std::f64::consts::PI * t).sin() + 35.0 * (std::f64::consts::TAU * t).sin()
        })
        .collect()
}

fn plant(n: usize) -> PlayModel {
    PlayModel::exponential(40.0 / n as f64, 0.97 / n as f64, 0.034, 0.65, n).unwrap()
}

fn models(c: &mut Criterion) {
    let v = input();
    let mut y = vec![0.0; v.len()];
    let mut group = c.benchmark_group("model");
    group.throughput(Throughput::Elements(SAMPLES as u64));
    for n in [10, 100, 1000] {
        let popi = plant(n);
        let sopi = popi.compensator().unwrap();
        let chain =
            Series::new(vec![Model::Stop(sopi.clone()), Model::Play(popi.clone())]).unwrap();
        let cases: [(&str, Model); 3] = [
            ("popi", Model::Play(popi)),
            ("sopi", Model::Stop(sopi)),
            ("series", Model::Series(chain)),
        ];
        for (name, m) in cases {
            group.bench_with_input(BenchmarkId::new(name, n), &m, |b, m| {
                b.iter(|| {
                    let mut state = m.zero_state();
                    m.simulate_into(black_box(&v), &mut state, &mut y).unwrap();
                })
            });
        }
        let m = plant(n);
        group.bench_with_input(BenchmarkId::new("stream_step", n), &m, |b, m| {
            b.iter(|| {
                let mut s = Stream::new(m.clone(), None).unwrap();
                for &x in &v {
                    black_box(s.step(black_box(x)).unwrap());
                }
            })
        });
        let stop = StopModel::new(m.thresholds().to_vec(), m.weights().to_vec(), 0.0).unwrap();
        let mut out = vec![0.0; v.len() * n];
        group.bench_with_input(BenchmarkId::new("operators", n), &stop, |b, m| {
            b.iter(|| {
                let mut state = m.zero_state();
                m.operators_into(black_box(&v), &mut state, &mut out)
                    .unwrap();
            })
        });
    }
    group.finish();
}

criterion_group!(benches, models);
criterion_main!(benches);
