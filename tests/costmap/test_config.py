"""Every parameter settable: ``[analysis]`` and ``[costmap]`` tables, checked on load, laid over key by key."""

from __future__ import annotations

import pickle

import pytest

from costmap import CostmapParams, ParamTables, StackParams, UnknownPolicy, load_params, param_tables
from perception import AnalysisParams, ConfigError


def _file(tmp_path, text: str):
    path = tmp_path / "tuned.toml"
    path.write_text(text)
    return path


def test_a_params_file_sets_both_tables(tmp_path):
    path = _file(
        tmp_path,
        """
        [analysis]
        voxel_m = 0.2
        support_min_points = 4
        drop_range_m = 15     # an integer for a float field
        [costmap]
        unknown_policy = "lethal"
        inflation_radius_m = 0.5
        inflate_unknown = true
        """,
    )
    tables = load_params(path)
    stack = tables.apply()
    assert stack.analysis == AnalysisParams(voxel_m=0.2, support_min_points=4, drop_range_m=15.0)
    assert isinstance(stack.analysis.drop_range_m, float)
    assert stack.costmap == CostmapParams(
        unknown_policy=UnknownPolicy.LETHAL, inflation_radius_m=0.5, inflate_unknown=True
    )
    assert load_params(_file(tmp_path, "")).apply() == StackParams()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[analysis]\nvoxl_m = 0.1\n", "unknown key 'analysis.voxl_m'"),
        ("[planner]\nx = 1\n", "unknown key 'planner'"),
        ("analysis = 3\n", "key 'analysis' must be a table"),
        ('[analysis]\nvoxel_m = "fine"\n', "key 'analysis.voxel_m' must be a number"),
        ("[analysis]\nsupport_min_points = 2.5\n", "key 'analysis.support_min_points' must be an integer"),
        ("[analysis]\nmin_neighbours = true\n", "key 'analysis.min_neighbours' must be an integer"),
        ("[analysis]\nvoxel_m = nan\n", "key 'analysis.voxel_m' must be finite"),
        ("[analysis]\nvoxel_m = -0.1\n", "'voxel_m' must be"),
        ("[analysis]\nedge_low_m = 0.2\nedge_high_m = 0.1\n", "'edge_low_m'"),
        ('[costmap]\nunknown_policy = "maybe"\n', "key 'costmap.unknown_policy' must be one of keep"),
        ("[costmap]\ninflate_unknown = 1\n", "key 'costmap.inflate_unknown' must be true or false"),
        ("[costmap]\nresolution_m = 0\n", "'resolution_m' must be"),
        ("[analysis\n", "not valid TOML"),
        # lengths and counts with no upper bound once ran for minutes at GBs of memory, overflowed, or
        # emptied the analysis silently
        (
            "[analysis]\nhole_fill_m = 200\n",
            r"'hole_fill_m' must be in \[0, 32 voxels\] \(\[0, 3\.2\] m\), got 200",
        ),
        ("[analysis]\npeak_width_m = 2000\n", r"'peak_width_m' must be in \[0, 32 voxels\]"),
        ("[analysis]\nstep_sample_m = 2000\n", r"'step_sample_m' must be in \(0, 32 voxels\]"),
        (
            "[analysis]\nsupport_min_points = 100000000000\n",
            r"'support_min_points' must be an integer in \[0, 1000\]",
        ),
        ("[costmap]\ncost_exponent = 1e9\n", r"'cost_exponent' must be in \[0\.1, 4\], got 1e\+09"),
        ("[costmap]\ncost_weight = 1e300\n", r"'cost_weight' must be in \[0\.01, 100\], got 1e\+300"),
        ("[costmap]\ninflation_radius_m = 50\n", r"'inflation_radius_m' must be None .* or in \[0, 15\] m"),
    ],
)
def test_a_bad_params_file_names_the_key(tmp_path, text, message):
    with pytest.raises(ConfigError, match=message) as err:
        load_params(_file(tmp_path, text))
    assert "tuned.toml" in str(err.value)


def test_a_missing_params_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_params(tmp_path / "none.toml")


def test_tables_lay_over_key_by_key_and_pickle():
    scenario = param_tables({"analysis": {"voxel_m": 0.2, "clear_misses": 2}}, source="scenario s.toml")
    tuned = param_tables(
        {"analysis": {"clear_misses": 6}, "costmap": {"margin_m": 0.5}}, source="params t.toml"
    )
    base = StackParams(analysis=AnalysisParams(voxel_m=0.05, support_min_points=1))
    stack = scenario.then(tuned).apply(base)
    assert stack.analysis == AnalysisParams(voxel_m=0.2, support_min_points=1, clear_misses=6)
    assert stack.costmap.margin_m == 0.5 and scenario.then(None) is scenario
    back = pickle.loads(pickle.dumps(tuned))  # a study sends them to its workers
    assert back == tuned and isinstance(back, ParamTables)
    with pytest.raises(
        ConfigError, match=r"scenario s.toml: .*'change_threshold_m' must be in \(0, 2 voxels\]"
    ):
        param_tables({"analysis": {"change_threshold_m": -1}}, source="scenario s.toml").apply()


def test_keys_laid_over_a_file_before_its_range_check(tmp_path):
    """``hole_fill_m = 5`` is 50 voxels at 0.1 m (refused) and 25 at 0.2 m (fine): the check reads the
    voxel the keys laid over the file give, as ``trav analyse --params F --voxel 0.2`` does."""
    path = tmp_path / "p.toml"
    path.write_text("[analysis]\nhole_fill_m = 5\nvoxel_m = 0.1\n")
    with pytest.raises(ConfigError, match=r"'hole_fill_m' must be in \[0, 32 voxels\]"):
        load_params(path)
    tables = load_params(path, over=ParamTables({"voxel_m": 0.2}, source="--voxel"))
    params = tables.apply().analysis
    assert params.voxel_m == 0.2 and params.hole_fill_m == 5.0
