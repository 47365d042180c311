"""Where the hand stayed at an object and no touch was seen: a touch the hand itself hid.

A finger that touches an object's far side, or under the palm, shows the camera only the back of the
hand, several centimetres in front of the surface; the touch test (hand and object at one depth) then
finds nothing, and the touch is missed with no word. What is still seen is the hand dwelling close
to the object. Such dwells with no touch event in them are reported, so that `demo` says a touch may
be missing instead of returning fewer contacts than the person made."""

from __future__ import annotations

import numpy as np

from demo2robot.perception.contacts import runs

# chosen on the validation demos (seeds 1-3 and 10-17 and the bundled ones, 32 recordings with 3 touches
# missed): the hand's nearest 5 % within 8 cm of the first frame's objects for 0.3 s (4 frames at
# 10 Hz) caught 2 of the 3 with no warning on any seen touch; 7-8.5 cm gave the same 0 false warnings
NEAR = 0.08  # m
MIN_DWELL_S = 0.3


def hand_object_distance(hand_points: np.ndarray, object_tree, quantile: float = 5.0,
                         bound: float = NEAR) -> float | None:
    """How close the hand came to the objects: a low quantile of its points' distances to the object
    points (a quantile, not the minimum, so that a few mixed edge pixels do not decide it). Distances
    past `bound` (the nearest that is not close) are not searched, which is several times faster, and
    count as `bound`."""
    if len(hand_points) == 0:
        return None
    d, _ = object_tree.query(hand_points, distance_upper_bound=bound)
    return float(np.percentile(np.minimum(d, bound), quantile))


def unseen_dwells(distances: list[float | None], stamps_ns: np.ndarray, spans: list[tuple[int, int]],
                  near: float = NEAR, min_dwell_s: float = MIN_DWELL_S) -> list[tuple[int, int]]:
    """[first, last] frames of each run of frames with the hand within `near` of an object for at
    least `min_dwell_s`, that no touch event overlaps or borders (a touch seen late or briefly in a
    dwell is a touch seen). `distances` must be measured out to `near` at least (hand_object_distance's
    `bound`): one clipped nearer would count as close. A frame with no hand (None) ends a run."""
    out = []
    for k, j in runs([d is not None and d < near for d in distances]):
        long_enough = (stamps_ns[j] - stamps_ns[k]) / 1e9 >= min_dwell_s - 1e-3
        touched = any(b >= k - 1 and a <= j + 1 for a, b in spans)
        if long_enough and not touched:
            out.append((k, j))
    return out
