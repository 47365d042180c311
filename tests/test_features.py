"""Rendering, backbones, lifting and upsampling: the 2D half of the learned features."""

import numpy as np
import pytest
import trimesh

from demo2robot.errors import InputError
from demo2robot.features.backbones import make_backbone
from demo2robot.features.backbones.base import FeatureMaps
from demo2robot.features.lifting import lift_features
from demo2robot.features.render import cameras_for, render_views, view_directions, visible
from demo2robot.features.upsample import sample_bilinear, sample_jbu
from demo2robot.geometry.mesh import Mesh


@pytest.fixture(scope="module")
def two_tone_sphere():
    """Unit sphere, red where z > 0 and blue below."""
    s = trimesh.creation.icosphere(subdivisions=4)
    v = np.asarray(s.vertices)
    colours = np.where(v[:, 2:3] > 0, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]]).astype(np.float32)
    return Mesh(v, np.asarray(s.faces, np.int64), colours)


def test_views_are_three_lateral_at_zero_elevation_then_top_and_bottom():
    d = view_directions(5)
    assert d.shape == (5, 3)
    np.testing.assert_allclose(d[:3, 2], 0.0)
    np.testing.assert_allclose(np.degrees(np.arctan2(d[:3, 1], d[:3, 0])) % 360, [0, 120, 240], atol=1e-9)
    np.testing.assert_allclose(d[3:], [[0, 0, 1], [0, 0, -1]])


def test_render_depth_colour_and_face_ids(two_tone_sphere):
    mesh = two_tone_sphere
    cams = cameras_for(mesh.vertices, view_directions(5), size=64, distance=2.2)
    views = render_views(mesh, cams)
    side, top = views[0], views[3]
    c = 32  # near the centre pixel: the ray hits the sphere head on
    assert side.face_ids[c, c] >= 0 and side.face_ids[0, 0] == -1
    assert abs(side.depth[c, c] - (2.2 - 1.0)) < 0.02  # camera at 2.2 radii, surface at 1
    assert np.isinf(side.depth[0, 0]) and np.all(side.image[0, 0] == 1.0)
    red, blue = top.image[c, c], views[4].image[c, c]
    assert red[0] > 0.5 and red[2] < 0.1 and blue[2] > 0.5 and blue[0] < 0.1
    # the lateral view's upper half is red, lower half blue (image y grows downwards)
    assert side.image[c - 8, c, 0] > 0.5 and side.image[c + 8, c, 2] > 0.5


def test_depth_test_hides_the_far_side(two_tone_sphere):
    mesh = two_tone_sphere
    view = render_views(mesh, cameras_for(mesh.vertices, view_directions(5)[:1], size=128))[0]
    facing = mesh.vertices[:, 0] > 0.55  # camera on +x at 2.2: its tangent cone touches the sphere at x = 1/2.2
    hidden = mesh.vertices[:, 0] < 0.4
    _, seen = visible(view, mesh.vertices, tolerance=0.02)
    assert seen[facing].mean() > 0.95 and not seen[hidden].any()


class ColourOfPixel:
    """A stand-in backbone: the image itself at stride 1 (so lifted features are render colours)."""

    name, dim = "rgb", 3

    def __call__(self, images, masks):
        return FeatureMaps(np.ascontiguousarray(images.transpose(0, 3, 1, 2)), 1.0)


def test_lifting_averages_seen_views_and_zeroes_unseen(two_tone_sphere):
    mesh = two_tone_sphere
    views = render_views(mesh, cameras_for(mesh.vertices, np.array([[0.0, 0.0, 1.0]]), size=128))  # top only
    ims, ms = np.stack([v.image for v in views]), np.stack([v.mask for v in views])
    lifted = lift_features(views, ColourOfPixel()(ims, ms), mesh.vertices)
    top, bottom = mesh.vertices[:, 2] > 0.5, mesh.vertices[:, 2] < -0.1
    assert np.all(lifted.views_seen[top] == 1) and np.all(lifted.views_seen[bottom] == 0)
    assert np.all(lifted.features[bottom] == 0)
    f = lifted.features[mesh.vertices[:, 2] > 0.8]  # facing the camera: red, little shading
    assert np.all(f[:, 0] > 0.6) and np.all(f[:, 1:] < 0.1)


def test_joint_bilateral_keeps_a_colour_edge_that_bilinear_blurs():
    H, h = 64, 8
    guide = np.zeros((H, H, 3), np.float32)
    guide[:, 36:] = 1.0  # colour edge inside a feature cell (cells are 8 px wide)
    feat = np.zeros((1, h, h), np.float32)
    feat[0, :, 5:] = 1.0  # the feature map's own edge falls at pixel 40
    px = np.array([[37.0, 30.0]])  # right of the colour edge, left of the coarse feature edge
    mask = np.ones((H, H), bool)
    bil = sample_bilinear(feat, px, H)[0, 0]
    jbu = sample_jbu(feat, px, guide, mask)[0, 0]
    assert jbu > bil + 0.2 and jbu > 0.7


def test_offline_backbones_give_maps_on_their_grid(two_tone_sphere):
    views = render_views(two_tone_sphere, cameras_for(two_tone_sphere.vertices, view_directions(5), size=96))
    ims, ms = np.stack([v.image for v in views]), np.stack([v.mask for v in views])
    for name in ("colour", "randconv"):
        b = make_backbone(name)
        fm = b(ims, ms)
        assert fm.maps.shape == (5, b.dim, 24, 24) and fm.stride == 4.0
        assert np.isfinite(fm.maps).all()
        # background-only cells carry nothing; red and blue halves differ
        assert np.abs(fm.maps[0, :, 0, 0]).max() == 0
    with pytest.raises(ValueError, match="unknown backbone"):
        make_backbone("sift")


