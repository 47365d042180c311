"""`record --camera realsense` against a stand-in pyrealsense2 (tests/fakes/pyrealsense2_fake.py): modes
per product and USB type, warm-up, repeated and dropped framesets, timeouts and unplugs, metadata,
undistortion; and the reader's nearest-stamp pose pairing and subsampling."""

import json
import logging
import os
import signal
import sys

import cv2
import numpy as np
import pytest

from demo2robot.io.recording import ARM_POSE_TOPIC, Intrinsics, RecordingMetadata, RecordingWriter, read_recording
from fakes import pyrealsense2_fake as fake

FPS = 30


def record(monkeypatch, capsys, devices, *args):
    """Run `demo2robot record --camera realsense ...` in this process with the fake SDK:
    (exit code, stdout, stderr lines other than INFO, the fake module)."""
    from demo2robot import cli
    mod = fake.module(*devices)
    monkeypatch.setitem(sys.modules, "pyrealsense2", mod)
    monkeypatch.setattr(sys, "argv", ["demo2robot", "record", "--camera", "realsense", *map(str, args)])
    code = 0
    try:
        cli.main()
    except SystemExit as exc:
        code = exc.code or 0
    out = capsys.readouterr()
    lines = [ln for ln in out.err.splitlines() if ln.strip()
             and not ln.startswith(("demo2robot: INFO:", "demo2robot: progress:"))]
    return code, out.out, lines, mod, out.err


def one_line_error(code, lines, err, *needles):
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], lines[0]


def stopped(mod):
    return all(not p.running for p in mod.CONTEXT.started)


@pytest.mark.parametrize("product, depth", [("D415", "1280x720"), ("D435", "848x480"), ("D455", "848x480"),
                                            ("L515", "640x480")])
def test_default_mode_records_on_every_product_with_its_metadata(monkeypatch, capsys, tmp_path, product, depth):
    out = tmp_path / "r.mcap"
    code, stdout, lines, mod, err = record(monkeypatch, capsys, [fake.device(product, serial="817612345")],
                                           "--frames", 3, "--out", out)
    assert code == 0, err
    assert "wrote 3 frames" in stdout and not lines, err
    rec = read_recording(out, allow_truncated=False)
    p, m = fake.PRODUCTS[product], read_recording(out).metadata
    assert len(rec.frames) == 3 and rec.intrinsics.width == 640 and rec.intrinsics.height == 480
    assert m.device == p.name and m.serial == "817612345" and m.depth_scale == 0.001
    x = m.extra
    assert x["firmware_version"] == p.firmware and x["usb_type"] == "3.2" and x["product_line"] == p.product_line
    assert x["librealsense_version"] == fake.__version__ and x["timestamp_domain"] == "global_time"
    assert x["color_profile"] == "640x480 rgb8 @ 30 fps" and x["depth_profile"].startswith(f"{depth} z16 @ 30 fps")
    assert float(x["sensor_depth_scale"]) == p.depth_scale
    assert x["original_distortion_model"] == p.color_distortion and json.loads(x["original_D"]) == list(p.color_coeffs)
    T = np.array(json.loads(x["depth_to_color_extrinsics"]))
    assert T.shape == (4, 4) and np.allclose(T[:3, 3], p.depth_to_color_t, atol=1e-9)
    assert x["auto_exposure_priority"] == "0"
    dev = mod.CONTEXT.devices[0]
    assert dev.first_color_sensor().options[fake.option.auto_exposure_priority] == 0.0
    assert stopped(mod) and mod.CONTEXT.started[0].stopped == 1
    # depth in millimetres, whatever the sensor's unit (L515: 0.25 mm)
    valid = rec.frames[0].depth[rec.frames[0].depth > 0]
    assert 0.75 < valid.min() and valid.max() < 1.3


def test_fps_no_mode_offers_fails_with_the_modes_and_usb_type(monkeypatch, capsys, tmp_path):
    """--fps 10 (the old default) exists on no D4xx: the error lists what the device offers."""
    code, _, lines, mod, err = record(monkeypatch, capsys, [fake.device("D435", serial="1")], "--fps", 10,
                                      "--frames", 2, "--out", tmp_path / "r.mcap")
    one_line_error(code, lines, err, "Intel RealSense D435 (serial 1, USB 3.2) has no 640x480 colour at 10 fps",
                   "colour modes (rgb8): 1920x1080@6/15/30", "depth modes (z16): 1280x720@6/15/30, 848x480@6/15/30/60/90")
    assert "USB 2" not in lines[0] and not (tmp_path / "r.mcap").exists() and mod.CONTEXT.started == []


