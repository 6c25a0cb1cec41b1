"""Render the side view of a balloon DEA the way the bench camera sees it.

The frame shows a background, the acrylic pipe below its rim (two walls of outer radius
`pipe_outer_radius_m` around a lighter bore of radius `pipe_radius_m`), and the dark,
grease-coated dome rising above the rim between r = -a and r = +a (a = pipe_radius_m).

Geometry (continuous image coordinates, x to the right, y down, pixel (row j, col i)
covers [i, i+1) x [j, j+1)): the rim is the line through (centre_col_px, rim_row_px) with
y_rim(x) = rim_row_px + (x - centre_col_px) * tan(tilt_rad). The dome's upper edge is at
height delta(|u|) / metres_per_pixel above that line, u the distance along it.

Scale reference: the pipe's INNER edge, radius `pipe_radius_m` (the clamp circle, where
the dome leaves the rim and where the bore meets the walls). `dea_bench.vision` uses
exactly that for its default scale. The outer walls are drawn only so that the rim can
be found beside the dome.

Edges are anti-aliased analytically (coverage from the signed distance to the edge per
pixel), so the rendered truth is exact to ~0.01 px before blur and noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from dea_bench.core.bench_defaults import CAMERA_HEIGHT_PX, CAMERA_WIDTH_PX

Lighting = Literal["uniform", "gradient", "vignette"]
LIGHTINGS = ("uniform", "gradient", "vignette")
Pipe = Literal["opaque", "transparent"]
PIPES = ("opaque", "transparent")
CutLine = Literal["none", "bright", "dark"]
CUT_LINES = ("none", "bright", "dark")

DEFAULT_NOISE_STD = 2.0  # grey levels, a typical 8-bit machine-vision camera
DEFAULT_BLUR_PX = 0.8  # Gaussian sigma of the optics, px

_TABLE_STEP_PX = 1.0 / 32.0  # profile lookup resolution: height error < slope / 64 px


def truth_apex_px(deflection_m: np.ndarray, metres_per_pixel: float) -> float:
    """Return the exact apex height above the rim, in px, of a frame rendered from `deflection_m`."""
    return float(np.max(np.asarray(deflection_m, dtype=float))) / metres_per_pixel


def truth_profile_px(
    radius_m: np.ndarray, deflection_m: np.ndarray, metres_per_pixel: float, r_px: np.ndarray
) -> np.ndarray:
    """Return the rendered dome height above the rim, in px, at distances `r_px` (px) from the axis."""
    r_table = np.asarray(radius_m, dtype=float) / metres_per_pixel
    h_table = np.asarray(deflection_m, dtype=float) / metres_per_pixel
    return np.interp(np.abs(np.asarray(r_px, dtype=float)), r_table, h_table, right=0.0)


def render_side_view(
    radius_m: np.ndarray,
    deflection_m: np.ndarray,
    *,
    pipe_radius_m: float,
    metres_per_pixel: float,
    size_px: tuple[int, int] = (CAMERA_WIDTH_PX, CAMERA_HEIGHT_PX),
    rim_row_px: float | None = None,
    centre_col_px: float | None = None,
    tilt_rad: float = 0.0,
    noise_std: float = DEFAULT_NOISE_STD,
    blur_px: float = DEFAULT_BLUR_PX,
    lighting: Lighting = "uniform",
    background: float | str | np.ndarray = 200.0,
    dome_level: float = 40.0,
    wall_level: float = 95.0,
    bore_level: float = 150.0,
    highlight: float = 90.0,
    pipe_outer_radius_m: float | None = None,
    jpeg_quality: int | None = None,
    clutter: int = 0,
    pipe: Pipe = "opaque",
    cut_line: CutLine = "none",
    cut_line_px: float = 1.5,
    rng: np.random.Generator | None = None,
    size: tuple[int, int] | None = None,
    noise: float | None = None,
    blur: float | None = None,
) -> np.ndarray:
    """Return one grayscale uint8 frame (h, w) of the dome profile delta(r) seen from the side.

    radius_m, deflection_m: the profile, r from 0 to pipe_radius_m (m), delta >= 0 (m);
    beyond the last radius the membrane lies on the rim. metres_per_pixel: scale (m/px).
    size_px: (width, height). rim_row_px / centre_col_px: where the rim crosses the dome's
    axis (default 0.72 h and w / 2). tilt_rad: rim angle (y grows with x for tilt > 0).
    noise_std: Gaussian noise, grey levels. blur_px: Gaussian optical blur sigma, px.
    lighting: "uniform", "gradient" (left-to-right falloff) or "vignette".
    background: a grey level, "texture" (smooth random blotches), or an array (h, w) of
    grey levels (a fixed backdrop: see `textured_background`). highlight: peak of the
    specular spot on the dome, grey levels. jpeg_quality: compress and decode (1-100).
    clutter: number of random shapes placed beside the pipe, away from the dome.
    pipe: "opaque" (dark walls around a lighter bore) or "transparent" (water-filled
    acrylic: the backdrop shows through, inverted, halved and dimmed, darker towards the
    outer edges). cut_line: the pipe's cut top as a thin "bright" or "dark" line of
    cut_line_px centred on the rim (the rim is its centre line), or "none".
    `size`, `noise`, `blur` are the spellings of docs/INTERFACES.md, same meaning.
    """
    noise_std = noise if noise is not None else noise_std
    rng = rng if rng is not None else np.random.default_rng()
    clean = render_clean(
        radius_m,
        deflection_m,
        pipe_radius_m=pipe_radius_m,
        metres_per_pixel=metres_per_pixel,
        size_px=size_px,
        rim_row_px=rim_row_px,
        centre_col_px=centre_col_px,
        tilt_rad=tilt_rad,
        blur_px=blur_px,
        lighting=lighting,
        background=background,
        dome_level=dome_level,
        wall_level=wall_level,
        bore_level=bore_level,
        highlight=highlight,
        pipe_outer_radius_m=pipe_outer_radius_m,
        clutter=clutter,
        pipe=pipe,
        cut_line=cut_line,
        cut_line_px=cut_line_px,
        rng=rng,
        size=size,
        blur=blur,
    )
    return expose(clean, noise_std=noise_std, jpeg_quality=jpeg_quality, rng=rng)


def render_clean(
    radius_m: np.ndarray,
    deflection_m: np.ndarray,
    *,
    pipe_radius_m: float,
    metres_per_pixel: float,
    size_px: tuple[int, int] = (CAMERA_WIDTH_PX, CAMERA_HEIGHT_PX),
    rim_row_px: float | None = None,
    centre_col_px: float | None = None,
    tilt_rad: float = 0.0,
    blur_px: float = DEFAULT_BLUR_PX,
    lighting: Lighting = "uniform",
    background: float | str | np.ndarray = 200.0,
    dome_level: float = 40.0,
    wall_level: float = 95.0,
    bore_level: float = 150.0,
    highlight: float = 90.0,
    pipe_outer_radius_m: float | None = None,
    clutter: int = 0,
    pipe: Pipe = "opaque",
    cut_line: CutLine = "none",
    cut_line_px: float = 1.5,
    rng: np.random.Generator | None = None,
    size: tuple[int, int] | None = None,
    blur: float | None = None,
    rows: tuple[int, int] | None = None,
    cut_line_level: float | None = None,
) -> np.ndarray:
    """Return the scene before the sensor (float32 grey levels, blurred, lit): see `render_side_view`.

    The parts of a frame that do not change between frames of one state; `expose` adds
    each frame's own noise and compression. `rows` (r0, r1): only those rows of the frame,
    drawn as in the whole frame, then blurred on their own: within `blur_margin_px` of an
    edge of the window that is not the frame's they differ from the whole frame's (a
    camera pastes only the rows inside). Not with a random background or clutter.
    `cut_line_level`: the cut line's grey level (default `cut_line_grey` of the backdrop).
    """
    width_px, height_px = size if size is not None else size_px
    blur_px = blur if blur is not None else blur_px
    if not (metres_per_pixel > 0 and math.isfinite(metres_per_pixel)):
        raise ValueError(f"metres_per_pixel {metres_per_pixel!r} must be positive")
    if not (pipe_radius_m > 0 and math.isfinite(pipe_radius_m)):
        raise ValueError(f"pipe_radius_m {pipe_radius_m!r} must be positive")
    if lighting not in LIGHTINGS:
        raise ValueError(f"lighting {lighting!r} is not one of {LIGHTINGS}")
    if pipe not in PIPES or cut_line not in CUT_LINES:
        raise ValueError(f"pipe {pipe!r} / cut_line {cut_line!r}: one of {PIPES} / {CUT_LINES}")
    if not (0.0 < cut_line_px < 100.0):
        raise ValueError(f"cut_line_px {cut_line_px!r} must lie in (0, 100)")
    rng = rng if rng is not None else np.random.default_rng()
    a_px = pipe_radius_m / metres_per_pixel
    outer_px = _outer_radius_m(pipe_radius_m, pipe_outer_radius_m) / metres_per_pixel
    cx = width_px / 2.0 if centre_col_px is None else float(centre_col_px)
    cy = _rim_row_px(height_px, rim_row_px)

    row0, row1 = (0, height_px) if rows is None else rows
    if not (0 <= row0 < row1 <= height_px):
        raise ValueError(f"rows {rows!r} are not a window of the frame's {height_px} rows")
    if rows is not None and (isinstance(background, str) or clutter):
        raise ValueError("rows: not with a random background or clutter (drawn for the whole frame)")
    full_background = None
    if isinstance(background, np.ndarray) and rows is not None:
        if background.shape != (height_px, width_px):
            raise ValueError(f"background of shape {background.shape} is not the frame's {(height_px, width_px)}")
        full_background, background = background, background[row0:row1]
    cy -= row0  # the window's own rows: every coordinate is relative to the rim
    height_table, inv_norm_table = _profile_tables(radius_m, deflection_m, metres_per_pixel, a_px)
    image = _background(background, width_px, row1 - row0, rng)
    if clutter:
        image = _add_clutter(image, clutter, cx, outer_px, cy, rng)
    if full_background is None and cut_line == "bright" and cut_line_level is None:
        full_background = image.copy()  # the backdrop before the object: the line's reference
    levels = _Levels(dome_level, wall_level, bore_level, highlight)
    backdrop = image.copy() if pipe == "transparent" else None
    _draw_object(image, height_table, inv_norm_table, a_px, outer_px, cx, cy, tilt_rad, levels, backdrop)
    if cut_line != "none":
        if cut_line_level is None:  # bright: 50 above the backdrop's median (the whole frame's, not a window's)
            cut_line_level = cut_line_grey(cut_line, full_background if full_background is not None else image)
        _draw_cut_line(image, outer_px, cx, cy, tilt_rad, cut_line_px, cut_line_level)
    light = _illumination(lighting, width_px, height_px)
    image *= light[row0:row1] if isinstance(light, np.ndarray) else light
    if blur_px > 0:
        image = cv2.GaussianBlur(image, (0, 0), sigmaX=float(blur_px))
    return image


class NoiseBank:
    """Unit normal sensor noise for many frames of one size, drawn once.

    Each frame takes the window of a field `margin_px` larger than the frame at an offset
    drawn from `rng`. Two frames at different offsets see independent values at every
    pixel (each pixel maps to a different field position), so an average of frames loses
    noise as with fresh draws; two frames share their noise only at equal offsets (one
    chance in margin_px^2 = 4096 per pair). A window costs ~0.4 ms where a fresh
    1280x960 draw costs ~6 ms: the simulated camera's largest cost per frame.
    """

    def __init__(self, shape: tuple[int, int], rng: np.random.Generator, margin_px: int = 64, std: float = 1.0) -> None:
        self.shape = shape
        self.margin_px = margin_px
        self.std = float(std)  # the field is scaled once: a frame is then one saturating add
        self._field = rng.standard_normal((shape[0] + margin_px, shape[1] + margin_px), dtype=np.float32)
        if self.std != 1.0:
            self._field *= np.float32(self.std)

    def window(self, rng: np.random.Generator) -> np.ndarray:
        """Return one frame's normal noise of std `std` (a view of the field), float32."""
        row, col = (int(v) for v in rng.integers(0, self.margin_px, size=2))
        return self._field[row : row + self.shape[0], col : col + self.shape[1]]


