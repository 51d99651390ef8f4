"""numba kernels for the Khepera env: ray casting, clearance, push-out, look-ahead, kinematics, physics, step outputs.

Why: the numpy path (``_numpy.first_hits``) expands the (pose, sensor, candidate) triples into [T] and [J, T]
temporaries, ~25 array passes plus gathers and a ``reduceat`` per table; at 256 worlds x 4 poses that was 11.5 of
the agent loop's 45.8 us per robot-step (docs/benchmarks/bench_khepera_before.json, 3.3 us with the kernel), and
the look-ahead's and the physics' small numpy ops added several more. These kernels walk each pose's CSR rows
once and keep everything in registers. numba is somtd's hard dependency (see ``somtd.som.kernels``); the
geometry is numpy on the CPU whatever the torch device, so there is no device gate, and the numpy code stays
as the reference the tests compare against. ``step_gather`` / ``step_finish`` / ``model_finish`` are the env's
own per-world arithmetic after the physics and the ray casting (dozens of small numpy ops on [A, E] arrays, a few us
each here); ``ArenaGeometry.use_kernels = False`` selects their numpy reference in ``env.py`` too.

Bit for bit with the numpy path (``tests/unit/test_khepera_kernels.py`` checks it): every arithmetic step is
the numpy expression's, in its order, in float64, with no fused multiply-add (numba contracts nothing without
``fastmath``), and ``error_model="numpy"`` (a division by zero gives inf/nan as in numpy, not an exception).
``cos``/``sin`` of the headings and the (cell, heading bin) keys are not computed here but passed in, computed
by numpy (its vectorised ``cos``/``sin`` round differently from libm's). The numpy path reduces each group
with ``np.minimum.reduceat`` from its first element, the kernels with a running minimum from inf: the same
value except possibly the sign of a zero distance, which no reading can see (``lim - (-0.0) == lim - 0.0``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _remainder(a, b):
    """``np.remainder(a, b)`` for float64 and b > 0: numpy's ``npy_divmod`` (fmod, then the sign fix-up)."""
    mod = np.fmod(a, b)
    if mod != 0.0:
        if (b < 0.0) != (mod < 0.0):
            mod += b
    else:
        mod = 0.0  # copysign(0, b) with b > 0
    return mod


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _pose_hits(q, x, y, th, c, s, bin_scale, nbin, inv_cell, gnx, gny, seg_off, seg_ids, seg_sensor, circ_off,
               circ_ids, circ_sensor, seg_tab, circ_tab, org, dirs, out, col0):  # fmt: skip
    """Pose q's first hits into ``out`` [J, *] columns col0 + k (inf where nothing); False if it has no candidate.

    The arithmetic of ``_numpy.first_hits``, per (pose, sensor, candidate) triple and ray.
    """
    jj = dirs.shape[1]
    twopi = 2.0 * math.pi
    hb = min(np.int64(_remainder(th[q], twopi) * bin_scale), nbin - 1)
    ix = min(max(np.int64(x[q] * inv_cell), 0), gnx - 1)
    iy = min(max(np.int64(y[q] * inv_cell), 0), gny - 1)
    key = (iy * gnx + ix) * nbin + hb
    if seg_off[key] == seg_off[key + 1] and circ_off[key] == circ_off[key + 1]:
        return False
    cq, sq, xq, yq = c[q], s[q], x[q], y[q]
    for e in range(seg_off[key], seg_off[key + 1]):
        k = seg_sensor[e]
        p = seg_ids[e]
        ox, oy = org[0, k], org[1, k]
        nx, ny, cn = seg_tab[0, p], seg_tab[1, p], seg_tab[2, p]
        tx, ty, ct, ln = seg_tab[3, p], seg_tab[4, p], seg_tab[5, p], seg_tab[6, p]
        nbx = cq * nx + sq * ny  # edge normal, body frame
        nby = cq * ny - sq * nx
        tbx = cq * tx + sq * ty  # edge tangent, body frame
        tby = cq * ty - sq * tx
        dn = ox * nbx + oy * nby - (cn - (nx * xq + ny * yq))  # origin's height over the edge
        if not dn >= 0.0:
            continue  # one-sided: behind the edge never hits (numpy: nan, never ok)
        da = ox * tbx + oy * tby - (ct - (tx * xq + ty * yq))  # origin's place along it
        col = col0 + k
        for j in range(jj):
            ux, uy = dirs[0, j, k], dirs[1, j, k]
            un = ux * nbx
            un += uy * nby
            tt = -(dn / un)  # distance to the edge's line
            along = ux * tbx
            along += uy * tby
            along *= tt
            along += da
            ok = (tt >= 0.0) & (along >= 0.0) & (along <= ln)  # no short-circuit: selects, not branches
            v = tt if ok else np.inf
            o = out[j, col]
            out[j, col] = v if v < o else o
    for e in range(circ_off[key], circ_off[key + 1]):
        k = circ_sensor[e]
        p = circ_ids[e]
        ox, oy = org[0, k], org[1, k]
        dx0 = circ_tab[0, p] - xq
        dy0 = circ_tab[1, p] - yq
        dx = ox - (cq * dx0 + sq * dy0)  # ray origin minus centre, body frame
        dy = oy - (cq * dy0 - sq * dx0)
        cc = dx * dx + dy * dy - circ_tab[2, p]
        if not cc >= 0.0:
            continue  # from inside: no hit
        col = col0 + k
        for j in range(jj):
            b = dirs[0, j, k] * dx
            b += dirs[1, j, k] * dy
            disc = b * b
            disc -= cc
            if not disc >= 0.0:
                continue  # numpy: sqrt gives nan, never ok
            tt = -(math.sqrt(disc) + b)  # the entry point
            v = tt if tt >= 0.0 else np.inf
            o = out[j, col]
            out[j, col] = v if v < o else o
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def first_hits(x, y, th, c, s, bin_scale, nbin, inv_cell, gnx, gny, seg_off, seg_ids, seg_sensor, circ_off,
               circ_ids, circ_sensor, seg_tab, circ_tab, org, dirs, out):  # fmt: skip
    """First-hit distances into ``out`` [J, Q*K] (filled with inf by the caller) of the rays of Q poses.

    ``x``/``y``/``th`` [Q] the poses, ``c``/``s`` [Q] their headings' cos/sin; each pose's (cell, heading bin)
    key is ``ArenaGeometry._pose_keys``' (``bin_scale`` = bins / 2 pi, ``inv_cell`` = 1 / cell, a grid of
    ``gnx`` x ``gny`` cells); ``*_off`` [n_keys + 1], ``*_ids`` [nnz], ``*_sensor`` [nnz] the ``_PoseCSR``
    tables of the segments and circles; ``seg_tab`` [7, S+1], ``circ_tab`` [3, C] the packed primitives,
    ``org`` [2, K] the sensor origins, ``dirs`` [2, J, K] the ray directions (body frame).
    """
    kk = org.shape[1]
    for q in range(x.shape[0]):
        _pose_hits(q, x, y, th, c, s, bin_scale, nbin, inv_cell, gnx, gny, seg_off, seg_ids, seg_sensor, circ_off,
                   circ_ids, circ_sensor, seg_tab, circ_tab, org, dirs, out, q * kk)  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def linear_values(x, y, th, c, s, bin_scale, nbin, inv_cell, gnx, gny, seg_off, seg_ids, seg_sensor, circ_off,
                  circ_ids, circ_sensor, seg_tab, circ_tab, org, dirs, lim, scale, top, inv_j, vals):  # fmt: skip
    """Readings ``vals`` [Q, K] (zeros from the caller) for ``sensor_exponent == 1``, pose by pose.

    ``first_hits``' arguments, then ``lim`` [J, K] (rim + range), ``scale`` (1023 / range), ``top`` (1023) and
    ``inv_j`` (1 / J): ``sensor_values``' numpy arithmetic, mean over j of clip((lim - hit) * scale, 0, top)
    summed from ray 0. A pose with no candidate keeps its zeros (the numpy value of rays hitting nothing:
    clip(-inf) = 0, summed and scaled).
    """
    jj, kk = dirs.shape[1], org.shape[1]
    buf = np.empty((jj, kk))  # [J, K] one pose's hits
    for q in range(x.shape[0]):
        for j in range(jj):  # (a loop: numba's slice fill cost more than the casting)
            for k in range(kk):
                buf[j, k] = np.inf
        if not _pose_hits(q, x, y, th, c, s, bin_scale, nbin, inv_cell, gnx, gny, seg_off, seg_ids, seg_sensor,
                          circ_off, circ_ids, circ_sensor, seg_tab, circ_tab, org, dirs, buf, 0):  # fmt: skip
            continue
        for k in range(kk):
            acc = 0.0
            for j in range(jj):
                v = (lim[j, k] - buf[j, k]) * scale
                if v < 0.0:
                    v = 0.0
                elif v > top:
                    v = top
                acc = v if j == 0 else acc + v
            vals[q, k] = acc * inv_j


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _clearance1(xq, yq, width, height, inv_cell, nx, ny, box_off, box_ids, box_c, box_cos, box_sin, box_half,
                circ_off, circ_ids, circ_c, circ_r, body_radius):  # fmt: skip
    """One robot's clearance at (``xq``, ``yq``): ``_numpy.clearance``'s arithmetic."""
    d = min(min(xq, width - xq), min(yq, height - yq))
    ix = min(max(np.int64(xq * inv_cell), 0), nx - 1)
    iy = min(max(np.int64(yq * inv_cell), 0), ny - 1)
    cell = iy * nx + ix
    lo, hi = box_off[cell], box_off[cell + 1]
    if hi > lo:
        g = np.inf
        for e in range(lo, hi):
            b = box_ids[e]
            rx, ry = xq - box_c[b, 0], yq - box_c[b, 1]
            cb, sb = box_cos[b], box_sin[b]
            ex = abs(rx * cb + ry * sb) - box_half[b, 0]
            ey = abs(-rx * sb + ry * cb) - box_half[b, 1]
            sd = math.hypot(max(ex, 0.0), max(ey, 0.0)) + min(max(ex, ey), 0.0)
            g = sd if e == lo else min(g, sd)
        d = min(d, g)
    lo, hi = circ_off[cell], circ_off[cell + 1]
    if hi > lo:
        g = np.inf
        for e in range(lo, hi):
            i = circ_ids[e]
            sd = math.hypot(xq - circ_c[i, 0], yq - circ_c[i, 1])
            sd -= circ_r[i]
            g = sd if e == lo else min(g, sd)
        d = min(d, g)
    return d - body_radius


