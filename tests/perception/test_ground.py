"""The supporting ground under vegetation, and the vegetation on it (``perception/_ground.py``)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from perception._classes import CLASS_NAMES, NUM_CLASSES
from perception._ground import class_solidity, support_surface

NAN = np.nan


def _ids(*names: str) -> np.ndarray:
    return np.array([CLASS_NAMES.index(n) for n in names])


# -- class_solidity -------------------------------------------------------------------------------


def test_grass_and_bush_are_permeable():
    np.testing.assert_array_equal(class_solidity(_ids("grass", "bush")), [-1, -1])


@pytest.mark.parametrize(
    "name",
    [
        *("tree", "pole", "vehicle", "container/generic-object", "building", "log", "bicycle"),
        *("person", "fence", "sign", "rock", "picnic-table", "bridge"),
    ],
)
def test_rigid_classes_are_solid(name):
    assert class_solidity(_ids(name)).tolist() == [1]


@pytest.mark.parametrize(
    "name", ["void", "dirt", "sand", "water", "sky", "asphalt", "gravel", "mulch", "rock-bed", "concrete"]
)
def test_ground_and_other_classes_are_neither(name):
    assert class_solidity(_ids(name)).tolist() == [0]


def test_unknown_and_out_of_range_ids_are_neither():
    out = class_solidity(np.array([-1, -7, NUM_CLASSES, NUM_CLASSES + 50, 10**9]))
    np.testing.assert_array_equal(out, [0, 0, 0, 0, 0])
    assert out.dtype == np.int8
    # every id has one value, and the two lists are what the table holds
    table = class_solidity(np.arange(NUM_CLASSES))
    assert set(np.flatnonzero(table < 0)) == set(_ids("grass", "bush"))
    assert np.count_nonzero(table > 0) == 13
    assert class_solidity(np.zeros(0, dtype=np.int64)).shape == (0,)


# -- support_surface ------------------------------------------------------------------------------


def _flat(shape=(9, 9), z=0.0) -> np.ndarray:
    return np.full(shape, z, dtype=np.float32)


def test_solid_tops_are_the_support_and_carry_no_vegetation():
    rng = np.random.default_rng(0)
    top = rng.uniform(-0.2, 0.2, (7, 8)).astype(np.float32)
    top[2, 3] = NAN  # a column with no surface point
    support, veg = support_surface(top, top.copy(), fill_px=2, low_px=5)
    np.testing.assert_array_equal(support, top)
    assert np.isnan(veg[2, 3]) and np.isnan(support[2, 3])
    np.testing.assert_array_equal(veg[np.isfinite(top)], 0.0)
    assert support.dtype == np.float32 and veg.dtype == np.float32


def test_the_solid_point_under_a_tuft_is_its_support():
    """A column whose top is permeable (grass at 0.2 m) and whose lowest point is solid ground."""
    top, solid = _flat(), _flat()
    top[4, 4] = 0.2
    support, veg = support_surface(top, solid, fill_px=1)
    assert support[4, 4] == 0.0
    assert veg[4, 4] == pytest.approx(0.2)


def test_an_all_permeable_column_takes_the_mean_of_its_solid_neighbours():
    top, solid = _flat(), _flat()
    solid[3, 5] = 0.08  # one of the eight neighbours is higher: the mean is 0.01 (the lowest is 0)
    top[4, 4], solid[4, 4] = 0.25, NAN
    support, veg = support_surface(top, solid, fill_px=1, low_px=3)
    assert support[4, 4] == pytest.approx(0.01, abs=1e-6)
    assert veg[4, 4] == pytest.approx(0.24, abs=1e-6)
    # the fill's reach is a square of 2 fill_px + 1: with fill_px = 2 the 24 around hold one 0.08
    support2, _ = support_surface(top, solid, fill_px=2)
    assert support2[4, 4] == pytest.approx(0.08 / 24, abs=1e-6)


def test_the_fill_is_never_above_the_columns_own_top():
    """Permeable points lower than the ground beside them: the support is the top (no vegetation)."""
    top, solid = _flat(z=0.3), _flat(z=0.3)
    top[4, 4], solid[4, 4] = 0.1, NAN
    support, veg = support_surface(top, solid, fill_px=1)
    assert support[4, 4] == pytest.approx(0.1)
    assert veg[4, 4] == 0.0


def test_beyond_the_fill_the_lowest_solid_within_low_px_else_unknown():
    """A 5 x 5 thicket (every point permeable) in a 13 x 13 field: its centre has no solid column
    within fill_px = 1; within low_px = 3 it sees the ring of ground around the thicket, whose lowest
    column there is -0.1 (a lower one at -0.5 lies farther)."""
    top, solid = _flat((13, 13), 0.0), _flat((13, 13), 0.0)
    top[4:9, 4:9], solid[4:9, 4:9] = 0.4, NAN
    solid[3, 6] = -0.1  # 3 columns from the centre (6, 6)
    solid[0, 0] = -0.5  # 6 away
    support, veg = support_surface(top, solid, fill_px=1, low_px=3)
    assert support[6, 6] == pytest.approx(-0.1)
    assert veg[6, 6] == pytest.approx(0.5)
    # the thicket's rim columns see solid ground within fill_px: the mean of it
    assert support[4, 6] == pytest.approx(-0.1 / 3, abs=1e-6)  # (3,5) (3,6) (3,7): 0, -0.1, 0
    # without the lowest-support fill, the centre's ground is unknown, and so its vegetation
    s0, v0 = support_surface(top, solid, fill_px=1, low_px=0)
    assert np.isnan(s0[6, 6]) and np.isnan(v0[6, 6])
    assert np.isfinite(s0[4, 6])
    # with a reach too short for the ground, too
    s1, v1 = support_surface(top, solid, fill_px=1, low_px=1)
    assert np.isnan(s1[6, 6]) and np.isnan(v1[6, 6])


# -- the lowest consistent returns: tufts --------------------------------------------------------

_TUFT = {"fill_px": 1, "peak_px": 1, "peak_min_m": 0.05, "peak_max_m": 0.3}


def test_a_narrow_tuft_is_opened_down_and_its_rise_is_vegetation():
    """A 2 x 2 support 0.2 m above flat ground (narrower than the 3 x 3 opening) is a tuft: its
    support is the ground and its rise vegetation."""
    top = _flat()
    top[3:5, 3:5] = 0.2
    support, veg = support_surface(top, top.copy(), **_TUFT)
    np.testing.assert_allclose(support, 0.0)
    np.testing.assert_allclose(veg[3:5, 3:5], 0.2, atol=1e-6)
    # the ground around carries none
    assert veg[0, 0] == 0 and veg[3, 6] == 0


def test_a_rise_below_peak_min_is_noise_and_stays():
    top = _flat()
    top[4, 4] = 0.04
    support, veg = support_surface(top, top.copy(), **_TUFT)
    assert support[4, 4] == pytest.approx(0.04)
    assert veg[4, 4] == 0


def test_a_narrow_thing_taller_than_peak_max_is_a_post_and_stays():
    top = _flat()
    top[4, 4] = 0.5
    support, veg = support_surface(top, top.copy(), **_TUFT)
    assert support[4, 4] == pytest.approx(0.5)
    np.testing.assert_array_equal(veg, 0.0)


def test_a_rigid_narrow_support_is_never_a_tuft():
    top = _flat()
    top[4, 4] = 0.2
    rigid = np.zeros(top.shape, dtype=bool)
    rigid[4, 4] = True
    support, veg = support_surface(top, top.copy(), rigid=rigid, **_TUFT)
    assert support[4, 4] == pytest.approx(0.2)
    np.testing.assert_array_equal(veg, 0.0)


@pytest.mark.parametrize("width", [3, 5])
def test_a_plateau_as_wide_as_the_opening_is_no_tuft(width):
    top = _flat((11, 11))
    top[3 : 3 + width, 3 : 3 + width] = 0.2
    support, veg = support_surface(top, top.copy(), **_TUFT)
    np.testing.assert_array_equal(support, top)
    np.testing.assert_array_equal(veg, 0.0)


def test_without_peak_px_no_tuft_is_opened():
    top = _flat()
    top[4, 4] = 0.2
    support, veg = support_surface(top, top.copy(), fill_px=1)
    assert support[4, 4] == pytest.approx(0.2) and veg[4, 4] == 0


def test_the_opening_ignores_unknown_columns():
    """A tuft beside a hole: the hole stays unknown, the tuft is opened against the known ground."""
    top = _flat()
    top[4, 4] = 0.2
    top[4, 5] = NAN
    support, veg = support_surface(top, top.copy(), **_TUFT)
    assert support[4, 4] == pytest.approx(0.0)
    assert np.isnan(support[4, 5]) and np.isnan(veg[4, 5])
    # a tuft on the rim of unseen ground (a row of columns, the ones beyond it unknown): the holes
    # lend the opening nothing, not even the tuft's own height
    row = np.array([[0.0, 0.0, 0.0, 0.0, 0.2, NAN, NAN, NAN]], dtype=np.float32)
    s_row, v_row = support_surface(row, row.copy(), **_TUFT)
    assert s_row[0, 4] == pytest.approx(0.0) and v_row[0, 4] == pytest.approx(0.2)
    assert np.isnan(s_row[0, 5:]).all()


# -- the 3 x 3 canopy rule --------------------------------------------------------------------------


def test_a_thickets_face_is_as_tall_as_its_top_behind_it():
    """Two vegetated columns over ground at 0: the face seen at 0.2 m, the top behind it at 0.4 m;
    the face's vegetation is the top's height. A column with less vegetation than peak_min_m beside
    them (0.03 m of litter) is no thicket and keeps its own."""
    top, solid = _flat(), _flat()
    top[4, 4], top[4, 5], top[3, 4] = 0.2, 0.4, 0.03
    support, veg = support_surface(top, solid, fill_px=1, peak_min_m=0.05)
    np.testing.assert_array_equal(support, 0.0)
    assert veg[4, 5] == pytest.approx(0.4)
    assert veg[4, 4] == pytest.approx(0.4)
    assert veg[3, 4] == pytest.approx(0.03)
    # a vegetated column two columns away is out of reach of the 3 x 3
    top2 = _flat()
    top2[4, 3], top2[4, 5] = 0.2, 0.4
    _, veg2 = support_surface(top2, _flat(), fill_px=1, peak_min_m=0.05)
    assert veg2[4, 3] == pytest.approx(0.2)


def test_the_canopy_is_measured_from_the_columns_own_support():
    """The face column stands on lower ground (-0.1) than the top behind it (0.1): its vegetation is
    the top's height above its own support."""
    top = np.array([[0.2, 0.45]], dtype=np.float32)
    solid = np.array([[-0.1, 0.1]], dtype=np.float32)
    support, veg = support_surface(top, solid, fill_px=0, peak_min_m=0.05)
    np.testing.assert_allclose(support, solid)
    np.testing.assert_allclose(veg, [[0.55, 0.35]], atol=1e-6)


