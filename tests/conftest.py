"""Shared fixtures: the built-in paper scenarios (MECHANICS.md section 9)."""

from __future__ import annotations

import pytest

from rrt_inhand import load_scenario


@pytest.fixture(scope="session")
def s1():
    return load_scenario("s1-single-pivot")


@pytest.fixture(scope="session")
def s2():
    return load_scenario("s2-two-point")


@pytest.fixture(scope="session")
def s3():
    return load_scenario("s3-edge-pivot")


@pytest.fixture(scope="session")
def m1():
    return load_scenario("m1-pivot-then-lean")
