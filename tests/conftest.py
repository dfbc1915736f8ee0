"""Shared fixtures: the built-in paper scenarios (MECHANICS.md section 9)."""

from __future__ import annotations

import os

import pytest

# kernels compile in process, as they always did, so that no test's stderr carries the
# cold-start notice (tests/test_cold_start.py asks for the default explicitly)
os.environ.setdefault("CONTACT_MODES_JIT", "now")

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
