"""Inputs users have (io/formats/): ROS 2 and ROS 1 bags, RealSense Viewer bags, folders of frames,
read back pixel-exactly; depth registration against known answers; `demo2robot convert`; bad input."""

import json
from decimal import Decimal

import cv2
import numpy as np
import pytest
from fakes.ros_bags import BagSpec, Stream, write_bag
from helpers import assert_one_line_error, run_cli

from demo2robot.errors import InputError
from demo2robot.io.formats import InputFormat, TopicChoice, detect_format, open_recording, write_recording
from demo2robot.io.formats.pairing import pair_nearest
from demo2robot.io.formats.register_depth import register_depth
from demo2robot.io.formats.ros_topics import choose_topics
from demo2robot.io.recording import Intrinsics, RecordingMetadata, RecordingWriter, read_recording

W, H, N = 64, 48, 3
K_COLOR = np.array([[60.0, 0, 31.5], [0, 58.0, 23.5], [0, 0, 1]])
T0 = 1_700_000_000_000_000_000
PERIOD = 33_333_333
ROS2 = {"color": "/camera/camera/color/image_raw", "depth": "/camera/camera/aligned_depth_to_color/image_raw",
        "info": "/camera/camera/color/camera_info"}


def _frames(seed=0, n=N, w=W, h=H):
    rng = np.random.default_rng(seed)
    colors = [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in range(n)]
    depths = [rng.integers(300, 3000, (h, w)).astype(np.uint16) for _ in range(n)]
    for d in depths:
        d[:4, :7] = 0  # invalid pixels stay 0
    return colors, depths


def _metres(mm, scale=0.001):
    return mm.astype(np.float32) * np.float32(scale)


def _aligned_spec(colors, depths, color_encoding="rgb8", depth_encoding="16UC1", depth_lag_ns=4_000_000,
                  topics=ROS2, with_info=True):
    stamps = [T0 + k * PERIOD for k in range(len(colors))]
    color = Stream(colors, stamps, K_COLOR, color_encoding, "camera_color_optical_frame")
    depth = Stream(depths, [s + depth_lag_ns for s in stamps], K_COLOR, depth_encoding, "camera_color_optical_frame")
    return BagSpec(color, depth, topics["color"], topics["depth"], topics["info"] if with_info else None)


def _assert_same(rec, colors, depths_m, stamps):
    assert len(rec.frames) == len(colors)
    for f, c, d, s in zip(rec.frames, colors, depths_m, stamps):
        assert f.color.dtype == np.uint8 and np.array_equal(f.color, c)
        assert f.depth.dtype == np.float32 and np.array_equal(f.depth, d)
        assert f.stamp_ns == s and f.camera_pose is None
    assert rec.pose_frame is None and not rec.truncated
    assert (rec.intrinsics.width, rec.intrinsics.height) == colors[0].shape[1::-1]


# ------------------------------------------------------------------ ROS 2

@pytest.mark.parametrize("as_file", [False, True], ids=["bag-folder", "mcap-file"])
def test_ros2_bag_round_trip(tmp_path, as_file):
    colors, depths = _frames()
    bag = write_bag(tmp_path / "bag", _aligned_spec(colors, depths))
    path = next(bag.glob("*.mcap")) if as_file else bag
    assert detect_format(path) is (InputFormat.ROS2_FILE if as_file else InputFormat.ROS2_FOLDER)
    rec = open_recording(path)
    _assert_same(rec, colors, [_metres(d) for d in depths], [T0 + k * PERIOD for k in range(N)])
    assert np.array_equal(rec.intrinsics.K, K_COLOR)
    assert rec.metadata.device == "unknown" and rec.metadata.depth_scale == 0.001
    assert rec.metadata.extra["color_topic"] == ROS2["color"] and rec.metadata.extra["depth_registration"] == "aligned"


@pytest.mark.parametrize("color_encoding,depth_encoding", [("bgr8", "32FC1"), ("png", "compressedDepth"),
                                                           ("rgba8", "mono16")])
