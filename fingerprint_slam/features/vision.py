"""Camera features of the thesis (§3.3): vertical edges and colour patches of a panorama.

Vertical edges (§3.3.1, Fig. 3.4): red/green channel mixing, a 3×3 mean filter, the Sobel
x mask, the column histogram of |Gx|, the triangle filter [1 2 3 2 1], the adaptive
threshold mean + std of the histogram (with an absolute floor, so that a bare corridor
does not promote noise to edges), non-maxima suppression and regrouping of maxima closer
than a minimum separation (the strongest is kept).

Colour patches (§3.3.2): RGB → HSI, saturation thresholding (very low and very high
saturations are ignored, and too dark pixels whose hue is noise), fuzzy voting of each
pixel's hue into the two nearest of the 8 bins of Fig. 3.11 (weight 100 at a bin centre,
falling linearly to 0 one bin away, Fig. 3.13), the trapezoid filter [1 2 2 2 1], the same
threshold as for edges, patches as runs of columns above it, and colour fusion: two patches
of neighbouring bins at the same bearing become one patch of the in-between letter when
the weaker has at least ``fuse_ratio`` of the stronger's votes (a red and a yellow vote
from an orange ball, Fig. 3.15); below that ratio the weaker is the stronger's spill-over
and is dropped, as is any weak patch of a neighbouring bin inside the stronger's extent.

Hue letters (the one table of the project, shared with the cost model through
``fingerprint_slam.fingerprint``): hue is measured on [0, 256) as in the thesis; letter i
of ``HUE_LETTERS = "ABCDEFGHIJKLMNOP"`` sits at hue 16·i, i.e. 22.5°·i on the hue circle.

=======  =====  ======  =============================  ====================
letter   index  hue     angle (rad, ``hue_letter_angle``)  colour
=======  =====  ======  =============================  ====================
A        0      0       0                              red (bin 0)
B        1      16      π/8                            orange (A+C fused)
C        2      32      π/4                            yellow (bin 1)
D        3      48      3π/8                           C+E fused
E        4      64      π/2                            light green (bin 2)
F        5      80      5π/8                           E+G fused
G        6      96      3π/4                           dark green (bin 3)
H        7      112     7π/8                           G+I fused
I        8      128     π                              light blue (bin 4)
J        9      144     9π/8                           I+K fused
K        10     160     5π/4                           dark blue (bin 5)
L        11     176     11π/8                          K+M fused
M        12     192     3π/2                           violet (bin 6)
N        13     208     13π/8                          M+O fused
O        14     224     7π/4                           magenta (bin 7)
P        15     240     15π/8                          O+A fused
=======  =====  ======  =============================  ====================

The even letters are the 8 voting bins (bin b is letter 2b); the odd ones only come out of
colour fusion.  The angles in radians come from ``hue_letter_angle``, the letter of an HSI
hue from :func:`hue_letter`.  The thesis's names ("yellow" at 45°) are approximate: the
bins split the HSI hue circle evenly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fingerprint_slam.features.uncertainty import colour_uncertainty, edge_uncertainty
from fingerprint_slam.fingerprint import HUE_LETTERS, hue_letter_angle, wrap_angle
from fingerprint_slam.sensors import PanoramicImage

__all__ = [
    "HUE_BINS",
    "HUE_LETTERS",
    "ColourConfig",
    "ColourPatch",
    "EdgeConfig",
    "VerticalEdge",
    "circular_runs",
    "colour_histograms",
    "colour_patches",
    "edge_histogram",
    "hsi_to_rgb",
    "hue_letter",
    "hue_letter_angle",
    "letter_rgb",
    "rgb_to_hsi",
    "vertical_edges",
]

#: number of voting bins of Fig. 3.11 (A, C, E, G, I, K, M, O)
HUE_BINS = 8
_BIN_WIDTH = 256.0 / HUE_BINS


# ------------------------------------------------------------------------ colour space


def rgb_to_hsi(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """HSI of RGB values (..., 3) in [0, 1] (Gonzalez & Woods): hue on [0, 256) (thesis
    units: 256 = 360°), saturation 1 − 3·min/(R+G+B) in [0, 1], intensity (R+G+B)/3."""
    rgb = np.asarray(rgb, dtype=np.float32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    total = r + g + b
    num = 0.5 * ((r - g) + (r - b))
    den = np.sqrt((r - g) ** 2 + (r - b) * (g - b))
    with np.errstate(divide="ignore", invalid="ignore"):
        theta = np.arccos(np.clip(num / den, -1.0, 1.0))
        saturation = np.where(total > 0, 1.0 - 3.0 * np.minimum(np.minimum(r, g), b) / total, 0.0)
    theta = np.where(den > 1e-12, theta, 0.0)
    hue = np.where(b <= g, theta, 2.0 * np.pi - theta) * (256.0 / (2.0 * np.pi))
    return np.mod(hue, 256.0), saturation, total / 3.0


def hsi_to_rgb(hue_deg: float, saturation: float, intensity: float) -> tuple[float, float, float]:
    """RGB in [0, 1] of an HSI colour (hue in degrees, saturation and intensity in [0, 1]);
    raises ValueError when the colour falls outside the RGB cube."""
    h = hue_deg % 360.0
    sector, h = divmod(h, 120.0)
    low = intensity * (1.0 - saturation)
    high = intensity * (
        1.0 + saturation * math.cos(math.radians(h)) / math.cos(math.radians(60.0 - h))
    )
    mid = 3.0 * intensity - (low + high)
    rgb = {0: (high, mid, low), 1: (low, high, mid), 2: (mid, low, high)}[int(sector)]
    if min(rgb) < -1e-9 or max(rgb) > 1 + 1e-9:
        raise ValueError(f"HSI ({hue_deg}°, {saturation}, {intensity}) is outside the RGB cube")
    return tuple(float(min(max(c, 0.0), 1.0)) for c in rgb)  # type: ignore[return-value]


def letter_rgb(
    letter: str, saturation: float = 0.55, intensity: float = 0.45
) -> tuple[float, float, float]:
    """An RGB colour whose HSI hue is the centre of hue letter ``letter``."""
    return hsi_to_rgb(math.degrees(hue_letter_angle(letter)), saturation, intensity)


def hue_letter(hue: float) -> str:
    """The nearest of the 16 hue letters to a hue on [0, 256) (thesis units)."""
    return HUE_LETTERS[math.floor((hue % 256.0) / 16.0 + 0.5) % len(HUE_LETTERS)]


# ------------------------------------------------------------------------ shared steps


def _circular_filter(values: np.ndarray, taps: tuple[float, ...]) -> np.ndarray:
    """Normalised circular convolution along the last axis (the panorama wraps)."""
    kernel = np.asarray(taps, dtype=float) / float(np.sum(taps))
    half = len(kernel) // 2
    padded = np.concatenate([values[..., -half:], values, values[..., :half]], axis=-1)
    out = np.zeros_like(values, dtype=float)
    n = values.shape[-1]
    for k, w in enumerate(kernel):
        out += w * padded[..., k : k + n]
    return out


def _threshold(histogram: np.ndarray, floor: float) -> float:
    """The adaptive threshold of §3.3.1.2 ([Lamon01]): mean + standard deviation, floored."""
    return max(float(histogram.mean() + histogram.std()), floor)


def _column_step(image: PanoramicImage) -> float:
    """The azimuth step of a full, evenly spaced panorama (raises ValueError otherwise)."""
    step = 2.0 * math.pi / image.pixels.shape[1]
    if not np.allclose(np.diff(image.azimuths), step, rtol=0, atol=1e-6 * step + 1e-9):
        raise ValueError(
            "the camera extractors need a full 360° panorama with evenly spaced columns "
            f"({image.pixels.shape[1]} columns should be {math.degrees(step):.4f}° apart)"
        )
    return step


# ------------------------------------------------------------------------ vertical edges


@dataclass(frozen=True)
class EdgeConfig:
    """Parameters of vertical-edge extraction: channel weights of R and G, mean-filter
    size (pixels), histogram smoothing taps, absolute threshold floor (mean |Gx| per row,
    intensity units) and the regrouping distance in degrees."""

    channel_mix: tuple[float, float] = (0.5, 0.5)
    mean_size: int = 3
    taps: tuple[float, ...] = (1, 2, 3, 2, 1)
    min_strength: float = 0.05
    min_separation_deg: float = 2.0


@dataclass(frozen=True)
class VerticalEdge:
    """An extracted vertical edge: azimuth (radians, robot frame), histogram strength
    (mean |Gx| per row), the threshold in force and the uncertainty (eq. 3.6–3.7)."""

    azimuth: float
    strength: float
    threshold: float
    uncertainty: float


def edge_histogram(image: PanoramicImage, config: EdgeConfig = EdgeConfig()) -> np.ndarray:
    """(W,) smoothed column histogram of |Sobel x| of the mean-filtered R/G mix, divided by
    the number of rows (so it is a mean gradient per row, in intensity units)."""
    pix = image.pixels
    wr, wg = config.channel_mix
    mixed = (wr * pix[..., 0] + wg * pix[..., 1]).astype(np.float64)
    k = config.mean_size
    if k > 1:
        mixed = _circular_filter(mixed, (1.0,) * k)
        pad = k // 2
        col = np.pad(mixed, ((pad, pad), (0, 0)), mode="edge")
        mixed = sum(col[i : i + mixed.shape[0]] for i in range(k)) / k
    # Sobel x = vertical [1 2 1] smoothing times horizontal [-1 0 1] difference
    rows = np.pad(mixed, ((1, 1), (0, 0)), mode="edge")
    smooth = rows[:-2] + 2.0 * rows[1:-1] + rows[2:]
    gx = np.roll(smooth, -1, axis=1) - np.roll(smooth, 1, axis=1)
    histogram = np.abs(gx).sum(axis=0) / mixed.shape[0]
    return _circular_filter(histogram, config.taps)


def _local_maxima(histogram: np.ndarray, threshold: float) -> np.ndarray:
    left, right = np.roll(histogram, 1), np.roll(histogram, -1)
    return np.flatnonzero((histogram >= left) & (histogram > right) & (histogram > threshold))


def _refine(histogram: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Sub-column peak position by a parabola through the maximum and its neighbours."""
    y0, y1, y2 = histogram[j - 1], histogram[j], histogram[(j + 1) % histogram.size]
    den = y0 - 2.0 * y1 + y2
    with np.errstate(divide="ignore", invalid="ignore"):
        offset = np.where(den < 0, 0.5 * (y0 - y2) / den, 0.0)
    return j + np.clip(offset, -0.5, 0.5)


