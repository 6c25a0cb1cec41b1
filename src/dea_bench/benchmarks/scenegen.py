"""Synthetic photographs of the real bench, with their exact truth, for testing the vision.

Independent of the simulated camera (`dea_bench.simulators.scene`) by construction: no
code is shared and the drawing method differs. Here every region is rasterised by exact
vertical intervals: along each of 8 sub-columns per pixel column, the scene is a stack of
intervals in y (background | dome | cut line | pipe), and a pixel's coverage of each is
the exact length of the interval inside it, averaged over the sub-columns. The pipe is
drawn by tracing rays through a water-filled acrylic cylinder (Snell and Fresnel at its
four surfaces), so the backdrop shows through it shifted, inverted and dimmed. It lives
in the package (not under tests/) so that an installed `dea-bench benchmark vision` has it.

What can be switched on (each alone or together, see `View`): the transparent pipe, the
pipe's cut top as a thin bright or dark line, a specular highlight on the dome, a
transparent margin where the grease stops short of the clamp, backdrops (painted wall,
paper, diffuser, low-frequency texture), tubing and a reservoir beside the pipe, light
from one side, vignetting, exposure, blur, noise, JPEG, colour. The dome's shapes are
published ones: a spherical cap, the corrected simply-supported plate shape
(1 - rho^2)(1 - (1 + nu)/(5 + nu) rho^2), and the neo-Hookean membrane of `dea_bench.model`.

Geometry: image x right, y down; pixel (row j, col i) covers [i, i + 1) x [j, j + 1).
Scene coordinates (u, v) px: u along the rim from the dome's axis, v up from the rim line
(the clamp plane, where the membrane is clamped = the centre line of the cut top):
    u = (x - cx) cos t + (y - cy) sin t,   v = (x - cx) sin t - (y - cy) cos t,
so the rim is y = cy + (x - cx) tan t (t > 0: descends to the right). The dome occupies
0 <= v <= h(|u|), |u| <= a; its truth apex is h(0) px above the rim line.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import cv2
import numpy as np

SHAPES = ("cap", "plate", "neo-hookean")
BACKDROPS = ("plain", "wall", "paper", "diffuser", "texture")
CUT_LINES = ("none", "bright", "dark")
PIPES = ("transparent", "opaque")

N_ACRYLIC = 1.49
N_WATER = 1.333
_SUB = 8  # sub-columns per pixel column
_CLEAR_MEMBRANE = 0.9  # a transparent PDMS margin dims the backdrop behind it this much
_POISSON = 0.5


@dataclass(frozen=True)
class View:
    """One camera view of the bench; every phenomenon has an off setting.

    Sizes in px are at this view's resolution. span: the pipe's inner diameter as a
    fraction of the frame width (sets metres_per_pixel). rim_row, centre_col: where the
    rim crosses the dome's axis, as fractions of the frame height and width.
    """

    width_px: int = 1280
    height_px: int = 960
    pipe_radius_m: float = 12e-3
    wall_m: float = 2.5e-3
    span: float = 0.45
    apex_m: float = 6e-3
    shape: str = "cap"
    dome: bool = True  # False: the membrane lies flat on the rim (zero pressure)
    membrane_m: float = 100e-6  # the flat membrane's thickness (with its grease)
    rim_row: float = 0.7
    centre_col: float = 0.5
    tilt_rad: float = 0.0
    pipe: str = "transparent"
    screen_m: float = 0.08  # backdrop distance behind the pipe's axis (refraction)
    cut_line: str = "none"
    cut_line_px: float = 1.5
    highlight: float = 0.0  # share of the dome's area under the specular highlight
    margin_m: float = 0.0  # transparent membrane between the grease's edge and the clamp
    backdrop: str = "plain"
    backdrop_grey: float = 190.0
    texture_grey: float = 8.0  # texture amplitude (+-), grey levels
    texture_px: float = 8.0  # texture correlation length, px
    objects: bool = False  # tubing and a reservoir beside the pipe
    side_light: float = 0.0  # light falloff across the frame, 0..1 (from a random side)
    vignetting: float = 0.0  # brightness lost in the corners, 0..1
    exposure: float = 1.0
    dome_grey: float = 32.0
    noise_std: float = 1.5
    blur_px: float = 0.9
    jpeg_quality: int | None = None
    color: bool = False

    @property
    def metres_per_pixel(self) -> float:
        """Return the scale, m/px: the inner diameter spans `span` of the width."""
        return 2.0 * self.pipe_radius_m / (self.span * self.width_px)

    def check(self) -> None:
        """Raise ValueError naming the first setting out of range."""
        for name, allowed in (("shape", SHAPES), ("backdrop", BACKDROPS), ("cut_line", CUT_LINES), ("pipe", PIPES)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} {getattr(self, name)!r} is not one of {allowed}")
        if not (self.width_px >= 16 and self.height_px >= 16):
            raise ValueError(f"size {self.width_px}x{self.height_px} is too small")
        if not (0.0 < self.apex_m < self.pipe_radius_m and 0.0 < self.span):
            raise ValueError("apex_m must lie in (0, pipe_radius_m) and span must be positive")
        if not (0.0 <= self.margin_m < 0.5 * self.pipe_radius_m):
            raise ValueError(f"margin_m {self.margin_m!r} out of range")


@dataclass(frozen=True)
class Truth:
    """What the frame shows, exactly (px unless named otherwise; image coordinates)."""

    apex_px: float
    apex_x_px: float
    apex_y_px: float
    rim_row_px: float  # the rim line's row at the frame's middle column
    tilt_rad: float
    metres_per_pixel: float
    apex_m: float
    pipe_radius_px: float
    pipe_outer_radius_px: float
    pipe_edges_x_px: tuple[float, float]  # the pipe's outer silhouette, at the rim
    bore_edges_x_px: tuple[float, float] | None  # the bore's apparent edges, when seen
    footprint_px: float
    expected_quality: str
    view: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """Return a JSON-ready dict."""
        out = asdict(self)
        out["pipe_edges_x_px"] = list(self.pipe_edges_x_px)
        out["bore_edges_x_px"] = list(self.bore_edges_x_px) if self.bore_edges_x_px else None
        return out


# ---- the dome's shape -------------------------------------------------------------------


def dome_height(shape: str, radius_px: float, apex_px: float, abs_u: np.ndarray) -> np.ndarray:
    """Return the dome's height (px) above the rim at |u| (px); 0 beyond the clamp."""
    rho = np.clip(np.asarray(abs_u, dtype=np.float64) / radius_px, 0.0, 1.0)
    if shape == "cap":
        sphere = (radius_px**2 + apex_px**2) / (2.0 * apex_px)
        height = np.sqrt(np.maximum(sphere**2 - (rho * radius_px) ** 2, 0.0)) - (sphere - apex_px)
    elif shape == "plate":
        k = (1.0 + _POISSON) / (5.0 + _POISSON)
        height = apex_px * (1.0 - rho**2) * (1.0 - k * rho**2)
    else:
        rho_table, shape_table = _neo_hookean_shape(round(apex_px / radius_px, 2))
        height = apex_px * np.interp(rho, rho_table, shape_table)
    return np.where(np.asarray(abs_u) <= radius_px, np.maximum(height, 0.0), 0.0)


