"""Where an object comes to rest when let go on a table: the synthetic scenes lay their objects in the
pose the physics scene would leave them in, so a scan shows what a physics run then starts from (a
banana on its curve rolls onto its side; measured before this: 11 of 16 task objects turned 26-120
degrees within 1.5 s of release)."""

from __future__ import annotations

import numpy as np

from demo2robot.cache import cached_arrays, content_key

MAX_SECONDS = 4.0
STILL_SPEED = 1e-3  # m/s and rad/s: at rest below this
STILL_SECONDS = 0.2
SETTLE_VERSION = 1


def rest_transform(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """T (4x4) that takes the mesh (object frame, z up, lowest point at z = 0) to where it lies after
    falling from that pose onto a plane at z = 0 (cached by content)."""
    from demo2robot.physics import scene
    from demo2robot.physics.collision import COACD
    v, f = np.asarray(vertices, np.float64), np.asarray(faces, np.int64)
    # the rest pose depends on the contact model too
    key = content_key(v, f, version=SETTLE_VERSION, timestep=scene.TIMESTEP, solref=scene.CONTACT_SOLREF,
                      friction=(scene.OBJECT_FRICTION, scene.TABLE_FRICTION), noslip=scene.NOSLIP_ITERATIONS, **COACD)
    return cached_arrays("settle", key, lambda: {"T": _settle(v, f)})["T"]


def _settle(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    from demo2robot.physics.collision import convex_parts
    from demo2robot.physics.scene import PhysicsObject, build_scene
    from demo2robot.physics.world import World
    obj = PhysicsObject("object", "", v, f, np.eye(4))
    model, data, layout = build_scene({}, {}, [obj], 0.0, convex_parts)
    world = World(model, data, layout, [obj])
    dof = model.jnt_dofadr[model.joint("obj/object").id]
    still, period = 0, world.seconds(0.01)
    while world.t < MAX_SECONDS:
        world.step(period)
        speed = np.abs(data.qvel[dof:dof + 6]).max()
        still = still + 1 if speed < STILL_SPEED else 0
        if still * 0.01 >= STILL_SECONDS:
            break
    return world.object_pose("object")
