"""Research note's script (issue 14, Acrobot): fitted value iteration at prototypes through Acrobot-v1's model.

Fitted VI at the prototypes of a normalised-Gaussian readout ("averager"), through the exact model with held
actions, then greedy acting by a tree of held actions whose leaves read the same readout:

    v_n <- max_a  R_h(w_n, a) + gamma^h * (terminal ? 0 : V(f^h(w_n, a)))       (Jacobi sweeps to max |dv| < tol)

Dynamics: a numpy copy of Gymnasium's Acrobot-v1 (``AcrobotEnv._dsdt``, rk4 over one dt, wrap, clip; the lead's
/tmp/lead/acvi.py, checked against Gymnasium to 1e-6). Prototypes: samples of states (uniform boxes, random-policy
and sign(dtheta2)-policy rollouts), or a SOM batch-trained by ``somtd.som.train_offline`` on a sample (somtd's
``Acrobot.representative_states`` or a narrower one). The readout metric is the env's scaled observation
(cos, sin / 2, velocities / their bound range) with the two velocity components multiplied by ``vw``; ``k`` the
nearest prototypes (None: all, the library's soft readout) with width ``width`` times the mean nearest-neighbour
spacing. Evaluation: greedy episodes from Gymnasium's start distribution with seeds 0..episodes-1
(``np.random.default_rng(seed).uniform(-0.1, 0.1, 4)`` as float32); map seeds 100+ (all below 1000, tuning).

Run (writes the raw JSON the note's tables come from, then the tables):
    OMP_NUM_THREADS=1 .venv/bin/python scripts/research/acrobot_sweeps.py \
        --out docs/results/acrobot_sweeps_research.json
    .venv/bin/python scripts/research/acrobot_sweeps.py --table docs/results/acrobot_sweeps_research.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sps
from scipy.spatial import cKDTree

PI = np.pi
DT = 0.2
MV1, MV2 = 4 * PI, 9 * PI
E_TOP = 19.6  # energy of the upright rest state (both links up), potential zero at the pivot


def dsdt(s, a):
    """Gymnasium's book dynamics: s [4, n], torque a [n] -> ds/dt [4, n]."""
    t1, t2, d1, d2 = s  # [n] each
    dd1 = 0.25 + (1.0 + 0.25 + np.cos(t2)) + 2.0  # [n]
    dd2 = 0.25 + 0.5 * np.cos(t2) + 1.0  # [n]
    phi2 = 0.5 * 9.8 * np.cos(t1 + t2 - PI / 2)  # [n]
    phi1 = -0.5 * d2**2 * np.sin(t2) - 2 * 0.5 * d2 * d1 * np.sin(t2) + 1.5 * 9.8 * np.cos(t1 - PI / 2) + phi2  # [n]
    ddt2 = (a + dd2 / dd1 * phi1 - 0.5 * d1**2 * np.sin(t2) - phi2) / (0.25 + 1.0 - dd2**2 / dd1)  # [n]
    ddt1 = -(dd2 * ddt2 + phi1) / dd1  # [n]
    return np.stack([d1, d2, ddt1, ddt2])  # [4, n]


def step(s, a):
    """One env step: s [4, n], actions a [n] in {0, 1, 2} -> (s' [4, n], terminal [n])."""
    tq = a - 1.0  # [n]
    k1 = dsdt(s, tq)  # [4, n]
    k2 = dsdt(s + DT / 2 * k1, tq)  # [4, n]
    k3 = dsdt(s + DT / 2 * k2, tq)  # [4, n]
    k4 = dsdt(s + DT * k3, tq)  # [4, n]
    ns = s + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)  # [4, n]
    w = lambda x: ((x + PI) % (2 * PI)) - PI  # noqa: E731
    ns = np.stack([w(ns[0]), w(ns[1]), np.clip(ns[2], -MV1, MV1), np.clip(ns[3], -MV2, MV2)])  # [4, n]
    return ns, (-np.cos(ns[0]) - np.cos(ns[1] + ns[0])) > 1.0


