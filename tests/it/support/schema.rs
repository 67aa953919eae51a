//! A small JSON Schema (2020-12) validator for the subset `api/openapi.yaml` uses.
//!
//! It knows the assertion keywords listed in [`ASSERTIONS`] and the annotations in
//! [`ANNOTATIONS`]; any other keyword panics, so the document cannot rely on a keyword that
//! nothing checks. `$ref` resolves JSON pointers into the document (`#/components/...`).

use serde_json::Value;

/// Keywords that constrain an instance; all of them are checked.
pub const ASSERTIONS: &[&str] = &[
    "$ref",
    "type",
    "properties",
    "required",
    "additionalProperties",
    "items",
    "prefixItems",
    "enum",
    "const",
    "oneOf",
    "anyOf",
    "allOf",
    "minimum",
    "maximum",
    "exclusiveMinimum",
    "exclusiveMaximum",
    "minItems",
    "maxItems",
    "minLength",
];

/// Keywords that only describe; they never make an instance invalid.
pub const ANNOTATIONS: &[&str] = &[
    "description",
    "title",
    "default",
    "examples",
    "deprecated",
    "$comment",
];

/// A validator over one document, against which `$ref`s resolve.
pub struct Validator<'a> {
    root: &'a Value,
}

impl<'a> Validator<'a> {
    /// A validator whose `$ref`s resolve in `root`.
    pub fn new(root: &'a Value) -> Self {
        Validator { root }
    }