def _column_azimuth(image: PanoramicImage, position: np.ndarray) -> np.ndarray:
    step = _column_step(image)
    return image.azimuths[0] + np.asarray(position) * step


def vertical_edges(image: PanoramicImage, config: EdgeConfig = EdgeConfig()) -> list[VerticalEdge]:
    """The vertical edges of a panorama, sorted by azimuth (see the module doc)."""
    step = _column_step(image)
    histogram = edge_histogram(image, config)
    threshold = _threshold(histogram, config.min_strength)
    peaks = _local_maxima(histogram, threshold)
    if peaks.size == 0:
        return []
    positions = _refine(histogram, peaks)
    order = np.argsort(-histogram[peaks], kind="stable")
    min_sep = math.radians(config.min_separation_deg) / step
    kept: list[int] = []
    w = histogram.size
    for i in order:
        gaps = [abs((positions[i] - positions[k] + w / 2) % w - w / 2) for k in kept]
        if all(gap >= min_sep for gap in gaps):
            kept.append(int(i))
    high = threshold + float(histogram.mean())
    azimuths = _column_azimuth(image, positions[kept])
    edges = [
        VerticalEdge(
            azimuth=wrap_angle(float(a)),
            strength=float(histogram[peaks[i]]),
            threshold=threshold,
            uncertainty=edge_uncertainty(float(histogram[peaks[i]]), threshold, high),
        )
        for a, i in zip(azimuths, kept, strict=True)
    ]
    return sorted(edges, key=lambda e: e.azimuth)


