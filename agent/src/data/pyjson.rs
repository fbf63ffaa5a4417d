//! JSON as Python's `json` module writes and reads it.
//!
//! Minari writes its metadata with `json.dump`, which has two habits
//! standard JSON parsers do not share: the separators `", "` and `": "`,
//! and the bare tokens `Infinity`, `-Infinity` and `NaN` for non-finite
//! floats (a `Box` space with unbounded dims has them in its bounds). This
//! module writes the same text and reads it back.

use std::borrow::Cow;
use std::io;

use serde::{Deserialize, Serialize};

/// A float as Python's `repr` prints it (`475.0`, `1e-07`, `1e+16`,
/// `Infinity`), the text `json.dumps` writes.
pub(crate) fn py_float(x: f64) -> String {
    if x.is_nan() {
        return "NaN".into();
    }
    if x.is_infinite() {
        return if x > 0.0 { "Infinity" } else { "-Infinity" }.into();
    }
    if x == 0.0 {
        return if x.is_sign_negative() { "-0.0" } else { "0.0" }.into();
    }
    let sign = if x < 0.0 { "-" } else { "" };
    // Rust's `{:e}` gives the shortest round-trip digits, as Python's repr.
    let sci = format!("{:e}", x.abs());
    let Some((mantissa, exp)) = sci.split_once('e') else {
        return format!("{x:?}");
    };
    let Ok(exp) = exp.parse::<i32>() else {
        return format!("{x:?}");
    };
    let digits: String = mantissa.chars().filter(|c| *c != '.').collect();
    if (-4..16).contains(&exp) {
        if exp >= 0 {
            let int_len = exp as usize + 1;
            if digits.len() <= int_len {
                format!("{sign}{digits}{}.0", "0".repeat(int_len - digits.len()))
            } else {
                format!("{sign}{}.{}", &digits[..int_len], &digits[int_len..])
            }
        } else {
            format!("{sign}0.{}{digits}", "0".repeat((-exp - 1) as usize))
        }
    } else {
        let rest = if digits.len() > 1 {
            format!(".{}", &digits[1..])
        } else {
            String::new()
        };
        let exp_sign = if exp < 0 { '-' } else { '+' };
        format!("{sign}{}{rest}e{exp_sign}{:02}", &digits[..1], exp.unsigned_abs())
    }
}

/// A `serde_json` formatter with Python's separators and float repr.
struct PyFormatter;

impl serde_json::ser::Formatter for PyFormatter {
    fn begin_array_value<W: ?Sized + io::Write>(&mut self, w: &mut W, first: bool) -> io::Result<()> {
        if first { Ok(()) } else { w.write_all(b", ") }
    }
    fn begin_object_key<W: ?Sized + io::Write>(&mut self, w: &mut W, first: bool) -> io::Result<()> {
        if first { Ok(()) } else { w.write_all(b", ") }
    }
    fn begin_object_value<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        w.write_all(b": ")
    }
    fn write_f64<W: ?Sized + io::Write>(&mut self, w: &mut W, value: f64) -> io::Result<()> {
        w.write_all(py_float(value).as_bytes())
    }
    fn write_f32<W: ?Sized + io::Write>(&mut self, w: &mut W, value: f32) -> io::Result<()> {
        self.write_f64(w, f64::from(value))
    }
}

/// `json.dumps(value)`: Python's layout. Non-finite floats inside `value`
/// become `null` (serde's rule); write such values with [`py_float`].
pub(crate) fn to_string<T: Serialize + ?Sized>(value: &T) -> Result<String, serde_json::Error> {
    let mut out = Vec::new();
    let mut ser = serde_json::Serializer::with_formatter(&mut out, PyFormatter);
    value.serialize(&mut ser)?;
    // The serializer writes only UTF-8.
    Ok(String::from_utf8_lossy(&out).into_owned())
}

const NON_FINITE: [&str; 3] = ["NaN", "Infinity", "-Infinity"];

