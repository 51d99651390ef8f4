"""The numpy reference paths of ``ArenaGeometry``'s queries (``use_kernels = False``).

The numba kernels (``_kernels``) compute the same floats with the same arithmetic in the same order;
``tests/unit/test_khepera_kernels.py`` compares them bit for bit, and the paired benchmarks
(``scripts/bench_khepera*.py --paired``) time both. Each function takes the geometry as its first argument.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from somtd.envs.khepera.robot import apply_deltas

if TYPE_CHECKING:
    from somtd.envs.khepera.geometry import ArenaGeometry


def first_hits(geom: ArenaGeometry, pose: np.ndarray) -> np.ndarray:
    """First-hit distances [J, Q*K] of every ray (possibly beyond its cast length), in numpy.

    Candidate primitives are moved into each pose's body frame (per triple), where a sensor's rays share one origin:
    the origin terms are per triple [T], only the direction terms per ray [J, T]. The range check is done once after
    the min-reduction. Arrays are laid out [J, T] so numpy's loops run over the long axis.
    """
    q = pose.shape[0]
    kk, jj = geom.rays.t_rim.shape
    out = np.full((jj, q * kk), np.inf)  # [J, Q*K]
    if q == 0:
        return out
    keys, x, y, c, s = geom._pose_keys(pose)  # [Q] each
    with np.errstate(divide="ignore", invalid="ignore"):
        for table, kind in ((geom.ray_seg, 0), (geom.ray_circ, 1)):
            qi, ki, cand, gstart, grow = table.expand(keys)  # [T] x3, [G], [G]
            if qi.shape[0] == 0:
                continue
            cq, sq, xq, yq = c[qi], s[qi], x[qi], y[qi]  # [T] each
            ox, oy = geom._org.take(ki, axis=1)  # [T] each: the sensor's ray origin, body frame
            ux, uy = geom._dir.take(ki, axis=2)  # [J, T] each: ray directions, body frame
            if kind == 0:
                nx, ny, cn, tx, ty, ct, ln = geom._seg_tab.take(cand, axis=1)  # [T] each
                nbx, nby = cq * nx + sq * ny, cq * ny - sq * nx  # [T] edge normal, body frame
                tbx, tby = cq * tx + sq * ty, cq * ty - sq * tx  # [T] edge tangent, body frame
                dn = ox * nbx + oy * nby - (cn - (nx * xq + ny * yq))  # [T] origin's height over the edge
                da = ox * tbx + oy * tby - (ct - (tx * xq + ty * yq))  # [T] origin's place along it
                dn = np.where(dn >= 0.0, dn, np.nan)  # [T] one-sided: behind the edge never hits
                tt = ux * nbx  # [J, T]
                tt += uy * nby  # [J, T] u . n
                np.divide(dn, tt, out=tt)  # [J, T]
                np.negative(tt, out=tt)  # [J, T] distance to the edge's line, dn / -(u . n)
                along = ux * tbx  # [J, T]
                along += uy * tby  # [J, T] u . t
                along *= tt
                along += da  # [J, T] where the ray meets the line, along the edge
                ok = tt >= 0.0  # [J, T] (u . n < 0: moving against the outward normal)
                ok &= along >= 0.0
                ok &= along <= ln
            else:
                cx, cy, r2 = geom._circ_tab.take(cand, axis=1)  # [T] each
                dx0, dy0 = cx - xq, cy - yq  # [T]
                dx = ox - (cq * dx0 + sq * dy0)  # [T] ray origin minus centre, body frame
                dy = oy - (cq * dy0 - sq * dx0)  # [T]
                cc = dx * dx + dy * dy - r2  # [T] > 0: origin outside the circle
                b = ux * dx  # [J, T]
                b += uy * dy  # [J, T]
                disc = b * b  # [J, T]
                disc -= np.where(cc >= 0.0, cc, np.inf)  # [J, T] from inside: -inf, no hit
                tt = np.sqrt(disc)  # [J, T]
                tt += b
                np.negative(tt, out=tt)  # [J, T] -b - sqrt(disc): the entry point
                ok = tt >= 0.0  # [J, T]
            tmin = np.minimum.reduceat(np.where(ok, tt, np.inf), gstart, axis=1)  # [J, G]
            if kind == 0:
                out[:, grow] = tmin
            else:
                out[:, grow] = np.minimum(out[:, grow], tmin)  # [J, G]
    return out  # [J, Q*K]


def clearance(geom: ArenaGeometry, xy: np.ndarray) -> np.ndarray:
    """``clearance`` in numpy (the reference of ``_kernels.clearance``)."""
    x, y = xy[:, 0], xy[:, 1]  # [Q]
    d = np.minimum(np.minimum(x, geom.width - x), np.minimum(y, geom.height - y))  # [Q]
    cells = geom.cell_index(x, y)  # [Q]
    row, cand, gstart, grow = geom.near_box.expand(cells)  # [T], ...
    if row.shape[0]:
        rx, ry = x[row] - geom.box_c[cand, 0], y[row] - geom.box_c[cand, 1]  # [T]
        c, s = geom.box_cos[cand], geom.box_sin[cand]  # [T]
        ex = np.abs(rx * c + ry * s) - geom.box_half[cand, 0]  # [T]
        ey = np.abs(-rx * s + ry * c) - geom.box_half[cand, 1]  # [T]
        sd = np.hypot(np.maximum(ex, 0.0), np.maximum(ey, 0.0)) + np.minimum(np.maximum(ex, ey), 0)  # [T]
        d[grow] = np.minimum(d[grow], np.minimum.reduceat(sd, gstart))  # [G]
    row, cand, gstart, grow = geom.near_circ.expand(cells)  # [T], ...
    if row.shape[0]:
        sd = np.hypot(x[row] - geom.circ_c[cand, 0], y[row] - geom.circ_c[cand, 1])  # [T]
        sd -= geom.circ_r[cand]  # [T]
        d[grow] = np.minimum(d[grow], np.minimum.reduceat(sd, gstart))  # [G]
    return d - geom.params.body_radius  # [Q]


def predict(
    geom: ArenaGeometry, pose: np.ndarray, deltas: np.ndarray, clearance: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``predict`` in numpy (the reference of ``_kernels.predict``)."""
    pred = apply_deltas(pose[:, None, :], deltas)  # [M, K, 3]
    moving = np.flatnonzero(np.abs(deltas[:, :2]).max(axis=1) > 0.0)  # actions that translate
    clear = np.repeat(clearance[:, None], deltas.shape[0], axis=-1)  # [M, K]
    if moving.size:
        clear[:, moving] = geom.clearance(pred[:, moving, :2].reshape(-1, 2)).reshape(pose.shape[0], -1)
    over = clear < 0.0  # [M, K]
    if over.any():
        pred[over, :2] = geom.push_out(pred[over, :2])  # [n_over, 2]
        clear[over] = 0.0  # pushed out to touching: a contact
    return pred, clear, over  # [M, K, 3], [M, K], [M, K]