def expose(
    clean: np.ndarray,
    *,
    noise_std: float,
    jpeg_quality: int | None,
    rng: np.random.Generator,
    work: np.ndarray | None = None,
    noise: NoiseBank | None = None,
) -> np.ndarray:
    """Return one uint8 frame of a `render_clean` scene: its own sensor noise, then JPEG if asked.

    `work`: a float32 array of the frame's shape to use as scratch (a camera keeps one, so
    that a frame costs no allocation of its own). `noise`: a bank of the frame's shape to
    take the noise from (a camera keeps one); without it the noise is drawn afresh.
    """
    image: np.ndarray = work if work is not None and work.shape == clean.shape else np.empty(clean.shape, np.float32)
    if noise_std > 0 and noise is not None and noise.shape == clean.shape and noise.std == noise_std:
        # one pass: the sum rounded to nearest and saturated at 0 and 255 (as the steps below)
        frame = np.asarray(cv2.add(clean, noise.window(rng), dtype=cv2.CV_8U))
        return _jpeg(frame, jpeg_quality)
    if noise_std > 0 and noise is not None and noise.shape == clean.shape:
        cv2.scaleAdd(noise.window(rng), float(noise_std) / noise.std, clean, dst=image)
    elif noise_std > 0:
        # cv2.randn is ~7x faster than numpy's normals; seed it from `rng` to stay reproducible.
        cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
        cv2.randn(image, np.zeros(1), np.full(1, float(noise_std)))
        cv2.add(image, clean, dst=image, dtype=cv2.CV_32F)
    else:
        image[...] = clean
    cv2.max(image, 0.0, dst=image)
    frame = np.asarray(cv2.convertScaleAbs(image))  # round to nearest, saturate at 255
    return _jpeg(frame, jpeg_quality)