def energy(s):
    """Mechanical energy of states s [4, n]: [n] (E_TOP at the upright rest state, -19.6 hanging at rest)."""
    t1, t2, d1, d2 = s  # [n] each
    dd1 = 0.25 + (1.0 + 0.25 + np.cos(t2)) + 2.0  # [n]
    dd2 = 0.25 + 0.5 * np.cos(t2) + 1.0  # [n]
    kin = 0.5 * dd1 * d1**2 + dd2 * d1 * d2 + 0.5 * 1.25 * d2**2  # [n]
    return kin + 9.8 * (-0.5 * np.cos(t1) - np.cos(t1) - 0.5 * np.cos(t1 + t2))  # [n]


def hold(s, a, h, gam):
    """Hold actions a [n] for h steps from s [4, n]: (state [4, n], terminated [n], cost [n], discount [n])."""
    n = s.shape[1]
    done = np.zeros(n, bool)  # [n]
    cost = np.zeros(n)  # [n]: discounted count of -1 rewards (the terminating step costs 0)
    disc = np.ones(n)  # [n]
    for _ in range(h):
        s2, d = step(s, a)  # [4, n], [n]
        s = np.where(done, s, s2)  # [4, n]
        cost += np.where(done, 0.0, disc * (~d))  # [n]
        disc = np.where(done, disc, disc * gam)  # [n]
        done |= d
    return s, done, cost, disc


def emb(s, vw):
    """Readout coordinates of states s [4, n]: the env's scaled observation minus 0.5, velocities times vw: [n, 6]."""
    return np.stack(
        [
            np.cos(s[0]) / 2,
            np.sin(s[0]) / 2,
            np.cos(s[1]) / 2,
            np.sin(s[1]) / 2,
            vw[0] * s[2] / (2 * MV1),
            vw[1] * s[3] / (2 * MV2),
        ],
        -1,
    )


def start_states(seeds):
    """Gymnasium's Acrobot-v1 start states for reset seeds: [4, n]."""
    return np.array([np.random.default_rng(sd).uniform(-0.1, 0.1, 4).astype(np.float32) for sd in seeds], float).T


class Readout:
    """Normalised Gaussian over the k nearest prototypes W [N, 6] (k None: all of them, the soft readout)."""

    def __init__(self, w, k, width, vw):
        self.w, self.k, self.vw = w, k, vw
        self.tree = cKDTree(w)
        dd, _ = self.tree.query(w, 2)  # [N, 2]
        self.spacing = float(dd[:, 1].mean())
        self.var = (width * self.spacing) ** 2

    def weights(self, s):
        """Readout weights of states s [4, n]: sparse [n, N] (dense rows when k is None)."""
        x = emb(s, self.vw)  # [n, 6]
        n, big_n = len(x), len(self.w)
        if self.k is None:
            out = np.empty((n, big_n))  # [n, N]
            for i in range(0, n, 2000):
                xi = x[i : i + 2000]  # [m, 6]
                d2 = (xi * xi).sum(1)[:, None] - 2 * xi @ self.w.T + (self.w * self.w).sum(1)[None]  # [m, N]
                lg = -d2 / (2 * self.var)  # [m, N]
                e = np.exp(lg - lg.max(1, keepdims=True))  # [m, N]
                out[i : i + 2000] = e / e.sum(1, keepdims=True)  # [m, N]
            return out
        d, idx = self.tree.query(x, self.k)  # [n, k], [n, k]
        e = np.exp(-(d**2 - d[:, :1] ** 2) / (2 * self.var))  # [n, k]
        e /= e.sum(1, keepdims=True)  # [n, k]
        return sps.csr_matrix((e.ravel(), idx.ravel(), np.arange(0, n * self.k + 1, self.k)), shape=(n, big_n))

    def value(self, s, v):
        """V of states s [4, n] given neuron values v [N]: [n]."""
        return self.weights(s) @ v  # [n]


def fitted_vi(ro, s_proto, h, gam, tol=1e-4, max_sweeps=5000):
    """Jacobi sweeps at the prototypes' states s_proto [4, N]: (v [N], info)."""
    t0 = time.process_time()
    n = s_proto.shape[1]
    succ = [hold(s_proto, np.full(n, a), h, gam) for a in range(3)]  # 3 x ([4, N], [N], [N], [N])
    feats = [ro.weights(s2) for s2, _, _, _ in succ]  # 3 x [N, N] (sparse for k nearest)
    v = np.zeros(n)  # [N]
    sweeps = 0
    while sweeps < max_sweeps:
        sweeps += 1
        q = np.stack(
            [-c + np.where(d, 0.0, g * (f @ v)) for (_, d, c, g), f in zip(succ, feats, strict=True)]
        )  # [3, N]
        vn = q.max(0)  # [N]
        dv = float(np.abs(vn - v).max())
        v = vn
        if dv < tol:
            break
    return v, dict(sweeps=sweeps, cpu_vi_s=time.process_time() - t0, v_min=float(v.min()), v_max=float(v.max()))