/// Quotes the bare `NaN`, `Infinity` and `-Infinity` tokens outside strings,
/// so a standard parser accepts the text; [`PyF64`] turns them back into
/// floats.
pub(crate) fn quote_non_finite(text: &str) -> Cow<'_, str> {
    let bytes = text.as_bytes();
    let mut out = String::new();
    let (mut in_string, mut escaped) = (false, false);
    let (mut i, mut copied) = (0, 0);
    'scan: while i < bytes.len() {
        let b = bytes[i];
        if in_string {
            if escaped {
                escaped = false;
            } else if b == b'\\' {
                escaped = true;
            } else if b == b'"' {
                in_string = false;
            }
            i += 1;
            continue;
        }
        if b == b'"' {
            in_string = true;
        } else if matches!(b, b'N' | b'I' | b'-') {
            for token in NON_FINITE {
                if bytes[i..].starts_with(token.as_bytes()) {
                    out.push_str(&text[copied..i]);
                    out.push('"');
                    out.push_str(token);
                    out.push('"');
                    i += token.len();
                    copied = i;
                    continue 'scan;
                }
            }
        }
        i += 1;
    }
    if copied == 0 {
        Cow::Borrowed(text)
    } else {
        out.push_str(&text[copied..]);
        Cow::Owned(out)
    }
}

/// Parses Python-written JSON (with its non-finite tokens).
pub(crate) fn from_str<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, serde_json::Error> {
    serde_json::from_str(&quote_non_finite(text))
}

/// A float read from Python-written JSON: a number or one of the quoted
/// non-finite tokens of [`quote_non_finite`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "NumberOrToken", into = "f64")]
pub(crate) struct PyF64(pub f64);

#[derive(Deserialize)]
#[serde(untagged)]
enum NumberOrToken {
    Number(f64),
    Token(String),
}

impl TryFrom<NumberOrToken> for PyF64 {
    type Error = String;
    fn try_from(v: NumberOrToken) -> Result<Self, String> {
        match v {
            NumberOrToken::Number(x) => Ok(PyF64(x)),
            NumberOrToken::Token(t) => match t.as_str() {
                "NaN" => Ok(PyF64(f64::NAN)),
                "Infinity" => Ok(PyF64(f64::INFINITY)),
                "-Infinity" => Ok(PyF64(f64::NEG_INFINITY)),
                _ => Err(format!("expected a number, got the string {t:?}")),
            },
        }
    }
}

impl From<PyF64> for f64 {
    fn from(v: PyF64) -> f64 {
        v.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_print_as_python_repr() {
        // The right-hand sides were printed by CPython 3.11's repr().
        let cases = [
            (475.0, "475.0"),
            (-100.0, "-100.0"),
            (0.001, "0.001"),
            (1e-7, "1e-07"),
            (1e16, "1e+16"),
            (1e15, "1000000000000000.0"),
            (123456789012345678.0, "1.2345678901234568e+17"),
            (0.0001, "0.0001"),
            (0.00001, "1e-05"),
            (f64::from(-4.8f32), "-4.800000190734863"),
            (f64::from(0.41887903f32), "0.41887903213500977"),
            (1.5, "1.5"),
            (f64::from(f32::from_bits(1)), "1.401298464324817e-45"),
            (f64::from(f32::MAX), "3.4028234663852886e+38"),
            (12345.678, "12345.678"),
            (0.1 + 0.2, "0.30000000000000004"),
            (f64::NEG_INFINITY, "-Infinity"),
            (-0.0, "-0.0"),
        ];
        for (x, want) in cases {
            assert_eq!(py_float(x), want, "{x:e}");
        }
    }

    #[test]
    fn non_finite_tokens_round_trip_outside_strings_only() {
        let text = r#"{"low": [-Infinity, 1.0, NaN], "s": "Infinity \"NaN\"", "high": [Infinity]}"#;
        #[derive(Deserialize)]
        struct Doc {
            low: Vec<PyF64>,
            s: String,
            high: Vec<PyF64>,
        }
        let doc: Doc = from_str(text).expect("parses");
        assert_eq!(doc.low[0].0, f64::NEG_INFINITY);
        assert_eq!(doc.low[1].0, 1.0);
        assert!(doc.low[2].0.is_nan());
        assert_eq!(doc.s, "Infinity \"NaN\"");
        assert_eq!(doc.high[0].0, f64::INFINITY);
        assert!(matches!(quote_non_finite("[1, 2]"), Cow::Borrowed(_)));
    }

    #[test]
    fn layout_matches_json_dumps() {
        let v = serde_json::json!({"a": [1, 2.5], "b": {"c": null}});
        assert_eq!(
            to_string(&v).expect("serializes"),
            r#"{"a": [1, 2.5], "b": {"c": null}}"#
        );
    }
}
