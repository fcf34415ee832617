"""Shared fixtures: the built-in parameter sets, a fixed random seed, the problems/ scripts as modules."""

from __future__ import annotations

import importlib.util
from pathlib import Path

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


@pytest.fixture(scope="session")
def problem_script():
    """``problem_script(name)``: the script ``problems/<name>.py`` loaded as a module (once per session)."""
    loaded = {}

    def load(name: str):
        if name not in loaded:
            path = Path(__file__).resolve().parents[1] / "problems" / f"{name}.py"
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            loaded[name] = module
        return loaded[name]

    return load
