//! sopi's files, as Python writes them, read into the same core models that the
//! parameters build directly (the core's models compare by value).

use sopi::error::{SOPI_ERR_FORMAT, SOPI_ERR_UNSUPPORTED};
use sopi::schema::read;
use sopi_core::envelope::Envelope;
use sopi_core::{
    BoucWen, DeadZone, Generalized, Kp, Limits, Model, ModifiedPlay, Offset, PlayModel, Preisach,
    RatePlay, Series, StopModel, Tolerance,
};

fn model_file(body: &str) -> String {
    format!("{{\n \"schema\": \"sopi-model\",\n \"version\": 1,\n {body}\n}}")
}

fn ok(text: &str) -> Model {
    read(text.as_bytes()).unwrap_or_else(|e| panic!("{text}\n{e}"))
}

fn err(text: &str) -> (i32, String) {
    match read(text.as_bytes()) {
        Ok(m) => panic!("{text} read as {m:?}"),
        Err(e) => (e.code(), e.to_string()),
    }
}

const PLAY: &str = r#""type": "PlayModel", "thresholds": [0.0, 3.548, 7.096], "weights": [0.097, 0.0861, 0.0765], "q": 0.65"#;

fn play() -> PlayModel {
    PlayModel::new(vec![0.0, 3.548, 7.096], vec![0.097, 0.0861, 0.0765], 0.65).unwrap()
}

#[test]
fn play_stop_series_limits_offset() {
    assert_eq!(ok(&model_file(PLAY)), Model::Play(play()));
    let stop = model_file(
        r#""type": "StopModel", "thresholds": [1.5, 2.5], "weights": [-0.25, 1e-05], "q": 1.25"#,
    );
    assert_eq!(
        ok(&stop),
        Model::Stop(StopModel::new(vec![1.5, 2.5], vec![-0.25, 1e-5], 1.25).unwrap())
    );
    let series = model_file(&format!(
        r#""type": "Series", "models": [{{"type": "Offset", "c": -0.5}}, {{{PLAY}}},
        {{"type": "Limits", "lo": -10.0, "hi": 12.5, "slew": null}},
        {{"type": "Limits", "lo": 0.0, "hi": 1.0, "slew": 0.01}}]"#
    ));
    let want = Series::new(vec![
        Model::Offset(Offset::new(-0.5).unwrap()),
        Model::Play(play()),
        Model::Limits(Limits::new(-10.0, 12.5, None).unwrap()),
        Model::Limits(Limits::new(0.0, 1.0, Some(0.01)).unwrap()),
    ])
    .unwrap();
    assert_eq!(ok(&series), Model::Series(want));
    // Python's reader takes a missing slew as none
    let limits = model_file(r#""type": "Limits", "lo": -1, "hi": 1"#);
    assert_eq!(
        ok(&limits),
        Model::Limits(Limits::new(-1.0, 1.0, None).unwrap())
    );
}