def test_ros2_bag_encodings(tmp_path, color_encoding, depth_encoding):
    colors, depths = _frames(1)
    if depth_encoding == "32FC1":
        images = [_metres(d) for d in depths]  # metres already: read back bit for bit
        expected = images
    else:
        images, expected = depths, [_metres(d) for d in depths]
    if color_encoding == "rgba8":
        written = [np.dstack([c, np.full(c.shape[:2], 255, np.uint8)]) for c in colors]
    else:
        written = colors
    topics = dict(ROS2)
    if depth_encoding == "compressedDepth":
        topics["depth"] += "/compressedDepth"
    if color_encoding == "png":
        topics["color"] += "/compressed"
    rec = open_recording(write_bag(tmp_path / "bag", _aligned_spec(written, images, color_encoding, depth_encoding,
                                                                   topics=topics)))
    _assert_same(rec, colors, expected, [T0 + k * PERIOD for k in range(N)])


def test_ros2_bag_pairs_by_nearest_stamp_and_explicit_topics(tmp_path):
    """A dropped depth frame and jitter: each colour frame takes its nearest depth within 20 ms."""
    colors, depths = _frames(2, n=4)
    spec = _aligned_spec(colors, depths, topics={"color": "/cam/rgb", "depth": "/cam/d", "info": "/cam/rgb_info"})
    spec.depth.stamps_ns = [T0 + 6_000_000, T0 + PERIOD - 3_000_000, T0 + 3 * PERIOD + 25_000_000, T0 + 3 * PERIOD + 1]
    spec.color.stamps_ns = [T0 + k * PERIOD for k in range(4)]
    bag = write_bag(tmp_path / "bag", spec)
    with pytest.raises(InputError, match="no depth image topic found"):  # a name no pattern knows
        open_recording(bag)
    rec = open_recording(bag, TopicChoice(color="/cam/rgb", depth="/cam/d", info="/cam/rgb_info"))
    # colour 2 has no depth within 20 ms (the nearest is 25 ms away, and taken by colour 3)
    assert [f.stamp_ns for f in rec.frames] == [T0, T0 + PERIOD, T0 + 3 * PERIOD]
    assert np.array_equal(rec.frames[2].depth, _metres(depths[3]))
    assert np.array_equal(rec.frames[1].color, colors[1]) and np.array_equal(rec.frames[1].depth, _metres(depths[1]))


def test_pair_nearest():
    c = np.array([0, 100, 200, 300])
    d = np.array([305, 95, 10, 150])
    assert pair_nearest(c, d, 20) == [(0, 2), (1, 1), (3, 0)]
    assert pair_nearest(c, np.array([101, 102]), 20) == [(1, 0)]  # one depth frame pairs once
    assert pair_nearest(c, np.array([], np.int64), 20) == []


def test_topic_choice_realsense_names(tmp_path):
    image, compressed, info = "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/CameraInfo"
    ros2 = {"/camera/camera/color/image_raw": image, "/camera/camera/color/image_raw/compressed": compressed,
            "/camera/camera/color/camera_info": info, "/camera/camera/depth/image_rect_raw": image,
            "/camera/camera/depth/camera_info": info, "/camera/camera/aligned_depth_to_color/image_raw": image,
            "/camera/camera/aligned_depth_to_color/image_raw/compressedDepth": compressed,
            "/camera/camera/aligned_depth_to_color/camera_info": info,
            "/camera/camera/infra1/image_rect_raw": image, "/camera/camera/depth/color/points": "sensor_msgs/msg/PointCloud2"}
    t = choose_topics(tmp_path, ros2, TopicChoice())
    assert (t.color, t.depth, t.color_info, t.aligned_by_name) == (
        "/camera/camera/color/image_raw", "/camera/camera/aligned_depth_to_color/image_raw",
        "/camera/camera/color/camera_info", True)
    unaligned = {k: v for k, v in ros2.items() if "aligned" not in k}
    t = choose_topics(tmp_path, unaligned, TopicChoice())
    assert (t.depth, t.depth_info, t.aligned_by_name) == ("/camera/camera/depth/image_rect_raw",
                                                          "/camera/camera/depth/camera_info", False)
    viewer = {"/device_0/sensor_1/Color_0/image/data": image, "/device_0/sensor_1/Color_0/info/camera_info": info,
              "/device_0/sensor_0/Depth_0/image/data": image, "/device_0/sensor_0/Depth_0/info/camera_info": info,
              "/device_0/sensor_0/Infrared_1/image/data": image}
    t = choose_topics(tmp_path, viewer, TopicChoice())
    assert (t.color, t.color_info, t.depth, t.depth_info) == (
        "/device_0/sensor_1/Color_0/image/data", "/device_0/sensor_1/Color_0/info/camera_info",
        "/device_0/sensor_0/Depth_0/image/data", "/device_0/sensor_0/Depth_0/info/camera_info")


