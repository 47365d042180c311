"""Categories for the paper's robot tasks (section 6.2, appendix "Task Description"): flowers, ornaments,
kettles, pens, screwdrivers, pliers and rackets. Same conventions as `categories.py` (canonical frame,
long axis along x or z, groups from part coordinates). They are not in the default correspondence
benchmark (its figures stay comparable across sessions); `dataset synth --categories` builds them.
"""

from __future__ import annotations

import numpy as np

from demo2robot.datasets.synthetic.categories import CATEGORIES, Category, Model, _bands, _jitter, _mix, _noise, _paint
from demo2robot.datasets.synthetic.sdf import Box, ImplicitShape, Tube, arc, constant, segment


def flower(rng):
    """A stem with two leaves and a bloom of petals around a centre disc (the stem is what a hand grasps)."""
    H = rng.uniform(1.0, 1.3)
    bend = rng.uniform(0.0, 0.06)
    stem = Tube("stem", arc(H, bend, n=10, direction=2, plane=(0, 2)), constant(rng.uniform(0.035, 0.045)),
                ref=np.array([1.0, 0.0, 0.0]))
    top = stem.axis[-1]
    n_petals = int(rng.integers(5, 8))
    petal_len, petal_r = rng.uniform(0.18, 0.25), rng.uniform(0.05, 0.07)
    petals = []
    for k in range(n_petals):
        a = 2 * np.pi * k / n_petals + rng.uniform(-0.1, 0.1)
        d = np.array([np.cos(a), np.sin(a), rng.uniform(0.2, 0.5)])
        petals.append(Tube(f"petal_{k}", segment(top, top + petal_len * d / np.linalg.norm(d)),
                           lambda t, th, r=petal_r: r * np.sin(np.pi * np.clip(0.25 + 0.6 * t, 0, 1)) ** 0.6))
    centre = Tube("centre", segment(top - [0, 0, 0.02], top + [0, 0, 0.06]), constant(rng.uniform(0.07, 0.09)))
    leaf_z = rng.uniform(0.35, 0.55) * H
    la = rng.uniform(0, 2 * np.pi)
    leaf_dir = np.array([np.cos(la), np.sin(la), 0.6])
    leaf_start = stem.axis[np.argmin(np.abs(stem.axis[:, 2] - leaf_z))]
    leaf = Tube("leaf", segment(leaf_start, leaf_start + 0.3 * leaf_dir / np.linalg.norm(leaf_dir)),
                lambda t, th: 0.05 * np.sin(np.pi * np.clip(0.1 + 0.8 * t, 0, 1)) ** 0.7)
    shape = ImplicitShape([stem, leaf, centre, *petals], blend=0.015)
    petal_col = _jitter(rng, [(0.9, 0.2, 0.3), (0.95, 0.85, 0.2), (0.6, 0.3, 0.8), (0.95, 0.95, 0.95)][int(rng.integers(4))])

    def groups(c):
        # stem_bottom, stem_middle, stem_top, leaf, centre, petals
        return np.select([c.part == 0, c.part == 1, c.part == 2], [_bands(c.t, [0.35, 0.75]), 3, 4], 5)

    def colors(c):
        col = _paint(len(c.t), (0.25, 0.55, 0.2))
        col[c.part == 1] = (0.2, 0.6, 0.25)
        col[c.part == 2] = (0.95, 0.75, 0.1)
        col[c.part >= 3] = petal_col
        return col

    return Model(shape, groups, colors)


