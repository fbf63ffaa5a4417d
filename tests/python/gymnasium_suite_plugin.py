"""A pytest plugin that runs gymnasium's own test suite on ibc_gym's envs.

Loaded with ``-p gymnasium_suite_plugin`` into a pytest run of gymnasium's
``tests/`` folder (``test_gymnasium_suite.py`` starts two such runs):

- ``--ids=ibc_gym``: gymnasium's classes ``CartPoleEnv``,
  ``CartPoleVectorEnv``, ``AcrobotEnv`` and ``LunarLander`` are ibc_gym's,
  so its ids ``CartPole-v0``, ``CartPole-v1``, ``Acrobot-v1``,
  ``LunarLander-v3`` and ``LunarLanderContinuous-v3`` make ibc_gym's envs
  (and, through ibc_gym's vector entry points, its native vector envs).
  Every test that names one of these ids or classes, or iterates over the
  registered envs, then runs on ibc_gym's.
- ``--ids=gymnasium``: the suite as it is, on gymnasium's own envs.

``--outcomes=PATH`` writes ``{node id: outcome}`` of every test (the call
phase, or the failing or skipping setup) as JSON, for the comparison.
"""

from __future__ import annotations

import dataclasses
import json
import os

import pytest

#: gymnasium's env classes (module, name) -> ibc_gym's class and, for a
#: single env, the vector env its ids get.
SUBSTITUTED = {
    ("gymnasium.envs.classic_control.cartpole", "CartPoleEnv"): ("CartPoleEnv", "CartPoleVectorEnv"),
    ("gymnasium.envs.classic_control.cartpole", "CartPoleVectorEnv"): ("CartPoleVectorEnv", None),
    ("gymnasium.envs.classic_control.acrobot", "AcrobotEnv"): ("AcrobotEnv", "AcrobotVectorEnv"),
    ("gymnasium.envs.box2d.lunar_lander", "LunarLander"): ("LunarLanderEnv", "LunarLanderVectorEnv"),
}


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("gymnasium suite")
    group.addoption("--ids", choices=("ibc_gym", "gymnasium"), default="gymnasium",
                    help="whose envs the suite's gymnasium ids run on")
    group.addoption("--outcomes", default=None, help="write {node id: outcome} as JSON to this path")
    group.addoption("--only-substituted", action="store_true",
                    help="deselect the tests parametrized over other envs only (CarRacing-v3, Ant-v4, ...)")


def substitutable_ids() -> list[str]:
    """The registered ids that make one of the classes in ``SUBSTITUTED``."""
    import gymnasium as gym

    entry_points = {f"{module}:{name}" for module, name in SUBSTITUTED}
    return sorted(env_id for env_id, spec in gym.registry.items()
                  if isinstance(spec.entry_point, str) and spec.entry_point in entry_points)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """With ``--only-substituted``: leaves out the tests whose parameters name
    registered envs none of which is substituted (the same in both runs)."""
    if not config.getoption("--only-substituted"):
        return
    import re

    import gymnasium as gym

    ours = set(substitutable_ids())
    pattern = re.compile("|".join(rf"(?<![\w/]){re.escape(i)}(?![\w.])" for i in sorted(gym.registry, key=len,
                                                                                           reverse=True)))
    keep, drop = [], []
    for item in items:
        params = item.nodeid.partition("[")[2]
        named = set(pattern.findall(params))
        (drop if named and not named & ours else keep).append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep


def substitute() -> list[str]:
    """Puts ibc_gym's envs in the place of gymnasium's; returns the ids that now make ibc_gym's.

    gymnasium's classes become ibc_gym's in every module that exports them
    (so the registry's entry points, strings such as
    ``gymnasium.envs.classic_control.cartpole:CartPoleEnv``, load ibc_gym's,
    and so do the tests that import the classes), and the ids registered with
    them get ibc_gym's native vector entry points (as ``ibc_gym/...`` have).
    This runs before the suite is collected, so the suite's lists of
    registered envs (``tests.envs.utils``) are built from ibc_gym's.
    """
    import importlib

    import gymnasium as gym

    import ibc_gym

    for (module_name, name), (ours, _) in SUBSTITUTED.items():
        module = importlib.import_module(module_name)
        package = importlib.import_module(module_name.rsplit(".", 1)[0])
        for m in (module, package):
            if getattr(m, name, None) is not None:
                setattr(m, name, getattr(ibc_gym, ours))
    entry_points = {f"{module}:{name}": vector for (module, name), (_, vector) in SUBSTITUTED.items() if vector}
    substituted = []
    for env_id, spec in list(gym.registry.items()):
        if isinstance(spec.entry_point, str) and spec.entry_point in entry_points:
            gym.registry[env_id] = dataclasses.replace(
                spec, vector_entry_point=f"ibc_gym.vector:{entry_points[spec.entry_point]}"
            )
            substituted.append(env_id)
    for env_id in substituted:
        made = gym.make(env_id, disable_env_checker=True).unwrapped
        assert isinstance(made, ibc_gym.RustEnv), f"{env_id} still makes {type(made)}"
        made.close()
    return sorted(substituted)


#: The outcome of every test of this run.
OUTCOMES: dict[str, str] = {}
#: The ids that make ibc_gym's envs in this run.
SUBSTITUTED_IDS: list[str] = []


def pytest_configure(config: pytest.Config) -> None:
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    if config.getoption("--ids") == "ibc_gym":
        SUBSTITUTED_IDS.extend(substitute())


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if report.when == "call" or (report.when == "setup" and report.outcome != "passed"):
        OUTCOMES[report.nodeid] = report.outcome
    elif report.when == "teardown" and report.outcome == "failed":
        OUTCOMES[report.nodeid] = "failed"


def pytest_collectreport(report: pytest.CollectReport) -> None:
    # A module that cannot be imported (an optional dependency of gymnasium's
    # tests missing) fails to collect in both runs alike.
    if report.failed:
        OUTCOMES[report.nodeid] = "collection error"


def pytest_sessionfinish(session: pytest.Session) -> None:
    path = session.config.getoption("--outcomes")
    if path:
        with open(path, "w") as f:
            json.dump({"ids": session.config.getoption("--ids"), "substituted": SUBSTITUTED_IDS, "outcomes": OUTCOMES}, f, indent=0, sort_keys=True)