def test_usb2_offers_fewer_modes(monkeypatch, capsys, tmp_path):
    dev = fake.device("D435", serial="2", usb="2.1")
    code, _, lines, _, err = record(monkeypatch, capsys, [dev], "--width", 1280, "--height", 720, "--frames", 1,
                                    "--out", tmp_path / "r.mcap")
    one_line_error(code, lines, err, "USB 2.1", "1280x720@6,", "USB 2 offers fewer modes")
    # 640x480 at 30 fps works on USB 2, with 640x480 depth (848x480 is not offered there)
    code, _, lines, _, err = record(monkeypatch, capsys, [dev], "--frames", 2, "--out", tmp_path / "u2.mcap")
    assert code == 0, err
    assert read_recording(tmp_path / "u2.mcap").metadata.extra["depth_profile"].startswith("640x480 z16")


def test_the_fake_sdk_refuses_a_mode_as_librealsense_does():
    mod = fake.module(fake.device("L515"))
    cfg = mod.config()
    cfg.enable_stream(mod.stream.depth, 1280, 720, mod.format.z16, 30)  # no 1280x720 depth on an L515
    with pytest.raises(RuntimeError, match="Couldn't resolve requests"):
        mod.pipeline().start(cfg)
    with pytest.raises(RuntimeError, match="No device connected"):
        fake.module().pipeline().start(mod.config())


def test_a_start_failure_is_one_line_with_the_modes(monkeypatch, capsys, tmp_path):
    dev = fake.device("D455", serial="3")
    dev.streaming = True  # another program holds the camera
    code, _, lines, _, err = record(monkeypatch, capsys, [dev], "--frames", 1, "--out", tmp_path / "r.mcap")
    one_line_error(code, lines, err, "could not be started", "Device or resource busy", "colour modes (rgb8): 1280x800@5/15/30")


def test_warm_up_framesets_are_discarded(monkeypatch, capsys, tmp_path):
    out = tmp_path / "r.mcap"
    code, _, _, _, err = record(monkeypatch, capsys, [fake.device("D435")], "--frames", 2, "--color-format", "png",
                                "--out", out)
    assert code == 0, err
    rec = read_recording(out)
    first = 31  # frame numbers start at 1; 30 framesets go to the warm-up
    assert rec.frames[0].color[0, 0, 2] == (13 * first) % 256  # the fake paints the frame number in blue
    assert rec.frames[0].stamp_ns == int(round((1.7e12 + first * 1000 / FPS + 0.8) * 1e6))
    assert rec.metadata.extra["warmup_framesets"] == "30"


def test_repeated_colour_frames_are_skipped(monkeypatch, capsys, tmp_path):
    """wait_for_frames repeats the slow stream's last frame: each colour frame is written once, with its own depth."""
    out = tmp_path / "r.mcap"
    script = fake.Script(color_stalls={31, 32, 35})
    code, _, lines, _, err = record(monkeypatch, capsys, [fake.device("D415", script=script)], "--frames", 6,
                                    "--color-format", "png", "--out", out)
    assert code == 0 and not lines, err
    rec = read_recording(out)
    stamps = [f.stamp_ns for f in rec.frames]
    assert len(rec.frames) == 6 and len(set(stamps)) == 6 and stamps == sorted(stamps)
    assert len({f.color[0, 0, 2] for f in rec.frames}) == 6
    assert "3 repeated framesets skipped" in err


def test_auto_exposure_priority_off_keeps_colour_at_full_rate(monkeypatch, capsys, tmp_path):
    """In low light colour would run at half rate with auto-exposure priority on; the recorder turns it off."""
    out = tmp_path / "r.mcap"
    code, _, _, _, err = record(monkeypatch, capsys, [fake.device("D435", script=fake.Script(slow_color_every=2))],
                                "--frames", 5, "--out", out)
    assert code == 0, err
    assert np.allclose(np.diff([f.stamp_ns for f in read_recording(out).frames]), 1e9 / FPS, atol=1e3)
    assert "repeated" not in err


