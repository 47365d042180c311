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
    assert np.allclose(result.C, expected.C)
    assert result.check.kept == kept and result.features.kind == "colour"  # the features asked for stay on record
    assert result.timings["total"] >= mine.timings["total"]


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