# ------------------------------------------------------------------ depth registration

def test_register_depth_identity_is_exact():
    depth = _metres(_frames(3, n=1)[1][0])
    out = register_depth(depth, K_COLOR, K_COLOR, np.eye(4), (W, H))
    assert np.array_equal(out, depth)


def test_register_depth_known_shift_and_occlusion():
    """A wall at 1 m with a box at 0.5 m, seen by a depth camera 5 cm to the left of the colour camera
    (same K, fx = 100): the wall lands 5 px left, the box 10 px left; the box hides the wall behind it
    and leaves a 5 px hole where the colour camera sees wall the depth camera did not."""
    w, h = 60, 20
    K = np.array([[100.0, 0, 29.5], [0, 100.0, 9.5], [0, 0, 1]])
    depth = np.full((h, w), 1.0, np.float32)
    depth[:, 30:40] = 0.5
    T = np.eye(4)
    T[0, 3] = -0.05  # p_color = p_depth - 5 cm in x: the colour camera sits 5 cm to the right
    out = register_depth(depth, K, K, T, (w, h))
    expected = np.zeros((h, w), np.float32)
    expected[:, :55] = 1.0  # wall columns u -> u - 5
    expected[:, 25:35] = 0.0  # wall columns 30..39 were hidden from the depth camera by the box
    expected[:, 20:30] = 0.5  # box columns u -> u - 10, in front of the wall columns landing there
    assert np.allclose(out, expected, atol=1e-6), np.argwhere(~np.isclose(out, expected))[:5]


def test_register_depth_upsampling_leaves_no_holes():
    """Depth at half the colour resolution, same optical centre: every colour pixel gets the plane's depth."""
    Kd = np.array([[30.0, 0, 15.5], [0, 29.0, 11.5], [0, 0, 1]])
    depth = np.full((24, 32), 0.8, np.float32)
    out = register_depth(depth, Kd, K_COLOR, np.eye(4), (W, H))
    assert out.shape == (H, W) and np.allclose(out, 0.8)


def _rot(deg_y: float, t) -> np.ndarray:
    from scipy.spatial.transform import Rotation
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("yz", [deg_y, 2.0], degrees=True).as_matrix()
    T[:3, 3] = t
    return T


