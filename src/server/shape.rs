//! Shape errors of request bodies and query strings in the service's one
//! style: `path: what is wrong and what is accepted`, as the spec parser
//! writes them (`discount.rate: must be > 0, got 0`), never serde's wording
//! (Rust type names, `at line 1 column 24`).

/// What serde's message `msg` (about the field at `path`, `base` before it)
/// says, as `(path, detail)` in the service's style.
pub fn translate(base: &str, path: &str, msg: &str) -> (String, String) {
    let msg = strip_position(msg);
    // serde_path_to_error's path may already end at the field it names.
    let at = |field: &str| {
        let place = join(base, path);
        if place == field || place.ends_with(&format!(".{field}")) {
            place
        } else {
            join(&place, field)
        }
    };
    if let Some(rest) = msg.strip_prefix("unknown field `") {
        let (name, tail) = rest.split_once('`').unwrap_or((rest, ""));
        let expected = tail
            .strip_prefix(", expected one of ")
            .or_else(|| tail.strip_prefix(", expected "))
            .unwrap_or(tail);
        let accepted = names(expected);
        let detail = if accepted.is_empty() || tail.contains("there are no fields") {
            "unknown field".to_string()
        } else {
            format!("unknown field; accepted: {accepted}")
        };
        return (at(name), detail);
    }
    if let Some(rest) = msg.strip_prefix("missing field `") {
        let name = rest.trim_end_matches('`');
        return (at(name), "is required".to_string());
    }
    if let Some(rest) = msg.strip_prefix("duplicate field `") {
        let name = rest.trim_end_matches('`');
        return (at(name), "is given twice: give it once".to_string());
    }
    let place = join(base, path);
    for prefix in ["invalid type: ", "invalid value: "] {
        if let Some(rest) = msg.strip_prefix(prefix) {
            let (got, expected) = rest.split_once(", expected ").unwrap_or((rest, ""));
            return (
                place,
                format!("must be {}, got {}", expected_kind(expected), got_kind(got)),
            );
        }
    }
    if let Some(rest) = msg.strip_prefix("invalid length ") {
        let (len, expected) = rest.split_once(", expected ").unwrap_or((rest, ""));
        return (
            place,
            format!("must be {}, got {len} entries", expected_kind(expected)),
        );
    }
    // What `str::parse` says of a query string's number.
    let unparsed_number = [
        "invalid digit found in string",
        "cannot parse integer from empty string",
        "number too large to fit in target type",
        "number too small to fit in target type",
        "invalid float literal",
    ];
    if unparsed_number.contains(&msg) {
        let kind = if msg == "invalid float literal" {
            "a number"
        } else {
            "a non-negative integer"
        };
        return (place, format!("must be {kind}"));
    }
    (place, msg.to_string())
}

/// serde_json's message without its ` at line L column C`.
fn strip_position(msg: &str) -> &str {
    match msg.rfind(" at line ") {
        Some(i) if msg[i..].contains(" column ") => &msg[..i],
        _ => msg,
    }
}

/// `base.field`, `base[0]`, or `field` at the root; `.` means the root.
fn join(base: &str, field: &str) -> String {
    let field = field.trim_start_matches('.');
    match (base.is_empty(), field.is_empty()) {
        (_, true) => base.to_string(),
        (true, false) => field.to_string(),
        (false, false) if field.starts_with('[') => format!("{base}{field}"),
        (false, false) => format!("{base}.{field}"),
    }
}

/// `` `a`, `b` `` as `a, b`.
fn names(list: &str) -> String {
    list.split(", ")
        .map(|n| n.trim_matches('`'))
        .filter(|n| !n.is_empty())
        .collect::<Vec<_>>()
        .join(", ")
}

/// What serde expected, as a user would say it.
fn expected_kind(expected: &str) -> String {
    let e = expected.trim();
    match e {
        "u8" | "u16" | "u32" | "u64" | "u128" | "usize" => "a non-negative integer".into(),
        "i8" | "i16" | "i32" | "i64" | "i128" | "isize" => "an integer".into(),
        "f32" | "f64" => "a number".into(),
        "a boolean" | "bool" => "true or false".into(),
        "a string" | "a borrowed string" | "string" => "a string".into(),
        "a sequence" => "an array".into(),
        "a map" => "an object".into(),
        _ if e.starts_with("struct ") || e.starts_with("tuple struct ") => "an object".into(),
        _ if e.starts_with("a sequence") => "an array".into(),
        _ => e.to_string(),
    }
}

/// What serde found, as a user would say it.
fn got_kind(got: &str) -> String {
    let g = got.trim();
    let quoted = |s: &str| s.trim_matches('`').to_string();
    if let Some(v) = g.strip_prefix("integer ") {
        return quoted(v);
    }
    if let Some(v) = g.strip_prefix("floating point ") {
        return quoted(v);
    }
    if let Some(v) = g.strip_prefix("boolean ") {
        return quoted(v);
    }
    if g.starts_with("string ") || g == "string" {
        return "a string".into();
    }
    match g {
        "sequence" => "an array".into(),
        "map" => "an object".into(),
        "null" | "unit value" => "null".into(),
        _ => g.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::translate;

    /// serde's messages, with and without positions, in the service's words.
    #[test]
    fn messages_in_the_service_style() {
        let cases = [
            (
                ("", "discont", "unknown field `discont`, expected one of `state`, `discount`, `k` at line 1 column 24"),
                ("discont", "unknown field; accepted: state, discount, k"),
            ),
            (
                ("", ".", "missing field `state` at line 1 column 2"),
                ("state", "is required"),
            ),
            (
                ("", "max_steps", "invalid value: integer `-1`, expected u64 at line 1 column 80"),
                ("max_steps", "must be a non-negative integer, got -1"),
            ),
            (
                ("", "policies", "invalid type: string \"A\", expected a sequence at line 1 column 9"),
                ("policies", "must be an array, got a string"),
            ),
            (
                ("requests[3]", "policies[0]", "invalid type: integer `7`, expected a string"),
                ("requests[3].policies[0]", "must be a string, got 7"),
            ),
            (
                ("", "", "duplicate field `state`"),
                ("state", "is given twice: give it once"),
            ),
        ];
        for ((base, path, msg), (want_path, want)) in cases {
            let (p, d) = translate(base, path, msg);
            assert_eq!((p.as_str(), d.as_str()), (want_path, want), "{msg}");
            assert!(!d.contains("u64") && !d.contains("struct") && !d.contains("line 1"));
        }
    }
}
