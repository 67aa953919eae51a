//! Arrays of numbers read from a request's JSON text (already known to be
//! valid JSON: a `RawValue`), straight into a flat buffer: heads sent
//! inline, observations, γ grids. A number that is not finite (`1e999`), and
//! anything that is not a number, is refused with the JSON path of the
//! element, e.g. `values[2][7]: must be a number, got a string`. No `Value`
//! tree and no allocation per row.

use super::error::ApiError;

/// A position in JSON text.
struct Cursor<'a> {
    src: &'a str,
    text: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn new(text: &'a str) -> Self {
        Cursor {
            src: text,
            text: text.as_bytes(),
            at: 0,
        }
    }

    fn skip_ws(&mut self) {
        while let Some(b' ' | b'\t' | b'\n' | b'\r') = self.text.get(self.at) {
            self.at += 1;
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.skip_ws();
        self.text.get(self.at).copied()
    }

    fn eat(&mut self, b: u8) -> bool {
        if self.peek() == Some(b) {
            self.at += 1;
            true
        } else {
            false
        }
    }

    /// The kind of JSON value that starts here, as errors name it.
    fn kind(&mut self) -> &'static str {
        match self.peek() {
            Some(b'"') => "a string",
            Some(b'[') => "an array",
            Some(b'{') => "an object",
            Some(b't' | b'f') => "a boolean",
            Some(b'n') => "null",
            Some(b'-' | b'0'..=b'9') => "a number",
            _ => "nothing",
        }
    }

    /// A number token, parsed; `None` where a number does not start here.
    fn number(&mut self) -> Option<(f64, &'a str)> {
        if !matches!(self.peek(), Some(b'-' | b'0'..=b'9')) {
            return None;
        }
        let start = self.at;
        while let Some(b'-' | b'+' | b'.' | b'e' | b'E' | b'0'..=b'9') = self.text.get(self.at) {
            self.at += 1;
        }
        // ASCII bytes only, so a slice of the text (no UTF-8 check).
        let token = self.src.get(start..self.at)?;
        token.parse::<f64>().ok().map(|x| (x, token))
    }
}

/// Reads the array of numbers at the cursor into `out`; its path is
/// `path()` (an element's is `path()[i]`). Returns how many it read.
fn read_numbers(
    cur: &mut Cursor<'_>,
    path: &dyn Fn() -> String,
    out: &mut Vec<f64>,
) -> Result<usize, ApiError> {
    if !cur.eat(b'[') {
        return Err(ApiError::invalid(
            path(),
            format!("must be an array of numbers, got {}", cur.kind()),
        ));
    }
    let mut n = 0usize;
    if cur.eat(b']') {
        return Ok(0);
    }
    loop {
        match cur.number() {
            Some((x, _)) if x.is_finite() => out.push(x),
            Some((_, token)) => {
                return Err(ApiError::invalid(
                    format!("{}[{n}]", path()),
                    format!("must be a finite number, got {token}"),
                ))
            }
            None => {
                return Err(ApiError::invalid(
                    format!("{}[{n}]", path()),
                    format!("must be a number, got {}", cur.kind()),
                ))
            }
        }
        n += 1;
        if cur.eat(b',') {
            continue;
        }
        if cur.eat(b']') {
            return Ok(n);
        }
        return Err(ApiError::invalid(path(), "is not a flat array of numbers"));
    }
}

/// The numbers of the JSON array `text` (valid JSON), appended to `out`;
/// returns how many. Errors name `path[i]`.
///
/// # Errors
/// Not an array, or an element that is not a finite number.
pub fn read_vector(text: &str, path: &str, out: &mut Vec<f64>) -> Result<usize, ApiError> {
    let mut cur = Cursor::new(text);
    read_numbers(&mut cur, &|| path.to_string(), out)
}

/// The rows of the JSON array of arrays `text` (valid JSON), each of `m`
/// numbers, appended to `out` row after row; returns the number of rows.
/// Errors name `path[i]` and `path[i][j]`.
///
/// # Errors
/// Not an array of arrays, a row of another length, or an element that is
/// not a finite number.
pub fn read_matrix(
    text: &str,
    path: &str,
    m: usize,
    out: &mut Vec<f64>,
) -> Result<usize, ApiError> {
    let mut cur = Cursor::new(text);
    if !cur.eat(b'[') {
        return Err(ApiError::invalid(
            path,
            format!(
                "must be an array of rows (arrays of {m} numbers, one per discount factor), got {}",
                cur.kind()
            ),
        ));
    }
    if cur.eat(b']') {
        return Ok(0);
    }
    let mut rows = 0usize;
    loop {
        let row_path = || format!("{path}[{rows}]");
        let len = read_numbers(&mut cur, &row_path, out)?;
        if len != m {
            return Err(ApiError::invalid(
                row_path(),
                format!("has {len} numbers, expected {m} (one per discount factor of gammas)"),
            ));
        }
        rows += 1;
        if cur.eat(b',') {
            continue;
        }
        if cur.eat(b']') {
            return Ok(rows);
        }
        return Err(ApiError::invalid(path, "is not an array of rows"));
    }
}