@pytest.mark.parametrize("source", ["tf_static", "extrinsics"])
def test_unaligned_depth_is_registered(tmp_path, source):
    """realsense2_camera without align_depth: depth/image_rect_raw at its own intrinsics, registered
    with the depth-to-colour extrinsic from /tf_static (a chain through camera_link) or extrinsics/depth_to_color."""
    colors, _ = _frames(4, n=2)
    Kd = np.array([[40.0, 0, 20.0], [0, 40.0, 15.0], [0, 0, 1]])
    depths = [np.full((30, 40), 900 + 50 * k, np.uint16) for k in range(2)]
    for d in depths:
        d[10:20, 12:25] = 500  # a box in front of the wall
    T_color_depth = _rot(4.0, [0.015, 0.001, 0.0005])
    stamps = [T0 + k * PERIOD for k in range(2)]
    spec = BagSpec(Stream(colors, stamps, K_COLOR, "rgb8", "camera_color_optical_frame"),
                   Stream(depths, [s + 1_000_000 for s in stamps], Kd, "16UC1", "camera_depth_optical_frame"),
                   "/camera/camera/color/image_raw", "/camera/camera/depth/image_rect_raw",
                   "/camera/camera/color/camera_info", "/camera/camera/depth/camera_info")
    if source == "tf_static":
        optical = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1.0]])  # ROS optical frame
        T_link_depth = np.eye(4)
        T_link_color = T_link_depth @ optical @ np.linalg.inv(T_color_depth) @ np.linalg.inv(optical)
        spec.tf_static = [("camera_link", "camera_depth_frame", T_link_depth),
                          ("camera_depth_frame", "camera_depth_optical_frame", optical),
                          ("camera_link", "camera_color_frame", T_link_color),
                          ("camera_color_frame", "camera_color_optical_frame", optical)]
    else:
        spec.extrinsics = T_color_depth
    rec = open_recording(write_bag(tmp_path / "bag", spec))
    assert len(rec.frames) == 2 and np.array_equal(rec.intrinsics.K, K_COLOR)
    for f, d in zip(rec.frames, depths):
        expected = register_depth(_metres(d), Kd, K_COLOR, T_color_depth, (W, H))
        assert np.allclose(f.depth, expected, atol=1e-4)
        box = (f.depth > 0.45) & (f.depth < 0.55)  # the box, in front of the wall at 0.9-0.95 m
        assert f.depth.shape == (H, W) and box.sum() > 100 and (f.depth > 0.85).sum() > 1000
    assert rec.metadata.extra["depth_registration"].startswith("registered from")


# ------------------------------------------------------------------ ROS 1 and RealSense Viewer

def test_ros1_bag_round_trip(tmp_path):
    colors, depths = _frames(5)
    topics = {"color": "/camera/color/image_raw", "depth": "/camera/aligned_depth_to_color/image_raw",
              "info": "/camera/color/camera_info"}
    bag = write_bag(tmp_path / "d435.bag", _aligned_spec(colors, depths, topics=topics), ros1=True)
    assert detect_format(bag) is InputFormat.ROS1_BAG
    rec = open_recording(bag)
    _assert_same(rec, colors, [_metres(d) for d in depths], [T0 + k * PERIOD for k in range(N)])
    assert np.array_equal(rec.intrinsics.K, K_COLOR) and rec.metadata.extra["source_format"] == "ros1-bag"


def test_realsense_viewer_bag(tmp_path):
    """librealsense's layout: streams under /device_0/sensor_N, mono16 depth in Depth Units, each
    stream's tf the extrinsic from the reference (depth) stream; depth unaligned, 5 cm beside colour."""
    colors, _ = _frames(6, n=2)
    K = np.array([[100.0, 0, 31.5], [0, 100.0, 23.5], [0, 0, 1]])
    depths = [np.full((H, W), 10000, np.uint16) for _ in range(2)]  # 1 m at 0.1 mm units
    stamps = [T0 + k * PERIOD for k in range(2)]
    T_color_ref = np.eye(4)
    T_color_ref[0, 3] = -0.05
    spec = BagSpec(Stream(colors, stamps, K, "rgb8", "0"), Stream(depths, [s + 2_000_000 for s in stamps], K,
                                                                  "mono16", "0"),
                   "/device_0/sensor_1/Color_0/image/data", "/device_0/sensor_0/Depth_0/image/data",
                   "/device_0/sensor_1/Color_0/info/camera_info", "/device_0/sensor_0/Depth_0/info/camera_info",
                   realsense_tf={"/device_0/sensor_1/Color_0/tf/0": T_color_ref,
                                 "/device_0/sensor_0/Depth_0/tf/0": np.eye(4)},
                   depth_units=("/device_0/sensor_0/option/Depth Units/value", 0.0001),
                   device_info={"Name": "Intel RealSense D435", "Serial Number": "012345678901"},
                   extra_images={"/device_0/sensor_0/Infrared_1/image/data": np.zeros((H, W), np.uint8)})
    rec = open_recording(write_bag(tmp_path / "viewer.bag", spec, ros1=True))
    assert rec.metadata.device == "Intel RealSense D435" and rec.metadata.serial == "012345678901"
    assert rec.metadata.extra["source_format"] == "realsense-bag"
    assert rec.metadata.depth_scale == 0.0001
    expected = np.zeros((H, W), np.float32)
    expected[:, :W - 5] = np.float32(10000) * np.float32(0.0001)  # the wall 5 px left (fx 100, 5 cm, 1 m)
    for f, c in zip(rec.frames, colors):
        assert np.array_equal(f.color, c)
        assert np.allclose(f.depth, expected, atol=1e-6)


