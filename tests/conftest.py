"""Shared fixtures: each embedded robot is built once per test session."""

from __future__ import annotations

import numpy as np
import pytest

import wmra


@pytest.fixture(scope="session")
def pmm() -> wmra.MobileManipulator:
    return wmra.load_robot("pmm")


@pytest.fixture(scope="session")
def wmra_robot() -> wmra.MobileManipulator:
    return wmra.load_robot("wmra")


@pytest.fixture(scope="session")
def tiago() -> wmra.MobileManipulator:
    return wmra.load_robot("tiago")


@pytest.fixture(scope="session")
def robots(pmm, wmra_robot, tiago) -> dict[str, wmra.MobileManipulator]:
    return {"pmm": pmm, "wmra": wmra_robot, "tiago": tiago}


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20161213)


@pytest.fixture(scope="session")
def scenario_run():
    """``scenario_run(name, variant, **overrides)``: each scenario variant (with its
    overrides, e.g. ``bounds="seed"``) is run once per session."""
    from wmra.scenarios import get_scenario, run, scenario_robot

    robots: dict[tuple[str, str], wmra.MobileManipulator] = {}
    results: dict[tuple[object, ...], object] = {}

    def get(name: str, variant: str | None = None, **overrides: object):
        key = (name, variant, tuple(sorted(overrides.items())))
        if key not in results:
            sc = get_scenario(name)
            rkey = (sc.robot, sc.joint_limits)
            if rkey not in robots:
                robots[rkey] = scenario_robot(sc)
            results[key] = run(sc, variant, robot=robots[rkey], **overrides)
        return results[key]

    return get
