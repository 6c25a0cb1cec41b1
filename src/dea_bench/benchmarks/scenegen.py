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
CAMERAS = ("level", "pinhole")
OCCLUDERS = ("none", "finger", "tweezers")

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
    # The real camera (camera="pinhole", `CameraStage`); the level view ignores these.
    camera: str = "level"
    elevation_deg: float = 0.0  # the camera above (+) or below (-) the clamp plane, seen from its centre
    camera_distance_m: float = 0.25  # from the pipe's axis
    k1: float = 0.0  # radial distortion: r -> r (1 + k1 (r / half diagonal)^2), from the frame's centre
    gamma: float = 1.0  # the tone curve: grey = 255 (linear / 255)^(1 / gamma); 1: linear
    defocus_px: float = 0.0  # the defocus disk's radius (in linear light)
    electrode: float = 1.0  # the grease's radius over the clamp's; the rest is clear membrane
    chamfer: float = 0.0  # a bright band on the wall's top edge, this share of the radius tall
    cable: bool = False  # a dark cable in the backdrop, behind the dome's top
    occluder: str = "none"  # in front of a flank: "finger" or "tweezers"
    streak: float = 0.0  # a specular streak along the lit flank: its peak, grey levels

    @property
    def metres_per_pixel(self) -> float:
        """Return the scale, m/px: the inner diameter spans `span` of the width."""
        return 2.0 * self.pipe_radius_m / (self.span * self.width_px)

    def check(self) -> None:
        """Raise ValueError naming the first setting out of range."""
        for name, allowed in (
            ("shape", SHAPES),
            ("backdrop", BACKDROPS),
            ("cut_line", CUT_LINES),
            ("pipe", PIPES),
            ("camera", CAMERAS),
            ("occluder", OCCLUDERS),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} {getattr(self, name)!r} is not one of {allowed}")
        if not (self.width_px >= 16 and self.height_px >= 16):
            raise ValueError(f"size {self.width_px}x{self.height_px} is too small")
        if not (0.0 < self.apex_m < self.pipe_radius_m and 0.0 < self.span):
            raise ValueError("apex_m must lie in (0, pipe_radius_m) and span must be positive")
        if not (0.0 <= self.margin_m < 0.5 * self.pipe_radius_m):
            raise ValueError(f"margin_m {self.margin_m!r} out of range")
        if not (-30.0 <= self.elevation_deg <= 30.0 and abs(self.k1) <= 0.3 and self.gamma > 0.0):
            raise ValueError("elevation_deg must lie in [-30, 30], |k1| <= 0.3 and gamma > 0")
        if not (0.3 <= self.electrode <= 1.0 and self.camera_distance_m > 5.0 * self.pipe_radius_m):
            raise ValueError("electrode must lie in [0.3, 1] and the camera farther than 5 pipe radii")
        level_only = self.camera == "level"
        pinhole_only = (
            self.elevation_deg,
            self.k1,
            self.gamma - 1.0,
            self.defocus_px,
            self.electrode - 1.0,
            self.chamfer,
            float(self.cable),
            float(self.occluder != "none"),
            self.streak,
        )
        if level_only and any(value != 0.0 for value in pinhole_only):
            raise ValueError(
                "elevation, distortion, tone curve, defocus, electrode, chamfer, occluders and streaks"
                " need camera='pinhole'"
            )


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


# ---- a real camera: a pinhole at an elevation, a lens, a linear-light pipeline ------------
#
# World (metres): the pipe's axis is z (up), the clamp plane z = 0, x to the right, y away
# from the camera. The camera sits at distance D from the axis at elevation e above the clamp
# plane, C = (0, -D cos e, D sin e), and is turned so that the clamp circle's centre lands at
# (centre_col, rim_row) of the frame (its optical axis through the frame's centre), then rolled
# by tilt_rad about the line to that centre. A point P projects to the ideal pixel
# c + f (p_x, p_y) / p_z with p = M (P - C), and radial distortion moves it from the frame's
# centre c by the factor 1 + k1 (r / r_half_diagonal)^2. f = D / metres_per_pixel: the scale at
# the axis' depth is the view's metres_per_pixel, so the truth's apex in px is apex_m / mpp.
#
# Every solid is drawn by exact vertical intervals, as the level view: per image column (4
# samples a pixel, linearly interpolated to the 8 sub-columns) the first and the last row whose
# ray meets the solid, found by bisection on the ray's test. The dome {r <= R, 0 <= z <= h(r)}
# and the grease on it {r <= fR, h(fR) <= z <= h(r)} (an electrode to f of the radius; the
# rest is clear membrane, seen through, its grazing outline darker). The pipe {r <= R_out,
# z <= 0} and its top (the cut face seen from above, a chamfer band on the wall's edge, the
# grease's underside seen through the bore from below) are sampled 3 x 3 a pixel. Refraction
# inside the dome's water lens is left out; the pipe's wall uses the level view's optics at
# the hit point's x.

