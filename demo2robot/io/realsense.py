"""Intel RealSense capture through pyrealsense2: colour rgb8 and depth aligned to it, real intrinsics.
Only this module talks to the camera; `demo2robot record --camera realsense` drives it.

- Modes: the colour mode is the one asked for (`--width`, `--height`, `--fps`, checked against the
  modes the device reports); the depth mode is chosen separately at the same frame rate (alignment
  resamples depth onto colour anyway): the product's recommended depth resolution when offered
  (D415 1280x720, D435/D455 848x480, L515 640x480), else the largest. A mode the device does not
  offer fails with the device's modes and its USB type in the message.
- Frames: the first `warmup` framesets after start are discarded (auto exposure settles); a frameset
  whose colour frame number has not advanced (the slow stream's last frame, repeated by
  `wait_for_frames`) is skipped; a jump in colour frame numbers (frames the loop was too slow to
  fetch) is warned about. Auto-exposure priority is turned off, so colour keeps its frame rate in low light.
- Distortion: the colour image is undistorted at recording time (depth by nearest neighbour, so no
  depth is invented between edges) and the file stores D = 0, since the geometry (back-projection,
  odometry, TSDF) uses K only; the device's model and coefficients go into the metadata.
- Errors: one line each (`InputError`); `pipeline.stop()` is guarded so that a failure after an unplug
  never hides the first error, and a failure after `start` stops the pipeline.
Checked against librealsense's documentation and a fake (tests/fakes/pyrealsense2_fake.py) only: no camera here.
"""

from __future__ import annotations

import json
import logging
from typing import Iterator

import numpy as np

from demo2robot.errors import InputError
from demo2robot.io.recording import Intrinsics

log = logging.getLogger("demo2robot.io.realsense")

DEFAULT_FPS = 30  # offered by every D4xx and L515 colour and depth stream on USB 3 (10 is offered by none)
WARMUP_FRAMESETS = 30
# recommended depth resolution per product (Intel's tuning guide: D415 1280x720, D435/D455 848x480; L515 VGA)
DEPTH_PREFERENCE = {"D415": (1280, 720), "D435": (848, 480), "D455": (848, 480), "D456": (848, 480),
                    "D457": (848, 480), "D405": (848, 480), "L515": (640, 480)}


def distortion_name(rs, model) -> str:
    """The Foxglove/ROS distortion model of a librealsense one: Brown-Conrady, inverse and modified
    Brown-Conrady -> plumb_bob (k1 k2 p1 p2 k3, the order librealsense stores them, as realsense-ros
    maps them), Kannala-Brandt -> kannala_brandt; none -> plumb_bob with zero D."""
    d = rs.distortion
    if model in (d.brown_conrady, d.inverse_brown_conrady, d.modified_brown_conrady, d.none):
        return "plumb_bob"
    if model == d.kannala_brandt4:
        return "kannala_brandt"
    raise InputError(None, f"RealSense colour distortion model {model} is not supported (plumb_bob or kannala_brandt)")


def _enum_name(value) -> str:
    return str(value).split(".")[-1]


def _modes(sensors, rs, kind, fmt) -> list[tuple[int, int, int]]:
    out = set()
    for s in sensors:
        for p in s.get_stream_profiles():
            if p.stream_type() == kind and p.format() == fmt and p.is_video_stream_profile():
                v = p.as_video_stream_profile()
                out.add((int(v.width()), int(v.height()), int(p.fps())))
    return sorted(out, key=lambda m: (-m[0] * m[1], -m[0], m[2]))


def format_modes(modes: list[tuple[int, int, int]]) -> str:
    """'1280x720@6/15/30, 640x480@6/15/30/60': one entry per resolution, largest first."""
    by_size: dict[tuple[int, int], list[int]] = {}
    for w, h, f in modes:
        by_size.setdefault((w, h), []).append(f)
    return ", ".join(f"{w}x{h}@{'/'.join(map(str, sorted(fps)))}" for (w, h), fps in by_size.items()) or "none"


