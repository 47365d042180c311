"""A stand-in for `pyrealsense2`, written from librealsense's documentation and its Python bindings'
docstrings (pyrealsense2 2.59), not from what demo2robot expects. `module(*devices)` builds a module
object to put in `sys.modules["pyrealsense2"]`.

What it models:
- per product (D415, D435, D455, L515) the colour and depth modes the Intel datasheets and the
  librealsense issue tracker list, on USB 3 and on USB 2 (USB 2 offers fewer; D455 runs at 5 fps where
  the others run at 6; no D4xx mode runs at 10 fps, librealsense #10802; L515 depth only at 30 fps);
- `pipeline.start` raising RuntimeError "Couldn't resolve requests" for a mode the device does not offer,
  "No device connected" without a (matching) device, "start() cannot be called before stop()";
- `wait_for_frames` returning the latest frameset, in which the slow stream's last frame repeats when
  colour runs slower than depth (auto-exposure priority on in low light), frame numbers that jump
  over framesets the application did not fetch in time, "Frame didn't arrive within 5000" on a timeout,
  and an unplug after which `stop()` raises too;
- intrinsics with each product's distortion model and coefficients (D415/D435 colour inverse
  Brown-Conrady with zero coefficients, D455 inverse Brown-Conrady with non-zero ones, L515 colour
  Brown-Conrady), the depth-to-colour extrinsics, depth scale (L515: 0.25 mm units), the device's info
  (firmware, USB type descriptor, product line), global-time timestamps in milliseconds;
- `align(stream.color).process` resampling depth onto the colour image (nearest neighbour here; the
  real block reprojects through the extrinsics).
"""

from __future__ import annotations

import types
from dataclasses import dataclass, field

import numpy as np

__version__ = "2.55.1"


class _Enum:
    def __init__(self, kind: str, name: str, value: int):
        self.kind, self.name, self.value = kind, name, value

    def __repr__(self):
        return f"<{self.kind}.{self.name}: {self.value}>"

    def __str__(self):
        return f"{self.kind}.{self.name}"

    def __int__(self):
        return self.value


def _enum(kind: str, *names: str) -> types.SimpleNamespace:
    return types.SimpleNamespace(**{n: _Enum(kind, n, i) for i, n in enumerate(names)})


stream = _enum("stream", "any", "depth", "color", "infrared", "fisheye", "gyro", "accel")
format = _enum("format", "any", "z16", "disparity16", "xyz32f", "yuyv", "rgb8", "bgr8", "rgba8", "bgra8", "y8")
distortion = _enum("distortion", "none", "modified_brown_conrady", "inverse_brown_conrady", "ftheta",
                   "brown_conrady", "kannala_brandt4")
timestamp_domain = _enum("timestamp_domain", "hardware_clock", "system_time", "global_time")
camera_info = _enum("camera_info", "name", "serial_number", "firmware_version", "recommended_firmware_version",
                    "physical_port", "debug_op_code", "advanced_mode", "product_id", "camera_locked",
                    "usb_type_descriptor", "product_line", "asic_serial_number", "firmware_update_id")
option = _enum("option", "backlight_compensation", "brightness", "contrast", "exposure", "gain", "gamma",
               "enable_auto_exposure", "auto_exposure_priority", "global_time_enabled", "frames_queue_size",
               "visual_preset")

TIMEOUT = "Frame didn't arrive within {}"
UNPLUGGED_STOP = "xioctl(VIDIOC_STREAMOFF) failed, errno=19 Last Error: No such device"


# ------------------------------------------------------------------ per product

def _modes(table: dict[tuple[int, int], tuple[int, ...]]) -> list[tuple[int, int, int]]:
    return [(w, h, f) for (w, h), fps in table.items() for f in fps]