    /// The value a local reference (`#/a/b`) points at.
    ///
    /// # Panics
    /// A reference that is not local or points at nothing.
    pub fn resolve(&self, reference: &str) -> &'a Value {
        let pointer = reference
            .strip_prefix('#')
            .unwrap_or_else(|| panic!("only local references are supported, got {reference:?}"));
        self.root
            .pointer(pointer)
            .unwrap_or_else(|| panic!("dangling reference {reference:?}"))
    }

    /// Follows `$ref` until the value has none (for OpenAPI objects such as responses).
    pub fn deref(&self, mut value: &'a Value) -> &'a Value {
        while let Some(r) = value.get("$ref").and_then(Value::as_str) {
            value = self.resolve(r);
        }
        value
    }

    /// Validates `instance` against `schema`; the errors name the failing location.
    ///
    /// # Panics
    /// A schema keyword outside [`ASSERTIONS`] and [`ANNOTATIONS`].
    pub fn validate(&self, schema: &Value, instance: &Value) -> Result<(), Vec<String>> {
        let mut errors = Vec::new();
        self.check(schema, instance, "$", &mut errors);
        if errors.is_empty() {
            Ok(())
        } else {
            Err(errors)
        }
    }

    /// Whether `instance` is valid against `schema`.
    pub fn is_valid(&self, schema: &Value, instance: &Value) -> bool {
        self.validate(schema, instance).is_ok()
    }

    /// Walks `schema` and every subschema (not following `$ref`) and panics on a keyword the
    /// validator does not know, or a known keyword of the wrong shape.
    pub fn check_keywords(&self, schema: &Value, at: &str) {
        let map = match schema {
            Value::Bool(_) => return,
            Value::Object(map) => map,
            other => panic!("{at}: a schema must be an object or a boolean, got {other}"),
        };
        for (keyword, value) in map {
            let here = format!("{at}/{keyword}");
            match keyword.as_str() {
                "$ref" => {
                    let r = value.as_str().unwrap_or_else(|| panic!("{here}: must be a string"));
                    self.resolve(r);
                }
                "properties" => {
                    let props = value.as_object().unwrap_or_else(|| panic!("{here}: must be an object"));
                    for (name, sub) in props {
                        self.check_keywords(sub, &format!("{here}/{name}"));
                    }
                }
                "additionalProperties" => self.check_keywords(value, &here),
                "items" => self.check_keywords(value, &here),
                "prefixItems" | "oneOf" | "anyOf" | "allOf" => {
                    let subs = value.as_array().unwrap_or_else(|| panic!("{here}: must be an array"));
                    assert!(!subs.is_empty(), "{here}: must not be empty");
                    for (i, sub) in subs.iter().enumerate() {
                        self.check_keywords(sub, &format!("{here}/{i}"));
                    }
                }
                "type" => {
                    let names: Vec<&Value> = match value {
                        Value::Array(a) => a.iter().collect(),
                        v => vec![v],
                    };
                    for name in names {
                        let name = name.as_str().unwrap_or_else(|| panic!("{here}: type names are strings"));
                        assert!(
                            ["null", "boolean", "integer", "number", "string", "array", "object"].contains(&name),
                            "{here}: unknown type {name:?}"
                        );
                    }
                }
                "required" | "enum" => {
                    assert!(value.is_array(), "{here}: must be an array");
                }
                "minimum" | "maximum" | "exclusiveMinimum" | "exclusiveMaximum" => {
                    assert!(value.is_number(), "{here}: must be a number");
                }
                "minItems" | "maxItems" | "minLength" => {
                    assert!(value.is_u64(), "{here}: must be a non-negative integer");
                }
                "const" => {}
                k if ANNOTATIONS.contains(&k) => {}
                k => panic!("{here}: schema keyword {k:?} is not supported by the test validator (it checks {ASSERTIONS:?})"),
            }
        }
    }

    fn check(&self, schema: &Value, instance: &Value, at: &str, errors: &mut Vec<String>) {
        let map = match schema {
            Value::Bool(true) => return,
            Value::Bool(false) => {
                errors.push(format!("{at}: no value is allowed here"));
                return;
            }
            Value::Object(map) => map,
            other => panic!("a schema must be an object or a boolean, got {other}"),
        };
        for (keyword, value) in map {
            match keyword.as_str() {
                "$ref" => {
                    let target = self.resolve(value.as_str().expect("$ref is a string"));
                    self.check(target, instance, at, errors);
                }
                "type" => {
                    let names: Vec<&str> = match value {
                        Value::Array(a) => a.iter().map(|v| v.as_str().expect("type name")).collect(),
                        v => vec![v.as_str().expect("type name")],
                    };
                    if !names.iter().any(|n| has_type(instance, n)) {
                        errors.push(format!("{at}: expected type {}, got {}", names.join(" or "), describe(instance)));
                    }
                }
                "properties" => {
                    if let Value::Object(obj) = instance {
                        for (name, sub) in value.as_object().expect("properties is an object") {
                            if let Some(v) = obj.get(name) {
                                self.check(sub, v, &format!("{at}.{name}"), errors);
                            }
                        }
                    }
                }
                "required" => {
                    if let Value::Object(obj) = instance {
                        for name in value.as_array().expect("required is an array") {
                            let name = name.as_str().expect("required names are strings");
                            if !obj.contains_key(name) {
                                errors.push(format!("{at}: missing required property {name:?}"));
                            }
                        }
                    }
                }
                "additionalProperties" => {
                    if let Value::Object(obj) = instance {
                        let declared = map.get("properties").and_then(Value::as_object);
                        for (name, v) in obj {
                            if declared.is_some_and(|d| d.contains_key(name)) {
                                continue;
                            }
                            if value == &Value::Bool(false) {
                                errors.push(format!("{at}: property {name:?} is not allowed"));
                            } else {
                                self.check(value, v, &format!("{at}.{name}"), errors);
                            }
                        }
                    }
                }
                "prefixItems" => {
                    if let Value::Array(items) = instance {
                        for (i, (sub, v)) in value.as_array().expect("prefixItems is an array").iter().zip(items).enumerate() {
                            self.check(sub, v, &format!("{at}[{i}]"), errors);
                        }
                    }
                }
                "items" => {
                    if let Value::Array(items) = instance {
                        let skip = map.get("prefixItems").and_then(Value::as_array).map_or(0, Vec::len);
                        for (i, v) in items.iter().enumerate().skip(skip) {
                            self.check(value, v, &format!("{at}[{i}]"), errors);
                        }
                    }
                }
                "enum" => {
                    let options = value.as_array().expect("enum is an array");
                    if !options.iter().any(|o| json_eq(o, instance)) {
                        errors.push(format!("{at}: {instance} is not one of {value}"));
                    }
                }
                "const" => {
                    if !json_eq(value, instance) {
                        errors.push(format!("{at}: expected {value}, got {instance}"));
                    }
                }
                "allOf" => {
                    for sub in value.as_array().expect("allOf is an array") {
                        self.check(sub, instance, at, errors);
                    }
                }
                "anyOf" | "oneOf" => {
                    let subs = value.as_array().expect("anyOf/oneOf is an array");
                    let mut failures = Vec::new();
                    let mut matched = 0;
                    for (i, sub) in subs.iter().enumerate() {
                        match self.validate_at(sub, instance, at) {
                            Ok(()) => matched += 1,
                            Err(e) => failures.push(format!("[{i}] {}", e.join("; "))),
                        }
                    }
                    if matched == 0 {
                        errors.push(format!("{at}: matches none of {keyword}: {}", failures.join(" | ")));
                    } else if keyword == "oneOf" && matched > 1 {
                        errors.push(format!("{at}: matches {matched} schemas of oneOf, expected exactly one"));
                    }
                }
                "minimum" | "maximum" | "exclusiveMinimum" | "exclusiveMaximum" => {
                    if let (Some(x), Some(bound)) = (instance.as_f64(), value.as_f64()) {
                        let ok = match keyword.as_str() {
                            "minimum" => x >= bound,
                            "maximum" => x <= bound,
                            "exclusiveMinimum" => x > bound,
                            _ => x < bound,
                        };
                        if !ok {
                            errors.push(format!("{at}: {x} violates {keyword} {bound}"));
                        }
                    }
                }
                "minItems" | "maxItems" => {
                    if let Value::Array(items) = instance {
                        let bound = value.as_u64().expect("minItems/maxItems is an integer") as usize;
                        let ok = if keyword == "minItems" { items.len() >= bound } else { items.len() <= bound };
                        if !ok {
                            errors.push(format!("{at}: {} items violates {keyword} {bound}", items.len()));
                        }
                    }
                }
                "minLength" => {
                    if let Value::String(s) = instance {
                        let bound = value.as_u64().expect("minLength is an integer") as usize;
                        if s.chars().count() < bound {
                            errors.push(format!("{at}: {s:?} is shorter than {bound}"));
                        }
                    }
                }
                k if ANNOTATIONS.contains(&k) => {}
                k => panic!("schema keyword {k:?} is not supported by the test validator (it checks {ASSERTIONS:?})"),
            }
        }
    }

    fn validate_at(&self, schema: &Value, instance: &Value, at: &str) -> Result<(), Vec<String>> {
        let mut errors = Vec::new();
        self.check(schema, instance, at, &mut errors);
        if errors.is_empty() {
            Ok(())
        } else {
            Err(errors)
        }
    }
}

/// JSON Schema's type test: an integer is any number with no fractional part.
fn has_type(v: &Value, name: &str) -> bool {
    match name {
        "null" => v.is_null(),
        "boolean" => v.is_boolean(),
        "string" => v.is_string(),
        "array" => v.is_array(),
        "object" => v.is_object(),
        "number" => v.is_number(),
        "integer" => v.is_i64() || v.is_u64() || v.as_f64().is_some_and(|x| x.fract() == 0.0),
        other => panic!("unknown type {other:?}"),
    }
}

/// JSON equality with numbers compared by value (`1` equals `1.0`).
pub fn json_eq(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => x == y || x.as_f64() == y.as_f64(),
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(a, b)| json_eq(a, b))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| json_eq(v, w)))
        }
        _ => a == b,
    }
}

fn describe(v: &Value) -> String {
    let kind = match v {
        Value::Null => "null",
        Value::Bool(_) => "boolean",
        Value::Number(_) => "number",
        Value::String(_) => "string",
        Value::Array(_) => "array",
        Value::Object(_) => "object",
    };
    let text: String = v.to_string().chars().take(60).collect();
    format!("{kind} {text}")
}
