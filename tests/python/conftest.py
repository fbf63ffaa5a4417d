"""Shared setup of the ibc_gym Python test suite.

The SDL drivers are set before anything can import pygame, so that
``render_mode="human"`` (which ``check_env`` also tries) works headless.
"""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import gymnasium  # noqa: E402
import pytest  # noqa: E402

import ibc_gym  # noqa: E402,F401  (registers the ibc_gym/ ids)

TASKS = ("CartPole-v1", "Acrobot-v1")


@pytest.fixture(params=TASKS)
def task(request) -> str:
    """Each plain gymnasium task id ("CartPole-v1", "Acrobot-v1")."""
    return request.param


@pytest.fixture(autouse=True)
def _registered():
    # Every test needs the ids; a failing import would already have stopped
    # collection, this guards against a test deregistering them.
    assert "ibc_gym/CartPole-v1" in gymnasium.registry
    assert "ibc_gym/Acrobot-v1" in gymnasium.registry
    yield