_D4_FPS, _D4_FAST = (6, 15, 30), (6, 15, 30, 60)
_D4_DEPTH = (6, 15, 30, 60, 90)
D415_D435_COLOR_USB3 = {(1920, 1080): _D4_FPS, (1280, 720): _D4_FPS, (960, 540): _D4_FAST, (848, 480): _D4_FAST,
                        (640, 480): _D4_FAST, (640, 360): _D4_FAST, (424, 240): _D4_FAST, (320, 240): (6, 30, 60),
                        (320, 180): (6, 30, 60)}
D415_DEPTH_USB3 = {(1280, 720): _D4_FPS, (848, 480): _D4_DEPTH, (640, 480): _D4_DEPTH, (640, 360): _D4_DEPTH,
                   (480, 270): _D4_DEPTH, (424, 240): _D4_DEPTH}
D435_DEPTH_USB3 = {**D415_DEPTH_USB3, (256, 144): (90,)}
# USB 2 (datasheet's USB 2.0 table, abbreviated): 1280x720 only at 6 fps, 640x480 up to 30
D4_COLOR_USB2 = {(1280, 720): (6,), (960, 540): (6, 15), (848, 480): (6, 15), (640, 480): (6, 15, 30),
                 (424, 240): (6, 15, 30, 60), (320, 240): (6, 30, 60), (320, 180): (6, 30, 60)}
D4_DEPTH_USB2 = {(1280, 720): (6,), (640, 480): (6, 15, 30), (480, 270): (6, 15, 30, 60), (424, 240): (6, 15, 30, 60)}
_D455_FPS, _D455_FAST, _D455_ALL = (5, 15, 30), (5, 15, 30, 60), (5, 15, 30, 60, 90)
D455_COLOR_USB3 = {(1280, 800): _D455_FPS, (1280, 720): _D455_FPS, (848, 480): _D455_FAST, (640, 480): _D455_FAST,
                   (640, 360): _D455_ALL, (480, 270): _D455_ALL, (424, 240): _D455_ALL}
D455_DEPTH_USB3 = {(1280, 720): _D455_FPS, (848, 480): _D455_ALL, (640, 480): _D455_ALL, (640, 360): _D455_ALL,
                   (480, 270): _D455_ALL, (424, 240): _D455_ALL}
D455_COLOR_USB2 = {(1280, 720): (5,), (640, 480): (5, 15), (424, 240): (5, 15, 30)}
D455_DEPTH_USB2 = {(1280, 720): (5,), (640, 480): (5, 15), (480, 270): (5, 15, 30), (424, 240): (5, 15, 30)}
# L515: depth, infrared, confidence fixed at 30 fps; RGB up to 60 (640x360/640x480 from firmware 1.5.8.1)
L515_COLOR_USB3 = {(1920, 1080): (6, 15, 30), (1280, 720): (6, 15, 30, 60), (960, 540): (6, 15, 30, 60),
                   (640, 480): (6, 15, 30, 60), (640, 360): (6, 15, 30, 60)}
L515_DEPTH_USB3 = {(1024, 768): (30,), (640, 480): (30,), (320, 240): (30,)}
L515_COLOR_USB2 = {(640, 480): (6, 15, 30)}
L515_DEPTH_USB2 = {(320, 240): (30,)}


@dataclass
class Product:
    name: str
    product_line: str
    product_id: str
    firmware: str
    depth_scale: float  # metres per z16 unit
    depth_sensor_name: str
    color_usb3: dict
    depth_usb3: dict
    color_usb2: dict
    depth_usb2: dict
    color_hfov_fx: float  # fx / width of the colour stream
    color_distortion: str
    color_coeffs: tuple
    depth_to_color_t: tuple  # metres


