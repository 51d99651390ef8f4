"""Batched queries against an arena's static geometry: IR ray casting and robot clearance, in numpy.

The geometry is the same for every world of one arena, so it is preprocessed once into culling tables:

* Ray casting. Every pose [Q, 3] falls in a grid cell (``grid_cell``, 2 cm) and a heading bin (16 bins). For
  each (cell, heading bin, sensor) a table lists the segments and circles that any ray of that sensor can
  reach from any pose in the cell with a heading in the bin: a primitive is listed when it comes within the
  bounding disk of the sensor's ray fan (over the whole heading bin) grown by the cell's half diagonal. A
  query expands the (pose, sensor) pairs into (pose, sensor, candidate) triples (CSR), intersects the J rays
  of each triple with its candidate, and reduces with ``np.minimum.reduceat``. Most sensors of most poses have
  no candidate, so the work is a small fraction of dense casting (every ray x every primitive).
* Clearance. Per cell, the boxes and circles within reach (body radius + ``near_margin``) are listed; the four
  border walls are computed directly. Clearance beyond ``near_margin`` is reported as "at least" that.
  ``near_margin`` = max(``NEAR_MARGIN``, the pymunk activation reach + 1 cm), so the decision "far enough to
  move kinematically" is always taken on exact clearances.

Ray/surface semantics follow pymunk's ``segment_query`` so that the reference implementation agrees: box edges
are one-sided (a ray only hits an edge whose outside it starts on, as for pymunk's ``Poly``), circles are hit
only from outside, the border walls are hit from inside the arena.

Everything here is float64. Ray casting and clearance run in numba kernels (``_kernels``) that walk each pose's
table rows once, with the numpy code's arithmetic in its order: the same floats (``use_kernels = False`` runs the
numpy reference path in ``_numpy``, which ``tests/unit/test_khepera_kernels.py`` compares bit for bit). Per
robot-step of the 256-world agent loop (``khepera_fig6.yaml``, stage tables of docs/benchmarks/bench_khepera.json
and bench_khepera_before.json) ray casting went from 11.5 to 3.3 us, clearance from 2.6 to 0.3 us and the
look-ahead (``predict``, with its clearance and push-out) from 4.7 to 1.1 us (CPU time, this 2-core Xeon). The
numpy path, measured on the segment kernel (3 rays x 4500 triples, this machine): numpy with fresh temporaries
217-259 us, torch float64 176 us, numpy with in-place operations 120 us (temporaries of this size hit malloc's
mmap path); float32 would be 76 us but rays grazing a block's corner then flip between hit and miss within ~1e-7
m, too often for the pymunk agreement test, so it is not used.
Indexing per (cell, heading bin) rather than per (cell, heading bin, sensor) cut the key-level work 8x.
Candidates per pose (office, wall-avoiding policy): 5.4 (pose, sensor, primitive) triples for ~1.5 sensors
that see something; finer tables (1 cm cells, 32 bins) would give 3.8 at 8x the memory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from somtd.envs.khepera import _kernels, _numpy
from somtd.envs.khepera.arena import Arena
from somtd.envs.khepera.robot import (
    SENSOR_MAX,
    KheperaParams,
    SensorRays,
    active_reach,
    response,
    sensor_rays,
)

NEAR_MARGIN = 0.03
"""Minimum clearance (body surface to obstacle) below which ``clearance`` is exact; beyond, a lower bound."""
_FAR = 1e9


@dataclass(frozen=True)
class _CSR:
    offsets: np.ndarray  # [n_keys + 1] int64
    ids: np.ndarray  # [nnz] int64
    counts: np.ndarray  # [n_keys] int64

    @staticmethod
    def from_pairs(keys: np.ndarray, ids: np.ndarray, n_keys: int) -> _CSR:
        """CSR rows from (key, id) pairs [nnz] (ids in ascending order within each key, as listed)."""
        order = np.argsort(keys, kind="stable")  # [nnz]
        counts = np.bincount(keys, minlength=n_keys).astype(np.int64)  # [n_keys]
        offsets = np.zeros(n_keys + 1, dtype=np.int64)  # [n_keys + 1]
        np.cumsum(counts, out=offsets[1:])  # [n_keys + 1]
        return _CSR(offsets=offsets, ids=ids[order].astype(np.int64), counts=counts)

    @staticmethod
    def from_mask(mask: np.ndarray) -> _CSR:
        """CSR rows of a boolean [n_keys, P] candidate mask."""
        rows, cols = np.nonzero(mask)  # [nnz], [nnz]
        counts = np.bincount(rows, minlength=mask.shape[0])  # [n_keys]
        offsets = np.zeros(mask.shape[0] + 1, dtype=np.int64)  # [n_keys + 1]
        np.cumsum(counts, out=offsets[1:])  # [n_keys + 1]
        return _CSR(offsets=offsets, ids=cols.astype(np.int64), counts=counts.astype(np.int64))

    def expand(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Triples for query keys [M]: (row of each triple [T], candidate id [T], group starts [G], rows [G]).

        Groups are the rows with at least one candidate, in order; ``group starts`` index into the triples.
        """
        cnt = self.counts[keys]  # [M]
        grow = np.flatnonzero(cnt)  # [G]
        if grow.shape[0] == 0:
            empty = np.zeros(0, dtype=np.int64)  # [0]
            return empty, empty, empty, empty
        cg = cnt[grow]  # [G]
        gstart = np.cumsum(cg) - cg  # [G]
        total = int(gstart[-1] + cg[-1])
        row = np.repeat(grow, cg)  # [T]
        cand = self.ids[np.repeat(self.offsets[keys[grow]] - gstart, cg) + np.arange(total)]  # [T]
        return row, cand, gstart, grow


