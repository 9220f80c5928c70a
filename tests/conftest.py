import os
import re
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


_RAY_TEST = re.compile(r"(^|_)ray(_|$)")


def _xdist_group(item: pytest.Item) -> str:
    """The worker group of a test under ``pytest -n 2 --dist loadgroup`` (make test): every test that
    starts Ray in one group ("ray": a module test_ray_*, or a test named ..._ray_...), since a second
    local ray.init joins the newest cluster of the machine instead of starting its own; every other
    test with the rest of its module, so a module's fixtures are built once."""
    module = item.path.stem
    if module.startswith("test_ray_") or _RAY_TEST.search(getattr(item, "originalname", item.name)):
        return "ray"
    return module


@pytest.hookimpl(tryfirst=True)     # before xdist's own hook, which reads the groups into the node ids
def pytest_collection_modifyitems(config, items):
    for item in items:
        item.add_marker(pytest.mark.xdist_group(_xdist_group(item)))