@njit(cache=True, nogil=True, error_model="numpy")
def clearance(x, y, width, height, inv_cell, nx, ny, box_off, box_ids, box_c, box_cos, box_sin, box_half,
              circ_off, circ_ids, circ_c, circ_r, body_radius, out):  # fmt: skip
    """Clearances ``out`` [Q] of robots at (``x``, ``y``) [Q]: ``_numpy.clearance``'s arithmetic.

    ``box_*`` / ``circ_*``: the near tables (CSR over cells) and the primitives' parameters.
    """
    for q in range(x.shape[0]):
        out[q] = _clearance1(x[q], y[q], width, height, inv_cell, nx, ny, box_off, box_ids, box_c, box_cos, box_sin,
                             box_half, circ_off, circ_ids, circ_c, circ_r, body_radius)  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def pose_table(pose, c, s, deltas, out):
    """``robot.apply_deltas(pose[:, None, :], deltas)`` into ``out`` [M, K, 3] from poses [M, 3], cos/sin [M].

    The numpy arithmetic: x + c f - s l, y + s f + c l, and the heading wrapped as ``robot.wrap_angle``.
    """
    twopi = 2.0 * math.pi
    for m in range(pose.shape[0]):
        x, y, th, cm, sm = pose[m, 0], pose[m, 1], pose[m, 2], c[m], s[m]
        for k in range(deltas.shape[0]):
            f, l_, d = deltas[k, 0], deltas[k, 1], deltas[k, 2]
            out[m, k, 0] = x + cm * f - sm * l_
            out[m, k, 1] = y + sm * f + cm * l_
            out[m, k, 2] = _remainder(th + d + math.pi, twopi) - math.pi


