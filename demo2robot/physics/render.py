"""A picture strip of a physics run's key moments (each gripper action and the end), rendered offscreen
with MuJoCo's renderer (EGL on Linux: Mesa's libEGL renders without a display or a GPU)."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

log = logging.getLogger("demo2robot")
TILE = (360, 480)  # rows, columns
MAX_TILES = 6


def render_strip(model, data, history, objects_centre: np.ndarray, out: Path) -> Path | None:
    """One tile per snapshot (at most MAX_TILES, the last always kept), labelled; None if no GL."""
    import mujoco
    from PIL import Image, ImageDraw
    shots = history.snapshots
    if len(shots) > MAX_TILES:
        keep = np.unique(np.linspace(0, len(shots) - 1, MAX_TILES).round().astype(int))
        shots = [shots[k] for k in keep]
    if not shots:
        return None
    try:
        renderer = mujoco.Renderer(model, *TILE)
    except Exception as exc:  # no EGL/OSMesa library: the run stands, only its picture is missing
        log.warning("physics: no offscreen OpenGL (%s); no picture strip written (set MUJOCO_GL=egl or osmesa)",
                    str(exc).splitlines()[0])
        return None
    cam = mujoco.MjvCamera()
    cam.lookat[:] = objects_centre + np.array([0, 0, 0.08])
    cam.distance, cam.azimuth, cam.elevation = 0.9, 180.0, -40.0
    qpos = data.qpos.copy()
    tiles = []
    try:
        for t, label, q in shots:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, cam)
            img = Image.fromarray(renderer.render())
            ImageDraw.Draw(img).text((8, 8), f"t = {t:.1f} s  {label}", fill=(255, 255, 255))
            tiles.append(img)
    finally:
        renderer.close()
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)
    strip = Image.new("RGB", (TILE[1] * len(tiles), TILE[0]))
    for k, img in enumerate(tiles):
        strip.paste(img, (k * TILE[1], 0))
    out.parent.mkdir(parents=True, exist_ok=True)
    strip.save(out)
    return out