def _jpeg(frame: np.ndarray, quality: int | None) -> np.ndarray:
    """Return `frame` through JPEG at `quality` (None: as it is)."""
    if quality is None:
        return frame
    ok, encoded = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    decoded = cv2.imdecode(encoded, cv2.IMREAD_GRAYSCALE) if ok else None
    if decoded is None:
        raise RuntimeError("JPEG encoding failed")
    return np.asarray(decoded)


def _outer_radius_m(pipe_radius_m: float, pipe_outer_radius_m: float | None) -> float:
    return pipe_outer_radius_m if pipe_outer_radius_m is not None else 1.2 * pipe_radius_m


RIM_ROW_SHARE = 0.72  # the rim's row, as a share of the frame's height, unless one is given


def _rim_row_px(height_px: int, rim_row_px: float | None) -> float:
    return RIM_ROW_SHARE * height_px if rim_row_px is None else float(rim_row_px)


def dome_rows(
    apex_px: float,
    *,
    pipe_radius_m: float,
    metres_per_pixel: float,
    height_px: int,
    tilt_rad: float = 0.0,
    cut_line_px: float = 1.5,
    rim_row_px: float | None = None,
    pipe_outer_radius_m: float | None = None,
) -> tuple[int, int]:
    """Return the rows (r0, r1) of a frame that a dome of apex `apex_px` and the rim band can
    touch, before the blur: outside them a scene does not depend on the profile (above:
    background; below: the pipe), so two states' scenes differ only inside both's rows."""
    outer_px = _outer_radius_m(pipe_radius_m, pipe_outer_radius_m) / metres_per_pixel
    cy = _rim_row_px(height_px, rim_row_px)
    tan_t = abs(math.tan(tilt_rad))
    reach = outer_px + 4.0  # as _draw_object's object box; the cut line's band is inside it
    top = math.floor(cy - (max(apex_px, 0.0) + 4.0) / math.cos(tilt_rad) - reach * tan_t) - 1
    bottom = math.ceil(cy + 4.0 + cut_line_px + reach * tan_t) + 2
    return max(0, top), min(height_px, bottom)


