//! What the JSON file formats of the crate (expert files, policy files)
//! share: networks stored layer by layer, atomic text writes, and telling a
//! truncated file from a corrupt one.

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::nn::{Activation, DenseLayer, DenseMlp, NnError};

/// One layer as stored: `{"shape": [in, out], "weights": [...], "bias":
/// [...]}`, weights row-major `in x out` (`y = x W + b`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayerRecord {
    /// `[input, output]`.
    pub shape: [usize; 2],
    /// Row-major weights.
    pub weights: Vec<f32>,
    /// Biases.
    pub bias: Vec<f32>,
}

/// The layers of `net` as stored.
pub fn layer_records(net: &DenseMlp) -> Vec<LayerRecord> {
    net.layers()
        .iter()
        .map(|l| LayerRecord {
            shape: [l.input, l.output],
            weights: l.weights.clone(),
            bias: l.bias.clone(),
        })
        .collect()
}

/// The network of stored layers (checked by [`DenseMlp::new`]).
pub fn network(layers: Vec<LayerRecord>, activation: Activation) -> Result<DenseMlp, NnError> {
    let layers = layers
        .into_iter()
        .map(|l| DenseLayer {
            input: l.shape[0],
            output: l.shape[1],
            weights: l.weights,
            bias: l.bias,
        })
        .collect();
    DenseMlp::new(layers, activation)
}

/// Why a text is not the JSON document it should be.
#[derive(Debug, Clone, PartialEq)]
pub enum JsonFault {
    /// The text ends before the document does (a truncated file).
    Truncated {
        /// Line of the end.
        line: usize,
        /// Column of the end.
        column: usize,
    },
    /// Anything else: bad syntax, missing fields, wrong types.
    Corrupt(String),
}

impl From<serde_json::Error> for JsonFault {
    fn from(e: serde_json::Error) -> Self {
        if e.is_eof() {
            JsonFault::Truncated {
                line: e.line(),
                column: e.column(),
            }
        } else {
            JsonFault::Corrupt(e.to_string())
        }
    }
}

/// Writes `text` to `path` atomically ([`crate::atomic`]).
pub fn save_text(path: &Path, text: &str) -> std::io::Result<()> {
    crate::atomic::write_atomic(path, |w| w.write_all(text.as_bytes()))
}