def test_dropped_frames_are_warned_about(monkeypatch, capsys, tmp_path):
    out = tmp_path / "r.mcap"
    code, _, lines, _, err = record(monkeypatch, capsys, [fake.device("D435", script=fake.Script(drops={33: 4}))],
                                    "--frames", 6, "--out", out)
    assert code == 0, err
    assert any("WARNING" in ln and "4 colour frames dropped" in ln for ln in lines), err
    assert len(read_recording(out).frames) == 6


def test_a_timeout_is_one_line_and_keeps_the_frames_written(monkeypatch, capsys, tmp_path):
    out = tmp_path / "r.mcap"
    code, _, lines, mod, err = record(monkeypatch, capsys, [fake.device("D435", script=fake.Script(timeout_at=35))],
                                      "--frames", 20, "--out", out)
    one_line_error(code, lines, err, "delivered no frame within 5 s (Frame didn't arrive within 5000)",
                   "the file keeps the 5 frames")
    assert len(read_recording(out, allow_truncated=False).frames) == 5 and stopped(mod)
    # during the warm-up: nothing written, one line too
    code, _, lines, mod, err = record(monkeypatch, capsys, [fake.device("D435", script=fake.Script(timeout_at=3))],
                                      "--frames", 2, "--out", tmp_path / "w.mcap")
    one_line_error(code, lines, err, "Frame didn't arrive within 5000")
    assert stopped(mod)


def test_an_unplug_gives_the_first_error_not_the_failed_stop(monkeypatch, capsys, tmp_path):
    out = tmp_path / "r.mcap"
    code, _, lines, mod, err = record(monkeypatch, capsys, [fake.device("L515", script=fake.Script(unplug_at=33))],
                                      "--frames", 20, "--out", out)
    one_line_error(code, lines, err, "delivered no frame", "unplugged", "the file keeps the 3 frames")
    assert fake.UNPLUGGED_STOP in err  # the failed stop is logged (INFO), not raised over the first error
    assert mod.CONTEXT.started[0].stopped == 1
    assert len(read_recording(out).frames) == 3


def test_a_failure_after_start_stops_the_pipeline(monkeypatch, capsys, tmp_path):
    dev = fake.device("D435", color_distortion=("ftheta", (0.1, 0, 0, 0, 0)))
    code, _, lines, mod, err = record(monkeypatch, capsys, [dev], "--frames", 1, "--out", tmp_path / "r.mcap")
    one_line_error(code, lines, err, "distortion model", "ftheta")
    assert len(mod.CONTEXT.started) == 1 and stopped(mod)


def test_serial_picks_the_camera(monkeypatch, capsys, tmp_path):
    devices = [fake.device("D415", serial="111"), fake.device("L515", serial="222")]
    out = tmp_path / "r.mcap"
    code, _, _, _, err = record(monkeypatch, capsys, devices, "--serial", 222, "--frames", 1, "--out", out)
    assert code == 0, err
    assert read_recording(out).metadata.device == "Intel RealSense L515"
    code, _, lines, _, err = record(monkeypatch, capsys, devices, "--serial", 333, "--frames", 1, "--out", out)
    one_line_error(code, lines, err, "no RealSense camera with serial 333 (connected: 111, 222)")
    code, _, lines, _, err = record(monkeypatch, capsys, devices, "--frames", 1, "--out", tmp_path / "first.mcap")
    assert code == 0 and "using 111; --serial picks one" in err
    code, _, lines, _, err = record(monkeypatch, capsys, [], "--frames", 1, "--out", out)
    one_line_error(code, lines, err, "no RealSense camera is connected")
    code, _, lines, _, err = record(monkeypatch, capsys, devices, "--fps", 29.97, "--out", out)
    one_line_error(code, lines, err, "--fps must be a whole number")


