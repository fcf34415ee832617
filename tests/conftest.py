"""Shared fixtures: the built-in parameter sets and a fixed random seed."""

from __future__ import annotations

import numpy as np
import pytest

from sma_opt.parameters import available_sets, load_parameters

SHIPPED_SETS = available_sets()


@pytest.fixture(params=SHIPPED_SETS)
def shipped_params(request):
    """Each built-in parameter set in turn."""
    return load_parameters(request.param)


@pytest.fixture
def rng():
    return np.random.default_rng(20121214)