# -- invariants -------------------------------------------------------------------------------------


@st.composite
def _columns(draw):
    shape = (draw(st.integers(1, 10)), draw(st.integers(1, 10)))
    ground = draw(hnp.arrays(np.float32, shape, elements=st.floats(-1.0, 1.0, width=32)))
    height = draw(hnp.arrays(np.float32, shape, elements=st.floats(0.0, 1.0, width=32)))
    state = draw(hnp.arrays(np.int8, shape, elements=st.integers(0, 3)))  # solid, veg, all-permeable, none
    top = np.where(state == 3, np.nan, ground + np.where(state == 0, 0, height)).astype(np.float32)
    solid_top = np.where(state <= 1, ground, np.nan).astype(np.float32)
    rigid = draw(hnp.arrays(np.bool_, shape))
    bound = draw(hnp.arrays(np.bool_, shape)) & ~rigid
    return top, solid_top, rigid, bound


@settings(max_examples=150, deadline=None)
@given(
    cols=_columns(),
    fill_px=st.integers(0, 3),
    low_px=st.integers(0, 4),
    peak_px=st.integers(0, 2),
    peak_min=st.floats(0.0, 0.2),
    peak_max=st.floats(0.05, 1.0),
    bound_px=st.integers(0, 3),
)
def test_support_and_vegetation_invariants(cols, fill_px, low_px, peak_px, peak_min, peak_max, bound_px):
    """The support is never above the column's top and unknown where the column has no surface
    point; the vegetation is known exactly where the support is, never negative, and at least
    the top's height above the support."""
    top, solid_top, rigid, bound = cols
    support, veg = support_surface(
        top,
        solid_top,
        fill_px=fill_px,
        low_px=low_px,
        peak_px=peak_px,
        peak_min_m=peak_min,
        peak_max_m=peak_max,
        rigid=rigid,
        upper_bound=bound,
        bound_px=bound_px,
    )
    assert support.shape == veg.shape == top.shape
    np.testing.assert_array_equal(np.isnan(veg), np.isnan(support))
    assert np.all(np.isnan(support[np.isnan(top)]))
    known = np.isfinite(support)
    assert np.all(support[known] <= top[known] + 1e-6)
    assert np.all(veg[known] >= 0)
    assert np.all(veg[known] >= top[known] - support[known] - 1e-6)
    # a solid column keeps its solid top unless it is a tuft (and a rigid one never is)
    solid = np.isfinite(solid_top)
    assert np.all(support[solid] <= solid_top[solid] + 1e-6)
    np.testing.assert_array_equal(support[solid & rigid], solid_top[solid & rigid])
    if peak_px == 0:
        np.testing.assert_array_equal(support[solid & ~bound], solid_top[solid & ~bound])
        if bound_px == 0:
            np.testing.assert_array_equal(support[solid], solid_top[solid])
    # with no fill, an all-permeable column has no support
    if fill_px == 0 and low_px == 0:
        assert np.all(np.isnan(support[~solid]))


