import numpy as np
import pytest

from quad.config import STATE_NAMES
from quad.metrics import COMPOSITE_ELEMENTS, composite_norm, error_norms
from quad.reference.plain import composite_from_table

# Tables III and V of the paper: e_1..e_10 = height, v (x, y, z), rpy, w (x, y, z); and the composite.
# The printed norms are rounded to 0.01, so the recomputed composite agrees to about 0.01.
PAPER = {
    "III manual": ([0.23, 1.94, 1.99, 1.06, 0.22, 1.08, 0.13, 1.76, 4.28, 1.07], 5.71),
    "III FCNN": ([0.14, 3.86, 0.51, 1.13, 0.11, 0.97, 0.12, 1.08, 2.15, 0.93], 4.91),
    "V manual": ([0.06, 1.02, 2.27, 0.43, 0.72, 0.17, 0.16, 1.79, 1.80, 1.67], 4.03),
    "V FCNN": ([0.10, 0.52, 0.84, 0.27, 0.70, 0.19, 0.27, 1.66, 0.47, 0.54], 2.22),
}


@pytest.mark.parametrize("name", PAPER)
def test_paper_composites(name):
    norms, composite = PAPER[name]
    assert composite_from_table(norms) == pytest.approx(composite, abs=0.01)
    # The same through the 12-element path: place the table's values by name.
    full = np.zeros(12)
    for element, value in zip(COMPOSITE_ELEMENTS, norms, strict=True):
        full[STATE_NAMES.index(element)] = value
    full[STATE_NAMES.index("px")] = 99.0  # horizontal position is not in the composite
    assert composite_norm(full) == pytest.approx(composite, abs=0.01)


def test_error_norms_per_element():
    ref = np.zeros((4, 12))
    state = np.zeros((4, 12))
    state[:, 5] = [0.0, 0.3, 0.0, 0.4]
    norms = error_norms(state, ref)
    assert norms[5] == pytest.approx(0.5)
    assert np.count_nonzero(norms) == 1


def test_shape_errors():
    with pytest.raises(ValueError, match=r"\(K, 12\)"):
        error_norms(np.zeros((3, 12)), np.zeros((4, 12)))
    with pytest.raises(ValueError, match="12 error norms"):
        composite_norm(np.zeros(10))
