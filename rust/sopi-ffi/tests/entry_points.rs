//! The C entry points called as C would: NULL pointers, bad JSON, bad samples and
//! states, and streams against the core's own evaluation, bit for bit.

use std::ffi::CStr;
use std::ptr::{null, null_mut};

use sopi::error::*;
use sopi::*;
use sopi_core::{Hysteresis, Limits, Model, PlayModel, Series};

fn last_error() -> String {
    unsafe { CStr::from_ptr(sopi_last_error()) }
        .to_str()
        .unwrap()
        .to_string()
}

/// The code and message of the last error, which must be `code`.
fn expect_error(code: i32) -> String {
    assert_eq!(sopi_last_error_code(), code, "{}", last_error());
    let msg = last_error();
    assert!(!msg.is_empty());
    msg
}

const PLAY: &str = r#"{"schema": "sopi-model", "version": 1, "type": "PlayModel",
 "thresholds": [0.0, 0.5, 1.25, 3.0], "weights": [0.7, 0.2, 0.125, 0.05], "q": 0.3}"#;

fn from_json(text: &str) -> *mut sopi_model {
    unsafe { sopi_model_from_json(text.as_ptr().cast(), text.len()) }
}

fn signal(n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| {
            let t = k as f64 * 0.01;
            4.0 * t.sin() + 1.5 * (3.1 * t).cos() * (0.2 * t).sin()
        })
        .collect()
}

fn play() -> PlayModel {
    PlayModel::new(vec![0.0, 0.5, 1.25, 3.0], vec![0.7, 0.2, 0.125, 0.05], 0.3).unwrap()
}

#[test]
fn null_pointers_are_errors() {
    unsafe {
        assert!(sopi_model_from_json(null(), 3).is_null());
        expect_error(SOPI_ERR_NULL);
        assert!(sopi_model_compensator(null()).is_null());
        expect_error(SOPI_ERR_NULL);
        assert!(sopi_stream_new(null()).is_null());
        expect_error(SOPI_ERR_NULL);
        assert!(sopi_model_kind(null()).is_null());
        assert_eq!(sopi_model_state_len(null()), 0);
        expect_error(SOPI_ERR_NULL);
        assert!(sopi_model_play_new(null(), null(), 2, 0.0).is_null());
        expect_error(SOPI_ERR_NULL);
        assert!(sopi_model_series_new(null(), 1).is_null());
        let none: [*const sopi_model; 1] = [null()];
        assert!(sopi_model_series_new(none.as_ptr(), 1).is_null());
        expect_error(SOPI_ERR_NULL);
        let mut y = 0.0;
        assert_eq!(sopi_stream_step(null_mut(), 1.0, &mut y), SOPI_ERR_NULL);
        assert_eq!(
            sopi_stream_process(null_mut(), null(), null_mut(), 0),
            SOPI_ERR_NULL
        );
        assert_eq!(sopi_stream_reset(null_mut()), SOPI_ERR_NULL);
        assert_eq!(sopi_stream_state_len(null()), 0);
        assert_eq!(
            sopi_stream_get_state(null_mut(), null_mut(), 0),
            SOPI_ERR_NULL
        );
        assert_eq!(sopi_stream_set_state(null_mut(), null(), 0), SOPI_ERR_NULL);
        assert_eq!(sopi_stream_clipped(null_mut(), null_mut()), SOPI_ERR_NULL);
        sopi_stream_free(null_mut());
        sopi_model_free(null_mut());

        // a live stream with NULL output arrays
        let m = from_json(PLAY);
        let s = sopi_stream_new(m);
        assert_eq!(sopi_stream_step(s, 1.0, null_mut()), SOPI_ERR_NULL);
        assert!(expect_error(SOPI_ERR_NULL).contains("y"));
        let x = [1.0, 2.0];
        assert_eq!(
            sopi_stream_process(s, x.as_ptr(), null_mut(), 2),
            SOPI_ERR_NULL
        );
        assert_eq!(
            sopi_stream_process(s, null(), y_ptr(&mut [0.0; 2]), 2),
            SOPI_ERR_NULL
        );
        assert_eq!(sopi_stream_get_state(s, null_mut(), 4), SOPI_ERR_NULL);
        assert_eq!(sopi_stream_set_state(s, null(), 4), SOPI_ERR_NULL);
        assert_eq!(sopi_stream_clipped(s, null_mut()), SOPI_ERR_NULL);
        // n = 0 needs no arrays
        assert_eq!(sopi_stream_process(s, null(), null_mut(), 0), SOPI_OK);
        sopi_stream_free(s);
        sopi_model_free(m);
    }
}