PRODUCTS = {
    "D415": Product("Intel RealSense D415", "D400", "0AD3", "05.16.00.01", 0.001, "Stereo Module",
                    D415_D435_COLOR_USB3, D415_DEPTH_USB3, D4_COLOR_USB2, D4_DEPTH_USB2, 0.94,
                    "inverse_brown_conrady", (0.0,) * 5, (0.0148, 0.0001, 0.0003)),
    "D435": Product("Intel RealSense D435", "D400", "0B07", "05.16.00.01", 0.001, "Stereo Module",
                    D415_D435_COLOR_USB3, D435_DEPTH_USB3, D4_COLOR_USB2, D4_DEPTH_USB2, 0.96,
                    "inverse_brown_conrady", (0.0,) * 5, (0.0150, 0.0002, -0.0001)),
    "D455": Product("Intel RealSense D455", "D400", "0B5C", "05.16.00.01", 0.001, "Stereo Module",
                    D455_COLOR_USB3, D455_DEPTH_USB3, D455_COLOR_USB2, D455_DEPTH_USB2, 0.60,
                    "inverse_brown_conrady", (-0.0565, 0.0682, 0.000366, 0.000693, -0.0218), (-0.0590, 0.0001, 0.0004)),
    "L515": Product("Intel RealSense L515", "L500", "0B64", "01.05.08.01", 0.00025, "L500 Depth Sensor",
                    L515_COLOR_USB3, L515_DEPTH_USB3, L515_COLOR_USB2, L515_DEPTH_USB2, 0.71,
                    "brown_conrady", (0.163, -0.493, -0.0008, 0.0003, 0.433), (-0.0003, 0.0140, -0.0046)),
}


# ------------------------------------------------------------------ profiles, intrinsics, frames

class intrinsics:
    def __init__(self):
        self.width = self.height = 0
        self.ppx = self.ppy = self.fx = self.fy = 0.0
        self.model = distortion.none
        self.coeffs = [0.0] * 5


class extrinsics:
    def __init__(self, rotation, translation):
        self.rotation, self.translation = list(rotation), list(translation)  # rotation column-major


class stream_profile:
    def __init__(self, device, kind, fmt, w, h, fps):
        self._device, self._stream, self._format, self._w, self._h, self._fps = device, kind, fmt, w, h, fps

    def stream_type(self):
        return self._stream

    def format(self):
        return self._format

    def fps(self):
        return self._fps

    def stream_index(self):
        return 0

    def stream_name(self):
        return "Color" if self._stream is stream.color else "Depth"

    def width(self):
        return self._w

    def height(self):
        return self._h

    def is_video_stream_profile(self):
        return True

    def as_video_stream_profile(self):
        return self

    def get_intrinsics(self):
        i = intrinsics()
        i.width, i.height = self._w, self._h
        p = self._device.product
        if self._stream is stream.color:
            i.fx, i.fy = p.color_hfov_fx * self._w, p.color_hfov_fx * self._w * 1.001
            i.ppx, i.ppy = self._w / 2 + 1.7, self._h / 2 - 0.9
            i.model = self._device.color_distortion[0]
            i.coeffs = list(self._device.color_coeffs_for())
        else:
            i.fx = i.fy = 0.64 * self._w
            i.ppx, i.ppy = self._w / 2 - 0.4, self._h / 2 + 0.3
            i.model = distortion.brown_conrady  # D4xx depth: Brown-Conrady with zero coefficients
            i.coeffs = [0.0] * 5
        return i

    def get_extrinsics_to(self, to):
        if to._stream is self._stream:
            return extrinsics([1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0])
        t = np.array(self._device.product.depth_to_color_t)
        a = 0.002  # a small rotation about y, column-major below
        R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        if self._stream is stream.color:  # colour -> depth: the inverse
            R, t = R.T, -R.T @ t
        return extrinsics(R.T.ravel().tolist(), t.tolist())

    def __repr__(self):
        return f"<pyrealsense2.video_stream_profile: {self.stream_name()}(0) {self._w}x{self._h} @ {self._fps}fps {self._format.name.upper()}>"


class frame:
    def __init__(self, profile=None, number=0, stamp_ms=0.0, data=None, domain=None):
        self._profile, self._number, self._stamp, self._data = profile, number, stamp_ms, data
        self._domain = domain or timestamp_domain.global_time

    def __bool__(self):
        return self._profile is not None

    def get_frame_number(self):
        return self._number

    def get_timestamp(self):
        return self._stamp

    def get_frame_timestamp_domain(self):
        return self._domain

    def get_data(self):
        return self._data

    def get_profile(self):
        return self._profile

    def is_frameset(self):
        return False


