import os
from pathlib import Path

import pytest

import quad  # noqa: F401  # first, before any test module imports numpy or torch: it pins the float paths

os.environ.setdefault("DVC_NO_ANALYTICS", "1")

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def params():
    from quad.config import load_params

    return load_params(REPO / "params.yaml")


@pytest.fixture(scope="session")
def params_path():
    return REPO / "params.yaml"
