"""Measure one frame from scratch: find the dome, its top edge, the rim, the apex and the scale.

1. locate (locate.py): the dark cap on a straight base, coarsely; or a flat membrane /
   pipe top when there is none; or nothing.
2. the top edge, per column, sub-pixel: the first strong darkening going down near the
   coarse top (edges.py).
3. the rim (rim.py): the dome's lower edge, corrected by the pipe's cut line when one
   shows; or the bench's hint.
4. the apex (profile.py): a quartic over the top 15 % of the dome, in rim coordinates.
5. the scale: the footprint (each flank extrapolated to the rim) is 2 pipe_radius_m;
   or the bench's metres_per_pixel.
Coordinates here are those of the searched region (the frame, or its region of interest).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from dea_bench.core.lens import Lens
from dea_bench.vision import blur, edges, locate, occlusion, perspective
from dea_bench.vision.clamp import clamp_from_outlines, in_clamp_plane
from dea_bench.vision.margin import clear_margin, clear_outlines
from dea_bench.vision.profile import (
    ApexFit,
    Footprint,
    fit_apex,
    fit_footprint,
    flank_slope,
    foot_band_px,
    grease_end_px,
    symmetric_profile,
)
from dea_bench.vision.result import NO_DOME_PX, ApexBudget, Geometry, ProfileMeasurement, Track, uncertainty_limit_px
from dea_bench.vision.rim import Foot, RimLine, find_foot, rim_from_foot
from dea_bench.vision.walls import one_wall_bend, wall_bend, wall_marks

log = logging.getLogger(__name__)

DARK_GREY = 30.0  # a frame whose brightest 1 % is below this grey level shows nothing
# The edge locator's floor: what a frame of the same state repeats, and so what no number of
# its frames averages away (pixel phase, the blur's and the tone curve's pull left after
# blur.py's correction, compression, the backdrop's texture under the edge). See docs/vision.md.
SYSTEMATIC_PX = 0.08
# A stated +- tolerance (the pipe's radius, a given scale) is read as a uniform
# distribution between its limits: its standard uncertainty is the tolerance / sqrt(3).
UNIFORM_SIGMA = 1.0 / math.sqrt(3.0)
_STEEP_SLOPE = 1.0  # flanks steeper than this (dv/du) are measured along rows
_CONTINUITY_COLUMNS = 11
_CONTINUITY_PX = 3.0
_MIN_SIDE_POINTS = 3  # the top must be seen on both sides of the apex
# The top's edge step over the flanks': light falloff and vignetting keep it within this.
_TOP_STEP_RANGE = (0.7, 1.4)
# Something crossing the outline (outline_kink): the smooth-curve test's band and limit.
_KINK_BAND = 0.4
_KINK_PX = 1.0
_KINK_PER_WIDTH = 0.35
_KINK_PER_HEIGHT = 0.006  # the quartic's own misfit grows with the dome's size in px
# The tone curve is estimated from the top's profile when its edge is at least this wide (10-90 %).
_GAMMA_MIN_WIDTH_PX = 4.0
# ...and taken only when clearly a tone curve (sRGB ~2.2): a linear camera's noisy profile
# gives 1-1.2, whose small corrections would only add noise.
_GAMMA_SEEN = 1.5
# A flat dark top this far above the rim (px, or share of its width) is no membrane on it.
_FLAT_ABOVE_RIM_PX = 12.0
# A dome is symmetric: a footprint whose centre strays this far from the apex has a hidden flank.
_LOPSIDED_PX = 2.0
_LOPSIDED_SHARE = 0.01
_FLAT_ABOVE_RIM_SHARE = 0.05
# Top edges this close under a cable's band (px, beyond its own blur) are pulled by it: left out.
_CABLE_MARGIN_PX = 3.0
# Something crossing a flank is left out of a track's searches; the top is tracked when it
# comes no nearer than this (along the rim, px) to the band the top is searched in.
CROSSING_GAP_PX = 8.0
_MIN_TRACK_COLUMNS = 12  # of the top's band, for a track
# Where a dome stands on the clamp, its flanks' column edges come down to within this of the
# rim: the edges within 2.5 px of it are not counted (grease_end_px) and the next ones are a
# px or two apart (4 px), and a blurred kink at the clamp fades the edge over about two of
# its 10-90 % widths (2.2 at most on frames of domes reaching the clamp under a defocus).
_FLANK_END_PX = 4.0
_FLANK_END_PER_WIDTH = 2.5


@dataclass(frozen=True)
class Setting:
    """What one measurement is asked (the searched region's coordinates).

    offset_px: the region's (x, y) in the frame; frame_width_px: the frame's width (the
    rim row is reported at its middle column); rim_hint: the rim from the bench file;
    reference: the reference frame's region, gray; known_rim: the rim of the previous
    frame (so that a vanished dome is "no_dome", not "no_rim"); lens: the lens the frame is
    corrected for (the image measured is the corrected one), or None.
    """

    pipe_radius_m: float
    metres_per_pixel: float | None
    profile_points: int
    offset_px: tuple[int, int]
    frame_width_px: int
    image_shape: tuple[int, ...]
    roi_px: tuple[int, int, int, int] | None
    rim_hint: RimLine | None = None
    reference: np.ndarray | None = None
    known_rim: RimLine | None = None
    camera_distance_m: float | None = None
    elevation_hint_rad: float | None = None
    gamma: float | None = None
    pipe_radius_tolerance: float = 0.0  # relative, +-: the scale from the footprint
    metres_per_pixel_tolerance: float = 0.0  # relative, +-: a given scale's
    lens: Lens | None = None

    def border(self, side: str) -> str:
        """Name the border the dome ran into: of the frame, or of the region of interest."""
        return f"the {side} of the {'region of interest' if self.roi_px is not None else 'frame'}"


def detect(image: np.ndarray, setting: Setting) -> ProfileMeasurement:
    """Measure one frame (or its region of interest) without any previous frame."""
    gray = edges.to_gray(image)
    height, width = gray.shape
    if height < 32 or width < 32:
        return ProfileMeasurement("no_rim", detail=f"the searched region is {width}x{height} px: too small")
    factor = locate.coarse_factor(width)
    small = locate.shrink(gray, factor)
    noise = edges.noise_std(gray)
    if noise > 25.0:
        return ProfileMeasurement("no_rim", detail=f"the frame is mostly noise (pixel noise {noise:.0f} grey levels)")
    brightest = float(np.percentile(small, 99))
    if brightest < DARK_GREY:
        return ProfileMeasurement(
            "dark", detail=f"the frame is too dark to see the dome: its brightest 1 % is grey {brightest:.0f} of 255"
        )
    region, cable = _locate(gray, small, factor, setting)
    if region is None and factor > 1:  # a dome lower than a few coarse pixels: look closer
        factor = max(1, factor // 4)
        region, cable = _locate(gray, locate.shrink(gray, factor), factor, setting)
    if region is None:
        return _no_dome(gray, setting)
    if region.touches_top:
        return ProfileMeasurement("clipped", detail=f"the dome reaches {setting.border('top')}")
    if region.touches_left or region.touches_right:
        side = "left side" if region.touches_left else "right side"
        return ProfileMeasurement("clipped", detail=f"the dome runs off {setting.border(side)}")
    return _measure_region(gray, region, setting, noise, cable)


def _locate(
    gray: np.ndarray, small: np.ndarray, factor: int, setting: Setting
) -> tuple[locate.Region | None, occlusion.Cable | None]:
    """The dome's coarse region; with a cable crossing its top (occlusion.py), the region
    without the cable's band, and the cable."""
    reference_small = locate.shrink(setting.reference, factor) if setting.reference is not None else None
    ratio, light, thresholds = locate.dark_ratio(small, reference_small)
    found = locate.find_dome(small, ratio, light, factor, thresholds)
    if found is not None and (found.touches_top or found.touches_left or found.touches_right):
        found = occlusion.clear_of_what_reaches_in(found, small, ratio, light, factor, thresholds)
    cable = occlusion.find_cable(ratio, factor, thresholds[0]) if reference_small is None else None
    if cable is not None:
        cut = locate.find_dome(small, cable.erased(ratio, factor), light, factor, thresholds)
        if cut is not None and occlusion.cable_on_top(cable, cut.top_px, cut.columns_px, factor):
            return cut, cable
    return found, None


def _measure_region(
    gray: np.ndarray, region: locate.Region, setting: Setting, noise: float, cable: occlusion.Cable | None = None
) -> ProfileMeasurement:
    """The sub-pixel stages on a located dome (noise: the pixel noise, grey levels; cable: a band
    crossing its top, whose columns' edges are left out)."""
    f = region.factor
    half = f + 6
    contrast = max(region.backdrop_grey - region.dome_grey, 10.0)
    # The coarse region misses the lowest part of the flanks (all of them on a low dome):
    # search further out. Beyond the feet the search finds at most the rim or a cut line.
    extra = 2 * f + 3 + (int(0.5 * (region.last_px - region.first_px)) if region.height_px < 4 * f else 0)
    x = np.arange(int(region.first_px) - extra, int(math.ceil(region.last_px)) + extra)
    x = x[(x >= 0) & (x < gray.shape[1])]
    y_guess = np.interp(x + 0.5, region.columns_px, region.top_px)
    y, strength, whole = edges.column_edges(gray, x, y_guess, half, darker_below=True, threshold=0.4 * contrast)
    valid = whole & (strength > 0.3 * contrast) & _continuous(y)
    if np.count_nonzero(valid) < 12:
        return ProfileMeasurement("weak_edge", detail=f"only {np.count_nonzero(valid)} columns show the top edge")
    if cable is not None:  # the outline there is the cable's edge, or pulled by it
        valid &= ~cable.hides(x + 0.5, y, _CABLE_MARGIN_PX)
        if np.count_nonzero(valid) < 12:
            why = f"{cable.where(setting.offset_px)}: too little outline is left"
            return ProfileMeasurement("occluded", detail=why)
    x_top, y_top, step_top = x[valid] + 0.5, y[valid], strength[valid]
    # The tone curve and a wide blur pull the edge into the dark (blur.py): measured at the top.
    # With the camera's gamma given, always; else estimated, on a wide edge only (a sharp edge
    # has too few samples across it to tell the tone curve, and a small bias).
    flat = blur.apex_band(x_top, y_top)
    top_bias, gamma, edge_width = blur.edge_profile(
        gray, x_top[flat], y_top[flat], darker_below=True, gamma=setting.gamma
    )
    if setting.gamma is None and not (edge_width >= _GAMMA_MIN_WIDTH_PX and gamma >= _GAMMA_SEEN):
        top_bias, gamma = 0.0, 1.0
    y_top = blur.shift_along_normal(x_top, y_top, top_bias)
    foot = _foot(gray, region, setting, half, contrast)
    if foot is None:
        return ProfileMeasurement("no_rim", detail="the dome's foot on the rim is not seen")
    if setting.rim_hint is None:
        own = _own_rim(gray, region, foot.line, x_top, y_top, step_top, half, contrast, edge_width)
        if isinstance(own, ProfileMeasurement):
            return own
        rim, rim_method, elevation, (x_top, y_top, step_top) = own
    else:
        # The bench's rim, checked against the frame's own: a hint the frame contradicts (the
        # camera moved since it was written) is not trusted.
        checked = _check_hint(gray, region, setting, (x_top, y_top, step_top), half, contrast, noise, edge_width)
        if isinstance(checked, str):
            return ProfileMeasurement("bad_hint", detail=checked)
        rim, rim_method, elevation = foot.line, "given", checked
    if rim_method in ("foot", "feet") and (setting.gamma is not None or gamma >= _GAMMA_SEEN):
        rim = _unbiased_rim(gray, rim, elevation, x_top, gamma)
    base = ProfileMeasurement(
        "ok",
        rim_source=rim_method,
        tilt_rad=rim.tilt_rad,
        rim_row_px=_middle_row(rim, setting),
    )
    u, v = rim.to_rim(x_top, y_top)
    rise = _rise(u, v)
    if rise < NO_DOME_PX:
        # A flat membrane lies on the rim; a flat dark thing well above it is something else.
        lying = float(np.median(v))
        if lying > max(_FLAT_ABOVE_RIM_PX, _FLAT_ABOVE_RIM_SHARE * float(np.ptp(x_top))):
            x_mid = float(np.median(x_top)) + setting.offset_px[0]
            why = (
                f"a flat dark line {lying:.0f} px above the rim (near column {x_mid:.0f}), not a membrane lying on"
                " it: something crosses the view (a cable?)"
            )
            return replace(base, quality="occluded", detail=why)
        return _flat_result(base, max(rise, 0.0), setting)
    cleaned = None
    if cable is not None:  # the top is behind it: the apex from the outline's symmetric curve either side
        top = float(np.max(v))
        cleaned = occlusion.clean_outline(u, v, occlusion.gap_middle(u, v), top, *_crossing_bounds(edge_width))
        apex = occlusion.apex_from_outline(u, v, cleaned) if cleaned is not None else None
        if cleaned is None or apex is None:
            why = f"{cable.where(setting.offset_px)}: too little of the outline is seen either side of it"
            return replace(base, quality="occluded", detail=why)
        keep = cleaned.kept
        u, v, x_top, y_top, step_top = u[keep], v[keep], x_top[keep], y_top[keep], step_top[keep]
        note = f"{cable.where(setting.offset_px)}: the apex is the outline's symmetric curve on the axis"
        base = replace(base, detail=note)
    else:
        apex = fit_apex(u, v)
    if apex is None:
        return replace(base, quality="weak_edge", detail="the top of the dome has no clear maximum")
    if elevation is not None:
        base = replace(base, elevation_rad=elevation.elevation_rad, elevation_std_rad=elevation.elevation_std_rad)
    hinted = setting.elevation_hint_rad
    if hinted is not None:
        seen = elevation.elevation_rad if elevation is not None else 0.0
        seen_std = (
            elevation.elevation_std_rad
            if elevation is not None
            else math.asin(min(1.0, 0.5 / max(0.5 * float(np.ptp(x_top)), 1.0)))
        )  # a straight foot: the bow is below 0.5 px
        if abs(seen - hinted) > 3.0 * seen_std + math.radians(0.5):
            warning = (
                f"the camera's elevation given ({math.degrees(hinted):+.2f} deg) disagrees with the frame's"
                f" ({math.degrees(seen):+.2f} +- {math.degrees(seen_std):.2f} deg): the frame's is used"
            )
            base = base.noted(warning)
    if cable is None and _top_sides(u, v, apex) < _MIN_SIDE_POINTS:
        return replace(base, quality="weak_edge", detail="the top of the dome is not seen on both sides of its apex")
    # Something crossing the outline (a tool, a finger, a streak): its columns left out (occlusion.py).
    # What strays beyond the noise, the blur and the curve's own misfit is left out.
    limit = max(_KINK_PX, _KINK_PER_WIDTH * edge_width, _KINK_PER_HEIGHT * apex.height_px)
    if cable is None:
        cleaned = occlusion.clean_outline(u, v, apex.u_px, apex.height_px, *_crossing_bounds(edge_width))
    if cable is None and cleaned is not None and cleaned.runs:
        keep = cleaned.kept
        u, v, x_top, y_top, step_top = u[keep], v[keep], x_top[keep], y_top[keep], step_top[keep]
        refit = fit_apex(u, v)
        if refit is None or _top_sides(u, v, apex) < _MIN_SIDE_POINTS:
            why = f"{occlusion.where(cleaned, rim, setting.offset_px)}: too little of the top is left to fit"
            return replace(base, quality="occluded", detail=why)
        apex = refit
    hidden = _hidden_top(v, step_top, apex)
    if hidden:
        return replace(base, quality="weak_edge", detail=hidden)
    # (Under a cable the top is the symmetric curve, fitted on the points on it: no quartic to kink.)
    crossed = outline_kink(u, v, apex, limit) if cable is None else None
    if crossed is not None:
        kink_px, at_u = crossed
        x_at, y_at = rim.from_rim(at_u, float(apex.predict(np.array([at_u]))[0]))
        why = (
            f"the dome's outline has a kink of {kink_px:.1f} px near ({x_at + setting.offset_px[0]:.0f},"
            f" {y_at + setting.offset_px[1]:.0f}) px: something crosses it (a cable behind, a tool in front)"
        )
        return replace(base, quality="occluded", detail=why)
    steep = _steep_flanks(gray, rim, u, v, apex, top_bias)
    if cleaned is not None and cleaned.runs and _lens_bent(gray, rim, u, v, apex, steep, edge_width, setting):
        cleaned = None  # a lens, not a crossing: distorted below, and measured again for the lens
    note = ""  # what crosses a flank, left out (said on the frame and on each tracked from it)
    if cleaned is not None and cleaned.runs:  # a hidden flank's foot is the other one's mirrored
        footprint, mirrored = occlusion.footprint_around(cleaned, u, v, apex, steep, edge_width)
        why = occlusion.where(cleaned, rim, setting.offset_px)
        if footprint is None:
            return replace(base, quality="occluded", detail=f"{why}: the footprint is hidden on both sides")
        note = f"{why}, left out" + (f"; the {mirrored} foot mirrored about the axis" if mirrored else "")
        base = base.noted(note)
    else:
        footprint = fit_footprint(u, v, apex, steep, blur_px=edge_width)
    if elevation is not None and footprint is not None and elevation.bow_px > 0 and elevation.elevation_rad > 0:
        # (From below the feet are behind the pipe's near wall: the flanks are fitted higher up.)
        footprint = _footprint_seen_from(footprint, u, v, apex, elevation.elevation_rad)
    if footprint is None and setting.rim_hint is None and setting.metres_per_pixel is not None:
        # (Without a scale such a frame has no apex in metres: bad_scale, below.)
        short = _flanks_end_above_rim(u, v, apex, edge_width)
        if short:
            return replace(base, quality="no_rim", detail=short)
    outlines, margin_clamp = None, None
    if footprint is not None and setting.rim_hint is None:
        slopes = (flank_slope(u, v, apex, True), flank_slope(u, v, apex, False))
        outlines = clear_outlines(gray, rim, footprint, slopes, noise, edge_width)
    if outlines is not None and footprint is not None:
        # The grease stops short of the clamp: the clamp is where the clear outline meets the pipe.
        found = clamp_from_outlines(gray, rim, footprint, outlines, edge_width, noise, top_bias)
        if isinstance(found, str):
            why = (
                "the grease stops short of the clamp: a clear membrane's outline goes on"
                f" {min(o.depth_reached_px for o in outlines):.0f} px below the grease's lower edge beside it (an"
                f" electrode short of the clamp), but its end is not measured ({found}); give rim_row_px and"
                " metres_per_pixel"
            )
            return replace(base, quality="no_rim", detail=why)
        off_plane = in_clamp_plane(gray, found, rim, noise, region.dome_grey + 0.5 * contrast)
        if not off_plane and elevation is not None and elevation.elevation_rad < 0.0:
            off_plane = "the camera is below the clamp plane (the grease's underside shows through the pipe)"
        if off_plane:
            why = f"the grease stops short of the clamp, and {off_plane}; give rim_row_px and metres_per_pixel"
            return replace(base, quality="no_rim", detail=why)
        rim, rim_method, footprint, elevation = found.rim, "clear_margin", found.footprint, None
        margin_clamp = found  # (the grease's lower edge rises with the dome: a track checks the pipe's top)
        u, v = rim.to_rim(x_top, y_top)
        apex = fit_apex(u, v)
        if apex is None:
            return replace(base, quality="weak_edge", detail="the top of the dome has no clear maximum")
        base = replace(
            base,
            rim_source=rim_method,
            tilt_rad=rim.tilt_rad,
            rim_row_px=_middle_row(rim, setting),
            elevation_rad=None,
            elevation_std_rad=None,
        )
    lopsided_ok, bent_one = True, ""
    if footprint is not None:
        lopsided = _lopsided(footprint, apex)
        # (A lens off-centre stretches one flank more than the other: the walls bending say so,
        # and the frame is then `distorted`, measured again for the lens: lens_estimate.py.)
        lopsided_ok = not lopsided
        if not lopsided_ok:
            bent_one = _bent_walls(gray, rim, footprint, setting, one_wall=True)
        if not (lopsided_ok or bent_one):
            side = "right" if lopsided < 0 else "left"
            why = (
                f"the footprint's centre is {lopsided:+.1f} px from the apex: its {side} flank is hidden or"
                " bent (a finger or a tool in front of it?)"
            )
            return replace(base, quality="occluded", detail=why)
    footprint_px = footprint.width_px if footprint is not None else None
    apex_seen, view_px = seen_from(apex, elevation, footprint_px, setting)
    result = _with_scale(base, apex_seen, view_px, rim, footprint, setting)
    # (Lopsided, its walls were asked already, the one in the frame alone if need be.)
    bent = bent_one or (_bent_walls(gray, rim, footprint, setting) if footprint is not None and lopsided_ok else "")
    if bent:  # the apex in px and the scale stay, for the record; no apex in metres
        result = replace(result, quality="distorted", apex_deflection_m=None, apex_uncertainty_m=None, detail=bent)
    if setting.profile_points > 0 and result.metres_per_pixel is not None:
        mpp = result.metres_per_pixel
        axis = footprint.centre_u_px if footprint is not None else apex.u_px
        pu, pv = u, v
        if footprint is not None:  # the edge ends above the clamp: the profile meets the rim at the feet
            pu = np.concatenate((u, [footprint.left_u_px, footprint.right_u_px]))
            pv = np.concatenate((v, [0.0, 0.0]))
        r_px, delta_px = symmetric_profile(pu, pv, axis, setting.pipe_radius_m / mpp, setting.profile_points)
        result = replace(result, radius_m=r_px * mpp, deflection_m=delta_px * mpp)
    check = (foot.check_x_px, foot.check_y_px)
    if margin_clamp is not None:  # the pipe's top beside the feet, where the clamp was found
        check = (np.floor(margin_clamp.level_x_px).astype(np.int64), margin_clamp.level_y_px)
    track = None  # under a cable a tracked band would search the top's crossed columns whole: from scratch
    if cable is None:
        crossings = cleaned.runs if cleaned is not None else ()
        track = _track(
            setting, rim, rim_method, check, x_top - 0.5, y_top, step_top, u, v, apex, half, contrast, result, footprint
        )
        if track is not None:
            step = margin_clamp.level_step if margin_clamp is not None else None
            track = replace(track, top_bias_px=top_bias, check_step=step)
        track = _past_crossing(track, crossings, rim, note) if track is not None and crossings else track
    if track is not None and elevation is not None:
        track = replace(track, elevation=elevation)
    if track is not None and footprint is not None:  # the walls a tracked frame re-measures
        centre_x, _ = rim.from_rim(footprint.centre_u_px, 0.0)
        track = replace(track, walls=wall_marks(gray, rim, centre_x, 0.5 * footprint.width_px))
    return replace(result, geometry=_geometry(setting, rim, x_top - 0.5, y_top, apex, footprint), track=track)


Edge = tuple[np.ndarray, np.ndarray, np.ndarray]  # the top edge's columns, rows and steps


def _flanks_end_above_rim(u: np.ndarray, v: np.ndarray, apex: ApexFit, edge_width_px: float) -> str:
    """Why the rim found may not be the clamp when no footprint was extrapolated, or "".

    u, v: the top edge in the rim's coordinates (px); edge_width_px: its 10-90 % width. A flank
    whose column edge ends well above the rim (more than _FLANK_END_PX + _FLANK_END_PER_WIDTH
    widths) does not stand on it: the grease stops short of the clamp (its ring's lower edge is
    then the rim found, and the clear membrane's outline going on below it is looked for from
    the footprint, which is missing), or the foot is hidden. The apex above that rim would be
    off by the membrane's height at the grease's end (tens of px): with a scale given, no apex
    is reported (without one the frame has none anyway: bad_scale; a dome reaching the clamp
    under a wide defocus may end as high and is not called short). (From below the clamp plane
    the pipe's near wall hides the foot too: such a frame is flagged as well; nothing in it
    tells the two apart.)
    """
    allowed = _FLANK_END_PX + _FLANK_END_PER_WIDTH * edge_width_px
    ends = [grease_end_px(u[side], v[side]) for side in (u < apex.u_px, u > apex.u_px)]
    if max(ends) <= allowed:
        return ""
    return (
        f"the dome's flanks end {ends[0]:.0f} and {ends[1]:.0f} px above the rim found (left, right; more than"
        f" the {allowed:.0f} px a blurred foot fades over) and no footprint is extrapolated: the grease may stop"
        " short of the clamp (an electrode short of it), or the foot is hidden; give rim_row_px and"
        " metres_per_pixel"
    )


def _own_rim(
    gray: np.ndarray,
    region: locate.Region,
    foot: RimLine,
    x_top: np.ndarray,
    y_top: np.ndarray,
    step_top: np.ndarray,
    half: int,
    contrast: float,
    edge_width: float = 0.0,
) -> tuple[RimLine, str, perspective.Elevation | None, Edge] | ProfileMeasurement:
    """The rim the frame shows by itself: the clamp line through the feet when the foot bows
    (the camera's elevation), else the foot, corrected by a cut line beside the feet; with the
    top edge's points that see a flank. A ProfileMeasurement ("no_rim") when the bowed foot is
    not one ellipse."""
    elevation = _elevation(gray, foot, x_top, y_top, half, contrast, edge_width)
    if elevation is not None and elevation.residual_px > perspective.ELLIPSE_RMS_PX:
        why = (
            f"the dome's lower edge bows by {elevation.bow_px:+.1f} px but is not one ellipse (rms"
            f" {elevation.residual_px:.1f} px): the pipe's top, a band or the grease's underside mixed in; give"
            " rim_row_px"
        )
        return ProfileMeasurement("no_rim", detail=why)
    if elevation is not None:
        # The dark region's bottom: the dome's own (first rise going down from its top edge).
        # From below, the pipe's near wall ends the dome above the ellipse fitted (the grease's
        # underside seen through the bore, a second dark band): the elevation is negative. A
        # column whose dome ends within a few px of its top edge sees no flank.
        bottom = _dark_bottom(gray, x_top, y_top, elevation.lower_edge(x_top), region.dome_grey, contrast)
        middle = np.abs(x_top - elevation.centre_px) < 0.2 * elevation.half_axis_px
        if np.count_nonzero(middle) >= 5:
            gap = float(np.median((elevation.lower_edge(x_top) - bottom)[middle]))
            if elevation.bow_px > 0 and gap > 3.0:
                elevation = replace(elevation, elevation_rad=-elevation.elevation_rad)
        clear = bottom - y_top > 3.0
        return elevation.clamp, "feet", elevation, (x_top[clear], y_top[clear], step_top[clear])
    # The foot may be half a cut line off the rim: look for the line beside the feet,
    # found with the foot as the rim (an error of half a line moves them ~1 px).
    rim, method = foot, "foot"
    feet = _feet_x(rim, x_top, y_top, edge_width)
    if feet is not None:
        length = min(max(0.07 * 0.5 * (feet[1] - feet[0]), 6.0), 60.0)
        rim, method = rim_from_foot(gray, foot, feet, length, max(8, 2 * half))
    return rim, method, None, (x_top, y_top, step_top)


def _check_hint(
    gray: np.ndarray,
    region: locate.Region,
    setting: Setting,
    edge: Edge,
    half: int,
    contrast: float,
    noise: float,
    edge_width: float,
) -> perspective.Elevation | None | str:
    """Why the bench's rim hint does not match the frame (str), or the frame's elevation when its
    foot bows (None: level, or the frame cannot tell its rim by itself, which is what a hint is for).

    The frame's own rim (`_own_rim`, found without the hint) must lie on the hint at the feet
    and under the apex, within 3 of its standard errors and what the frame cannot tell: half a
    cut line's width when the rim is the bare foot (max(1.5 px, 0.3 % of the footprint)), the
    perspective's largest shift of the clamp line for a camera 0.12 m away when it is the
    clamp line through bowed feet (`perspective.py`), and 1 px at least (a hint closer than
    that moves the apex by less than the frame's own biases). A hint well below the
    frame's rim is right only where the grease stops short of the clamp: a clear membrane's
    outline then goes on from the grease's feet down to it (`margin.py`).
    """
    hint = setting.rim_hint
    assert hint is not None
    x_top = edge[0]
    foot = _foot(gray, region, replace(setting, rim_hint=None), half, contrast)
    if foot is None:
        return None
    own = _own_rim(gray, region, foot.line, *edge, half, contrast, edge_width)
    if isinstance(own, ProfileMeasurement):
        return None
    rim, method, elevation, (xt, yt, _) = own
    feet = _feet_x(rim, xt, yt, edge_width) or (float(x_top.min()), float(x_top.max()))
    at = np.array([feet[0], 0.5 * (feet[0] + feet[1]), feet[1]])
    delta = np.asarray(hint.row_at(at), dtype=np.float64) - np.asarray(rim.row_at(at), dtype=np.float64)
    width = feet[1] - feet[0]
    sigma = max(rim.std_at(float(x)) for x in at)
    # The clamp line's model floor is a bias of the frame's own line, not noise: once, not thrice.
    floor = elevation.clamp_floor_px if elevation is not None and rim is elevation.clamp else 0.0
    sigma = math.sqrt(max(sigma * sigma - floor * floor, 0.0))
    if method == "foot":
        unknown = max(1.5, 0.003 * width)
    elif elevation is not None:
        near, _ = perspective.distance_range_over_radius(setting.pipe_radius_m, setting.camera_distance_m)
        unknown = 1.0 + perspective.perspective_offset_px(
            elevation.half_axis_px, 0.5 * width, 0.0, abs(elevation.elevation_rad), near
        )
    else:
        unknown = 0.0
    allowed = 3.0 * sigma + floor + max(unknown, 1.0)
    if float(np.max(np.abs(delta))) <= allowed:
        return elevation
    x_mid = float(at[1]) + setting.offset_px[0]
    seen = float(rim.row_at(at[1])) + setting.offset_px[1]
    given = float(hint.row_at(at[1])) + setting.offset_px[1]
    if float(np.min(delta)) > allowed:  # the hint below the frame's rim: an electrode short of the clamp?
        u, v = rim.to_rim(xt, yt)
        apex = fit_apex(u, v)
        footprint = fit_footprint(u, v, apex) if apex is not None else None
        if apex is not None and footprint is not None:
            slopes = (flank_slope(u, v, apex, True), flank_slope(u, v, apex, False))
            reached = clear_margin(gray, rim, footprint, slopes, noise, edge_width)
            # The outline ends where the membrane meets the pipe: seen level or from above at the
            # clamp line (within the perspective's shift); seen from below of the grease's ring, the
            # pipe's near wall hides its end, up to its outer radius x sin e higher. (From below the
            # clamp plane but above the ring's, that is not told: such a hint is refused.)
            below = elevation is not None and elevation.elevation_rad < 0.0
            hidden = 1.5 * 0.5 * width * abs(math.sin(elevation.elevation_rad)) if below and elevation else 0.0
            expected = float(np.median(delta))
            log.debug("hint check: the clear outline reaches %s px, the hint %.1f px below", reached, expected)
            if reached is not None and expected - allowed - hidden <= reached <= expected + allowed:
                return elevation
    source = {"feet": "the clamp line through its feet", "foot": "its foot"}.get(method, f"the pipe's {method}")
    return (
        f"the rim given (row {given:.1f} px at column {x_mid:.0f}) does not match the frame: the dome stands on"
        f" {source} at row {seen:.1f} px, {float(np.max(np.abs(delta))):.1f} px off at the feet or under the apex"
        f" (more than the {allowed:.1f} px the frame cannot tell): has the camera moved? Correct or remove"
        " rim_row_px and tilt_rad"
    )


def _lens_bent(
    gray: np.ndarray,
    rim: RimLine,
    u: np.ndarray,
    v: np.ndarray,
    apex: ApexFit,
    steep: dict[str, tuple[np.ndarray, np.ndarray]],
    edge_width: float,
    setting: Setting,
) -> bool:
    """True where a flank that leaves its continuation is a lens's doing: a lens off-centre
    stretches the outer flank (to a crossing's break) and bends the pipe's wall beside it,
    while a finger, a tool or a streak in front leaves the wall straight. The footprint
    fitted over the whole outline is then lopsided and the walls bend (`_bent_walls`)."""
    if setting.lens is not None:
        return False
    plain = fit_footprint(u, v, apex, steep, blur_px=edge_width)
    return plain is not None and bool(_lopsided(plain, apex)) and bool(_bent_walls(gray, rim, plain, setting, True))


def _bent_walls(gray: np.ndarray, rim: RimLine, footprint: Footprint, setting: Setting, one_wall: bool = False) -> str:
    """Why the pipe's walls say the lens distorts (walls.py), or "". one_wall: where the other
    wall may lie beyond the frame's edge, the one seen is asked alone (a lopsided footprint)."""
    centre_x, _ = rim.from_rim(footprint.centre_u_px, 0.0)
    frame_centre_x = setting.frame_width_px / 2.0 - setting.offset_px[0]
    bend = wall_bend(gray, rim, centre_x, 0.5 * footprint.width_px, frame_centre_x)
    if bend is None and one_wall:
        bend = one_wall_bend(gray, rim, centre_x, 0.5 * footprint.width_px, frame_centre_x)
    if bend is None or not bend.distorted:
        return ""
    corrected = "even in the frame corrected for the lens given, " if setting.lens is not None else ""
    if len(bend.points_px) == 1:
        return (
            f"{corrected}the pipe's straight wall (the only one in the frame) bows by {bend.bow_px:+.1f} px (away"
            f" from the frame's centre; +- {bend.bow_std_px:.2f}) over {bend.rows_px} rows, and the footprint is"
            " lopsided: the camera's lens distorts; give the [camera] lens (dea-bench calibrate-camera)"
        )
    return (
        f"{corrected}the pipe's straight walls bow by {bend.bow_px:+.1f} and {bend.other_bow_px:+.1f} px (away"
        f" from the frame's centre; +- {bend.bow_std_px:.2f}) over {bend.rows_px} rows: the camera's lens distorts,"
        " and moves the apex against the footprint by as much or more; give the [camera] lens"
        " (dea-bench calibrate-camera)"
    )


def _foot(gray: np.ndarray, region: locate.Region, setting: Setting, half: int, contrast: float) -> Foot | None:
    """The dome's lower edge under its middle 60 %; with a rim hint, the hint (and the foot's
    columns, to check in later frames that the view did not move)."""
    centre = region.apex_col_px
    reach = 0.6 * 0.5 * (region.last_px - region.first_px)
    columns = np.arange(int(centre - reach), int(centre + reach) + 1)
    columns = columns[(columns >= 0) & (columns < gray.shape[1])]
    if columns.size < 8:
        return None
    guess = np.interp(columns + 0.5, region.columns_px, region.rim_px)
    if setting.rim_hint is not None:
        guess = np.asarray(setting.rim_hint.row_at(columns + 0.5), dtype=np.float64)
    foot = find_foot(gray, columns, guess, half, contrast)
    if setting.rim_hint is not None:
        empty = np.zeros(0, dtype=np.int64)
        checks = (foot.check_x_px, foot.check_y_px) if foot is not None else (empty, np.zeros(0))
        return Foot(setting.rim_hint, *checks)
    return foot


def _elevation(
    gray: np.ndarray,
    foot: RimLine,
    x_top: np.ndarray,
    y_top: np.ndarray,
    half: int,
    contrast: float,
    edge_width: float = 0.0,
) -> perspective.Elevation | None:
    """The camera's elevation and the clamp line from the foot's bow (None: the foot is straight).

    The footprint's ends depend on the line they are extrapolated to, and the bow's fit on
    the footprint: a few rounds, each from the last clamp line.
    """
    line = foot
    found = None
    for _ in range(4):
        seen = _seen_feet(line, x_top, y_top, edge_width)
        if seen is None:
            return found
        feet, hidden = seen  # (the lower edge under a flank hidden to its foot is the occluder's)
        estimate = perspective.estimate(gray, foot, feet, max(2 * half, 10), contrast, hidden)
        if estimate is None:
            return found
        moved = abs(float(estimate.clamp.row_at(estimate.clamp.x0_px)) - float(line.row_at(estimate.clamp.x0_px)))
        found, line = estimate, estimate.clamp
        if moved < 0.05:
            break
    return found


def _unbiased_rim(
    gray: np.ndarray, rim: RimLine, elevation: perspective.Elevation | None, x_top: np.ndarray, gamma: float
) -> RimLine:
    """The rim moved by the foot's own edge bias (blur.py), measured under the dome's middle
    along the lower edge (the ellipse's near half, or the straight foot), with the top's gamma."""
    if x_top.size < 12:
        return rim
    centre = elevation.centre_px if elevation is not None else 0.5 * (float(x_top.min()) + float(x_top.max()))
    reach = 0.3 * (float(x_top.max()) - float(x_top.min()))
    x = np.arange(int(centre - reach), int(centre + reach) + 1, 2) + 0.5
    y = elevation.lower_edge(x) if elevation is not None else np.asarray(rim.row_at(x), dtype=np.float64)
    ok = np.isfinite(y)
    bias, _ = blur.edge_bias(gray, x[ok], y[ok], darker_below=False, gamma=gamma)
    return rim.lowered(bias) if bias != 0.0 else rim


def _footprint_seen_from(footprint: Footprint, u: np.ndarray, v: np.ndarray, apex: ApexFit, e: float) -> Footprint:
    """The footprint without the far side's rise near the feet (perspective.py): seen at e, the
    silhouette near a foot stands |u| sin^2 e / (2 m cos e) above the meridian (m its slope
    there), so each flank extrapolates |u| sin^2 e / (2 m^2) too far out."""
    ends = []
    for end, left in ((footprint.left_u_px, True), (footprint.right_u_px, False)):
        slope = flank_slope(u, v, apex, left)
        if not (math.isfinite(slope) and slope > 0.2):
            return footprint
        ends.append(end - (end - apex.u_px) * math.sin(e) ** 2 / (2.0 * slope**2))
    shift = abs((ends[1] - ends[0]) - footprint.width_px)
    return Footprint(ends[0], ends[1], math.hypot(footprint.width_std_px, 0.25 * shift))


def _dark_bottom(
    gray: np.ndarray, x: np.ndarray, top: np.ndarray, lower: np.ndarray, dome_grey: float, contrast: float
) -> np.ndarray:
    """Per top-edge point, the first row below it (whole px) where the dome's darkness ends:
    the first pixel brighter than the dome by 40 % of the contrast, from 2 px under its top
    edge down to 3 px under the fitted lower edge (that row + 1 when none)."""
    height = gray.shape[0]
    lower = np.where(np.isfinite(lower), lower, top + 3.0)
    start = np.clip(np.floor(top).astype(np.int64) + 2, 0, height - 1)
    stop = np.clip(np.ceil(np.maximum(lower, top + 3.0)).astype(np.int64) + 3, 1, height)
    span = int(np.max(stop - start)) if x.size else 0
    if span <= 0:
        return stop.astype(np.float64)
    rows = start[:, None] + np.arange(span)[None, :]
    inside = rows < stop[:, None]
    columns = np.broadcast_to(np.clip(np.floor(x).astype(np.int64), 0, gray.shape[1] - 1)[:, None], rows.shape)
    values = edges.to_gray(gray)[np.minimum(rows, height - 1), columns].astype(np.float64)
    bright = inside & (values > dome_grey + 0.4 * contrast)
    first = np.where(bright.any(axis=1), np.argmax(bright, axis=1), stop - start)
    return (start + first).astype(np.float64)


def seen_from(
    apex: ApexFit, elevation: perspective.Elevation | None, footprint_px: float | None, setting: Setting
) -> tuple[ApexFit, float]:
    """The apex above the clamp plane from the silhouette's top seen at the elevation
    (perspective.py), and the standard uncertainty this view adds (px; 0 for a level camera).

    The camera's distance (unknown here) moves the feet's line by (R / D) R sin e: its
    range goes into the uncertainty, with the elevation's. A rim given by the bench is the
    line through the feet itself, not the clamp ellipse's major axis: only the apex's own
    shift, a (a / D) sin e, is taken off.
    """
    if elevation is None:
        return apex, 0.0
    e, e_std = elevation.elevation_rad, elevation.elevation_std_rad
    curvature = -apex_curvature(apex)
    height = perspective.apex_from_silhouette(apex.height_px, curvature, e)
    step = max(e_std, 1e-4)
    slope = (perspective.apex_from_silhouette(apex.height_px, curvature, e + step) - height) / step
    radius_px = 0.5 * footprint_px if footprint_px is not None else elevation.half_axis_px
    near, far = perspective.distance_range_over_radius(setting.pipe_radius_m, setting.camera_distance_m)
    ellipse_half_px = elevation.half_axis_px if setting.rim_hint is None else 0.0
    offsets = [perspective.perspective_offset_px(ellipse_half_px, radius_px, height, e, d) for d in (near, far)]
    offset = 0.5 * (offsets[0] + offsets[1])
    offset_std = abs(offsets[0] - offsets[1]) / math.sqrt(12.0)  # uniform over the range
    return replace(apex, height_px=height - offset), math.hypot(slope * e_std, offset_std)


def apex_curvature(apex: ApexFit) -> float:
    """d2v/du2 of the fitted top at its maximum (1/px; negative for a dome)."""
    t = (apex.u_px - apex.centre_px) / apex.half_px
    second = sum(k * (k - 1) * c * t ** (k - 2) for k, c in enumerate(apex.coef) if k >= 2)
    return float(second) / apex.half_px**2


def _feet_x(rim: RimLine, x: np.ndarray, y: np.ndarray, edge_width: float = 0.0) -> tuple[float, float] | None:
    """Where the dome meets `rim` (columns, px), from its footprint; None when it has none."""
    seen = _seen_feet(rim, x, y, edge_width)
    return None if seen is None else seen[0]


def _seen_feet(
    rim: RimLine, x: np.ndarray, y: np.ndarray, edge_width: float = 0.0
) -> tuple[tuple[float, float], tuple[float, float] | None] | None:
    """`_feet_x`, and the columns (px, an open-ended span) of a flank something hides down to its
    foot, or None. A footprint off the apex has a flank crossed (a finger over its foot): its
    feet past what crosses it (occlusion.py; edge_width: the top edge's 10-90 % width, px)."""
    u, v = rim.to_rim(x, y)
    apex = fit_apex(u, v)
    if apex is None:
        return None
    footprint = fit_footprint(u, v, apex)
    hidden = None
    if footprint is None or _lopsided(footprint, apex):
        past = occlusion.feet_past(u, v, apex, *_crossing_bounds(edge_width), edge_width)
        if past is not None:
            footprint, span = past
            if span is not None:
                hidden = (_column(rim, span[0]), _column(rim, span[1]))
    if footprint is None:  # a low dome: its shallow flanks reach far, no pipe wall to look at is known
        return None
    return (_column(rim, footprint.left_u_px), _column(rim, footprint.right_u_px)), hidden


def _crossing_bounds(edge_width: float) -> tuple[float, float]:
    """What a real outline strays by off its smooth curve (px: its noise, or 0.35 of the top
    edge's 10-90 % width edge_width, px, as for the kink test) and the height (px) below which its
    flanks are not followed (4 px, or 1.25 widths: blur rounds the kink at the clamp over that,
    as for the footprint's fit), for occlusion.clean_outline."""
    return max(occlusion.OFF_MIN_PX, _KINK_PER_WIDTH * edge_width), max(4.0, 1.25 * edge_width)


def _column(rim: RimLine, u_px: float) -> float:
    """The column (px) on the rim at u_px along it (infinite u: the same infinity)."""
    return u_px if math.isinf(u_px) else float(rim.from_rim(u_px, 0.0)[0])


def _lopsided(footprint: Footprint, apex: ApexFit) -> float:
    """The footprint's centre from the apex (px) when beyond what a symmetric dome allows, else 0."""
    off = footprint.centre_u_px - apex.u_px
    return off if abs(off) > max(_LOPSIDED_PX, _LOPSIDED_SHARE * footprint.width_px) else 0.0


def _continuous(y_px: np.ndarray) -> np.ndarray:
    """True where the edge follows its neighbours: a few columns caught by dust or a glint
    jump away from the running median; a real edge, even a steep one, does not."""
    if y_px.size < _CONTINUITY_COLUMNS:
        return np.ones(y_px.size, dtype=bool)
    return np.abs(y_px - running_median(y_px, _CONTINUITY_COLUMNS)) < _CONTINUITY_PX


def running_median(values: np.ndarray, size: int) -> np.ndarray:
    """Return the running median over an odd `size` of neighbours, the ends padded with the end values.

    The same as scipy.ndimage.median_filter(values, size, mode="nearest") (a test holds
    them equal), without importing scipy.ndimage (0.3 s) into the vision of every run.
    """
    if size < 1 or size % 2 == 0:
        raise ValueError(f"running_median needs an odd window, got {size!r}")
    half = size // 2
    padded = np.pad(np.asarray(values, dtype=float), half, mode="edge")
    return np.asarray(np.median(sliding_window_view(padded, size), axis=1))


def top_step_ratio(v: np.ndarray, step: np.ndarray, apex: ApexFit) -> float | None:
    """The edge's step at the top over its step on the flanks (1 when the top is seen against
    the same backdrop; None without flanks to compare)."""
    top = v >= apex.height_px - max(0.15 * apex.height_px, 6.0)
    flanks = (v >= 0.3 * apex.height_px) & (v <= 0.7 * apex.height_px)
    if np.count_nonzero(top) < 6 or np.count_nonzero(flanks) < 6:
        return None
    return float(np.median(step[top])) / max(float(np.median(step[flanks])), 1e-9)


def _hidden_top(v: np.ndarray, step: np.ndarray, apex: ApexFit) -> str:
    """Why the top looks hidden (something in front of it, or right behind it), or ""."""
    ratio = top_step_ratio(v, step, apex)
    if ratio is None or _TOP_STEP_RANGE[0] <= ratio <= _TOP_STEP_RANGE[1]:
        return ""
    return (
        f"the dome's top is seen against something other than the backdrop beside it (its edge steps "
        f"{ratio:.0%} of the flanks'): hidden, or a dark object right behind it"
    )


def outline_kink(u: np.ndarray, v: np.ndarray, apex: ApexFit, limit_px: float = 1.0) -> tuple[float, float] | None:
    """(kink px, where u px) when the outline's upper 40 % is not one smooth curve, else None.

    A dome's top (cap, plate, membrane) follows a quartic over its upper 40 % to ~0.3 px; a
    cable or a tool crossing the outline leaves a straight run and a corner: the running
    median of the residuals (11 columns: noise and JPEG average out) strays by > limit_px (1 px;
    more for a blurred edge, a third of its 10-90 % width, and for a large dome, 0.6 % of its
    height: the quartic's own misfit).
    """
    band = v >= (1.0 - _KINK_BAND) * apex.height_px
    if np.count_nonzero(band) < 30:
        return None
    order = np.argsort(u[band])
    uu, vv = u[band][order], v[band][order]
    # Where the outline is steep (a tall dome's sides) a quartic in u no longer follows it:
    # the part sloping less than 1 (by the apex fit, then by this band's own fit).
    for _ in range(2):
        half = max(float(np.ptp(uu)) / 2.0, 1e-9)
        t = (uu - float(uu.mean())) / half
        coef = np.polynomial.polynomial.polyfit(t, vv, 4)
        slope = np.polynomial.polynomial.polyval(t, np.polynomial.polynomial.polyder(coef)) / half
        gentle = np.abs(slope) <= 1.0
        if np.count_nonzero(gentle) < 30:
            return None
        if np.all(gentle):
            break
        uu, vv = uu[gentle], vv[gentle]
    half = max(float(np.ptp(uu)) / 2.0, 1e-9)
    t = (uu - float(uu.mean())) / half
    coef = np.polynomial.polynomial.polyfit(t, vv, 4)
    residual = running_median(vv - np.polynomial.polynomial.polyval(t, coef), 11)
    worst = int(np.argmax(np.abs(residual)))
    if abs(float(residual[worst])) <= limit_px:
        return None
    return abs(float(residual[worst])), float(uu[worst])


def _rise(u: np.ndarray, v: np.ndarray) -> float:
    """How far the top rises above its own flanks (px): ~0 for a flat membrane of whatever
    thickness (flat to its ends), most of the height for a dome (which tapers to the rim).

    The flanks are taken at 85 % of the way from the middle to the ends of the part that
    stands more than 1 px above the rim.
    """
    raised = v > 1.0
    if np.count_nonzero(raised) < 10:
        return float(np.max(v)) if v.size else 0.0
    first, last = float(u[raised].min()), float(u[raised].max())
    middle, half = 0.5 * (first + last), 0.5 * (last - first)
    flanks = []
    for side in (-1.0, 1.0):
        near = raised & (np.abs(u - (middle + side * 0.85 * half)) <= 0.05 * half + 1.0)
        flanks.append(float(np.median(v[near])) if np.any(near) else 0.0)
    return float(np.sort(v)[-3]) - max(flanks)


def _with_scale(
    base: ProfileMeasurement, apex: ApexFit, view_px: float, rim: RimLine, footprint: Footprint | None, setting: Setting
) -> ProfileMeasurement:
    """Attach the scale, the apex in metres and its uncertainty (`apex_budget`)."""
    apex_x, _ = rim.from_rim(apex.u_px, 0.0)
    rim_px = rim.std_at(apex_x)
    apex_std_px = math.sqrt(apex.height_std_px**2 + rim_px**2 + view_px**2 + SYSTEMATIC_PX**2)
    measured = replace(
        base,
        apex_px=apex.height_px,
        apex_uncertainty_px=apex_std_px,
        apex_col_px=float(apex_x) + setting.offset_px[0],
        footprint_px=footprint.width_px if footprint is not None else None,
        footprint_std_px=footprint.width_std_px if footprint is not None else None,
    )
    scale = _scale(footprint, setting)
    if scale is None:
        detail = "the dome's footprint could not be extrapolated to the rim and no metres_per_pixel was given"
        return replace(measured, quality="bad_scale", detail=detail)
    mpp, mpp_std, source = scale
    budget = apex_budget(apex.height_px, apex.height_std_px, rim_px, view_px, mpp, mpp_std)
    result = replace(
        measured,
        apex_deflection_m=apex.height_px * mpp,
        apex_uncertainty_m=budget.total_m,
        metres_per_pixel=mpp,
        scale_source=source,
        budget=budget,
    )
    if footprint is not None and source != "pipe":
        implied = 2.0 * setting.pipe_radius_m / footprint.width_px
        off = implied / mpp - 1.0
        # What the two scales may differ by: the footprint's width, the pipe radius's and the
        # given scale's tolerances (uniform), and the extrapolated feet's few-tenths of a percent.
        allowed = max(
            SCALE_MISMATCH_SIGMAS
            * math.hypot(
                footprint.width_std_px / footprint.width_px,
                setting.pipe_radius_tolerance * UNIFORM_SIGMA,
                setting.metres_per_pixel_tolerance * UNIFORM_SIGMA,
            ),
            SCALE_MISMATCH_MIN,
        )
        if not (abs(off) <= allowed):  # a wrong pipe radius or a wrong metres_per_pixel: not "ok"
            note = (
                f"the footprint ({footprint.width_px:.1f} px across a {setting.pipe_radius_m * 1e3:g} mm pipe) "
                f"implies {implied:.4g} m/px, {off:+.1%} off the given {mpp:.4g} m/px (allowed {allowed:.1%}): "
                "a wrong pipe radius or metres_per_pixel"
            )
            result = result.noted(note, quality="scale_mismatch")
    parts = {  # the budget's terms, px
        "the perspective at this elevation, the camera's distance unknown (give [camera] distance_m)": view_px,
        "the footprint's extrapolation to the rim, the scale (give metres_per_pixel)": budget.scale_m / mpp,
        "the rim line (give rim_row_px)": budget.rim_m / mpp,
        "the top's fit (noise, blur, something on the outline)": math.hypot(budget.fit_m, budget.floor_m) / mpp,
    }
    if result.quality != "ok":
        return result
    return uncertain(result, parts)


def uncertain(result: ProfileMeasurement, parts: dict[str, float]) -> ProfileMeasurement:
    """`result` as "uncertain" when its apex's standard uncertainty is above what an "ok" apex may
    have (result.uncertainty_limit_px), naming the largest of `parts` (px); else as it is."""
    if (
        result.apex_deflection_m is None
        or result.apex_uncertainty_m is None
        or result.metres_per_pixel is None
        or result.apex_px is None
    ):
        return result
    total_px = result.apex_uncertainty_m / result.metres_per_pixel
    limit_px = uncertainty_limit_px(result.apex_px)
    if total_px <= limit_px:
        return result
    largest = max(parts, key=lambda name: parts[name])
    why = (
        f"the apex, {result.apex_deflection_m * 1e3:.3f} mm ({result.apex_px:.1f} px), is uncertain by"
        f" {total_px:.2f} px (1 sigma), more than the {limit_px:.2f} px an ok apex may be: mostly"
        f" {largest}, {parts[largest]:.2f} px"
    )
    return replace(result, quality="uncertain", apex_deflection_m=None, apex_uncertainty_m=None, detail=why)


# A given scale and the one the footprint implies disagree when they differ by more than
# this many standard uncertainties of their difference, and by at least this much (the
# feet's extrapolation: ~0.5 % narrow seen from below the clamp plane, docs/vision.md).
SCALE_MISMATCH_SIGMAS = 4.0
SCALE_MISMATCH_MIN = 0.03


def apex_budget(
    apex_px: float, fit_std_px: float, rim_std_px: float, view_std_px: float, mpp: float, mpp_std: float
) -> ApexBudget:
    """The apex's uncertainty by source (m) for an apex of apex_px (px) at mpp +- mpp_std (m/px):
    the fit's, the floor (SYSTEMATIC_PX), the rim's and the view's (px), and the scale's."""
    return ApexBudget(
        fit_m=fit_std_px * mpp,
        floor_m=SYSTEMATIC_PX * mpp,
        rim_m=rim_std_px * mpp,
        view_m=view_std_px * mpp,
        scale_m=abs(apex_px) * mpp_std,
    )


def _scale(footprint: Footprint | None, setting: Setting) -> tuple[float, float, str] | None:
    """Return (m/px, its standard uncertainty, source): the given scale, else the footprint's.

    The footprint's: 2 pipe_radius_m / its width, uncertain by the width's error (the flanks'
    extrapolation) and the pipe radius's stated tolerance; a given scale by its own tolerance.
    """
    if setting.metres_per_pixel is not None:
        mpp = setting.metres_per_pixel
        return mpp, mpp * setting.metres_per_pixel_tolerance * UNIFORM_SIGMA, "given"
    if footprint is None:
        return None
    mpp = 2.0 * setting.pipe_radius_m / footprint.width_px
    relative = math.hypot(footprint.width_std_px / footprint.width_px, setting.pipe_radius_tolerance * UNIFORM_SIGMA)
    return mpp, mpp * relative, "pipe"


def _flat_result(base: ProfileMeasurement, rise_px: float, setting: Setting) -> ProfileMeasurement:
    """A flat membrane: apex 0 m, uncertain by the detection limit when the scale is known."""
    mpp = setting.metres_per_pixel
    # The detection limit: a flat membrane is "no dome" up to NO_DOME_PX, in every frame alike.
    budget = ApexBudget(0.0, NO_DOME_PX * mpp, 0.0, 0.0, 0.0) if mpp is not None else None
    return replace(
        base,
        quality="no_dome",
        apex_deflection_m=0.0,
        apex_uncertainty_m=budget.total_m if budget is not None else None,
        budget=budget,
        apex_px=rise_px,
        apex_uncertainty_px=NO_DOME_PX,
        metres_per_pixel=mpp,
        scale_source="given" if mpp is not None else None,
        detail=f"no dome: the membrane's top rises {rise_px:.2f} px above its ends",
    )


def _no_dome(gray: np.ndarray, setting: Setting) -> ProfileMeasurement:
    """No dark cap: a flat membrane or a bare pipe top ("no_dome"), else an empty view ("no_rim")."""
    rim = setting.rim_hint or setting.known_rim
    source = "given" if setting.rim_hint is not None else "tracked"
    if rim is None:
        flat = locate.find_flat(gray, edges.noise_std(gray))
        if flat is None:
            return ProfileMeasurement("no_rim", detail="no dome and no pipe rim in the frame")
        rim = RimLine(flat.x0_px, flat.y0_px, flat.slope, 1.0, 0.0, 0)
        source = "flat"
    base = ProfileMeasurement(
        "no_dome",
        rim_source=source,
        tilt_rad=rim.tilt_rad,
        rim_row_px=_middle_row(rim, setting),
    )
    result = _flat_result(base, 0.0, setting)
    return replace(result, detail="no dome: nothing dark stands on the rim")


def _middle_row(rim: RimLine, setting: Setting) -> float:
    """The rim's row at the whole frame's middle column, in the whole frame's pixels."""
    return float(rim.row_at(setting.frame_width_px / 2.0 - setting.offset_px[0])) + setting.offset_px[1]


def _top_sides(u: np.ndarray, v: np.ndarray, apex: ApexFit) -> int:
    """The fewer of the outline's points left and right of the apex within its top 15 % (6 px at least)."""
    band = v >= apex.height_px - max(0.15 * apex.height_px, 6.0)
    return int(min(np.count_nonzero(band & (u < apex.u_px)), np.count_nonzero(band & (u > apex.u_px))))


def _steep_flanks(
    gray: np.ndarray, rim: RimLine, u: np.ndarray, v: np.ndarray, apex: ApexFit, bias_px: float = 0.0
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Return row-wise edge points (u, v) for each flank steeper than _STEEP_SLOPE.

    Columns cross a steep flank over many rows and their centroid window cuts it; rows
    cross it within a pixel or two, so the foot is extrapolated from rows there. bias_px:
    the edge's blur and tone-curve bias measured at the top (blur.py, px into the dark; < 0
    when the edges found lie too far in), taken off the rows' edges as off the top's.
    """
    band = foot_band_px(apex)
    flanks: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if band is None:
        return flanks
    for name, left in (("left", True), ("right", False)):
        if not (flank_slope(u, v, apex, left) > _STEEP_SLOPE):
            continue
        side = (u < apex.u_px) if left else (u > apex.u_px)
        near = side & (v >= 1.0) & (v <= band[1] + 10.0)
        if np.count_nonzero(near) < 2 and np.count_nonzero(side) >= 6:
            # A vertical flank: columns lose it high up; go down from its lowest points.
            near = np.zeros_like(side)
            near[np.flatnonzero(side)[np.argsort(v[side])[:6]]] = True
        if np.count_nonzero(near) < 2:
            continue
        x_col, y_col = rim.from_rim_many(u[near], v[near])
        order = np.argsort(y_col)
        # Down to the rim: columns lose a steep (or undercut) flank before its foot.
        bottom = max(float(y_col.max()), float(rim.row_at(float(x_col[order[-1]]))) - 1.0)
        rows = np.arange(int(math.floor(float(y_col.min()))), int(math.ceil(bottom)) + 1)
        x_guess = np.interp(rows + 0.5, y_col[order], x_col[order])
        x_edge, ok = edges.find_row_edges(gray, rows, x_guess, dark_on_right=left)
        x_edge = x_edge + bias_px if left else x_edge - bias_px  # the dark is to the right of a left flank
        if np.count_nonzero(ok) >= 6:
            flanks[name] = rim.to_rim(x_edge[ok], rows[ok] + 0.5)
    return flanks


def _geometry(
    setting: Setting, rim: RimLine, x: np.ndarray, y: np.ndarray, apex: ApexFit, footprint: Footprint | None
) -> Geometry:
    """The overlay's geometry (coordinates of the searched region, and its offset)."""
    feet = (footprint.left_u_px, footprint.right_u_px) if footprint is not None else None
    return Geometry(rim, x + 0.5, y, apex, feet, setting.offset_px, setting.roi_px, setting.lens)


def _track(
    setting: Setting,
    rim: RimLine,
    rim_method: str,
    check: tuple[np.ndarray, np.ndarray],
    x: np.ndarray,
    y: np.ndarray,
    step_top: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    apex: ApexFit,
    half: int,
    contrast: float,
    result: ProfileMeasurement,
    footprint: Footprint | None,
) -> Track | None:
    """The state the next frame starts from: the top region's columns, the rim, the scale."""
    if result.quality != "ok":
        return None
    top = v >= apex.height_px - max(0.25 * apex.height_px, 10.0)  # wider than the fit band: room to move
    if np.count_nonzero(top) < _MIN_TRACK_COLUMNS:
        return None
    columns = np.arange(int(x[top].min()), int(x[top].max()) + 1)
    rows = np.interp(columns, x[top], y[top])
    mpp = result.metres_per_pixel
    mpp_std = _scale_std(footprint, setting)
    return Track(
        image_shape=setting.image_shape,
        roi_px=setting.roi_px,
        rim=rim,
        rim_method=rim_method,
        check_x_px=check[0],
        check_y_px=check[1],
        top_x_px=columns,
        top_y_px=rows,
        half_px=half,
        apex_px=apex.height_px,
        apex_step_px=0.0,
        top_step=float(np.median(step_top[v >= apex.height_px - max(0.15 * apex.height_px, 6.0)])),
        contrast=contrast,
        metres_per_pixel=mpp,
        metres_per_pixel_std=mpp_std,
        scale_source=result.scale_source,
        footprint_px=result.footprint_px,
        feet_u_px=(footprint.left_u_px, footprint.right_u_px) if footprint is not None else None,
        lens=setting.lens,
        footprint_std_px=result.footprint_std_px,
    )


def _past_crossing(track: Track, crossed: tuple[occlusion.Run, ...], rim: RimLine, note: str) -> Track | None:
    """The track of a frame something crosses on a flank: the crossed columns, and
    CROSSING_GAP_PX along the rim either side, are left out of the top's band and of the
    foot's check (a tracked band would search them whole); None when too little of the top
    is left to track."""

    def clear_of(x_px: np.ndarray, y_px: np.ndarray) -> np.ndarray:
        return occlusion.outside_runs(rim.to_rim(x_px + 0.5, y_px)[0], crossed, CROSSING_GAP_PX)

    top = clear_of(track.top_x_px, track.top_y_px)
    if np.count_nonzero(top) < _MIN_TRACK_COLUMNS:
        return None
    check = clear_of(track.check_x_px, track.check_y_px)
    return replace(
        track,
        top_x_px=track.top_x_px[top],
        top_y_px=track.top_y_px[top],
        check_x_px=track.check_x_px[check],
        check_y_px=track.check_y_px[check],
        note=note,
    )


def _scale_std(footprint: Footprint | None, setting: Setting) -> float:
    scale = _scale(footprint, setting)
    return scale[1] if scale is not None else 0.0