fn y_ptr(y: &mut [f64]) -> *mut f64 {
    y.as_mut_ptr()
}

#[test]
fn bad_json_and_bad_files_are_errors_with_a_message() {
    for (text, code, needle) in [
        ("", SOPI_ERR_FORMAT, "end of input"),
        ("{\"schema\": \"sopi-model\", \"version\": 1,", SOPI_ERR_FORMAT, "line 1"),
        ("[1, 2]", SOPI_ERR_FORMAT, "object"),
        ("{\"schema\": \"other\"}", SOPI_ERR_FORMAT, "schema"),
        ("{\"schema\": \"sopi-model\", \"version\": 2, \"type\": \"PlayModel\"}", SOPI_ERR_FORMAT, "version"),
        ("{\"schema\": \"sopi-model\", \"version\": 1, \"type\": \"Magic\"}", SOPI_ERR_UNSUPPORTED, "Magic"),
        ("{\"schema\": \"sopi-model\", \"version\": 1, \"type\": \"PlayModel\", \"thresholds\": [1], \"q\": 1}", SOPI_ERR_FORMAT, "weights"),
        ("{\"schema\": \"sopi-model\", \"version\": 1, \"type\": \"PlayModel\", \"thresholds\": [1, 0.5], \"weights\": [1, 1], \"q\": 1}", SOPI_ERR_PARAMETER, "increasing"),
        ("{\"schema\": \"sopi-model\", \"version\": 1, \"type\": \"PlayModel\", \"thresholds\": [NaN], \"weights\": [1], \"q\": 1}", SOPI_ERR_FORMAT, "NaN"),
        ("{\"schema\": \"sopi-model\", \"version\": 1, \"type\": \"PlayModel\", \"thresholds\": [\"1\"], \"weights\": [1], \"q\": 1}", SOPI_ERR_FORMAT, "element 0"),
        // integers written as integers, as Python's reader wants them
        ("{\"schema\": \"sopi-model\", \"version\": 1.0, \"type\": \"Delay\", \"k\": 3}", SOPI_ERR_FORMAT, "unsupported version 1.0"),
        ("{\"schema\": \"sopi-model\", \"version\": 1, \"type\": \"Delay\", \"k\": -0.0}", SOPI_ERR_FORMAT, "\"k\" must be an integer"),
        ("{\"schema\": \"sopi-model\", \"version\": 1, \"type\": \"Delay\", \"k\": 3e0}", SOPI_ERR_FORMAT, "\"k\" must be an integer"),
        // a nested model of another type than its field holds (it was read as that
        // field's type, the other fields dropped), as Python refuses it
        ("{\"schema\": \"sopi-model\", \"version\": 1, \"type\": \"PreisachCompensator\", \"plant\": {\"type\": \"KPModel\", \"a\": 5.0, \"grid\": [-10.0, 0.0, 10.0], \"weights\": [0.1, 0.2, 0.3, 0.1, 0.2, 0.3], \"q\": 0.5}}", SOPI_ERR_FORMAT, "must hold a PreisachModel, got type \"KPModel\""),
        ("{\"schema\": \"sopi-model\", \"version\": 1, \"type\": \"ModifiedPlayModel\", \"plant\": {\"type\": 7, \"thresholds\": [0.0], \"weights\": [1.0], \"q\": 0.0}, \"thresholds\": [0.0], \"weights\": [1.0]}", SOPI_ERR_FORMAT, "must hold a PlayModel"),
    ] {
        let m = from_json(text);
        assert!(m.is_null(), "{text}");
        let msg = expect_error(code);
        assert!(msg.contains(needle), "{text}: {msg}");
    }
    // only `len` bytes are read: a valid file cut short is an error
    let m = unsafe { sopi_model_from_json(PLAY.as_ptr().cast(), PLAY.len() - 1) };
    assert!(m.is_null());
    expect_error(SOPI_ERR_FORMAT);
    // not UTF-8
    let bytes = b"{\"schema\": \"\xff\"}";
    assert!(unsafe { sopi_model_from_json(bytes.as_ptr().cast(), bytes.len()) }.is_null());
    assert!(expect_error(SOPI_ERR_FORMAT).contains("UTF-8"));
}

