//! Derived JSON Schemas, rewritten into the subset the Foxglove app parses.
//!
//! The app turns a channel's JSON Schema into message datatypes (for plots and message
//! paths) and refuses the channel when the schema uses anything beyond plain `object`
//! properties, `array` items and primitive types: no `$ref`, no `anyOf`, no `oneOf`
//! of objects, no `null`. schemars emits all of these for references, `Option` and
//! tagged enums, so the schema is rewritten: references are inlined, an `Option` is its
//! inner schema (a `None` field is left out of the JSON, never written as `null`), and
//! the variants of a tagged enum are merged into one object whose properties are the
//! union of theirs, the tag alone required. The result still validates every message
//! our types produce; it accepts some objects no variant would.

use serde_json::{json, Map, Value};

/// `schema` (a derived root schema) in the Foxglove-parsable subset, or why not.
pub(crate) fn foxglove_compatible(schema: &Value) -> Result<Value, String> {
    let empty = Map::new();
    let defs = schema
        .get("$defs")
        .and_then(Value::as_object)
        .unwrap_or(&empty);
    let mut simple = simplify(schema, defs, 0)?;
    if let (Some(out), Some(dialect)) = (simple.as_object_mut(), schema.get("$schema")) {
        out.insert("$schema".into(), dialect.clone());
    }
    Ok(simple)
}

/// Deeper than any of our types nest: a recursive type would be a bug.
const MAX_DEPTH: usize = 32;

fn simplify(node: &Value, defs: &Map<String, Value>, depth: usize) -> Result<Value, String> {
    if depth > MAX_DEPTH {
        return Err("schema nests too deep (recursive type?)".into());
    }
    let Some(object) = node.as_object() else {
        return Ok(node.clone());
    };
    if let Some(reference) = object.get("$ref").and_then(Value::as_str) {
        let name = reference.trim_start_matches("#/$defs/");
        let target = defs
            .get(name)
            .ok_or_else(|| format!("unresolved reference {reference}"))?;
        return with_description(simplify(target, defs, depth + 1)?, object);
    }
    if let Some(alternatives) = object.get("anyOf").and_then(Value::as_array) {
        let present: Vec<&Value> = alternatives.iter().filter(|a| !is_null_type(a)).collect();
        return match present.as_slice() {
            [only] => with_description(simplify(only, defs, depth + 1)?, object),
            _ => Err("anyOf with more than one non-null alternative".into()),
        };
    }
    let mut out = Map::new();
    for (key, value) in object {
        match key.as_str() {
            "$defs" | "$schema" | "oneOf" | "allOf" => {}
            "properties" => {
                let mut properties = Map::new();
                for (name, property) in value.as_object().into_iter().flatten() {
                    properties.insert(name.clone(), simplify(property, defs, depth + 1)?);
                }
                out.insert(key.clone(), Value::Object(properties));
            }
            "items" => {
                out.insert(key.clone(), simplify(value, defs, depth + 1)?);
            }
            "type" => {
                out.insert(key.clone(), without_null(value)?);
            }
            _ => {
                out.insert(key.clone(), value.clone());
            }
        }
    }
    let variants = object
        .get("oneOf")
        .into_iter()
        .chain(object.get("allOf"))
        .filter_map(Value::as_array)
        .flatten()
        .map(|v| simplify(v, defs, depth + 1))
        .collect::<Result<Vec<_>, _>>()?;
    if variants.is_empty() {
        return Ok(Value::Object(out));
    }
    merge_variants(out, &variants)
}

/// A `type` of `[T, "null"]` (an `Option` of an array or primitive) as plain `T`.
fn without_null(kind: &Value) -> Result<Value, String> {
    let Some(kinds) = kind.as_array() else {
        return Ok(kind.clone());
    };
    let present: Vec<&Value> = kinds.iter().filter(|k| *k != "null").collect();
    match present.as_slice() {
        [only] => Ok((*only).clone()),
        _ => Err(format!("type {kind} is a union")),
    }
}

fn is_null_type(schema: &Value) -> bool {
    schema.get("type") == Some(&json!("null"))
}

/// `schema` with the description of the node that referred to it, if it had one.
fn with_description(mut schema: Value, referrer: &Map<String, Value>) -> Result<Value, String> {
    if let (Some(out), Some(description)) = (schema.as_object_mut(), referrer.get("description")) {
        out.insert("description".into(), description.clone());
    }
    Ok(schema)
}

/// Merges the variants of an enum (and the properties of the node around them).
fn merge_variants(mut base: Map<String, Value>, variants: &[Value]) -> Result<Value, String> {
    if variants
        .iter()
        .all(|v| v.get("type") == Some(&json!("string")))
    {
        let names: Vec<Value> = variants
            .iter()
            .filter_map(|v| v.get("const"))
            .cloned()
            .collect();
        base.insert("type".into(), json!("string"));
        base.insert("enum".into(), Value::Array(names));
        return Ok(Value::Object(base));
    }
    if !variants
        .iter()
        .all(|v| v.get("type") == Some(&json!("object")))
    {
        return Err("enum variants that are neither all strings nor all objects".into());
    }
    base.insert("type".into(), json!("object"));
    let mut properties = base
        .remove("properties")
        .and_then(|p| p.as_object().cloned())
        .unwrap_or_default();
    for variant in variants {
        for (name, property) in variant
            .get("properties")
            .and_then(Value::as_object)
            .into_iter()
            .flatten()
        {
            match properties.get_mut(name) {
                Some(existing) => merge_property(name, existing, property)?,
                None => {
                    properties.insert(name.clone(), property.clone());
                }
            }
        }
    }
    let mut required = string_set(base.get("required"));
    required.extend(common_required(variants));
    base.insert("properties".into(), Value::Object(properties));
    base.insert("required".into(), json!(required));
    Ok(Value::Object(base))
}

