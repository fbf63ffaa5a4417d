//! `ibc_gym._core.TASK_CONSTANTS`: the physical constants of CartPole-v1 and
//! Acrobot-v1 under the names of gymnasium's env attributes, read from the
//! envs crate, so Python repeats none of them.

use ibc_envs::{Task, acrobot, cartpole};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

/// `{task id: {gymnasium attribute: value}}`.
pub(crate) fn task_constants(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let cartpole_attrs = PyDict::new(py);
    cartpole_attrs.set_item("gravity", cartpole::GRAVITY)?;
    cartpole_attrs.set_item("masscart", cartpole::MASS_CART)?;
    cartpole_attrs.set_item("masspole", cartpole::MASS_POLE)?;
    cartpole_attrs.set_item("total_mass", cartpole::TOTAL_MASS)?;
    cartpole_attrs.set_item("length", cartpole::HALF_LENGTH)?;
    cartpole_attrs.set_item("polemass_length", cartpole::POLEMASS_LENGTH)?;
    cartpole_attrs.set_item("force_mag", cartpole::FORCE_MAG)?;
    cartpole_attrs.set_item("tau", cartpole::TAU)?;
    cartpole_attrs.set_item("kinematics_integrator", cartpole::KINEMATICS_INTEGRATOR)?;
    cartpole_attrs.set_item("theta_threshold_radians", cartpole::THETA_THRESHOLD)?;
    cartpole_attrs.set_item("x_threshold", cartpole::X_THRESHOLD)?;

    let acrobot_attrs = PyDict::new(py);
    acrobot_attrs.set_item("dt", acrobot::DT)?;
    acrobot_attrs.set_item("LINK_LENGTH_1", acrobot::LINK_LENGTH_1)?;
    acrobot_attrs.set_item("LINK_LENGTH_2", acrobot::LINK_LENGTH_2)?;
    acrobot_attrs.set_item("LINK_MASS_1", acrobot::LINK_MASS_1)?;
    acrobot_attrs.set_item("LINK_MASS_2", acrobot::LINK_MASS_2)?;
    acrobot_attrs.set_item("LINK_COM_POS_1", acrobot::LINK_COM_POS_1)?;
    acrobot_attrs.set_item("LINK_COM_POS_2", acrobot::LINK_COM_POS_2)?;
    acrobot_attrs.set_item("LINK_MOI", acrobot::LINK_MOI)?;
    acrobot_attrs.set_item("MAX_VEL_1", acrobot::MAX_VEL_1)?;
    acrobot_attrs.set_item("MAX_VEL_2", acrobot::MAX_VEL_2)?;
    // A tuple: the attribute is read-only, so no list to change in place.
    acrobot_attrs.set_item("AVAIL_TORQUE", PyTuple::new(py, acrobot::AVAIL_TORQUE)?)?;
    acrobot_attrs.set_item("torque_noise_max", acrobot::TORQUE_NOISE_MAX)?;
    acrobot_attrs.set_item("book_or_nips", acrobot::BOOK_OR_NIPS)?;

    let all = PyDict::new(py);
    all.set_item(Task::CartPole.id(), cartpole_attrs)?;
    all.set_item(Task::Acrobot.id(), acrobot_attrs)?;
    Ok(all)
}
