"""Skin colour: the fixed chromaticity box (the fallback, tuned on the simulator's light) and a model
learned per recording from pixels known to be hand (under the hand landmarks), so that the light and
the person's skin tone do not matter.

Both work in normalised chromaticity r = R/(R+G+B), g = G/(R+G+B): shading scales R, G, B together and
leaves (r, g) alone, unlike a YCrCb box (shaded reds drift into it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# the fixed box: yellows have g > 0.37, oranges and reds r > 0.5
R_RANGE = (0.40, 0.49)
G_RANGE = (0.28, 0.345)
MIN_BRIGHTNESS = 150  # R+G+B (8-bit): chromaticity of dark pixels is noise (the box's setting)


def chromaticity(color: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    c = color.astype(np.float32)
    total = c.sum(axis=2) + 1e-6
    return c[..., 0] / total, c[..., 1] / total, total


def skin_box(color: np.ndarray) -> np.ndarray:
    r, g, total = chromaticity(color)
    return (r >= R_RANGE[0]) & (r <= R_RANGE[1]) & (g >= G_RANGE[0]) & (g <= G_RANGE[1]) & (total >= MIN_BRIGHTNESS)


def _features(color: np.ndarray) -> np.ndarray:
    """(..., 3): r, g and log brightness. Under dim, cool light skin's chromaticity comes near grey's, so
    chromaticity alone takes white packaging and a grey table for skin; their brightness differs."""
    r, g, total = chromaticity(color)
    return np.stack([r, g, np.log(total + 1.0)], axis=-1)


# in (r, g): about 4 sd of one person's skin under dim light (sd 0.019 per axis in the constructed
# case of the real recording's r 0.27-0.36, where 0.05 left 4 % of the skin outside), and well inside
# the gap to what a hand is seen over (the simulator's teal kettle: 0.3 away)
DOMINANT_RADIUS = 0.08


def dominant_colour(rg: np.ndarray, radius: float = DOMINANT_RADIUS, bin_size: float = 0.01) -> np.ndarray:
    """Which of the (N, 2) chromaticities belong to their dominant colour: the disc of `radius` that
    holds the most of them, refined by a few median steps. The pixels under hand landmarks are mostly
    skin, but a skeleton drawn a finger wide (or a landmark set partly off the hand: seed 10 of the
    simulated carrot task put half of it on the teal kettle under the fingers) also covers what lies
    under and beside the fingers. Their median was then neither colour, and the model it centred took
    the kettle for skin."""
    from scipy.ndimage import convolve
    n = int(round(1 / bin_size))
    hist, _, _ = np.histogram2d(rg[:, 0], rg[:, 1], bins=n, range=[[0, 1], [0, 1]])
    r = int(round(radius / bin_size))
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    counts = convolve(hist, (x * x + y * y <= r * r).astype(float), mode="constant")
    # ties (one colour fills every disc around it) go to a disc centred on samples, not beside them
    i, j = np.unravel_index(np.argmax(counts + 1e-3 * hist), counts.shape)
    centre = (np.array([i, j]) + 0.5) * bin_size
    for _ in range(5):
        mine = np.linalg.norm(rg - centre, axis=1) <= radius
        if not mine.any():
            break
        new = np.median(rg[mine], axis=0)
        if np.allclose(new, centre, atol=1e-4):
            break
        centre = new
    return np.linalg.norm(rg - centre, axis=1) <= radius


@dataclass(frozen=True)
class SkinColourModel:
    """A Gaussian in (r, g, log brightness) learned from one recording's hand pixels."""

    mean: np.ndarray  # (3,)
    cov: np.ndarray  # (3, 3)
    pixels: int  # how many pixels it was learned from
    min_brightness: float  # darker pixels are never classified (their chromaticity is noise)
    threshold: float = 11.34  # squared Mahalanobis distance: chi-square 3 dof, 99 %
    share: float = 1.0  # of the samples, the part in their commonest colour (under 0.9 the model centres on it)

    @staticmethod
    def learn(samples: np.ndarray, min_brightness: float) -> "SkinColourModel":
        """From (N, 3) RGB samples of skin. The covariance gets a floor: JPEG and sensor noise in
        chromaticity, and shading (a factor of about 1.5 either way) in brightness."""
        f = _features(samples[None])[0]
        ok = np.exp(f[:, 2]) >= min_brightness
        f = f[ok] if ok.sum() >= 20 else f
        # robust: drop the outer 10 % (background at the mask's edge), then fit. Landmarks drawn a finger
        # wide (or set partly off the hand) also cover what the hand is over; where more than the 10 %
        # lie outside the commonest colour (taken to be the skin's), centre on it and keep its share.
        # Not its disc itself: the disc's edge would cut the tails of shaded skin, which the covariance needs
        mine = dominant_colour(f[:, :2])
        share = float(mine.mean())
        mixed = share < 0.9 and mine.sum() >= 20
        keep = 0.9 * share if mixed else 0.9
        med = np.median(f[mine] if mixed else f, axis=0)
        scale = np.array([0.01, 0.01, 0.3])
        d = np.linalg.norm((f - med) / scale, axis=1)
        core = f[d <= np.percentile(d, 100 * keep)]
        cov = np.cov(core.T) + np.diag([0.006 ** 2, 0.006 ** 2, 0.15 ** 2])
        return SkinColourModel(core.mean(axis=0), cov, int(len(samples)), min_brightness, share=round(share, 3))

    def distance2(self, color: np.ndarray) -> np.ndarray:
        d = _features(color) - self.mean
        return np.einsum("...i,ij,...j->...", d, np.linalg.inv(self.cov), d)

    def classify(self, color: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """Skin pixels; `scale` widens the threshold (the shaded, noisier parts of an arm)."""
        _, _, total = chromaticity(color)
        return (self.distance2(color) <= self.threshold * scale) & (total >= self.min_brightness)

    def describe(self) -> dict:
        sd = np.sqrt(np.diag(self.cov))
        return {"r": round(float(self.mean[0]), 3), "g": round(float(self.mean[1]), 3),
                "brightness": round(float(np.exp(self.mean[2])), 1), "r_sd": round(float(sd[0]), 3),
                "g_sd": round(float(sd[1]), 3), "log_brightness_sd": round(float(sd[2]), 3), "pixels": self.pixels,
                "dominant_share": self.share}
