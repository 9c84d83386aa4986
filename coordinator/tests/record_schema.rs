//! The JSON messages of `/tfsi/iteration` and `/tfsi/step` validate
//! against the JSON schemas recorded with them, read from the file with the
//! mcap crate (not our reader).

mod record_common;

use record_common::*;
use serde_json::Value;

/// Check `v` against the JSON-schema subset our schemas use: `type` (one
/// name or a list), `required`, `properties`, `items`,
/// `additionalProperties`, `minimum`. Returns the first violation.
fn validate(schema: &Value, v: &Value, at: &str) -> Result<(), String> {
    if let Some(t) = schema.get("type") {
        let types: Vec<&str> = match t {
            Value::String(s) => vec![s.as_str()],
            Value::Array(a) => a.iter().map(|x| x.as_str().unwrap()).collect(),
            _ => return Err(format!("{at}: bad type keyword {t}")),
        };
        let ok = types.iter().any(|t| match *t {
            "object" => v.is_object(),
            "array" => v.is_array(),
            "string" => v.is_string(),
            "boolean" => v.is_boolean(),
            "null" => v.is_null(),
            "number" => v.is_number(),
            "integer" => v.is_u64() || v.is_i64(),
            other => panic!("schema type {other} not handled"),
        });
        if !ok {
            return Err(format!("{at}: {v} is not of type {types:?}"));
        }
    }
    if let (Some(min), Some(x)) = (schema.get("minimum").and_then(Value::as_f64), v.as_f64()) {
        if x < min {
            return Err(format!("{at}: {x} < minimum {min}"));
        }
    }
    if let Some(obj) = v.as_object() {
        if let Some(req) = schema.get("required").and_then(Value::as_array) {
            for k in req {
                let k = k.as_str().unwrap();
                if !obj.contains_key(k) {
                    return Err(format!("{at}: required key `{k}` missing"));
                }
            }
        }
        let props = schema.get("properties").and_then(Value::as_object);
        for (k, x) in obj {
            match props.and_then(|p| p.get(k)) {
                Some(s) => validate(s, x, &format!("{at}.{k}"))?,
                None => {
                    if let Some(extra) = schema.get("additionalProperties") {
                        validate(extra, x, &format!("{at}.{k}"))?;
                    }
                }
            }
        }
    }
    if let (Some(items), Some(arr)) = (schema.get("items"), v.as_array()) {
        for (i, x) in arr.iter().enumerate() {
            validate(items, x, &format!("{at}[{i}]"))?;
        }
    }
    Ok(())
}

#[test]
fn iteration_and_step_messages_validate_against_their_schemas() {
    let dir = dir("record_schema");
    let (run, rec) = write_run(&dir, None);
    rec.unwrap().finish().unwrap();
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();

    let mut counts = [0usize; 2];
    let mut saw_null = false;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let k = match m.channel.topic.as_str() {
            "/tfsi/iteration" => 0,
            "/tfsi/step" => 1,
            _ => continue,
        };
        counts[k] += 1;
        assert_eq!(m.channel.message_encoding, "json");
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("a JSON channel has a schema");
        assert_eq!(schema.encoding, "jsonschema");
        assert_eq!(schema.name, ["tfsi.IterationRecord", "tfsi.StepRecord"][k]);
        let schema: Value = serde_json::from_slice(&schema.data).unwrap();
        let msg: Value = serde_json::from_slice(&m.data).unwrap();
        validate(&schema, &msg, &m.channel.topic).unwrap();
        saw_null |= msg["residuals"]
            .as_array()
            .unwrap()
            .iter()
            .any(|r| r["relative"].is_null());

        // The validator is not a rubber stamp: it catches a missing key
        // and a wrong type in the same message.
        let mut missing = msg.clone();
        missing.as_object_mut().unwrap().remove("converged");
        assert!(validate(&schema, &missing, "x")
            .unwrap_err()
            .contains("converged"));
        let mut wrong = msg.clone();
        wrong["step"] = Value::String("3".into());
        assert!(validate(&schema, &wrong, "x").is_err());
        let mut wrong = msg.clone();
        wrong["residuals"][0]["absolute"] = Value::Bool(true);
        assert!(validate(&schema, &wrong, "x").is_err());
        let mut wrong = msg.clone();
        wrong["timings"]["fluid"] = Value::String("fast".into());
        assert!(validate(&schema, &wrong, "x").is_err());
    }
    assert_eq!(counts, [run.iterations.len(), run.steps.len()]);
    // The NaN residual of the fixture travels as null, which the schema allows.
    assert!(saw_null);
}

#[test]
fn field_and_mesh_channels_name_their_participant_and_field() {
    let dir = dir("record_channels");
    let (_run, rec) = write_run(&dir, None);
    rec.unwrap().finish().unwrap();
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    type Topic = (String, String, Vec<(String, String)>);
    let mut topics: Vec<Topic> = summary
        .channels
        .values()
        .map(|c| {
            (
                c.topic.clone(),
                c.message_encoding.clone(),
                c.metadata.clone().into_iter().collect(),
            )
        })
        .collect();
    topics.sort();
    let meta = |p: &str, f: Option<&str>| {
        let mut v = vec![("participant".to_string(), p.to_string())];
        if let Some(f) = f {
            v.insert(0, ("field".to_string(), f.to_string()));
        }
        v
    };
    let field = |p: &str, f: &str| {
        (
            format!("/tfsi/fields/{p}/{f}"),
            "tfsi.field.v1".to_string(),
            meta(p, Some(f)),
        )
    };
    let expected = vec![
        ("/tfsi/config".to_string(), "toml".to_string(), vec![]),
        field("fluid", "solid_fraction"),
        field("fluid", "temperature"),
        field("fluid", "velocity"),
        field("solid", "displacement"),
        field("solid", "temperature"),
        ("/tfsi/iteration".to_string(), "json".to_string(), vec![]),
        (
            "/tfsi/mesh/fluid".to_string(),
            "tfsi.mesh.v1".to_string(),
            meta("fluid", None),
        ),
        (
            "/tfsi/mesh/solid".to_string(),
            "tfsi.mesh.v1".to_string(),
            meta("solid", None),
        ),
        ("/tfsi/step".to_string(), "json".to_string(), vec![]),
    ];
    assert_eq!(topics, expected);
}
