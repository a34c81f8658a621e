//! sopi's JSON files as core models: what Python's `Model.save` (schema "sopi-model")
//! and `Fit.save` (schema "sopi-fit") write, read with the field names and defaults of
//! Python's readers (`python/sopi/models.py` and each family module's `_read`), so that a
//! file means the same model in C as in Python. Unknown fields are ignored, as there.

use std::borrow::Cow;

use sopi_core::envelope::Envelope;
use sopi_core::CreepOn;
use sopi_core::{
    BoucWen, Creep, DeadZone, Delay, Generalized, Kp, Limits, Model, ModifiedPlay, Offset,
    PlayModel, Preisach, RatePlay, Series, StopModel, Tolerance,
};

use crate::error::{FfiError, SOPI_ERR_UNSUPPORTED};
use crate::json::{self, Value};

const MODEL_SCHEMA: &str = "sopi-model";
const FIT_SCHEMA: &str = "sopi-fit";
const VERSION: f64 = 1.0;

/// Every model type this reader knows (all that Python writes).
const TYPES: &str = "PlayModel, StopModel, Series, Limits, Offset, Delay, CreepModel, \
                     CreepCompensator, BoucWenModel, \
                     BoucWenCompensator, GeneralizedPlayModel, GeneralizedStopModel, \
                     GeneralizedCompensator, ModifiedPlayModel, ModifiedCompensator, \
                     RateDependentPlayModel, RateDependentCompensator, PreisachModel, \
                     PreisachCompensator, KPModel, KPCompensator";

type Result<T> = std::result::Result<T, FfiError>;

/// The model a sopi model or fit file describes. A fit becomes the map it predicts,
/// output_offset + model(x - input_offset): Offset(-input_offset), the model, then
/// Offset(output_offset), zero offsets left out (for a fitted compensator, the command
/// path).
pub fn read(bytes: &[u8]) -> Result<Model> {
    let root = json::parse(bytes).map_err(|e| FfiError::format(e.to_string()))?;
    let obj = Obj::new(&root, Cow::Borrowed("file"))?;
    match obj.str("schema")? {
        MODEL_SCHEMA => {
            obj.version()?;
            model(&obj, None)
        }
        FIT_SCHEMA => {
            obj.version()?;
            fit(&obj)
        }
        other => Err(FfiError::format(format!(
            "not a sopi file: schema is {other:?}, expected \"{MODEL_SCHEMA}\" or \"{FIT_SCHEMA}\""
        ))),
    }
}

fn fit(obj: &Obj<'_>) -> Result<Model> {
    let kind = match obj.get("kind") {
        None => "plant",
        Some(_) => obj.str("kind")?,
    };
    if kind != "plant" && kind != "compensator" {
        return Err(obj.bad(format!(
            "field \"kind\" must be \"plant\" or \"compensator\", got {kind:?}"
        )));
    }
    // a rate-dependent model saved without its sample rate runs at the fit's
    let fs = obj.opt_number("fs")?;
    let inner = Obj::new(obj.field("model")?, Cow::Borrowed("file.model"))?;
    if inner.str("schema")? != MODEL_SCHEMA {
        return Err(inner.bad(format!("must have schema \"{MODEL_SCHEMA}\"")));
    }
    inner.version()?;
    let m = model(&inner, fs)?;
    if kind == "plant" && matches!(m, Model::Series(_)) {
        return Err(inner.bad("a fitted plant is a single model, not a series".into()));
    }
    let (input, output) = (obj.number("input_offset")?, obj.number("output_offset")?);
    let lag = match obj.get("lag") {
        None => 0,
        Some(_) => obj.count("lag")?,
    };
    let mut stages = Vec::with_capacity(4);
    if input != 0.0 {
        stages.push(Model::Offset(Offset::new(-input)?));
    }
    if lag > 0 {
        stages.push(Model::Delay(Delay::new(lag)?));
    }
    stages.push(m);
    if output != 0.0 {
        stages.push(Model::Offset(Offset::new(output)?));
    }
    if stages.len() == 1 {
        return Ok(stages.pop().expect("one stage"));
    }
    Ok(Model::Series(Series::new(stages)?))
}

