import os
from pathlib import Path

import pytest

os.environ.setdefault("DVC_NO_ANALYTICS", "1")

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def params():
    from quad.config import load_params

    return load_params(REPO / "params.yaml")


@pytest.fixture(scope="session")
def params_path():
    return REPO / "params.yaml"
