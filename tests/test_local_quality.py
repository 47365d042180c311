"""Per-keypoint map quality (local distortion), patch transfer, and one prepared mesh with two feature sets."""

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from demo2robot.datasets.synthetic.categories import CATEGORIES
from demo2robot.datasets.synthetic.generate import make_instance
from demo2robot.matching.local_quality import local_distortion, medoid, patch_transfer
from demo2robot.matching.matcher import MatchConfig, prepare_input, with_features
from conftest import random_rotation


def _bar():
    """A 3 x 1 x 1 box, finely triangulated: not symmetric about any plane through x once a bump is added."""
    m = trimesh.creation.box(extents=[3.0, 1.0, 1.0])
    for _ in range(3):
        m = m.subdivide()
    v = np.asarray(m.vertices).copy()
    v[:, 1] += 0.3 * np.exp(-((v[:, 0] - 1.0) ** 2) / 0.1) * (v[:, 1] > 0)  # a bump near one end
    return v, np.asarray(m.faces)


def test_local_distortion_is_zero_for_identity_and_large_for_a_fold():
    v, f = _bar()
    n = len(v)
    identity = np.arange(n)
    end = int(np.argmax(v[:, 0]))  # keypoint at the +x end
    assert local_distortion(v, f, v, f, identity, end) < 1e-9
    # a map right everywhere except that the +x half folds onto the -x half (mirror in x)
    from scipy.spatial import cKDTree
    mirrored = cKDTree(v).query(v * [-1, 1, 1])[1]
    folded = np.where(v[:, 0] > 0.5, mirrored, identity)
    assert local_distortion(v, f, v, f, folded, end) > 0.3
    # far from the fold the same map is still good at the keypoint's own image... but the keypoint
    # at the -x end sees every sample beyond x = 0.5 misplaced: its distortion is between the two
    start = int(np.argmin(v[:, 0]))
    assert 0 < local_distortion(v, f, v, f, folded, start) < local_distortion(v, f, v, f, folded, end)


def test_patch_transfer_ignores_one_bad_vertex():
    v, _ = _bar()
    n = len(v)
    k = int(np.argmax(v[:, 0]))
    s2t = np.arange(n)
    s2t[k] = int(np.argmin(v[:, 0]))  # the keypoint's own vertex sent to the far end
    t2s = np.arange(n)
    got = patch_transfer(v, v, t2s, s2t, v[k], k, radius=0.4)
    assert np.linalg.norm(v[got] - v[k]) < 0.4  # the patch's image, not the one wrong vertex
    # no target vertex comes back within the radius: the vertex's own image is all there is
    assert patch_transfer(v, v, np.zeros(n, int), s2t, v[k], k, radius=1e-6) == s2t[k]


def test_medoid_of_a_cluster_with_an_outlier():
    P = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.05, 0.05, 0], [5, 5, 5]], float)
    assert medoid(P) == 3


def test_with_features_keeps_the_prepared_mesh_and_basis():
    mesh = make_instance(CATEGORIES["mug"], 0).color_mesh
    config = MatchConfig(features="geometric", vertices=600)
    first = prepare_input(mesh, config)
    again = with_features(first, mesh, "geometric")
    assert again.prepared is first.prepared and again.basis is first.basis
    np.testing.assert_allclose(again.features, first.features)
    colour = with_features(first, mesh, "colour")
    assert colour.used.kind == "colour" and colour.features.shape[0] == first.features.shape[0]


