"""The MCAP recording format: round trip of every topic, killed and interrupted recorders, bad files."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from demo2robot.errors import InputError
from demo2robot.io.recording import (CALIBRATION_TOPIC, DEPTH_TOPIC, GT_CAMERA_TOPIC, GT_POSES_TOPIC,
                                     GroundTruthObject, Intrinsics, RecordingMetadata, RecordingWriter,
                                     copy_recording, iter_topics, read_ground_truth, read_recording)
from helpers import assert_one_line_error, run_cli

W, H = 64, 48


def _frames(n, seed=0):
    rng = np.random.default_rng(seed)
    for k in range(n):
        yy, xx = np.mgrid[0:H, 0:W]
        color = np.stack([(xx * 4 + 20 * k) % 256, yy * 5, (xx + yy + 40 * k) % 256], -1).astype(np.uint8)
        depth = rng.integers(300, 900, (H, W)).astype(np.uint16)
        depth[:3] = 0  # holes survive
        T = np.eye(4)
        T[:3, 3] = [0.01 * k, -0.02 * k, 0.5]
        c, s = np.cos(0.1 * k), np.sin(0.1 * k)
        T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        yield k * 100_000_000, color, depth, T


def _intrinsics():
    K = np.array([[60.0, 0, 31.5], [0, 61.0, 23.5], [0, 0, 1]])
    return Intrinsics(W, H, K, (0.1, -0.05, 0.001, 0.002, 0.0), "plumb_bob")


def write(path, fmt="png", n=4, tf=True, gt=True):
    meta = RecordingMetadata(device="sim", serial="s1", task="peel_banana", scene="banana", software_version="0.1.0",
                             extra={"role": "demo"})
    with RecordingWriter(path, meta, _intrinsics(), color_format=fmt) as w:
        if gt:
            w.write_gt_object(GroundTruthObject("banana", "banana", np.eye(3), np.array([[0, 1, 2]]),
                                                np.full((3, 3), 0.5), np.array([0, 1, 1]), ("tip", "stem")), 0)
        for stamp, color, depth, T in _frames(n):
            w.write_frame(stamp, color, depth, T if tf else None)
            if gt:
                w.write_gt_pose(GT_CAMERA_TOPIC, "camera", T, stamp)
                w.write_gt_pose(GT_POSES_TOPIC, "banana", np.eye(4), stamp)
        if gt:
            w.write_gt_contact({"object": "banana", "keypoint": "hold", "group": "tip",
                                "position_object": [0.1, 0.2, 0.3], "position_world": [0.1, 0.2, 0.3]}, 200_000_000)
    return path


@pytest.mark.parametrize("fmt", ["png", "rgb8", "jpeg"])
def test_round_trip_every_topic(tmp_path, fmt):
    path = write(tmp_path / "r.mcap", fmt)
    rec = read_recording(path)
    assert not rec.truncated and len(rec.frames) == 4 and rec.pose_frame == "world"
    assert rec.metadata.device == "sim" and rec.metadata.task == "peel_banana" and rec.metadata.depth_scale == 0.001
    assert rec.metadata.extra["role"] == "demo"
    intr = rec.intrinsics
    assert (intr.width, intr.height, intr.distortion_model) == (W, H, "plumb_bob")
    np.testing.assert_allclose(intr.K, _intrinsics().K)
    np.testing.assert_allclose(intr.D, _intrinsics().D)
    for frame, (stamp, color, depth, T) in zip(rec.frames, _frames(4)):
        assert frame.stamp_ns == stamp
        np.testing.assert_array_equal(frame.depth, depth.astype(np.float32) * np.float32(0.001))
        if fmt == "jpeg":
            assert np.abs(frame.color.astype(int) - color).mean() < 8  # lossy, but the same image
        else:
            np.testing.assert_array_equal(frame.color, color)
        np.testing.assert_allclose(frame.camera_pose, T, atol=1e-9)
    gt = read_ground_truth(path)
    assert gt.objects["banana"].group_names == ("tip", "stem")
    np.testing.assert_array_equal(gt.objects["banana"].labels, [0, 1, 1])
    np.testing.assert_allclose(gt.objects["banana"].vertices, np.eye(3))
    assert len(gt.camera_poses) == 4 and gt.contacts[0]["keypoint"] == "hold"
    np.testing.assert_allclose(gt.camera_pose_at(300_000_000), list(_frames(4))[3][3], atol=1e-9)


def test_files_open_with_the_mcap_library_and_protobuf_schemas(tmp_path):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory
    path = write(tmp_path / "r.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        schemas = {summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert {"foxglove.RawImage", "foxglove.CompressedImage", "foxglove.CameraCalibration",
                "foxglove.FrameTransform", "foxglove.SceneUpdate"} <= schemas
        decoded = {ch.topic: msg for _, ch, _, msg in reader.iter_decoded_messages(topics=[DEPTH_TOPIC, CALIBRATION_TOPIC])}
    assert decoded[DEPTH_TOPIC].encoding == "16UC1" and decoded[CALIBRATION_TOPIC].width == W
    for chunk in summary.chunk_indexes:
        assert chunk.compression == "zstd"


def test_ground_truth_is_never_read_by_the_pipeline_reader(tmp_path):
    path = write(tmp_path / "r.mcap")
    stripped = copy_recording(path, tmp_path / "s.mcap")
    assert not any(t.startswith("/ground_truth") for t, _ in iter_topics(stripped))
    a, b = read_recording(path), read_recording(stripped)
    for fa, fb in zip(a.frames, b.frames):
        np.testing.assert_array_equal(fa.color, fb.color)
        np.testing.assert_array_equal(fa.depth, fb.depth)
    with pytest.raises(InputError, match="no ground truth"):
        read_ground_truth(stripped)


def _record_cmd(out, frames=400):
    return [sys.executable, "-m", "demo2robot", "record", "--camera", "sim", "--scene", "banana", "--role", "target",
            "--scan-frames", str(frames), "--frames", str(frames), "--color-format", "png", "--out", str(out)]


def _wait_for_size(path: Path, size: int, proc, timeout=120):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if path.exists() and path.stat().st_size > size:
            return
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        time.sleep(0.2)
    raise AssertionError("recorder wrote too little")


def test_kill_9_leaves_a_file_readable_up_to_its_last_chunk(tmp_path):
    out = tmp_path / "killed.mcap"
    proc = subprocess.Popen(_record_cmd(out), stderr=subprocess.PIPE, text=True)
    _wait_for_size(out, 1_500_000, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    rec = read_recording(out)
    assert rec.truncated and 3 <= len(rec.frames) < 400
    with pytest.raises(InputError, match="truncated"):
        read_recording(out, allow_truncated=False)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_and_sigterm_finish_the_file(tmp_path, sig):
    from mcap.reader import make_reader
    out = tmp_path / "stopped.mcap"
    proc = subprocess.Popen(_record_cmd(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_size(out, 600_000, proc)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    assert f"stopped by {sig.name}" in stdout
    rec = read_recording(out, allow_truncated=False)
    assert 2 <= len(rec.frames) < 400
    with open(out, "rb") as f:
        assert make_reader(f).get_summary().statistics.message_count > 0  # footer and summary are there






def _bad_files(tmp_path):
    good = write(tmp_path / "good.mcap", tf=False, gt=False)
    data = good.read_bytes()
    (tmp_path / "garbage.mcap").write_bytes(b"not an mcap file at all" * 10)
    (tmp_path / "cut.mcap").write_bytes(data[:40])  # header only, no complete chunk
    copy_recording(good, tmp_path / "nodepth.mcap", drop_topics=(DEPTH_TOPIC,))
    copy_recording(good, tmp_path / "nocal.mcap", drop_topics=(CALIBRATION_TOPIC,))
    # all-zero depth
    meta = RecordingMetadata(device="sim")
    with RecordingWriter(tmp_path / "zero.mcap", meta, _intrinsics(), "png") as w:
        for stamp, color, depth, _ in _frames(2):
            w.write_frame(stamp, color, np.zeros_like(depth))
    # depth of another size than colour: written past the writer's own check
    from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
    with RecordingWriter(tmp_path / "sizes.mcap", meta, _intrinsics(), "png") as w:
        w.write_calibration(0)
        for stamp, color, depth, _ in _frames(1):
            w.write_frame(stamp, color, depth)
        small = RawImage(width=W // 2, height=H // 2, encoding="16UC1", step=W,
                         data=np.ones((H // 2, W // 2), "<u2").tobytes())
        w._write_pb(DEPTH_TOPIC, small, 100)
        w._write_pb("/camera/color/image", _png_message(), 100)
    return {"garbage.mcap": "not a readable MCAP", "cut.mcap": "not a readable MCAP",
            "nodepth.mcap": "no depth images", "nocal.mcap": "no camera calibration",
            "zero.mcap": "every depth image is zero", "sizes.mcap": "differ in size", "missing.mcap": "no such recording"}


def _png_message():
    import cv2
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    ok, buf = cv2.imencode(".png", np.zeros((H, W, 3), np.uint8))
    return CompressedImage(format="png", data=buf.tobytes())


def test_bad_recordings_are_one_line_errors_with_exit_2(tmp_path):
    cases = _bad_files(tmp_path)
    for name, problem in cases.items():
        with pytest.raises(InputError, match=problem):
            read_recording(tmp_path / name)
    for name in ("cut.mcap", "nodepth.mcap", "sizes.mcap"):
        out = tmp_path / f"out_{name}"
        assert_one_line_error(run_cli("demo", tmp_path / name, "--out", out), name, cases[name])
        assert not out.exists() or not any(out.iterdir())
    assert_one_line_error(run_cli("scan", tmp_path / "zero.mcap", "--out", tmp_path / "t.ply"), "zero.mcap", "zero")
    assert not (tmp_path / "t.ply").exists()


def test_record_rejects_bad_options(tmp_path):
    assert_one_line_error(run_cli("record", "--out", tmp_path / "x.txt"), "x.txt", ".mcap")
    assert_one_line_error(run_cli("record", "--out", tmp_path / "x.mcap", "--scene", "nowhere"), "unknown scene")
    assert_one_line_error(run_cli("record", "--out", tmp_path / "x.mcap", "--camera", "webcam"), "unknown camera")
    assert not (tmp_path / "x.mcap").exists()