/// An observation: `d` finite numbers that are also finite as `f32` (the
/// networks' input type), appended to `out`.
///
/// # Errors
/// Not an array of `d` numbers, naming the index at fault.
pub fn read_observation(
    text: &str,
    path: &str,
    d: usize,
    scratch: &mut Vec<f64>,
    out: &mut Vec<f32>,
) -> Result<(), ApiError> {
    scratch.clear();
    scratch.reserve(d);
    let n = read_vector(text, path, scratch)?;
    if n != d {
        return Err(ApiError::invalid(
            path,
            format!("has {n} numbers, expected {d} (the library's observation_size)"),
        ));
    }
    out.reserve(d);
    for (i, &x) in scratch.iter().enumerate() {
        // Rounding to the nearest f32 is the conversion; overflow is refused.
        #[allow(clippy::cast_possible_truncation)]
        let y = x as f32;
        if !y.is_finite() {
            return Err(ApiError::invalid(
                format!("{path}[{i}]"),
                format!("{x:e} is beyond the range of f32, the network's input type"),
            ));
        }
        out.push(y);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn detail(e: ApiError) -> String {
        e.problem().detail
    }

    #[test]
    fn vectors_and_their_errors() {
        let mut out = Vec::new();
        assert_eq!(
            read_vector(" [1, -2.5e1 ,3E-1 ] ", "g", &mut out).ok(),
            Some(3)
        );
        assert_eq!(out, vec![1.0, -25.0, 0.3]);
        assert_eq!(read_vector("[]", "g", &mut out).ok(), Some(0));
        let e = read_vector("[1, \"2\"]", "gammas", &mut out).map_err(detail);
        assert_eq!(e, Err("gammas[1]: must be a number, got a string".into()));
        let e = read_vector("[1e999]", "x", &mut out).map_err(detail);
        assert_eq!(e, Err("x[0]: must be a finite number, got 1e999".into()));
        let e = read_vector("{\"a\": 1}", "x", &mut out).map_err(detail);
        assert_eq!(
            e,
            Err("x: must be an array of numbers, got an object".into())
        );
        let e = read_vector("[[1]]", "x", &mut out).map_err(detail);
        assert_eq!(e, Err("x[0]: must be a number, got an array".into()));
    }

    #[test]
    fn matrices_check_their_rows() {
        let mut out = Vec::new();
        assert_eq!(
            read_matrix("[[1,2],[3,4],[5,6]]", "values", 2, &mut out).ok(),
            Some(3)
        );
        assert_eq!(out, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let e = read_matrix("[[1,2],[3]]", "values", 2, &mut out).map_err(detail);
        assert_eq!(
            e,
            Err("values[1]: has 1 numbers, expected 2 (one per discount factor of gammas)".into())
        );
        let e = read_matrix("[[1,2],[3,null]]", "values", 2, &mut out).map_err(detail);
        assert_eq!(e, Err("values[1][1]: must be a number, got null".into()));
        let e = read_matrix("[1,2]", "values", 2, &mut out).map_err(detail);
        assert_eq!(
            e,
            Err("values[0]: must be an array of numbers, got a number".into())
        );
    }

    #[test]
    fn observations_fit_f32() {
        let (mut scratch, mut out) = (Vec::new(), Vec::new());
        assert!(read_observation("[0.5, 2]", "observation", 2, &mut scratch, &mut out).is_ok());
        assert_eq!(out, vec![0.5f32, 2.0]);
        let e = read_observation("[0.5]", "observation", 2, &mut scratch, &mut out).map_err(detail);
        assert_eq!(
            e,
            Err("observation: has 1 numbers, expected 2 (the library's observation_size)".into())
        );
        let e = read_observation("[0.5, 1e300]", "observation", 2, &mut scratch, &mut out)
            .map_err(detail);
        assert_eq!(
            e,
            Err(
                "observation[1]: 1e300 is beyond the range of f32, the network's input type".into()
            )
        );
    }
}