def choose_depth_mode(product: str, modes: list[tuple[int, int, int]], fps: int,
                      size: tuple[int, int] | None = None) -> tuple[int, int] | None:
    at_fps = [(w, h) for w, h, f in modes if f == fps]
    if size is not None:
        return size if size in at_fps else None
    preferred = next((v for k, v in DEPTH_PREFERENCE.items() if k in product), None)
    if preferred in at_fps:
        return preferred
    return max(at_fps, key=lambda s: s[0] * s[1], default=None)


class RealSenseCamera:
    def __init__(self, width: int = 640, height: int = 480, fps: int = DEFAULT_FPS, serial: str | None = None,
                 depth_size: tuple[int, int] | None = None, warmup: int = WARMUP_FRAMESETS, undistort: bool = True,
                 timeout_ms: int = 5000):
        try:
            import pyrealsense2 as rs
        except ImportError:
            raise InputError(None, "--camera realsense needs pyrealsense2: pip install 'demo2robot[realsense]'") from None
        self._rs = rs
        self._started = False
        self.warmup, self.timeout_ms = int(warmup), int(timeout_ms)
        self.repeats = self.dropped = self.gaps = 0
        self.timestamp_domain = ""
        dev = self._select(rs, serial)
        info = self._info(dev)
        self.name, self.serial = info["name"], info["serial"]
        usb = info.get("usb_type", "")
        where = f"{self.name} (serial {self.serial}, USB {usb or 'unknown'})"
        sensors = list(dev.query_sensors())
        color_modes = _modes(sensors, rs, rs.stream.color, rs.format.rgb8)
        depth_modes = _modes(sensors, rs, rs.stream.depth, rs.format.z16)
        listing = (f"colour modes (rgb8): {format_modes(color_modes)}; depth modes (z16): {format_modes(depth_modes)}"
                   + ("; USB 2 offers fewer modes: a USB 3 port and cable give the full list" if usb.startswith("2") else ""))
        if (width, height, fps) not in color_modes:
            raise InputError(None, f"{where} has no {width}x{height} colour at {fps} fps; {listing}")
        depth = choose_depth_mode(self.name, depth_modes, fps, depth_size)
        if depth is None:
            want = f"{depth_size[0]}x{depth_size[1]} depth" if depth_size else "depth"
            raise InputError(None, f"{where} has no {want} at {fps} fps; {listing}")
        self._listing, self._where = listing, where
        cfg = rs.config()
        cfg.enable_device(self.serial)
        cfg.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
        cfg.enable_stream(rs.stream.depth, depth[0], depth[1], rs.format.z16, fps)
        self.pipeline = rs.pipeline()
        try:
            profile = self.pipeline.start(cfg)
        except RuntimeError as exc:
            raise InputError(None, f"{where} could not be started with {width}x{height} colour and "
                                   f"{depth[0]}x{depth[1]} depth at {fps} fps ({exc}); {listing}") from None
        self._started = True
        try:  # from here on a failure must not leave the pipeline running
            self._configure(rs, profile, info, (width, height), depth, fps, undistort)
        except BaseException:
            self.close(quiet=True)
            raise

    # -- set-up
    @staticmethod
    def _select(rs, serial):
        devices = list(rs.context().query_devices())
        if not devices:
            raise InputError(None, "no RealSense camera is connected (none enumerated by librealsense)")
        serials = [d.get_info(rs.camera_info.serial_number) for d in devices]
        if serial:
            if serial not in serials:
                raise InputError(None, f"no RealSense camera with serial {serial} (connected: {', '.join(serials)})")
            return devices[serials.index(serial)]
        if len(devices) > 1:
            log.info("%d RealSense cameras connected (%s): using %s; --serial picks one",
                     len(devices), ", ".join(serials), serials[0])
        return devices[0]

    def _info(self, dev) -> dict[str, str]:
        rs = self._rs
        keys = {"name": "name", "serial": "serial_number", "firmware_version": "firmware_version",
                "usb_type": "usb_type_descriptor", "product_line": "product_line", "product_id": "product_id"}
        out = {}
        for key, attr in keys.items():
            info = getattr(rs.camera_info, attr, None)
            if info is not None and dev.supports(info):
                try:
                    out[key] = str(dev.get_info(info))
                except RuntimeError:
                    pass
        out.setdefault("name", "RealSense")
        out.setdefault("serial", "")
        return out

    def _configure(self, rs, profile, info, color_size, depth_size, fps, undistort) -> None:
        dev = profile.get_device()
        self.depth_scale = float(dev.first_depth_sensor().get_depth_scale())  # metres per z16 unit
        self.align = rs.align(rs.stream.color)  # depth registered to colour
        aep = "unsupported"
        for s in dev.query_sensors():  # colour keeps its frame rate in low light
            if s.supports(rs.option.auto_exposure_priority):
                s.set_option(rs.option.auto_exposure_priority, 0)
                aep = "0"
        cprof = profile.get_stream(rs.stream.color).as_video_stream_profile()
        dprof = profile.get_stream(rs.stream.depth).as_video_stream_profile()
        i = cprof.get_intrinsics()
        K = np.array([[i.fx, 0, i.ppx], [0, i.fy, i.ppy], [0, 0, 1]], float)
        D = tuple(float(c) for c in i.coeffs)
        model = distortion_name(rs, i.model)
        self._maps = None
        if undistort and any(D):
            self._maps = _undistort_maps(K, D, model, (i.width, i.height))
        if self._maps is not None or not any(D):
            self.intrinsics = Intrinsics(i.width, i.height, K, (0.0,) * 5, "plumb_bob")
        else:
            self.intrinsics = Intrinsics(i.width, i.height, K, D, model)
        e = dprof.get_extrinsics_to(cprof)
        T = np.eye(4)
        T[:3, :3] = np.array(e.rotation, float).reshape(3, 3).T  # librealsense stores it column-major
        T[:3, 3] = e.translation
        di = dprof.get_intrinsics()
        self._meta = {
            "camera": "realsense", **{k: v for k, v in info.items() if k not in ("name", "serial")},
            "librealsense_version": str(getattr(rs, "__version__", "unknown")),
            "sensor_depth_scale": repr(self.depth_scale),
            "color_profile": f"{color_size[0]}x{color_size[1]} rgb8 @ {fps} fps",
            "depth_profile": f"{depth_size[0]}x{depth_size[1]} z16 @ {fps} fps (aligned to colour)",
            "depth_intrinsics": json.dumps({"width": di.width, "height": di.height, "fx": di.fx, "fy": di.fy,
                                            "ppx": di.ppx, "ppy": di.ppy, "model": _enum_name(di.model),
                                            "coeffs": [float(c) for c in di.coeffs]}),
            "depth_to_color_extrinsics": json.dumps(np.round(T, 9).tolist()),  # T_color_depth, row-major, metres
            "original_distortion_model": _enum_name(i.model),
            "original_distortion_mapped": model,
            "original_D": json.dumps(list(D)),
            "undistorted": "true" if self._maps is not None else ("not needed (D = 0)" if not any(D) else "false"),
            "auto_exposure_priority": aep,
            "warmup_framesets": str(self.warmup),
        }

    def metadata(self) -> dict[str, str]:
        """Device, streams and calibration for the recording's metadata record (after the first frame:
        the timestamp domain is a frame's)."""
        return {**self._meta, "timestamp_domain": self.timestamp_domain}

    # -- streaming
    def _wait(self):
        try:
            return self.pipeline.wait_for_frames(self.timeout_ms)
        except RuntimeError as exc:
            raise CaptureError(f"{self._where} delivered no frame within {self.timeout_ms / 1000:g} s ({exc}): "
                               "unplugged, or a USB bandwidth problem") from None

    def frames(self) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
        """(stamp_ns, colour rgb8, depth in millimetres uint16) until the caller stops iterating."""
        import cv2
        last = None
        for _ in range(self.warmup):
            fs = self._wait()
            c = fs.get_color_frame()
            if c:
                last = c.get_frame_number()
        while True:
            fs = self._wait()
            color = fs.get_color_frame()
            if not color or not fs.get_depth_frame():
                continue
            number = color.get_frame_number()
            if last is not None and number <= last:
                self.repeats += 1  # the slow stream's previous frame, repeated
                continue
            if last is not None and number > last + 1:
                missed = number - last - 1
                if self.gaps == 0:
                    log.warning("%d colour frames dropped before frame %d (the recorder fell behind the camera; "
                                "a lower --fps or --color-format rgb8 keeps up)", missed, number)
                self.gaps += 1
                self.dropped += missed
            last = number
            frames = self.align.process(fs)
            color, depth = frames.get_color_frame(), frames.get_depth_frame()
            if not self.timestamp_domain:
                self.timestamp_domain = _enum_name(color.get_frame_timestamp_domain())
            stamp = int(round(color.get_timestamp() * 1e6))  # milliseconds -> ns
            rgb = np.asanyarray(color.get_data())
            d = np.asanyarray(depth.get_data())
            if self._maps is not None:
                mx, my = self._maps
                rgb = cv2.remap(rgb, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
                d = cv2.remap(d, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT)
            mm = np.asarray(d, np.float64) * (self.depth_scale * 1000.0)
            yield stamp, np.array(rgb, np.uint8, copy=True), np.clip(np.round(mm), 0, 65535).astype(np.uint16)

    def close(self, quiet: bool = False) -> None:
        """Stop the pipeline once; a failure to stop (after an unplug) is logged, never raised, so that
        it cannot hide the error that ended the recording (`quiet`: one is already on its way)."""
        if not self._started:
            return
        self._started = False
        try:
            self.pipeline.stop()
        except RuntimeError as exc:
            (log.info if quiet else log.warning)("stopping the RealSense pipeline failed (%s)", exc)


class CaptureError(InputError):
    def __init__(self, problem: str):
        super().__init__(None, problem)


def _undistort_maps(K: np.ndarray, D: tuple[float, ...], model: str, size: tuple[int, int]):
    """cv2.remap maps from the distorted image to a pinhole image with the same K."""
    import cv2
    if model == "kannala_brandt":
        return cv2.fisheye.initUndistortRectifyMap(K, np.array(D[:4], float), np.eye(3), K, size, cv2.CV_32FC1)
    return cv2.initUndistortRectifyMap(K, np.array(D[:5], float), None, K, size, cv2.CV_32FC1)


def record_realsense(out, max_frames: int | None, fps: int, task: str, should_stop, progress=None,
                     width: int = 640, height: int = 480, serial: str | None = None, color_format: str = "jpeg",
                     arm_pose=None, camera=None, depth_size: tuple[int, int] | None = None,
                     warmup: int = WARMUP_FRAMESETS, undistort: bool = True) -> int:
    """`arm_pose`: a callable giving T_base_tool0 (the flange) of the arm in the views, written on
    /arm/tool_pose with each frame (hand-eye recordings); `camera`: a RealSenseCamera-like source."""
    from demo2robot import __version__
    from demo2robot.io.recording import RecordingMetadata, RecordingWriter
    cam = camera or RealSenseCamera(width, height, fps, serial, depth_size=depth_size, warmup=warmup,
                                    undistort=undistort)
    written = 0
    try:
        frames = cam.frames()
        item = None if should_stop() else next(frames, None)  # after the warm-up: the timestamp domain is known
        extra = cam.metadata() if hasattr(cam, "metadata") else {"sensor_depth_scale": repr(cam.depth_scale)}
        meta = RecordingMetadata(device=cam.name, serial=cam.serial, depth_scale=0.001, task=task,
                                 software_version=__version__, extra=extra)
        with RecordingWriter(out, meta, cam.intrinsics, color_format=color_format) as writer:
            while item is not None:
                if should_stop() or (max_frames is not None and written >= max_frames):
                    break
                stamp, color, depth_mm = item
                writer.write_frame(stamp, color, depth_mm)
                if arm_pose is not None:
                    writer.write_arm_pose(arm_pose(), stamp)
                written += 1
                if progress:
                    progress(written, max_frames)
                if max_frames is not None and written >= max_frames:
                    break
                try:
                    item = next(frames, None)
                except CaptureError as exc:
                    if written:
                        raise InputError(out, f"{exc.problem}; the file keeps the {written} frames before it") from None
                    raise
    except BaseException:
        _close(cam, quiet=True)
        raise
    _close(cam, quiet=False)
    if getattr(cam, "repeats", 0) or getattr(cam, "dropped", 0):
        log.info("%d repeated framesets skipped, %d colour frames dropped in %d gaps",
                 cam.repeats, cam.dropped, cam.gaps)
    return written


def _close(cam, quiet: bool) -> None:
    if isinstance(cam, RealSenseCamera):
        cam.close(quiet=quiet)
    else:
        cam.close()
