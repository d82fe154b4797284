"""The colours of the semantic classes in bird's-eye pictures, and how far apart they look.

The table starts from SemanticKITTI's colour map and moves the colours that look alike there (person and
traffic-sign both red, other-ground and moving-truck both crimson) until every pair, the grey of unknown
classes and the white background included, is at least MIN_DELTA_E apart in CIEDE2000 (CIE 142-2001:
about 1 is a just-noticeable difference, above 10 two colours read as different ones).
"""

from __future__ import annotations

import numpy as np

from scanio.scan import semantic_class

# SemanticKITTI class -> (name, sRGB 0-255): the classes SimTown writes and the common KITTI ones.
CLASS_COLOURS: dict[int, tuple[str, tuple[int, int, int]]] = {
    0: ("unlabeled", (0, 0, 0)),
    10: ("car", (100, 150, 245)),
    11: ("bicycle", (100, 230, 245)),
    18: ("truck", (80, 30, 180)),
    20: ("other-vehicle", (30, 90, 120)),
    30: ("person", (255, 30, 30)),
    40: ("road", (255, 0, 255)),
    44: ("parking", (255, 180, 255)),
    48: ("sidewalk", (60, 0, 60)),
    49: ("other-ground", (175, 0, 75)),
    50: ("building", (255, 200, 0)),
    51: ("fence", (105, 90, 30)),
    70: ("vegetation", (0, 175, 0)),
    71: ("trunk", (135, 60, 0)),
    72: ("terrain", (150, 255, 90)),
    80: ("pole", (90, 210, 165)),
    81: ("traffic-sign", (0, 130, 90)),
    99: ("other-object", (165, 165, 105)),
    252: ("moving-car", (255, 128, 0)),
    254: ("moving-person", (135, 105, 195)),
    258: ("moving-truck", (240, 75, 135)),
}
UNKNOWN_COLOUR = (128, 128, 128)  # classes not in the table
BACKGROUND_COLOUR = (255, 255, 255)  # matplotlib's figure background
MIN_DELTA_E = 20.0  # CIEDE2000, between any two of the table, UNKNOWN_COLOUR and BACKGROUND_COLOUR

# sRGB (D65) linear RGB -> CIE XYZ, and the D65 white point (IEC 61966-2-1).
_RGB_TO_XYZ = np.array(
    [[0.4124564, 0.3575761, 0.1804375], [0.2126729, 0.7151522, 0.0721750], [0.0193339, 0.1191920, 0.9503041]]
)
_WHITE_D65 = np.array([0.95047, 1.0, 1.08883])


def class_colours(labels: np.ndarray) -> np.ndarray:
    """RGB colours (N, 3) in [0, 1] for SemanticKITTI labels (N,); UNKNOWN_COLOUR for classes not in the
    table."""
    cls = semantic_class(labels)
    lut = np.tile(np.array(UNKNOWN_COLOUR, dtype=np.float64), (max(CLASS_COLOURS) + 1, 1))
    for c, (_, rgb) in CLASS_COLOURS.items():
        lut[c] = rgb
    out = np.tile(np.array(UNKNOWN_COLOUR, dtype=np.float64), (len(cls), 1))
    inside = cls < len(lut)
    out[inside] = lut[cls[inside]]
    return out / 255.0


def cielab(rgb: np.ndarray) -> np.ndarray:
    """CIELAB (..., 3) (L* 0-100, a*, b*; D65 white) of sRGB colours (..., 3), 0-255."""
    c = np.asarray(rgb, np.float64) / 255.0
    linear = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    xyz = linear @ _RGB_TO_XYZ.T / _WHITE_D65
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], -1)


def delta_e_2000(lab1: np.ndarray, lab2: np.ndarray) -> np.ndarray:
    """CIEDE2000 colour difference (CIE 142-2001, k_L = k_C = k_H = 1) of CIELAB colours (..., 3), broadcast;
    the formulation of Sharma, Wu and Dalal (2005)."""
    l1, a1, b1 = np.moveaxis(np.asarray(lab1, np.float64), -1, 0)
    l2, a2, b2 = np.moveaxis(np.asarray(lab2, np.float64), -1, 0)
    c_bar7 = ((np.hypot(a1, b1) + np.hypot(a2, b2)) / 2) ** 7
    g = 0.5 * (1 - np.sqrt(c_bar7 / (c_bar7 + 25.0**7)))
    a1, a2 = (1 + g) * a1, (1 + g) * a2
    c1, c2 = np.hypot(a1, b1), np.hypot(a2, b2)
    h1, h2 = np.degrees(np.arctan2(b1, a1)) % 360, np.degrees(np.arctan2(b2, a2)) % 360
    achromatic = c1 * c2 == 0
    dh = h2 - h1
    dh = np.where(dh > 180, dh - 360, np.where(dh < -180, dh + 360, dh))
    dh = np.where(achromatic, 0.0, dh)
    d_hue = 2 * np.sqrt(c1 * c2) * np.sin(np.radians(dh) / 2)
    l_mean, c_mean, h_sum = (l1 + l2) / 2, (c1 + c2) / 2, h1 + h2
    h_mean = np.where(np.abs(h1 - h2) > 180, np.where(h_sum < 360, h_sum + 360, h_sum - 360), h_sum) / 2
    h_mean = np.where(achromatic, h_sum, h_mean)
    t = (
        1
        - 0.17 * np.cos(np.radians(h_mean - 30))
        + 0.24 * np.cos(np.radians(2 * h_mean))
        + 0.32 * np.cos(np.radians(3 * h_mean + 6))
        - 0.20 * np.cos(np.radians(4 * h_mean - 63))
    )
    s_l = 1 + 0.015 * (l_mean - 50) ** 2 / np.sqrt(20 + (l_mean - 50) ** 2)
    s_c = 1 + 0.045 * c_mean
    s_h = 1 + 0.015 * c_mean * t
    c_mean7 = c_mean**7
    rotation = (
        -2
        * np.sqrt(c_mean7 / (c_mean7 + 25.0**7))
        * np.sin(np.radians(60 * np.exp(-(((h_mean - 275) / 25) ** 2))))
    )
    dl, dc, dh_s = (l2 - l1) / s_l, (c2 - c1) / s_c, d_hue / s_h
    return np.sqrt(dl**2 + dc**2 + dh_s**2 + rotation * dc * dh_s)


def closest_pair() -> tuple[float, str, str]:
    """(CIEDE2000, name, name) of the two most alike colours among the table, unknown and background."""
    named = {name: rgb for name, rgb in CLASS_COLOURS.values()}
    named |= {"unknown": UNKNOWN_COLOUR, "background": BACKGROUND_COLOUR}
    names = list(named)
    lab = cielab(np.array(list(named.values())))
    distance = delta_e_2000(lab[:, None], lab[None])
    distance[np.diag_indices(len(names))] = np.inf
    i, j = np.unravel_index(np.argmin(distance), distance.shape)
    return float(distance[i, j]), names[i], names[j]