def tree_scores(value, s, h, gam, depth):
    """Scores [3, n] of held actions from s [4, n], a tree of `depth` levels (hold h each); leaves read value(s)."""
    out = []
    for a in range(3):
        s2, d, c, g = hold(s, np.full(s.shape[1], a), h, gam)  # [4, n], [n], [n], [n]
        cont = value(s2) if depth == 1 else tree_scores(value, s2, h, gam, depth - 1).max(0)  # [n]
        out.append(-c + np.where(d, 0.0, g * cont))  # [n]
    return np.stack(out)  # [3, n]


def evaluate(policy, episodes):
    """Greedy episodes from Gymnasium's start states (seeds 0..episodes-1): returns and CPU per decision."""
    s = start_states(range(episodes))  # [4, n]
    done = np.zeros(episodes, bool)  # [n]
    length = np.zeros(episodes)  # [n]
    t0, decisions = time.process_time(), 0
    for _ in range(500):
        idx = np.flatnonzero(~done)  # [m]
        if len(idx) == 0:
            break
        a = policy(s[:, idx])  # [m]
        decisions += len(idx)
        s2, d = step(s[:, idx], a)  # [4, m], [m]
        s[:, idx] = s2
        length[idx] += 1
        done[idx] |= d
    ret = np.where(done, -(length - 1), -length)  # [n]: reward 0 on the terminating step, -500 if truncated
    return dict(
        mean=float(ret.mean()),
        share90=float((ret >= -90).mean()),
        cpu_step_ms=1e3 * (time.process_time() - t0) / decisions,
    )


def rollouts(policy, seeds, eps, rng):
    """States [4, M] visited by `policy` with eps-random actions from Gymnasium's start states (no terminal ones)."""
    s = start_states(seeds)  # [4, n]
    done = np.zeros(s.shape[1], bool)  # [n]
    out = []
    for _ in range(500):
        idx = np.flatnonzero(~done)  # [m]
        if len(idx) == 0:
            break
        a = policy(s[:, idx])  # [m]
        a = np.where(rng.random(len(idx)) < eps, rng.integers(0, 3, len(idx)), a)  # [m]
        s2, d = step(s[:, idx], a)  # [4, m], [m]
        s[:, idx] = s2
        done[idx] |= d
        out.append(s2[:, ~d])
    return np.concatenate(out, 1)  # [4, M]


def sample_states(kind, mseed):
    """A pool of states [4, M] of one kind (seeded by the map seed)."""
    rng = np.random.default_rng([mseed, ["random", "sign_d2", "uniform", "uniform_v3"].index(kind)])
    if kind == "random":  # 40 random-policy episodes (~20k states)
        return rollouts(lambda s: np.zeros(s.shape[1], int), range(10000 + 100 * mseed, 10040 + 100 * mseed), 1.0, rng)
    if kind == "sign_d2":  # 200 episodes of torque sign(dtheta2) with 30% random actions (~25k states)
        pol = lambda s: np.where(s[3] > 0, 2, 0)  # noqa: E731
        return rollouts(pol, range(20000 + 1000 * mseed, 20200 + 1000 * mseed), 0.3, rng)
    f = {"uniform": 1.0, "uniform_v3": 3.0}[kind]  # 20k uniform states, velocities within bound / f
    u = rng.uniform(-1, 1, (4, 20000))  # [4, M]
    return u * np.array([PI, PI, MV1 / f, MV2 / f])[:, None]  # [4, M]