/// Two variants' schemas of the same property: tags (`const`) become an `enum`; other
/// properties must agree on their type.
fn merge_property(name: &str, existing: &mut Value, other: &Value) -> Result<(), String> {
    if existing.get("type") != other.get("type") {
        return Err(format!(
            "property `{name}` has different types in different variants"
        ));
    }
    if let Some(tag) = other.get("const") {
        let out = existing
            .as_object_mut()
            .ok_or_else(|| format!("property `{name}` is not a schema object"))?;
        let mut names = match out.remove("const") {
            Some(first) => vec![first],
            None => out
                .remove("enum")
                .and_then(|e| e.as_array().cloned())
                .unwrap_or_default(),
        };
        names.push(tag.clone());
        out.insert("enum".into(), Value::Array(names));
        out.remove("description");
    }
    Ok(())
}

fn string_set(value: Option<&Value>) -> Vec<String> {
    value
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
        .filter_map(|v| v.as_str().map(str::to_string))
        .collect()
}

/// The properties every variant requires (the tag).
fn common_required(variants: &[Value]) -> Vec<String> {
    let mut sets = variants.iter().map(|v| string_set(v.get("required")));
    let first = sets.next().unwrap_or_default();
    let rest: Vec<Vec<String>> = sets.collect();
    first
        .into_iter()
        .filter(|name| rest.iter().all(|set| set.contains(name)))
        .collect()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::channel::Channel;

    /// Accepts exactly what the Foxglove app's JSON Schema parser accepts (objects with
    /// properties of primitive, object or array type; `oneOf` only of numeric consts).
    pub(crate) fn foxglove_parses(schema: &Value, path: &str) -> Result<(), String> {
        if schema.get("type") != Some(&json!("object")) {
            return Err(format!("{path}: not an object"));
        }
        let properties = schema
            .get("properties")
            .and_then(Value::as_object)
            .ok_or_else(|| format!("{path}: no properties"))?;
        for (name, field) in properties {
            let path = format!("{path}.{name}");
            if field.get("oneOf").is_some()
                || field.get("anyOf").is_some()
                || field.get("$ref").is_some()
            {
                return Err(format!("{path}: union or reference"));
            }
            match field.get("type").and_then(Value::as_str) {
                Some("boolean" | "string" | "number" | "integer") => {}
                Some("object") => foxglove_parses(field, &path)?,
                Some("array") => {
                    let items = field
                        .get("items")
                        .ok_or_else(|| format!("{path}: no items"))?;
                    match items.get("type").and_then(Value::as_str) {
                        Some("boolean" | "string" | "number" | "integer") => {}
                        Some("object") => foxglove_parses(items, &path)?,
                        other => return Err(format!("{path}: array of {other:?}")),
                    }
                }
                other => return Err(format!("{path}: type {other:?}")),
            }
        }
        Ok(())
    }

    #[test]
    fn every_channel_schema_is_in_the_foxglove_subset() {
        for channel in Channel::ALL {
            let derived = serde_json::to_value(channel.derived_schema()).unwrap();
            let simple =
                foxglove_compatible(&derived).unwrap_or_else(|e| panic!("{channel:?}: {e}"));
            foxglove_parses(&simple, channel.topic()).unwrap();
        }
    }

    #[test]
    fn tagged_variants_merge_into_one_object_with_the_tag_required() {
        let gate = serde_json::to_value(Channel::Gate.schema()).unwrap();
        let properties = &gate["properties"];
        assert_eq!(properties["decision"]["enum"].as_array().unwrap().len(), 12);
        assert_eq!(properties["fraction"]["type"], "number");
        assert_eq!(properties["to_legs_m"]["type"], "array");
        assert_eq!(
            properties["reason"]["properties"]["kind"]["enum"]
                .as_array()
                .unwrap()
                .len(),
            12
        );
        let required = string_set(gate.get("required"));
        for name in ["tick", "t_ns", "decision"] {
            assert!(required.contains(&name.to_string()), "{required:?}");
        }
        assert!(!required.contains(&"fraction".to_string()));
    }

    #[test]
    fn options_become_their_inner_schema_and_references_are_inlined() {
        let input = serde_json::to_value(Channel::Input.schema()).unwrap();
        assert_eq!(
            input["properties"]["event"]["properties"]["jaw_rad"]["type"],
            "array"
        );
        let state = serde_json::to_value(Channel::State.schema()).unwrap();
        assert_eq!(state["properties"]["fault"]["type"], "object");
        assert_eq!(state["properties"]["state"]["type"], "string");
        assert!(state.get("$defs").is_none());
        assert!(!state.to_string().contains("$ref"));
        assert!(!string_set(state.get("required")).contains(&"fault".to_string()));
    }

    #[test]
    fn conflicting_variant_types_are_refused() {
        let schema = json!({
            "type": "object",
            "oneOf": [
                {"type": "object", "properties": {"kind": {"type": "string", "const": "a"}, "x": {"type": "string"}}, "required": ["kind"]},
                {"type": "object", "properties": {"kind": {"type": "string", "const": "b"}, "x": {"type": "integer"}}, "required": ["kind"]}
            ]
        });
        assert!(foxglove_compatible(&schema).unwrap_err().contains("`x`"));
    }
}