@functools.lru_cache(maxsize=8)
def _neo_hookean_shape(apex_over_radius: float) -> tuple[np.ndarray, np.ndarray]:
    """The neo-Hookean membrane's shape delta(rho)/delta(0) at the pressure that gives this apex.

    From `dea_bench.model` (the shooting solve), on the paper's membrane; the pressure is
    found by bisection on the apex (the shape depends on the apex / radius only, at V = 0).
    """
    from dea_bench.model import Membrane, predict

    membrane = Membrane(radius_m=16e-3, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
    target_m = apex_over_radius * membrane.radius_m
    low_pa, high_pa = 50.0, 3000.0
    for _ in range(30):
        middle_pa = 0.5 * (low_pa + high_pa)
        apex_m = predict(membrane, middle_pa, model="neo-hookean-full").apex_deflection_m
        if apex_m is not None and apex_m < target_m:
            low_pa = middle_pa
        else:
            high_pa = middle_pa
    prediction = predict(membrane, low_pa, model="neo-hookean-full", profile_points=400)
    radius_m, deflection_m = np.asarray(prediction.radius_m), np.asarray(prediction.deflection_m)
    return radius_m / membrane.radius_m, deflection_m / deflection_m[0]


# ---- the pipe's optics ------------------------------------------------------------------


def _fresnel(n1: float, n2: float, cos_i: np.ndarray, cos_t: np.ndarray) -> np.ndarray:
    """Unpolarised reflectance of an interface n1 -> n2."""
    rs = (n1 * cos_i - n2 * cos_t) / np.maximum(n1 * cos_i + n2 * cos_t, 1e-12)
    rp = (n2 * cos_i - n1 * cos_t) / np.maximum(n2 * cos_i + n1 * cos_t, 1e-12)
    return 0.5 * (rs * rs + rp * rp)


def pipe_optics(u_px: np.ndarray, inner_px: float, outer_px: float, screen_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Return (u seen on the backdrop, transmission) for rays through the pipe at u (px).

    An orthographic ray at impact parameter b = |u| enters the acrylic (n 1.49), meets
    the water (n 1.333) if b / n_acrylic < inner radius, and leaves symmetrically; its
    deviation D = 2 sum(theta_in - theta_out) over the entering interfaces. The backdrop
    at screen_px behind the axis is seen at u - sign(u) screen tan D (inverted when the
    water lens focuses in front of it). Rays that meet the water beyond its critical
    angle are totally reflected inside the wall: a darker band.
    """
    b = np.minimum(np.abs(u_px), outer_px * (1.0 - 1e-9))
    sin1 = b / outer_px
    sin2 = sin1 / N_ACRYLIC
    cos1, cos2 = np.sqrt(1.0 - sin1**2), np.sqrt(1.0 - sin2**2)
    reflect1 = _fresnel(1.0, N_ACRYLIC, cos1, cos2)
    deviation = 2.0 * (np.arcsin(sin1) - np.arcsin(sin2))
    transmission = (1.0 - reflect1) ** 2
    depth = b / N_ACRYLIC  # the ray's closest approach to the axis inside the acrylic
    meets_water = depth < inner_px
    sin3 = np.where(meets_water, depth / inner_px, 0.0)
    sin4 = sin3 * N_ACRYLIC / N_WATER
    total = meets_water & (sin4 >= 1.0)
    through = meets_water & ~total
    sin4c = np.minimum(sin4, 1.0)
    cos3, cos4 = np.sqrt(1.0 - sin3**2), np.sqrt(1.0 - sin4c**2)
    reflect2 = _fresnel(N_ACRYLIC, N_WATER, cos3, cos4)
    deviation = np.where(through, deviation + 2.0 * (np.arcsin(sin3) - np.arcsin(sin4c)), deviation)
    transmission = np.where(through, transmission * (1.0 - reflect2) ** 2, transmission)
    transmission = np.where(total, 0.4 * transmission, transmission)
    deviation = np.where(total, deviation + 0.6, deviation)  # reflected off the water: seen far aside
    seen = np.sign(u_px) * (b - screen_px * np.tan(np.clip(deviation, -1.2, 1.2)))
    return seen, transmission


def bore_edges_px(inner_px: float, outer_px: float) -> float | None:
    """Return the bore's apparent half-width (px) through the wall, or None when not seen.

    The water is seen for impact parameters below n_water * inner radius; when that
    reaches the outer surface (thin walls), the whole pipe looks like water.
    """
    edge = N_WATER * inner_px
    return edge if edge < outer_px else None


# ---- exact vertical-interval rasterisation ------------------------------------------------


def _cover_above(y: np.ndarray, j0: int, rows: int, weights: np.ndarray) -> np.ndarray:
    """Return per row j0 .. j0 + rows and column the weighted sub-column sum of |[j, j + 1) above y|.

    y, weights: (cols, _SUB). A row j is covered above y by clip(y - j, 0, 1): 1 for
    j <= floor(y) - 1, frac(y) for j = floor(y). Summed over sub-columns with two
    histograms (whole rows by a reverse cumulative sum, the fractional row directly).
    """
    cols = y.shape[0]
    whole = np.floor(y)
    frac = y - whole
    rel = whole.astype(np.int64) - j0
    col = np.broadcast_to(np.arange(cols)[:, None], y.shape)
    full_index = np.clip(rel, 0, rows) * cols + col
    full = np.bincount(full_index.ravel(), weights.ravel(), minlength=(rows + 1) * cols).reshape(rows + 1, cols)
    counted = np.cumsum(full[::-1], axis=0)[::-1][1:]  # rows with j <= floor(y) - 1
    inside = (rel >= 0) & (rel < rows)
    part_index = (rel[inside] * cols + col[inside]).ravel()
    part = np.bincount(part_index, (weights * frac)[inside].ravel(), minlength=rows * cols).reshape(rows, cols)
    return counted + part


def _sub_columns(c0: int, c1: int) -> np.ndarray:
    """Return the sub-column x positions (cols, _SUB) of pixel columns c0 .. c1 - 1."""
    return np.arange(c0, c1, dtype=np.float64)[:, None] + (np.arange(_SUB) + 0.5)[None, :] / _SUB


# ---- the backdrop and the light ---------------------------------------------------------


def _random_field(rng: np.random.Generator, shape: tuple[int, int], corr_px: float, std: float) -> np.ndarray:
    """Gaussian random field (float32) of standard deviation `std` and correlation length corr_px.

    White noise smoothed by a Gaussian of sigma corr_px / 2 (so the field decorrelates to
    1/e over about corr_px); made at a coarser grid and resized when that is much cheaper.
    """
    sigma = max(corr_px / 2.0, 0.5)
    step = max(1, int(sigma // 2))
    small_shape = (shape[0] // step + 3, shape[1] // step + 3)
    noise = rng.standard_normal(small_shape).astype(np.float32)
    smooth = cv2.GaussianBlur(noise, (0, 0), sigmaX=sigma / step, borderType=cv2.BORDER_REFLECT)
    if step > 1:
        smooth = cv2.resize(smooth, (small_shape[1] * step, small_shape[0] * step), interpolation=cv2.INTER_CUBIC)
    smooth = smooth[: shape[0], : shape[1]]
    return (smooth * np.float32(std / max(float(smooth.std()), 1e-6))).astype(np.float32)


def _value_noise(rng: np.random.Generator, shape: tuple[int, int], corr_px: float, amplitude: float) -> np.ndarray:
    """Texture of +-amplitude grey levels: uniform values on a corr_px grid, cubic in between."""
    grid = (int(shape[0] / corr_px) + 4, int(shape[1] / corr_px) + 4)
    values = rng.uniform(-amplitude, amplitude, grid).astype(np.float32)
    size = (int(round(grid[1] * corr_px)), int(round(grid[0] * corr_px)))
    field = cv2.resize(values, size, interpolation=cv2.INTER_CUBIC)
    return np.ascontiguousarray(field[: shape[0], : shape[1]])


def _backdrop(view: View, rng: np.random.Generator) -> np.ndarray:
    """Return the backdrop's grey levels (float32, before the light), without the bench."""
    shape = (view.height_px, view.width_px)
    base = np.full(shape, view.backdrop_grey, dtype=np.float32)
    size = max(shape)
    if view.backdrop == "wall":
        base += _random_field(rng, shape, size / 3.0, 4.0) + _random_field(rng, shape, 3.0, 1.0)
    elif view.backdrop == "paper":
        base += _random_field(rng, shape, 1.5, 2.0) + _random_field(rng, shape, size / 4.0, 3.0)
        fold = rng.uniform(0.2, 0.8) * view.width_px
        x = np.arange(view.width_px, dtype=np.float32)[None, :]
        base -= 12.0 * np.exp(-0.5 * ((x - fold) / (0.03 * view.width_px)) ** 2)
    elif view.backdrop == "diffuser":
        y, x = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float32)
        r2 = ((x - shape[1] / 2) / shape[1]) ** 2 + ((y - shape[0] / 2) / shape[0]) ** 2
        base[:] = min(view.backdrop_grey + 45.0, 245.0) - 40.0 * r2
    elif view.backdrop == "texture":
        base += _value_noise(rng, shape, view.texture_px, view.texture_grey)
    return base


def _objects(view: View, backdrop: np.ndarray, cx: float, outer_px: float, rim_y: float, rng: np.random.Generator):
    """Draw tubing and a reservoir into the backdrop beside the pipe (in place)."""
    height, width = backdrop.shape
    clearance = max(20.0, 0.35 * outer_px)
    rooms = {-1: cx - outer_px - clearance, 1: width - cx - outer_px - clearance}
    sides = [side for side in (-1, 1) if rooms[side] >= 30.0]
    y = np.arange(height, dtype=np.float32)[:, None]
    x = np.arange(width, dtype=np.float32)[None, :]
    for side in sides:
        room = rooms[side]
        # A translucent tube rising from below, bending away from the pipe.
        half = float(rng.uniform(0.025, 0.05) * 2 * outer_px)
        start = cx + side * (outer_px + clearance + half + rng.uniform(0.0, 0.3) * room)
        top = rim_y - rng.uniform(0.1, 0.5) * rim_y
        bend = side * rng.uniform(0.0, 0.4) * room
        centre = start + bend * np.clip((rim_y - y) / max(rim_y - top, 1.0), 0.0, 1.0) ** 2
        distance = np.abs(x - centre) / half
        inside = (distance < 1.0) & (y > top)
        shade = np.where(inside, 0.82 - 0.45 * np.clip(distance, 0, 1) ** 6, 1.0).astype(np.float32)
        backdrop *= shade
        if side == sides[-1] and room > 120:
            # A reservoir: a clear box with dark walls and a water line, near the frame's side.
            x0 = (cx + side * (outer_px + clearance + 0.55 * room)) if side > 0 else 0.0
            x1 = float(width) if side > 0 else cx + side * (outer_px + clearance + 0.55 * room)
            box_top = rim_y - rng.uniform(0.2, 0.6) * rim_y
            wall = max(2.0, 0.004 * width)
            inside_box = (x >= x0) & (x < x1) & (y >= box_top)
            walls = inside_box & ((np.abs(x - x0) < wall) | (np.abs(x - x1) < wall) | (np.abs(y - box_top) < wall))
            water = float(box_top + rng.uniform(0.2, 0.5) * (height - box_top))
            backdrop[inside_box] *= 0.88
            backdrop[walls] *= 0.5
            backdrop[inside_box & (np.abs(y - water) < wall)] *= 0.6


def _light(view: View, rng: np.random.Generator) -> tuple[np.ndarray | float, int]:
    """Return the multiplicative light field (float32 h x w, or 1.0) and the lit side (-1 or +1)."""
    side = int(rng.choice((-1, 1)))
    if view.side_light == 0.0 and view.vignetting == 0.0:
        return 1.0, side
    x = (np.arange(view.width_px, dtype=np.float32) + 0.5) / view.width_px
    y = (np.arange(view.height_px, dtype=np.float32) + 0.5) / view.height_px
    across = x if side < 0 else 1.0 - x  # 0 at the lit side
    light = (1.0 - view.side_light * across)[None, :] * np.ones((view.height_px, 1), np.float32)
    if view.vignetting:
        aspect = view.height_px / view.width_px
        r2 = ((2 * x - 1) ** 2)[None, :] + ((2 * y - 1) ** 2 * aspect**2)[:, None]
        light = light * (1.0 - view.vignetting * r2 / (1.0 + aspect**2))
    return light.astype(np.float32), side


# ---- the bench: static parts once, the dome per frame --------------------------------------


@dataclass(frozen=True)
class _Highlight:
    u_px: float
    v_px: float
    sigma_major_px: float
    sigma_minor_px: float
    angle_rad: float
    peak: float


class Stage:
    """One view's static scene (backdrop, pipe, cut line, light), drawn once; `frame` adds a dome.

    A series of frames of one Stage is what a run sees: the same bench, the dome changing.
    """

    def __init__(self, view: View, rng: np.random.Generator) -> None:
        view.check()
        self.view = view
        self.mpp = view.metres_per_pixel
        self.inner_px = view.pipe_radius_m / self.mpp
        self.outer_px = (view.pipe_radius_m + view.wall_m) / self.mpp
        self.cx = view.centre_col * view.width_px
        self.cy = view.rim_row * view.height_px
        self.cos_t, self.sin_t = math.cos(view.tilt_rad), math.sin(view.tilt_rad)
        self.line_half_px = 0.5 * view.cut_line_px / self.cos_t if view.cut_line != "none" else 0.0
        self.backdrop = _backdrop(view, rng)
        if view.objects:
            _objects(view, self.backdrop, self.cx, self.outer_px, self.cy, rng)
        self.light, self.lit_side = _light(view, rng)
        self.tint = rng.uniform((0.88, 0.97, 1.0), (0.98, 1.0, 1.1)) if view.color else None
        self._highlight_draw = rng.random(4)
        self.base = self._draw_pipe()

    # -- static parts
    def rim_y(self, x: np.ndarray | float) -> np.ndarray:
        """Return the rim line's row (px) at column x (px)."""
        return np.asarray(self.cy + (np.asarray(x, dtype=np.float64) - self.cx) * (self.sin_t / self.cos_t))

    def _to_image(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.cx + u * self.cos_t + v * self.sin_t, self.cy + u * self.sin_t - v * self.cos_t

    def _draw_pipe(self) -> np.ndarray:
        """Return backdrop + pipe + cut line (float32), exact in y, 8 sub-columns in x."""
        image = self.backdrop.copy()
        height, width = image.shape
        reach = (self.outer_px + 2.0) / self.cos_t + abs(self.sin_t / self.cos_t) * height
        c0, c1 = max(0, int(self.cx - reach)), min(width, int(math.ceil(self.cx + reach)) + 1)
        top = float(np.min(self.rim_y(np.array([c0, c1])))) - self.line_half_px - 2.0
        r0 = max(0, int(math.floor(top)))
        if c0 >= c1 or r0 >= height:
            return image
        rows = height - r0
        xs = _sub_columns(c0, c1)  # (cols, SUB)
        y_centre = np.arange(r0, height, dtype=np.float64)[:, None] + 0.5
        rim = self.rim_y(xs)
        u_rim = (xs - self.cx) / self.cos_t
        on_pipe = (np.abs(u_rim) <= self.outer_px).astype(np.float64)
        line_top, line_bottom = rim - self.line_half_px, rim + self.line_half_px
        above_top = _cover_above(line_top, r0, rows, on_pipe)
        above_bottom = _cover_above(line_bottom, r0, rows, on_pipe)
        line_cover = (above_bottom - above_top) / _SUB
        box = image[r0:, c0:c1]
        backdrop = box.astype(np.float64)
        pipe_share = np.zeros_like(backdrop)
        row_top = np.arange(r0, height, dtype=np.float64)[:, None]
        for k in range(_SUB):
            x = xs[:, k][None, :]
            u = (x - self.cx) * self.cos_t + (y_centre - self.cy) * self.sin_t
            # The part of each pixel below the cut line (or the rim), inside the silhouette.
            pipe_share += (1.0 - np.clip(line_bottom[:, k][None, :] - row_top, 0.0, 1.0)) * (np.abs(u) <= self.outer_px)
        # The view through the pipe changes smoothly across a pixel: taken at its centre.
        x = np.arange(c0, c1, dtype=np.float64)[None, :] + 0.5
        u = (x - self.cx) * self.cos_t + (y_centre - self.cy) * self.sin_t
        v = (x - self.cx) * self.sin_t - (y_centre - self.cy) * self.cos_t
        pipe_share /= _SUB
        background_share = np.clip(1.0 - pipe_share - line_cover, 0.0, 1.0)
        pipe = pipe_share * self._pipe_value(u, v)
        box[:] = (background_share * backdrop + line_cover * self._line_level() + pipe).astype(np.float32)
        return image

    def _line_level(self) -> float:
        if self.view.cut_line == "bright":
            return min(self.view.backdrop_grey + 50.0, 250.0)
        return 55.0

    def _pipe_value(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Grey level seen through the pipe at scene point (u, v) below the rim."""
        if self.view.pipe == "opaque":
            wall = np.abs(u) > self.inner_px
            return np.where(wall, 95.0, 150.0)
        seen_u, transmission = pipe_optics(u, self.inner_px, self.outer_px, self.view.screen_m / self.mpp)
        x, y = self._to_image(seen_u, v)
        sampled = cv2.remap(
            self.backdrop,
            x.astype(np.float32),
            y.astype(np.float32),
            interpolation=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REFLECT,
        )
        return transmission * sampled

    # -- the dome, per frame
    def frame(
        self,
        rng: np.random.Generator,
        apex_m: float | None = None,
        *,
        dome: bool | None = None,
        exposure: float | None = None,
    ) -> tuple[np.ndarray, Truth]:
        """Return (image uint8 gray or BGR, truth) with the dome at apex_m (default the view's).

        dome=False draws the flat membrane instead (a reference frame). exposure: this
        frame's gain (auto exposure), default the view's.
        """
        view = self.view
        apex_m = view.apex_m if apex_m is None else apex_m
        dome = view.dome if dome is None else dome
        apex_px = apex_m / self.mpp if dome else 0.0
        image, top_y = self.scene(apex_px, dome)
        gain = view.exposure if exposure is None else exposure
        image = image * self.light * np.float32(gain)
        out = self._camera(image, rng)
        return out, self._truth(apex_px, apex_m if dome else 0.0, top_y, gain, dome)

    def scene(self, apex_px: float, dome: bool = True) -> tuple[np.ndarray, float]:
        """Return the scene's grey levels (float32, before light and camera) and the membrane's top row."""
        image = self.base.copy()
        return image, self._draw_membrane(image, apex_px, dome)

    def _profile(self, apex_px: float, dome: bool) -> tuple[np.ndarray, np.ndarray]:
        """The membrane's top, densely: (u, v) px; a flat membrane is membrane_m thick."""
        count = int(math.ceil(2 * self.inner_px * 16)) + 1
        u = np.linspace(-self.inner_px, self.inner_px, count)
        if dome:
            return u, dome_height(self.view.shape, self.inner_px, apex_px, np.abs(u))
        return u, np.full_like(u, self.view.membrane_m / self.mpp)

    def _draw_membrane(self, image: np.ndarray, apex_px: float, dome: bool) -> float:
        """Draw the grease-coated membrane (in place); return its top's lowest row (px)."""
        u_curve, v_curve = self._profile(apex_px, dome)
        if not dome:  # vertical ends: the flat membrane is a thin slab
            u_curve = np.concatenate(([u_curve[0] - 1e-6], u_curve, [u_curve[-1] + 1e-6]))
            v_curve = np.concatenate(([0.0], v_curve, [0.0]))
        x_curve, y_curve = self._to_image(u_curve, v_curve)
        height, width = image.shape
        c0 = max(0, int(math.floor(x_curve.min())))
        c1 = min(width, int(math.ceil(x_curve.max())) + 1)
        if c0 >= c1:
            return float(y_curve.min())
        xs = _sub_columns(c0, c1)
        present = (xs >= x_curve[0]) & (xs <= x_curve[-1])
        order = np.argsort(x_curve, kind="stable")
        top = np.interp(xs, x_curve[order], y_curve[order])
        bottom = self.rim_y(xs) - self.line_half_px
        top = np.minimum(top, bottom)
        u_mid = np.interp(xs, x_curve[order], u_curve[order])
        grease = present & (np.abs(u_mid) <= self.inner_px - self.view.margin_m / self.mpp)
        clear = present & ~grease
        r0 = max(0, int(math.floor(top[present].min())) - 1) if np.any(present) else 0
        r1 = min(height, int(math.ceil(bottom.max())) + 2)
        if r0 >= r1:
            return float(y_curve.min())
        rows = r1 - r0
        grease_cover = (_cover_above(bottom, r0, rows, grease * 1.0) - _cover_above(top, r0, rows, grease * 1.0)) / _SUB
        clear_cover = (_cover_above(bottom, r0, rows, clear * 1.0) - _cover_above(top, r0, rows, clear * 1.0)) / _SUB
        box = image[r0:r1, c0:c1]
        backdrop = self.backdrop[r0:r1, c0:c1]
        y_c = np.arange(r0, r1, dtype=np.float64)[:, None] + 0.5
        x_c = np.arange(c0, c1, dtype=np.float64)[None, :] + 0.5
        u = (x_c - self.cx) * self.cos_t + (y_c - self.cy) * self.sin_t
        v = (x_c - self.cx) * self.sin_t - (y_c - self.cy) * self.cos_t
        grease_level = self._grease(u, v, apex_px if dome else 0.0)
        box += (grease_cover * (grease_level - backdrop) + clear_cover * (_CLEAR_MEMBRANE - 1.0) * backdrop).astype(
            np.float32
        )
        return float(y_curve.min())

    def _grease(self, u: np.ndarray, v: np.ndarray, apex_px: float) -> np.ndarray:
        """Black glossy grease: dark, a little brighter towards the light, and the highlight."""
        level = self.view.dome_grey * (1.0 + 0.25 * self.lit_side * u / self.inner_px)
        spot = self._highlight(apex_px)
        if spot is None:
            return level
        du, dv = u - spot.u_px, v - spot.v_px
        c, s = math.cos(spot.angle_rad), math.sin(spot.angle_rad)
        along, across = du * c + dv * s, -du * s + dv * c
        glow = np.exp(-0.5 * ((along / spot.sigma_major_px) ** 2 + (across / spot.sigma_minor_px) ** 2))
        return level + spot.peak * glow

    def _highlight(self, apex_px: float) -> _Highlight | None:
        """The specular highlight of this view: `highlight` of the dome's area at half its peak."""
        share = self.view.highlight
        if share <= 0.0 or apex_px < 4.0:
            return None
        draw = self._highlight_draw
        u_h = self.lit_side * (0.15 + 0.35 * draw[0]) * self.inner_px
        v_top = float(dome_height(self.view.shape, self.inner_px, apex_px, np.array([abs(u_h)]))[0])
        v_h = (0.45 + 0.2 * draw[1]) * v_top
        area = (
            float(
                np.trapezoid(
                    dome_height(self.view.shape, self.inner_px, apex_px, np.linspace(0, 1, 200) * self.inner_px),
                    dx=self.inner_px / 199,
                )
            )
            * 2.0
        )
        aspect = 1.0 + 2.5 * draw[2]
        minor = math.sqrt(share * area / (2.0 * math.log(2.0) * math.pi * aspect))
        minor = min(minor, 0.3 * v_h, 0.3 * (v_top - v_h))  # keep it inside the dome
        return _Highlight(u_h, v_h, aspect * minor, minor, (draw[3] - 0.5) * 1.2, 150.0 + 60.0 * draw[3])

    # -- the camera
    def _camera(self, image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        view = self.view
        if view.blur_px > 0:
            image = cv2.GaussianBlur(image, (0, 0), sigmaX=view.blur_px)
        if self.tint is not None:
            image = image[:, :, None] * self.tint[None, None, :].astype(np.float32)
        if view.noise_std > 0:
            # Read noise plus shot noise (variance grows with the signal); cv2.randn is the
            # fast normal generator, seeded from rng to stay reproducible. In place: 4K frames.
            sigma = np.maximum(image, 0.0)
            sigma *= np.float32(0.01)
            sigma += np.float32(view.noise_std**2)
            np.sqrt(sigma, out=sigma)
            normal = np.empty(image.shape, np.float32)
            cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
            cv2.randn(normal, np.zeros(1), np.ones(1))  # mean 0, std 1 (arrays: cv2's stubs take no floats)
            sigma *= normal
            image = image + sigma
        image += np.float32(0.5)
        np.clip(image, 0.0, 255.0, out=image)
        frame: np.ndarray = image.astype(np.uint8)
        if view.jpeg_quality is not None:
            ok, encoded = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, int(view.jpeg_quality)])
            if not ok:
                raise RuntimeError("JPEG encoding failed")
            decoded = cv2.imdecode(encoded, cv2.IMREAD_UNCHANGED)
            if decoded is None:
                raise RuntimeError("JPEG decoding failed")
            frame = decoded
        return frame

    def _truth(self, apex_px: float, apex_m: float, top_y: float, gain: float, dome: bool) -> Truth:
        view = self.view
        apex_x, apex_y = self._to_image(np.array(0.0), np.array(apex_px))
        edges = tuple(float(v) for v in self._to_image(np.array([-self.outer_px, self.outer_px]), np.zeros(2))[0])
        bore = bore_edges_px(self.inner_px, self.outer_px) if view.pipe == "transparent" else self.inner_px
        bore_edges = None
        if bore is not None:
            bore_x = self._to_image(np.array([-bore, bore]), np.zeros(2))[0]
            bore_edges = (float(bore_x[0]), float(bore_x[1]))
        foot_x = self._to_image(np.array([-self.inner_px, self.inner_px]), np.zeros(2))[0]
        if not dome:
            quality = "no_dome"
        elif top_y < 0.0 or foot_x.min() < 0.0 or foot_x.max() > view.width_px:
            quality = "clipped"
        else:
            quality = "ok"
        if gain * view.backdrop_grey < 12.0:
            quality = "dark"
        return Truth(
            apex_px=float(apex_px),
            apex_x_px=float(apex_x),
            apex_y_px=float(apex_y),
            rim_row_px=float(self.rim_y(view.width_px / 2.0)),
            tilt_rad=view.tilt_rad,
            metres_per_pixel=self.mpp,
            apex_m=float(apex_m),
            pipe_radius_px=self.inner_px,
            pipe_outer_radius_px=self.outer_px,
            pipe_edges_x_px=(edges[0], edges[1]),
            bore_edges_x_px=bore_edges,
            footprint_px=2.0 * self.inner_px,
            expected_quality=quality,
            view=asdict(view),
        )


def shoot(view: View, seed: int = 0) -> tuple[np.ndarray, Truth]:
    """Return one frame of `view` and its truth (a fresh Stage, seeded)."""
    rng = np.random.default_rng(seed)
    return Stage(view, rng).frame(rng)


def with_changes(view: View, **changes: Any) -> View:
    """Return `view` with some settings changed (dataclasses.replace, for brevity)."""
    return replace(view, **changes)


# ---- random views: the sweep that the tests and the benchmark share ----------------------

PHENOMENA: dict[str, dict[str, Any]] = {
    "clean (opaque pipe)": {"pipe": "opaque"},
    "transparent pipe": {},
    "bright cut line": {"cut_line": "bright"},
    "dark cut line": {"cut_line": "dark"},
    "highlight 4 %": {"highlight": 0.04},
    "clear margin": {"margin_m": 0.4e-3},
    "texture +-4": {"backdrop": "texture", "texture_grey": 4.0},
    "texture +-12": {"backdrop": "texture", "texture_grey": 12.0},
    "painted wall": {"backdrop": "wall"},
    "paper": {"backdrop": "paper"},
    "diffuser": {"backdrop": "diffuser"},
    "tubing, reservoir": {"objects": True},
    "side light": {"side_light": 0.45},
    "vignetting": {"vignetting": 0.35},
    "JPEG q75": {"jpeg_quality": 75},
    "JPEG q95, colour": {"jpeg_quality": 95, "color": True},
    "tilt 0.03 rad": {"tilt_rad": 0.03},
}
COMBINED: dict[str, Any] = {
    "cut_line": "bright",
    "highlight": 0.04,
    "margin_m": 0.3e-3,
    "backdrop": "texture",
    "texture_grey": 12.0,
    "objects": True,
    "side_light": 0.4,
    "vignetting": 0.3,
    "jpeg_quality": 80,
    "color": True,
}


def random_view(rng: np.random.Generator, size_px: tuple[int, int], **changes: Any) -> View:
    """Return a realistic random view at size_px (width, height), with `changes` applied.

    Pipe radius 9, 12 or 16 mm with 1.5-3 mm walls; the pipe's inner diameter spans
    30-60 % of the width; apex 35-60 % of the radius; rim at 60-78 % of the height; tilt
    +-0.01 rad; cap or plate shape; blur, cut-line width and the like scale with the
    resolution (a 4K frame of the same view is sharper per mm, blurrier per px).
    """
    width, height = size_px
    scale = width / 1280.0
    radius_m = float(rng.choice((9e-3, 12e-3, 16e-3)))
    settings: dict[str, Any] = {
        "width_px": width,
        "height_px": height,
        "pipe_radius_m": radius_m,
        "wall_m": float(rng.uniform(1.5e-3, 3e-3)),
        "span": float(rng.uniform(0.3, 0.6)),
        "apex_m": float(rng.uniform(0.35, 0.6)) * radius_m,
        "shape": str(rng.choice(("cap", "plate"))),
        "rim_row": float(rng.uniform(0.6, 0.78)),
        "centre_col": float(rng.uniform(0.46, 0.54)),
        "tilt_rad": float(rng.uniform(-0.01, 0.01)),
        "backdrop_grey": float(rng.uniform(170.0, 210.0)),
        "dome_grey": float(rng.uniform(22.0, 45.0)),
        "noise_std": float(rng.uniform(1.0, 2.5)),
        "blur_px": float(rng.uniform(0.7, 1.2)) * math.sqrt(scale),
        "cut_line_px": float(rng.uniform(1.2, 2.5)) * scale,
        "exposure": float(rng.uniform(0.9, 1.1)),
    }
    settings.update(changes)
    view = View(**settings)
    # Keep the whole dome in the frame (a view where it is cut is asked for explicitly).
    top_fraction = view.rim_row - view.apex_m / view.metres_per_pixel / height
    if "rim_row" not in changes and top_fraction < 0.08:
        view = replace(view, rim_row=view.rim_row + 0.08 - top_fraction)
    return view