# ------------------------------------------------------------------ folders of frames

def _write_folder(d, colors, depths, layout="flat", jpeg_named_png=False):
    d.mkdir(parents=True, exist_ok=True)
    for k, (c, dep) in enumerate(zip(colors, depths)):
        bgr = np.ascontiguousarray(c[..., ::-1])
        if layout == "flat":
            cpath, dpath = d / f"frame_{k:06d}_color.png", d / f"frame_{k:06d}_depth.png"
        elif layout == "subfolders":
            (d / "color").mkdir(exist_ok=True), (d / "depth").mkdir(exist_ok=True)
            cpath, dpath = d / "color" / f"{k:06d}.png", d / "depth" / f"{k:06d}.png"
        else:  # tum
            (d / "rgb").mkdir(exist_ok=True), (d / "depth").mkdir(exist_ok=True)
            cpath, dpath = d / "rgb" / f"{1305031102.175 + k / 30:.6f}.png", d / "depth" / f"{1305031102.19 + k / 30:.6f}.png"
        if jpeg_named_png:  # DexYCB: JPEG data in a file named .png
            cpath.write_bytes(cv2.imencode(".jpg", bgr)[1].tobytes())
        else:
            cv2.imwrite(str(cpath), bgr)
        cv2.imwrite(str(dpath), dep)
    if layout == "tum":
        (d / "rgb.txt").write_text("# color images\n" + "".join(
            f"{1305031102.175 + k / 30:.6f} rgb/{1305031102.175 + k / 30:.6f}.png\n" for k in range(len(colors))))
        (d / "depth.txt").write_text("# depth maps\n" + "".join(
            f"{1305031102.19 + k / 30:.6f} depth/{1305031102.19 + k / 30:.6f}.png\n" for k in range(len(colors))))
    return d


@pytest.mark.parametrize("layout", ["flat", "subfolders", "tum"])
def test_frame_folder_round_trip(tmp_path, layout):
    colors, depths = _frames(7)
    d = _write_folder(tmp_path / "frames", colors, depths, layout)
    (d / "camera.yaml").write_text("image_width: 64\nimage_height: 48\ndistortion_model: plumb_bob\n"
                                   "camera_matrix: {rows: 3, cols: 3, data: [60, 0, 31.5, 0, 58, 23.5, 0, 0, 1]}\n"
                                   "distortion_coefficients: {rows: 1, cols: 5, data: [0.1, 0, 0, 0, 0]}\n")
    assert detect_format(d) is InputFormat.FRAME_FOLDER
    rec = open_recording(d, fps=15)
    scale = 1 / 5000 if layout == "tum" else 0.001
    stamps = ([int(Decimal(f"{1305031102.175 + k / 30:.6f}") * 10**9) for k in range(N)] if layout == "tum"
              else [round(k * 1e9 / 15) for k in range(N)])
    _assert_same(rec, colors, [_metres(dep, scale) for dep in depths], stamps)
    assert np.array_equal(rec.intrinsics.K, K_COLOR) and rec.intrinsics.D[0] == 0.1
    assert rec.metadata.depth_scale == scale and rec.metadata.device == "unknown"


