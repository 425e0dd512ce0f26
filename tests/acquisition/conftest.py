"""Fixtures for the acquisition tests: the small phantom, headsq, analytic heads."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def phantom_small():
    from sample_volumes import make_phantom

    return make_phantom("small", seed=0)


@pytest.fixture(scope="session")
def headsq(headsq_path):
    from pipeline.io import read_volume

    return read_volume(headsq_path)


@pytest.fixture(scope="session")
def headsq_scan(headsq):
    from pipeline.acquisition import range_scan

    return range_scan(headsq)


@pytest.fixture(scope="session")
def phantom_scan(phantom_small):
    from pipeline.acquisition import range_scan

    return range_scan(phantom_small.ct)