@dataclass(frozen=True)
class _PoseCSR:
    """A (cell, heading bin, sensor) CSR re-indexed by (cell, heading bin): one key per pose.

    Entries keep their order (by sensor, then primitive); each carries its sensor index and whether it starts
    its (key, sensor) group, so a query expands Q pose keys instead of Q * K (pose, sensor) keys.
    """

    offsets: np.ndarray  # [n_pose_keys + 1] int64
    ids: np.ndarray  # [nnz] int32 primitive
    sensor: np.ndarray  # [nnz] int8 sensor index k
    first: np.ndarray  # [nnz] bool: first entry of its (pose key, sensor) group
    num_sensors: int

    @staticmethod
    def from_csr(csr: _CSR, num_sensors: int) -> _PoseCSR:
        kk = num_sensors
        n_keys = csr.counts.shape[0]
        sensor = np.repeat(np.tile(np.arange(kk), n_keys // kk), csr.counts)  # [nnz]
        first = np.zeros(csr.ids.shape[0], dtype=bool)  # [nnz]
        first[csr.offsets[:-1][csr.counts > 0]] = True
        return _PoseCSR(
            offsets=csr.offsets[::kk].copy(),
            ids=csr.ids.astype(np.int32),
            sensor=sensor.astype(np.int8),
            first=first,
            num_sensors=kk,
        )

    def expand(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For pose keys [Q]: (pose [T], sensor [T], primitive [T], group starts [G], groups [G]).

        ``groups`` are flat (pose * K + sensor) indices of the groups with candidates, in order; ``group
        starts`` index into the triples.
        """
        start = self.offsets[keys]  # [Q]
        cnt = self.offsets[keys + 1] - start  # [Q]
        total = int(cnt.sum())
        if total == 0:
            empty = np.zeros(0, dtype=np.int64)  # [0]
            return empty, empty, empty, empty, empty
        row = np.repeat(np.arange(keys.shape[0]), cnt)  # [T]
        entry = np.repeat(start - (np.cumsum(cnt) - cnt), cnt) + np.arange(total)  # [T]
        sensor = self.sensor[entry]  # [T]
        gstart = np.flatnonzero(self.first[entry])  # [G]
        return row, sensor, self.ids[entry], gstart, row[gstart] * self.num_sensors + sensor[gstart].astype(np.int64)


def _point_segment_distance(px, py, ax, ay, bx, by):
    """Distance from points to segments (all arrays broadcast)."""
    ex, ey = bx - ax, by - ay
    ll = ex * ex + ey * ey
    t = np.clip(((px - ax) * ex + (py - ay) * ey) / np.where(ll > 0, ll, 1.0), 0.0, 1.0)  # broadcast shape
    dx, dy = px - (ax + t * ex), py - (ay + t * ey)
    return np.sqrt(dx * dx + dy * dy)  # broadcast shape


class ArenaGeometry:
    """Preprocessed static geometry of one arena for one parameter set (see the module docstring)."""

    use_kernels = True
    """Ray casting and clearance by the numba kernels (``_kernels``); False: the numpy reference path."""

    def __init__(self, arena: Arena, params: KheperaParams):
        """Build it; the arguments are described in the class docstring."""
        self.arena = arena
        self.params = params
        self.rays: SensorRays = sensor_rays(params)
        w, h = arena.size
        self.width, self.height = w, h
        self.near_margin = max(NEAR_MARGIN, active_reach(params) + 0.01)
        # --- oriented one-sided segments for ray casting: border walls (normals inward), box edges (outward)
        p0, p1, nrm = [], [], []
        for a, b, n in (
            ((0, 0), (w, 0), (0, 1)),
            ((w, 0), (w, h), (-1, 0)),
            ((w, h), (0, h), (0, -1)),
            ((0, h), (0, 0), (1, 0)),
        ):
            p0.append(a)
            p1.append(b)
            nrm.append(n)
        for box in arena.boxes:
            c = box.corners()  # [4, 2] counter-clockwise
            for i in range(4):
                a, b = c[i], c[(i + 1) % 4]
                e = b - a  # [2]
                n = np.array([e[1], -e[0]]) / np.linalg.norm(e)  # [2] outward for a CCW polygon
                p0.append(tuple(a))
                p1.append(tuple(b))
                nrm.append(tuple(n))
        p0a, p1a = np.asarray(p0, dtype=np.float64), np.asarray(p1, dtype=np.float64)  # [S, 2]
        seg_len = np.linalg.norm(p1a - p0a, axis=1)  # [S]
        self.num_segments = p0a.shape[0]
        # index S is a dummy that is never hit (far away, zero length)
        self.seg_p0 = np.vstack([p0a, [[_FAR, _FAR]]])  # [S+1, 2]
        self.seg_p1 = np.vstack([p1a, [[_FAR, _FAR]]])  # [S+1, 2]
        self.seg_n = np.vstack([np.asarray(nrm, dtype=np.float64), [[1.0, 0.0]]])  # [S+1, 2]
        safe_len = np.maximum(np.append(seg_len, 1.0), 1e-300)  # [S+1]
        self.seg_t = (self.seg_p1 - self.seg_p0) / safe_len[:, None]  # [S+1, 2]
        self.seg_len = np.append(seg_len, 0.0)  # [S+1]
        # --- boxes (for clearance) and circles
        nb = len(arena.boxes)
        self.box_c = np.asarray([b.center for b in arena.boxes], dtype=np.float64).reshape(nb, 2)  # [B, 2]
        ang = np.radians([b.angle for b in arena.boxes]).reshape(nb)  # [B]
        self.box_cos, self.box_sin = np.cos(ang), np.sin(ang)  # [B], [B]
        sizes = np.asarray([b.size for b in arena.boxes], dtype=np.float64).reshape(nb, 2)  # [B, 2]
        self.box_half = sizes / 2.0  # [B, 2]
        nc = len(arena.circles)
        self.circ_c = np.asarray([c.center for c in arena.circles], dtype=np.float64).reshape(nc, 2)  # [C, 2]
        self.circ_r = np.asarray([c.radius for c in arena.circles], dtype=np.float64).reshape(nc)  # [C]
        # --- packed per-primitive / per-ray tables for the kernels (one gather each)
        n, tg, p0s = self.seg_n, self.seg_t, self.seg_p0  # [S+1, 2] each
        self._seg_tab = np.stack(
            [n[:, 0], n[:, 1], (n * p0s).sum(1), tg[:, 0], tg[:, 1], (tg * p0s).sum(1), self.seg_len]
        )  # [7, S+1]
        self._circ_tab = np.stack([self.circ_c[:, 0], self.circ_c[:, 1], self.circ_r**2])  # [3, C]
        r = self.rays
        if not np.allclose(r.origin, r.origin[:, :1, :]):
            raise ValueError("the rays of one sensor must share their origin")
        self._org = np.ascontiguousarray(r.origin[:, 0, :].T)  # [2, K] sensor origins, body frame
        self._dir = np.ascontiguousarray(r.direction.transpose(2, 1, 0))  # [2, J, K] ray directions
        self._len_jk = np.ascontiguousarray(r.length.T)  # [J, K] cast lengths
        self._rim_jk = np.ascontiguousarray(r.t_rim.T)[:, None, :]  # [J, 1, K] ray start to rim
        self._lim_jk = self._len_jk[:, None, :]  # [J, 1, K] rim + sensor range
        # --- culling grid
        g = params.grid_cell
        self.nx, self.ny = max(1, math.ceil(w / g)), max(1, math.ceil(h / g))
        self.cell = g
        ix, iy = np.meshgrid(np.arange(self.nx), np.arange(self.ny), indexing="xy")  # [ny, nx]
        centers = np.stack([(ix.ravel() + 0.5) * g, (iy.ravel() + 0.5) * g], axis=1)  # [NC, 2] row = iy*nx+ix
        half_diag = g * math.sqrt(0.5)
        self._build_ray_tables(centers, half_diag)
        self._build_near_tables(centers, half_diag)

    # ------------------------------------------------------------------ tables
    def _fan_disks(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounding disks (relative to the robot centre) of each sensor's rays over each heading bin.

        Returns centres [Bh, K, 2] and radii [Bh, K]. Headings are sampled at 9 points per bin; any heading in
        between rotates a ray point at radius rho by at most rho * (bin / 8) / 2 from a sample, which is
        added.
        """
        nb = self.params.heading_bins
        width = 2.0 * math.pi / nb
        samples = 9
        th = (np.arange(nb)[:, None] + np.linspace(0.0, 1.0, samples)[None, :]) * width  # [Bh, S]
        o, u, ln = self.rays.origin, self.rays.direction, self.rays.length  # [K, J, 2], [K, J, 2], [K, J]
        ends = np.stack([o, o + ln[..., None] * u], axis=2)  # [K, J, 2, 2] (start/end, xy)
        c, s = np.cos(th), np.sin(th)  # [Bh, S]
        ex, ey = ends[..., 0], ends[..., 1]  # [K, J, 2]
        wx = c[:, :, None, None, None] * ex - s[:, :, None, None, None] * ey  # [Bh, S, K, J, 2]
        wy = s[:, :, None, None, None] * ex + c[:, :, None, None, None] * ey  # [Bh, S, K, J, 2]
        wx = wx.transpose(0, 2, 1, 3, 4).reshape(nb, ends.shape[0], -1)  # [Bh, K, S*J*2]
        wy = wy.transpose(0, 2, 1, 3, 4).reshape(nb, ends.shape[0], -1)  # [Bh, K, S*J*2]
        cx = 0.5 * (wx.min(-1) + wx.max(-1))  # [Bh, K]
        cy = 0.5 * (wy.min(-1) + wy.max(-1))  # [Bh, K]
        rad = np.sqrt((wx - cx[..., None]) ** 2 + (wy - cy[..., None]) ** 2).max(-1)  # [Bh, K]
        rho_max = float(np.sqrt((ends**2).sum(-1)).max())  # scalar: farthest ray point from the centre
        rad = rad + rho_max * (width / (samples - 1)) / 2.0 + 1e-6  # [Bh, K]
        return np.stack([cx, cy], axis=-1), rad  # [Bh, K, 2], [Bh, K]

    def _build_ray_tables(self, centers: np.ndarray, half_diag: float) -> None:
        disk_c, disk_r = self._fan_disks()  # [Bh, K, 2], [Bh, K]
        dx, dy = disk_c[..., 0].ravel(), disk_c[..., 1].ravel()  # [BK], [BK]
        reach = (disk_r + half_diag).ravel()  # [BK]
        bk = dx.shape[0]
        # a primitive can only be listed for cells within this distance of it (cheap per-cell prefilter)
        grow = float(np.hypot(dx, dy).max() + reach.max()) + 1e-9

        def pairs(lo: np.ndarray, hi: np.ndarray, dist) -> tuple[np.ndarray, np.ndarray]:
            """(key, primitive) pairs for primitives with bounding boxes lo/hi [P, 2] and exact ``dist``."""
            keys, prims = [], []
            for i in range(lo.shape[0]):
                near = np.flatnonzero(
                    (centers[:, 0] >= lo[i, 0] - grow)
                    & (centers[:, 0] <= hi[i, 0] + grow)
                    & (centers[:, 1] >= lo[i, 1] - grow)
                    & (centers[:, 1] <= hi[i, 1] + grow)
                )  # [n]
                qx = centers[near, 0][:, None] + dx[None, :]  # [n, BK]
                qy = centers[near, 1][:, None] + dy[None, :]  # [n, BK]
                hit = dist(i, qx, qy) <= reach[None, :]  # [n, BK]
                cell, j = np.nonzero(hit)  # [h], [h]
                keys.append(near[cell] * bk + j)  # [h]
                prims.append(np.full(cell.shape[0], i, dtype=np.int64))  # [h]
            if not keys:
                return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)  # [0], [0]
            return np.concatenate(keys), np.concatenate(prims)  # [nnz], [nnz]

        n_keys = centers.shape[0] * bk
        p0, p1 = self.seg_p0[: self.num_segments], self.seg_p1[: self.num_segments]  # [S, 2]
        k, i = pairs(
            np.minimum(p0, p1),
            np.maximum(p0, p1),
            lambda i, qx, qy: _point_segment_distance(qx, qy, p0[i, 0], p0[i, 1], p1[i, 0], p1[i, 1]),
        )  # [nnz] keys, [nnz] segment ids
        kk = self.rays.t_rim.shape[0]
        self.ray_seg = _PoseCSR.from_csr(_CSR.from_pairs(k, i, n_keys), kk)
        cc, cr = self.circ_c, self.circ_r  # [C, 2], [C]
        k, i = pairs(
            cc - cr[:, None], cc + cr[:, None], lambda i, qx, qy: np.hypot(qx - cc[i, 0], qy - cc[i, 1]) - cr[i]
        )  # [nnz], [nnz]
        self.ray_circ = _PoseCSR.from_csr(_CSR.from_pairs(k, i, n_keys), kk)

    def _build_near_tables(self, centers: np.ndarray, half_diag: float) -> None:
        reach = self.params.body_radius + self.near_margin + half_diag
        nb = self.box_c.shape[0]
        box_mask = np.zeros((centers.shape[0], nb), dtype=bool)  # [NC, B]
        for i in range(nb):
            box_mask[:, i] = self._box_sd(centers, i) <= reach
        circ_mask = (
            np.hypot(centers[:, None, 0] - self.circ_c[None, :, 0], centers[:, None, 1] - self.circ_c[None, :, 1])
            - self.circ_r[None, :]
            <= reach
        )  # [NC, C]
        self.near_box = _CSR.from_mask(box_mask)
        self.near_circ = _CSR.from_mask(circ_mask)

    def _box_sd(self, xy: np.ndarray, i: int) -> np.ndarray:
        rx, ry = xy[:, 0] - self.box_c[i, 0], xy[:, 1] - self.box_c[i, 1]  # [M]
        c, s = self.box_cos[i], self.box_sin[i]
        ex = np.abs(rx * c + ry * s) - self.box_half[i, 0]  # [M]
        ey = np.abs(-rx * s + ry * c) - self.box_half[i, 1]  # [M]
        return np.hypot(np.maximum(ex, 0.0), np.maximum(ey, 0.0)) + np.minimum(np.maximum(ex, ey), 0.0)  # [M]

    def table_stats(self) -> dict[str, float]:
        """Mean and max candidates per (cell, heading bin), for profiling and the docs."""
        cs = np.diff(self.ray_seg.offsets)  # [NK]
        cc = np.diff(self.ray_circ.offsets)  # [NK]
        return {
            "seg_mean": float(cs.mean()),
            "seg_max": int(cs.max()),
            "circ_mean": float(cc.mean()),
            "circ_max": int(cc.max()) if cc.size else 0,
            "keys": int(cs.size),
        }

    # ------------------------------------------------------------------ queries
    def cell_index(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Grid cell of points (clamped to the grid) [Q] int64."""
        ix = np.clip((x * (1.0 / self.cell)).astype(np.int64), 0, self.nx - 1)  # [Q]
        iy = np.clip((y * (1.0 / self.cell)).astype(np.int64), 0, self.ny - 1)  # [Q]
        return iy * self.nx + ix  # [Q]

    def ray_hits(self, pose: np.ndarray) -> np.ndarray:
        """Distance along each ray to the first surface hit, [Q, K, J] (inf where nothing is in range).

        Distances are from the ray start (inside the rim); see ``sensor_values`` for the reading.
        """
        q = pose.shape[0]
        kk, jj = self.rays.t_rim.shape
        out = self._first_hits(pose).reshape(jj, q, kk)  # [J, Q, K]
        out[out > self._len_jk[:, None, :]] = np.inf  # beyond the cast length: nothing in range
        return out.transpose(1, 2, 0)  # [Q, K, J]

    def _pose_keys(self, pose: np.ndarray) -> tuple[np.ndarray, ...]:
        """(cell, heading bin) keys [Q] int64 of poses [Q, 3], with their x, y, cos and sin [Q] each."""
        x, y, th = pose[:, 0], pose[:, 1], pose[:, 2]  # [Q]
        nbin = self.params.heading_bins
        hb = (np.remainder(th, 2.0 * math.pi) * (nbin / (2.0 * math.pi))).astype(np.int64)  # [Q]
        hb = np.minimum(hb, nbin - 1)  # [Q]
        keys = self.cell_index(x, y) * nbin + hb  # [Q] (cell, heading bin)
        return keys, x, y, np.cos(th), np.sin(th)  # [Q] each

    def _first_hits(self, pose: np.ndarray) -> np.ndarray:
        """First-hit distances [J, Q*K] of every ray (possibly beyond its cast length): the numba kernel.

        ``_kernels.first_hits`` walks each pose's table rows with the numpy path's arithmetic (the same floats,
        ``tests/unit/test_khepera_kernels.py``); ``use_kernels = False`` selects ``_numpy.first_hits``.
        """
        if not self.use_kernels:
            return _numpy.first_hits(self, pose)
        q = pose.shape[0]
        kk, jj = self.rays.t_rim.shape
        out = np.full((jj, q * kk), np.inf)  # [J, Q*K]
        if q == 0:
            return out
        _kernels.first_hits(*self._ray_args(pose), out)
        return out  # [J, Q*K]

    def _ray_args(self, pose: np.ndarray) -> tuple:
        """The ray kernels' leading arguments for poses [Q, 3].

        The poses, numpy's cos/sin of their headings (as in the numpy path), the key layout and the ray tables.
        """
        th = pose[:, 2]  # [Q]
        rs, rc, nbin = self.ray_seg, self.ray_circ, self.params.heading_bins
        return (
            np.ascontiguousarray(pose[:, 0]), np.ascontiguousarray(pose[:, 1]), np.ascontiguousarray(th), np.cos(th),
            np.sin(th), nbin / (2.0 * math.pi), nbin, 1.0 / self.cell, self.nx, self.ny, rs.offsets, rs.ids,
            rs.sensor, rc.offsets, rc.ids, rc.sensor, self._seg_tab, self._circ_tab, self._org, self._dir,
        )  # fmt: skip

    def _near_args(self) -> tuple:
        """The clearance / push-out kernels' desk and near-table arguments (width, height, grid, boxes, circles)."""
        nb, nc = self.near_box, self.near_circ
        return (
            float(self.width), float(self.height), 1.0 / self.cell, self.nx, self.ny, nb.offsets, nb.ids, self.box_c,
            self.box_cos, self.box_sin, self.box_half, nc.offsets, nc.ids, self.circ_c, self.circ_r,
        )  # fmt: skip

    def sensor_values(self, pose: np.ndarray) -> np.ndarray:
        """Noise-free IR readings [Q, K] in [0, 1023] at poses [Q, 3]: mean over each sensor's rays."""
        q = pose.shape[0]
        kk, jj = self.rays.t_rim.shape
        if self.params.sensor_exponent == 1.0 and self.use_kernels:
            vals = np.zeros((q, kk))  # [Q, K]
            scale = SENSOR_MAX / self.params.sensor_range
            _kernels.linear_values(*self._ray_args(pose), self._len_jk, scale, SENSOR_MAX, 1.0 / jj, vals)
            return vals  # [Q, K]: the numpy branch's floats, one pass per pose
        hits = self._first_hits(pose)  # [J, Q*K]
        if self.params.sensor_exponent == 1.0:
            # 1023 (1 - (t - t_rim) / range), clipped to [0, 1023]: beyond the cast length (or inf) gives 0
            np.subtract(self._lim_jk, hits.reshape(jj, q, kk), out=hits.reshape(jj, q, kk))  # [J, Q, K]
            hits *= SENSOR_MAX / self.params.sensor_range
            np.clip(hits, 0.0, SENSOR_MAX, out=hits)  # [J, Q*K]
            vals = hits.reshape(jj, q, kk)  # [J, Q, K]
        else:
            vals = response(hits.reshape(jj, q, kk) - self._rim_jk, self.params)  # [J, Q, K]
        return vals.sum(axis=0) * (1.0 / jj)  # [Q, K] mean over each sensor's rays

    def clearance(self, xy: np.ndarray) -> np.ndarray:
        """Gap between the robot body at centres [Q, 2] and the nearest wall or block, metres [Q].

        Negative when overlapping. Exact when below ``near_margin`` (for walls always); otherwise a lower
        bound of at least ``near_margin``.
        """
        if self.use_kernels:
            out = np.empty(xy.shape[0])  # [Q]
            x, y = np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1])  # [Q] each
            _kernels.clearance(x, y, *self._near_args(), float(self.params.body_radius), out)
            return out  # [Q]: ``_numpy.clearance``'s floats
        return _numpy.clearance(self, xy)  # [Q]

    def predict(
        self, pose: np.ndarray, deltas: np.ndarray, clearance: np.ndarray, cos_sin: tuple | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The look-ahead of poses [M, 3] (clearances [M]) under each body-frame move ``deltas`` [K, 3].

        Returns the successor poses [M, K, 3], their clearances [M, K] and ``over`` [M, K]: the exact kinematic
        pose (``robot.apply_deltas``), where it would overlap a wall or block pushed out (``push_out``, one
        pass) with its clearance reported as 0 (touching); an action that does not translate keeps the pose's
        ``clearance``. One numba pass (``_kernels.predict``) unless ``use_kernels`` is off: the same floats as
        ``_numpy.predict``. ``cos_sin``: numpy's cos and sin [M] of ``pose[:, 2]`` if already computed (the kernel
        path reads them instead of computing them).
        """
        if not self.use_kernels:
            return _numpy.predict(self, pose, deltas, clearance)
        m, k = pose.shape[0], deltas.shape[0]
        pred = np.empty((m, k, 3))  # [M, K, 3]
        clear = np.empty((m, k))  # [M, K]
        over = np.empty((m, k), dtype=bool)  # [M, K]
        moving = np.abs(deltas[:, :2]).max(axis=1) > 0.0  # [K] actions that translate
        th = pose[:, 2]  # [M]
        c, s = (np.cos(th), np.sin(th)) if cos_sin is None else cos_sin  # [M] each
        _kernels.predict(
            np.ascontiguousarray(pose, dtype=np.float64), np.ascontiguousarray(c), np.ascontiguousarray(s),
            np.ascontiguousarray(deltas, dtype=np.float64), moving, np.ascontiguousarray(clearance, dtype=np.float64),
            float(self.params.body_radius), *self._near_args(), pred, clear, over,
        )  # fmt: skip
        return pred, clear, over  # [M, K, 3], [M, K], [M, K]

    def push_out(self, xy: np.ndarray, iterations: int = 1) -> np.ndarray:
        """Move overlapping robot centres [Q, 2] out of the walls and blocks.

        An approximation of the physics' contact response for the look-ahead model: a robot driven into a
        flat wall ends touching it, one driven at an angle slides along it (frictionless contact). Each pass
        clamps the centre into the desk (exact for the walls) and moves it out of every overlapping block or
        circle along that primitive's surface normal (summed, Jacobi style). One pass by default: a robot
        wedged between two blocks may keep a small overlap (it is a collision either way). The numba kernel
        (``_kernels.push_out``) unless ``use_kernels`` is off: the same floats as ``_numpy.push_out``.
        """
        if not self.use_kernels:
            return _numpy.push_out(self, xy, iterations)
        p = np.array(xy, dtype=np.float64, order="C")  # [Q, 2] a copy, moved in place
        _kernels.push_out(p, iterations, float(self.params.body_radius), *self._near_args())
        return p  # [Q, 2]

    def sample_free_poses(
        self,
        u: np.ndarray,
        margin: float,
        region: tuple[float, float, float, float],
        max_clearance: float = math.inf,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Poses from uniforms ``u`` [M, C, 3] in ``region`` (xmin, ymin, xmax, ymax).

        The first of each row's C candidates with ``margin`` <= clearance <= ``max_clearance``. Returns poses
        [M, 3] and found [M] bool.
        """
        r = self.params.body_radius
        x0, y0, x1, y1 = region
        x0, y0 = max(x0, r), max(y0, r)
        x1, y1 = min(x1, self.width - r), min(y1, self.height - r)
        if x1 < x0:
            x0 = x1 = 0.5 * (x0 + x1)
        if y1 < y0:
            y0 = y1 = 0.5 * (y0 + y1)
        m, cands = u.shape[0], u.shape[1]
        px = x0 + (x1 - x0) * u[..., 0]  # [M, C]
        py = y0 + (y1 - y0) * u[..., 1]  # [M, C]
        th = (2.0 * u[..., 2] - 1.0) * math.pi  # [M, C]
        clear = self.clearance(np.stack([px.ravel(), py.ravel()], axis=1)).reshape(m, cands)  # [M, C]
        ok = (clear >= margin) & (clear <= max_clearance)  # [M, C]
        first = ok.argmax(axis=1)  # [M]
        idx = np.arange(m)  # [M]
        pose = np.stack([px[idx, first], py[idx, first], th[idx, first]], axis=1)  # [M, 3]
        return pose, ok.any(axis=1)  # [M, 3], [M]
