"""The geometric check: the rule on hand-made maps, and `match` returning the map the rule kept."""

from dataclasses import replace

import numpy as np
import pytest

from demo2robot.datasets.synthetic.categories import CATEGORIES
from demo2robot.datasets.synthetic.generate import make_instance
from demo2robot.matching import geometric_check, matcher
from demo2robot.matching.geometric_check import check, feature_residual
from demo2robot.matching.matcher import MatchConfig, match_inputs, prepare_input, with_features
from demo2robot.matching.partial import PartialConfig

N = 40
X = np.linspace(0.0, 1.0, N)
FLIP, SAME = np.arange(N)[::-1].copy(), np.arange(N)
MASS = np.full(N, 1.0 / N)


def test_residual_is_the_area_weighted_mean_squared_feature_distance():
    source = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    target = np.zeros((2, 2))
    mass = np.array([1.0, 3.0])
    # target 0 -> source 1 (distance^2 1), target 1 -> source 2 (distance^2 4): (1 * 1 + 3 * 4) / 4
    assert feature_residual(source, target, np.array([1, 2]), mass) == pytest.approx(13 / 4)
    assert feature_residual(source, source[[0, 1]], np.array([0, 1]), mass) == 0.0


def _shape(learned_says: np.ndarray):
    """Geometric features that single out each end (x itself); learned ones from `learned_says`."""
    geometric = (X[:, None], X[:, None])
    learned_s = np.abs(X - 0.5)[:, None] + 0.01 * np.sin(7 * X)[:, None]
    return geometric, (learned_s, learned_s[learned_says])


def test_a_flip_the_learned_features_cannot_see_goes_to_hks_wks():
    # the learned features are symmetric end for end: both maps fit them about as well
    geometric, learned = _shape(SAME)
    outcome = check(learned, geometric, MASS, by_learned=FLIP, by_geometric=SAME)
    assert outcome.kept == "hks-wks"
    assert outcome.geometric_under_geometric < outcome.geometric_under_learned


def test_a_map_the_learned_features_reject_is_not_taken():
    geometric, learned = _shape(SAME)
    # learned features that are not symmetric and say the flip is right
    tilted = (learned[0] + X[:, None], (learned[0] + X[:, None])[FLIP] + 0.001 * np.cos(5 * X)[:, None])
    outcome = check(tilted, geometric, MASS, by_learned=FLIP, by_geometric=SAME)
    assert outcome.learned_under_geometric > geometric_check.LEARNED_SLACK * outcome.learned_under_learned
    assert outcome.kept == "features"
    # a slack wide enough lets it through
    assert check(tilted, geometric, MASS, FLIP, SAME, slack=np.inf).kept == "hks-wks"


def test_a_tie_on_hks_wks_keeps_the_features_map():
    geometric, learned = _shape(SAME)
    assert check(learned, geometric, MASS, by_learned=SAME, by_geometric=SAME).kept == "features"


def test_the_learned_bound_is_strict():
    # learned residuals 1 under the learned map, exactly 4 under HKS/WKS's; HKS/WKS fits its own map exactly
    learned = (np.array([[1.0], [2.0], [2.0]]), np.zeros((2, 1)))
    geometric = (np.array([[5.0], [0.0], [0.0]]), np.zeros((2, 1)))
    by_learned, by_geometric, mass = np.array([0, 0]), np.array([1, 2]), np.ones(2)
    outcome = check(learned, geometric, mass, by_learned, by_geometric)
    assert (outcome.learned_under_learned, outcome.learned_under_geometric) == (1.0, 4.0)
    assert geometric_check.LEARNED_SLACK == 4.0 and outcome.kept == "features"
    assert check(learned, geometric, mass, by_learned, by_geometric, slack=4.0 + 1e-9).kept == "hks-wks"


@pytest.fixture(scope="module")
def mug_inputs():
    config = MatchConfig(vertices=300, features="colour")
    a, b = (make_instance(CATEGORIES["mug"], i).color_mesh for i in (0, 1))
    learned = [prepare_input(m, config) for m in (a, b)]
    geometric = [with_features(item, m, "geometric") for item, m in zip(learned, (a, b))]
    return config, learned, geometric


@pytest.mark.parametrize("kept", ["features", "hks-wks"])
def test_match_returns_the_map_the_check_kept(mug_inputs, monkeypatch, kept):
    config, (ls, lt), (gs, gt) = mug_inputs
    plain = config.model_copy(update={"geometric_check": False})
    mine, theirs = match_inputs(ls, lt, plain), match_inputs(gs, gt, plain)
    assert not np.array_equal(mine.target_to_source, theirs.target_to_source)  # else the test proves nothing

    def decided(*args, **kw):
        return replace(check(*args, **kw), kept=kept)
    monkeypatch.setattr(matcher, "check", decided)
    result = match_inputs(ls, lt, config)
    expected = theirs if kept == "hks-wks" else mine
    assert np.array_equal(result.target_to_source, expected.target_to_source)
    assert np.array_equal(result.source_to_target, expected.source_to_target)
    assert np.allclose(result.C, expected.C) and result.fit == expected.fit
    assert result.check.kept == kept and result.features.kind == "colour"  # the features asked for stay on record
    # the check's own stages are on the result's record (their durations are the machine's, not compared)
    assert "descriptors" in result.timings and "descriptors" not in mine.timings
    assert set(mine.timings) <= set(result.timings)


