"""The tasks' settable attributes: gymnasium's physical attributes (CartPole's
``gravity``, ..., Acrobot's ``LINK_MASS_1``, ..., LunarLander's ``gravity``,
``enable_wind``, ``wind_power``, ``turbulence_power``), read and assigned as
on gymnasium's envs.

An assignment reaches the Rust dynamics through the env's snapshot (the
field of the dynamics is changed and the snapshot restored), so it takes
effect exactly where gymnasium's would: CartPole's and Acrobot's at the next
step, LunarLander's ``gravity`` at the next reset (gymnasium builds its
Box2D world there), its wind arguments at the next step. The value reads back
as assigned.
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from . import _core


def _real(name: str, value: Any) -> float:
    """A finite real number as a float (what gymnasium's float arithmetic makes of it)."""
    if isinstance(value, (str, bytes)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {value!r} ({type(value)})")
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return out


def _torques(name: str, value: Any) -> list[float]:
    """Acrobot's ``AVAIL_TORQUE``: three finite numbers, one per action."""
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) and not hasattr(value, "__array__"):
        raise TypeError(f"{name} must be a sequence of 3 numbers, got {value!r} ({type(value)})")
    items = list(value)
    if len(items) != 3:
        raise ValueError(f"{name} must hold 3 torques (one per action), got {len(items)}")
    return [_real(f"{name}[{i}]", v) for i, v in enumerate(items)]


def _lunar_gravity(name: str, value: Any) -> float:
    g = _real(name, value)
    # The check of gymnasium's constructor (an assignment there is not checked,
    # but its reset would build a world the rules were not written for).
    assert -12.0 < g and g < 0.0, f"gravity (current value: {g}) must be between -12 and 0"
    return g


@dataclass(frozen=True)
class Attribute:
    """One settable attribute: its gymnasium name, where it lives in the
    dynamics' snapshot, how a Python value becomes the snapshot's value."""

    name: str
    #: Section of the dynamics' snapshot ("physics" or "config") and field.
    section: str
    field: str
    to_core: Callable[[str, Any], Any]
    #: The value read before any assignment (None: the env supplies it).
    default: Any = None
    #: How the value reads back: as assigned (None) or converted.
    read: Callable[[Any], Any] | None = None


def _cartpole() -> dict[str, Attribute]:
    c = _core.TASK_CONSTANTS["CartPole-v1"]
    names = ("gravity", "masscart", "masspole", "total_mass", "length", "polemass_length", "force_mag", "tau",
             "theta_threshold_radians", "x_threshold")
    out = {n: Attribute(n, "physics", n, _real, c[n]) for n in names}
    out["kinematics_integrator"] = Attribute(
        "kinematics_integrator", "physics", "euler", lambda _n, v: bool(v == "euler"), c["kinematics_integrator"])
    return out


def _acrobot() -> dict[str, Attribute]:
    c = _core.TASK_CONSTANTS["Acrobot-v1"]
    names = ("dt", "LINK_LENGTH_1", "LINK_LENGTH_2", "LINK_MASS_1", "LINK_MASS_2", "LINK_COM_POS_1",
             "LINK_COM_POS_2", "LINK_MOI", "MAX_VEL_1", "MAX_VEL_2", "torque_noise_max")
    out = {n: Attribute(n, "physics", n.lower(), _real, c[n]) for n in names}
    out["AVAIL_TORQUE"] = Attribute("AVAIL_TORQUE", "physics", "avail_torque", _torques, tuple(c["AVAIL_TORQUE"]),
                                    read=tuple)
    out["book_or_nips"] = Attribute("book_or_nips", "physics", "nips", lambda _n, v: bool(v == "nips"),
                                    c["book_or_nips"])
    return out


def _lunar_lander() -> dict[str, Attribute]:
    return {
        "gravity": Attribute("gravity", "config", "gravity", _lunar_gravity),
        "enable_wind": Attribute("enable_wind", "config", "enable_wind", lambda _n, v: bool(v)),
        "wind_power": Attribute("wind_power", "config", "wind_power", _real),
        "turbulence_power": Attribute("turbulence_power", "config", "turbulence_power", _real),
    }


#: ``{task id: {attribute name: Attribute}}``.
ATTRIBUTES: dict[str, dict[str, Attribute]] = {
    "CartPole-v1": _cartpole(),
    "Acrobot-v1": _acrobot(),
    "LunarLander-v3": _lunar_lander(),
    "LunarLanderContinuous-v3": _lunar_lander(),
}


def dynamics_of(snapshot: dict[str, Any]) -> dict[str, Any]:
    """The dynamics' part of a single env's snapshot (below any wrappers)."""
    while "dynamics" not in snapshot:
        snapshot = snapshot["inner"]
    return snapshot["dynamics"]


def assign(core: Any, attr: Attribute, values: Sequence[Any], copies: Sequence[int] | None = None) -> list[Any]:
    """Writes ``values`` (one per copy in ``copies``; a single env when None) into
    the dynamics of ``core``; returns the core's values. Nothing changes when a
    value is invalid."""
    core_values = [attr.to_core(attr.name, v) for v in values]
    root = json.loads(core.snapshot())
    if copies is None:
        targets = [dynamics_of(root)]
    else:
        targets = [root["copies"][i]["dynamics"] for i in copies]
    for dyn, v in zip(targets, core_values, strict=True):
        dyn[attr.section][attr.field] = v
    core.restore(json.dumps(root))
    return core_values


def settable(task: str, name: str, default: Callable[[Any], Any] | None = None) -> property:
    """The property ``name`` of a single env of ``task``: reads the value last
    assigned (gymnasium's default before), assigning it changes the dynamics."""
    attr = ATTRIBUTES[task][name]

    def get(self: Any) -> Any:
        if name in self._attrs:
            value = self._attrs[name]
        else:
            value = attr.default if default is None else default(self)
        return attr.read(value) if attr.read is not None else value

    def set_(self: Any, value: Any) -> None:
        assign(self._core, attr, [value])
        self._attrs[name] = value

    return property(get, set_, doc=f"gymnasium's ``{name}``, settable: an assignment reaches the dynamics "
                                   "(from the next step; LunarLander's gravity from the next reset).")