class composite_frame(frame):
    def __init__(self, color, depth):
        super().__init__(depth._profile, depth._number, depth._stamp, None, depth._domain)
        self._color, self._depth = color, depth

    def get_color_frame(self):
        return self._color

    def get_depth_frame(self):
        return self._depth

    def size(self):
        return int(bool(self._color)) + int(bool(self._depth))

    def is_frameset(self):
        return True


class align:
    def __init__(self, align_to):
        if align_to is not stream.color:
            raise NotImplementedError("the fake aligns to colour only")

    def process(self, frames):
        c, d = frames.get_color_frame(), frames.get_depth_frame()
        if not c or not d:
            return frames
        h, w = c.get_data().shape[:2]
        src = d.get_data()
        rows = np.arange(h) * src.shape[0] // h
        cols = np.arange(w) * src.shape[1] // w
        aligned = frame(d._profile, d._number, d._stamp, src[rows][:, cols].copy(), d._domain)
        return composite_frame(c, aligned)


# ------------------------------------------------------------------ sensors, devices

class sensor:
    def __init__(self, device, name, kind, options):
        self._device, self._name, self._kind = device, name, kind
        self.options = dict(options)  # option -> value
        self.set_log: list = []

    def get_info(self, info):
        if info is camera_info.name:
            return self._name
        return self._device.get_info(info)

    def supports(self, what):
        return what in self.options if isinstance(what, _Enum) and what.kind == "option" else True

    def get_option(self, opt):
        if opt not in self.options:
            raise RuntimeError(f"object doesn't support option #{opt.value}")
        return self.options[opt]

    def set_option(self, opt, value):
        if opt not in self.options:
            raise RuntimeError(f"object doesn't support option #{opt.value}")
        self.options[opt] = float(value)
        self.set_log.append((opt, float(value)))

    def get_stream_profiles(self):
        return self._device._profiles(self._kind)

    @property
    def profiles(self):
        return self.get_stream_profiles()

    def is_depth_sensor(self):
        return self._kind is stream.depth

    def is_color_sensor(self):
        return self._kind is stream.color

    def as_depth_sensor(self):
        return self

    def get_depth_scale(self):
        return self._device.product.depth_scale


@dataclass
class Script:
    """What the camera does while streaming, per frameset index k (0 = the first after start)."""
    slow_color_every: int = 1  # with auto_exposure_priority on: a new colour frame every n framesets
    color_stalls: set = field(default_factory=set)  # k where colour does not advance whatever the settings
    drops: dict = field(default_factory=dict)  # k -> framesets the device produced and the host missed before k
    timeout_at: int | None = None  # k whose wait_for_frames times out
    unplug_at: int | None = None  # k at which the cable comes out: wait times out, stop() fails
    on_frameset: object = None  # callable(k), a test hook (e.g. sends SIGINT)