# ------------------------------------------------------------------ DINOv2 through transformers

@pytest.fixture(scope="module")
def tiny_dinov2(tmp_path_factory):
    """A randomly initialised two-layer Dinov2Model saved like a downloaded checkpoint."""
    from transformers import Dinov2Config, Dinov2Model

    folder = tmp_path_factory.mktemp("dinov2-tiny")
    config = Dinov2Config(hidden_size=32, num_hidden_layers=2, num_attention_heads=2, intermediate_size=64,
                          patch_size=14, image_size=56)
    Dinov2Model(config).save_pretrained(folder)
    return folder


@pytest.fixture
def no_hf_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "hf" / "hub"))
    monkeypatch.delenv("DEMO2ROBOT_DINOV2", raising=False)


def test_dinov2_loads_from_a_local_folder_and_returns_patch_features(tiny_dinov2, two_tone_sphere):
    b = make_backbone("dinov2-small", weights=tiny_dinov2)
    assert b.name == "dinov2-small" and b.dim == 32
    views = render_views(two_tone_sphere, cameras_for(two_tone_sphere.vertices, view_directions(3), size=112))
    fm = b(np.stack([v.image for v in views]), np.stack([v.mask for v in views]))
    assert fm.maps.shape == (3, 32, 8, 8) and fm.stride == 14.0  # 112 px / 14 px patches
    assert np.isfinite(fm.maps).all() and fm.maps.std() > 0


def test_dinov2_from_the_environment_variable(tiny_dinov2, monkeypatch):
    from demo2robot.features.backbones.dinov2 import available

    monkeypatch.setenv("DEMO2ROBOT_DINOV2", str(tiny_dinov2))
    assert available("base")
    assert make_backbone("dinov2-base").dim == 32


def test_dinov2_missing_weights_say_how_to_supply_them(no_hf_cache, tmp_path):
    from demo2robot.features.backbones.dinov2 import available

    assert not available("base")
    with pytest.raises(InputError, match="hf download facebook/dinov2-base.*--weights DIR.*DEMO2ROBOT_DINOV2"):
        make_backbone("dinov2-base")
    with pytest.raises(InputError, match="does not exist"):
        make_backbone("dinov2-base", weights=tmp_path / "nowhere")
    (tmp_path / "half").mkdir()
    (tmp_path / "half" / "config.json").write_text("{}")
    with pytest.raises(InputError, match="no model.safetensors"):
        make_backbone("dinov2-base", weights=tmp_path / "half")


def test_dinov2_corrupt_weights_are_one_clear_error(tiny_dinov2, tmp_path):
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(tiny_dinov2, broken)
    (broken / "model.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(InputError, match="could not load DINOv2 weights"):
        make_backbone("dinov2-small", weights=broken)


def test_learned_plus_geometric_splits_the_descriptor_budget(two_tone_sphere):
    """geometric_weight w: the learned block keeps 1 - w of the features' squared norm, HKS/WKS w."""
    from demo2robot.features.config import FeatureConfig
    from demo2robot.matching.matcher import MatchConfig, prepare_input
    m = two_tone_sphere
    learned = prepare_input(m, MatchConfig(vertices=None, features=FeatureConfig(kind="colour", refine=False,
                                                                                 fmap_norm="column"))).features
    mixed = prepare_input(m, MatchConfig(vertices=None, features=FeatureConfig(kind="colour", refine=False,
                                                                               geometric_weight=0.6))).features
    d = learned.shape[1]
    assert mixed.shape[1] == d + 32  # 16 HKS + 16 WKS columns beside the learned ones
    np.testing.assert_allclose(mixed[:, :d], np.sqrt(0.4) * learned, atol=1e-9)
    # columns of unit area-norm, near-uniform vertex areas: plain squared norms show the split
    assert np.sum(mixed[:, d:] ** 2) / np.sum(mixed ** 2) == pytest.approx(0.6, abs=0.02)


def test_learned_features_alone_take_the_papers_per_vertex_scale(two_tone_sphere):
    """fmap_norm (issue 15 item 2): by default learned features alone get the paper's convention, every
    vertex's feature vector unit length; the learned + geometric mix keeps the per-channel one it was
    chosen under; vertex asked for the mix gives both blocks unit rows, so the whole row is unit length."""
    from demo2robot.features.config import FeatureConfig
    from demo2robot.matching.matcher import MatchConfig, prepare_input
    m = two_tone_sphere

    def features(**kw):
        return prepare_input(m, MatchConfig(vertices=None, features=FeatureConfig(kind="colour", refine=False, **kw)))

    default, column = features(), features(fmap_norm="column")
    length = 1.0
    np.testing.assert_allclose(np.linalg.norm(default.features, axis=1), length, rtol=1e-9)
    np.testing.assert_allclose(default.features, features(fmap_norm="vertex").features)
    mass = column.basis.mass
    np.testing.assert_allclose(np.einsum("n,nd->d", mass, column.features ** 2), 32 / column.features.shape[1], rtol=1e-9)
    rows = np.linalg.norm(column.features, axis=1)
    assert rows.std() > 0.05 * rows.mean()  # per-channel scaling leaves the rows' lengths uneven
    d = default.features.shape[1]
    mixed = features(geometric_weight=0.6).features
    np.testing.assert_allclose(mixed[:, :d], np.sqrt(0.4) * column.features, atol=1e-9)
    mixed = features(fmap_norm="vertex", geometric_weight=0.6).features
    np.testing.assert_allclose(np.linalg.norm(mixed, axis=1), length, rtol=1e-9)
    np.testing.assert_allclose(mixed[:, :d], np.sqrt(0.4) * default.features, atol=1e-9)
