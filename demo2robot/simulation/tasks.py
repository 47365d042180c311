"""The paper's six robot tasks as simulated scenes (section 6.2 and the appendix "Task Description"):
which objects lie on the table in the human demo and in the robot's target scan, which semantic
group each contact keypoint is on, and what the hand does.

Demo and target objects differ as in the paper's table 2: other instances of the category, and for the
pen task another category for the object that is pointed at (a screwdriver in the demo, a pen as target).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class ObjectSpec:
    name: str  # unique in its scene
    category: str
    index: int  # generator instance
    extent: float  # metres along the longest side
    xy: tuple[float, float] = (0.0, 0.0)
    yaw_deg: float = 0.0
    rest: tuple[float, float, float] = (0.0, 0.0, 0.0)  # xyz Euler degrees from canonical (z up) to lying


@dataclass(frozen=True)
class Keypoint:
    name: str
    groups: dict[str, str]  # category -> semantic group this keypoint is on (one per category it appears on)


@dataclass(frozen=True)
class Step:
    """The hand touches `keypoint` on `object`, grasps, optionally moves the object, releases."""

    object: str
    keypoint: str
    move: tuple[float, float, float, float] | None = None  # dx, dy, dz (m), dyaw (deg), applied while held


@dataclass(frozen=True)
class TaskSpec:
    name: str
    demo_objects: tuple[ObjectSpec, ...]
    target_objects: tuple[ObjectSpec, ...]
    keypoints: tuple[Keypoint, ...]
    steps: tuple[Step, ...]
    distractors: tuple[tuple[float, float, float, float, float], ...] = field(default=())  # x, y, sx, sy, sz boxes

    def keypoint(self, name: str) -> Keypoint:
        return next(k for k in self.keypoints if k.name == name)


LYING = (0.0, 90.0, 0.0)  # canonical z-up stem -> lying along x
_CLUTTER = ((0.2, 0.16, 0.05, 0.05, 0.07), (-0.22, -0.14, 0.06, 0.04, 0.05))

TASKS: dict[str, TaskSpec] = {t.name: t for t in [
    TaskSpec("peel_banana",
             (ObjectSpec("banana", "banana", 0, 0.19, yaw_deg=10),),
             (ObjectSpec("banana", "banana", 3, 0.19, yaw_deg=-20),),
             (Keypoint("hold", {"banana": "band_1"}), Keypoint("peel_start", {"banana": "stem"})),
             (Step("banana", "hold", move=(0.04, -0.03, 0.0, 15.0)), Step("banana", "peel_start"))),
    TaskSpec("flower_arrangement",
             (ObjectSpec("flower", "flower", 0, 0.28, yaw_deg=20, rest=LYING),),
             (ObjectSpec("flower", "flower", 2, 0.28, yaw_deg=-30, rest=LYING),),
             (Keypoint("stem_grasp", {"flower": "stem_middle"}),),
             (Step("flower", "stem_grasp", move=(0.05, 0.05, 0.04, 0.0)),), distractors=_CLUTTER),
    TaskSpec("place_shoes",
             (ObjectSpec("shoe", "shoe", 0, 0.26, yaw_deg=30),),
             (ObjectSpec("shoe", "shoe", 2, 0.26, yaw_deg=-40),),
             (Keypoint("heel", {"shoe": "heel"}),),
             (Step("shoe", "heel", move=(-0.05, 0.04, 0.03, 20.0)),), distractors=_CLUTTER),
    TaskSpec("decorate_christmas_tree",
             (ObjectSpec("ornament", "ornament", 0, 0.08),),
             (ObjectSpec("ornament", "ornament", 1, 0.09, yaw_deg=40),),
             (Keypoint("loop", {"ornament": "loop"}),),
             (Step("ornament", "loop", move=(0.0, 0.04, 0.05, 0.0)),)),
    TaskSpec("pull_out_carrot",
             (ObjectSpec("kettle", "kettle", 0, 0.2, xy=(-0.1, 0.05), yaw_deg=90),
              ObjectSpec("carrot", "carrot", 0, 0.16, xy=(0.1, -0.04), yaw_deg=-15)),
             (ObjectSpec("kettle", "kettle", 2, 0.2, xy=(-0.1, 0.06), yaw_deg=60),
              ObjectSpec("carrot", "carrot", 4, 0.16, xy=(0.1, -0.05), yaw_deg=20)),
             (Keypoint("kettle_handle", {"kettle": "handle_upper"}), Keypoint("carrot_top", {"carrot": "leaves"})),
             (Step("kettle", "kettle_handle", move=(0.03, 0.0, 0.03, 0.0)), Step("carrot", "carrot_top")),
             distractors=_CLUTTER[:1]),
    TaskSpec("point_object_parts_with_pen",
             (ObjectSpec("pen", "pen", 0, 0.14, xy=(-0.06, -0.08), yaw_deg=5),
              ObjectSpec("pointed", "screwdriver", 0, 0.18, xy=(0.02, 0.07), yaw_deg=-10)),
             (ObjectSpec("pen", "pen", 1, 0.14, xy=(-0.05, -0.09), yaw_deg=-5),
              ObjectSpec("pointed", "pen", 3, 0.16, xy=(0.03, 0.07), yaw_deg=15)),
             (Keypoint("pen_grasp", {"pen": "grip"}),
              Keypoint("poke_back", {"screwdriver": "back_end", "pen": "back_end"}),
              Keypoint("poke_tip", {"screwdriver": "tip", "pen": "tip"})),
             (Step("pen", "pen_grasp"), Step("pointed", "poke_back"), Step("pointed", "poke_tip")),
             distractors=_CLUTTER[1:]),
]}

# Quick scenes for `demo2robot record --scene NAME`: one object, one contact.
SCENES: dict[str, TaskSpec] = {
    **TASKS,
    "banana": TaskSpec("banana", (ObjectSpec("banana", "banana", 0, 0.19),), (ObjectSpec("banana", "banana", 1, 0.19),),
                       (Keypoint("hold", {"banana": "band_2"}),), (Step("banana", "hold"),)),
}