def test_candidate_maps_share_the_remesh_and_join_feature_sets():
    from demo2robot.matching.contact_transfer import _side_by_side, candidate_maps
    from demo2robot.recipes.schema import MatchOptions
    a, b = (make_instance(CATEGORIES["mug"], i).color_mesh for i in (0, 1))
    options = MatchOptions(features="geometric", alternatives=["hks", "geometric+hks"], vertices=600)
    cache = {}
    maps = candidate_maps(cache, "a", a, "b", b, options)
    assert list(maps) == ["geometric", "hks", "geometric+hks"]
    assert cache["a"]["hks"].prepared is cache["a"]["geometric"].prepared  # one remesh per mesh
    for m in maps.values():
        assert m.result.source_to_target.shape == (a.n_vertices,) and m.result.target_to_source.shape == (b.n_vertices,)
        # the vote: one map per ZoomOut size, the matcher's own size being the main map itself
        assert len(m.ensemble) == len(options.zoomout_sizes) and any(e is m.result for e in m.ensemble)
        assert not np.array_equal(m.ensemble[0].C, m.ensemble[-1].C)
    src, tgt = _side_by_side([cache["a"]["geometric"], cache["a"]["hks"]], [cache["b"]["geometric"], cache["b"]["hks"]])
    d = cache["a"]["geometric"].features.shape[1]
    for block in (slice(0, d), slice(d, None)):  # each set weighs the same, over both meshes together
        both = np.concatenate([src.features[:, block], tgt.features[:, block]])
        assert np.mean((both ** 2).sum(axis=1)) == pytest.approx(1.0)


def test_a_mirrored_map_is_undistorted_but_disagrees_and_is_not_chosen():
    """The shoe's failure: a map onto the mirror image keeps every distance (HKS/WKS cannot tell a shape
    from its twin) but agrees with the right map nowhere, so it must not take a keypoint over."""
    from scipy.spatial import cKDTree

    from demo2robot.matching.local_quality import choose_map, map_agreement
    v, f = _bar()
    v = v.copy()
    v[:, 1] -= 0.3 * np.exp(-((v[:, 0] - 1.0) ** 2) / 0.1) * (v[:, 1] > 0)  # the plain, symmetric box
    identity = np.arange(len(v))
    mirror = cKDTree(v).query(v * [-1, 1, 1])[1]  # x -> -x: an isometry of the box
    end = int(np.argmax(v[:, 0]))
    d_right, d_mirror = local_distortion(v, f, v, f, identity, end), local_distortion(v, f, v, f, mirror, end)
    assert d_right < 1e-9 and d_mirror < 0.02  # the heat method on a not quite symmetric triangulation
    agree = map_agreement(v, identity, mirror)
    assert map_agreement(v, identity, identity) == 1.0 and agree < 0.5
    # the mirror would win on distortion alone (a hair lower); the agreement gate keeps the primary
    distortion = {"auto": d_right + 0.01, "geometric": d_mirror}
    assert choose_map(distortion) == "geometric"
    assert choose_map(distortion, 1.0, {"auto": 1.0, "geometric": agree}, 0.5) == "auto"
    # a much less distorted alternative that is the same global solution does take over
    assert choose_map({"auto": 0.3, "geometric": 0.02}, 0.5, {"auto": 1.0, "geometric": 0.9}, 0.5) == "geometric"
    assert choose_map({"auto": 0.3, "geometric": 0.2}, 0.5, {"auto": 1.0, "geometric": 0.9}, 0.5) == "auto"


def test_consensus_transfer_outvotes_one_bad_map():
    """Five maps vote for a keypoint's image; one sends it to the far end: the medoid stays."""
    from types import SimpleNamespace

    from demo2robot.geometry.mesh import Mesh
    from demo2robot.matching.contact_transfer import CandidateMap, consensus_transfer
    v, f = _bar()
    mesh = Mesh(v, f)
    identity = np.arange(len(v))
    k = int(np.argmin(np.linalg.norm(v - [1.2, 0.0, 0.5], axis=1)))
    far = int(np.argmin(v[:, 0]))
    good = SimpleNamespace(target_to_source=identity, source_to_target=identity)
    # nothing pulls back near k, and k itself goes to the -x end
    wrong = SimpleNamespace(target_to_source=np.full(len(v), far), source_to_target=np.full(len(v), far))
    contact = SimpleNamespace(position=v[k], vertex=k)
    votes = CandidateMap(good, [good, good, wrong, good, good])
    assert np.linalg.norm(v[consensus_transfer(votes, mesh, mesh, contact, 0.2)] - v[k]) < 0.2
    alone = CandidateMap(wrong, [])
    assert np.linalg.norm(v[consensus_transfer(alone, mesh, mesh, contact, 0.2)] - v[k]) > 1.0


