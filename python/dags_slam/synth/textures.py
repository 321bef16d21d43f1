"""Procedural textures for the synthetic scene (walls with posters, floors, furniture, clothes).

All textures are uint8 RGB images drawn from a seeded ``numpy.random.Generator`` with OpenCV's
drawing primitives (rectangles, circles, lines, text), so the same seed gives the same pixels on
every machine. They are busy on purpose: ORB needs corners at every scale, so surfaces combine
multi-octave value noise with posters, printed text, book spines, planks and tiles.
"""

from __future__ import annotations

import cv2
import numpy as np

from dags_slam.synth.raycast import Texture

TEXEL_M = 0.005  # metres per texel of room and furniture textures (proposed: ~1 px at 1 m)
_FONTS = (
    cv2.FONT_HERSHEY_SIMPLEX,
    cv2.FONT_HERSHEY_DUPLEX,
    cv2.FONT_HERSHEY_COMPLEX,
    cv2.FONT_HERSHEY_TRIPLEX,
)
_WORDS = (
    "LAB",
    "EXIT",
    "SLAM",
    "DATA",
    "ROBOT",
    "MAP",
    "TEST",
    "2026",
    "NOTES",
    "CAFE",
    "SALE",
    "ZONE",
    "GAUSS",
    "TUM",
    "BONN",
    "DEPTH",
)


def value_noise(rng: np.random.Generator, shape, octaves=5, base=4) -> np.ndarray:
    """Multi-octave value noise in [0, 1] of ``shape`` (H, W)."""
    h, w = shape
    out = np.zeros((h, w), np.float32)
    amp, total = 1.0, 0.0
    for octave in range(octaves):
        cells = base * 2**octave
        grid = rng.random((cells + 1, cells + 1)).astype(np.float32)
        out += amp * cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= 0.55
    out /= total
    out -= out.min()
    return out / max(float(out.max()), 1e-6)


def random_colour(rng: np.random.Generator, lo=30, hi=230) -> tuple[int, int, int]:
    return tuple(int(c) for c in rng.integers(lo, hi, size=3))


def _tint(noise: np.ndarray, colour, strength: float) -> np.ndarray:
    base = np.asarray(colour, np.float32)[None, None, :]
    img = base * (1.0 - strength + 2.0 * strength * noise[..., None])
    return np.clip(img, 0, 255).astype(np.uint8)


def _text(img, rng, x, y, scale, colour, thickness=None):
    word = _WORDS[int(rng.integers(len(_WORDS)))]
    font = _FONTS[int(rng.integers(len(_FONTS)))]
    th = thickness or max(1, int(scale * 2))
    cv2.putText(img, word, (int(x), int(y)), font, float(scale), colour, th, cv2.LINE_AA)