# ------------------------------------------------------------------------ colour patches


@dataclass(frozen=True)
class ColourConfig:
    """Parameters of colour-patch extraction: the saturation band kept, the darkest
    intensity whose hue is trusted, the smoothing taps, the absolute threshold floor (votes
    per row, a vote is 100 at a bin centre), the fusion distance (degrees) and ratio."""

    saturation: tuple[float, float] = (0.25, 0.95)
    min_intensity: float = 0.08
    taps: tuple[float, ...] = (1, 2, 2, 2, 1)
    min_votes: float = 8.0
    fuse_deg: float = 4.0
    fuse_ratio: float = 0.3


@dataclass(frozen=True)
class ColourPatch:
    """An extracted colour patch: azimuth (radians, robot frame, vote-weighted centre),
    hue letter, angular width (radians), peak votes per row, and the uncertainty."""

    azimuth: float
    letter: str
    width: float
    strength: float
    uncertainty: float


def colour_histograms(image: PanoramicImage, config: ColourConfig = ColourConfig()) -> np.ndarray:
    """(8, W) fuzzy hue votes per column and bin, divided by the number of rows, smoothed
    with the trapezoid filter; only pixels inside the saturation band and bright enough."""
    hue, sat, inten = rgb_to_hsi(image.pixels)
    s_lo, s_hi = config.saturation
    keep = (sat >= s_lo) & (sat <= s_hi) & (inten >= config.min_intensity)
    centres = np.arange(HUE_BINS) * _BIN_WIDTH
    dist = np.abs((hue[None] - centres[:, None, None] + 128.0) % 256.0 - 128.0)
    votes = 100.0 * np.clip(1.0 - dist / _BIN_WIDTH, 0.0, None) * keep[None]
    histograms = votes.sum(axis=1) / image.pixels.shape[0]
    return _circular_filter(histograms, config.taps)


