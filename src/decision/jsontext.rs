//! Scans of JSON text that is already known to be valid (a `RawValue`'s):
//! its whitespace dropped, its nesting measured, without parsing it.

use std::borrow::Cow;

/// Tracks whether a byte of valid JSON text lies inside a string.
#[derive(Default)]
struct Strings {
    inside: bool,
    escaped: bool,
}

impl Strings {
    /// Takes the next byte; `true` if it is structure (outside strings,
    /// opening quotes included as the start of a string's token).
    fn structural(&mut self, b: u8) -> bool {
        if self.inside {
            match b {
                _ if self.escaped => self.escaped = false,
                b'\\' => self.escaped = true,
                b'"' => self.inside = false,
                _ => {}
            }
            false
        } else {
            if b == b'"' {
                self.inside = true;
            }
            true
        }
    }
}

/// `text`, valid JSON, without the whitespace between its tokens (borrowed
/// when it has none).
pub fn compact_json(text: &str) -> Cow<'_, str> {
    let mut strings = Strings::default();
    let mut out: Option<String> = None;
    for (i, c) in text.char_indices() {
        // Non-ASCII characters only occur inside strings.
        let b = u8::try_from(c).unwrap_or(0x80);
        if strings.structural(b) && matches!(b, b' ' | b'\t' | b'\n' | b'\r') {
            out.get_or_insert_with(|| text[..i].to_string());
            continue;
        }
        if let Some(o) = out.as_mut() {
            o.push(c);
        }
    }
    out.map_or(Cow::Borrowed(text), Cow::Owned)
}

/// How deeply arrays and objects nest in `text`, valid JSON.
pub fn nesting_depth(text: &str) -> usize {
    let mut strings = Strings::default();
    let (mut depth, mut deepest) = (0usize, 0usize);
    for b in text.bytes() {
        if !strings.structural(b) {
            continue;
        }
        match b {
            b'[' | b'{' => {
                depth += 1;
                deepest = deepest.max(depth);
            }
            b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    deepest
}

#[cfg(test)]
mod tests {
    use super::{compact_json, nesting_depth};
    use std::borrow::Cow;

    #[test]
    fn whitespace_goes_strings_stay() {
        assert!(matches!(compact_json("[1,2]"), Cow::Borrowed("[1,2]")));
        assert_eq!(
            compact_json(" { \"a b\" : [ 1 ,\n\"x\\\" \\\\ y\" ] , \"é\":\t2 } "),
            "{\"a b\":[1,\"x\\\" \\\\ y\"],\"é\":2}"
        );
    }

    #[test]
    fn depth_skips_brackets_in_strings() {
        assert_eq!(nesting_depth("1"), 0);
        assert_eq!(nesting_depth("[[{\"a\": [2]}]]"), 4);
        assert_eq!(nesting_depth("[\"[[[\\\"]]\", {}]"), 2);
    }
}
