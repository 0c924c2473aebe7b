"""Edges and step heights on the max-height image of the driving surface (the paper's Section 3.3).

One pixel per voxel column holds the height of the column's highest surface point (NaN: no data).
Sobel gradients and Canny edges (OpenCV) find the boundaries between drivable ground and positive or
negative obstacles. The step height is read across each edge pixel along the gradient direction: the
highest known height up to ``sample_px`` pixels uphill minus the lowest known height as far
downhill, each first reduced by the height its side's own slope explains over the sample's offset
(the Sobel gradient at the sample, when it lies two or more pixels out so that its stencil misses the
edge; otherwise the other side's), so that an even slope is not mistaken for a step. Reading the
extreme along the ray, not only its end, keeps one-pixel walls and poles.

Unknown pixels never create edges: a hole is not height 0. Holes up to ``fill_px`` pixels from data
are filled by a normalised box average for the gradients only; a gradient is used only where its
whole 3 x 3 stencil is known or filled, and an edge only on a known pixel; step samples read known
pixels only.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["EdgeResult", "detect_edges", "window_rise"]

_GRAD_SCALE = 1000.0  # m/m -> int16 units for cv2.Canny's gradient input


@dataclass(frozen=True)
class EdgeResult:
    """Per-pixel result of :func:`detect_edges`; (A, B) arrays like the input image.

    Attributes
    ----------
    edge : bool
        Canny edge pixels whose step is at least ``min_step_m``.
    step_m : float32, m
        Step height on the upper side of each edge: at an edge pixel in the upper half of its step,
        or at the pixel of the top sample of an edge pixel in the lower half; 0 elsewhere.
    """

    edge: np.ndarray
    step_m: np.ndarray


def _fill_holes(height: np.ndarray, known: np.ndarray, fill_px: int) -> tuple[np.ndarray, np.ndarray]:
    """Heights with small holes filled (normalised box average) and the mask of usable pixels."""
    h0 = np.where(known, height, 0.0).astype(np.float32)
    if fill_px <= 0:
        return h0, known
    ksize = (2 * fill_px + 1, 2 * fill_px + 1)
    num = cv2.boxFilter(h0, -1, ksize, normalize=False, borderType=cv2.BORDER_CONSTANT)
    den = cv2.boxFilter(known.astype(np.uint8), -1, ksize, normalize=False, borderType=cv2.BORDER_CONSTANT)
    fill = (den > 0) & ~known
    np.divide(num, den, out=h0, where=fill)
    return h0, known | fill


def detect_edges(
    height: np.ndarray,
    *,
    voxel_m: float,
    low_grad: float,
    high_grad: float,
    sample_px: int,
    min_step_m: float,
    fill_px: int = 1,
) -> EdgeResult:
    """Canny edges of a max-height image and the step height across each.

    Parameters
    ----------
    height : (A, B) float ndarray, m
        Max-height image, NaN where unknown. Axis 0 and axis 1 are the x and y voxel indices (any
        consistent pair works: directions stay in pixel space).
    voxel_m : float
        Pixel size, m.
    low_grad, high_grad : float, m/m
        Canny hysteresis thresholds on the gradient magnitude.
    sample_px : int
        Step samples up to this many pixels each side of the edge (>= 2).
    min_step_m : float, m
        Edges with a smaller step are dropped.
    fill_px : int
        Hole filling reach for the gradients, pixels.

    Returns
    -------
    EdgeResult
    """
    a, b = height.shape
    known = np.isfinite(height)
    if not known.any():
        return EdgeResult(np.zeros((a, b), dtype=bool), np.zeros((a, b), dtype=np.float32))
    # Absolute heights, no offset: a pixel's gradient then depends on its neighbours' values only,
    # never on the window (an offset would round differently in differently placed windows and
    # break ties in Canny's non-maximum suppression differently).
    filled, usable = _fill_holes(height, known, fill_px)
    stencil = cv2.erode(
        usable.astype(np.uint8), np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0
    )
    scale = stencil * np.float32(1.0 / (8.0 * voxel_m))  # m/m; 0 where the 3 x 3 stencil is unusable
    g0 = cv2.Sobel(filled, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)  # along axis 0
    g1 = cv2.Sobel(filled, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)  # along axis 1
    g0 *= scale
    g1 *= scale
    stencil = stencil.astype(bool)
    d0 = np.clip(g0 * _GRAD_SCALE, -32767, 32767).astype(np.int16)
    d1 = np.clip(g1 * _GRAD_SCALE, -32767, 32767).astype(np.int16)
    canny = cv2.Canny(d1, d0, low_grad * _GRAD_SCALE, high_grad * _GRAD_SCALE, L2gradient=True)
    cand = np.flatnonzero((canny > 0).ravel() & known.ravel() & stencil.ravel())
    edge = np.zeros(a * b, dtype=bool)
    step = np.zeros(a * b, dtype=np.float32)
    if len(cand):
        s, top_pix, low_side = _step_heights(
            filled, known, stencil, g0, g1, cand, voxel_m=voxel_m, sample_px=sample_px
        )
        keep = s >= min_step_m
        edge[cand[keep]] = True
        # the step belongs to the top of the edge: an edge pixel on its lower side hands it to the
        # pixel its top sample came from (Canny may keep either side of a sharp step)
        target = np.where(low_side, top_pix, cand)[keep]
        np.maximum.at(step, target, s[keep])
    return EdgeResult(edge.reshape(a, b), step.reshape(a, b))


def _step_heights(
    filled: np.ndarray,
    known: np.ndarray,
    stencil: np.ndarray,
    g0: np.ndarray,
    g1: np.ndarray,
    cand: np.ndarray,
    *,
    voxel_m: float,
    sample_px: int,
) -> np.ndarray:
    """Slope-compensated step height at the flat pixel indices ``cand``; (K,) float32, m; the flat
    pixel of each top sample, and whether the edge pixel lies on the lower half of its step."""
    a, b = filled.shape
    p0, p1 = np.divmod(cand, b)
    u0, u1 = g0.ravel()[cand], g1.ravel()[cand]
    norm = np.hypot(u0, u1)
    u0, u1 = u0 / norm, u1 / norm  # uphill unit direction (edges have a non-zero gradient)
    z = filled.ravel()
    kn, st = known.ravel(), stencil.ravel()
    g0f, g1f = g0.ravel(), g1.ravel()
    centre = z[cand]
    sides = []
    for sign in (1.0, -1.0):
        best = centre.copy()  # the extreme known height on this side ...
        off0 = np.zeros(len(cand))  # ... and its offset from the edge pixel, px
        off1 = np.zeros(len(cand))
        grad0 = np.full(len(cand), np.nan)  # the side's gradient (m/m) at that sample
        grad1 = np.full(len(cand), np.nan)
        for d in range(1, sample_px + 1):
            q0 = np.rint(p0 + sign * d * u0).astype(np.int64)
            q1 = np.rint(p1 + sign * d * u1).astype(np.int64)
            inside = (q0 >= 0) & (q0 < a) & (q1 >= 0) & (q1 < b)
            q = np.where(inside, q0 * b + q1, 0)
            ok = inside & kn[q]
            zq = z[q]
            take = ok & ((zq >= best) if sign > 0 else (zq <= best))  # ties: the farther sample
            best = np.where(take, zq, best)
            off0 = np.where(take, q0 - p0, off0)
            off1 = np.where(take, q1 - p1, off1)
            if d >= 2:  # the side's slope, at its height sample if 2+ px out (the stencil then
                good = take & st[q]  # no longer reaches across the edge); else the other side's
                grad0 = np.where(good, g0f[q], np.where(take, np.nan, grad0))
                grad1 = np.where(good, g1f[q], np.where(take, np.nan, grad1))
        sides.append((best, off0, off1, grad0, grad1))
    (top, t0, t1, tg0, tg1), (bottom, b0, b1, bg0, bg1) = sides
    # a side without a slope estimate (a hole, the image border) takes the other side's
    none_t, none_b = np.isnan(tg0), np.isnan(bg0)
    tg0, tg1 = np.where(none_t, bg0, tg0), np.where(none_t, bg1, tg1)
    bg0, bg1 = np.where(none_b, tg0, bg0), np.where(none_b, tg1, bg1)
    tg0, tg1, bg0, bg1 = (np.nan_to_num(g) for g in (tg0, tg1, bg0, bg1))
    # Each sample minus the height its side's slope explains over its offset: on an even slope both
    # reduce to the edge pixel's height and the step is 0; a step keeps its height.
    step = (top - (tg0 * t0 + tg1 * t1) * voxel_m) - (bottom - (bg0 * b0 + bg1 * b1) * voxel_m)
    # the pixel the step belongs to: the nearest uphill sample within a quarter of the step of the top
    # (the riser's own column, not the plateau behind it that ties with it)
    near = top - 0.25 * np.maximum(step, 0.0)
    top_pix = np.full(len(cand), -1, dtype=np.int64)
    for d in range(1, sample_px + 1):
        q0 = np.rint(p0 + d * u0).astype(np.int64)
        q1 = np.rint(p1 + d * u1).astype(np.int64)
        inside = (q0 >= 0) & (q0 < a) & (q1 >= 0) & (q1 < b)
        q = np.where(inside, q0 * b + q1, 0)
        hit = (top_pix < 0) & inside & kn[q] & (z[q] >= near)
        top_pix = np.where(hit, q, top_pix)
    top_pix = np.where(top_pix < 0, (p0 + t0.astype(np.int64)) * b + (p1 + t1.astype(np.int64)), top_pix)
    low_side = centre < 0.5 * (top + bottom)
    return np.maximum(step, 0.0).astype(np.float32), top_pix, low_side


def window_rise(height: np.ndarray, *, radius_px: int) -> np.ndarray:
    """How far each pixel rises above the lowest known pixel within ``radius_px`` (a square).

    The coarse companion of the Canny steps where the image has holes (sparse far rings, the
    shadow in front of a car at 20 m): Canny needs a known 3 x 3 stencil and finds nothing there,
    but a pixel far above everything within the square still stands on a step. The caller compares
    the rise with what the steepest drivable slope explains over the square.

    Parameters
    ----------
    height : (A, B) float ndarray, m
        NaN where unknown.
    radius_px : int
        Half-width of the square, pixels (0: the rise is 0).

    Returns
    -------
    (A, B) float32 ndarray, m
        ``height - min(height within the square)``; NaN where the pixel is unknown.
    """
    known = np.isfinite(height)
    if radius_px <= 0 or not known.any():
        return np.where(known, 0.0, np.nan).astype(np.float32)
    k = np.ones((2 * radius_px + 1, 2 * radius_px + 1), np.uint8)
    low = cv2.erode(
        np.where(known, height, np.inf).astype(np.float32),
        k,
        borderType=cv2.BORDER_CONSTANT,
        borderValue=np.inf,
    )
    return np.where(known, height - low, np.nan).astype(np.float32)