def cut_line_grey(cut_line: CutLine, backdrop: np.ndarray | float) -> float:
    """Return the cut line's grey level: "bright" 50 above the backdrop's median (at most 250),
    "dark" 55."""
    if cut_line == "bright":
        return min(float(np.median(backdrop)) + 50.0, 250.0)
    return 55.0


def blur_margin_px(blur_px: float) -> int:
    """Return the rows (px) beyond which a Gaussian blur of sigma `blur_px` does not reach.

    OpenCV's kernel for float images spans 8 sigma + 1 (odd); its half-width, plus one.
    """
    if not blur_px > 0:
        return 0
    size = int(round(blur_px * 8.0 + 1.0)) | 1
    return size // 2 + 1


def _profile_tables(
    radius_m: np.ndarray, deflection_m: np.ndarray, metres_per_pixel: float, a_px: float
) -> tuple[np.ndarray, np.ndarray]:
    """Tabulate the silhouette top's height (px) on |u| with step _TABLE_STEP_PX, and
    1 / sqrt(1 + slope^2), which turns a height difference into a distance to the edge."""
    r_px = np.asarray(radius_m, dtype=float) / metres_per_pixel
    h_px = np.asarray(deflection_m, dtype=float) / metres_per_pixel
    if r_px.shape != h_px.shape or r_px.ndim != 1 or r_px.size < 2:
        raise ValueError("radius_m and deflection_m must be 1-D arrays of the same length >= 2")
    if not (np.all(np.isfinite(h_px)) and np.all(np.diff(r_px) > 0)):
        raise ValueError("the profile must be finite with radius_m increasing")
    # Sample at pixel-table nodes' centres so that a lookup by floor() is centred.
    nodes = (np.arange(int((a_px + 4.0) / _TABLE_STEP_PX) + 2) + 0.5) * _TABLE_STEP_PX
    height = np.interp(nodes, r_px, np.maximum(h_px, 0.0), right=0.0)
    height[nodes > a_px] = 0.0
    slope = np.gradient(height, _TABLE_STEP_PX)
    return height.astype(np.float32), (1.0 / np.sqrt(1.0 + slope * slope)).astype(np.float32)