@njit(cache=True, nogil=True, error_model="numpy")
def pose_actions(pose, c, s, deltas, actions, out):
    """``robot.apply_deltas(pose, deltas[actions])`` into ``out`` [M, 3] from poses [M, 3], cos/sin and actions [M]."""
    twopi = 2.0 * math.pi
    for m in range(pose.shape[0]):
        k = actions[m]
        f, l_, d = deltas[k, 0], deltas[k, 1], deltas[k, 2]
        out[m, 0] = pose[m, 0] + c[m] * f - s[m] * l_
        out[m, 1] = pose[m, 1] + s[m] * f + c[m] * l_
        out[m, 2] = _remainder(pose[m, 2] + d + math.pi, twopi) - math.pi


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _push_out1(px, py, iterations, r, width, height, inv_cell, nx, ny, box_off, box_ids, box_c, box_cos, box_sin,
               box_half, circ_off, circ_ids, circ_c, circ_r):  # fmt: skip
    """One robot centre moved out of overlaps: ``_numpy.push_out``'s arithmetic, as (x, y)."""
    for _ in range(iterations):
        px = min(max(px, r), width - r)
        py = min(max(py, r), height - r)
        ix = min(max(np.int64(px * inv_cell), 0), nx - 1)
        iy = min(max(np.int64(py * inv_cell), 0), ny - 1)
        cell = iy * nx + ix
        ux, uy = 0.0, 0.0
        for e in range(box_off[cell], box_off[cell + 1]):
            b = box_ids[e]
            cb, sb = box_cos[b], box_sin[b]
            rx, ry = px - box_c[b, 0], py - box_c[b, 1]
            lx, ly = rx * cb + ry * sb, -rx * sb + ry * cb  # box frame
            ex = abs(lx) - box_half[b, 0]
            ey = abs(ly) - box_half[b, 1]
            ox, oy = max(ex, 0.0), max(ey, 0.0)
            out_d = math.hypot(ox, oy)
            inside = out_d == 0.0
            sd = max(ex, ey) if inside else out_d  # signed distance
            safe = 1.0 if inside else out_d
            gx = (1.0 if ex >= ey else 0.0) if inside else ox / safe
            gx = gx * (-1.0 if lx < 0 else 1.0)
            gy = (1.0 if ex < ey else 0.0) if inside else oy / safe
            gy = gy * (-1.0 if ly < 0 else 1.0)
            pen = max(r - sd, 0.0)
            ux += pen * (gx * cb - gy * sb)
            uy += pen * (gx * sb + gy * cb)
        for e in range(circ_off[cell], circ_off[cell + 1]):
            i = circ_ids[e]
            dx, dy = px - circ_c[i, 0], py - circ_c[i, 1]
            dist = math.hypot(dx, dy)
            safe = dist if dist > 0.0 else 1.0
            pen = max(r + circ_r[i] - dist, 0.0) / safe
            ux += pen * (dx if dist > 0 else 1.0)
            uy += pen * dy
        if ux == 0.0 and uy == 0.0:
            break
        px += ux
        py += uy
    return min(max(px, r), width - r), min(max(py, r), height - r)