/// The model of one `to_dict` object (its "type" says which), `fs` the sample rate for a
/// rate-dependent model that has none of its own.
fn model(obj: &Obj<'_>, fs: Option<f64>) -> Result<Model> {
    let ty = obj.str("type")?;
    let m = match ty {
        "PlayModel" => Model::Play(play(obj)?),
        "StopModel" => {
            let (s, g, q) = operators(obj)?;
            Model::Stop(StopModel::new(s, g, q)?)
        }
        "Series" => {
            let items = obj.array("models")?;
            let stages = items
                .iter()
                .enumerate()
                .map(|(i, v)| {
                    let stage = Obj::new(v, Cow::Owned(format!("{}.models[{i}]", obj.path)))?;
                    model(&stage, fs)
                })
                .collect::<Result<Vec<_>>>()?;
            Model::Series(Series::new(stages)?)
        }
        "Limits" => Model::Limits(Limits::new(
            obj.number("lo")?,
            obj.number("hi")?,
            obj.opt_number("slew")?,
        )?),
        "Offset" => Model::Offset(Offset::new(obj.number("c")?)?),
        "Delay" => Model::Delay(Delay::new(obj.count("k")?)?),
        "CreepModel" | "CreepCompensator" => {
            let rate = obj.number("fs")?;
            // a rate-dependent hysteresis part without its own rate runs at the lags'
            let h = model(&obj.object("hysteresis")?, Some(rate))?;
            if let Model::RateDependent(r) = &h {
                if r.fs() != rate {
                    return Err(obj.bad(format!(
                        "the rate-dependent hysteresis runs at {} Hz and the creep lags at \
                         \"fs\" = {rate} Hz: one model has one sample rate",
                        r.fs()
                    )));
                }
            }
            let on = creep_on(obj, &h)?;
            let creep = Creep::with(
                h,
                obj.numbers("weights")?,
                obj.numbers("time_constants")?,
                rate,
                on,
            )?;
            match ty {
                "CreepModel" => Model::Creep(creep),
                _ => Model::CreepInverse(creep.compensator(tolerance(obj)?)?),
            }
        }
        "BoucWenModel" | "BoucWenCompensator" => {
            let plant = BoucWen::new(
                obj.number("d")?,
                obj.number("alpha")?,
                obj.number("beta")?,
                obj.number("gamma")?,
            )?;
            let plant = Model::BoucWen(plant);
            match ty {
                "BoucWenModel" => plant,
                _ => plant.compensator(tolerance(obj)?)?,
            }
        }
        "GeneralizedPlayModel" => {
            let (inner, lo, hi) = generalized_parts(obj, "PlayModel")?;
            let (r, p, q) = operators(&inner)?;
            Model::Generalized(Generalized::new(PlayModel::new(r, p, q)?, lo, hi)?)
        }
        "GeneralizedStopModel" => {
            let (inner, lo, hi) = generalized_parts(obj, "StopModel")?;
            let (s, g, q) = operators(&inner)?;
            Model::GeneralizedStop(Generalized::new(StopModel::new(s, g, q)?, lo, hi)?)
        }
        "GeneralizedCompensator" => {
            let plant = obj.nested("plant", "GeneralizedPlayModel")?;
            let (inner, lo, hi) = generalized_parts(&plant, "PlayModel")?;
            let (r, p, q) = operators(&inner)?;
            let plant = Generalized::new(PlayModel::new(r, p, q)?, lo, hi)?;
            Model::GeneralizedInverse(plant.compensator()?)
        }
        "ModifiedPlayModel" => Model::Modified(modified(obj)?),
        "ModifiedCompensator" => {
            let model = obj.nested("model", "ModifiedPlayModel")?;
            Model::ModifiedInverse(modified(&model)?.compensator()?)
        }
        "RateDependentPlayModel" | "RateDependentCompensator" => {
            let (r, p, q) = operators(obj)?;
            let rate = match obj.opt_number("fs")?.or(fs) {
                Some(rate) => rate,
                None => {
                    return Err(obj.bad(format!(
                        "a {ty} without a sample rate: the file gives no \"fs\" (save the \
                         model with one, sopi's m.at(fs), or save the fit, which has it)"
                    )))
                }
            };
            let plant =
                Model::RateDependent(RatePlay::new(r, p, q, obj.number("rate_gain")?, rate)?);
            match ty {
                "RateDependentPlayModel" => plant,
                _ => plant.compensator(Tolerance::default())?,
            }
        }
        "PreisachModel" => Model::Preisach(preisach(obj)?),
        "PreisachCompensator" => {
            let plant = Model::Preisach(preisach(&obj.nested("plant", "PreisachModel")?)?);
            plant.compensator(tolerance(obj)?)?
        }
        "KPModel" => Model::Kp(kp(obj)?),
        "KPCompensator" => {
            let plant = Model::Kp(kp(&obj.nested("plant", "KPModel")?)?);
            plant.compensator(tolerance(obj)?)?
        }
        other => {
            return Err(FfiError::new(
                SOPI_ERR_UNSUPPORTED,
                format!(
                    "{}: unknown model type {other:?} (the C interface reads {TYPES})",
                    obj.path
                ),
            ))
        }
    };
    Ok(m)
}