@dataclass(frozen=True)
class _Levels:
    """Grey levels of the scene's parts (before lighting)."""

    dome: float
    wall: float
    bore: float
    highlight: float


def _draw_object(
    image: np.ndarray,
    height_table: np.ndarray,
    inv_norm_table: np.ndarray,
    a_px: float,
    outer_px: float,
    cx: float,
    cy: float,
    tilt_rad: float,
    levels: _Levels,
    backdrop: np.ndarray | None = None,
) -> None:
    """Draw the pipe and the dome into `image` (float32, in place), anti-aliased.

    backdrop: the frame before the object, for a transparent pipe (None: opaque walls).

    Only the object's columns are touched, and the per-pixel profile lookup is done only
    in the band of rows that holds the rim and the dome; below it, the pipe depends on u.
    """
    height_px, width_px = image.shape
    apex_px = float(height_table.max())
    tan_t = abs(math.tan(tilt_rad))
    reach = outer_px + 4.0
    # Tilted, the object leans sideways by its height above the rim (the dome) or below it
    # (the pipe, down to the frame's bottom row): the box of columns holds both.
    lean_px = max(apex_px + 4.0, height_px - cy) * tan_t
    c0 = max(0, int(math.floor(cx - reach - lean_px)))
    c1 = min(width_px, int(math.ceil(cx + reach + lean_px)) + 1)
    r0 = max(0, int(math.floor(cy - (apex_px + 4.0) / math.cos(tilt_rad) - reach * tan_t)))
    r1 = min(height_px, int(math.ceil(cy + 4.0 + reach * tan_t)) + 1)
    if c0 >= c1:
        return
    # Rows wholly above the rim (v > 1 everywhere) hold only background and membrane.
    r_split = min(max(r0, int(math.floor(cy - 1.5 - reach * tan_t))), r1)
    if r0 < r_split:
        band = image[r0:r_split, c0:c1]
        u, v = _rim_coordinates(c0, c1, r0, r_split, cx, cy, tilt_rad)
        index = _table_index(u, height_table.size)
        cover = np.clip(0.5 + (height_table[index] - v) * inv_norm_table[index], 0.0, 1.0)
        dome = levels.dome + _highlight(u, v, a_px, apex_px, levels.highlight)
        band += (dome - band) * cover
    if r_split < r1:
        band = image[r_split:r1, c0:c1]
        u, v = _rim_coordinates(c0, c1, r_split, r1, cx, cy, tilt_rad)
        abs_u = np.abs(u)
        index = _table_index(u, height_table.size)
        dist_side = outer_px - abs_u
        dist_top = (height_table[index] - v) * inv_norm_table[index]
        cover = np.clip(0.5 + np.minimum(dist_top, dist_side), 0.0, 1.0)
        # The pixel's area below the rim line is pipe; the rest of the object is membrane.
        cover_pipe = np.clip(0.5 - v, 0.0, 1.0) * np.clip(0.5 + dist_side, 0.0, 1.0)
        cover_dome = np.clip(cover - cover_pipe, 0.0, 1.0)
        pipe = _pipe_view(abs_u, u, a_px, outer_px, cx, levels, backdrop, r_split, r1, c0, c1)
        dome = levels.dome + _highlight(u, v, a_px, apex_px, levels.highlight)
        band += (pipe - band) * cover_pipe + (dome - band) * cover_dome
    if r1 < height_px:
        below = image[r1:, c0:c1]
        u, _ = _rim_coordinates(c0, c1, r1, height_px, cx, cy, tilt_rad)
        abs_u = np.abs(u)
        cover = np.clip(0.5 + (outer_px - abs_u), 0.0, 1.0)
        below += (_pipe_view(abs_u, u, a_px, outer_px, cx, levels, backdrop, r1, height_px, c0, c1) - below) * cover