def test_frame_folder_jpeg_named_png_and_intrinsics_options(tmp_path):
    colors, depths = _frames(8)
    d = _write_folder(tmp_path / "dexycb", colors, depths, jpeg_named_png=True)
    rec = open_recording(d, intrinsics="616,616,320,240", depth_scale=0.0005)
    jpeg = cv2.imdecode(np.frombuffer((d / "frame_000001_color.png").read_bytes(), np.uint8), cv2.IMREAD_COLOR)
    assert np.array_equal(rec.frames[1].color, jpeg[..., ::-1])
    assert np.array_equal(rec.frames[1].depth, _metres(depths[1], 0.0005))
    assert (rec.intrinsics.fx, rec.intrinsics.cy, rec.frames[1].stamp_ns) == (616.0, 240.0, round(1e9 / 30))
    (d / "intrinsics.json").write_text(json.dumps({"fx": 61.0, "fy": 59.0, "ppx": 32.0, "ppy": 24.0}))
    assert open_recording(d).intrinsics.fy == 59.0
    (d / "intrinsics.json").write_text(json.dumps({"width": 640, "height": 480, "fx": 1, "fy": 1, "cx": 1, "cy": 1}))
    with pytest.raises(InputError, match="for 640x480, the images are 64x48"):
        open_recording(d)


def test_project_mcap_reads_unchanged(tmp_path):
    colors, depths = _frames(9, n=2)
    path = tmp_path / "own.mcap"
    with RecordingWriter(path, RecordingMetadata(device="sim", depth_scale=0.001), Intrinsics(W, H, K_COLOR),
                         color_format="png") as w:
        for k, (c, d) in enumerate(zip(colors, depths)):
            w.write_frame(T0 + k, c, d)
    assert detect_format(path) is InputFormat.PROJECT_MCAP
    a, b = open_recording(path), read_recording(path)
    assert a.metadata == b.metadata and len(a.frames) == 2
    assert all(np.array_equal(x.color, y.color) and np.array_equal(x.depth, y.depth) for x, y in zip(a.frames, b.frames))
    with pytest.raises(InputError, match="no such recording"):  # read_recording's own message
        open_recording(tmp_path / "missing.mcap")


# ------------------------------------------------------------------ the CLI

