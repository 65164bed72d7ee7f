"""A candidate's deep list G where its frame can see it, in one pass over the sky grid
(numba).

The paper's G (19) is the catalog's stars brighter than G_max within the circle of
diameter W around the frame's centre on the sky; the verification projects it (18),
keeps the stars inside the frame and matches them (20).  Made literally that is a
cone search, a sort of the cone by magnitude, a gather of the vectors and a
projection: four passes over thousands of stars, a third of them outside the
frame (the circle around a 4:3 frame holds 1.6 times its area), and most of a
verification's time.

:func:`frame_view` makes the same stars in one pass.  It reads the grid's cells the
cone reaches, skips those that cannot reach the frame (:func:`cell_reaches_frame`),
and projects each star of the cone as it reads it, keeping those within ``slack``
pixels of the frame (what the finish can use) and marking those inside it (the
paper's G in the frame).  The stars come in the grid's order rather than by
magnitude; every use of their order asks for their catalog rows instead
(:func:`~boresight.solve.kernels.neighbours_within`'s ``keys``,
:func:`~boresight.solve.kernels.ranks_by_key`), so the counts, the false-match
probability and the matches are those of the sorted list.
"""

import numba
import numpy as np

from boresight.catalog.skygrid import band_cells, cone_bands
from boresight.solve.kernels import pixel_of

FAR_FROM_AXIS = 1.4
"""A cell whose far edge is this many radians (80°) or more from the optical axis is
always read: its projection is too stretched to bound simply."""
COS_FAR = float(np.cos(FAR_FROM_AXIS))

TESTED_CELLS_FROM = float(np.radians(10.0))
"""Cells are tested (:func:`cell_reaches_frame`) only in a cone of this radius or more:
in a smaller one (a frame whose diagonal is under 19°) most of the cone's cells reach the frame,
and the tests cost more than the stars they skip (measured, frame_view on the
openstartracker frames 2.9 → 2.5 µs and on a tetra3 one 8.6 → 7.5 µs without them,
and 7–10 % slower without them at 20° and 40°)."""


@numba.njit(cache=True, nogil=True)
def centre_cone(R, parity, focal, cx, cy, width, height, margin):
    """The paper's circle (19) of a candidate: the unit direction (x, y, z) of the
    frame's centre on the sky, Rᵀ·f of its camera vector at Φ = ``focal`` and
    ``parity``, and the radius: half the frame's diagonal field at that Φ times
    ``margin``, at most a hemisphere."""
    fx = parity * ((width - 1) / 2 - cx) / focal
    fy = ((height - 1) / 2 - cy) / focal
    norm = np.sqrt(fx * fx + fy * fy + 1.0)
    fx, fy, fz = fx / norm, fy / norm, 1.0 / norm
    x = R[0, 0] * fx + R[1, 0] * fy + R[2, 0] * fz  # Rᵀ·f: the centre on the sky
    y = R[0, 1] * fx + R[1, 1] * fy + R[2, 1] * fz
    z = R[0, 2] * fx + R[1, 2] * fy + R[2, 2] * fz
    norm = np.sqrt(x * x + y * y + z * z)
    wx = 2 * np.arctan(width / (2 * focal))
    wy = 2 * np.arctan(height / (2 * focal))
    radius = min(0.5 * np.sqrt(wx * wx + wy * wy) * margin, np.pi / 2)
    return x / norm, y / norm, z / norm, radius


@numba.njit(cache=True, nogil=True)
def cell_reaches_frame(centre, sin_rho, cos_rho, R, parity, focal, cx, cy, width, height,
                       slack):
    """Whether a star of a grid cell, every point of which lies within ρ of the unit
    vector ``centre`` (:func:`~boresight.catalog.skygrid.cell_geometry`), may project
    within ``slack`` pixels of the frame (the rectangle −slack ≤ x ≤ width + slack,
    the same in y).

    The gnomonic image of a cap of radius ρ whose centre is θ from the axis is an
    ellipse, longer radially, whose farthest point from the image of the centre is
    the far end of its radial axis, Φ·(tan(θ + ρ) − tan θ) = Φ·sin ρ / (cos(θ + ρ)·cos θ)
    away (the squared distance to a point of the ellipse is convex in the cosine of
    its parameter, largest at an end).  The cell is skipped when the image of its
    centre is farther than that from the rectangle; a cell reaching within
    FAR_FROM_AXIS of 90° from the axis is always read.
    """
    fz = R[2, 0] * centre[0] + R[2, 1] * centre[1] + R[2, 2] * centre[2]
    far_cos = fz * cos_rho - np.sqrt(max(1.0 - fz * fz, 0.0)) * sin_rho  # cos(θ + ρ)
    if not far_cos > COS_FAR or not fz > 0.0:
        return True
    fx = R[0, 0] * centre[0] + R[0, 1] * centre[1] + R[0, 2] * centre[2]
    fy = R[1, 0] * centre[0] + R[1, 1] * centre[1] + R[1, 2] * centre[2]
    u = parity * focal * fx / fz + cx
    v = focal * fy / fz + cy
    # A thousandth and a pixel more, for the rounding of the cell's bounds.
    reach = focal * sin_rho / (far_cos * fz) * 1.001 + 1.0
    du = max(-slack - u, u - (width + slack), 0.0)
    dv = max(-slack - v, v - (height + slack), 0.0)
    return du * du + dv * dv <= reach * reach