def ornament(rng):
    """A bauble: a body (sphere, or an egg or a teardrop) on a flat base, a cap, and the hanging loop on top."""
    kind = int(rng.integers(3))
    R = rng.uniform(0.4, 0.5)
    H = 2 * R * [1.0, 1.25, 1.4][kind]
    power = [0.5, 0.6, 0.8][kind]

    def profile(t, th):
        base = R * np.sin(np.pi * np.clip(t, 0, 1)) ** power
        return base * (1 + 0.25 * (1 - t)) if kind == 2 else base  # teardrop: wider at the bottom

    body = Tube("body", segment([0, 0, 0], [0, 0, H], 14), profile, ref=np.array([1.0, 0.0, 0.0]))
    cap = Tube("cap", segment([0, 0, H - 0.06], [0, 0, H + 0.1]), constant(rng.uniform(0.1, 0.13)))
    s = np.linspace(0, np.pi, 9)
    loop_r = rng.uniform(0.08, 0.11)
    loop = Tube("loop", np.stack([loop_r * np.cos(s), np.zeros_like(s), H + 0.15 + loop_r * np.sin(s)], 1), constant(0.03))
    # a bauble rests on its side when let go (tilt 103-119 degrees) and its loop lies at the table
    # where no gripper takes it: a flat base, as on the ornaments kept standing for hanging
    base_cut = Box("base", np.array([0.0, 0.0, -2.0 + 0.1 * H]), np.array([4.0, 4.0, 2.0]), rounding=0.0, subtract=True)
    shape = ImplicitShape([body, cap, loop, base_cut], blend=0.012)
    base = _jitter(rng, [(0.8, 0.1, 0.1), (0.1, 0.5, 0.2), (0.2, 0.3, 0.8), (0.85, 0.7, 0.2)][int(rng.integers(4))])
    stripe = _jitter(rng, (0.95, 0.95, 0.9), 0.05)
    phase = rng.uniform(0, 6, 3)

    def groups(c):
        # bottom, lower, equator, upper, cap, loop
        return np.select([c.part == 0, c.part == 1, c.part == 3], [_bands(c.t, [0.15, 0.4, 0.65]), 4, 0], 5)

    def colors(c):
        col = _paint(len(c.t), base)
        band = (c.part == 0) & (np.abs(c.t - 0.5) < 0.06)
        col[band] = stripe
        col = _mix(col, np.array([1.0, 1.0, 1.0]), 0.5 * (_noise(c.points, 30, phase) > 0.8) * (c.part == 0))
        col[(c.part == 1) | (c.part == 2)] = (0.75, 0.72, 0.6)  # cap and loop; the cut base keeps the body colour
        return col

    return Model(shape, groups, colors)


def kettle(rng):
    """A revolved body with a lid knob, a spout to one side and a handle arching over the other."""
    R, H = rng.uniform(0.4, 0.5), rng.uniform(0.6, 0.8)
    body = Tube("body", segment([0, 0, 0], [0, 0, H], 10),
                lambda t, th: R * (0.75 + 0.25 * np.sin(np.pi * np.clip(0.2 + 0.7 * t, 0, 1)))
                * np.sin(np.pi * np.clip(0.5 * t + 0.5, 0.5, 1.0)) ** 0.25,  # widest at the bottom, domed top
                ref=np.array([1.0, 0.0, 0.0]))
    knob = Tube("knob", segment([0, 0, H - 0.02], [0, 0, H + 0.1]), constant(0.06))
    spout = Tube("spout", segment([0.6 * R, 0, 0.35 * H], [R + rng.uniform(0.25, 0.35), 0, H * rng.uniform(0.8, 1.0)], 4),
                 lambda t, th: 0.09 - 0.04 * t)
    s = np.linspace(0, 1, 9)
    reach = rng.uniform(0.25, 0.35)
    handle = Tube("handle", np.stack([-(0.7 * R + reach * np.sin(np.pi * s)), np.zeros_like(s), 0.2 * H + 0.7 * H * s], 1),
                  constant(rng.uniform(0.045, 0.055)))
    # a tube ends in a round cap: cut flat at z = 0, or the kettle rolls onto its side when set down
    # (8 of 12 instances lay at 80-87 degrees before the cut)
    base_cut = Box("base", np.array([0.0, 0.0, -2.0]), np.array([4.0, 4.0, 2.0]), rounding=0.0, subtract=True)
    shape = ImplicitShape([body, knob, spout, handle, base_cut], blend=0.03)
    base = _jitter(rng, [(0.8, 0.8, 0.82), (0.85, 0.25, 0.2), (0.2, 0.45, 0.7)][int(rng.integers(3))])

    def groups(c):
        # bottom, body, lid, knob, spout, handle_upper, handle_lower
        z = c.points[:, 2]
        body_g = np.select([z < 0.1 * H, z < 0.85 * H], [0, 1], 2)
        handle_g = np.where(c.t > 0.5, 5, 6)
        return np.select([c.part == 0, c.part == 1, c.part == 2, c.part == 4], [body_g, 3, 4, 0], handle_g)

    def colors(c):
        col = _paint(len(c.t), base)
        col[(c.part == 0) & (c.points[:, 2] > 0.85 * H)] = base * 0.7
        col[c.part == 1] = (0.1, 0.1, 0.1)
        col[c.part == 3] = (0.12, 0.12, 0.12)
        return col

    return Model(shape, groups, colors)