/// (thresholds, weights, q) of a play or stop model's fields.
fn operators(obj: &Obj<'_>) -> Result<(Vec<f64>, Vec<f64>, f64)> {
    Ok((
        obj.numbers("thresholds")?,
        obj.numbers("weights")?,
        obj.number("q")?,
    ))
}

fn play(obj: &Obj<'_>) -> Result<PlayModel> {
    let (r, p, q) = operators(obj)?;
    Ok(PlayModel::new(r, p, q)?)
}

/// What a creep model's lags follow: field "on", "input" when absent (files before it,
/// which held no hysteresis part `h` without a linear term in its input).
fn creep_on(obj: &Obj<'_>, h: &Model) -> Result<CreepOn> {
    match obj.opt_str("on")? {
        None if matches!(h, Model::Modified(_) | Model::Generalized(_)) => Err(obj.bad(format!(
            "a file without the field \"on\" holds lags of the input, which a {:?} model \
             does not take: a file of lags after the hysteresis says \"on\": \"output\"",
            h.kind()
        ))),
        None | Some("input") => Ok(CreepOn::Input),
        Some("output") => Ok(CreepOn::Output),
        Some(other) => Err(obj.bad(format!(
            "field \"on\" must be \"input\" or \"output\", got {other:?}"
        ))),
    }
}

fn modified(obj: &Obj<'_>) -> Result<ModifiedPlay> {
    let plant = play(&obj.nested("plant", "PlayModel")?)?;
    let zone = DeadZone::new(obj.numbers("thresholds")?, obj.numbers("weights")?)?;
    Ok(ModifiedPlay::new(plant, zone))
}

fn preisach(obj: &Obj<'_>) -> Result<Preisach> {
    Ok(Preisach::new(
        &obj.numbers("grid")?,
        &obj.numbers("weights")?,
        obj.number("q")?,
    )?)
}

fn kp(obj: &Obj<'_>) -> Result<Kp> {
    Ok(Kp::new(
        obj.numbers("grid")?,
        obj.numbers("weights")?,
        obj.number("a")?,
        obj.number("q")?,
    )?)
}

/// A numerical compensator's (tol, max_iter), defaults 0 and 100 as in Python.
fn tolerance(obj: &Obj<'_>) -> Result<Tolerance> {
    let tol = obj.opt_number("tol")?.unwrap_or(0.0);
    let max_iter = match obj.get("max_iter") {
        None => 100,
        Some(v) => match obj.integer("max_iter", v)? {
            x if (1.0..=f64::from(u32::MAX)).contains(&x) => x as u32,
            x => {
                return Err(obj.bad(format!(
                    "field \"max_iter\" must be a whole number from 1 to {}, got {x}",
                    u32::MAX
                )))
            }
        },
    };
    Ok(Tolerance::new(tol, max_iter)?)
}

/// (the inner PI model's object, of type `inner`, rising envelope, falling envelope).
fn generalized_parts<'a>(obj: &Obj<'a>, inner: &str) -> Result<(Obj<'a>, Envelope, Envelope)> {
    Ok((
        obj.nested("inner", inner)?,
        envelope(&obj.object("rising")?)?,
        envelope(&obj.object("falling")?)?,
    ))
}

fn envelope(obj: &Obj<'_>) -> Result<Envelope> {
    let e = match obj.str("type")? {
        "Linear" => Envelope::linear(obj.number("k")?, obj.number("c")?),
        "Tanh" => Envelope::tanh(
            obj.number("a0")?,
            obj.number("a1")?,
            obj.number("a2")?,
            obj.number("a3")?,
        ),
        "Table" => Envelope::table(obj.numbers("x")?, obj.numbers("y")?),
        other => {
            return Err(FfiError::new(
                SOPI_ERR_UNSUPPORTED,
                format!(
                    "{}: unknown envelope type {other:?} (the C interface reads Linear, Tanh, \
                     Table)",
                    obj.path
                ),
            ))
        }
    };
    Ok(e?)
}

/// A JSON object with its place in the file, for messages that say where a field is.
struct Obj<'a> {
    value: &'a Value,
    path: Cow<'static, str>,
}

