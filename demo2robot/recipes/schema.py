"""Task recipes (recipes/*.yaml): which recordings, which calibration, and per step which arm acts on
which demo contact, how it approaches, what it does with the gripper and where it moves afterwards.
Unknown keys are errors; paths are relative to the recipe file."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from demo2robot.features.config import FmapNorm
from demo2robot.matching.partial import Mode as PartialMode
from demo2robot.recipes.success import Criterion, PhysicsOptions


class Move(BaseModel):
    """A waypoint relative to the step's grasp (or poke) pose: an offset in metres, in the world frame
    (`frame: world`, e.g. lift along +z), along the grasp frame's axes (`frame: grasp`, z = approach),
    or `frame: away` from where an earlier step `away_from` took the object (x level and pointing from
    that step's keypoint to this one's, z up): a pull away from the hand that holds, whichever way the
    object lies."""
    model_config = ConfigDict(extra="forbid")
    offset: list[float] = Field(min_length=3, max_length=3)
    frame: Literal["world", "grasp", "away"] = "world"
    away_from: str | None = Field(None, description="frame: away: the earlier step whose keypoint the pull leaves")
    rotate_deg: float = Field(0.0, description="turn about the grasp's approach axis (a twist, for peeling)")

    @model_validator(mode="after")
    def _away(self):
        if (self.frame == "away") != (self.away_from is not None):
            raise ValueError("frame: away needs away_from (an earlier step's name), and away_from needs frame: away")
        return self


class Step(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str
    arm: str
    action: Literal["grasp", "poke"] = "grasp"  # poke: bring the held tool's tip to the keypoint
    contact: int = Field(ge=0, description="index of the demo contact (contacts.json order)")
    target_object: int | Literal["auto"] = "auto"  # index in the scan's objects; auto: the closest in length
    approach: list[float] | None = Field(None, min_length=3, max_length=3, description="preferred approach (world)")
    pregrasp: float = Field(0.08, ge=0.0, description="m before the grasp along the approach")
    gripper_after: Literal["close", "open", "keep"] = "close"
    moves: list[Move] = Field(default_factory=list, description="after the grasp, in order")
    release: bool = False  # open the gripper after the moves
    retreat: float = Field(0.0, ge=0.0, description="m back along the approach at the end")
    tool_length: float = Field(0.0, ge=0.0, description="poke with tool: length: m from the TCP to the tool's tip")
    # "length": the tip lies tool_length beyond the TCP along the approach (a tool held straight out of
    # the fingers, or on the flange); "held": the object this arm closed on is the tool and its tip
    # the point farthest from the TCP (a pen taken from the table lies across the fingers: its tip is
    # beside them, not below), turned so that it points along the approach
    tool: Literal["length", "held"] = Field("length", description="poke: where the tool's tip is (length | held)")

    @model_validator(mode="after")
    def _tool_model(self):
        if self.tool == "held" and self.tool_length:
            raise ValueError("tool_length is for tool: length; with tool: held the held object gives the tip")
        if self.tool == "held" and self.action != "poke":
            raise ValueError("tool: held is for action: poke")
        return self


class MatchOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")
    features: str = "auto"
    vertices: int = Field(2000, ge=200)
    # fast (geometry/remesh.py): the bundled pairs matched in 3-5 s instead of 7-32 s (4.2x), and it
    # kept as many keypoints (validation scenes: 45 vs 44 / 50), but on the task bench's test split
    # the trials succeeded less often (48 vs 54 / 60: grasps, plans, physics at moved keypoints), so
    # the paper's search stays the default (benchmarks/RESULTS.md, stop 36)
    remesh: Literal["fast", "paper"] = Field("paper", description="remeshing search: the paper's, or fast "
                                             "(decimate, then unchecked; 4x faster on fused scans)")
    # further feature sets to match with; each keypoint takes the map that keeps geodesic distances
    # around it best (matching/local_quality.py): the learned features fold some thin, nearly
    # symmetric shapes (a pen's grip onto its back end) that intrinsic HKS/WKS features get right
    alternatives: list[str] = Field(default_factory=lambda: ["geometric"])
    # Ren et al.'s orientation-preserving term (matching/fmap.py): tells left from right, which
    # intrinsic features cannot; assumes template and target have the same handedness (a left shoe
    # onto a right one maps its outer side onto the right one's inner side). Off by default: at 1e-5
    # (chosen on validation pairs) it lost 2 of 30 keypoints on the validation task scenes (RESULTS.md)
    orientation: float = Field(0.0, ge=0, description="weight of the orientation-preserving term (0: off)")
    # the features' scale in the functional map (FeatureConfig.fmap_norm; issue 15 item 2). column,
    # not match's auto (the paper's per-vertex scale for learned features): on the validation task
    # scenes auto kept 18 of 30 keypoints, column 26 (benchmarks/bench_keypoint_gate.py --fmap-norm)
    fmap_norm: FmapNorm = Field("column", description="features' scale for the solver: column (per channel), "
                                "vertex (the paper's) or auto (match's default: vertex for learned features alone)")
    partial: PartialMode = Field("off", description="partial functional maps for one-sided scans "
                                                  "(matching/partial.py; auto: from the meshes' open area)")
    transfer_radius: float = Field(0.01, ge=0, description="m: a keypoint moves as the medoid of this patch's image")
    # 0.9: a margin, so that a near tie (0.0324 vs 0.0323) keeps the primary map; chosen on validation
    # scenes (benchmarks/bench_keypoint_gate.py --seed 100: 26 / 30 keypoints vs 25 / 30 at 1.0)
    switch_ratio: float = Field(0.9, ge=0, description="an alternative map takes a keypoint when its local "
                                "distortion is below this times the primary map's, or when the primary is "
                                "unstable there (max_vote_spread) (1: the least distorted; 0: never switch)")
    # and only if it is the same global solution: HKS/WKS cannot break a shape's symmetries, and a
    # flipped map (a shoe's heel sent to its toe) is as undistorted as the right one. Measured: the
    # shoe's mirrored map agrees on 5 %, the other pairs' HKS/WKS maps on 26-100 % (benchmarks/RESULTS.md)
    min_agreement: float = Field(0.25, ge=0, le=1, description="fraction of the template an alternative's images "
                                 "must share with the primary map's (within 20 % of the target's size)")
    # a map whose ZoomOut sizes send the keypoint to places far apart cannot settle on one: on the
    # validation task scenes (benchmarks/bench_keypoint_gate.py --seed 100 --trials 10 --max-spread) the
    # learned map's shoe heel spread 0.23-0.31 of the shoe's diagonal, on its collar in 2 of 3 trials,
    # where HKS/WKS stayed on the heel; 91 -> 93 / 100 keypoints at any value from 0.075 to 0.2 (the
    # test scenes: 87 / 100 either way). Spreads are at most 1, so 1 or more turns the rule off, and so
    # does zoomout_sizes: [] (a single vote)
    max_vote_spread: float = Field(0.1, gt=0, description="a map is unstable at a keypoint when its ZoomOut "
                                   "sizes' transfers lie farther than this fraction of the target's bounding-box "
                                   "diagonal from their medoid; an unstable primary map yields the keypoint to a "
                                   "stable alternative (1 or more: off)")
    # where an alternative is a different global solution (the agreement gate shuts it out), distortion
    # cannot say which map is right; an intrinsic descriptor can where the keypoint sits at a place it
    # singles out: the learned map sent an ornament's loop to the equator, whose HKS + WKS ranks 7-55 % of
    # the ornament's area off the loop's, while HKS/WKS's map (turned about the axis against the learned
    # one, so the gate shut it out) landed on the loop, within 0.2-5 %.
    # Chosen on the validation task scenes (benchmarks/bench_keypoint_gate.py --seed 100 --trials 10
    # --descriptor-rank --descriptor-ratio): 93 -> 96 / 100 keypoints, 95 or more at every rank from 0.05
    # to 0.2 and ratio up to 1; fired on the ornament only (the test scenes, scored once: 87 -> 88 / 100,
    # a shoe's heel lost there)
    max_descriptor_rank: float = Field(0.1, ge=0, le=1, description="a stable alternative "
                                       "(descriptor_switch) takes the keypoint when its image's HKS + WKS descriptor is "
                                       "among this fraction of the target's area nearest the keypoint's own, and "
                                       "descriptor_ratio holds (0: off)")
    descriptor_ratio: float = Field(0.75, ge=0, description="an alternative that takes a keypoint by its "
                                    "descriptor rank needs a rank below this times the primary map's")
    # and the same test for alternatives the gate lets through, and its converse: on fresh validation
    # scenes (benchmarks/bench_keypoint_gate.py --seed 200 --trials 10 --descriptor-switch
    # --descriptor-veto) HKS/WKS's map, agreeing with the learned one, sent a pen's tip to the grip
    # (rank 0.18, its own 0.003) and, less distorted, a kettle's handle to its body (rank 0.86 against
    # the learned map's 0.009): 87 -> 89 / 100, in-sample (seed 100, replayed on its saved maps: 96 either
    # way; the veto loses shoes there below 5x, carrot's 92x is the top of its plateau); test 90 either way
    descriptor_switch: Literal["shut_out", "any"] = Field("any", description="which alternatives may take a "
                                                          "keypoint by descriptor rank: those min_agreement shuts "
                                                          "out, or any stable one")
    descriptor_veto: float = Field(20.0, ge=0, description="an alternative whose image's descriptor rank is "
                                   "more than this times the primary map's (and more than max_descriptor_rank) "
                                   "never takes a keypoint on its distortion or from an unstable primary (0: off)")
    # a single ZoomOut size's map flips some keypoints between neighbouring parts under 1e-12 m input
    # changes; the medoid of the transfers at several sizes does not (benchmarks/bench_keypoints.py)
    zoomout_sizes: list[Annotated[int, Field(ge=2, le=100)]] = Field(
        default_factory=lambda: [30, 40, 50, 65, 80],
        description="ZoomOut sizes whose keypoint transfers vote (their medoid); [] = the single map (and "
                    "no max_vote_spread check)")

    @field_validator("features", "alternatives")
    @classmethod
    def _known(cls, value):
        from demo2robot.features.config import FEATURE_KINDS
        for kind in [value] if isinstance(value, str) else value:
            unknown = [p for p in kind.split("+") if p not in FEATURE_KINDS]
            if unknown:
                raise ValueError(f"unknown feature kind {unknown[0]!r} (known: {', '.join(FEATURE_KINDS)}; 'a+b' joins two)")
        return value


class Recipe(BaseModel):
    model_config = ConfigDict(extra="forbid")
    task: str
    description: str = ""
    demo: Path
    target: Path
    calibration: Path
    match: MatchOptions = MatchOptions()
    steps: list[Step] = Field(min_length=1)
    # what a physics run must show (execute --sim physics, bench --suite tasks)
    success: list[Criterion] = Field(default_factory=list)
    physics: PhysicsOptions = PhysicsOptions()  # how the physics scene models what rigid bodies cannot
    source: Path | None = Field(None, exclude=True)  # the recipe file, set on load

    @model_validator(mode="after")
    def _steps_consistent(self):
        names = [s.name for s in self.steps]
        if len(set(names)) != len(names):
            raise ValueError("step names must be unique")
        arms = sorted({s.arm for s in self.steps})
        for k, c in enumerate(self.success):
            for step in c.steps():
                if step not in names:
                    raise ValueError(f"success[{k}] ({c.kind}): no step named {step!r} (steps: {', '.join(names)})")
            for arm in c.arms():
                if arm not in arms:
                    raise ValueError(f"success[{k}] ({c.kind}): arm {arm!r} runs no step (arms: {', '.join(arms)})")
        for k, s in enumerate(self.steps):
            for m, move in enumerate(s.moves):
                if move.away_from is not None and move.away_from not in names[:k]:
                    raise ValueError(f"step {s.name!r}: moves[{m}]: away_from {move.away_from!r} is not an earlier step "
                                     f"(earlier: {', '.join(names[:k]) or 'none'})")
        # a step that moves the gripper opens it first: what the arm still held would drop there, while
        # the planner (robot/obstacles.SceneState) goes on carrying it
        holding: dict[str, str] = {}
        for s in self.steps:
            if s.arm in holding and s.gripper_after != "keep":
                raise ValueError(f"step {s.name!r}: arm {s.arm!r} still holds what step {holding[s.arm]!r} closed on "
                                 f"(give that step release: true, or this one gripper_after: keep)")
            if s.release:
                holding.pop(s.arm, None)
            elif s.gripper_after == "close":
                holding[s.arm] = s.name
        return self

    def path(self, p: Path) -> Path:
        return p if p.is_absolute() or self.source is None else (self.source.parent / p).resolve()


def load_recipe(path: str | Path) -> Recipe:
    """The recipe and its input files checked (recipes/validate.py: with its calibration and demo too)."""
    from demo2robot.recipes.validate import read_recipe
    return read_recipe(path)
