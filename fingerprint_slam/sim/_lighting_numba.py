"""Numba kernel of the lighting shift: RGB → HSV → shifted → RGB, one pixel at a time.

The colour conversions are matplotlib's (``rgb_to_hsv``, ``hsv_to_rgb``: the same hue
sextants and the same priority of blue over green over red when channels tie), without
their (N, 3) temporaries.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["shift_hsv_kernel"]


@njit(cache=True)
def shift_hsv_kernel(rgb, hue_turn, saturation_scale, value_scale):
    """(N, 3) RGB in [0, 1] with the hue turned by ``hue_turn`` (turns, in [0, 1)) and
    saturation and value multiplied by the scales, each clipped to [0, 1]."""
    out = np.empty_like(rgb)
    for k in range(rgb.shape[0]):
        r = min(max(rgb[k, 0], 0.0), 1.0)
        g = min(max(rgb[k, 1], 0.0), 1.0)
        b = min(max(rgb[k, 2], 0.0), 1.0)
        v = max(r, max(g, b))
        delta = v - min(r, min(g, b))
        s = delta / v if v > 0.0 else 0.0
        h = 0.0
        if delta > 0.0:
            if b == v:
                h = 4.0 + (r - g) / delta
            elif g == v:
                h = 2.0 + (b - r) / delta
            else:
                h = (g - b) / delta
            h = (h / 6.0) % 1.0
        h = (h + hue_turn) % 1.0
        s = min(max(s * saturation_scale, 0.0), 1.0)
        v = min(max(v * value_scale, 0.0), 1.0)
        if s == 0.0:
            out[k, 0] = v
            out[k, 1] = v
            out[k, 2] = v
            continue
        i = int(h * 6.0)
        f = h * 6.0 - i
        p = v * (1.0 - s)
        q = v * (1.0 - s * f)
        t = v * (1.0 - s * (1.0 - f))
        i = i % 6
        if i == 0:
            out[k, 0], out[k, 1], out[k, 2] = v, t, p
        elif i == 1:
            out[k, 0], out[k, 1], out[k, 2] = q, v, p
        elif i == 2:
            out[k, 0], out[k, 1], out[k, 2] = p, v, t
        elif i == 3:
            out[k, 0], out[k, 1], out[k, 2] = p, q, v
        elif i == 4:
            out[k, 0], out[k, 1], out[k, 2] = t, p, v
        else:
            out[k, 0], out[k, 1], out[k, 2] = v, p, q
    return out