@njit(cache=True, nogil=True, error_model="numpy")
def push_out(p, iterations, r, width, height, inv_cell, nx, ny, box_off, box_ids, box_c, box_cos, box_sin, box_half,
             circ_off, circ_ids, circ_c, circ_r):  # fmt: skip
    """``_numpy.push_out`` in place on robot centres ``p`` [Q, 2], one robot at a time.

    Robots are independent there too: a robot whose push is zero in one pass gets zero in every later pass (its
    clamped centre does not move), so stopping it alone equals numpy's stop when every push is zero.
    """
    for q in range(p.shape[0]):
        p[q, 0], p[q, 1] = _push_out1(p[q, 0], p[q, 1], iterations, r, width, height, inv_cell, nx, ny, box_off,
                                      box_ids, box_c, box_cos, box_sin, box_half, circ_off, circ_ids, circ_c,
                                      circ_r)  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def predict(pose, c, s, deltas, moving, clear0, r, width, height, inv_cell, nx, ny, box_off, box_ids, box_c,
            box_cos, box_sin, box_half, circ_off, circ_ids, circ_c, circ_r, pred, clear, over):  # fmt: skip
    """The look-ahead of poses [M, 3] for every action: ``_numpy.predict``'s floats.

    Into ``pred`` [M, K, 3], ``clear`` [M, K], ``over`` [M, K]: the kinematic successor (``pose_table``), its
    clearance (``clear0`` [M], the pose's own, for an action that does not translate: ``moving`` [K] False),
    and where that is negative (overlap) the centre pushed out (one pass) and the clearance 0 (touching).
    """
    twopi = 2.0 * math.pi
    for m in range(pose.shape[0]):
        x, y, th, cm, sm = pose[m, 0], pose[m, 1], pose[m, 2], c[m], s[m]
        for k in range(deltas.shape[0]):
            f, l_, d = deltas[k, 0], deltas[k, 1], deltas[k, 2]
            px = x + cm * f - sm * l_
            py = y + sm * f + cm * l_
            pred[m, k, 2] = _remainder(th + d + math.pi, twopi) - math.pi
            cl = clear0[m]
            if moving[k]:
                cl = _clearance1(px, py, width, height, inv_cell, nx, ny, box_off, box_ids, box_c, box_cos, box_sin,
                                 box_half, circ_off, circ_ids, circ_c, circ_r, r)  # fmt: skip
            ov = cl < 0.0
            if ov:
                px, py = _push_out1(px, py, 1, r, width, height, inv_cell, nx, ny, box_off, box_ids, box_c, box_cos,
                                    box_sin, box_half, circ_off, circ_ids, circ_c, circ_r)  # fmt: skip
                cl = 0.0  # pushed out to touching: a contact
            pred[m, k, 0], pred[m, k, 1] = px, py
            clear[m, k] = cl
            over[m, k] = ov