#[test]
fn a_stream_steps_like_the_core_bit_for_bit() {
    let v = signal(3000);
    let want = play().simulate(&v).unwrap();
    unsafe {
        let m = from_json(PLAY);
        assert!(!m.is_null(), "{}", last_error());
        assert_eq!(CStr::from_ptr(sopi_model_kind(m)).to_str().unwrap(), "play");
        // every kind has its name, those added after the play model's included
        let delay = from_json(r#"{"schema": "sopi-model", "version": 1, "type": "Delay", "k": 2}"#);
        assert_eq!(
            CStr::from_ptr(sopi_model_kind(delay)).to_str().unwrap(),
            "delay"
        );
        let creep = from_json(&PLAY.replacen(
            r#""type": "PlayModel","#,
            r#""type": "CreepModel", "weights": [0.02], "time_constants": [0.3], "fs": 1000.0, "hysteresis": {"type": "PlayModel","#,
            1,
        ).replacen('}', "}}", 1));
        assert!(!creep.is_null(), "{}", last_error());
        assert_eq!(
            CStr::from_ptr(sopi_model_kind(creep)).to_str().unwrap(),
            "creep"
        );
        let inverse = sopi_model_compensator(creep);
        assert_eq!(
            CStr::from_ptr(sopi_model_kind(inverse)).to_str().unwrap(),
            "creep-inverse"
        );
        for x in [delay, creep, inverse] {
            sopi_model_free(x);
        }
        assert_eq!(sopi_model_state_len(m), 4);
        let s = sopi_stream_new(m);
        sopi_model_free(m); // the stream holds its own copy
        let mut got = Vec::new();
        for &x in &v {
            let mut y = f64::NAN;
            assert_eq!(sopi_stream_step(s, x, &mut y), SOPI_OK);
            got.push(y);
        }
        assert_eq!(bits(&got), bits(&want));

        // process from the zero state: the same samples
        assert_eq!(sopi_stream_reset(s), SOPI_OK);
        let mut y = vec![0.0; v.len()];
        assert_eq!(
            sopi_stream_process(s, v.as_ptr(), y.as_mut_ptr(), v.len()),
            SOPI_OK
        );
        assert_eq!(bits(&y), bits(&want));

        // in place, across several blocks of the in-place path
        assert_eq!(sopi_stream_reset(s), SOPI_OK);
        let mut buf = v.clone();
        let p = buf.as_mut_ptr();
        assert_eq!(sopi_stream_process(s, p, p, buf.len()), SOPI_OK);
        assert_eq!(bits(&buf), bits(&want));

        // overlapping but not identical arrays are refused
        let mut buf = v.clone();
        let p = buf.as_mut_ptr();
        assert_eq!(sopi_stream_process(s, p, p.add(1), 10), SOPI_ERR_PARAMETER);
        assert_eq!(sopi_stream_process(s, p.add(1), p, 10), SOPI_ERR_PARAMETER);
        assert_eq!(buf, v);
        sopi_stream_free(s);
    }
}

fn bits(y: &[f64]) -> Vec<u64> {
    y.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn bad_samples_leave_the_stream_as_it_was() {
    unsafe {
        let m = from_json(PLAY);
        let s = sopi_stream_new(m);
        let mut y = 0.0;
        for &x in &[0.5, 2.0, -1.0] {
            assert_eq!(sopi_stream_step(s, x, &mut y), SOPI_OK);
        }
        let n = sopi_stream_state_len(s);
        let mut before = vec![0.0; n];
        assert_eq!(sopi_stream_get_state(s, before.as_mut_ptr(), n), SOPI_OK);
        let y_before = y;
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(sopi_stream_step(s, bad, &mut y), SOPI_ERR_NON_FINITE);
            assert_eq!(y, y_before);
        }
        assert!(last_error().contains("finite"));
        let block = [1.0, 2.0, f64::NAN, 3.0];
        let mut out = [7.0; 4];
        assert_eq!(
            sopi_stream_process(s, block.as_ptr(), out.as_mut_ptr(), 4),
            SOPI_ERR_NON_FINITE
        );
        assert_eq!(out, [7.0; 4]);
        let mut inplace = block;
        let p = inplace.as_mut_ptr();
        assert_eq!(sopi_stream_process(s, p, p, 4), SOPI_ERR_NON_FINITE);
        assert_eq!(bits(&inplace), bits(&block));
        let mut after = vec![0.0; n];
        assert_eq!(sopi_stream_get_state(s, after.as_mut_ptr(), n), SOPI_OK);
        assert_eq!(after, before);
        sopi_stream_free(s);
        sopi_model_free(m);
    }
}

#[test]
fn an_overflow_in_a_block_is_reported_alike_on_every_path() {
    // q = 1e300: 1e10 overflows. One operator (the core's batch kernel) and 100 (the
    // memory stack: sample by sample) had differed: the state advanced only up to the
    // sample, and in place the index was the 256-sample chunk's (found by review).
    let mut x: Vec<f64> = signal(300);
    x[280] = 1e10;
    for n_ops in [1usize, 100] {
        let r: Vec<f64> = (0..n_ops).map(|j| 0.1 + j as f64 * 0.05).collect();
        let p = vec![0.01; n_ops];
        unsafe {
            let m = sopi_model_play_new(r.as_ptr(), p.as_ptr(), n_ops, 1e300);
            assert!(!m.is_null(), "{}", last_error());
            let n = sopi_model_state_len(m);
            // the state after every sample, stepped one by one (the overflowing one an
            // error, its state advanced)
            let one = sopi_stream_new(m);
            let mut y = 0.0;
            for &v in &x {
                let code = sopi_stream_step(one, v, &mut y);
                assert_eq!(code == SOPI_OK, v != 1e10);
            }
            let mut want = vec![0.0; n];
            sopi_stream_get_state(one, want.as_mut_ptr(), n);
            for in_place in [false, true] {
                let s = sopi_stream_new(m);
                let mut buf = x.clone();
                let mut out = vec![0.0; x.len()];
                let code = if in_place {
                    let q = buf.as_mut_ptr();
                    sopi_stream_process(s, q, q, x.len())
                } else {
                    sopi_stream_process(s, x.as_ptr(), out.as_mut_ptr(), x.len())
                };
                assert_eq!(code, SOPI_ERR_NON_FINITE);
                let msg = last_error();
                assert!(msg.contains("element 280"), "{n_ops} {in_place}: {msg}");
                let mut got = vec![0.0; n];
                sopi_stream_get_state(s, got.as_mut_ptr(), n);
                assert_eq!(
                    bits(&got),
                    bits(&want),
                    "{n_ops} operators, in place {in_place}"
                );
                sopi_stream_free(s);
            }
            sopi_stream_free(one);
            sopi_model_free(m);
        }
    }
}

#[test]
fn states_round_trip_and_are_checked() {
    let v = signal(500);
    let want = play().simulate(&v).unwrap();
    unsafe {
        let m = from_json(PLAY);
        let s = sopi_stream_new(m);
        let n = sopi_stream_state_len(s);
        assert_eq!(n, sopi_model_state_len(m));
        let mut y = vec![0.0; v.len()];
        sopi_stream_process(s, v.as_ptr(), y.as_mut_ptr(), 200);
        let mut saved = vec![0.0; n];
        assert_eq!(sopi_stream_get_state(s, saved.as_mut_ptr(), n), SOPI_OK);
        // wrong lengths
        let mut short = vec![0.0; n - 1];
        assert_eq!(
            sopi_stream_get_state(s, short.as_mut_ptr(), n - 1),
            SOPI_ERR_LENGTH
        );
        assert_eq!(
            sopi_stream_set_state(s, short.as_ptr(), n - 1),
            SOPI_ERR_LENGTH
        );
        // a NaN in the state is refused, the stream keeps its own
        let mut bad = saved.clone();
        bad[1] = f64::NAN;
        assert_eq!(
            sopi_stream_set_state(s, bad.as_ptr(), n),
            SOPI_ERR_NON_FINITE
        );
        // continue in a second stream from the saved state: the same samples
        let s2 = sopi_stream_new(m);
        assert_eq!(sopi_stream_set_state(s2, saved.as_ptr(), n), SOPI_OK);
        let rest = &v[200..];
        let mut y2 = vec![0.0; rest.len()];
        sopi_stream_process(s2, rest.as_ptr(), y2.as_mut_ptr(), rest.len());
        sopi_stream_process(s, rest.as_ptr(), y[200..].as_mut_ptr(), rest.len());
        assert_eq!(bits(&y2), bits(&want[200..]));
        assert_eq!(bits(&y), bits(&want));
        // reset returns to the zero state
        assert_eq!(sopi_stream_reset(s2), SOPI_OK);
        assert_eq!(sopi_stream_get_state(s2, saved.as_mut_ptr(), n), SOPI_OK);
        assert_eq!(saved, vec![0.0; n]);
        sopi_stream_free(s);
        sopi_stream_free(s2);
        sopi_model_free(m);
    }
}

#[test]
fn a_state_whose_outputs_disagree_with_its_memory_stack_is_refused() {
    // 64 operators run on the memory stack: an edited operator output was accepted and
    // then ignored (the next output -2.25 where the state said -2.17)
    let r: Vec<f64> = (1..=64).map(f64::from).collect();
    let p = vec![0.01; 64];
    unsafe {
        let m = sopi_model_play_new(r.as_ptr(), p.as_ptr(), 64, 1.0);
        assert!(!m.is_null(), "{}", last_error());
        let s = sopi_stream_new(m);
        let v = [30.0, -30.0];
        let mut y = [0.0; 2];
        assert_eq!(
            sopi_stream_process(s, v.as_ptr(), y.as_mut_ptr(), 2),
            SOPI_OK
        );
        let n = sopi_stream_state_len(s);
        let mut saved = vec![0.0; n];
        assert_eq!(sopi_stream_get_state(s, saved.as_mut_ptr(), n), SOPI_OK);
        assert_eq!(sopi_stream_set_state(s, saved.as_ptr(), n), SOPI_OK);
        saved[40] = 8.0;
        assert_eq!(
            sopi_stream_set_state(s, saved.as_ptr(), n),
            SOPI_ERR_PARAMETER
        );
        assert!(last_error().contains("memory stack"), "{}", last_error());
        sopi_stream_free(s);
        sopi_model_free(m);
    }
}

#[test]
fn models_from_arrays_series_compensators_and_clip_counts() {
    let v = signal(2000);
    unsafe {
        let (r, p) = ([0.0, 0.5, 1.25, 3.0], [0.7, 0.2, 0.125, 0.05]);
        let plant = sopi_model_play_new(r.as_ptr(), p.as_ptr(), 4, 0.3);
        assert!(!plant.is_null());
        let comp = sopi_model_compensator(plant);
        assert_eq!(
            CStr::from_ptr(sopi_model_kind(comp)).to_str().unwrap(),
            "stop"
        );
        let limits = sopi_model_limits_new(-3.0, 3.0, f64::INFINITY);
        let parts = [comp.cast_const(), limits.cast_const(), plant.cast_const()];
        let chain = sopi_model_series_new(parts.as_ptr(), 3);
        assert!(!chain.is_null(), "{}", last_error());
        // the same chain in the core
        let core_plant = Model::Play(play());
        let core_comp = core_plant.compensator(Default::default()).unwrap();
        let core = Model::Series(
            Series::new(vec![
                core_comp,
                Model::Limits(Limits::new(-3.0, 3.0, None).unwrap()),
                core_plant,
            ])
            .unwrap(),
        );
        let want = core.simulate(&v).unwrap();
        let s = sopi_stream_new(chain);
        let mut y = vec![0.0; v.len()];
        assert_eq!(
            sopi_stream_process(s, v.as_ptr(), y.as_mut_ptr(), v.len()),
            SOPI_OK
        );
        assert_eq!(bits(&y), bits(&want));
        // the clip count is that of the core's state
        let mut state = core.zero_state();
        core.simulate_into(&v, &mut state, &mut vec![0.0; v.len()])
            .unwrap();
        let mut count = u64::MAX;
        assert_eq!(sopi_stream_clipped(s, &mut count), SOPI_OK);
        assert_eq!(count as f64, core.clipped(&state));
        assert!(count > 0, "the test signal should leave the rails");
        sopi_stream_reset(s);
        sopi_stream_clipped(s, &mut count);
        assert_eq!(count, 0);

        // limits have no compensator; bad parameters are errors
        assert!(sopi_model_compensator(limits).is_null());
        expect_error(SOPI_ERR_NOT_INVERTIBLE);
        assert!(sopi_model_limits_new(1.0, 0.0, f64::INFINITY).is_null());
        expect_error(SOPI_ERR_PARAMETER);
        assert!(sopi_model_limits_new(0.0, 1.0, 0.0).is_null());
        assert!(sopi_model_limits_new(0.0, 1.0, f64::NAN).is_null());
        assert!(sopi_model_offset_new(f64::NAN).is_null());
        expect_error(SOPI_ERR_NON_FINITE);
        assert!(sopi_model_series_new(parts.as_ptr(), 0).is_null());
        let neg = [-1.0];
        assert!(sopi_model_stop_new(neg.as_ptr(), neg.as_ptr(), 1, 0.0).is_null());
        expect_error(SOPI_ERR_PARAMETER);
        // an empty play model (n = 0, no arrays) is y = q v
        let linear = sopi_model_play_new(null(), null(), 0, 2.0);
        let s2 = sopi_stream_new(linear);
        let mut out = 0.0;
        sopi_stream_step(s2, 1.5, &mut out);
        assert_eq!(out, 3.0);
        let off = sopi_model_offset_new(0.25);
        assert_eq!(sopi_model_state_len(off), 0);
        for m in [plant, comp, limits, chain, linear, off] {
            sopi_model_free(m);
        }
        sopi_stream_free(s);
        sopi_stream_free(s2);
    }
}

#[test]
fn errors_are_per_thread() {
    let m = from_json("not json");
    assert!(m.is_null());
    let here = expect_error(SOPI_ERR_FORMAT);
    std::thread::spawn(|| {
        assert_eq!(sopi_last_error_code(), SOPI_OK);
        assert!(sopi_model_offset_new(f64::NAN).is_null());
        assert_eq!(sopi_last_error_code(), SOPI_ERR_NON_FINITE);
    })
    .join()
    .unwrap();
    assert_eq!(last_error(), here);
    // success leaves the last error as it was
    let off = sopi_model_offset_new(1.0);
    assert_eq!(last_error(), here);
    unsafe { sopi_model_free(off) };
}