class device:
    def __init__(self, product: str = "D435", serial: str = "012345678901", usb: str = "3.2",
                 script: Script | None = None, color_distortion=None):
        self.product = PRODUCTS[product]
        self.serial, self.usb = serial, usb
        self.script = script or Script()
        model = color_distortion[0] if color_distortion else self.product.color_distortion
        coeffs = color_distortion[1] if color_distortion else self.product.color_coeffs
        self.color_distortion = (getattr(distortion, model), tuple(coeffs))
        ae = {option.enable_auto_exposure: 1.0, option.global_time_enabled: 1.0, option.frames_queue_size: 16.0}
        self._sensors = [sensor(self, self.product.depth_sensor_name, stream.depth, ae),
                         sensor(self, "RGB Camera", stream.color, {**ae, option.auto_exposure_priority: 1.0})]
        self.connected = True
        self.streaming = False

    def color_coeffs_for(self):
        return self.color_distortion[1]

    @property
    def usb3(self):
        return not self.usb.startswith("2")

    def _table(self, kind):
        p = self.product
        if kind is stream.color:
            return p.color_usb3 if self.usb3 else p.color_usb2
        return p.depth_usb3 if self.usb3 else p.depth_usb2

    def _profiles(self, kind):
        fmts = (format.rgb8, format.bgr8, format.yuyv) if kind is stream.color else (format.z16,)
        return [stream_profile(self, kind, f, w, h, fps) for (w, h, fps) in _modes(self._table(kind)) for f in fmts]

    def get_info(self, info):
        values = {camera_info.name: self.product.name, camera_info.serial_number: self.serial,
                  camera_info.firmware_version: self.product.firmware,
                  camera_info.recommended_firmware_version: self.product.firmware,
                  camera_info.product_id: self.product.product_id, camera_info.product_line: self.product.product_line,
                  camera_info.usb_type_descriptor: self.usb, camera_info.camera_locked: "YES",
                  camera_info.physical_port: f"/sys/devices/usb2/2-1/{self.serial}"}
        if info not in values:
            raise RuntimeError(f"Selected camera info is not supported for this camera! ({info})")
        return values[info]

    def supports(self, info):
        try:
            self.get_info(info)
            return True
        except RuntimeError:
            return False

    def query_sensors(self):
        return list(self._sensors)

    @property
    def sensors(self):
        return self.query_sensors()

    def first_depth_sensor(self):
        return self._sensors[0]

    def first_color_sensor(self):
        return self._sensors[1]

    def is_connected(self):
        return self.connected


class device_list(list):
    def size(self):
        return len(self)

    def front(self):
        return self[0]


# ------------------------------------------------------------------ pipeline

class config:
    def __init__(self):
        self._serial = None
        self._streams = {}

    def enable_device(self, serial):
        self._serial = serial

    def enable_stream(self, kind, *args):
        if len(args) == 4:
            w, h, fmt, fps = args
        elif len(args) == 5:
            _, w, h, fmt, fps = args
        else:
            raise TypeError("the fake takes enable_stream(stream, [index,] width, height, format, framerate)")
        self._streams[kind] = (w, h, fmt, fps)

    def disable_all_streams(self):
        self._streams.clear()


class pipeline_profile:
    def __init__(self, dev, streams):
        self._device, self._streams = dev, streams

    def get_device(self):
        return self._device

    def get_stream(self, kind, index=-1):
        if kind not in self._streams:
            raise RuntimeError("Profile does not contain the requested stream")
        return self._streams[kind]

    def get_streams(self):
        return list(self._streams.values())


class _Stream:
    """Framesets of one started device: depth every tick, colour every tick or slower."""

    def __init__(self, dev, profiles):
        self.dev, self.profiles = dev, profiles
        self.k = 0  # framesets returned
        self.tick = 0  # device frame counter (depth)
        self.color_number = 0
        self.color_frame = None
        self.t0_ms = 1.7e12  # global time: host-synchronised milliseconds since the epoch

    def next(self, timeout_ms):
        s, k = self.dev.script, self.k
        if s.on_frameset is not None:
            s.on_frameset(k)
        if s.unplug_at is not None and k >= s.unplug_at:
            self.dev.connected = False
        if not self.dev.connected or (s.timeout_at is not None and k == s.timeout_at):
            if s.timeout_at == k:
                s.timeout_at = None
            raise RuntimeError(TIMEOUT.format(timeout_ms))
        self.tick += 1 + s.drops.get(k, 0)
        cp, dp = self.profiles[stream.color], self.profiles[stream.depth]
        period = 1000.0 / dp.fps()
        priority = self.dev._sensors[1].options.get(option.auto_exposure_priority, 0.0) >= 0.5
        slow = priority and s.slow_color_every > 1 and (self.tick - 1) % s.slow_color_every != 0
        if self.color_frame is None or not (slow or k in s.color_stalls):
            # the colour sensor's own counter: +1 per colour frame, and over the ones the host missed
            self.color_number += 1 + s.drops.get(k, 0)
            self.color_frame = frame(cp, self.color_number, self.t0_ms + self.tick * period + 0.8,
                                     _color_image(cp.width(), cp.height(), self.color_number))
        depth = frame(dp, self.tick, self.t0_ms + self.tick * period,
                      _depth_image(dp.width(), dp.height(), self.tick, self.dev.product.depth_scale))
        self.k += 1
        return composite_frame(self.color_frame, depth)