def _pipe_view(
    abs_u: np.ndarray,
    u: np.ndarray,
    a_px: float,
    outer_px: float,
    cx: float,
    levels: _Levels,
    backdrop: np.ndarray | None,
    r0: int,
    r1: int,
    c0: int,
    c1: int,
) -> np.ndarray:
    """Grey level seen through the pipe in rows r0:r1, cols c0:c1: opaque walls and bore, or,
    for a transparent water-filled pipe, the backdrop inverted and halved about the axis
    (a water cylinder's lens), dimmed by 12 % and darker towards the outer edges (grazing
    reflection)."""
    if backdrop is None:
        return _pipe_level(abs_u, a_px, levels)
    seen = np.clip(np.rint(cx - 0.5 * u).astype(np.int64), 0, backdrop.shape[1] - 1)
    rows = np.arange(r0, r1)[:, None]
    view = backdrop[rows, seen] if seen.ndim == 2 else backdrop[rows, seen[None, :]]
    edge = np.clip(abs_u / np.float32(outer_px), 0.0, 1.0) ** 8
    return (view * (np.float32(0.88) - np.float32(0.7) * edge)).astype(np.float32)


def _draw_cut_line(
    image: np.ndarray, outer_px: float, cx: float, cy: float, tilt_rad: float, width_px: float, level: float
) -> None:
    """Draw the pipe's cut top: a band of width_px centred on the rim line, |u| <= outer_px, in front."""
    height_px, width = image.shape
    tan_t = abs(math.tan(tilt_rad))
    c0 = max(0, int(math.floor(cx - outer_px - 2.0)))
    c1 = min(width, int(math.ceil(cx + outer_px + 2.0)) + 1)
    reach = width_px + 2.0 + outer_px * tan_t
    r0, r1 = max(0, int(math.floor(cy - reach))), min(height_px, int(math.ceil(cy + reach)) + 1)
    if c0 >= c1 or r0 >= r1:
        return
    u, v = _rim_coordinates(c0, c1, r0, r1, cx, cy, tilt_rad)
    cover = np.clip(0.5 + 0.5 * width_px - np.abs(v), 0.0, 1.0) * np.clip(0.5 + outer_px - np.abs(u), 0.0, 1.0)
    band = image[r0:r1, c0:c1]
    band += (np.float32(level) - band) * cover.astype(np.float32)