@njit(cache=True, nogil=True, error_model="numpy")
def drive_rows(pose, c, s, actions, v_act, worlds, offsets, rob_rows, ctrl_rows, chord0, arr):
    """Write the bulk-access rows ``arr`` [NB, 6] of one agent's simulated worlds ``worlds`` [Ea].

    ``PhysicsWorlds.step``'s numpy writes: robot and control body at the world-offset centre (``pose`` [E, 3] +
    ``offsets`` [E, 2]), angles and velocities 0, the control body's velocity the first chord: ``chord0``
    [Ea, 2] where given (arcs), else v cos, v sin of the heading (``c``/``s`` [E], v = ``v_act``[actions]).
    """
    own = chord0.shape[0] == 0
    for i in range(worlds.shape[0]):
        e = worlds[i]
        gx = pose[e, 0] + offsets[e, 0]
        gy = pose[e, 1] + offsets[e, 1]
        r = rob_rows[e]
        arr[r, 0], arr[r, 1] = gx, gy
        arr[r, 2], arr[r, 3], arr[r, 4], arr[r, 5] = 0.0, 0.0, 0.0, 0.0
        r = ctrl_rows[e]
        arr[r, 0], arr[r, 1] = gx, gy
        arr[r, 2], arr[r, 5] = 0.0, 0.0
        if own:
            v = v_act[actions[e]]
            arr[r, 3], arr[r, 4] = v * c[e], v * s[e]
        else:
            arr[r, 3], arr[r, 4] = chord0[i, 0], chord0[i, 1]