def _stick(rng, name, length, radius_fn):
    return Tube(name, segment([0, 0, 0], [length, 0, 0], 8), radius_fn, ref=np.array([0.0, 0.0, 1.0]))


def pen(rng):
    """A ballpoint pen along +x: cone tip, rubber grip, barrel, a clip on top and the back end."""
    L, R = rng.uniform(1.0, 1.2), rng.uniform(0.055, 0.07)
    tip_len = rng.uniform(0.08, 0.12)
    barrel = _stick(rng, "barrel", L, lambda t, th: R * np.clip(t * L / tip_len, 0.25, 1.0) * np.clip((1 - t) * L / 0.03, 0.6, 1.0))
    clip_x = L * rng.uniform(0.72, 0.8)
    clip = Tube("clip", segment([clip_x, 0, R + 0.01], [L - 0.03, 0, R + 0.01], 2), constant(0.022))
    shape = ImplicitShape([barrel, clip], blend=0.012)
    body = _jitter(rng, [(0.1, 0.2, 0.7), (0.9, 0.9, 0.92), (0.1, 0.1, 0.1), (0.8, 0.1, 0.1)][int(rng.integers(4))])
    grip_col = _jitter(rng, (0.2, 0.2, 0.22), 0.05)

    def groups(c):
        # tip, grip, barrel, back_end, clip
        return np.where(c.part == 1, 4, _bands(c.t, [tip_len / L, 0.35, 0.9]))

    def colors(c):
        col = _paint(len(c.t), body)
        col[(c.part == 0) & (c.t < tip_len / L)] = (0.75, 0.75, 0.72)
        col[(c.part == 0) & (c.t >= tip_len / L) & (c.t < 0.35)] = grip_col
        col[c.part == 1] = (0.8, 0.8, 0.8)
        return col

    return Model(shape, groups, colors)


def screwdriver(rng):
    """A screwdriver along +x: the blade tip, a steel shaft, a ribbed handle and its back end."""
    Ls, Lh = rng.uniform(0.45, 0.6), rng.uniform(0.4, 0.5)
    Rh = rng.uniform(0.1, 0.13)
    shaft = _stick(rng, "shaft", Ls + 0.05, lambda t, th: 0.035 * (1 - 0.45 * (t < 0.08)))
    handle = Tube("handle", segment([Ls, 0, 0], [Ls + Lh, 0, 0], 8),
                  lambda t, th: Rh * (0.8 + 0.2 * np.sin(np.pi * np.clip(t, 0, 1)) ** 0.5) * (1 + 0.06 * np.cos(6 * th)),
                  ref=np.array([0.0, 0.0, 1.0]))
    shape = ImplicitShape([shaft, handle], blend=0.02)
    grip = _jitter(rng, [(0.9, 0.7, 0.1), (0.8, 0.15, 0.1), (0.15, 0.35, 0.8)][int(rng.integers(3))])

    def groups(c):
        # tip, shaft, handle_front, handle_back, back_end
        shaft_g = np.where(c.t < 0.1, 0, 1)
        handle_g = _bands(c.t, [0.45, 0.9]) + 2
        return np.where(c.part == 0, shaft_g, handle_g)

    def colors(c):
        col = _paint(len(c.t), (0.7, 0.72, 0.75))
        col[c.part == 1] = grip
        col[(c.part == 1) & (c.t > 0.9)] = grip * 0.5
        return col

    return Model(shape, groups, colors)