def textured_background(
    size_px: tuple[int, int], grey: float, texture_grey: float, texture_px: float, rng: np.random.Generator
) -> np.ndarray:
    """Return a fixed backdrop (float32, h x w): `grey` +- texture_grey, blotches of about texture_px."""
    width_px, height_px = size_px
    step = max(float(texture_px), 1.0)
    coarse = rng.uniform(-texture_grey, texture_grey, (int(height_px / step) + 3, int(width_px / step) + 3))
    field = cv2.resize(coarse.astype(np.float32), None, fx=step, fy=step, interpolation=cv2.INTER_LINEAR)
    return np.float32(grey) + np.ascontiguousarray(field[:height_px, :width_px])


def _table_index(u: np.ndarray, size: int) -> np.ndarray:
    """Index into the profile tables for along-rim positions u (px)."""
    return np.minimum((np.abs(u) * np.float32(1.0 / _TABLE_STEP_PX)).astype(np.int32), size - 1)


def _pipe_level(abs_u: np.ndarray, a_px: float, levels: _Levels) -> np.ndarray:
    """Grey level of the pipe seen from the side: the bore between the walls."""
    cover_wall = np.clip(0.5 + (abs_u - np.float32(a_px)), 0.0, 1.0)
    return levels.bore + np.float32(levels.wall - levels.bore) * cover_wall


def _rim_coordinates(
    c0: int, c1: int, r0: int, r1: int, cx: float, cy: float, tilt_rad: float
) -> tuple[np.ndarray, np.ndarray]:
    """Return (u, v) of the pixel centres in rows r0:r1, cols c0:c1: along the rim and height above it, px."""
    x = (np.arange(c0, c1, dtype=np.float32) + np.float32(0.5 - cx))[None, :]
    y = (np.arange(r0, r1, dtype=np.float32) + np.float32(0.5 - cy))[:, None]
    shape = (r1 - r0, c1 - c0)
    if tilt_rad == 0.0:
        return np.broadcast_to(x, shape), np.broadcast_to(-y, shape)
    c, s = np.float32(math.cos(tilt_rad)), np.float32(math.sin(tilt_rad))
    return x * c + y * s, x * s - y * c