def circular_runs(mask: np.ndarray) -> list[np.ndarray]:
    """Indices of each run of True in a circular boolean array (a run may wrap around)."""
    if mask.all():
        return [np.arange(mask.size)]
    if not mask.any():
        return []
    shift = int(np.flatnonzero(~mask)[0])  # start the scan on a False column
    rolled = np.roll(mask, -shift)
    edges = np.diff(np.concatenate([[0], rolled.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [(np.arange(a, b) + shift) % mask.size for a, b in zip(starts, stops, strict=True)]


@dataclass(frozen=True)
class _Peak:
    bin: int
    azimuth: float
    width: float
    strength: float
    threshold: float
    high: float


def _bin_patches(
    image: PanoramicImage, histograms: np.ndarray, config: ColourConfig
) -> list[_Peak]:
    step = _column_step(image)
    peaks = []
    for b in range(HUE_BINS):
        hist = histograms[b]
        threshold = _threshold(hist, config.min_votes)
        high = threshold + float(hist.mean())
        for run in circular_runs(hist > threshold):
            weights = hist[run] - threshold
            angles = image.azimuths[run]
            centre = math.atan2(float(weights @ np.sin(angles)), float(weights @ np.cos(angles)))
            peaks.append(_Peak(b, centre, run.size * step, float(hist[run].max()), threshold, high))
    return peaks


def colour_patches(
    image: PanoramicImage, config: ColourConfig = ColourConfig()
) -> list[ColourPatch]:
    """The colour patches of a panorama, sorted by azimuth (see the module doc)."""
    _column_step(image)
    peaks = _bin_patches(image, colour_histograms(image, config), config)
    fuse = math.radians(config.fuse_deg)
    # strongest first: each peak is fused with, or absorbed by, at most one stronger one
    peaks.sort(key=lambda p: -p.strength)
    used = [False] * len(peaks)
    patches = []
    for i, p in enumerate(peaks):
        if used[i]:
            continue
        used[i] = True
        letter_index, azimuth, strength, width = 2 * p.bin, p.azimuth, p.strength, p.width
        fused = False
        for j in range(i + 1, len(peaks)):
            q = peaks[j]
            neighbours = (q.bin - p.bin) % HUE_BINS in (1, HUE_BINS - 1)
            if used[j] or not neighbours:
                continue
            close = abs(wrap_angle(q.azimuth - p.azimuth)) <= fuse
            weak = q.strength < config.fuse_ratio * p.strength
            inside = abs(wrap_angle(q.azimuth - p.azimuth)) <= 0.5 * p.width
            if weak and (close or inside):
                used[j] = True  # p's spill-over into a neighbouring bin
            elif close and not fused:
                used[j] = fused = True  # two votes for one colour: the in-between letter
                lower = p.bin if (q.bin - p.bin) % HUE_BINS == 1 else q.bin
                letter_index = (2 * lower + 1) % len(HUE_LETTERS)
                share = q.strength / (p.strength + q.strength)
                azimuth = wrap_angle(p.azimuth + share * wrap_angle(q.azimuth - p.azimuth))
                width = max(width, q.width)
        patches.append(
            ColourPatch(
                azimuth=wrap_angle(azimuth),
                letter=HUE_LETTERS[letter_index],
                width=width,
                strength=strength,
                uncertainty=colour_uncertainty(strength, p.threshold, p.high),
            )
        )
    return sorted(patches, key=lambda c: c.azimuth)