_CAMERA_SAMPLES = 4  # column samples a pixel for the solids' intervals
_RAY_SAMPLES = 32
_PIPE_SUPER = 3


def _rotation_to(target: np.ndarray) -> np.ndarray:
    """The smallest rotation taking (0, 0, 1) to the unit vector `target` (Rodrigues)."""
    axis = np.cross([0.0, 0.0, 1.0], target)
    sin_a, cos_a = float(np.linalg.norm(axis)), float(target[2])
    if sin_a < 1e-15:
        return np.eye(3)
    k = axis / sin_a
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + sin_a * kx + (1.0 - cos_a) * (kx @ kx)


def _rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    k = axis / np.linalg.norm(axis)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


class Pinhole:
    """The view's camera: projection of world points (m) to pixels and pixels to rays."""

    def __init__(self, view: View) -> None:
        self.width, self.height = view.width_px, view.height_px
        self.elevation = math.radians(view.elevation_deg)
        distance = view.camera_distance_m
        self.f = distance / view.metres_per_pixel
        self.k1 = view.k1
        self.centre = np.array([self.width / 2.0, self.height / 2.0])
        self.r_norm = math.hypot(self.width / 2.0, self.height / 2.0)
        ce, se = math.cos(self.elevation), math.sin(self.elevation)
        self.position = np.array([0.0, -distance * ce, distance * se])
        m0 = np.array([[1.0, 0.0, 0.0], [0.0, -se, -ce], [0.0, ce, -se]])  # right, down, forward
        ideal = self.undistort(np.array([view.centre_col * self.width]), np.array([view.rim_row * self.height]))
        target = np.array([(ideal[0][0] - self.centre[0]) / self.f, (ideal[1][0] - self.centre[1]) / self.f, 1.0])
        target /= np.linalg.norm(target)
        # A positive tilt descends to the right, as the level view's.
        self.matrix = _rotation_about(target, view.tilt_rad) @ _rotation_to(target) @ m0

    def distort(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dx, dy = x - self.centre[0], y - self.centre[1]
        factor = 1.0 + self.k1 * (dx * dx + dy * dy) / self.r_norm**2
        return self.centre[0] + dx * factor, self.centre[1] + dy * factor

    def undistort(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dx, dy = np.asarray(x, dtype=np.float64) - self.centre[0], np.asarray(y, dtype=np.float64) - self.centre[1]
        rd = np.hypot(dx, dy) / self.r_norm
        ru = rd.copy()
        for _ in range(8):  # Newton on ru (1 + k1 ru^2) = rd
            ru -= (ru * (1.0 + self.k1 * ru * ru) - rd) / (1.0 + 3.0 * self.k1 * ru * ru)
        scale = np.where(rd > 0, ru / np.maximum(rd, 1e-300), 1.0)
        return self.centre[0] + dx * scale, self.centre[1] + dy * scale

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (x, y) of world points (..., 3), distorted."""
        p = (np.asarray(points, dtype=np.float64) - self.position) @ self.matrix.T
        x = self.centre[0] + self.f * p[..., 0] / p[..., 2]
        y = self.centre[1] + self.f * p[..., 1] / p[..., 2]
        return self.distort(x, y)

    def rays(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Unit world directions (..., 3) of the rays through pixels (x, y)."""
        ux, uy = self.undistort(x, y)
        camera = np.stack(
            [(ux - self.centre[0]) / self.f, (uy - self.centre[1]) / self.f, np.ones_like(ux, dtype=np.float64)], -1
        )
        world = camera @ self.matrix
        return world / np.linalg.norm(world, axis=-1, keepdims=True)


def _solid_margin(origin: np.ndarray, rays: np.ndarray, radius: float, bottom: float, height: Any) -> np.ndarray:
    """How far each ray gets inside the solid {r <= radius, bottom <= z <= height(r)} (m, < 0: misses).

    The largest min(height(r) - z, z - bottom) along the ray's chord through the cylinder
    r <= radius: sampled, then refined by golden section around the best sample.
    """
    dx, dy, dz = rays[..., 0], rays[..., 1], rays[..., 2]
    a = dx * dx + dy * dy
    b = 2.0 * (origin[0] * dx + origin[1] * dy)
    c = origin[0] ** 2 + origin[1] ** 2 - radius**2
    disc = b * b - 4.0 * a * c
    meets = disc > 0.0
    root = np.sqrt(np.maximum(disc, 0.0))
    t1 = np.where(meets, (-b - root) / (2.0 * a), 0.0)
    t2 = np.where(meets, (-b + root) / (2.0 * a), 0.0)

    def margin(t: np.ndarray) -> np.ndarray:
        px = origin[0] + t * dx[..., None]
        py = origin[1] + t * dy[..., None]
        z = origin[2] + t * dz[..., None]
        r = np.sqrt(px * px + py * py)
        inside = r <= radius * (1.0 + 1e-12)
        value = np.minimum(height(np.minimum(r, radius)) - z, z - bottom)
        return np.where(inside, value, -radius)

    steps = np.linspace(0.0, 1.0, _RAY_SAMPLES)
    t = t1[..., None] + (t2 - t1)[..., None] * steps
    values = margin(t)
    best = np.argmax(values, axis=-1)
    dt = (t2 - t1) / (_RAY_SAMPLES - 1)
    t_best = np.take_along_axis(t, best[..., None], -1)[..., 0]
    lo, hi = t_best - dt, t_best + dt
    golden = 0.5 * (math.sqrt(5.0) - 1.0)
    for _ in range(18):
        m1, m2 = hi - golden * (hi - lo), lo + golden * (hi - lo)
        both = margin(np.stack([m1, m2], -1))
        left = both[..., 0] > both[..., 1]
        hi = np.where(left, m2, hi)
        lo = np.where(left, lo, m1)
    refined = margin(0.5 * (lo + hi)[..., None])[..., 0]
    out = np.maximum(np.max(values, axis=-1), refined)
    return np.where(meets, out, -radius)


def _bisect_rows(inside: Any, x: np.ndarray, y_in: np.ndarray, y_out: np.ndarray, iterations: int = 24) -> np.ndarray:
    """Per column x, the row between y_in (inside) and y_out (outside) where `inside` changes."""
    a, b = y_in.copy(), y_out.copy()
    for _ in range(iterations):
        middle = 0.5 * (a + b)
        hit = inside(x, middle)
        a = np.where(hit, middle, a)
        b = np.where(hit, b, middle)
    return 0.5 * (a + b)


class CameraStage:
    """A view through the real camera (`Pinhole`): the same API as `Stage` (`frame`, `view`)."""

    def __init__(self, view: View, rng: np.random.Generator) -> None:
        view.check()
        self.view = view
        self.mpp = view.metres_per_pixel
        self.camera = Pinhole(view)
        self.inner_m = view.pipe_radius_m
        self.outer_m = view.pipe_radius_m + view.wall_m
        self.inner_px = self.inner_m / self.mpp
        self.outer_px = self.outer_m / self.mpp
        self.backdrop = _backdrop(view, rng)
        if view.objects:
            feet_x, feet_y = self.camera.project(np.array([[-self.outer_m, 0, 0], [self.outer_m, 0, 0]]))
            _objects(view, self.backdrop, float(np.mean(feet_x)), self.outer_px, float(np.mean(feet_y)), rng)
        self.light, self.lit_side = _light(view, rng)
        self.tint = rng.uniform((0.88, 0.97, 1.0), (0.98, 1.0, 1.1)) if view.color else None
        self._draw = rng.random(8)
        self._cable_added = False
        self.base = self._draw_pipe()

    # -- geometry
    def _height(self, apex_m: float, dome: bool) -> Any:
        if not dome:
            thickness = self.view.membrane_m
            return lambda r: np.full_like(r, thickness)
        shape, radius = self.view.shape, self.inner_m
        return lambda r: dome_height(shape, radius, apex_m, r)

    def _interval(self, radius: float, bottom: float, height: Any, reach_m: float) -> tuple[np.ndarray, ...]:
        """The solid's rows per column sample: (x, top, bottom, covered) of columns that meet it."""
        cam = self.camera
        xw = np.linspace(-radius, radius, 801)[1:-1]
        mid = 0.5 * (bottom + height(np.abs(xw)))
        px, py = cam.project(np.stack([xw, np.zeros_like(xw), mid], -1))
        order = np.argsort(px)
        x0 = max(0.0, float(px.min()) - 2.0)
        x1 = min(float(self.view.width_px), float(px.max()) + 2.0)
        x = np.arange(math.floor(x0 * _CAMERA_SAMPLES), math.ceil(x1 * _CAMERA_SAMPLES) + 1) / _CAMERA_SAMPLES
        y_mid = np.interp(x, px[order], py[order])

        def inside(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
            return _solid_margin(cam.position, cam.rays(xs, ys), radius, bottom, height) >= 0.0

        covered = inside(x, y_mid)
        reach_px = reach_m / self.mpp + 20.0
        top = _bisect_rows(inside, x, y_mid, y_mid - reach_px)
        low = _bisect_rows(inside, x, y_mid, y_mid + reach_px)
        return x, np.where(covered, top, y_mid), np.where(covered, low, y_mid), covered

    def _pipe_hits(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
        """Per ray through (x, y): (hits the pipe, hit point (..., 3), on the top face, underside grease)."""
        cam = self.camera
        rays = cam.rays(x, y)
        o = cam.position
        dx, dy, dz = rays[..., 0], rays[..., 1], rays[..., 2]
        a = dx * dx + dy * dy
        b = 2.0 * (o[0] * dx + o[1] * dy)
        c = o[0] ** 2 + o[1] ** 2 - self.outer_m**2
        disc = b * b - 4.0 * a * c
        meets = disc > 0.0
        root = np.sqrt(np.maximum(disc, 0.0))
        t1 = (-b - root) / (2.0 * a)
        t2 = (-b + root) / (2.0 * a)
        z1, z2 = o[2] + t1 * dz, o[2] + t2 * dz
        wall = meets & (z1 <= 0.0)
        t0 = -o[2] / np.where(np.abs(dz) > 1e-15, dz, 1e-15)  # where the ray crosses z = 0
        face = meets & ~wall & (z2 <= 0.0)  # enters above the plane, leaves below: the top face
        t_hit = np.where(wall, t1, t0)
        hit = o + t_hit[..., None] * rays
        under = np.zeros_like(wall)
        if self.view.electrode > 0.0 and self.view.pipe == "transparent":
            p0 = o + t0[..., None] * rays
            r0 = np.hypot(p0[..., 0], p0[..., 1])
            grease_r = self.view.electrode * self.inner_m
            under = wall & (dz > 0.0) & (t0 > t1) & (t0 < t2) & (r0 < grease_r)
        return wall | face, hit, face, under

    def _draw_pipe(self) -> np.ndarray:
        """Backdrop + pipe (float32, grey levels before the light), 3 x 3 samples a pixel."""
        view = self.view
        image = self.backdrop.copy()
        cam = self.camera
        corners = np.array(
            [[s * self.outer_m, 0.0, 0.0] for s in (-1.0, 1.0)] + [[0.0, s * self.outer_m, 0.0] for s in (-1.0, 1.0)]
        )
        cx, cy = cam.project(corners)
        # The walls lower down: perspective (a camera below) and a pincushion lens spread them out
        # beyond the clamp plane's corners, so the box takes their silhouettes to the frame's bottom.
        depth = np.linspace(0.0, -2.0 * view.height_px * self.mpp, 41)
        wall = np.array([[s * self.outer_m, 0.0, z] for s in (-1.0, 1.0) for z in depth])
        wx, wy = cam.project(wall)
        seen = wy <= view.height_px + 2.0
        wall_x = np.concatenate([cx, wx[seen]])
        c0 = max(0, int(math.floor(wall_x.min())) - 3)
        c1 = min(view.width_px, int(math.ceil(wall_x.max())) + 4)
        r0 = max(0, int(math.floor(cy.min())) - 3)
        if c0 >= c1 or r0 >= view.height_px:
            return image
        rows = np.arange(r0, view.height_px, dtype=np.float64)
        cols = np.arange(c0, c1, dtype=np.float64)
        total = np.zeros((rows.size, cols.size))
        share = np.zeros_like(total)
        for sy in range(_PIPE_SUPER):
            for sx in range(_PIPE_SUPER):
                yy = rows[:, None] + (sy + 0.5) / _PIPE_SUPER
                xx = cols[None, :] + (sx + 0.5) / _PIPE_SUPER
                xx, yy = np.broadcast_arrays(xx, yy)
                pipe, hit, face, under = self._pipe_hits(xx, yy)
                value = self._pipe_value(hit, face, under, xx, yy)
                total += np.where(pipe, value, 0.0)
                share += pipe
        share /= _PIPE_SUPER**2
        total /= _PIPE_SUPER**2
        box = image[r0:, c0:c1]
        box[:] = ((1.0 - share) * box + total).astype(np.float32)
        return image

    def _pipe_value(
        self, hit: np.ndarray, face: np.ndarray, under: np.ndarray, x: np.ndarray, y: np.ndarray
    ) -> np.ndarray:
        view = self.view
        u_px = hit[..., 0] / self.mpp
        if view.pipe == "opaque":
            value = np.where(np.abs(u_px) > self.inner_px, 95.0, 150.0)
        else:
            seen_u, transmission = pipe_optics(u_px, self.inner_px, self.outer_px, view.screen_m / self.mpp)
            sx = (x + (seen_u - u_px)).astype(np.float32)
            value = transmission * cv2.remap(
                self.backdrop, sx, y.astype(np.float32), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
            )
        band = face | (hit[..., 2] > -view.chamfer * self.inner_m)
        if view.cut_line == "bright":
            value = np.where(band, min(view.backdrop_grey + 50.0, 250.0), value)
        elif view.cut_line == "dark":
            value = np.where(band, 55.0, value)
        elif view.chamfer > 0.0:
            value = np.where(band & ~face, min(view.backdrop_grey + 40.0, 245.0), value)
        return np.where(under, 0.8 * view.dome_grey, value)

    # -- per frame
    def frame(
        self,
        rng: np.random.Generator,
        apex_m: float | None = None,
        *,
        dome: bool | None = None,
        exposure: float | None = None,
    ) -> tuple[np.ndarray, Truth]:
        """Return (image uint8 gray or BGR, truth), as `Stage.frame`."""
        view = self.view
        apex_m = view.apex_m if apex_m is None else apex_m
        dome = view.dome if dome is None else dome
        image = self.base.copy()
        top_y = self._draw_membrane(image, apex_m, dome)
        self._draw_front(image, apex_m)
        gain = view.exposure if exposure is None else exposure
        linear = _to_linear(image, view.gamma) * (self.light * np.float32(gain))
        out = self._camera(linear, rng)
        return out, self._truth(apex_m if dome else 0.0, top_y, gain, dome)

    def _draw_membrane(self, image: np.ndarray, apex_m: float, dome: bool) -> float:
        view = self.view
        height = self._height(apex_m, dome)
        top_h = apex_m if dome else view.membrane_m
        x, top, low, covered = self._interval(self.inner_m, 0.0, height, top_h + self.inner_m)
        if not np.any(covered):
            return float("inf")
        # Seen from below, the pipe's near wall hides the dome's foot: clip at the pipe's top.
        front = self._pipe_top(x, low) if self.camera.elevation < 0.0 else None
        if front is not None:
            low = np.minimum(low, np.maximum(front, top))
        grease_r = view.electrode * self.inner_m
        if dome and view.electrode < 1.0:
            base_h = float(height(np.array(grease_r)))
            xg, top_g, low_g, cov_g = self._interval(grease_r, base_h, height, top_h + self.inner_m)
            top_g = np.interp(x, xg, np.where(cov_g, top_g, np.inf), left=np.inf, right=np.inf)
            low_g = np.interp(x, xg, np.where(cov_g, low_g, -np.inf), left=-np.inf, right=-np.inf)
            ok = np.isfinite(top_g) & np.isfinite(low_g) & (low_g > top_g)
            top_g, low_g = np.where(ok, top_g, top), np.where(ok, low_g, top)
            low_g = np.minimum(low_g, low)
        else:
            top_g, low_g = top, low
        self._top_curve = (x, top, covered)
        self._rasterise(image, x, top, low, covered, top_g, low_g, apex_m if dome else 0.0)
        return float(np.min(top[covered]))

    def _pipe_top(self, x: np.ndarray, below: np.ndarray) -> np.ndarray:
        """The pipe's upper boundary row per column sample (the near wall's top seen from below)."""
        start = below + self.outer_px * 0.5 + 20.0

        def inside(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
            return self._pipe_hits(xs, ys)[0]

        hit_below = inside(x, start)
        row = _bisect_rows(inside, x, start, below - self.inner_px - 20.0)
        return np.where(hit_below, row, np.inf)

    def _rasterise(
        self,
        image: np.ndarray,
        x: np.ndarray,
        top: np.ndarray,
        low: np.ndarray,
        covered: np.ndarray,
        top_g: np.ndarray,
        low_g: np.ndarray,
        apex_m: float,
    ) -> None:
        height, width = image.shape
        c0, c1 = max(0, int(math.floor(x[covered].min()))), min(width, int(math.ceil(x[covered].max())) + 1)
        xs = _sub_columns(c0, c1)
        t = np.interp(xs, x, np.where(covered, top, np.nan))
        b = np.interp(xs, x, np.where(covered, low, np.nan))
        tg, bg = np.interp(xs, x, top_g), np.interp(xs, x, low_g)
        dome_in = np.isfinite(t) & np.isfinite(b) & (b > t)
        t, b = np.where(dome_in, t, 0.0), np.where(dome_in, b, 0.0)
        g_in = dome_in & (bg > tg)
        tg, bg = np.where(g_in, np.clip(tg, t, b), 0.0), np.where(g_in, np.clip(bg, t, b), 0.0)
        r0 = max(0, int(math.floor(t[dome_in].min())) - 1)
        r1 = min(height, int(math.ceil(b[dome_in].max())) + 2)
        if r0 >= r1:
            return
        rows = r1 - r0
        w_d, w_g = dome_in * 1.0, g_in * 1.0
        dome_cover = (_cover_above(b, r0, rows, w_d) - _cover_above(t, r0, rows, w_d)) / _SUB
        grease_cover = (_cover_above(bg, r0, rows, w_g) - _cover_above(tg, r0, rows, w_g)) / _SUB
        clear_cover = np.clip(dome_cover - grease_cover, 0.0, 1.0)
        # The clear membrane's grazing outline: darker within ~1.5 px of the silhouette's top.
        outline_w = 1.5
        t_outline = np.where(dome_in, np.minimum(t + outline_w, b), 0.0)
        outline_cover = (_cover_above(t_outline, r0, rows, w_d) - _cover_above(t, r0, rows, w_d)) / _SUB
        box = image[r0:r1, c0:c1]
        behind = box.astype(np.float64)
        y_c = np.arange(r0, r1, dtype=np.float64)[:, None] + 0.5
        x_c = np.arange(c0, c1, dtype=np.float64)[None, :] + 0.5
        top_pixel = np.interp(x_c[0], x[covered], top[covered])[None, :]
        grease = self._grease(x_c, y_c, top_pixel, apex_m)
        outline = np.clip(np.minimum(outline_cover, clear_cover), 0.0, 1.0)
        clear_level = _CLEAR_MEMBRANE * behind
        box[:] = (
            (1.0 - dome_cover) * behind
            + grease_cover * grease
            + (clear_cover - outline) * clear_level
            + outline * 0.45 * behind
        ).astype(np.float32)

    def _grease(self, x: np.ndarray, y: np.ndarray, top: np.ndarray, apex_m: float) -> np.ndarray:
        """Black glossy grease: a little brighter towards the light, and a specular streak on a flank."""
        view = self.view
        axis_x, axis_y = self.camera.project(np.array([0.0, 0.0, 0.0]))
        u = (x - float(axis_x)) / self.inner_px
        level = view.dome_grey * (1.0 + 0.25 * self.lit_side * u)
        if view.streak <= 0.0 or apex_m <= 0.0:
            return np.broadcast_to(level, np.broadcast_shapes(x.shape, y.shape)).astype(np.float64)
        # A streak along the lit flank, parallel to the outline, inset by a share of the local height.
        draw = self._draw
        local = np.maximum(float(axis_y) - top, 1.0)
        depth = y - top
        inset = (0.12 + 0.2 * draw[0]) * local
        width = (0.03 + 0.04 * draw[1]) * local + 0.8
        side = self.lit_side * u
        window = np.clip((side - 0.35) / 0.1, 0.0, 1.0) * np.clip((0.85 - side) / 0.1, 0.0, 1.0)
        glow = np.exp(-0.5 * ((depth - inset) / width) ** 2) * window
        return level + view.streak * glow

    def _draw_front(self, image: np.ndarray, apex_m: float) -> None:
        """Things in front of the dome: a fingertip or tweezers over one flank (in place)."""
        view = self.view
        if view.occluder == "none":
            return
        axis_x, axis_y = (float(v) for v in self.camera.project(np.array([0.0, 0.0, 0.0])))
        r_px, a_px = self.inner_px, apex_m / self.mpp
        side = 1.0 if self._draw[2] < 0.5 else -1.0
        height, width = image.shape
        y, x = np.mgrid[0:height, 0:width].astype(np.float32)
        x = x + 0.5
        y = y + 0.5
        if view.occluder == "finger":
            # A fingertip from the side, its tip over the flank at 55-75 % of the radius.
            tip_x = axis_x + side * (0.55 + 0.2 * self._draw[3]) * r_px
            tip_y = axis_y - (0.25 + 0.3 * self._draw[4]) * a_px
            half = 0.22 * r_px
            along = side * (x - tip_x)  # > 0: towards the frame's side
            across = y - tip_y
            distance = np.where(along > 0, np.abs(across) - half, np.hypot(along, across) - half)
            level = 150.0 + 25.0 * self._draw[5] - 20.0 * np.clip(np.abs(across) / half, 0, 1) ** 2
        else:
            # Two tines coming down from above at an angle, their tips on the flank.
            tip_x = axis_x + side * (0.5 + 0.25 * self._draw[3]) * r_px
            tip_y = axis_y - (0.2 + 0.4 * self._draw[4]) * a_px
            angle = side * (0.4 + 0.4 * self._draw[5])
            dxv, dyv = math.sin(angle), -math.cos(angle)
            half = max(0.02 * r_px, 2.0)
            distance = np.full(x.shape, np.inf, np.float32)
            for offset in (-2.5 * half, 2.5 * half):
                px, py = tip_x + offset * dyv * -1.0, tip_y + offset * dxv
                along = (x - px) * dxv + (y - py) * dyv
                across = (x - px) * -dyv + (y - py) * dxv
                d = np.where(along >= 0, np.abs(across) - half, np.hypot(along, across) - half)
                distance = np.minimum(distance, d)
            level = np.full(x.shape, 70.0 + 40.0 * self._draw[6], np.float32)
        cover = np.clip(0.5 - distance, 0.0, 1.0)
        image[:] = ((1.0 - cover) * image + cover * level).astype(np.float32)

    def add_cable(self, apex_m: float) -> None:
        """Draw a dark cable into the backdrop, passing behind the dome's top (once)."""
        if self._cable_added:
            return
        self._cable_added = True
        axis_x, axis_y = (float(v) for v in self.camera.project(np.array([0.0, 0.0, apex_m])))
        r_px = self.inner_px
        half = (0.02 + 0.02 * self._draw[7]) * r_px + 1.0
        centre = axis_y + (self._draw[6] - 0.5) * 2.0 * half
        slope = (self._draw[5] - 0.5) * 0.3
        height, width = self.backdrop.shape
        y, x = np.mgrid[0:height, 0:width].astype(np.float32)
        line = centre + slope * (x + 0.5 - axis_x)
        distance = np.abs(y + 0.5 - line) - half
        cover = np.clip(0.5 - distance, 0.0, 1.0)
        level = 40.0 + 15.0 * self._draw[4]
        self.backdrop[:] = ((1.0 - cover) * self.backdrop + cover * level).astype(np.float32)
        self.base = self._draw_pipe()

    # -- the camera: linear light, lens, sensor, tone curve
    def _camera(self, linear: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        view = self.view
        if view.defocus_px > 0.0:
            radius = view.defocus_px
            size = 2 * int(math.ceil(radius)) + 1
            yy, xx = np.mgrid[0:size, 0:size].astype(np.float64) - size // 2
            # The disk's area per pixel, from 8 x 8 samples.
            sub = (np.arange(8) + 0.5) / 8 - 0.5
            disk = np.zeros((size, size))
            for sy in sub:
                for sx in sub:
                    disk += (xx + sx) ** 2 + (yy + sy) ** 2 <= radius * radius
            disk /= disk.sum()
            linear = cv2.filter2D(linear, -1, disk.astype(np.float32), borderType=cv2.BORDER_REFLECT)
        if view.blur_px > 0:
            linear = cv2.GaussianBlur(linear, (0, 0), sigmaX=view.blur_px)
        if self.tint is not None:
            linear = linear[:, :, None] * self.tint[None, None, :].astype(np.float32)
        image = _from_linear(linear, view.gamma)
        if view.noise_std > 0:
            sigma = np.sqrt(np.maximum(image, 0.0) * np.float32(0.01) + np.float32(view.noise_std**2))
            normal = np.empty(image.shape, np.float32)
            cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
            cv2.randn(normal, np.zeros(1), np.ones(1))
            image = image + sigma * normal
        image += np.float32(0.5)
        np.clip(image, 0.0, 255.0, out=image)
        frame: np.ndarray = image.astype(np.uint8)
        if view.jpeg_quality is not None:
            ok, encoded = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, int(view.jpeg_quality)])
            decoded = cv2.imdecode(encoded, cv2.IMREAD_UNCHANGED) if ok else None
            if decoded is None:
                raise RuntimeError("JPEG encoding failed")
            frame = decoded
        return frame

    def _truth(self, apex_m: float, top_y: float, gain: float, dome: bool) -> Truth:
        view = self.view
        cam = self.camera
        feet_x, feet_y = cam.project(np.array([[-self.inner_m, 0.0, 0.0], [self.inner_m, 0.0, 0.0]]))
        slope = (feet_y[1] - feet_y[0]) / (feet_x[1] - feet_x[0])
        rim_row = float(feet_y[0] + (view.width_px / 2.0 - feet_x[0]) * slope)
        apex_x, apex_y = cam.project(np.array([0.0, 0.0, apex_m]))
        edges_x, _ = cam.project(np.array([[-self.outer_m, 0.0, 0.0], [self.outer_m, 0.0, 0.0]]))
        if not dome:
            quality = "no_dome"
        elif top_y < 0.0 or feet_x.min() < 0.0 or feet_x.max() > view.width_px:
            quality = "clipped"
        else:
            quality = "ok"
        if gain * view.backdrop_grey < 12.0:
            quality = "dark"
        return Truth(
            apex_px=float(apex_m / self.mpp),
            apex_x_px=float(apex_x),
            apex_y_px=float(apex_y),
            rim_row_px=rim_row,
            tilt_rad=float(math.atan(slope)),
            metres_per_pixel=self.mpp,
            apex_m=float(apex_m),
            pipe_radius_px=self.inner_px,
            pipe_outer_radius_px=self.outer_px,
            pipe_edges_x_px=(float(edges_x[0]), float(edges_x[1])),
            bore_edges_x_px=None,
            footprint_px=float(math.hypot(feet_x[1] - feet_x[0], feet_y[1] - feet_y[0])),
            expected_quality=quality,
            view=asdict(view),
        )


def _to_linear(grey: np.ndarray, gamma: float) -> np.ndarray:
    """Grey levels as the eye sees them (the scene's settings) to linear light, 0..255."""
    if gamma == 1.0:
        return grey.astype(np.float32)
    return (255.0 * (np.maximum(grey, 0.0) / 255.0) ** gamma).astype(np.float32)


def _from_linear(linear: np.ndarray, gamma: float) -> np.ndarray:
    """The camera's tone curve: linear light 0..255 to grey levels (out = in^(1/gamma))."""
    if gamma == 1.0:
        return linear.astype(np.float32)
    return (255.0 * (np.maximum(linear, 0.0) / 255.0) ** (1.0 / gamma)).astype(np.float32)


def make_stage(view: View, rng: np.random.Generator) -> Stage | CameraStage:
    """The view's stage: the level orthographic `Stage`, or `CameraStage` for camera="pinhole"."""
    if view.camera == "pinhole":
        stage = CameraStage(view, rng)
        if view.cable:
            stage.add_cable(view.apex_m)
        return stage
    return Stage(view, rng)


def shoot(view: View, seed: int = 0) -> tuple[np.ndarray, Truth]:
    """Return one frame of `view` and its truth (a fresh Stage, seeded)."""
    rng = np.random.default_rng(seed)
    return make_stage(view, rng).frame(rng)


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


# ---- the real camera's conditions: single frames, each drawn afresh ------------------------

# name -> settings; a (low, high) pair is drawn uniformly per view, a list is a choice.
REAL_CAMERA: dict[str, dict[str, Any]] = {
    "elevation -8..+8 deg": {"elevation_deg": (-8.0, 8.0)},
    "elevation +-3 deg, bright chamfer": {"elevation_deg": (-3.0, 3.0), "chamfer": 0.02},
    "elevation 0.5..6 deg, bright cut face": {"elevation_deg": (0.5, 6.0), "cut_line": "bright"},
    "roll 0.03 rad, elevation +-4 deg": {"tilt_rad": (-0.03, 0.03), "elevation_deg": (-4.0, 4.0)},
    "distortion |k1| <= 0.1, off-centre": {"k1": (-0.1, 0.1), "centre_col": (0.3, 0.7)},
    "tone curve 2.2, defocus to 7 px": {"gamma": 2.2, "defocus_px": (0.0, 7.0)},
    "electrode to 70-92 % of the radius": {"electrode": (0.7, 0.92)},
    "cable behind the top": {"cable": True},
    "finger or tweezers on a flank": {"occluder": ["finger", "tweezers"]},
    "specular streak on a flank": {"streak": (120.0, 200.0)},
    "real camera, all together": {
        "elevation_deg": (-8.0, 8.0),
        "k1": (-0.1, 0.1),
        "gamma": 2.2,
        "defocus_px": (0.0, 4.0),
        "electrode": (0.7, 1.0),
        "chamfer": (0.0, 0.02),
        "streak": (0.0, 150.0),
        "jpeg_quality": 85,
    },
}


def real_camera_view(rng: np.random.Generator, size_px: tuple[int, int], settings: dict[str, Any]) -> View:
    """A random view (`random_view`) through the real camera, with `settings` drawn (see REAL_CAMERA)."""
    drawn: dict[str, Any] = {"camera": "pinhole", "camera_distance_m": float(rng.uniform(0.15, 0.4))}
    for name, value in settings.items():
        if isinstance(value, tuple):
            drawn[name] = float(rng.uniform(*value))
        elif isinstance(value, list):
            drawn[name] = value[int(rng.integers(len(value)))]
        else:
            drawn[name] = value
    return random_view(rng, size_px, **drawn)