def _highlight(u: np.ndarray, v: np.ndarray, a_px: float, apex_px: float, peak: float) -> np.ndarray | np.float32:
    """Return a specular spot on the dome's upper left (grey levels), clear of its upper edge.

    The Gaussian is evaluated only on the rows and columns of the band within 5 sigma
    of its centre (beyond, it is below 4e-6 of its peak); elsewhere it is zero.
    """
    if peak == 0.0 or apex_px < 4.0:
        return np.float32(0.0)
    u0, v0 = -0.3 * a_px, 0.45 * apex_px
    sigma = 0.12 * min(a_px, apex_px)
    near = (np.abs(u - np.float32(u0)) < 5 * sigma) & (np.abs(v - np.float32(v0)) < 5 * sigma)
    rows, cols = np.flatnonzero(near.any(axis=1)), np.flatnonzero(near.any(axis=0))
    spot = np.zeros(u.shape, dtype=np.float32)
    if rows.size == 0 or cols.size == 0:
        return spot
    box = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
    du = (u[box] - np.float32(u0)) * np.float32(1.0 / sigma)
    dv = (v[box] - np.float32(v0)) * np.float32(1.0 / sigma)
    spot[box] = np.float32(peak) * np.exp(np.float32(-0.5) * (du * du + dv * dv))
    return spot


def _background(
    background: float | str | np.ndarray, width_px: int, height_px: int, rng: np.random.Generator
) -> np.ndarray:
    """Return the background grey levels (float32, h x w)."""
    if isinstance(background, np.ndarray):
        if background.shape != (height_px, width_px):
            raise ValueError(f"background of shape {background.shape} is not the frame's {(height_px, width_px)}")
        return background.astype(np.float32, copy=True)
    if isinstance(background, str):
        if background != "texture":
            raise ValueError(f"background {background!r}: a grey level or 'texture'")
        coarse = rng.uniform(-30.0, 30.0, size=(height_px // 40 + 2, width_px // 40 + 2)).astype(np.float32)
        blotches = cv2.resize(coarse, (width_px, height_px), interpolation=cv2.INTER_CUBIC)
        return 195.0 + blotches
    return np.full((height_px, width_px), float(background), dtype=np.float32)


def _add_clutter(
    back: np.ndarray, count: int, cx: float, outer_px: float, rim_row_px: float, rng: np.random.Generator
) -> np.ndarray:
    """Draw `count` random rectangles and discs beside the pipe, above the rim, clear of the dome."""
    height_px, width_px = back.shape
    margin_px = 0.15 * outer_px + 20.0
    left_end = cx - outer_px - margin_px
    right_start = cx + outer_px + margin_px
    for _ in range(count):
        size_px = float(rng.uniform(10.0, 60.0))
        side_left = rng.random() < 0.5
        low, high = (0.0, left_end - size_px) if side_left else (right_start + size_px, width_px - 1.0)
        if high <= low:
            continue
        x = int(rng.uniform(low, high))
        y = int(rng.uniform(size_px, max(size_px + 1.0, rim_row_px - size_px)))
        level = float(rng.uniform(20.0, 250.0))
        if rng.random() < 0.5:
            cv2.circle(back, (x, y), int(size_px / 2), level, -1, lineType=cv2.LINE_AA)
        else:
            half = int(size_px / 2)
            cv2.rectangle(back, (x - half, y - half), (x + half, y + half), level, -1)
    return back


def _illumination(lighting: str, width_px: int, height_px: int) -> np.ndarray | np.float32:
    """Return the multiplicative lighting field (float32) for `lighting`."""
    if lighting == "uniform":
        return np.float32(1.0)
    x = np.linspace(0.0, 1.0, width_px, dtype=np.float32)[None, :]
    y = np.linspace(0.0, 1.0, height_px, dtype=np.float32)[:, None]
    if lighting == "gradient":
        return (0.6 + 0.4 * x) * (0.9 + 0.1 * y)
    r2 = (2 * x - 1) ** 2 + (2 * y - 1) ** 2
    return 1.0 - 0.25 * r2