def test_colour_is_undistorted_at_recording_time(monkeypatch, capsys, tmp_path):
    """D455 colour carries non-zero coefficients: the file stores the undistorted image and D = 0 (the
    geometry uses K only), depth resampled by nearest neighbour; the original D stays in the metadata."""
    out = tmp_path / "r.mcap"
    code, _, _, _, err = record(monkeypatch, capsys, [fake.device("D455")], "--frames", 1, "--color-format", "png",
                                "--out", out)
    assert code == 0, err
    rec = read_recording(out)
    p = fake.PRODUCTS["D455"]
    assert rec.intrinsics.D == (0.0,) * 5 and rec.intrinsics.distortion_model == "plumb_bob"
    assert rec.metadata.extra["undistorted"] == "true"
    assert json.loads(rec.metadata.extra["original_D"]) == list(p.color_coeffs)
    # what the camera gave, undistorted independently with cv2.undistort
    raw = fake._color_image(640, 480, 31)
    expect = cv2.undistort(raw, rec.intrinsics.K, np.array(p.color_coeffs))
    inner = np.s_[40:-40, 40:-40]
    assert np.abs(rec.frames[0].color[inner].astype(int) - expect[inner].astype(int)).mean() < 1.0
    assert not np.array_equal(rec.frames[0].color, raw)
    # nearest neighbour: every depth written is one the camera measured (no blend across edges)
    src = fake._depth_image(848, 480, 31, p.depth_scale)
    measured = set(np.unique(src).tolist())
    written = set(np.unique(np.round(rec.frames[0].depth * 1000).astype(int)).tolist())
    assert written <= measured | {0}


def test_distortion_models_are_mapped_explicitly(tmp_path):
    from demo2robot.io.realsense import distortion_name
    d = fake.distortion
    assert distortion_name(fake, d.brown_conrady) == "plumb_bob"
    assert distortion_name(fake, d.inverse_brown_conrady) == "plumb_bob"
    assert distortion_name(fake, d.kannala_brandt4) == "kannala_brandt"
    assert distortion_name(fake, d.none) == "plumb_bob"


def test_kannala_brandt_is_undistorted_or_kept_with_its_name(monkeypatch, tmp_path):
    from demo2robot.io.realsense import record_realsense
    kb = ("kannala_brandt4", (0.05, -0.01, 0.002, 0.0, 0.0))
    for undistort, D, model in ((True, (0.0,) * 5, "plumb_bob"), (False, kb[1], "kannala_brandt")):
        monkeypatch.setitem(sys.modules, "pyrealsense2", fake.module(fake.device("L515", color_distortion=kb)))
        out = tmp_path / f"kb_{undistort}.mcap"
        assert record_realsense(out, 1, 30, "t", lambda: False, undistort=undistort) == 1
        rec = read_recording(out)
        assert rec.intrinsics.D == D and rec.intrinsics.distortion_model == model
        assert rec.metadata.extra["original_distortion_mapped"] == "kannala_brandt"


def test_ctrl_c_leaves_a_readable_file(monkeypatch, capsys, tmp_path):
    out = tmp_path / "r.mcap"

    def interrupt(k):
        if k == 36:
            os.kill(os.getpid(), signal.SIGINT)

    code, stdout, _, mod, err = record(monkeypatch, capsys, [fake.device("D435", script=fake.Script(on_frameset=interrupt))],
                                       "--out", out)
    assert code == 0, err
    assert "stopped by SIGINT" in stdout and stopped(mod)
    assert 5 <= len(read_recording(out, allow_truncated=False).frames) <= 7


# ------------------------------------------------------------------ reading: poses on another clock, subsampling

W, H = 16, 12


def _write(path, n=5, arm_offsets_ms=None, tf_offsets_ms=None):
    intr = Intrinsics(W, H, np.array([[20.0, 0, 8], [0, 20.0, 6], [0, 0, 1]]))
    with RecordingWriter(path, RecordingMetadata(device="fake"), intr, color_format="png") as w:
        for k in range(n):
            stamp = 1_000_000_000 + k * 33_333_333
            w.write_frame(stamp, np.full((H, W, 3), 10 * k, np.uint8), np.full((H, W), 500 + k, np.uint16))
            T = np.eye(4)
            T[0, 3] = k
            if arm_offsets_ms and arm_offsets_ms[k] is not None:
                w.write_arm_pose(T, stamp + int(arm_offsets_ms[k] * 1e6))
            if tf_offsets_ms and tf_offsets_ms[k] is not None:
                w.write_pose("/tf", "world", "camera_color_optical_frame", T, stamp + int(tf_offsets_ms[k] * 1e6))
    return path


class _Capture(logging.Handler):
    def __init__(self):
        super().__init__()
        self.messages = []

    def emit(self, record):
        self.messages.append(record.getMessage())


