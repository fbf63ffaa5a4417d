//! What `PyEnv` and `PyVectorEnv` share: the conversions between Python and
//! the Rust envs (errors, actions, frames, spaces, generator states,
//! snapshots). Each method both classes expose is one of these functions;
//! the classes only say which env, space or generator it works on.

use ibc_envs::seeding::Pcg64State;
use ibc_envs::{EnvError, EnvSpec, Pcg64, RgbImage, Space};
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::exceptions::{PyAssertionError, PyRuntimeError, PyValueError};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyInt, PyTuple};

/// A PCG64 generator state as Python sees it: `(state, inc, has_uint32,
/// uinteger)`, the fields of numpy's `bit_generator.state`.
pub(crate) type RngTuple = (u128, u128, bool, u32);

/// The exception `gymnasium.error.<name>(msg)`, or a RuntimeError if
/// gymnasium cannot be imported.
pub(crate) fn gym_error(py: Python<'_>, name: &str, msg: String) -> PyErr {
    match py
        .import("gymnasium.error")
        .and_then(|m| m.getattr(name))
        .and_then(|cls| cls.call1((msg.clone(),)))
    {
        Ok(exc) => PyErr::from_value(exc),
        Err(_) => PyRuntimeError::new_err(msg),
    }
}

/// The Python exception gymnasium raises where the Rust env returns `e`.
pub(crate) fn to_py_err(py: Python<'_>, e: EnvError) -> PyErr {
    match e {
        EnvError::InvalidAction { .. } | EnvError::ResetNeeded => PyAssertionError::new_err(e.to_string()),
        EnvError::Closed => gym_error(
            py,
            "ClosedEnvironmentError",
            "Trying to use an environment after it was closed.".into(),
        ),
        EnvError::BatchShape { .. } => PyAssertionError::new_err(e.to_string()),
        EnvError::InvalidOption(_) | EnvError::InvalidConfig(_) => PyValueError::new_err(e.to_string()),
        EnvError::Render(_) => PyRuntimeError::new_err(e.to_string()),
    }
}

/// A ValueError carrying `e`'s message (invalid arguments).
pub(crate) fn value_error(e: EnvError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// gymnasium's `AssertionError` for an action outside the action space.
pub(crate) fn invalid_action(action: &Bound<'_, PyAny>) -> PyErr {
    let repr = action
        .repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "<action>".into());
    let ty = action.get_type().str().map(|s| s.to_string()).unwrap_or_default();
    PyAssertionError::new_err(format!("{repr} ({ty}) invalid"))
}

/// gymnasium's `Discrete.contains` rules: a Python int (bool included) or a
/// numpy integer scalar / 0-d integer array.
pub(crate) fn extract_discrete(action: &Bound<'_, PyAny>) -> Option<i64> {
    if let Ok(i) = action.cast::<PyInt>() {
        return i.extract::<i64>().ok();
    }
    let py = action.py();
    let dtype = action.getattr(intern!(py, "dtype")).ok()?;
    let kind: String = dtype.getattr(intern!(py, "kind")).ok()?.extract().ok()?;
    if kind != "i" && kind != "u" {
        return None;
    }
    let shape: Vec<usize> = action.getattr(intern!(py, "shape")).ok()?.extract().ok()?;
    if !shape.is_empty() {
        return None;
    }
    action.call_method0(intern!(py, "__int__")).ok()?.extract::<i64>().ok()
}

/// `numpy.<function>(actions, "float32")` cast to a float32 array of `D`
/// dimensions; gymnasium's invalid-action error if it is none.
pub(crate) fn float32_array<'py, D: numpy::ndarray::Dimension>(
    actions: &Bound<'py, PyAny>,
    function: &Bound<'py, pyo3::types::PyString>,
) -> PyResult<Bound<'py, numpy::PyArray<f32, D>>> {
    let py = actions.py();
    py.import(intern!(py, "numpy"))?
        .call_method1(function, (actions, intern!(py, "float32")))
        .map_err(|_| invalid_action(actions))?
        .cast_into::<numpy::PyArray<f32, D>>()
        .map_err(|_| invalid_action(actions))
}

/// A frame as a `(height, width, 3)` uint8 array.
pub(crate) fn frame<'py>(py: Python<'py>, img: &RgbImage) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let flat = PyArray1::from_slice(py, &img.pixels);
    flat.reshape([img.height as usize, img.width as usize, 3])
}

/// `("discrete", n, start)` or `("box", low, high)` of an action space.
pub(crate) fn space_info<'py>(py: Python<'py>, space: &Space) -> PyResult<Bound<'py, PyTuple>> {
    match space {
        Space::Discrete(d) => ("discrete", d.n, d.start).into_pyobject(py),
        Space::Box(b) => (
            "box",
            PyArray1::from_slice(py, &b.low),
            PyArray1::from_slice(py, &b.high),
        )
            .into_pyobject(py),
    }
}

/// A value serialized as JSON for Python (a serializer error, which the
/// envs' plain data cannot cause, as a RuntimeError).
pub(crate) fn json(serialized: serde_json::Result<String>) -> PyResult<String> {
    serialized.map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// A generator's state as numpy's fields.
pub(crate) fn rng_state(rng: &Pcg64) -> RngTuple {
    let s = rng.state();
    (s.state, s.inc, s.has_uint32, s.uinteger)
}

/// Sets a generator's state from numpy's fields.
pub(crate) fn set_rng_state(rng: &mut Pcg64, (state, inc, has_uint32, uinteger): RngTuple) {
    rng.set_state(Pcg64State {
        state,
        inc,
        has_uint32,
        uinteger,
    });
}

/// A snapshot from Python, parsed and handed to `restore`.
pub(crate) fn restore(
    py: Python<'_>,
    snapshot: &str,
    restore: impl FnOnce(&serde_json::Value) -> Result<(), EnvError>,
) -> PyResult<()> {
    let value = serde_json::from_str(snapshot).map_err(|e| PyValueError::new_err(format!("invalid snapshot: {e}")))?;
    restore(&value).map_err(|e| to_py_err(py, e))
}

/// The entangling matrix of a spec's environment as an `n x n` float64
/// array (a fresh copy), or None when it is not entangled.
pub(crate) fn entangle_matrix<'py>(py: Python<'py>, spec: &EnvSpec) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
    let Some(inj) = spec.injection().map_err(value_error)? else {
        return Ok(None);
    };
    match &inj.entangle {
        None => Ok(None),
        Some(ent) => PyArray1::from_slice(py, &ent.matrix)
            .reshape([ent.dim, ent.dim])
            .map(Some),
    }
}