@njit(cache=True, nogil=True, error_model="numpy")
def take_moved(res, worlds, offsets, rob_rows, snap, out, kinematic):
    """Read back one agent's simulated robots from the positions ``res`` [NB, 2]: ``PhysicsWorlds.step``'s rule.

    A robot whose pymunk centre (minus its world offset) differs from the kinematic one in ``out`` [E, 3] by
    more than ``snap`` in x or y takes it, and ``kinematic`` [E] turns False (numpy's max over the two gaps:
    a nan gap never moves it).
    """
    for i in range(worlds.shape[0]):
        e = worlds[i]
        r = rob_rows[e]
        gx = res[r, 0] - offsets[e, 0]
        gy = res[r, 1] - offsets[e, 1]
        d0 = abs(gx - out[e, 0])
        d1 = abs(gy - out[e, 1])
        if d0 != d0 or d1 != d1:
            continue
        if max(d0, d1) > snap:
            out[e, 0], out[e, 1] = gx, gy
            kinematic[e] = False


@njit(cache=True, nogil=True, error_model="numpy")
def step_gather(act, pred, pred_clear, pred_values, pushed, kinematic, pose1, clearance, values, contact):
    """``KheperaEnv.step``'s reuse of the look-ahead for the chosen actions ``act`` [A, E]; returns the contacts.

    The numpy code's gathers at ``act`` from ``pred`` [A, E, K, 3], ``pred_clear`` [A, E, K], ``pred_values``
    [A, E, K, 8], ``pushed`` [A, E, K]: ``kinematic`` [A, E] (physics' flag) loses the pushed-out predictions,
    a kinematic robot's ``pose1`` [A, E, 3] takes the predicted pose, ``clearance`` [A, E] and ``values``
    [A, E, 8] the prediction's, ``contact`` [A, E] = not kinematic (the robots the caller re-evaluates).
    """
    n = 0
    for a in range(act.shape[0]):
        for e in range(act.shape[1]):
            k = act[a, e]
            kin = kinematic[a, e] and not pushed[a, e, k]
            kinematic[a, e] = kin
            contact[a, e] = not kin
            if kin:
                pose1[a, e, 0], pose1[a, e, 1], pose1[a, e, 2] = pred[a, e, k, 0], pred[a, e, k, 1], pred[a, e, k, 2]
            else:
                n += 1
            clearance[a, e] = pred_clear[a, e, k]
            for j in range(values.shape[2]):
                values[a, e, j] = pred_values[a, e, k, j]
    return n