def som_prototypes(sample, c, mseed):
    """Batch SOM (somtd.som.train_offline) on a sample: prototypes [N, 6] in readout coordinates and states [4, N]."""
    import torch

    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from somtd.envs.classic.acrobot import Acrobot
    from somtd.som import grid_coords, grid_sq_dists, sample_init, train_offline

    torch.set_num_threads(1)
    seeds = torch.tensor([mseed], dtype=torch.int64)  # [1]
    vwd = np.array([1, 1, 1, 1, *c["vw"]])  # [6]
    if sample == "library":  # somtd's representative_states: half uniform over the state box, half random rollouts
        x = Acrobot(1, 1, None, seeds).representative_states(c["M"])[0].double().numpy() - 0.5  # [M, 6]
    else:  # half somtd's random-policy rollouts, half uniform over a box with a third of the velocity bounds
        roll = Acrobot(1, 1, None, seeds, uniform_fraction=0.0).representative_states(c["M"] // 2)[0]  # [M/2, 6]
        uni = emb(sample_states("uniform_v3", mseed)[:, : c["M"] - c["M"] // 2], (1.0, 1.0))  # [M/2, 6]
        x = np.concatenate([roll.double().numpy() - 0.5, uni])  # [M, 6]
    xw = torch.tensor(x * vwd)[None]  # [1, M, 6]
    n = c["rows"] * c["cols"]
    w0 = sample_init(seeds, xw, n)  # [1, N, 6]
    g2 = grid_sq_dists(grid_coords(c["rows"], c["cols"]))  # [N, N]
    w = train_offline(w0, xw, g2, epochs=20, sigma_start=c["s0"], sigma_end=c["s1"], mode="batch")[0].numpy()  # [N, 6]
    o = w / vwd  # [N, 6]
    s = np.stack([np.arctan2(o[:, 1], o[:, 0]), np.arctan2(o[:, 3], o[:, 2]), o[:, 4] * 2 * MV1, o[:, 5] * 2 * MV2])
    grid = w.reshape(c["rows"], c["cols"], 6)  # [rows, cols, 6]
    adj = np.concatenate(
        [
            np.linalg.norm(grid[1:] - grid[:-1], axis=-1).ravel(),
            np.linalg.norm(grid[:, 1:] - grid[:, :-1], axis=-1).ravel(),
        ]
    ).mean()
    return w, s, float(adj)


BASE = dict(N=3000, k=16, width=0.6, vw=(1.0, 1.0), h=4, depth=2, gam=0.99, maps=3)
SOM = dict(s0=10.0, s1=0.1, M=8000, rows=50, cols=60)
VW58 = dict(vw=(5.0, 8.0), width=1.0, h=3)
EXPERIMENTS = {
    "lead_uniform": dict(protos="uniform", depth=1),
    "rollouts_vw1": dict(protos="random+sign_d2"),
    "rollouts_vw58": dict(protos="random+sign_d2", **VW58),
    "rollouts_vw58_uniform_v3": dict(protos="random+uniform_v3", **VW58),
    "rollouts_vw58_uniform": dict(protos="random+uniform", **VW58),
    "som_library_vw1": dict(protos="som:library", **{**SOM, "s1": 0.5}),
    "som_library_vw58": dict(protos="som:library", **SOM, **VW58),
    "som_v3_vw58_d2_soft": dict(protos="som:v3", **SOM, **VW58, k=None),
    "som_v3_vw610_d3": dict(protos="som:v3", **SOM, **{**VW58, "vw": (6.0, 10.0)}, depth=3, maps=10),
    "som_v3_vw58_h2_d4": dict(protos="som:v3", **SOM, **{**VW58, "h": 2}, depth=4, maps=10),
}


def run_experiment(name, episodes):
    """One named experiment over its maps (seeds 100, 101, ...): a JSON-able record."""
    c = {**BASE, **EXPERIMENTS[name]}
    per_map = []
    for mseed in range(100, 100 + c["maps"]):
        t0 = time.process_time()
        adj = None
        if c["protos"].startswith("som:"):
            w, s, adj = som_prototypes(c["protos"][4:], c, mseed)  # [N, 6], [4, N]
        else:
            pool = np.concatenate([sample_states(k, mseed) for k in c["protos"].split("+")], 1)  # [4, M]
            s = pool[:, np.random.default_rng(mseed).choice(pool.shape[1], c["N"], replace=False)]  # [4, N]
            w = emb(s, c["vw"])  # [N, 6]
        cpu_protos = time.process_time() - t0
        ro = Readout(w, c["k"], c["width"], c["vw"])
        v, info = fitted_vi(ro, s, c["h"], c["gam"])
        ev = evaluate(
            lambda x, ro=ro, v=v: tree_scores(lambda y: ro.value(y, v), x, c["h"], c["gam"], c["depth"]).argmax(0),
            episodes,
        )
        v_start = float(ro.value(start_states(range(100)), v).mean())
        above = float((energy(s) > E_TOP).mean())
        rec = dict(map_seed=mseed, **ev, **info, cpu_protos_s=cpu_protos, v_start=v_start)
        rec.update(share_protos_above_top=above, nn_spacing=ro.spacing, grid_adjacent_spacing=adj)
        per_map.append(rec)
        print(name, json.dumps({k: round(x, 4) if isinstance(x, float) else x for k, x in rec.items()}), flush=True)
    return dict(config={k: x for k, x in c.items()}, per_map=per_map)


def references(episodes):
    """No-VI references: the sign(dtheta2) policy and a depth-2/3 held tree with an energy leaf value."""
    out = {"policy_sign_d2": evaluate(lambda s: np.where(s[3] > 0, 2, 0), episodes)}
    leaf = lambda y: np.minimum(energy(y) - E_TOP, 0.0)  # noqa: E731
    for depth in (2, 3):
        out[f"tree_energy_leaf_h4_d{depth}"] = evaluate(
            lambda x, d=depth: tree_scores(leaf, x, 4, 0.99, d).argmax(0), episodes
        )
    return out


def table(path):
    """Markdown tables from the raw JSON."""
    data = json.loads(Path(path).read_text())
    cols = "experiment|prototypes|N|k|width|vw|hold|depth|maps|per-map mean return|maps >= -90"
    cols += "|episodes with return >= -90|V(start)|sweeps|CPU VI s|CPU ms/decision"
    rows = ["| " + cols.replace("|", " | ") + " |", "|" + "---|" * (cols.count("|") + 1)]
    for name, r in data["experiments"].items():
        c, pm = r["config"], r["per_map"]
        n = c["rows"] * c["cols"] if "rows" in c else c["N"]
        means = [p["mean"] for p in pm]
        rows.append(
            f"| {name} | {c['protos']} | {n} | {c['k'] or 'all'} | {c['width']} | {tuple(c['vw'])} | {c['h']} "
            f"| {c['depth']} | {len(pm)} "
            f"| {' '.join(f'{m:.1f}' for m in means)} | {sum(m >= -90 for m in means)}/{len(pm)} "
            f"| {np.mean([p['share90'] for p in pm]):.0%} | {np.mean([p['v_start'] for p in pm]):.1f} "
            f"| {np.mean([p['sweeps'] for p in pm]):.0f} | {np.mean([p['cpu_vi_s'] for p in pm]):.2f} "
            f"| {np.mean([p['cpu_step_ms'] for p in pm]):.2f} |"
        )
    rows += ["", "| reference (no VI) | mean return | episodes with return >= -90 | CPU ms/decision |"]
    rows.append("|---|---|---|---|")
    for name, r in data["references"].items():
        rows.append(f"| {name} | {r['mean']:.1f} | {r['share90']:.0%} | {r['cpu_step_ms']:.2f} |")
    print("\n".join(rows))


def main():
    """CLI: run the experiments into --out, or print --table from a JSON."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", help="raw JSON to write")
    p.add_argument("--only", nargs="*", help="experiment names (default: all)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--table", help="print the markdown tables of this raw JSON")
    p.add_argument("--update", action="store_true", help="keep --out's other experiments and its references")
    a = p.parse_args()
    if a.table:
        return table(a.table)
    if not a.out:
        p.error("--out or --table is needed")
    names = a.only or list(EXPERIMENTS)
    bad = [n for n in names if n not in EXPERIMENTS]
    if bad:
        print(f"--only: unknown experiment {bad[0]!r}; valid: {sorted(EXPERIMENTS)}", file=sys.stderr)
        sys.exit(2)
    if a.update and Path(a.out).exists():
        data = json.loads(Path(a.out).read_text())
        if data["episodes"] != a.episodes:
            print(f"--episodes: {a.out} has {data['episodes']}, not {a.episodes}", file=sys.stderr)
            sys.exit(2)
    else:
        data = {"episodes": a.episodes, "references": references(a.episodes), "experiments": {}}
    for n in names:
        data["experiments"][n] = run_experiment(n, a.episodes)
        Path(a.out).write_text(json.dumps(data, indent=1))


if __name__ == "__main__":
    main()