#[test]
fn every_other_family_and_its_compensator() {
    let tol = Tolerance::default();
    let bw = r#""d": 1.5, "alpha": 0.4, "beta": 0.03, "gamma": 0.01"#;
    let plant = Model::BoucWen(BoucWen::new(1.5, 0.4, 0.03, 0.01).unwrap());
    assert_eq!(
        ok(&model_file(&format!(r#""type": "BoucWenModel", {bw}"#))),
        plant
    );
    assert_eq!(
        ok(&model_file(&format!(
            r#""type": "BoucWenCompensator", {bw}"#
        ))),
        plant.compensator(tol).unwrap()
    );

    let rate = r#""thresholds": [0.0, 1.0], "weights": [0.5, 0.25], "q": 0.8, "rate_gain": 0.001, "fs": 200.0"#;
    let plant = Model::RateDependent(
        RatePlay::new(vec![0.0, 1.0], vec![0.5, 0.25], 0.8, 0.001, 200.0).unwrap(),
    );
    assert_eq!(
        ok(&model_file(&format!(
            r#""type": "RateDependentPlayModel", {rate}"#
        ))),
        plant
    );
    assert_eq!(
        ok(&model_file(&format!(
            r#""type": "RateDependentCompensator", {rate}"#
        ))),
        plant.compensator(tol).unwrap()
    );

    let grid = r#""grid": [-1.0, 0.0, 1.0], "weights": [0.1, 0.2, 0.3, 0.05, 0.15, 0.25]"#;
    let (g, w) = (vec![-1.0, 0.0, 1.0], vec![0.1, 0.2, 0.3, 0.05, 0.15, 0.25]);
    let plant = Model::Preisach(Preisach::new(&g, &w, 0.5).unwrap());
    let p = format!(r#"{{"type": "PreisachModel", {grid}, "q": 0.5}}"#);
    assert_eq!(ok(&model_file(&p[1..p.len() - 1])), plant);
    assert_eq!(
        ok(&model_file(&format!(
            r#""type": "PreisachCompensator", "plant": {p}"#
        ))),
        plant.compensator(tol).unwrap()
    );
    let loose = Tolerance::new(1e-3, 7).unwrap();
    assert_eq!(
        ok(&model_file(&format!(
            r#""type": "PreisachCompensator", "plant": {p}, "tol": 0.001, "max_iter": 7"#
        ))),
        plant.compensator(loose).unwrap()
    );

    let plant = Model::Kp(Kp::new(g.clone(), w.clone(), 0.25, 0.5).unwrap());
    let k = format!(r#"{{"type": "KPModel", {grid}, "a": 0.25, "q": 0.5}}"#);
    assert_eq!(ok(&model_file(&k[1..k.len() - 1])), plant);
    assert_eq!(
        ok(&model_file(&format!(
            r#""type": "KPCompensator", "plant": {k}, "tol": 0.0, "max_iter": 100"#
        ))),
        plant.compensator(tol).unwrap()
    );
    let (code, msg) = err(&model_file(&format!(
        r#""type": "KPCompensator", "plant": {k}, "tol": 0.0, "max_iter": 2.5"#
    )));
    assert_eq!(code, SOPI_ERR_FORMAT);
    assert!(msg.contains("max_iter"), "{msg}");

    let modified = format!(
        r#"{{"type": "ModifiedPlayModel", "plant": {{{PLAY}}}, "thresholds": [-1.0, 0.0, 2.0], "weights": [0.2, 1.0, 0.3]}}"#
    );
    let dz = DeadZone::new(vec![-1.0, 0.0, 2.0], vec![0.2, 1.0, 0.3]).unwrap();
    let plant = ModifiedPlay::new(play(), dz);
    assert_eq!(
        ok(&model_file(&modified[1..modified.len() - 1])),
        Model::Modified(plant.clone())
    );
    assert_eq!(
        ok(&model_file(&format!(
            r#""type": "ModifiedCompensator", "model": {modified}"#
        ))),
        Model::ModifiedInverse(plant.compensator().unwrap())
    );

    let envelopes = r#""rising": {"type": "Tanh", "a0": 10.0, "a1": 0.1, "a2": -0.05, "a3": 0.0},
        "falling": {"type": "Tanh", "a0": 10.0, "a1": 0.1, "a2": 0.05, "a3": 0.0}"#;
    let (lo, hi) = (
        Envelope::tanh(10.0, 0.1, -0.05, 0.0).unwrap(),
        Envelope::tanh(10.0, 0.1, 0.05, 0.0).unwrap(),
    );
    let gp = format!(r#"{{"type": "GeneralizedPlayModel", "inner": {{{PLAY}}}, {envelopes}}}"#);
    let plant = Generalized::new(play(), lo.clone(), hi.clone()).unwrap();
    assert_eq!(
        ok(&model_file(&gp[1..gp.len() - 1])),
        Model::Generalized(plant.clone())
    );
    assert_eq!(
        ok(&model_file(&format!(
            r#""type": "GeneralizedCompensator", "plant": {gp}"#
        ))),
        Model::GeneralizedInverse(plant.compensator().unwrap())
    );
    let stop = StopModel::new(vec![1.0], vec![0.5], 0.3).unwrap();
    let gs = model_file(
        r#""type": "GeneralizedStopModel", "inner": {"type": "StopModel", "thresholds": [1.0], "weights": [0.5], "q": 0.3},
        "rising": {"type": "Linear", "k": 1.0, "c": -0.5}, "falling": {"type": "Table", "x": [0.0, 1.0], "y": [0.5, 1.5]}"#,
    );
    let want = Generalized::new(
        stop,
        Envelope::linear(1.0, -0.5).unwrap(),
        Envelope::table(vec![0.0, 1.0], vec![0.5, 1.5]).unwrap(),
    )
    .unwrap();
    assert_eq!(ok(&gs), Model::GeneralizedStop(want));
    let (code, msg) = err(&gs.replace("\"Table\"", "\"Spline\""));
    assert_eq!(code, SOPI_ERR_UNSUPPORTED);
    assert!(msg.contains("Spline"), "{msg}");
}

#[test]
fn a_rate_dependent_model_needs_a_sample_rate() {
    let body = r#""type": "RateDependentPlayModel", "thresholds": [0.0], "weights": [0.5], "q": 0.8, "rate_gain": 0.001"#;
    let (code, msg) = err(&model_file(body));
    assert_eq!(code, SOPI_ERR_FORMAT);
    assert!(msg.contains("sample rate"), "{msg}");
    // a fit gives it its own
    let fit = format!(
        r#"{{"schema": "sopi-fit", "version": 1, "kind": "plant", "model": {}, "input_offset": 0.0, "output_offset": 0.0, "fs": 500.0}}"#,
        model_file(body)
    );
    let want = RatePlay::new(vec![0.0], vec![0.5], 0.8, 0.001, 500.0).unwrap();
    assert_eq!(ok(&fit), Model::RateDependent(want));
}

fn fit_file(kind: &str, model: &str, input: f64, output: f64) -> String {
    format!(
        r#"{{
 "schema": "sopi-fit", "version": 1, "kind": "{kind}",
 "model": {model},
 "input_offset": {input:?}, "output_offset": {output:?}, "fs": null,
 "input_range": [-1.0, 20.0], "output_range": [0.5, 14.0],
 "peak_percent_error": 1.2, "norm_percent_error": null
}}"#
    )
}

#[test]
fn fits_become_their_map_with_the_offsets() {
    let plant = model_file(PLAY);
    let m = ok(&fit_file("plant", &plant, 1.25, -3.5));
    let want = Series::new(vec![
        Model::Offset(Offset::new(-1.25).unwrap()),
        Model::Play(play()),
        Model::Offset(Offset::new(-3.5).unwrap()),
    ])
    .unwrap();
    assert_eq!(m, Model::Series(want));
    // zero offsets are left out
    assert_eq!(
        ok(&fit_file("plant", &plant, 0.0, 0.0)),
        Model::Play(play())
    );
    assert_eq!(
        ok(&fit_file("plant", &plant, 0.0, 2.0)),
        Model::Series(
            Series::new(vec![
                Model::Play(play()),
                Model::Offset(Offset::new(2.0).unwrap())
            ])
            .unwrap()
        )
    );
    // a fitted compensator (a command path, as `sopi compensate` writes it)
    let path = model_file(
        r#""type": "Series", "models": [{"type": "Offset", "c": 3.5}, {"type": "StopModel", "thresholds": [1.0], "weights": [0.5], "q": 0.3}, {"type": "Limits", "lo": -2.0, "hi": 21.0, "slew": null}]"#,
    );
    match ok(&fit_file("compensator", &path, 0.0, 0.0)) {
        Model::Series(s) => assert_eq!(s.stages().len(), 3),
        other => panic!("{other:?}"),
    }
    // a fit's kind defaults to plant, as in Python
    let no_kind = fit_file("plant", &plant, 0.0, 0.0).replace("\"kind\": \"plant\",", "");
    assert_eq!(ok(&no_kind), Model::Play(play()));
}

#[test]
fn bad_fits_are_errors_naming_the_problem() {
    let plant = model_file(PLAY);
    for (text, needle) in [
        (fit_file("both", &plant, 0.0, 0.0), "kind"),
        (
            fit_file("plant", &plant, 0.0, 0.0).replace("\"input_offset\": 0.0,", ""),
            "input_offset",
        ),
        (fit_file("plant", "3", 0.0, 0.0), "object"),
        (
            fit_file(
                "plant",
                &model_file(r#""type": "Series", "models": [{"type": "Offset", "c": 1.0}]"#),
                0.0,
                0.0,
            ),
            "single model",
        ),
        (
            fit_file("plant", &plant.replace("sopi-model", "sopi-fit"), 0.0, 0.0),
            "schema",
        ),
    ] {
        let (code, msg) = err(&text);
        assert_eq!(code, SOPI_ERR_FORMAT, "{msg}");
        assert!(msg.contains(needle), "{needle}: {msg}");
    }
}

#[test]
fn creep_files_with_and_without_the_placement() {
    use sopi_core::{Creep, CreepOn};
    let lags = r#""weights": [0.02, 0.03], "time_constants": [0.3, 4.0], "fs": 1000.0"#;
    let body =
        |ty: &str, on: &str| format!(r#""type": "{ty}", "hysteresis": {{{PLAY}}}, {lags}{on}"#);
    let creep = |on| {
        Creep::with(
            Model::Play(play()),
            vec![0.02, 0.03],
            vec![0.3, 4.0],
            1000.0,
            on,
        )
        .unwrap()
    };
    // files written before the field "on" hold lags of the input
    assert_eq!(
        ok(&model_file(&body("CreepModel", ""))),
        Model::Creep(creep(CreepOn::Input))
    );
    assert_eq!(
        ok(&model_file(&body("CreepModel", r#", "on": "input""#))),
        Model::Creep(creep(CreepOn::Input))
    );
    let out = creep(CreepOn::Output);
    assert_eq!(
        ok(&model_file(&body("CreepModel", r#", "on": "output""#))),
        Model::Creep(out.clone())
    );
    assert_eq!(
        ok(&model_file(&body(
            "CreepCompensator",
            r#", "on": "output""#
        ))),
        Model::CreepInverse(out.compensator(Default::default()).unwrap())
    );
    let (code, message) = err(&model_file(&body("CreepModel", r#", "on": "sideways""#)));
    assert_eq!(code, SOPI_ERR_FORMAT);
    assert!(message.contains("\"on\""), "{message}");
    // a modified model takes lags of its output only: a file without "on" names the field
    let zones = format!(
        r#""type": "ModifiedPlayModel", "plant": {{{PLAY}}}, "thresholds": [0.0], "weights": [1.0]"#
    );
    let modified = format!(r#""type": "CreepModel", "hysteresis": {{{zones}}}, {lags}"#);
    let (code, message) = err(&model_file(&modified));
    assert_ne!(code, 0);
    assert!(message.contains("without the field \"on\""), "{message}");
    assert!(ok(&model_file(&format!(r#"{modified}, "on": "output""#))).kind() == "creep");
}

#[test]
fn a_creep_file_of_another_family_and_its_sample_rate() {
    let rate = |fs: f64| {
        format!(
            r#""type": "RateDependentPlayModel", "thresholds": [0.0, 3.548], "weights": [0.097, 0.0861], "q": 0.65, "rate_gain": 1e-5, "fs": {fs}"#
        )
    };
    let body = |h: &str| {
        format!(
            r#""type": "CreepModel", "hysteresis": {{{h}}}, "weights": [0.02], "time_constants": [0.3], "fs": 1000.0, "on": "output""#
        )
    };
    let Model::Creep(m) = ok(&model_file(&body(&rate(1000.0)))) else {
        panic!("not a creep model")
    };
    assert_eq!(m.hysteresis().kind(), "rate-dependent");
    // the lags and the hysteresis run at one sample rate, as Python requires
    let (code, message) = err(&model_file(&body(&rate(700.0))));
    assert_eq!(code, SOPI_ERR_FORMAT);
    assert!(message.contains("one sample rate"), "{message}");
}
