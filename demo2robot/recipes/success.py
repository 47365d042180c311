"""A recipe's `success:` block: what a physics run (`execute --sim physics`) must show for the task to
count as done. Each entry is one criterion, checked against the simulated state (physics/criteria.py).
Objects are the physics scene's: a synthetic recording's ground-truth names (banana, shoe, ...), or
object_K (scan order) for a real recording's scanned meshes; parts are the objects' semantic groups."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


class _Criterion(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)


class Lifted(_Criterion):
    """The object rose at least `by` m above where it started while an arm held it."""
    object: str
    by: float = Field(0.03, gt=0)
    arm: str | None = None  # None: any arm


class HeldBy(_Criterion):
    """`arm` kept the object between both pads through the named steps (of any arm): from its close
    onto the object, when that happens in those steps, to its opening, when that does."""
    arm: str
    object: str
    through: list[str] = Field(min_length=1)
    fraction: float = Field(0.98, gt=0, le=1, description="of the samples in those steps")


class Placed(_Criterion):
    """The object is within `tolerance` m of its start plus `offset` (world xy): at the end, resting and
    let go (`when: end`), or where the arm lets go of it (`when: release`: into a vase, onto a branch
    that the scene does not model)."""
    object: str
    offset: list[float] = Field(default_factory=lambda: [0.0, 0.0], min_length=2, max_length=2)
    tolerance: float = Field(0.03, gt=0)
    when: Literal["end", "release"] = "end"


class MovedPart(_Criterion):
    """A semantic part of the object was displaced at least `by` m from its start (during a step, or
    at any time of the run)."""
    object: str
    part: str
    by: float = Field(gt=0)
    during: str | None = None


class TouchedPart(_Criterion):
    """During the step, a held tool object's surface (`tool`) or else the arm's TCP came within
    `within` m of the part."""
    object: str
    part: str
    during: str
    tool: str | None = None
    arm: str | None = None
    within: float = Field(0.01, gt=0)

    @model_validator(mode="after")
    def _who(self):
        if (self.tool is None) == (self.arm is None):
            raise ValueError("give either tool (the held object that touches) or arm (its TCP touches)")
        return self


KINDS = {"lifted": Lifted, "held_by": HeldBy, "placed": Placed, "moved_part": MovedPart, "touched_part": TouchedPart}


class Criterion(_Criterion):
    lifted: Lifted | None = None
    held_by: HeldBy | None = None
    placed: Placed | None = None
    moved_part: MovedPart | None = None
    touched_part: TouchedPart | None = None

    @model_validator(mode="after")
    def _one(self):
        given = [k for k in KINDS if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"each success entry is exactly one of {', '.join(KINDS)} (got {', '.join(given) or 'none'})")
        return self

    @property
    def kind(self) -> str:
        return next(k for k in KINDS if getattr(self, k) is not None)

    @property
    def spec(self):
        return getattr(self, self.kind)

    def steps(self) -> list[str]:
        s = self.spec
        return list(getattr(s, "through", None) or []) + [x for x in [getattr(s, "during", None)] if x]

    def arms(self) -> list[str]:
        return [x for x in [getattr(self.spec, "arm", None)] if x]

    def describe(self) -> str:
        s = self.spec
        fields = ", ".join(f"{k} {v}" for k, v in s.model_dump(exclude_none=True).items() if k != "object")
        return f"{self.kind} {s.object} ({fields})"


class TearOption(_Criterion):
    """A part that tears off when pulled harder than `force` (a banana's peel end): physics cannot
    peel, so the scene welds the part on and lets it go past that force."""
    object: str
    parts: list[str] = Field(min_length=1)
    force: float = Field(5.0, gt=0, description="N")


class PhysicsOptions(_Criterion):
    tear: list[TearOption] = Field(default_factory=list)
