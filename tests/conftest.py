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
