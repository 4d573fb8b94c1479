"""Shared test set-up: Warp on the CPU (CI has no GPU; sim keeps Warp's output off stdout), episode helper."""

import os

import pytest
import warp as wp

DEVICE = os.environ.get("ICECARVE_TEST_DEVICE", "cpu")


@pytest.fixture(scope="session")
def device() -> str:
    """The Warp device tests run on: CPU unless ICECARVE_TEST_DEVICE says otherwise."""
    wp.init()
    return DEVICE


def _play(env, policy, obs) -> dict:
    """Step ``env`` with ``policy`` from ``obs`` to the episode's end, each action checked to lie in the action
    space; returns the last info."""
    done, info = False, {}
    while not done:
        a = policy(obs)
        assert env.action_space.contains(a)
        obs, _, term, trunc, info = env.step(a)
        done = term or trunc
    return info


@pytest.fixture
def play():
    """:func:`_play`: play an episode to its end, every action in the action space."""
    return _play