def poster(rng: np.random.Generator, w: int, h: int) -> np.ndarray:
    """A poster: coloured background, shapes, a headline and lines of small text."""
    img = np.empty((h, w, 3), np.uint8)
    img[:] = random_colour(rng, 120, 250)
    for _ in range(int(rng.integers(4, 10))):
        kind = int(rng.integers(3))
        c = random_colour(rng)
        if kind == 0:
            x0, y0 = int(rng.integers(0, w)), int(rng.integers(0, h))
            cv2.rectangle(img, (x0, y0), (x0 + int(rng.integers(10, w // 2)),
                                          y0 + int(rng.integers(10, h // 2))), c, -1)
        elif kind == 1:
            cv2.circle(img, (int(rng.integers(0, w)), int(rng.integers(0, h))),
                       int(rng.integers(5, max(6, w // 4))), c, -1, cv2.LINE_AA)
        else:
            pts = rng.integers(0, [w, h], size=(3, 2)).astype(np.int32)
            cv2.fillPoly(img, [pts], c, cv2.LINE_AA)
    _text(img, rng, w * 0.08, h * 0.2, w / 110.0, (10, 10, 10))
    for line in range(int(rng.integers(2, 6))):
        _text(img, rng, w * 0.1, h * (0.55 + 0.08 * line), w / 300.0, (20, 20, 20), 1)
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), (15, 15, 15), max(2, w // 80))
    return img


def wall(rng: np.random.Generator, width_m: float, height_m: float, posters=4) -> Texture:
    """Painted wall with posters, a skirting board and a few switches."""
    w = int(np.ceil(width_m / TEXEL_M))
    h = int(np.ceil(height_m / TEXEL_M))
    noise = value_noise(rng, (h, w), octaves=6, base=3)
    img = _tint(noise, random_colour(rng, 150, 235), 0.18)
    # A faint plaster speckle (fine texture for close-up ORB corners).
    speck = rng.random((h, w)) < 0.01
    img[speck] = (img[speck] * 0.7).astype(np.uint8)
    skirting = int(0.1 / TEXEL_M)
    img[h - skirting :] = random_colour(rng, 40, 120)
    for _ in range(posters):
        pw = int(rng.uniform(0.45, 1.1) / TEXEL_M)
        ph = int(rng.uniform(0.45, 0.9) / TEXEL_M)
        x0 = int(rng.integers(0, max(1, w - pw)))
        y0 = int(rng.uniform(0.35, 1.0) / TEXEL_M)
        if y0 + ph < h - skirting:
            img[y0 : y0 + ph, x0 : x0 + pw] = poster(rng, pw, ph)
    for _ in range(3):
        x0, y0 = int(rng.integers(0, w - 20)), int(rng.uniform(1.2, 1.5) / TEXEL_M)
        cv2.rectangle(img, (x0, y0), (x0 + 16, y0 + 16), (240, 240, 240), -1)
        cv2.rectangle(img, (x0, y0), (x0 + 16, y0 + 16), (60, 60, 60), 1)
    return Texture(img, TEXEL_M)


def floor(rng: np.random.Generator, size_m: float) -> Texture:
    """Wooden planks with grain, seams and knots."""
    n = int(np.ceil(size_m / TEXEL_M))
    plank = int(0.18 / TEXEL_M)
    base = np.asarray(random_colour(rng, 90, 170), np.float32)
    grain = value_noise(rng, (n, n // 8 + 1), octaves=4, base=6)
    grain = cv2.resize(grain, (n, n), interpolation=cv2.INTER_LINEAR)
    fine = value_noise(rng, (n, n), octaves=6, base=8)
    img = base[None, None, :] * (0.65 + 0.45 * grain[..., None] + 0.15 * fine[..., None])
    for row in range(0, n, plank):
        img[row : row + plank] *= rng.uniform(0.8, 1.15)
        img[row : row + 2] *= 0.45
        offset = int(rng.integers(0, n))
        for x in range(offset % int(1.2 / TEXEL_M), n, int(1.2 / TEXEL_M)):
            img[row : row + plank, x : x + 2] *= 0.5
    img = np.clip(img, 0, 255).astype(np.uint8)
    for _ in range(int(size_m * size_m)):
        cv2.circle(img, (int(rng.integers(0, n)), int(rng.integers(0, n))),
                   int(rng.integers(3, 8)), (40, 30, 20), -1, cv2.LINE_AA)
    return Texture(img, TEXEL_M)


def ceiling(rng: np.random.Generator, size_m: float) -> Texture:
    """Acoustic ceiling tiles in a 24 mm T-bar grid, light panels, vents and sprinkler heads."""
    n = int(np.ceil(size_m / TEXEL_M))
    noise = value_noise(rng, (n, n), octaves=6, base=10)
    img = _tint(noise, (215, 215, 210), 0.12)
    tile = int(0.6 / TEXEL_M)
    bar = int(round(0.024 / TEXEL_M))  # suspended-ceiling T-bars are 15-24 mm wide
    for k in range(bar):
        img[k::tile] = (120, 120, 120)
        img[:, k::tile] = (120, 120, 120)
    for _ in range(int(size_m)):
        x0, y0 = int(rng.integers(0, n // tile)) * tile, int(rng.integers(0, n // tile)) * tile
        img[y0 + bar + 2 : y0 + tile - 1, x0 + bar + 2 : x0 + tile - 1] = (250, 250, 245)
    for _ in range(int(size_m)):  # slotted air vents, one tile each
        x0, y0 = int(rng.integers(0, n // tile)) * tile, int(rng.integers(0, n // tile)) * tile
        x0, y0 = x0 + bar + 12, y0 + bar + 12
        cv2.rectangle(img, (x0, y0), (x0 + 80, y0 + 80), (150, 150, 150), -1)
        for k in range(6):
            cv2.rectangle(img, (x0 + 6, y0 + 6 + 12 * k), (x0 + 74, y0 + 11 + 12 * k),
                          (60, 60, 60), -1)
    for _ in range(int(size_m * size_m / 4)):  # sprinkler heads, ~1 per 4 m^2
        c = (int(rng.integers(0, n)), int(rng.integers(0, n)))
        cv2.circle(img, c, 4, (70, 70, 75), -1, cv2.LINE_AA)
        cv2.circle(img, c, 2, (200, 60, 40), -1, cv2.LINE_AA)
    return Texture(img, TEXEL_M)


def wood(rng: np.random.Generator, size_m=1.0) -> Texture:
    """Wood grain for desks and shelves."""
    n = int(np.ceil(size_m / TEXEL_M))
    g = value_noise(rng, (n, n // 16 + 1), octaves=4, base=5)
    g = cv2.resize(g, (n, n), interpolation=cv2.INTER_LINEAR)
    fine = value_noise(rng, (n, n), octaves=5, base=12)
    colour = np.asarray(random_colour(rng, 80, 190), np.float32)
    img = colour * (0.6 + 0.5 * g[..., None] + 0.2 * fine[..., None])
    return Texture(np.clip(img, 0, 255).astype(np.uint8), TEXEL_M)


def books(rng: np.random.Generator, width_m: float, height_m: float) -> Texture:
    """Rows of book spines with titles (front of a shelf's book block)."""
    w = int(np.ceil(width_m / TEXEL_M))
    h = int(np.ceil(height_m / TEXEL_M))
    img = np.zeros((h, w, 3), np.uint8)
    x = 0
    while x < w:
        bw = int(rng.integers(5, 14))
        bh = int(h * rng.uniform(0.7, 1.0))
        c = random_colour(rng, 20, 240)
        img[h - bh :, x : x + bw] = c
        img[h - bh + 4 : h - bh + 6, x : x + bw] = (230, 210, 80)
        x += bw + int(rng.integers(0, 2))
    noise = value_noise(rng, (h, w), octaves=4, base=6)
    img = np.clip(img * (0.8 + 0.4 * noise[..., None]), 0, 255).astype(np.uint8)
    return Texture(img, TEXEL_M)


def cardboard(rng: np.random.Generator, size_m=0.8, label=True) -> Texture:
    """Brown cardboard with tape and printed labels."""
    n = int(np.ceil(size_m / TEXEL_M))
    noise = value_noise(rng, (n, n), octaves=6, base=6)
    img = _tint(noise, (150, 110, 70), 0.2)
    band = n // 12
    img[n // 2 - band // 2 : n // 2 + band // 2] = (185, 160, 120)
    if label:
        for _ in range(3):
            x0, y0 = int(rng.integers(0, n - 60)), int(rng.integers(0, n - 40))
            cv2.rectangle(img, (x0, y0), (x0 + 50, y0 + 30), (240, 240, 240), -1)
            _text(img, rng, x0 + 3, y0 + 22, 0.5, (0, 0, 0), 1)
            for k in range(6):
                cv2.line(img, (x0 + 5 + 6 * k, y0 + 26), (x0 + 5 + 6 * k, y0 + 29), (0, 0, 0), 1)
    return Texture(img, TEXEL_M)


def fabric(rng: np.random.Generator, colour=None, pattern: str | None = None, size_m=0.6,
           texel_m=TEXEL_M) -> Texture:
    """Cloth: plain, striped, checked or with a printed logo (for shirts, trousers, chairs)."""
    n = int(np.ceil(size_m / texel_m))
    colour = colour if colour is not None else random_colour(rng, 30, 220)
    noise = value_noise(rng, (n, n), octaves=5, base=8)
    img = _tint(noise, colour, 0.25)
    pattern = pattern or ("plain", "stripes", "checks", "logo")[int(rng.integers(4))]
    second = random_colour(rng, 20, 240)
    if pattern == "stripes":
        period = int(rng.integers(8, 20))
        for y in range(0, n, period):
            img[y : y + period // 3] = second
    elif pattern == "checks":
        period = int(rng.integers(10, 24))
        yy, xx = np.mgrid[0:n, 0:n]
        sel = ((yy // period + xx // period) % 2) == 0
        img[sel] = (img[sel] * 0.6 + np.asarray(second) * 0.4).astype(np.uint8)
    elif pattern == "logo":
        for _ in range(3):
            c = (int(rng.integers(n)), int(rng.integers(n)))
            cv2.circle(img, c, int(rng.integers(6, 18)), second, -1, cv2.LINE_AA)
            _text(img, rng, c[0] - 10, c[1] + 5, 0.5, (250, 250, 250), 1)
    return Texture(img, texel_m)


def _luma(colour) -> float:
    r, g, b = colour
    return 0.299 * r + 0.587 * g + 0.114 * b


def _contrasting(rng: np.random.Generator, colour, min_difference=90.0):
    """A random colour whose luma differs from ``colour``'s by at least ``min_difference``."""
    for _ in range(100):
        other = random_colour(rng, 10, 245)
        if abs(_luma(other) - _luma(colour)) >= min_difference:
            return other
    return (245, 245, 240) if _luma(colour) < 128 else (20, 20, 25)


def clothing(rng: np.random.Generator, colour=None, trousers: bool = False,
             size_m=0.8, texel_m=TEXEL_M) -> Texture:
    """Worn clothes: a high-contrast print or weave with creases, seams and pockets.

    Real clothes carry ORB corners in their print (plaid, checks, logos and lettering) and in
    folds, seams and pockets, which an ellipsoid body has no geometry for; these are drawn into
    the texture instead, with a pattern colour whose luma differs from the cloth's by >= 90 grey
    levels (the contrast of the room's posters and book spines), so a person is about as
    feature-rich per pixel as the room behind it (measured in docs/synth.md). Never plain.
    """
    n = int(np.ceil(size_m / texel_m))
    colour = colour if colour is not None else random_colour(rng, 30, 220)
    noise = value_noise(rng, (n, n), octaves=6, base=8)
    img = _tint(noise, colour, 0.3)
    second = _contrasting(rng, colour)
    patterns = ("denim", "checks", "plaid") if trousers else ("plaid", "checks", "print")
    pattern = patterns[int(rng.integers(len(patterns)))]
    period = int(rng.integers(12, 26))
    yy, xx = np.mgrid[0:n, 0:n]
    if pattern == "denim":
        weave = (xx + yy) % 4 < 2
        img[weave] = (img[weave] * 0.7).astype(np.uint8)
        for x in range(0, n, 3 * period):  # flat-felled seams and rivets
            img[:, x : x + 3] = second
    elif pattern == "checks":
        sel = ((yy // period + xx // period) % 2) == 0
        img[sel] = second
    elif pattern == "plaid":
        band = max(2, period // 3)
        rows, cols = (yy % period) < band, (xx % period) < band
        img[rows ^ cols] = (0.5 * img[rows ^ cols] + 0.5 * np.asarray(second)).astype(np.uint8)
        img[rows & cols] = second
    else:  # a printed shirt: logos and lettering
        for _ in range(6):
            c = (int(rng.integers(n)), int(rng.integers(n)))
            cv2.circle(img, c, int(rng.integers(8, 20)), second, -1, cv2.LINE_AA)
            _text(img, rng, c[0] - 15, c[1] + 30, 0.6, second)
    dark = tuple(int(c * 0.45) for c in colour)
    light = tuple(int(min(255, c * 1.4 + 30)) for c in colour)
    for _ in range(int(rng.integers(10, 16))):  # creases: a shadowed fold with a lit edge
        pts = np.cumsum(rng.normal(0, 9, size=(5, 2)), axis=0) + rng.integers(0, n, size=2)
        pts = pts.astype(np.int32)
        cv2.polylines(img, [pts], False, dark, 2, cv2.LINE_AA)
        cv2.polylines(img, [pts + 2], False, light, 1, cv2.LINE_AA)
    for _ in range(3):  # seams, stitched
        y = int(rng.integers(0, n))
        cv2.line(img, (0, y), (n - 1, y), dark, 1)
        for x in range(0, n, 6):
            cv2.line(img, (x, y + 2), (x + 3, y + 2), light, 1)
    for _ in range(2 if trousers else 1):  # pockets with buttons
        x0, y0 = int(rng.integers(0, n - 40)), int(rng.integers(0, n - 40))
        cv2.rectangle(img, (x0, y0), (x0 + 30, y0 + 34), dark, 2, cv2.LINE_AA)
        cv2.circle(img, (x0 + 15, y0 + 6), 3, second, -1)
    return Texture(img, texel_m)


def plain(colour, noise_rng: np.random.Generator, size_m=0.4, strength=0.15) -> Texture:
    """A near-uniform colour with mild noise (skin, hair, metal, balloons)."""
    n = int(np.ceil(size_m / TEXEL_M))
    return Texture(_tint(value_noise(noise_rng, (n, n), octaves=4, base=4), colour, strength),
                   TEXEL_M)


def screen(rng: np.random.Generator, w_m=0.55, h_m=0.35) -> Texture:
    """A monitor showing windows with text."""
    w, h = int(w_m / TEXEL_M), int(h_m / TEXEL_M)
    img = np.full((h, w, 3), 25, np.uint8)
    for _ in range(4):
        x0, y0 = int(rng.integers(0, w - 30)), int(rng.integers(0, h - 20))
        x1, y1 = min(w - 1, x0 + int(rng.integers(30, w // 2))), min(h - 1, y0 + 40)
        cv2.rectangle(img, (x0, y0), (x1, y1), random_colour(rng, 100, 250), -1)
        _text(img, rng, x0 + 2, y0 + 14, 0.4, (0, 0, 0), 1)
    return Texture(img, TEXEL_M)
