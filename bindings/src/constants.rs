//! `ibc_gym._core.TASK_CONSTANTS`: the physical constants of CartPole-v1 and
//! Acrobot-v1 under the names of gymnasium's env attributes, read from the
//! envs crate, so Python repeats none of them.

use ibc_envs::{Task, acrobot, cartpole};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

/// `{task id: {gymnasium attribute: value}}`.
pub(crate) fn task_constants(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let cartpole_attrs = numbers(
        py,
        &[
            ("gravity", cartpole::GRAVITY),
            ("masscart", cartpole::MASS_CART),
            ("masspole", cartpole::MASS_POLE),
            ("total_mass", cartpole::TOTAL_MASS),
            ("length", cartpole::HALF_LENGTH),
            ("polemass_length", cartpole::POLEMASS_LENGTH),
            ("force_mag", cartpole::FORCE_MAG),
            ("tau", cartpole::TAU),
            ("theta_threshold_radians", cartpole::THETA_THRESHOLD),
            ("x_threshold", cartpole::X_THRESHOLD),
        ],
    )?;
    cartpole_attrs.set_item("kinematics_integrator", cartpole::KINEMATICS_INTEGRATOR)?;

    let acrobot_attrs = numbers(
        py,
        &[
            ("dt", acrobot::DT),
            ("LINK_LENGTH_1", acrobot::LINK_LENGTH_1),
            ("LINK_LENGTH_2", acrobot::LINK_LENGTH_2),
            ("LINK_MASS_1", acrobot::LINK_MASS_1),
            ("LINK_MASS_2", acrobot::LINK_MASS_2),
            ("LINK_COM_POS_1", acrobot::LINK_COM_POS_1),
            ("LINK_COM_POS_2", acrobot::LINK_COM_POS_2),
            ("LINK_MOI", acrobot::LINK_MOI),
            ("MAX_VEL_1", acrobot::MAX_VEL_1),
            ("MAX_VEL_2", acrobot::MAX_VEL_2),
            ("torque_noise_max", acrobot::TORQUE_NOISE_MAX),
        ],
    )?;
    // A tuple: the attribute is read-only, so no list to change in place.
    acrobot_attrs.set_item("AVAIL_TORQUE", PyTuple::new(py, acrobot::AVAIL_TORQUE)?)?;
    acrobot_attrs.set_item("book_or_nips", acrobot::BOOK_OR_NIPS)?;

    let all = PyDict::new(py);
    all.set_item(Task::CartPole.id(), cartpole_attrs)?;
    all.set_item(Task::Acrobot.id(), acrobot_attrs)?;
    Ok(all)
}

/// A dict of named floats.
fn numbers<'py>(py: Python<'py>, items: &[(&str, f64)]) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    for &(name, value) in items {
        dict.set_item(name, value)?;
    }
    Ok(dict)
}