def test_orientation_kept_tells_a_map_from_its_mirror_image(unit_sphere):
    from demo2robot.matching.local_quality import orientation_kept
    v, f = unit_sphere
    identity = np.arange(len(v))
    mirror = cKDTree(v).query(v * [-1.0, 1.0, 1.0])[1]  # the sphere's reflection through x = 0
    turned = cKDTree(v).query(v @ random_rotation(3).T)[1]  # a rotation keeps orientation
    assert orientation_kept(v, f, f, identity) == pytest.approx(1.0)
    assert orientation_kept(v, f, f, mirror) < 0.05
    assert orientation_kept(v, f, f, turned) > 0.95
    assert orientation_kept(v, f, f, np.zeros(len(v), np.int64)) == 0.5  # every triangle squashed: no evidence


def test_the_geometric_map_is_the_same_at_any_blas_thread_count():
    """The HKS/WKS features and the fit to the point maps run BLAS single-threaded: a threaded product
    rounds differently at each thread count, and on the bundled pen that moved a keypoint to its other
    end at two threads (benchmarks/RESULTS.md, stop 36). Bit-identical, not approximately equal."""
    from threadpoolctl import threadpool_info, threadpool_limits

    from demo2robot.matching.matcher import match_inputs_at_sizes
    if not any(i["user_api"] == "blas" for i in threadpool_info()):
        pytest.skip("threadpoolctl finds no BLAS library here: no thread count to vary")
    a, b = (make_instance(CATEGORIES["mug"], i).color_mesh for i in (0, 1))
    config = MatchConfig(features="geometric", vertices=2000)
    with threadpool_limits(limits=1):
        src, tgt = prepare_input(a, config), prepare_input(b, config)
    runs = []
    for threads in (1, 2, 4):
        with threadpool_limits(limits=threads, user_api="blas"):
            # the pools really run at this count, or the comparison says nothing
            assert {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"} == {threads}
            s, t = with_features(src, a, "geometric"), with_features(tgt, b, "geometric")
            runs.append((s.features, t.features, match_inputs_at_sizes(s, t, config, [30, 50])))
    for features_s, features_t, maps in runs[1:]:
        assert np.array_equal(features_s, runs[0][0]) and np.array_equal(features_t, runs[0][1])
        for size in (30, 50):
            assert np.array_equal(maps[size].C, runs[0][2][size].C)
            assert np.array_equal(maps[size].source_to_target, runs[0][2][size].source_to_target)


def test_vote_spread_is_the_farthest_vote_from_the_medoid_over_the_size():
    from demo2robot.matching.local_quality import vote_spread
    v, _ = _bar()
    size = np.linalg.norm(np.ptp(v, axis=0))
    a, b = int(np.argmin(v[:, 0])), int(np.argmax(v[:, 0]))
    assert vote_spread(v, np.array([a, a, a])) == 0.0
    assert vote_spread(v, np.array([a, a, b])) == pytest.approx(np.linalg.norm(v[a] - v[b]) / size)


def test_descriptor_ranks_move_a_keypoint_between_agreeing_maps_both_ways():
    """The seed-200 validation cases: an agreeing alternative whose image is where the keypoint's
    descriptor is (a pen's tip) takes it with rank_any; a less distorted one whose image looks nothing like
    it (a kettle's body for its handle) does not take it by distortion under rank_veto."""
    from demo2robot.matching.local_quality import choose_map
    agree = {"auto": 1.0, "geometric": 0.62}
    tip = dict(distortion={"auto": 0.157, "geometric": 0.178}, switch_ratio=0.9, agreement=agree,
               min_agreement=0.25, rank={"auto": 0.1785, "geometric": 0.0027}, max_rank=0.1, rank_ratio=0.75)
    assert choose_map(**tip) == "auto"  # the gate lets it through, so the shut-out rule never looks
    assert choose_map(**tip, rank_any=True) == "geometric"
    assert choose_map(**{**tip, "rank": {"auto": 0.003, "geometric": 0.0027}}, rank_any=True) == "auto"  # ratio
    body = dict(distortion={"auto": 0.181, "geometric": 0.162}, switch_ratio=0.9, agreement=agree,
                min_agreement=0.25, rank={"auto": 0.0093, "geometric": 0.8601}, max_rank=0.1, rank_ratio=0.75)
    assert choose_map(**body) == "geometric"
    assert choose_map(**body, rank_veto=20.0) == "auto"
    assert choose_map(**{**body, "rank": {"auto": 0.0093, "geometric": 0.15}}, rank_veto=20.0) == "geometric"
    for nan in ({"auto": 0.0093, "geometric": np.nan}, {"auto": np.nan, "geometric": 0.8601}):
        assert choose_map(**{**body, "rank": nan}, rank_veto=20.0) == "geometric"  # a NaN vetoes nothing
    # an image within max_rank of the keypoint's descriptor is never "unlike" it, however low the primary's
    assert choose_map(**{**body, "rank": {"auto": 0.0, "geometric": 0.08}}, rank_veto=20.0) == "geometric"
    assert choose_map(**{**body, "rank": {"auto": 0.0, "geometric": 0.2}}, rank_veto=20.0) == "auto"
    # the veto also holds where an unstable primary would hand the keypoint on, whatever the distortions
    handoff = {**body, "distortion": {"auto": 0.1, "geometric": 0.3}, "unstable": {"auto"}}
    assert choose_map(**handoff) == "geometric"
    assert choose_map(**handoff, rank_veto=20.0) == "auto"
    # ... and takes the vetoed map out, not the others: the next least distorted agreeing one wins
    three = dict(distortion={"auto": 1.0, "hks": 0.5, "wks": 0.6}, switch_ratio=0.9,
                 agreement={"auto": 1.0, "hks": 1.0, "wks": 1.0}, min_agreement=0.25,
                 rank={"auto": 0.01, "hks": 0.5, "wks": 0.03}, max_rank=0.1, rank_ratio=0.75)
    assert choose_map(**three) == "hks"
    assert choose_map(**three, rank_veto=20.0) == "wks"
    # rank_any still passes over unstable or failed alternatives
    assert choose_map(**tip, rank_any=True, unstable={"geometric"}) == "auto"
    assert choose_map(**{**tip, "distortion": {"auto": 0.157, "geometric": np.nan}}, rank_any=True) == "auto"


def test_transfer_contact_hands_the_recipes_descriptor_options_to_choose_map(monkeypatch):
    from types import SimpleNamespace

    from demo2robot.matching import contact_transfer
    from demo2robot.recipes.schema import MatchOptions
    seen = {}

    def spy(*args):
        seen["args"] = args
        return "auto"
    monkeypatch.setattr(contact_transfer, "choose_map", spy)
    for name in ("local_distortion", "map_agreement", "vote_spread", "descriptor_rank"):
        monkeypatch.setattr(contact_transfer, name, lambda *a, **k: 0.5)
    monkeypatch.setattr(contact_transfer, "transfer_votes", lambda *a, **k: np.array([0]))
    monkeypatch.setattr(contact_transfer, "_voted", lambda *a, **k: 0)
    side = SimpleNamespace(from_input=np.array([0]), mesh=SimpleNamespace(vertices=None, faces=None))
    result = SimpleNamespace(source=side, target=side, remeshed_source_to_target=None)
    maps = {"auto": SimpleNamespace(result=result, descriptors=SimpleNamespace(source=0, target=0, target_area=0))}
    contact = SimpleNamespace(vertex=0)
    options = MatchOptions(descriptor_switch="shut_out", descriptor_veto=7.0, max_descriptor_rank=0.2,
                           descriptor_ratio=0.5)
    contact_transfer.transfer_contact(maps, SimpleNamespace(), SimpleNamespace(vertices=np.zeros((1, 3))), contact,
                                      options)
    assert seen["args"][-4:] == (0.2, 0.5, False, 7.0)
    contact_transfer.transfer_contact(maps, SimpleNamespace(), SimpleNamespace(vertices=np.zeros((1, 3))), contact,
                                      options.model_copy(update={"descriptor_switch": "any"}))
    assert seen["args"][-2:] == (True, 7.0)


def test_an_unstable_primary_yields_the_keypoint_to_a_stable_alternative():
    from demo2robot.matching.local_quality import choose_map
    distortion, agreement = {"auto": 0.1, "geometric": 0.3}, {"auto": 1.0, "geometric": 0.3}
    assert choose_map(distortion, 0.9, agreement, 0.25) == "auto"
    # the primary cannot settle on a place: its distortion no longer counts against the alternative
    assert choose_map(distortion, 0.9, agreement, 0.25, {"auto"}) == "geometric"
    # ... unless the alternative is another global solution (a flipped map), or unstable too
    assert choose_map(distortion, 0.9, {"auto": 1.0, "geometric": 0.1}, 0.25, {"auto"}) == "auto"
    assert choose_map(distortion, 0.9, agreement, 0.25, {"auto", "geometric"}) == "auto"
    assert choose_map({"auto": 0.3, "geometric": 0.1}, 0.9, agreement, 0.25, {"auto", "geometric"}) == "geometric"
    # an unstable alternative never takes a keypoint from a stable primary, however undistorted
    assert choose_map({"auto": 0.3, "geometric": 0.1}, 0.9, agreement, 0.25, {"geometric"}) == "auto"
    assert choose_map(distortion, 0.0, agreement, 0.25, {"auto"}) == "auto"  # 0: never switch
    # a failed distortion (NaN) is no stable alternative to hand the keypoint to
    assert choose_map({"auto": 0.1, "hks": np.nan, "wks": 0.5}, 0.9, None, 0.0, {"auto"}) == "wks"


def test_transfer_contact_takes_the_stable_map_where_the_primary_votes_apart():
    """The shoe's heel: three of the primary's ZoomOut sizes put the keypoint on the heel, two on the
    far end. The medoid stays on the heel, but a map that cannot settle on a place gives the keypoint
    to the alternative, whose sizes agree."""
    from types import SimpleNamespace

    from demo2robot.geometry.mesh import Mesh
    from demo2robot.matching.contact_transfer import CandidateMap, transfer_contact
    from demo2robot.recipes.schema import MatchOptions
    v, f = _bar()
    mesh = Mesh(v, f)
    n, identity = len(v), np.arange(len(v))
    k = int(np.argmin(np.linalg.norm(v - [1.2, 0.0, 0.5], axis=1)))
    k2 = int(np.argmin(np.linalg.norm(v - [1.0, 0.0, 0.5], axis=1)))
    far = int(np.argmin(v[:, 0]))
    prepared = SimpleNamespace(mesh=mesh, from_input=identity)

    def result(to_source, to_target):
        return SimpleNamespace(source=prepared, target=prepared, remeshed_source_to_target=identity,
                               target_to_source=to_source, source_to_target=to_target)
    good, wrong = result(identity, identity), result(np.full(n, far), np.full(n, far))
    beside = result(np.full(n, far), np.full(n, k2))  # nothing pulls back near k: k goes to k2
    maps = {"auto": CandidateMap(good, [good, wrong, good, wrong, good]),
            "geometric": CandidateMap(beside, [beside] * 5)}
    contact = SimpleNamespace(position=v[k], vertex=k)
    options = MatchOptions(transfer_radius=0.2)
    choice = transfer_contact(maps, mesh, mesh, contact, options)
    assert (choice.features, choice.vertex) == ("geometric", k2)
    assert choice.spread["auto"] > options.max_vote_spread and choice.spread["geometric"] == 0.0
    steady = transfer_contact(maps, mesh, mesh, contact, options.model_copy(update={"max_vote_spread": 1e9}))
    assert steady.features == "auto"  # equal distortion: the primary keeps it, on the heel
    assert np.linalg.norm(v[steady.vertex] - v[k]) < 0.2


def test_descriptor_rank_is_the_share_of_area_that_looks_more_like_the_keypoint():
    from demo2robot.matching.local_quality import descriptor_rank
    source = np.array([[3.0], [7.0]])
    target = np.arange(10.0)[:, None]  # descriptor values 0..9, one per target vertex
    area = np.ones(10)
    assert descriptor_rank(source, target, area, 0, 3) == 0.0  # the image is the best look-alike
    assert descriptor_rank(source, target, area, 0, 5) == pytest.approx(0.3)  # 2, 3 and 4 look more like it
    area[3] = 2.0  # by area, not by vertex count
    assert descriptor_rank(source, target, area, 0, 5) == pytest.approx(4 / 11)
    assert descriptor_rank(source, target, area, 1, 5) == pytest.approx(3 / 11)  # 6, 7 and 8, not the heavy 3
    assert np.isnan(descriptor_rank(source, np.vstack([target[:9], [[np.nan]]]), area, 0, 9))  # no perfect score


def test_a_map_the_agreement_gate_shuts_out_takes_the_keypoint_by_its_descriptor_rank():
    from demo2robot.matching.local_quality import choose_map
    distortion, apart = {"auto": 0.1, "geometric": 0.3}, {"auto": 1.0, "geometric": 0.05}
    rank = {"auto": 0.5, "geometric": 0.01}
    assert choose_map(distortion, 0.9, apart, 0.25) == "auto"  # the gate alone keeps the primary
    assert choose_map(distortion, 0.9, apart, 0.25, set(), rank, 0.1, 0.75) == "geometric"
    assert choose_map(distortion, 0.9, apart, 0.25, set(), rank, 0.0, 0.75) == "auto"  # max_rank 0: off
    assert choose_map(distortion, 0.9, apart, 0.25, set(), {"auto": 0.5, "geometric": 0.2}, 0.1, 0.75) == "auto"
    # a near tie keeps the primary: the alternative must look clearly more like the keypoint
    assert choose_map(distortion, 0.9, apart, 0.25, set(), {"auto": 0.012, "geometric": 0.01}, 0.1, 0.75) == "auto"
    assert choose_map(distortion, 0.9, apart, 0.25, {"geometric"}, rank, 0.1, 0.75) == "auto"  # unstable: no
    assert choose_map(distortion, 0.0, apart, 0.25, set(), rank, 0.1, 0.75) == "auto"  # 0: never switch
    # an alternative that agrees is judged by its distortion, as before, not by its rank
    assert choose_map(distortion, 0.9, {"auto": 1.0, "geometric": 0.5}, 0.25, set(), rank, 0.1, 0.75) == "auto"
    # the bounds, in values exact in binary: at most max_rank, strictly below the ratio times the primary's
    assert choose_map(distortion, 0.9, apart, 0.25, set(), {"auto": 0.5, "geometric": 0.125}, 0.125, 0.75) == "geometric"
    assert choose_map(distortion, 0.9, apart, 0.25, set(), {"auto": 0.5, "geometric": 0.125}, 0.0625, 1) == "auto"
    assert choose_map(distortion, 0.9, apart, 0.25, set(), {"auto": 0.25, "geometric": 0.125}, 0.5, 0.5) == "auto"
    assert choose_map(distortion, 0.9, apart, 0.25, set(), {"auto": 0.25, "geometric": 0.0625}, 0.5, 0.5) == "geometric"
    assert choose_map(distortion, 0.9, apart, 0.25, set(), {"auto": 0.0, "geometric": 0.0}, 0.1, 1) == "auto"  # a tie at 0
    # a failed distortion, a NaN rank, or a map without a rank: no switch by rank
    assert choose_map({"auto": 0.1, "geometric": np.nan}, 0.9, apart, 0.25, set(), rank, 0.1, 0.75) == "auto"
    assert choose_map(distortion, 0.9, apart, 0.25, set(), {"auto": 0.5, "geometric": np.nan}, 0.1, 0.75) == "auto"
    assert choose_map(distortion, 0.9, apart, 0.25, set(), {"geometric": 0.01}, 0.1, 0.75) == "auto"
    # of two shut-out maps, the better ranked
    three, gate = {"auto": 0.1, "hks": 0.3, "wks": 0.3}, {"auto": 1.0, "hks": 0.0, "wks": 0.0}
    assert choose_map(three, 0.9, gate, 0.25, set(), {"auto": 0.5, "hks": 0.05, "wks": 0.01}, 0.1, 0.75) == "wks"
    assert choose_map(three, 0.9, gate, 0.25, set(), {"auto": 0.5, "hks": 0.01, "wks": 0.05}, 0.1, 0.75) == "hks"


def test_transfer_contact_lets_a_different_global_solution_win_on_its_descriptors():
    """The ornament's loop: the primary map sends the whole shape to one place far from the keypoint (a
    different global solution from the alternative's identity, so the agreement gate shuts the
    alternative out); the descriptor at the alternative's image is the keypoint's own."""
    from types import SimpleNamespace

    from demo2robot.geometry.mesh import Mesh
    from demo2robot.matching.contact_transfer import CandidateMap, PairDescriptors, transfer_contact
    from demo2robot.recipes.schema import MatchOptions
    v, f = _bar()
    mesh = Mesh(v, f)
    n, identity = len(v), np.arange(len(v))
    k = int(np.argmin(np.linalg.norm(v - [1.2, 0.0, 0.5], axis=1)))
    k2 = int(np.argmin(np.linalg.norm(v - (v[k] + [0.0, 0.125, 0.0]), axis=1)))  # a stray vote beside k
    far = int(np.argmin(v[:, 0]))
    # the target's "remesh" is the input in another vertex order: input vertex i is remeshed vertex order[i]
    order = np.random.default_rng(0).permutation(n)
    source_side = SimpleNamespace(mesh=mesh, from_input=identity)
    target_side = SimpleNamespace(mesh=Mesh(v[np.argsort(order)], order[f]), from_input=order)

    def result(to, to_source=None):
        return SimpleNamespace(source=source_side, target=target_side, remeshed_source_to_target=order[to],
                               target_to_source=to if to_source is None else to_source, source_to_target=to)
    # descriptors that tell the bar's ends apart, each side's on its own remeshed vertex order
    descriptors = PairDescriptors(v[:, :1], v[np.argsort(order), :1], np.ones(n))
    only_k2 = np.full(n, far)
    only_k2[k2] = k  # one ZoomOut size pulls only k2 back onto the keypoint: its vote is k2, within the bound
    good, elsewhere, stray = result(identity), result(np.full(n, far)), result(identity, only_k2)
    maps = {"auto": CandidateMap(elsewhere, [elsewhere] * 5, descriptors),
            "geometric": CandidateMap(good, [stray, good, good, good, good], descriptors)}
    contact = SimpleNamespace(position=v[k], vertex=k)
    options = MatchOptions(transfer_radius=0.2)
    choice = transfer_contact(maps, mesh, mesh, contact, options)
    assert choice.agreement["geometric"] < options.min_agreement
    assert choice.descriptor_rank["geometric"] < 0.05 < 0.5 < choice.descriptor_rank["auto"]
    assert choice.features == "geometric" and 0 < choice.spread["geometric"] <= options.max_vote_spread
    assert choice.vertex != k2 and np.linalg.norm(v[choice.vertex] - v[k]) < 0.2  # the votes' medoid
    off = transfer_contact(maps, mesh, mesh, contact, options.model_copy(update={"max_descriptor_rank": 0.0}))
    assert (off.features, off.vertex) == ("auto", far)
    # maps without descriptors (a cache from before them) keep the gate as it was
    bare = {kind: CandidateMap(m.result, m.ensemble) for kind, m in maps.items()}
    assert transfer_contact(bare, mesh, mesh, contact, options).features == "auto"
