//! Spaces as Minari serializes them (`minari/serialization.py`):
//!
//! - `Box`: `{"type": "Box", "dtype": "float32", "shape": [n], "low": [...], "high": [...]}`,
//!   the bounds as `tolist()` of the float32 arrays (so `Infinity` tokens
//!   for unbounded dims);
//! - `Discrete`: `{"type": "Discrete", "dtype": "int64", "start": 0, "n": 2}`.
//!
//! Only these two (with float32 boxes) are supported; anything else is an
//! [`DatasetError::UnsupportedSpace`](super::DatasetError::UnsupportedSpace).

use ibc_envs::{BoxSpace, Discrete, Space};
use serde::Deserialize;

use super::pyjson::{self, PyF64, py_float};

/// `serialize_space(space)` of a float32 `Box`.
pub fn box_to_json(space: &BoxSpace) -> String {
    let list = |v: &[f32]| v.iter().map(|&x| py_float(f64::from(x))).collect::<Vec<_>>().join(", ");
    let shape = space.shape.iter().map(usize::to_string).collect::<Vec<_>>().join(", ");
    format!(
        r#"{{"type": "Box", "dtype": "float32", "shape": [{shape}], "low": [{}], "high": [{}]}}"#,
        list(&space.low),
        list(&space.high)
    )
}

/// `serialize_space(space)` of a `Discrete` or `Box` space.
pub fn space_to_json(space: &Space) -> String {
    match space {
        Space::Discrete(d) => format!(
            r#"{{"type": "Discrete", "dtype": "int64", "start": {}, "n": {}}}"#,
            d.start, d.n
        ),
        Space::Box(b) => box_to_json(b),
    }
}

/// Why a space string could not be read.
#[derive(Debug)]
pub(crate) enum SpaceError {
    /// Not JSON, or a key is missing / mistyped.
    Json(serde_json::Error),
    /// A space this crate does not represent.
    Unsupported(String),
    /// Inconsistent content (bounds vs shape, `n <= 0`).
    Invalid(String),
}

#[derive(Deserialize)]
struct Tagged {
    #[serde(rename = "type")]
    kind: String,
}

#[derive(Deserialize)]
struct BoxDoc {
    dtype: String,
    shape: Vec<usize>,
    low: Vec<PyF64>,
    high: Vec<PyF64>,
}

#[derive(Deserialize)]
struct DiscreteDoc {
    #[serde(default)]
    dtype: Option<String>,
    n: i64,
    #[serde(default)]
    start: i64,
}

/// `deserialize_space(text)` for `Box` (float32) and `Discrete`.
pub(crate) fn space_from_json(text: &str) -> Result<Space, SpaceError> {
    let value: serde_json::Value = pyjson::from_str(text).map_err(SpaceError::Json)?;
    let tag: Tagged = serde_json::from_value(value.clone()).map_err(SpaceError::Json)?;
    match tag.kind.as_str() {
        "Box" => {
            let doc: BoxDoc = serde_json::from_value(value).map_err(SpaceError::Json)?;
            if doc.dtype != "float32" {
                return Err(SpaceError::Unsupported(format!(
                    "Box of dtype {} (only float32 boxes are supported)",
                    doc.dtype
                )));
            }
            let n: usize = doc.shape.iter().product();
            if doc.low.len() != n || doc.high.len() != n {
                return Err(SpaceError::Invalid(format!(
                    "Box of shape {:?} has {} low and {} high bounds",
                    doc.shape,
                    doc.low.len(),
                    doc.high.len()
                )));
            }
            // The bounds were float32 values printed as float64: exact.
            let cast = |v: Vec<PyF64>| v.into_iter().map(|x| x.0 as f32).collect::<Vec<f32>>();
            Ok(Space::Box(BoxSpace {
                low: cast(doc.low),
                high: cast(doc.high),
                shape: doc.shape,
            }))
        }
        "Discrete" => {
            let doc: DiscreteDoc = serde_json::from_value(value).map_err(SpaceError::Json)?;
            if let Some(dtype) = doc.dtype.filter(|d| d != "int64") {
                return Err(SpaceError::Unsupported(format!("Discrete of dtype {dtype}")));
            }
            if doc.n <= 0 {
                return Err(SpaceError::Invalid(format!("Discrete with n = {}", doc.n)));
            }
            Ok(Space::Discrete(Discrete {
                n: doc.n,
                start: doc.start,
            }))
        }
        other => Err(SpaceError::Unsupported(format!("{other} space"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_json_round_trips_with_infinite_bounds() {
        let b = BoxSpace::new(vec![-4.8, f32::NEG_INFINITY, 0.0], vec![4.8, f32::INFINITY, 1.0]);
        let text = box_to_json(&b);
        assert_eq!(
            text,
            r#"{"type": "Box", "dtype": "float32", "shape": [3], "low": [-4.800000190734863, -Infinity, 0.0], "high": [4.800000190734863, Infinity, 1.0]}"#
        );
        match space_from_json(&text) {
            Ok(Space::Box(back)) => assert_eq!(back, b),
            other => panic!("expected a Box, got {other:?}"),
        }
    }

    #[test]
    fn discrete_json_round_trips() {
        let d = Space::Discrete(Discrete { n: 3, start: -1 });
        let text = space_to_json(&d);
        assert_eq!(text, r#"{"type": "Discrete", "dtype": "int64", "start": -1, "n": 3}"#);
        assert_eq!(space_from_json(&text).ok(), Some(d));
    }

    #[test]
    fn unsupported_and_invalid_spaces_are_rejected() {
        let dict = r#"{"type": "Dict", "subspaces": {}}"#;
        assert!(matches!(space_from_json(dict), Err(SpaceError::Unsupported(_))));
        let f64_box = r#"{"type": "Box", "dtype": "float64", "shape": [1], "low": [0.0], "high": [1.0]}"#;
        assert!(matches!(space_from_json(f64_box), Err(SpaceError::Unsupported(_))));
        let short = r#"{"type": "Box", "dtype": "float32", "shape": [2], "low": [0.0], "high": [1.0]}"#;
        assert!(matches!(space_from_json(short), Err(SpaceError::Invalid(_))));
        assert!(matches!(space_from_json("{\"type\": "), Err(SpaceError::Json(_))));
        let no_n = r#"{"type": "Discrete", "start": 0}"#;
        assert!(matches!(space_from_json(no_n), Err(SpaceError::Json(_))));
    }
}