@njit(cache=True, nogil=True, error_model="numpy")
def step_finish(pose0, pose1, c, s, clearance, values, z, noise_std, top, inv_top, t_prev, prev, act, tol,
                collision_reward, forward_reward, reversal_cost, ends, max_steps, distance, forward, clear32, reward,
                obs, t, collision, terminated, truncated, done, under):  # fmt: skip
    """The rest of ``KheperaEnv.step`` per world, the numpy expressions' floats in their order; returns (done, under).

    From the poses ``pose0`` / ``pose1`` [A, E, 3], numpy's ``c``/``s`` [A, E] of ``pose0``'s headings, the new
    ``clearance`` [A, E] and noise-free ``values`` [A, E, 8] (plus ``noise_std`` * ``z`` [A, E, 8] clipped to
    [0, ``top``] where ``noise_std`` > 0): the float32 ``distance``, ``forward``, ``clear32``, ``reward`` [A, E]
    and ``obs`` [A, E, 8] (numpy's float64 value rounded once, as torch's cast), ``t`` = ``t_prev`` + 1 and the
    flags ``collision``, ``terminated``, ``truncated``, ``done``, ``under`` (clearance < 0: flush the physics'
    overlap correction) [A, E]. ``reversal_cost`` applies where turn ``act`` undoes turn ``prev`` [A, E].
    """
    n_done, n_under = 0, 0
    noisy = noise_std > 0.0
    for a in range(act.shape[0]):
        for e in range(act.shape[1]):
            dx = pose1[a, e, 0] - pose0[a, e, 0]
            dy = pose1[a, e, 1] - pose0[a, e, 1]
            distance[a, e] = np.float32(math.hypot(dx, dy))
            fw = max(dx * c[a, e] + dy * s[a, e], 0.0)
            forward[a, e] = np.float32(fw)
            cl = clearance[a, e]
            clear32[a, e] = np.float32(cl)
            ov = cl < 0.0
            under[a, e] = ov
            n_under += ov
            col = cl < tol
            collision[a, e] = col
            r = (collision_reward if col else 0.0) + forward_reward * fw
            if reversal_cost != 0.0:
                k, pk = act[a, e], prev[a, e]
                undo = (k < 2) and (pk >= 0) and (pk < 2) and (k != pk)
                r = r - (reversal_cost if undo else 0.0)
            reward[a, e] = np.float32(r)
            for j in range(values.shape[2]):
                v = values[a, e, j]
                if noisy:
                    v = min(max(v + noise_std * z[a, e, j], 0.0), top)
                obs[a, e, j] = np.float32(v * inv_top)
            tt = t_prev[a, e] + 1
            t[a, e] = tt
            term = col and ends
            trunc = (tt >= max_steps) and not term
            terminated[a, e] = term
            truncated[a, e] = trunc
            dn = term or trunc
            done[a, e] = dn
            n_done += dn
    return n_done, n_under


@njit(cache=True, nogil=True, error_model="numpy")
def model_finish(pose0, c, s, pred, clearance, values, inv_top, prev, tol, contact, collision_reward, forward_reward,
                 reversal_cost, ends, collision, reward, terminated, obs):  # fmt: skip
    """``KheperaEnv.model``'s per-action outputs, the numpy expressions' floats in their order.

    From the poses ``pose0`` [A, E, 3] (numpy's ``c``/``s`` [A, E] of their headings, read only with a
    ``forward_reward``), the look-ahead ``pred`` [A, E, K, 3], its ``clearance`` [A, E, K] and readings
    ``values`` [A, E, K, 8]: ``collision``, ``terminated`` [A, E, K] bool, the float32 ``reward`` [A, E, K]
    (``collision_reward`` where ``contact`` and a collision, plus the forward progress, minus
    ``reversal_cost`` for a turn undoing ``prev`` [A, E]) and ``obs`` [A, E, K, 8] (values * ``inv_top`` as
    float32).
    """
    for a in range(pred.shape[0]):
        for e in range(pred.shape[1]):
            pk = prev[a, e]
            for k in range(pred.shape[2]):
                col = clearance[a, e, k] < tol
                collision[a, e, k] = col
                terminated[a, e, k] = col and ends
                r = collision_reward if (col and contact) else 0.0
                if forward_reward != 0.0:
                    dx = pred[a, e, k, 0] - pose0[a, e, 0]
                    dy = pred[a, e, k, 1] - pose0[a, e, 1]
                    r += forward_reward * max(dx * c[a, e] + dy * s[a, e], 0.0)
                if reversal_cost != 0.0:
                    undo = (k < 2) and (pk >= 0) and (pk < 2) and (k != pk)
                    r -= reversal_cost if undo else 0.0
                reward[a, e, k] = np.float32(r)
                for j in range(values.shape[3]):
                    obs[a, e, k, j] = np.float32(values[a, e, k, j] * inv_top)