def pliers(rng):
    """Two crossing arms: jaws in front of the pivot, handles behind it, rubber-covered grips."""
    Lj, Lh = rng.uniform(0.3, 0.4), rng.uniform(0.65, 0.8)
    spread = rng.uniform(0.12, 0.2)
    parts = []
    for side in (1, -1):
        jaw_tip = np.array([Lj, side * 0.02, 0.0])
        handle_end = np.array([-Lh, side * spread, 0.0])
        parts.append(Tube(f"jaw_{'left' if side > 0 else 'right'}", segment([0, 0, 0], jaw_tip, 4),
                          lambda t, th: 0.06 * (1 - 0.55 * t)))
        parts.append(Tube(f"handle_{'left' if side > 0 else 'right'}", segment([0, 0, 0], handle_end, 6),
                          lambda t, th: 0.05 + 0.015 * np.clip((t - 0.25) * 3, 0, 1)))
    pivot = Tube("pivot", segment([0, 0, -0.05], [0, 0, 0.05]), constant(0.08))
    shape = ImplicitShape([*parts, pivot], blend=0.02)
    grip = _jitter(rng, [(0.85, 0.15, 0.1), (0.1, 0.3, 0.8), (0.95, 0.7, 0.1)][int(rng.integers(3))])

    def groups(c):
        # jaw_tips, jaw_base, pivot, handle_left, handle_right, handle_ends
        is_jaw = (c.part == 0) | (c.part == 2)
        jaw_g = np.where(c.t > 0.55, 0, 1)
        handle_g = np.where(c.t > 0.8, 5, np.where(c.part == 1, 3, 4))
        return np.select([c.part == 4, is_jaw], [2, jaw_g], handle_g)

    def colors(c):
        col = _paint(len(c.t), (0.55, 0.57, 0.6))
        handles = (c.part == 1) | (c.part == 3)
        col[handles & (c.t > 0.25)] = grip
        return col

    return Model(shape, groups, colors)


def racket(rng):
    """An oval frame ring on a throat and a handle along +x; the ring makes genus 1."""
    a, b = rng.uniform(0.32, 0.4), rng.uniform(0.25, 0.3)
    Lh = rng.uniform(0.5, 0.6)
    s = np.linspace(0, 2 * np.pi, 25)
    cx = Lh + 0.15 + a
    ring = Tube("frame", np.stack([cx + a * np.cos(s + np.pi), b * np.sin(s + np.pi), np.zeros_like(s)], 1),
                constant(0.035), ref=np.array([0.0, 0.0, 1.0]))
    handle = Tube("handle", segment([0, 0, 0], [Lh, 0, 0], 4), lambda t, th: 0.065 * (1 + 0.1 * (1 - t)),
                  ref=np.array([0.0, 0.0, 1.0]))
    throat = Tube("throat", segment([Lh - 0.02, 0, 0], [Lh + 0.17, 0, 0], 2), constant(0.04))
    shape = ImplicitShape([ring, handle, throat], blend=0.03)
    frame_col = _jitter(rng, [(0.1, 0.1, 0.1), (0.9, 0.9, 0.9), (0.1, 0.4, 0.8), (0.85, 0.1, 0.1)][int(rng.integers(4))])
    grip = _jitter(rng, (0.25, 0.25, 0.25), 0.05)

    def groups(c):
        # butt, grip, throat, frame_near, frame_side, frame_top
        x = c.points[:, 0]
        frame_g = np.where(x > cx + 0.45 * a, 5, np.where(x < cx - 0.45 * a, 3, 4))
        return np.select([c.part == 1, c.part == 2], [np.where(c.t < 0.1, 0, 1), 2], frame_g)

    def colors(c):
        col = _paint(len(c.t), frame_col)
        col[c.part == 1] = grip
        col[(c.part == 1) & (c.t < 0.1)] = (0.8, 0.8, 0.8)
        return col

    return Model(shape, groups, colors)


TASK_CATEGORIES: dict[str, Category] = {c.name: c for c in [
    Category("flower", "plant", ("stem_bottom", "stem_middle", "stem_top", "leaf", "centre", "petals"), flower),
    Category("ornament", "decoration", ("bottom", "lower", "equator", "upper", "cap", "loop"), ornament),
    Category("kettle", "daily", ("bottom", "body", "lid", "knob", "spout", "handle_upper", "handle_lower"), kettle),
    Category("pen", "tool", ("tip", "grip", "barrel", "back_end", "clip"), pen),
    Category("screwdriver", "tool", ("tip", "shaft", "handle_front", "handle_back", "back_end"), screwdriver),
    Category("pliers", "tool", ("jaw_tips", "jaw_base", "pivot", "handle_left", "handle_right", "handle_ends"), pliers),
    Category("racket", "tool", ("butt", "grip", "throat", "frame_near", "frame_side", "frame_top"), racket),
]}

# Every category the generator can build: the benchmark's (CATEGORIES) and the task objects.
ALL_CATEGORIES: dict[str, Category] = {**CATEGORIES, **TASK_CATEGORIES}
