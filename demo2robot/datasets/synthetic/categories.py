"""The synthetic categories: parts, per-instance variation, semantic groups and colours.

Each category builds an ImplicitShape from a seeded generator and says, from the parametric
coordinates (part, t along it, theta around it, canonical position), which semantic group a
surface point is in and what colour it has. Group order is the category's group identity.
Conventions: canonical frame z up, x forward (animals, shoes, chairs face +x), +y is left.
Mirror-symmetric but distinguishable parts (left/right legs) are separate groups;
rotationally symmetric bands are one group (the paper's section 3.1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from demo2robot.datasets.synthetic.sdf import Box, ImplicitShape, PartCoords, Tube, arc, constant, dome, segment, superellipse


@dataclass
class Model:
    shape: ImplicitShape
    groups: Callable[[PartCoords], np.ndarray]
    colors: Callable[[PartCoords], np.ndarray]


@dataclass(frozen=True)
class Category:
    name: str
    family: str
    group_names: tuple[str, ...]
    build: Callable[[np.random.Generator], Model]
    held_out: bool = False


# ---------------------------------------------------------------- helpers

def _noise(points: np.ndarray, freq: float, rng_phase: np.ndarray) -> np.ndarray:
    """Smooth pseudo-noise in [-1, 1]: a product of sines with instance phases."""
    p = points * freq
    return np.sin(p[:, 0] + rng_phase[0]) * np.sin(p[:, 1] + rng_phase[1]) * np.sin(p[:, 2] + rng_phase[2])


def _bands(t: np.ndarray, edges) -> np.ndarray:
    return np.searchsorted(np.asarray(edges), t, side="right")


def _jitter(rng, base, amount=0.08) -> np.ndarray:
    return np.clip(np.asarray(base, float) + rng.uniform(-amount, amount, 3), 0, 1)


def _by_part(coords: PartCoords, names: list[str]) -> np.ndarray:
    return np.asarray(names, dtype=object)[coords.part]


def _mix(a, b, w) -> np.ndarray:
    """Per-point blend of colours a and b ((N, 3) or (3,)) by weights w (N,) in [0, 1]."""
    w = np.clip(w, 0, 1)[:, None]
    return np.asarray(a) * (1 - w) + np.asarray(b) * w


def _paint(n: int, rgb) -> np.ndarray:
    return np.tile(np.asarray(rgb, float), (n, 1))


# ---------------------------------------------------------------- fruit and vegetables

def _elongated(rng, length, bend, radius, profile_power, ridges=0, ridge_amp=0.0, taper=0.0):
    def r(t, th):
        base = radius * dome(profile_power)(t) * (1 - taper * t)
        return base * (1 + ridge_amp * np.cos(ridges * th)) if ridges else base
    return Tube("body", arc(length, bend, n=14), r, ref=np.array([0.0, 0.0, 1.0]))


def banana(rng):
    L = rng.uniform(0.9, 1.2)
    body = _elongated(rng, L, rng.uniform(0.12, 0.22), rng.uniform(0.1, 0.14), 0.45, ridges=5, ridge_amp=0.05)
    end = body.axis[-1]
    tang = (body.axis[-1] - body.axis[-2]) / np.linalg.norm(body.axis[-1] - body.axis[-2])
    stem = Tube("stem", segment(end - 0.02 * tang, end + rng.uniform(0.08, 0.14) * tang + [0, 0, 0.02]), constant(0.025))
    shape = ImplicitShape([body, stem], blend=0.02)
    base = _jitter(rng, (0.95, 0.82, 0.2))
    phase = rng.uniform(0, 6, 3)

    groups = _bands_and_stem([0.07, 0.3, 0.5, 0.7, 0.93])

    def colors(c):
        col = _paint(len(c.t), base)
        spots = (_noise(c.points, 25, phase) > 0.55).astype(float)
        col = _mix(col, np.array([0.4, 0.25, 0.1]), 0.7 * spots)
        col = _mix(col, np.array([0.15, 0.1, 0.05]), np.clip((0.06 - c.t) / 0.04, 0, 1))  # dark tip
        col[c.part == 1] = (0.45, 0.5, 0.2)
        return col

    return Model(shape, groups, colors)


def _revolved(rng, height, profile, lobes=0, lobe_amp=0.0, name="body"):
    def r(t, th):
        base = profile(t)
        return base * (1 + lobe_amp * np.cos(lobes * th)) if lobes else base
    return Tube(name, segment([0, 0, 0], [0, 0, height], 12), r, ref=np.array([1.0, 0.0, 0.0]))


def _stem_on_top(top_z, length, radius=0.02, tilt=0.0):
    return Tube("stem", segment([0, 0, top_z - 0.05], [tilt, 0, top_z + length]), constant(radius))


def _bands_and_stem(edges, stem_group: int | None = None):
    """Bands along the body (part 0) at `edges`; every other part (stem, leaves) is one more group."""
    stem = len(edges) + 1 if stem_group is None else stem_group

    def groups(c):
        return np.where(c.part >= 1, stem, _bands(c.t, edges))
    return groups


def apple(rng):
    R, H = rng.uniform(0.4, 0.5), rng.uniform(0.75, 0.95)
    squash = rng.uniform(0.85, 1.1)
    body = _revolved(rng, H, lambda t: R * squash * np.sin(np.pi * np.clip(t, 0, 1)) ** 0.55 * (1 - 0.15 * np.exp(-((t - 0.95) / 0.06) ** 2)))
    shape = ImplicitShape([body, _stem_on_top(H, rng.uniform(0.12, 0.2), tilt=rng.uniform(-0.05, 0.05))], blend=0.03)
    red = rng.uniform() < 0.6
    base = _jitter(rng, (0.8, 0.12, 0.1) if red else (0.5, 0.75, 0.2))
    phase = rng.uniform(0, 6, 3)

    def colors(c):
        col = _paint(len(c.t), base)
        col = _mix(col, np.array([0.95, 0.85, 0.3]), 0.35 * (0.5 + 0.5 * np.sin(30 * c.theta + phase[0])) * (1 - c.t))
        col[c.part == 1] = (0.35, 0.22, 0.1)
        return col

    return Model(shape, _bands_and_stem([0.12, 0.4, 0.65, 0.88]), colors)


def pear(rng):
    R1, R2, H = rng.uniform(0.38, 0.46), rng.uniform(0.18, 0.25), rng.uniform(1.0, 1.25)
    rng.uniform(0.55, 0.65)  # an unused draw, kept so that generator v2's pears stay the same

    def profile(t):
        lower = R1 * np.sin(np.pi * np.clip(t / 0.75, 0, 1)) ** 0.55
        upper = R2 * np.sin(np.pi * np.clip((t - 0.35) / 0.65, 0, 1)) ** 0.6
        return np.maximum(lower, upper)

    body = _revolved(rng, H, profile)
    body.axis[:, 0] += np.linspace(0, rng.uniform(-0.08, 0.08), len(body.axis)) ** 2  # lean
    shape = ImplicitShape([body, _stem_on_top(H, rng.uniform(0.1, 0.16), tilt=rng.uniform(-0.06, 0.06))], blend=0.03)
    base = _jitter(rng, (0.7, 0.75, 0.25))
    phase = rng.uniform(0, 6, 3)

    def colors(c):
        col = _paint(len(c.t), base)
        col = _mix(col, np.array([0.75, 0.45, 0.2]), 0.5 * (_noise(c.points, 18, phase) > 0.3))
        col[c.part == 1] = (0.35, 0.22, 0.1)
        return col

    return Model(shape, _bands_and_stem([0.1, 0.35, 0.55, 0.8]), colors)


def bell_pepper(rng):
    R, H = rng.uniform(0.38, 0.46), rng.uniform(0.7, 0.95)
    lobes = int(rng.choice([3, 4]))
    body = _revolved(rng, H, lambda t: R * np.sin(np.pi * np.clip(0.08 + 0.9 * t, 0, 1)) ** 0.35, lobes=lobes, lobe_amp=rng.uniform(0.08, 0.14))
    shape = ImplicitShape([body, _stem_on_top(H, rng.uniform(0.12, 0.2), radius=0.035)], blend=0.04)
    base = _jitter(rng, [(0.85, 0.1, 0.08), (0.95, 0.75, 0.1), (0.2, 0.6, 0.15)][int(rng.integers(3))])

    def colors(c):
        col = _paint(len(c.t), base)
        col *= (0.85 + 0.15 * np.cos(lobes * c.theta))[:, None]
        col[c.part == 1] = (0.25, 0.5, 0.15)
        return np.clip(col, 0, 1)

    return Model(shape, _bands_and_stem([0.1, 0.35, 0.6, 0.85]), colors)


def carrot(rng):
    L, R = rng.uniform(1.0, 1.3), rng.uniform(0.1, 0.14)
    body = Tube("body", arc(L, rng.uniform(-0.06, 0.06), n=10),
                lambda t, th: R * (0.15 + 0.85 * t) * np.sin(np.pi * np.clip(0.5 + 0.5 * t, 0, 0.97)) ** 0.3
                * (1 + 0.03 * np.sin(40 * t)))
    top = body.axis[-1]
    leaves = [Tube(f"leaf{i}", segment(top - [0.03, 0, 0], top + [rng.uniform(0.25, 0.4), *(rng.uniform(-0.15, 0.15, 2))]), constant(0.02))
              for i in range(int(rng.integers(2, 4)))]
    shape = ImplicitShape([body, *leaves], blend=0.025)
    base = _jitter(rng, (0.95, 0.5, 0.1))

    groups = _bands_and_stem([0.1, 0.35, 0.6, 0.85])  # leaves: the last group

    def colors(c):
        col = _paint(len(c.t), base)
        col *= (0.9 + 0.1 * np.sin(60 * c.t))[:, None]  # rings
        col[c.part >= 1] = (0.2, 0.6, 0.15)  # green top
        return np.clip(col, 0, 1)

    return Model(shape, groups, colors)


def eggplant(rng):
    L, R = rng.uniform(0.9, 1.2), rng.uniform(0.2, 0.27)
    body = Tube("body", arc(L, rng.uniform(0.04, 0.12), n=12),
                lambda t, th: R * np.sin(np.pi * np.clip(t, 0, 1)) ** 0.5 * (1.1 - 0.55 * t))
    top = body.axis[-1]
    tang = (body.axis[-1] - body.axis[-2]) / np.linalg.norm(body.axis[-1] - body.axis[-2])
    calyx = Tube("calyx", segment(top - 0.12 * tang, top + 0.02 * tang), lambda t, th: np.full_like(t, 0.11) * (1 + 0.25 * np.cos(5 * th)))
    stem = Tube("stem", segment(top, top + rng.uniform(0.1, 0.16) * tang), constant(0.03))
    shape = ImplicitShape([body, calyx, stem], blend=0.02)
    base = _jitter(rng, (0.28, 0.08, 0.3), 0.05)

    def groups(c):
        g = _bands(c.t, [0.12, 0.4, 0.7])
        return np.select([c.part == 1, c.part == 2], [4, 5], g)

    def colors(c):
        col = _paint(len(c.t), base)
        col = _mix(col, np.array([0.55, 0.35, 0.6]), 0.3 * (c.points[:, 2] > np.median(c.points[:, 2])))
        col[c.part >= 1] = (0.3, 0.5, 0.2)
        return col

    return Model(shape, groups, colors)


def cucumber(rng):
    L, R = rng.uniform(1.1, 1.4), rng.uniform(0.12, 0.16)
    body = Tube("body", arc(L, rng.uniform(-0.08, 0.08), n=12), lambda t, th: R * np.sin(np.pi * np.clip(t, 0, 1)) ** 0.2)
    end = body.axis[-1]
    stem = Tube("stem", segment(end - [0.02, 0, 0], end + [rng.uniform(0.05, 0.09), 0, 0.01]), constant(0.025))
    shape = ImplicitShape([body, stem], blend=0.02)
    base = _jitter(rng, (0.15, 0.45, 0.12), 0.05)
    phase = rng.uniform(0, 6, 3)

    groups = _bands_and_stem([0.1, 0.32, 0.55, 0.78, 0.92], stem_group=5)  # the stem is part of the stem end

    def colors(c):
        col = _paint(len(c.t), base)
        col = _mix(col, np.array([0.5, 0.7, 0.3]), 0.5 * (np.sin(10 * c.theta + phase[0]) > 0.6))  # stripes
        col = _mix(col, np.array([0.8, 0.8, 0.4]), np.clip((0.05 - c.t) / 0.05, 0, 1))  # pale blossom end
        return col

    return Model(shape, groups, colors)


def mushroom(rng):
    Hs, Rs = rng.uniform(0.5, 0.8), rng.uniform(0.08, 0.13)
    Rc, Hc = rng.uniform(0.35, 0.5), rng.uniform(0.18, 0.3)
    stem = Tube("stem", segment([0, 0, 0], [0, 0, Hs], 4), lambda t, th: Rs * (1 + 0.2 * (1 - t)))
    # radius 0 at the cap's lower end and a quick rise: a shallow cone of gills, not a ball under the cap
    cap = Tube("cap", segment([0, 0, Hs - 0.02], [0, 0, Hs + Hc], 8),
               lambda t, th: Rc * np.minimum(1.0, t / 0.15) * np.sqrt(np.clip(1 - t**2, 0, 1)) ** 0.8 + 0.01)
    shape = ImplicitShape([stem, cap], blend=0.03)
    cap_col = _jitter(rng, [(0.6, 0.35, 0.2), (0.85, 0.1, 0.1), (0.9, 0.85, 0.75)][int(rng.integers(3))])
    phase = rng.uniform(0, 6, 3)

    def groups(c):
        stem_g = _bands(c.t, [0.33, 0.66])
        r = np.linalg.norm(c.points[:, :2], axis=1)
        cap_g = np.where(c.t < 0.16, 3, np.where(r > 0.75 * Rc, 4, 5))  # underside, rim, top
        return np.where(c.part == 0, stem_g, cap_g)

    def colors(c):
        col = _paint(len(c.t), (0.92, 0.88, 0.8))
        cap = c.part == 1
        col[cap] = cap_col
        spots = (_noise(c.points, 22, phase) > 0.6) & cap & (c.t > 0.3)
        col[spots] = (0.97, 0.97, 0.95)
        col[cap & (c.t < 0.16)] = (0.75, 0.65, 0.55)  # gills
        return col

    return Model(shape, groups, colors)


# ---------------------------------------------------------------- daily objects

def mug(rng):
    R, H = rng.uniform(0.3, 0.4), rng.uniform(0.7, 1.0)
    wall = rng.uniform(0.05, 0.07)
    body = Tube("body", segment([0, 0, 0], [0, 0, H], 2), constant(R), ref=np.array([1.0, 0.0, 0.0]))
    cavity = Tube("cavity", segment([0, 0, rng.uniform(0.08, 0.12) + R], [0, 0, H + R]), constant(R - wall), subtract=True)
    hz0, hz1 = H * rng.uniform(0.2, 0.3), H * rng.uniform(0.7, 0.8)
    reach = rng.uniform(0.22, 0.32)
    s = np.linspace(0, 1, 9)
    handle_axis = np.stack([R - 0.04 + reach * np.sin(np.pi * s), np.zeros_like(s), hz0 + (hz1 - hz0) * s], 1)
    handle = Tube("handle", handle_axis[::-1], constant(rng.uniform(0.035, 0.05)))
    shape = ImplicitShape([body, handle, cavity], blend=0.02)
    # a flat-ended body: round caps of a capsule would make the bottom a dome
    body.radius = lambda t, th: np.full_like(t, R)
    base = _jitter(rng, [(0.9, 0.9, 0.88), (0.2, 0.35, 0.7), (0.8, 0.3, 0.2)][int(rng.integers(3))])

    def groups(c):
        z = c.points[:, 2]
        out = np.select([z < 0.05 * H, z < 0.5 * H, z < 0.93 * H], [0, 1, 2], 3)  # bottom, lower, upper, rim
        out = np.where(c.part == 2, 4, out)  # inside
        return np.where(c.part == 1, np.where(c.t > 0.5, 5, 6), out)  # handle upper, lower

    def colors(c):
        col = _paint(len(c.t), base)
        col[c.points[:, 2] > 0.93 * H] = (0.95, 0.95, 0.95)
        col[c.part == 2] = (0.97, 0.97, 0.97)
        band = (np.abs(c.points[:, 2] - 0.6 * H) < 0.05) & (c.part == 0)
        col[band] = _jitter(rng, (0.9, 0.75, 0.2), 0.05)
        return col

    return Model(shape, groups, colors)


def shoe(rng):
    L, W = rng.uniform(1.0, 1.2), rng.uniform(0.32, 0.4)
    sole = Tube("sole", arc(L, rng.uniform(0.0, 0.03), n=8, start=(-L / 2, 0, 0.04)),
                lambda t, th: (0.2 + 0.8 * np.sin(np.pi * np.clip(0.1 + 0.85 * t, 0, 1)) ** 0.4) * superellipse(0.05, W / 2, 4)(th - np.pi / 2) * 1.0,
                ref=np.array([0.0, 1.0, 0.0]))
    upper_h = rng.uniform(0.16, 0.22)
    upper = Tube("upper", arc(0.85 * L, 0.0, n=8, start=(-0.45 * L, 0, 0.14)),
                 lambda t, th: (0.3 + 0.7 * np.sin(np.pi * np.clip(0.15 + 0.8 * t, 0, 1)) ** 0.5) * superellipse(upper_h, 0.85 * W / 2, 2.5)(th),
                 ref=np.array([0.0, 0.0, 1.0]))
    collar = Tube("collar", segment([-0.3 * L, 0, 0.2], [-0.32 * L, 0, 0.2 + rng.uniform(0.18, 0.3)]), constant(0.15))
    shape = ImplicitShape([sole, upper, collar], blend=0.04)
    base = _jitter(rng, [(0.15, 0.15, 0.2), (0.85, 0.2, 0.2), (0.9, 0.9, 0.9), (0.3, 0.45, 0.75)][int(rng.integers(4))])

    def groups(c):
        x, y = c.points[:, 0], c.points[:, 1]
        up = np.where(x > 0.3 * L, 1, np.where(x < -0.3 * L, 4, np.where(y > 0, 2, 3)))  # toe, left, right, heel
        return np.select([c.part == 0, c.part == 2], [0, 5], up)  # sole, collar

    def colors(c):
        col = _paint(len(c.t), base)
        col[c.part == 0] = (0.95, 0.95, 0.93)
        stripe = (c.part == 1) & (np.abs(c.points[:, 0] + 0.05) < 0.08) & (np.abs(c.points[:, 1]) > 0.1)
        col[stripe] = _jitter(rng, (0.95, 0.8, 0.1), 0.05)
        return col

    return Model(shape, groups, colors)


def hammer(rng):
    Lh, Rh = rng.uniform(0.9, 1.2), rng.uniform(0.045, 0.06)
    handle = Tube("handle", segment([0, 0, 0], [0, 0, Lh], 2), lambda t, th: Rh * (1 + 0.2 * (1 - t)))
    head_len = rng.uniform(0.4, 0.55)
    claw_bend = rng.uniform(0.1, 0.2)
    s = np.linspace(0, 1, 8)
    head_axis = np.stack([0.45 * head_len - head_len * s, np.zeros_like(s), Lh + 0.02 - claw_bend * 0.5 * np.maximum(s - 0.5, 0) ** 1.5], 1)
    head = Tube("head", head_axis, lambda t, th: superellipse(0.07, 0.06, 5)(th) * (1 - 0.5 * np.clip((t - 0.6) / 0.4, 0, 1)),
                ref=np.array([0.0, 0.0, 1.0]))
    shape = ImplicitShape([handle, head], blend=0.02)
    grip = _jitter(rng, [(0.6, 0.4, 0.2), (0.15, 0.15, 0.15), (0.85, 0.2, 0.1)][int(rng.integers(3))])

    def groups(c):
        hg = _bands(c.t, [0.35, 0.75])  # bottom, middle, top of the handle
        head_g = np.where(c.t < 0.2, 3, np.where(c.t > 0.6, 4, 5))  # striking face, claw, neck
        return np.where(c.part == 0, hg, head_g)

    def colors(c):
        col = _paint(len(c.t), (0.6, 0.62, 0.65))
        col[c.part == 0] = grip
        col[(c.part == 0) & (c.t < 0.35)] = grip * 0.6
        return col

    return Model(shape, groups, colors)


def chair(rng):
    W, D = rng.uniform(0.8, 1.0), rng.uniform(0.75, 0.95)
    h = rng.uniform(0.8, 1.0)  # seat height
    leg_r = rng.uniform(0.04, 0.055)
    seat = Box("seat", np.array([0.0, 0.0, h]), np.array([D / 2, W / 2, rng.uniform(0.04, 0.07)]))
    splay = rng.uniform(0.0, 0.08)
    legs = []
    for name, sx, sy in (("leg_fl", 1, 1), ("leg_fr", 1, -1), ("leg_bl", -1, 1), ("leg_br", -1, -1)):
        top = np.array([sx * (D / 2 - 0.1), sy * (W / 2 - 0.1), h])
        foot = top + [sx * splay, sy * splay, -h]
        legs.append(Tube(name, segment(top, foot), constant(leg_r)))
    back_h = rng.uniform(0.7, 1.0)
    slatted = rng.uniform() < 0.5
    tubes = [seat, *legs]
    bx = -D / 2 + 0.06
    if slatted:  # two posts and a top rail: a back with a hole
        for sy in (1, -1):
            tubes.append(Tube("back_post", segment([bx, sy * (W / 2 - 0.08), h], [bx - 0.08, sy * (W / 2 - 0.08), h + back_h]), constant(0.045)))
        tubes.append(Box("back_rail", np.array([bx - 0.08, 0.0, h + back_h - 0.08]), np.array([0.04, W / 2 - 0.04, 0.09]), main=1))
    else:
        tubes.append(Box("back_panel", np.array([bx - 0.04, 0.0, h + back_h / 2]), np.array([0.04, W / 2 - 0.02, back_h / 2]), main=2))
    if rng.uniform() < 0.5:  # stretchers between the legs: more holes
        for sy in (1, -1):
            a, b = legs[0 if sy > 0 else 1], legs[2 if sy > 0 else 3]
            low = np.array([1.0, 1.0, 0.0])  # the legs' x, y at 30% of the seat height
            tubes.append(Tube("stretcher", segment(a.axis[0] * low + [0, 0, 0.3 * h], b.axis[0] * low + [0, 0, 0.3 * h]),
                              constant(0.03)))
    shape = ImplicitShape(tubes, blend=0.03)
    names = shape.names
    wood = _jitter(rng, [(0.55, 0.35, 0.2), (0.8, 0.65, 0.45), (0.2, 0.2, 0.22)][int(rng.integers(3))])
    cushion = _jitter(rng, (0.7, 0.2, 0.2), 0.2)

    def groups(c):
        part = _by_part(c, names)
        z = c.points[:, 2]
        out = np.full(len(z), 0)
        out[np.isin(part, ["back_post", "back_rail", "back_panel"])] = np.where(z[np.isin(part, ["back_post", "back_rail", "back_panel"])] > h + 0.55 * back_h, 2, 1)
        for g, name in enumerate(("leg_fl", "leg_fr", "leg_bl", "leg_br"), start=3):
            out[part == name] = g
        out[part == "stretcher"] = 7
        return out

    def colors(c):
        col = _paint(len(c.t), wood)
        part = _by_part(c, names)
        col[(part == "seat") & (c.points[:, 2] > h)] = cushion
        return col

    return Model(shape, groups, colors)


# ---------------------------------------------------------------- four-legged animals

def quadruped(rng):
    L = rng.uniform(0.9, 1.3)  # torso length
    R = rng.uniform(0.17, 0.25)
    leg_len = rng.uniform(0.45, 0.8)
    h = leg_len + R * 0.6
    torso = Tube("torso", arc(L, rng.uniform(-0.05, 0.05), n=8, start=(-L / 2, 0, h)),
                 lambda t, th: R * (0.75 + 0.35 * np.sin(np.pi * np.clip(t, 0, 1)) ** 0.5) * superellipse(1.0, 0.85, 2)(th))
    neck_len = rng.uniform(0.25, 0.5)
    neck_top = np.array([L / 2 + 0.25 * neck_len, 0, h + neck_len])
    neck = Tube("neck", segment([L / 2 - 0.1, 0, h + 0.05], neck_top), lambda t, th: R * (0.55 - 0.15 * t))
    snout = rng.uniform(0.18, 0.32)
    head = Tube("head", segment(neck_top + [-0.05, 0, 0.02], neck_top + [snout, 0, -0.06]), lambda t, th: R * (0.6 - 0.25 * t))
    ear_len = rng.uniform(0.08, 0.18)
    ears = [Tube(name, segment(neck_top + [-0.02, sy * 0.08, 0.08], neck_top + [-0.06, sy * 0.14, 0.08 + ear_len]), constant(0.03))
            for name, sy in (("ear_l", 1), ("ear_r", -1))]
    legs = []
    for name, sx, sy in (("leg_fl", 1, 1), ("leg_fr", 1, -1), ("leg_bl", -1, 1), ("leg_br", -1, -1)):
        top = np.array([sx * (L / 2 - 0.12), sy * 0.6 * R, h - 0.2 * R])
        legs.append(Tube(name, segment(top, top + [0.03 * sx, 0.02 * sy, -h + 0.02]), lambda t, th: R * (0.35 - 0.12 * t)))
    tubes = [torso, neck, head, *ears, *legs]
    if rng.uniform() < 0.7:
        tail_len = rng.uniform(0.25, 0.6)
        tubes.append(Tube("tail", segment([-L / 2 + 0.05, 0, h + 0.05], [-L / 2 - tail_len, 0, h + rng.uniform(-0.2, 0.3)], 3), constant(0.035)))
    shape = ImplicitShape(tubes, blend=0.05)
    names = shape.names
    fur = _jitter(rng, [(0.55, 0.4, 0.25), (0.85, 0.75, 0.55), (0.3, 0.3, 0.3), (0.9, 0.55, 0.2)][int(rng.integers(4))])
    phase = rng.uniform(0, 6, 3)
    striped = rng.uniform() < 0.4

    def groups(c):
        part = _by_part(c, names)
        out = np.zeros(len(c.t), dtype=np.int64)  # head
        out[np.isin(part, ["ear_l"])] = 1
        out[np.isin(part, ["ear_r"])] = 2
        out[part == "neck"] = 3
        torso_pts = part == "torso"
        out[torso_pts] = np.where(c.t[torso_pts] > 0.5, 4, 5)  # torso front, back
        for g, name in enumerate(("leg_fl", "leg_fr", "leg_bl", "leg_br"), start=6):
            out[part == name] = g
        out[part == "tail"] = 10
        return out

    def colors(c):
        col = _paint(len(c.t), fur)
        part = _by_part(c, names)
        if striped:
            col = _mix(col, np.array([0.1, 0.1, 0.1]), 0.8 * ((np.sin(40 * c.points[:, 0] + phase[0]) > 0.5) & (part == "torso")))
        else:
            col = _mix(col, np.array([0.95, 0.95, 0.9]), 0.8 * ((_noise(c.points, 12, phase) > 0.5) & (part == "torso")))
        col[part == "head"] = np.clip(fur * 1.1, 0, 1)
        col[np.isin(part, ["ear_l", "ear_r"])] = fur * 0.6
        legs = np.isin(part, ["leg_fl", "leg_fr", "leg_bl", "leg_br"]) & (c.t > 0.8)
        col[legs] = (0.15, 0.12, 0.1)  # hooves / paws
        return col

    return Model(shape, groups, colors)


CATEGORIES: dict[str, Category] = {c.name: c for c in [
    Category("banana", "fruit", ("tip", "band_1", "band_2", "band_3", "band_4", "stem_end", "stem"), banana),
    Category("apple", "fruit", ("bottom", "lower", "middle", "upper", "top", "stem"), apple),
    Category("pear", "fruit", ("bottom", "lower_bulb", "waist", "neck", "top", "stem"), pear, held_out=True),
    Category("carrot", "vegetable", ("tip", "band_1", "band_2", "band_3", "crown", "leaves"), carrot),
    Category("mushroom", "vegetable", ("stem_base", "stem_middle", "stem_top", "cap_underside", "cap_rim", "cap_top"), mushroom),
    Category("bell_pepper", "vegetable", ("bottom", "lower", "middle", "shoulder", "top", "stem"), bell_pepper),
    Category("eggplant", "vegetable", ("bottom", "lower", "middle", "upper", "calyx", "stem"), eggplant, held_out=True),
    Category("cucumber", "vegetable", ("blossom_end", "band_1", "band_2", "band_3", "band_4", "stem_end"), cucumber, held_out=True),
    Category("mug", "daily", ("bottom", "wall_lower", "wall_upper", "rim", "inside", "handle_upper", "handle_lower"), mug),
    Category("shoe", "daily", ("sole", "toe", "left_side", "right_side", "heel", "collar"), shoe),
    Category("hammer", "daily", ("handle_bottom", "handle_middle", "handle_top", "face", "claw", "head_neck"), hammer),
    Category("chair", "furniture", ("seat", "back_lower", "back_upper", "leg_front_left", "leg_front_right",
                                     "leg_back_left", "leg_back_right", "stretcher"), chair),
    Category("quadruped", "animal", ("head", "ear_left", "ear_right", "neck", "torso_front", "torso_back",
                                      "leg_front_left", "leg_front_right", "leg_back_left", "leg_back_right", "tail"), quadruped),
]}