impl<'a> Obj<'a> {
    fn new(value: &'a Value, path: Cow<'static, str>) -> Result<Self> {
        match value {
            Value::Object(_) => Ok(Self { value, path }),
            other => Err(FfiError::format(format!(
                "{path} must be a JSON object, got {}",
                other.kind()
            ))),
        }
    }

    fn bad(&self, message: String) -> FfiError {
        FfiError::format(format!("{}: {message}", self.path))
    }

    fn get(&self, key: &str) -> Option<&'a Value> {
        self.value.get(key)
    }

    fn field(&self, key: &str) -> Result<&'a Value> {
        self.get(key)
            .ok_or_else(|| self.bad(format!("lacks the field {key:?}")))
    }

    fn wrong(&self, key: &str, expected: &str, got: &Value) -> FfiError {
        self.bad(format!(
            "field {key:?} must be {expected}, got {}",
            got.kind()
        ))
    }

    fn str(&self, key: &str) -> Result<&'a str> {
        match self.field(key)? {
            Value::String(s) => Ok(s),
            other => Err(self.wrong(key, "a string", other)),
        }
    }

    /// A string, or `None` when the field is missing.
    fn opt_str(&self, key: &str) -> Result<Option<&'a str>> {
        match self.get(key) {
            None => Ok(None),
            Some(_) => self.str(key).map(Some),
        }
    }

    fn number(&self, key: &str) -> Result<f64> {
        match self.field(key)? {
            Value::Number(x) | Value::Integer(x) => Ok(*x),
            other => Err(self.wrong(key, "a number", other)),
        }
    }

    /// A number, or `None` when the field is missing or null.
    /// A non-negative integer field (a count of samples).
    fn count(&self, key: &str) -> Result<usize> {
        let x = self.integer(key, self.field(key)?)?;
        if !(0.0..=1e15).contains(&x) {
            return Err(self.bad(format!("field {key:?} must be a count, got {x}")));
        }
        Ok(x as usize)
    }

    /// An integer, written as one (`3`, not `3.0`), as Python's reader wants it.
    fn integer(&self, key: &str, value: &Value) -> Result<f64> {
        match value {
            Value::Integer(x) => Ok(*x),
            other => Err(self.wrong(key, "an integer", other)),
        }
    }

    fn opt_number(&self, key: &str) -> Result<Option<f64>> {
        match self.get(key) {
            None | Some(Value::Null) => Ok(None),
            Some(Value::Number(x) | Value::Integer(x)) => Ok(Some(*x)),
            Some(other) => Err(self.wrong(key, "a number or null", other)),
        }
    }

    fn array(&self, key: &str) -> Result<&'a [Value]> {
        match self.field(key)? {
            Value::Array(items) => Ok(items),
            other => Err(self.wrong(key, "an array", other)),
        }
    }

    fn numbers(&self, key: &str) -> Result<Vec<f64>> {
        self.array(key)?
            .iter()
            .enumerate()
            .map(|(i, v)| match v {
                Value::Number(x) | Value::Integer(x) => Ok(*x),
                other => Err(self.bad(format!(
                    "field {key:?} must hold numbers, but element {i} is {}",
                    other.kind()
                ))),
            })
            .collect()
    }

    fn object(&self, key: &str) -> Result<Obj<'a>> {
        let path = Cow::Owned(format!("{}.{key}", self.path));
        Obj::new(self.field(key)?, path)
    }

    /// The object in field `key`, whose "type", where it has one, must be `expected`
    /// (as Python's reader has it): a file that says another model is not read as this
    /// one, its other fields dropped.
    fn nested(&self, key: &str, expected: &str) -> Result<Obj<'a>> {
        let inner = self.object(key)?;
        match inner.get("type") {
            None => Ok(inner),
            Some(Value::String(t)) if t == expected => Ok(inner),
            Some(other) => Err(self.bad(format!(
                "field {key:?} must hold a {expected}, got type {}",
                match other {
                    Value::String(t) => format!("{t:?}"),
                    other => other.kind().to_string(),
                }
            ))),
        }
    }

    /// The schema version must be 1 (the only one there is).
    fn version(&self) -> Result<()> {
        match self.get("version") {
            Some(Value::Integer(v)) if *v == VERSION => Ok(()),
            Some(Value::Number(v) | Value::Integer(v)) => Err(self.bad(format!(
                "unsupported version {v:?} (this sopi reads version 1)"
            ))),
            Some(other) => Err(self.wrong("version", "a number", other)),
            None => Err(self.bad("lacks the field \"version\"".into())),
        }
    }
}