def test_the_check_runs_only_for_learned_features_on_whole_shapes(mug_inputs):
    config, (ls, lt), (gs, gt) = mug_inputs
    assert match_inputs(ls, lt, config).check is not None
    assert match_inputs(ls, lt, config.model_copy(update={"geometric_check": False})).check is None
    assert match_inputs(gs, gt, config).check is None  # HKS/WKS already
    partial = config.model_copy(update={"partial": PartialConfig(mode="on")})
    assert match_inputs(ls, lt, partial).check is None


def test_execute_keeps_its_own_candidate_maps():
    from demo2robot.matching.contact_transfer import _config
    from demo2robot.recipes.schema import MatchOptions
    assert MatchConfig().geometric_check and not _config(MatchOptions()).geometric_check


def test_match_says_which_map_it_kept(tmp_path):
    import json

    from demo2robot.datasets.synthetic.generate import write_obj
    from test_cli import run_cli
    paths = []
    for i in (0, 1):
        paths.append(tmp_path / f"mug{i}.obj")
        write_obj(make_instance(CATEGORIES["mug"], i).color_mesh, paths[-1])
    proc = run_cli("match", *paths, "--out", tmp_path / "m.npz", "--vertices", 300, "--features", "colour")
    assert proc.returncode == 0, proc.stderr
    assert "geometric check: kept the" in proc.stderr
    proc = run_cli("match", *paths, "--out", tmp_path / "m.npz", "--vertices", 300, "--features", "colour", "--json")
    check_json = json.loads(proc.stdout)["geometric_check"]
    assert check_json["kept"] in ("features", "hks-wks") and len(check_json["learned_residual"]) == 2
    proc = run_cli("match", *paths, "--out", tmp_path / "m.npz", "--vertices", 300, "--features", "colour",
                   "--no-geometric-check", "--json")
    assert json.loads(proc.stdout)["geometric_check"] is None


def test_the_check_compares_both_maps_at_every_size(mug_inputs):
    """Without stubs: each size's residuals are the two plain maps' (target areas), the rule's pick is
    returned, with the fit that made it."""
    from demo2robot.matching.matcher import match_inputs_at_sizes
    config, (ls, lt), (gs, gt) = mug_inputs
    plain = config.model_copy(update={"geometric_check": False})
    sizes = [None, config.zoomout]
    got = match_inputs_at_sizes(ls, lt, config, sizes)
    mine, theirs = match_inputs_at_sizes(ls, lt, plain, sizes), match_inputs_at_sizes(gs, gt, plain, sizes)
    for size in sizes:
        a, b = mine[size].remeshed_target_to_source, theirs[size].remeshed_target_to_source
        mass = lt.basis.mass
        c = got[size].check
        assert c.learned_under_learned == pytest.approx(feature_residual(ls.features, lt.features, a, mass))
        assert c.learned_under_geometric == pytest.approx(feature_residual(ls.features, lt.features, b, mass))
        assert c.geometric_under_learned == pytest.approx(feature_residual(gs.features, gt.features, a, mass))
        assert c.geometric_under_geometric == pytest.approx(feature_residual(gs.features, gt.features, b, mass))
        rule = c.geometric_under_geometric < c.geometric_under_learned and \
            c.learned_under_geometric < geometric_check.LEARNED_SLACK * c.learned_under_learned
        assert c.kept == ("hks-wks" if rule else "features")
        expected = theirs[size] if rule else mine[size]
        assert np.array_equal(got[size].remeshed_target_to_source, expected.remeshed_target_to_source)
        assert got[size].fit == expected.fit  # HKS/WKS's fit has the per-channel eigenvalue scaling
    assert mine[None].fit.eigenvalues == "max" and theirs[None].fit.eigenvalues == "sum"


def test_the_mix_skips_the_check(mug_inputs):
    """Decided by what the inputs carry: a bench row's features may differ from the config's."""
    from demo2robot.features.config import FeatureConfig
    config, (ls, lt), _ = mug_inputs
    mix = FeatureConfig(kind="colour", geometric_weight=0.5)
    a, b = (make_instance(CATEGORIES["mug"], i).color_mesh for i in (0, 1))
    ms, mt = with_features(ls, a, mix), with_features(lt, b, mix)
    assert ms.used.geometric_weight == 0.5
    assert match_inputs(ms, mt, config).check is None