@pytest.fixture
def warnings_of_reader():
    h = _Capture()
    log = logging.getLogger("demo2robot.io.recording")
    log.addHandler(h)
    yield h.messages
    log.removeHandler(h)


def test_poses_on_another_clock_pair_by_nearest_stamp(tmp_path, warnings_of_reader):
    path = _write(tmp_path / "p.mcap", arm_offsets_ms=[3, -4, 2.5, None, 1], tf_offsets_ms=[-2, 5, 0, 7, -1])
    rec = read_recording(path)
    assert [None if f.arm_pose is None else f.arm_pose[0, 3] for f in rec.frames] == [0, 1, 2, None, 4]
    assert rec.pose_frame == "world" and [f.camera_pose[0, 3] for f in rec.frames] == [0, 1, 2, 3, 4]
    assert len(warnings_of_reader) == 1 and f"1 of 5 frames have no {ARM_POSE_TOPIC} pose" in warnings_of_reader[0]
    # beyond the tolerance (half the frame spacing by default; here 1 ms) a pose pairs with nothing
    rec = read_recording(path, pose_tolerance_ns=1_000_000)
    assert rec.pose_frame is None  # /tf on only some frames is no trajectory, and the reader says so
    assert any("/tf pose" in m and "odometry" in m for m in warnings_of_reader)


def test_exact_stamps_still_pair_without_warnings(tmp_path, warnings_of_reader):
    rec = read_recording(_write(tmp_path / "e.mcap", arm_offsets_ms=[0] * 5, tf_offsets_ms=[0] * 5))
    assert all(f.arm_pose is not None and f.camera_pose is not None for f in rec.frames) and not warnings_of_reader


def test_reading_can_subsample(tmp_path):
    path = _write(tmp_path / "s.mcap", n=10, arm_offsets_ms=[0] * 10)
    rec = read_recording(path, stride=3)
    assert [int(f.depth[0, 0] * 1000 + 0.5) - 500 for f in rec.frames] == [0, 3, 6, 9]
    assert [f.index for f in rec.frames] == [0, 1, 2, 3] and all(f.arm_pose is not None for f in rec.frames)
    assert len(read_recording(path, stride=2, max_frames=3).frames) == 3


def test_a_recording_too_big_for_memory_is_read_at_a_stride_that_fits(tmp_path, warnings_of_reader):
    path = _write(tmp_path / "m.mcap", n=10, arm_offsets_ms=[0] * 10)
    w, h = read_recording(path, max_frames=1).intrinsics.width, read_recording(path, max_frames=1).intrinsics.height
    rec = read_recording(path, memory_budget=4 * 7 * w * h)  # room for 4 decoded frames
    assert [int(f.depth[0, 0] * 1000 + 0.5) - 500 for f in rec.frames] == [0, 3, 6, 9]
    assert any("keeping 1 frame in 3 (4 frames)" in m for m in warnings_of_reader), warnings_of_reader
    assert len(read_recording(path, memory_budget=10 * 7 * w * h).frames) == 10


# ------------------------------------------------------------------ calibrate's board options

def test_calibrate_board_options(monkeypatch, capsys, tmp_path):
    from demo2robot import cli
    from demo2robot.perception.charuco import BoardSpec
    assert cli._board_spec("7x5", 0.03, 0.022, "DICT_5X5_100", False) == BoardSpec()  # the defaults are BoardSpec's
    legacy = cli._board_spec("6x8", 0.04, 0.03, "DICT_4X4_50", True)
    assert legacy.squares == (6, 8) and legacy.board().getLegacyPattern()
    for args, needle in ((["--legacy-pattern", "--squares", "7"], "--squares must be COLUMNSxROWS"),
                         (["--dict", "DICT_9X9_1"], "not an OpenCV ArUco dictionary"),
                         (["--marker", "0.05"], "smaller than --square")):
        monkeypatch.setattr(sys, "argv", ["demo2robot", "calibrate", "--mcap", tmp_path / "none.mcap", "--calib",
                                          "calib/dual_arm.yaml", "--arm", "ur5", "--out", tmp_path / "o.yaml", *args])
        with pytest.raises(SystemExit) as info:
            cli.main()
        err = capsys.readouterr().err
        assert info.value.code == 2 and needle in err and "Traceback" not in err
