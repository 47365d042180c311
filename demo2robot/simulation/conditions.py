"""Recording conditions that real hand-object recordings have and the studio-lit default simulation lacks
(issue 13: DexYCB, a RealSense on a tripod, dim cool light, a black cloth table, hands and arms coming in
from the image edge): light, skin tone, prints on objects, a wrinkled cloth table, a fixed camera, and a
forearm. `Conditions()` is today's rendering exactly; `PRESETS` names combinations; `record_condition`
writes a small recording of one preset (tests, perception development).

Ground truth stays true under every option: the fingertip touches the same contact point at the same
frames, object and camera poses are the rendered ones. With `SimConfig(gt_hand_mask=True)` each frame
also gets a `/ground_truth/hand_mask` image (see record.py, HAND_MASK_TOPIC).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

# light: white balance (per channel) x exposure (global), applied to the linear colour before sensor noise
COOL = (0.80, 1.0, 1.0)  # a cool (blue-green) cast: a grey reads rg = (0.29, 0.36), like DexYCB's cloth
WARM = (1.0, 0.92, 0.75)

# hand and arm albedos, light to dark; "medium" is hand.SKIN (the default hand, before its per-seed variation)
SKIN_TONES: dict[str, tuple[float, float, float]] = {
    "light": (0.90, 0.76, 0.68),  # under COOL: rg = (0.333, 0.352), in the real sample's range
    "medium": (0.87, 0.64, 0.52),
    "tan": (0.74, 0.52, 0.38),
    "brown": (0.55, 0.37, 0.27),
    "dark": (0.36, 0.24, 0.18),
}

TABLE_COLOURS: dict[str, tuple[float, float, float] | None] = {
    "stone": None,  # the default grey-blue stone laminate (rgbd.table_texture)
    "black": (0.11, 0.11, 0.12),  # a black cloth
    "white": (0.85, 0.85, 0.83),
}

PRINT_WHITE = (0.95, 0.95, 0.93)


@dataclass(frozen=True)
class Conditions:
    """How the scene looks and moves; every default reproduces the default simulation byte for byte."""

    # -- light
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)  # per-channel gains (R, G, B), e.g. COOL
    exposure: float = 1.0  # global gain (dim light: 0.5-0.7)
    color_noise: float = 2.0  # colour sensor noise sigma, 8-bit levels (dim light: 4-6)
    # -- hand and arm
    skin: str | tuple[float, float, float] | None = None  # a SKIN_TONES name or an RGB albedo; None: hand.SKIN
    #    varied per seed (the default). A named or given tone is used as is.
    forearm: bool = False  # a forearm capsule from the wrist out of the image
    forearm_length: float = 0.6  # m from the wrist
    forearm_elevation: float = 25.0  # degrees the forearm rises from the wrist
    sleeve: tuple[float, float, float] | None = None  # sleeve colour: bare skin for `sleeve_from` m, then sleeve
    sleeve_from: float = 0.09
    reach: str = "far"  # "far": the hand comes from beyond the object; "near": from the camera's side (the
    #    arm passes between the camera and the object, over it)
    edge_entry: bool = False  # the hand (and arm) start outside the image and reach in, and leave again
    entry_frames: int = 10  # frames from outside the image to the touch (and from the release back out)
    # -- prints on objects: patches of another colour on the objects' textures
    prints: tuple[str, ...] = ()  # of "skin" (the hand's own albedo: an orange print) and "white" (packaging)
    print_radius: float = 0.25  # patch radius as a fraction of the object's longest side
    # -- table
    table_color: str = "stone"  # TABLE_COLOURS: "stone" (default), "black" (cloth), "white"
    table_folds: float = 0.0  # m: a cloth with a smooth random height field within +-table_folds and a
    #    few sharp folds (0: the flat table, 2 triangles)
    table_grid: float = 0.006  # m: the cloth's mesh spacing
    # -- camera
    fixed_camera: bool = False  # one static viewpoint (a tripod) for the whole recording: no orbit, no /tf
    camera_distance: float = 0.8  # m from the objects' centre (fixed camera)
    camera_elevation: float = 45.0  # degrees above the table (fixed camera)
    camera_azimuth: float | None = None  # degrees; None: facing the first contact (as the orbit's demo view)

    def gains(self) -> np.ndarray | None:
        """The per-channel colour gains, or None when the light is the default one (no multiplication)."""
        if tuple(self.white_balance) == (1.0, 1.0, 1.0) and self.exposure == 1.0:
            return None
        return np.asarray(self.white_balance, float) * float(self.exposure)

    def skin_albedo(self) -> np.ndarray | None:
        if self.skin is None:
            return None
        if isinstance(self.skin, str):
            if self.skin not in SKIN_TONES:
                raise KeyError(f"unknown skin tone {self.skin!r}; known: {', '.join(SKIN_TONES)}")
            return np.asarray(SKIN_TONES[self.skin], float)
        return np.asarray(self.skin, float)

    def table_albedo(self) -> np.ndarray | None:
        if self.table_color not in TABLE_COLOURS:
            raise KeyError(f"unknown table colour {self.table_color!r}; known: {', '.join(TABLE_COLOURS)}")
        c = TABLE_COLOURS[self.table_color]
        return None if c is None else np.asarray(c, float)

    @property
    def flat_table(self) -> bool:
        return self.table_folds <= 0 and self.table_color == "stone"


DEFAULT = Conditions()
DIM_COOL = Conditions(white_balance=COOL, exposure=0.6, color_noise=5.0, skin="light")

PRESETS: dict[str, Conditions] = {
    "default": DEFAULT,
    # light: a cool cast, 0.6 exposure, 2.5x the sensor noise; the light skin tone reads rg = (0.33, 0.35)
    "dim_cool": DIM_COOL,
    "dark_skin": Conditions(skin="dark"),
    # an orange print in the hand's own colour, and a white label, on each object
    "skin_print": Conditions(prints=("skin",)),
    "white_print": Conditions(prints=("white",)),
    # a cloth over the table, wrinkled within +-2 cm with sharp folds (the objects press it flat under them)
    "cloth_folds": Conditions(table_folds=0.02),
    "black_cloth": Conditions(table_color="black", table_folds=0.02),
    # a tripod at 0.8 m, 45 degrees down, for the whole demo (the hand-free frames first), no /tf
    "fixed_camera": Conditions(fixed_camera=True),
    "edge_entry": Conditions(edge_entry=True),
    "forearm": Conditions(forearm=True, fixed_camera=True),  # (from the orbit's 0.4 m the arm is out of view)
    # the arm comes from the camera's side and passes over the object, a dark sleeve beyond the wrist
    "arm_across": Conditions(forearm=True, reach="near", sleeve=(0.12, 0.14, 0.22), fixed_camera=True),
    # everything DexYCB showed at once
    "real_like": replace(DIM_COOL, fixed_camera=True, camera_distance=0.9, camera_elevation=55.0,
                         table_folds=0.02, table_color="black", forearm=True, edge_entry=True),
}


def record_condition(out: str | Path, name: str | Conditions, scene: str = "banana", seed: int = 0,
                     role: str = "demo", scan_frames: int = 20, width: int = 320, height: int = 240,
                     hand_mask: bool = True, color_format: str = "jpeg", **overrides) -> int:
    """Write a small recording of preset `name` (or given Conditions): `scan_frames` scan (or, with a fixed
    camera, hand-free) frames and then the demo, with the hand mask ground truth. Keyword `overrides`
    replace fields of the preset's Conditions. Returns the number of frames written."""
    from demo2robot.simulation.record import SIM_FOCAL, SIM_WIDTH, SimConfig, record_sim
    cond = name if isinstance(name, Conditions) else PRESETS[name]
    if overrides:
        cond = replace(cond, **overrides)
    config = SimConfig(scene=scene, role=role, seed=seed, scan_frames=scan_frames, width=width, height=height,
                       focal=SIM_FOCAL * width / SIM_WIDTH, color_format=color_format, conditions=cond,
                       gt_hand_mask=hand_mask)
    return record_sim(out, config)