def push_out(geom: ArenaGeometry, xy: np.ndarray, iterations: int = 1) -> np.ndarray:
    """``push_out`` in numpy (the reference of ``_kernels.push_out``)."""
    p = xy.copy()  # [Q, 2]
    r = geom.params.body_radius
    for _ in range(iterations):
        np.clip(p[:, 0], r, geom.width - r, out=p[:, 0])  # [Q]
        np.clip(p[:, 1], r, geom.height - r, out=p[:, 1])  # [Q]
        push = np.zeros_like(p)  # [Q, 2]
        cells = geom.cell_index(p[:, 0], p[:, 1])  # [Q]
        row, cand, _, _ = geom.near_box.expand(cells)  # [T], [T]
        if row.shape[0]:
            c, s = geom.box_cos[cand], geom.box_sin[cand]  # [T]
            rx, ry = p[row, 0] - geom.box_c[cand, 0], p[row, 1] - geom.box_c[cand, 1]  # [T]
            lx, ly = rx * c + ry * s, -rx * s + ry * c  # [T] box frame
            ex = np.abs(lx) - geom.box_half[cand, 0]  # [T]
            ey = np.abs(ly) - geom.box_half[cand, 1]  # [T]
            ox, oy = np.maximum(ex, 0.0), np.maximum(ey, 0.0)  # [T]
            out_d = np.hypot(ox, oy)  # [T]
            inside = out_d == 0.0  # [T]
            sd = np.where(inside, np.maximum(ex, ey), out_d)  # [T] signed distance
            safe = np.where(inside, 1.0, out_d)  # [T]
            gx = np.where(inside, (ex >= ey) * 1.0, ox / safe) * np.where(lx < 0, -1.0, 1.0)  # [T]
            gy = np.where(inside, (ex < ey) * 1.0, oy / safe) * np.where(ly < 0, -1.0, 1.0)  # [T]
            pen = np.maximum(r - sd, 0.0)  # [T]
            np.add.at(push, row, np.stack([pen * (gx * c - gy * s), pen * (gx * s + gy * c)], axis=1))  # [Q, 2]
        row, cand, _, _ = geom.near_circ.expand(cells)  # [T], [T]
        if row.shape[0]:
            dx, dy = p[row, 0] - geom.circ_c[cand, 0], p[row, 1] - geom.circ_c[cand, 1]  # [T]
            dist = np.hypot(dx, dy)  # [T]
            safe = np.where(dist > 0.0, dist, 1.0)  # [T]
            pen = np.maximum(r + geom.circ_r[cand] - dist, 0.0) / safe  # [T]
            np.add.at(push, row, np.stack([pen * np.where(dist > 0, dx, 1.0), pen * dy], axis=1))  # [Q, 2]
        if not push.any():
            break
        p += push
    np.clip(p[:, 0], r, geom.width - r, out=p[:, 0])  # [Q]
    np.clip(p[:, 1], r, geom.height - r, out=p[:, 1])  # [Q]
    return p  # [Q, 2]