def _color_image(w, h, number):
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.stack([(xx + 7 * number) % 256, (yy * 2) % 256, np.full_like(xx, (13 * number) % 256)], -1)
    return img.astype(np.uint8)


def _depth_image(w, h, number, scale):
    yy, xx = np.mgrid[0:h, 0:w]
    metres = 0.8 + 0.0002 * xx + 0.0001 * yy + 0.001 * (number % 5)
    d = np.round(metres / scale).astype(np.uint16)
    d[: max(1, h // 20)] = 0  # a band of holes
    return d


class pipeline:
    def __init__(self, ctx=None):
        self._ctx = ctx or _CONTEXT[0]
        self._stream = None
        self.stopped = 0

    def start(self, cfg=None):
        if self._stream is not None:
            raise RuntimeError("start() cannot be called before stop()")
        cfg = cfg or config()
        candidates = [d for d in self._ctx.devices if d.connected and (cfg._serial is None or d.serial == cfg._serial)]
        if not candidates:
            raise RuntimeError("No device connected")
        for dev in candidates:
            chosen = {}
            for kind, (w, h, fmt, fps) in cfg._streams.items():
                match = [p for p in dev._profiles(kind) if (not w or p.width() == w) and (not h or p.height() == h)
                         and (fmt is format.any or p.format() is fmt) and (not fps or p.fps() == fps)]
                if not match:
                    break
                chosen[kind] = match[0]
            else:
                if dev.streaming:
                    raise RuntimeError("xioctl(VIDIOC_S_FMT) failed, errno=16 Last Error: Device or resource busy")
                dev.streaming = True
                self._stream = _Stream(dev, chosen)
                self._ctx.started.append(self)
                return pipeline_profile(dev, chosen)
        raise RuntimeError("Couldn't resolve requests")

    def wait_for_frames(self, timeout_ms: int = 5000):
        if self._stream is None:
            raise RuntimeError("wait_for_frames cannot be called before start()")
        return self._stream.next(timeout_ms)

    def try_wait_for_frames(self, timeout_ms: int = 5000):
        try:
            return True, self.wait_for_frames(timeout_ms)
        except RuntimeError:
            return False, frame()

    def stop(self):
        if self._stream is None:
            raise RuntimeError("stop() cannot be called before start()")
        dev = self._stream.dev
        self._stream = None
        dev.streaming = False
        self.stopped += 1
        if not dev.connected:
            raise RuntimeError(UNPLUGGED_STOP)

    @property
    def running(self):
        return self._stream is not None


class context:
    def __init__(self, devices=()):
        self.devices = device_list(devices)
        self.started: list[pipeline] = []

    def query_devices(self):
        return device_list(d for d in self.devices if d.connected)


_CONTEXT = [context()]


def module(*devices: device) -> types.ModuleType:
    """A `pyrealsense2` module whose context holds these devices (in enumeration order). The devices,
    and every pipeline started (`mod.CONTEXT.started`), stay inspectable after the run."""
    ctx = context(devices)
    mod = types.ModuleType("pyrealsense2")
    names = ("stream", "format", "distortion", "timestamp_domain", "camera_info", "option", "intrinsics",
             "extrinsics", "stream_profile", "frame", "composite_frame", "align", "sensor", "device", "device_list",
             "config", "pipeline_profile", "__version__")
    for n in names:
        setattr(mod, n, globals()[n])
    mod.video_stream_profile = stream_profile
    mod.video_frame = mod.depth_frame = frame
    mod.depth_sensor = mod.color_sensor = sensor
    mod.context = lambda: ctx
    mod.pipeline = lambda ctx_=None: pipeline(ctx_ or ctx)
    mod.CONTEXT = ctx
    return mod