def test_a_bushs_lowest_return_only_bounds_its_ground_from_above():
    """A bush column whose lowest return is a leaf 0.5 m up, ground seen at 0 beside it: the
    support is the ground's mean within bound_px, so the bush's vegetation is its full height."""
    top = np.array([[0.0, 0.0, 0.9, 0.9, 0.0, 0.1]], np.float32)
    solid = np.array([[0.0, 0.0, 0.5, 0.6, 0.0, 0.1]], np.float32)
    bound = np.array([[False, False, True, True, False, False]])
    support, veg = support_surface(top, solid, fill_px=0, upper_bound=bound, bound_px=2)
    np.testing.assert_allclose(support[0, 2:4], [0.0, 1 / 30], atol=1e-6)  # mean of 0, 0 / 0, 0, 0.1
    np.testing.assert_allclose(veg[0, 2], 0.9, atol=1e-6)
    # never above the bush's own lowest return, and nothing changes without ground in reach
    low = support_surface(
        top, np.where(bound, -0.2, solid).astype(np.float32), fill_px=0, upper_bound=bound, bound_px=2
    )[0]
    np.testing.assert_allclose(low[0, 2:4], -0.2)
    alone = support_surface(top[:, 2:4], solid[:, 2:4], fill_px=0, upper_bound=bound[:, 2:4], bound_px=2)[0]
    np.testing.assert_allclose(alone, solid[:, 2:4])
    off = support_surface(top, solid, fill_px=0, upper_bound=bound, bound_px=0)[0]
    np.testing.assert_array_equal(off, solid)
    # a log's top beside the bush is no ground: only the other columns count
    log = np.array([[False, False, False, False, False, True]])
    beside_log = support_surface(top, solid, fill_px=0, upper_bound=bound, bound_px=2, rigid=log)[0]
    np.testing.assert_allclose(beside_log[0, 2:4], [0.0, 0.0], atol=1e-6)