@numba.njit(cache=True, nogil=True)
def frame_view(x, y, z, radius, R, parity, focal, cx, cy, width, height, slack, row_limit,
               vectors, rows, cell_start, band_offset, n_ra, band_height, centres, sin_rho,
               cos_rho):
    """The stars of the cone of ``radius`` around the unit direction (x, y, z) (the
    paper's circle, :func:`centre_cone`) whose ``rows`` are below ``row_limit`` and
    which the camera (R, Φ = ``focal``, centre (cx, cy), ``parity``) projects (18)
    within ``slack`` pixels of the frame, read from the cone grid's arrays
    (:meth:`~boresight.catalog.skygrid.SkyGrid.footprint_arrays`) in the grid's
    order, the cells that cannot reach the frame skipped (:func:`cell_reaches_frame`) in
    a cone of TESTED_CELLS_FROM or more.

    The cone test is :func:`~boresight.catalog.skygrid.cone_rows`' (v·d ≥ cos r),
    the rectangle −slack ≤ x ≤ width + slack (the same in y), and a star is inside
    the frame as :func:`~boresight.solve.kernels.pinhole` has it (−0.5 ≤ x ≤
    width − 0.5, the same in y).

    Returns their catalog rows, unit vectors and positions, and the indices (into
    those) of the ones inside the frame.
    """
    cos_radius = np.cos(radius)
    sin_radius = np.sin(radius)
    ra, dec, reach, first_band, last_band = cone_bands(x, y, z, radius, n_ra.shape[0],
                                                       band_height)
    # The cells first (hundreds), so that the stars' loop writes without a check; their
    # number bounded before (an array grown in the loop is reference-counted at every
    # cell).
    spans = np.empty((last_band - first_band + 1, 2), dtype=np.int64)  # each band's cells
    room = 0
    for b in range(first_band, last_band + 1):
        first, last = band_cells(b, dec, ra, reach, sin_radius, n_ra[b], band_height)
        spans[b - first_band, 0], spans[b - first_band, 1] = first, last
        room += last - first + 1
    kept = np.empty(room, dtype=np.int64)
    n_cells = total = 0
    untested = radius < TESTED_CELLS_FROM
    for b in range(first_band, last_band + 1):
        cells = n_ra[b]
        first, last = spans[b - first_band, 0], spans[b - first_band, 1]
        whole = untested or (first == 0 and last == cells - 1)
        for c in range(first, last + 1):
            cell = band_offset[b] + (c % cells)
            if not whole and not cell_reaches_frame(centres[cell], sin_rho[b], cos_rho[b], R,
                                                    parity, focal, cx, cy, width, height,
                                                    slack):
                continue
            kept[n_cells] = cell
            n_cells += 1
            total += cell_start[cell + 1] - cell_start[cell]
    out_rows = np.empty(total, dtype=np.int64)
    out_e = np.empty((total, 3))
    out_xy = np.empty((total, 2))
    inside = np.empty(total, dtype=np.int64)
    count = n_inside = 0
    for j in range(n_cells):
        cell = kept[j]
        for k in range(cell_start[cell], cell_start[cell + 1]):
            ex, ey, ez = vectors[k, 0], vectors[k, 1], vectors[k, 2]
            if ex * x + ey * y + ez * z < cos_radius or rows[k] >= row_limit:
                continue
            u, v = pixel_of(R, focal, cx, cy, parity, ex, ey, ez)  # (NaN behind)
            if not (-slack <= u <= width + slack and -slack <= v <= height + slack):
                continue
            out_rows[count] = rows[k]
            out_e[count, 0], out_e[count, 1], out_e[count, 2] = ex, ey, ez
            out_xy[count, 0], out_xy[count, 1] = u, v
            if -0.5 <= u <= width - 0.5 and -0.5 <= v <= height - 0.5:
                inside[n_inside] = count
                n_inside += 1
            count += 1
    return out_rows[:count], out_e[:count], out_xy[:count], inside[:n_inside]
