import numpy as np

from quad.config import GaitConfig
from quad.control.gait import Gait


def _gait(kind, cycle=10, stance=5, tps=13):
    return Gait.from_config(GaitConfig(kind=kind, cycle_segments=cycle, stance_segments=stance), tps)


def test_trot_contact_table():
    g = _gait("trot")
    table = g.horizon_contacts(0, 10).astype(int)
    expected = np.array([[1, 0, 0, 1]] * 5 + [[0, 1, 1, 0]] * 5)
    np.testing.assert_array_equal(table, expected)
    # Periodic, diagonal pairs in phase, 50 % duty.
    np.testing.assert_array_equal(g.horizon_contacts(130, 10), g.horizon_contacts(0, 10))
    ticks = np.arange(g.cycle_ticks * 3)
    c = g.contact(ticks)
    np.testing.assert_array_equal(c[:, 0], c[:, 3])
    np.testing.assert_array_equal(c[:, 1], c[:, 2])
    np.testing.assert_array_equal(c[:, 0], ~c[:, 1])
    assert c.mean() == 0.5


def test_horizon_table_equals_per_tick_contacts():
    g = _gait("trot")
    for tick in (0, 7, 13, 64, 1000):
        table = g.horizon_contacts(tick, 15)
        for k in range(15):
            np.testing.assert_array_equal(table[k], g.contact(tick + 13 * k))


def test_other_gaits():
    assert _gait("stand").contact(np.arange(500)).all()
    pace = _gait("pace").contact(np.arange(130))
    np.testing.assert_array_equal(pace[:, 0], pace[:, 2])   # left pair together
    bound = _gait("bound").contact(np.arange(130))
    np.testing.assert_array_equal(bound[:, 0], bound[:, 1])  # front pair together
    np.testing.assert_array_equal(bound[:, 0], ~bound[:, 2])


def test_swing_progress_and_touchdown_clock():
    g = _gait("trot")
    for tick in range(0, 2 * g.cycle_ticks):
        c = g.contact(tick)
        prog = g.swing_progress(tick)
        assert np.all(prog[c] == 0.0)
        assert np.all((prog[~c] >= 0.0) & (prog[~c] < 1.0))
        to_td = g.ticks_to_touchdown(tick)
        # A foot touches down exactly when the clock says so.
        for leg in range(4):
            td = tick + to_td[leg]
            assert g.contact(td)[leg]
            assert to_td[leg] == 0 or not g.contact(td - 1)[leg]