def test_cli_convert_ros2_bag(tmp_path):
    colors, depths = _frames(10)
    bag = write_bag(tmp_path / "bag", _aligned_spec(colors, depths))
    out = tmp_path / "out" / "rec.mcap"
    proc = run_cli("convert", bag, "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "3 frames 64x48 (ros2-bag)" in proc.stdout
    rec = read_recording(out)
    _assert_same(rec, colors, [_metres(d) for d in depths], [T0 + k * PERIOD for k in range(N)])
    assert np.array_equal(rec.intrinsics.K, K_COLOR) and rec.metadata.extra["source_format"] == "ros2-bag"
    assert sorted(p.name for p in out.parent.iterdir()) == ["rec.mcap"]


def test_cli_convert_frame_folder_with_intrinsics(tmp_path):
    colors, depths = _frames(11)
    d = _write_folder(tmp_path / "frames", colors, depths, "subfolders")
    out = tmp_path / "rec.mcap"
    proc = run_cli("convert", d, "--out", out, "--intrinsics", "60,58,31.5,23.5", "--fps", "10")
    assert proc.returncode == 0, proc.stderr
    rec = read_recording(out)
    _assert_same(rec, colors, [_metres(dep) for dep in depths], [k * 100_000_000 for k in range(N)])
    assert np.array_equal(rec.intrinsics.K, K_COLOR)


def _bad_inputs(tmp_path):
    """name -> (input, extra convert arguments, words the one-line error must hold)."""
    colors, depths = _frames(12, n=2)
    intr = ["--intrinsics", "60,58,31.5,23.5"]
    cases = {}
    cases["no camera_info"] = (write_bag(tmp_path / "noinfo", _aligned_spec(colors, depths, with_info=False)), [],
                               ("no sensor_msgs/CameraInfo", "/camera/camera/color/image_raw",
                                "camera_info topics: none", "--intrinsics"))
    spec = _aligned_spec(colors, depths)
    spec.depth, spec.extra_images = None, {"/camera/camera/infra1/image_rect_raw": np.zeros((H, W), np.uint8)}
    cases["no depth topic"] = (write_bag(tmp_path / "nodepth", spec), [],
                               ("no depth image topic", "/camera/camera/color/image_raw (Image)",
                                "/camera/camera/infra1/image_rect_raw", "--depth-topic"))
    cases["unknown encoding"] = (write_bag(tmp_path / "enc", _aligned_spec(colors, [d.astype(np.uint8) for d in depths],
                                                                           depth_encoding="8UC1")), [],
                                 ("depth encoding '8UC1' is not supported",))
    cases["unknown colour encoding"] = (write_bag(tmp_path / "bayer", _aligned_spec(
        [c[..., 0].copy() for c in colors], depths, color_encoding="bayer_rggb8")), [],
        ("colour encoding 'bayer_rggb8' is not supported",))
    bad = _aligned_spec(colors, depths)
    bad.depth.images = [d[:, :32].copy() for d in depths]
    cases["mismatched sizes"] = (write_bag(tmp_path / "sizes", bad), [],
                                 ("colour 64x48", "depth 32x48", "differ in size"))
    (tmp_path / "empty").mkdir()
    cases["empty folder"] = (tmp_path / "empty", intr, ("empty",))
    only_color = _write_folder(tmp_path / "onlycolor", colors, depths)
    for p in only_color.glob("*_depth.png"):
        p.unlink()
    cases["colour without depth"] = (only_color, intr, ("2 colour images but no depth images",))
    sizes = _write_folder(tmp_path / "foldersizes", colors, [d[:24] for d in depths])
    cases["folder sizes"] = (sizes, intr, ("frame_000000_color.png is 64x48", "frame_000000_depth.png is 64x24"))
    cases["no intrinsics"] = (_write_folder(tmp_path / "nointr", colors, depths), [],
                              (str(tmp_path / "nointr"), "--intrinsics fx,fy,cx,cy"))
    return cases


def test_cli_bad_inputs_one_line_exit_2_nothing_written(tmp_path):
    outdir = tmp_path / "out"
    outdir.mkdir()
    for name, (src, extra, needles) in _bad_inputs(tmp_path).items():
        proc = run_cli("convert", src, "--out", outdir / f"{name.replace(' ', '_')}.mcap", *extra)
        assert_one_line_error(proc, *needles)
    assert list(outdir.iterdir()) == []  # no output, no temporary file


def test_convert_leaves_nothing_when_writing_fails(tmp_path):
    colors, depths = _frames(14)
    d = _write_folder(tmp_path / "frames", colors, depths)
    rec = open_recording(d, intrinsics="60,58,31.5,23.5")
    rec.frames[2].color = rec.frames[2].color[:10]  # the writer refuses this frame after writing two
    with pytest.raises(ValueError, match="calibration says"):
        write_recording(rec, tmp_path / "out.mcap")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frames"]


def test_cli_bad_options_and_scan_reads_bags(tmp_path):
    colors, depths = _frames(13, n=2)
    bag = write_bag(tmp_path / "noinfo", _aligned_spec(colors, depths, with_info=False))
    # scan reads through open_recording: a bag's own error, before any perception
    assert_one_line_error(run_cli("scan", bag, "--out", tmp_path / "t.ply"), "no sensor_msgs/CameraInfo")
    assert_one_line_error(run_cli("convert", bag, "--out", tmp_path / "x.mcap", "--intrinsics", "1,2,3"),
                          "--intrinsics must be fx,fy,cx,cy")
    assert_one_line_error(run_cli("convert", bag, "--out", tmp_path / "x.mcap", "--color-topic", "/nope"),
                          "--color-topic /nope is not in the bag", "/camera/camera/aligned_depth_to_color/image_raw")
    assert_one_line_error(run_cli("convert", tmp_path / "nothing", "--out", tmp_path / "x.mcap"), "no such file")
    assert not (tmp_path / "x.mcap").exists()
