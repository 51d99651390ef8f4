"""Reproduce the paper's Khepera experiment (figures 5 and 6): SOM TD(0) against a table and a random policy.

Each method runs its seeds as one batched population (``agents``) through the same code path as
``somtd-train``. Seeds start at 1000 (``--seed0``): the defaults were tuned on seeds below 1000, so the
reported seeds are held out. ``configs/khepera.yaml`` pre-classifies with the batch map (``pretrain.mode:
batch``); the ``som_online_pretrain`` row uses the paper's sequential rule instead. Writes into
``docs/results/``:

- ``khepera_raw.json``: per method its overrides, wall time, per-seed collisions over the first and last 10
  episodes, metres per episode, the ``failed`` flag of every agent, plus a ``meta`` block (command, seeds);
- ``khepera_table.md``: generated from the raw JSON by ``results_tables.khepera_table``;
- ``khepera.png``: collisions per episode, mean and IQR band per method (like figure 6);
- ``khepera_variants.png``: collisions per episode of the SOM variants (model reward, forward reward, online
  pre-classification);
- ``khepera_prototypes.png``: the trained 30x30 map of the first seed, each prototype drawn as a small robot
  with its 8 sensor activations, coloured by its learned value (like figure 5).

``khepera.md`` is the written discussion around the table.

``--part diagnosis`` (``khepera_diagnosis.py``) logs the look-ahead's terms of robots whose V takes part;
``--part reversal`` (``khepera_reversal.py``) tunes the turn-reversal cost on seeds below 1000;
``--part contact`` (``khepera_reversal.py``) tunes the contact penalty, without and with sensor noise, on seeds below
1000 in office and cluttered.

Usage: python scripts/reproduce_khepera.py [--seeds 20] [--seed0 1000] [--episodes 100] [--out docs/results]
                                           [--runs DIR] [--methods som,table,...]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import khepera_diagnosis  # noqa: E402
import khepera_reversal  # noqa: E402
from results_tables import khepera_table, make_meta  # noqa: E402

from somtd.config import load_config  # noqa: E402
from somtd.config.schema import BraitenbergConfig  # noqa: E402
from somtd.population import build_env, build_population, solo_configs  # noqa: E402
from somtd.run.plot import plot_runs  # noqa: E402
from somtd.run.rollout import EVAL_SEED_OFFSET, greedy_episodes  # noqa: E402
from somtd.run.training import run_training  # noqa: E402
from somtd.viz import khepera_prototypes_image, save_png  # noqa: E402

METHODS = {
    "som": ["agent.model_reward=false"],
    "table": ["agent.value=table", "agent.model_reward=false"],
    "random": ["agent.learner=random"],
    "som_online_pretrain": ["agent.model_reward=false", "pretrain.mode=online"],
    "som_model_reward": ["agent.model_reward=true"],
    "som_forward": ["agent.model_reward=false", "env.khepera.forward_reward=5.0"],
}
LABELS = {
    "som": "SOM 30x30, V only, batch-map pre-classification (default)",
    "table": "look-up table, 256 binarised states",
    "random": "random policy",
    "som_online_pretrain": "SOM 30x30, V only, the paper's sequential pre-classification",
    "som_model_reward": "SOM 30x30, look-ahead sees r(s, a)",
    "som_forward": "SOM 30x30, forward_reward 5/m",
}


BRAITENBERG = BraitenbergConfig().threshold
"""The Braitenberg avoider's threshold: the default, tuned with ``--part threshold`` on seeds below 1000."""
NOISE_STD = 30.0
"""Sensor noise of the noise check, raw units (about 3% of the 1023 range; the real robot's few percent)."""


def _mean(xs: list[float]) -> float:
    return sum(xs) / len(xs)


# --------------------------------------------------------------------------------------------- driving (issue 16)
DRIVING_ARENAS = ("office", "cluttered", "corridor", "random")
"""Evaluation arenas: office and cluttered were used for tuning (seeds < 1000); corridor and random never were."""
TUNING_ARENAS = ("office", "cluttered")
DRIVING_METHODS = {
    "random": ("khepera.yaml", ["agent.learner=random"], "random policy"),
    "braitenberg": (
        "khepera.yaml",
        ["agent.learner=braitenberg", f"agent.braitenberg.threshold={BRAITENBERG}"],
        f"Braitenberg avoider (threshold {BRAITENBERG:g})",
    ),
    "khepera_paper": ("khepera_paper.yaml", [], "khepera_paper.yaml (the paper as written)"),
    "khepera_fig6": ("khepera_fig6.yaml", [], "khepera_fig6.yaml (look-ahead over V only)"),
    "som": (
        "khepera.yaml",
        [],
        "driving SOM, khepera.yaml (gamma 0.7: V in the look-ahead, forward reward 50/m, turn-reversal cost 0.3, "
        "contact -2)",
    ),
    "som_gamma0": ("khepera.yaml", ["agent.gamma=0.0"], "ablation: khepera.yaml at gamma 0 (V out of the score)"),
    "som_no_reversal_cost": (
        "khepera.yaml",
        ["env.khepera.turn_reversal_cost=0.0"],
        "khepera.yaml without the turn-reversal cost (the previous V row)",
    ),
    "som_contact": (
        "khepera.yaml",
        ["env.khepera.model_contact=false"],
        "khepera.yaml, contact learned by V (the model predicts the progress and the reversal cost only)",
    ),
    "table": ("khepera.yaml", ["agent.value=table"], "look-up table, 256 states, khepera.yaml's setting"),
    "braitenberg_noise": (
        "khepera.yaml",
        [
            "agent.learner=braitenberg",
            f"agent.braitenberg.threshold={BRAITENBERG}",
            f"env.khepera.noise_std={NOISE_STD}",
        ],
        f"Braitenberg avoider, sensor noise std {NOISE_STD:g} of 1023",
    ),
    "som_noise": (
        "khepera.yaml",
        [f"env.khepera.noise_std={NOISE_STD}"],
        f"driving SOM, khepera.yaml, sensor noise std {NOISE_STD:g}",
    ),
    "som_gamma0_noise": (
        "khepera.yaml",
        ["agent.gamma=0.0", f"env.khepera.noise_std={NOISE_STD}"],
        f"ablation at gamma 0, sensor noise std {NOISE_STD:g}",
    ),
    "som_contact1": (
        "khepera.yaml",
        ["env.khepera.collision_reward=-1.0"],
        "khepera.yaml with the contact penalty -1 (the previous driving SOM)",
    ),
    "som_contact1_noise": (
        "khepera.yaml",
        ["env.khepera.collision_reward=-1.0", f"env.khepera.noise_std={NOISE_STD}"],
        f"khepera.yaml with the contact penalty -1, sensor noise std {NOISE_STD:g}",
    ),
}
"""name -> (config, overrides, label). Every method trains in the config's arena (office) for --episodes."""
DRAWN = ("som", "braitenberg")
"""Methods whose first evaluation episodes (seed0) are drawn side by side per arena."""
DRIVING_START = "<!-- driving: generated by scripts/reproduce_khepera.py from khepera_driving_raw.json; do not edit -->"
DRIVING_END = "<!-- /driving -->"


def _median(xs: list[float]) -> float:
    return float(np.median(np.asarray(xs, dtype=np.float64)))


class _ActionLog:
    """A learner wrapper for ``greedy_episodes``: acts like ``learner`` and keeps every step's actions."""

    def __init__(self, learner) -> None:
        self.learner = learner
        self.actions: list[torch.Tensor] = []  # T x [A, E]

    def act(self, env, state, obs: torch.Tensor, step: int, greedy: bool = False) -> torch.Tensor:
        actions = self.learner.act(env, state, obs, step, greedy)  # [A, E]
        self.actions.append(actions.clone())
        return actions


def _turn_figures(actions: list[torch.Tensor], length: torch.Tensor) -> tuple[list[float], list[float]]:
    """Per agent: the share of turn pairs (two turns in a row) whose second undoes the first (left-right or
    right-left: rocking), and the share of steps driven forward; over the steps before each episode's end."""
    act = torch.stack(actions, 2)  # [A, E, T]
    live = torch.arange(act.shape[2]).view(1, 1, -1) < length.view(*length.shape, 1)  # [A, E, T]
    turn = (act < 2) & live  # [A, E, T]
    pair = turn[..., 1:] & turn[..., :-1]  # [A, E, T-1]
    flip = pair & (act[..., 1:] != act[..., :-1])  # [A, E, T-1]
    rev = (flip.sum((1, 2)).double() / pair.sum((1, 2)).clamp(min=1).double()).tolist()  # [A]
    fwd = (((act == 2) & live).sum((1, 2)).double() / live.sum((1, 2)).clamp(min=1).double()).tolist()  # [A]
    return rev, fwd


def _eval_arena(pop, cfg, arena: str, episodes: int) -> dict:
    """Greedy episodes of every agent in ``arena`` on fresh seeds (seed + EVAL_SEED_OFFSET): per-agent means."""
    c = load_config(
        cfg["path"], [*cfg["overrides"], f"env.khepera.arena={arena}", f"env.num_envs={episodes}"]
    )  # the same settings, another arena, one env per episode
    seeds = pop.seeds + EVAL_SEED_OFFSET  # [A]
    env = build_env(c, pop.num_agents, seeds, pop.seeds.device)
    log = _ActionLog(pop.learner)
    ev = greedy_episodes(log, env, seeds)
    rev, fwd = _turn_figures(log.actions, torch.as_tensor(ev.length))
    out = {
        "collisions": ev.collisions.mean(1).tolist(),  # [A]
        "distance": ev.distance.mean(1).tolist(),  # [A]
        "displacement": ev.displacement().mean(1).tolist(),  # [A]
        "reversals": rev,  # [A]
        "forward_share": fwd,  # [A]
    }
    n = min(3, episodes)
    out["drawn"] = {
        "poses": [ev.poses[0, e, : int(ev.length[0, e]) + 1].round(5).tolist() for e in range(n)],
        "collided": [ev.collided[0, e, : int(ev.length[0, e]) + 1].tolist() for e in range(n)],
    }
    return out


def _train_method(name: str, args: argparse.Namespace, runs: Path, arenas: list[str]) -> dict:
    path, extra, label = DRIVING_METHODS[name]
    overrides = [*extra, f"seed={args.seed0}", f"agents={args.seeds}", f"episodes={args.episodes}"]
    quiet = ["logging.tensorboard=false", "logging.eval_episodes=0"]
    cfg = load_config(path, [*overrides, *quiet])
    t0 = time.perf_counter()
    pop = build_population(solo_configs(cfg))
    res = run_training(cfg, runs / name, progress=False, pop=pop)
    train_s = time.perf_counter() - t0
    rows = res.rows
    per_agent = {k: [r for r in rows if r.agent == k] for k in range(args.seeds)}
    out = {
        "label": label,
        "config": f"configs/{path}",
        "overrides": overrides,
        "train_seconds": train_s,
        "seeds": [a["seed"] for a in res.summary["agents"]],
        "failed": [bool(a["failed"]) for a in res.summary["agents"]],
        "train_first10": [_mean([r.collisions for r in per_agent[k][:10]]) for k in range(args.seeds)],
        "train_last10": [_mean([r.collisions for r in per_agent[k][-10:]]) for k in range(args.seeds)],
        "train_dist10": [_mean([r.distance for r in per_agent[k][-10:]]) for k in range(args.seeds)],
        "eval": {},
    }
    for arena in arenas:
        t1 = time.perf_counter()
        out["eval"][arena] = _eval_arena(
            pop, {"path": path, "overrides": [*overrides, *quiet]}, arena, args.eval_episodes
        )
        out["eval"][arena]["seconds"] = time.perf_counter() - t1
        e = out["eval"][arena]
        print(
            f"{name:>18} {arena:>9}: collisions {_median(e['collisions']):.2f}, distance "
            f"{_median(e['distance']):.3f} m, displacement {_median(e['displacement']):.3f} m (medians)",
            flush=True,
        )
    return out


def _draw(raw: dict, out: Path) -> list[str]:
    """One PNG per arena: the drawn episodes of each of ``DRAWN`` side by side; returns the file names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from somtd.envs.khepera.arena import load_arena
    from somtd.viz.khepera import _draw_arena

    methods = raw["methods"]
    names = []
    for arena_name in raw["meta"]["arenas"]:
        drawn = [m for m in DRAWN if m in methods and arena_name in methods[m]["eval"]]
        if not drawn:
            continue
        fig, axes = plt.subplots(1, len(drawn), figsize=(4.6 * len(drawn), 4.1), squeeze=False)
        for ax, m in zip(axes[0], drawn, strict=True):
            d = methods[m]["eval"][arena_name]["drawn"]
            arena = load_arena(arena_name)
            eps = range(len(d["poses"]))
            if arena.tiles:  # random: the desk of the first episode only
                p0 = np.asarray(d["poses"][0])  # [T, 3]
                arena, (x0, y0) = arena.tile_arena(arena.tile_of(p0[0, 0], p0[0, 1]))
                eps = range(1)
            else:
                x0 = y0 = 0.0
            _draw_arena(ax, arena)
            n_col = 0
            for e, colour in zip(eps, ("#1f77b4", "#2ca02c", "#9467bd"), strict=False):
                p = np.asarray(d["poses"][e]) - np.array([x0, y0, 0.0])  # [T, 3]
                c = np.asarray(d["collided"][e], dtype=bool)  # [T]
                n_col += int(c.sum())
                ax.plot(p[:, 0], p[:, 1], color=colour, lw=1.3, zorder=3)
                ax.plot(p[0, 0], p[0, 1], "o", mfc="none", mec=colour, ms=6, zorder=4)
                ax.plot(p[-1, 0], p[-1, 1], "o", color=colour, ms=5, zorder=4)
                if c.any():
                    ax.plot(p[c, 0], p[c, 1], "x", color="#d62728", ms=6, mew=1.5, zorder=5)
            label = "\n".join(textwrap.wrap(methods[m]["label"], 64))  # long labels: two lines, not clipped
            ax.set_title(
                f"{label}\n{arena.name}, seed {raw['meta']['seed0']}: {len(eps)} greedy episodes, {n_col} collisions",
                fontsize=8,
            )
        fig.tight_layout()
        fname = f"khepera_driving_{arena_name}.png"
        fig.savefig(out / fname, dpi=90)
        plt.close(fig)
        names.append(fname)
    return names


def _verdict(ok: bool) -> str:
    return "reached" if ok else "not reached"


def driving_section(raw: dict) -> str:
    """The generated driving section of ``khepera.md`` (markers included) from ``khepera_driving_raw.json``."""
    meta, methods = raw["meta"], raw["methods"]
    arenas = meta["arenas"]
    s0, s1 = meta["seed0"], meta["seed0"] + meta["seeds"] - 1
    fwd = meta["free_space_distance"]

    def med(m: str, arena: str, key: str) -> float:
        return _median(methods[m]["eval"][arena][key])

    def cell(m: str, arena: str) -> str:
        return f"{med(m, arena, 'collisions'):.2f} / {med(m, arena, 'distance'):.3f} m"

    def hit(m: str, arena: str) -> str:
        """How many seeds collide at all (a mean above 0 per episode), of all seeds."""
        col = methods[m]["eval"][arena]["collisions"]  # [A]
        return f"{sum(c > 0 for c in col)}/{len(col)} seeds collide"

    def gcell(m: str, arena: str) -> str:
        return f"{cell(m, arena)}; {hit(m, arena)}"

    lines = [
        DRIVING_START,
        "",
        "## The driving robot (issue 16)",
        "",
        f"Every figure in this section comes from [`khepera_driving_raw.json`](khepera_driving_raw.json), written "
        f"by `{meta['command']}` ({meta['date']}, {meta['seconds']:.0f} s"
        f"{', summed over partial runs that ran side by side' if 'wall_note' in meta else ''}); this section "
        "and the pictures are "
        f"generated from it. {meta['seeds']} seeds ({s0}-{s1}; every setting was tuned on seeds below 1000), "
        f"each method trained {meta['episodes']} episodes of 50 steps in `office`, then {meta['eval_episodes']} "
        f"greedy episodes per seed and arena on fresh env seeds (seed + {EVAL_SEED_OFFSET}). Office and cluttered "
        "were used for tuning; **corridor and random never were** (random: a new arena kind, "
        "`env.khepera.arena: random`, 16 desks of 60 x 60 cm with 6 random blocks each, one drawn per episode). "
        "Figures are medians over seeds of each seed's mean per episode; *seeds collide* counts the seeds whose "
        "mean is above 0 (a seed that bumps in any of its greedy episodes)."
        + (
            " The committed file was made by partial runs (`--methods` subsets) side by side, combined with "
            "`--merge-from`; `python scripts/reproduce_khepera.py` alone runs every method in one process."
            if "wall_note" in meta
            else ""
        ),
        "",
        "| claim (issue 16) | target | ours | verdict |",
        "| --- | --- | --- | --- |",
    ]
    som, br = "som", "braitenberg"
    if som in methods and br in methods:
        for arena in arenas:
            if arena not in methods[som]["eval"] or arena not in methods[br]["eval"]:
                continue
            c_ok = med(som, arena, "collisions") <= med(br, arena, "collisions")
            d_ok = med(som, arena, "distance") >= med(br, arena, "distance")
            kind = "tuning arena" if arena in TUNING_ARENAS else "never used for tuning"
            lines.append(
                f"| {arena} ({kind}): the driving SOM collides at most as often as the Braitenberg avoider and "
                f"drives at least as far | collisions <= and distance >= Braitenberg's ({gcell(br, arena)}) "
                f"| {gcell(som, arena)} | {_verdict(c_ok and d_ok)} |"
            )
        abl = "som_gamma0"
        for arena in arenas if abl in methods else []:
            if arena not in methods[abl]["eval"] or "reversals" not in methods[som]["eval"].get(arena, {}):
                continue
            worse = [
                w
                for w, bad in (
                    ("drives less far", med(abl, arena, "distance") < med(som, arena, "distance")),
                    ("collides more", med(abl, arena, "collisions") > med(som, arena, "collisions")),
                    ("rocks more", med(abl, arena, "reversals") > med(som, arena, "reversals")),
                )
                if bad
            ]
            lines.append(
                f"| {arena}: the learned V matters (the ablation, the same config at gamma 0, drives less far, "
                f"collides more or rocks more) | ablation worse than the driving SOM ({cell(abl, arena)}, "
                f"reversals {med(abl, arena, 'reversals'):.2f}) | {cell(som, arena)}, reversals "
                f"{med(som, arena, 'reversals'):.2f} | {_verdict(bool(worse))}"
                f"{' (it ' + ', '.join(worse) + ')' if worse else ''} |"
            )
        for mv in ("som_contact",):
            if mv not in methods:
                continue
            for arena in arenas:
                if arena not in methods[mv]["eval"] or arena not in methods[br]["eval"]:
                    continue
                c_ok = med(mv, arena, "collisions") <= med(br, arena, "collisions")
                d_ok = med(mv, arena, "distance") >= med(br, arena, "distance")
                lines.append(
                    f"| {arena}: {methods[mv]['label']}, against the Braitenberg avoider "
                    f"| collisions <= and distance >= Braitenberg's ({cell(br, arena)}) | {cell(mv, arena)} "
                    f"| {_verdict(c_ok and d_ok)} |"
                )
        a = "office"
        if a in methods[som]["eval"]:
            d, c = med(som, a, "distance"), med(som, a, "collisions")
            lines.append(
                f"| stretch: distance >= 80% of always-forward in free space ({0.8 * fwd:.2f} m), under 0.1 "
                f"collisions per episode (office) | {0.8 * fwd:.2f} m, < 0.1 | {c:.2f} / {d:.3f} m "
                f"| {_verdict(d >= 0.8 * fwd and c < 0.1)} |"
            )
    for mn, base in (("som_noise", som),):
        if mn not in methods or "braitenberg_noise" not in methods:
            continue
        n = meta["noise_std"]
        for arena in arenas:
            if arena not in methods[mn]["eval"]:
                continue
            c_ok = med(mn, arena, "collisions") <= med("braitenberg_noise", arena, "collisions")
            d_ok = med(mn, arena, "distance") >= med("braitenberg_noise", arena, "distance")
            keys = ("collisions", "distance", "displacement")
            same = base in methods and all(
                methods[mn]["eval"][arena][k] == methods[base]["eval"].get(arena, {}).get(k) for k in keys
            )
            note = " (trivially: the look-ahead predicts from the exact pose, the noise reaches no decision)"
            lines.append(
                f"| sensor noise std {n:g}/1023, {arena}: the same ordering, {methods[mn]['label']} "
                f"| collisions <= and distance >= Braitenberg's ({gcell('braitenberg_noise', arena)}) "
                f"| {gcell(mn, arena)} | {_verdict(c_ok and d_ok)}{note if same else ''} |"
            )
    if "khepera_fig6" in methods and "khepera_paper" in methods:
        f6, pp = methods["khepera_fig6"], methods["khepera_paper"]
        lines.append(
            f"| figure 6 needs the look-ahead over V only: khepera_fig6 has a learning curve, khepera_paper "
            f"almost none | training collisions fall (first 10 -> last 10 episodes) "
            f"| fig6 {_mean(f6['train_first10']):.2f} -> {_mean(f6['train_last10']):.2f}; paper "
            f"{_mean(pp['train_first10']):.2f} -> {_mean(pp['train_last10']):.2f} (means over seeds) "
            f"| {_verdict(_mean(f6['train_first10']) > 2 * _mean(pp['train_first10']))} |"
        )
    lines += [
        "",
        "Collisions per episode / metres driven per episode (medians over seeds), and the displacement (metres "
        "from start to end of an episode: a robot that circles drives far and gets nowhere):",
        "",
        "| method | " + " | ".join(f"{a}: collisions / distance / displacement" for a in arenas) + " | failed |",
        "| --- | " + " | ".join("---" for _ in arenas) + " | --- |",
    ]
    for m, r in methods.items():
        cells = []
        for a in arenas:
            if a in r["eval"]:
                cells.append(f"{cell(m, a)} / {med(m, a, 'displacement'):.3f} m")
            else:
                cells.append("-")
        lines.append(f"| {r['label']} | " + " | ".join(cells) + f" | {sum(r['failed'])}/{len(r['failed'])} |")
    turned = [m for m, r in methods.items() if all("reversals" in r["eval"].get(a, {}) for a in arenas)]
    if turned:
        lines += [
            "",
            "Turn reversals (of two turns in a row, the share where the second undoes the first: the robot rocks on "
            "the spot) / share of steps driven forward, medians over seeds of the greedy episodes above:",
            "",
            "| method | " + " | ".join(arenas) + " |",
            "| --- | " + " | ".join("---" for _ in arenas) + " |",
        ]
        for m in turned:
            cells = [f"{med(m, a, 'reversals'):.2f} / {med(m, a, 'forward_share'):.2f}" for a in arenas]
            lines.append(f"| {methods[m]['label']} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Training (office, all seeds): collisions per episode, mean over seeds of the first and last 10 of "
        f"{meta['episodes']} episodes, and metres per episode over the last 10 (epsilon-greedy):",
        "",
        "| method | first 10 | last 10 | metres, last 10 | training time |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in methods.values():
        lines.append(
            f"| {r['label']} | {_mean(r['train_first10']):.2f} | {_mean(r['train_last10']):.2f} "
            f"| {_mean(r['train_dist10']):.3f} | {r['train_seconds']:.0f} s |"
        )
    lines.append("")
    for fname in meta.get("pictures", []):
        lines += [f"![{fname}]({fname})", ""]
    lines.append(DRIVING_END)
    return "\n".join(lines)


def _insert_section(doc: Path, section: str) -> None:
    """Replace the driving section of ``doc`` (or insert it after the title line)."""
    text = doc.read_text() if doc.is_file() else "# Khepera results\n"
    if DRIVING_START in text:
        a, b = text.index(DRIVING_START), text.index(DRIVING_END) + len(DRIVING_END)
        text = text[:a] + section + text[b:]
    elif "\n## Figure 6" in text:  # before the figure-6 part
        a = text.index("\n## Figure 6") + 1
        text = text[:a] + section + "\n\n" + text[a:]
    else:
        first, _, rest = text.partition("\n")
        text = f"{first}\n\n{section}\n{rest}"
    doc.write_text(text)


def _put_section(doc: Path, section: str, start: str, end: str, after: str) -> None:
    """Replace the section between markers ``start`` .. ``end`` of ``doc``, or insert it after marker ``after``."""
    text = doc.read_text() if doc.is_file() else "# Khepera results\n"
    if start in text:
        a, b = text.index(start), text.index(end) + len(end)
        text = text[:a] + section + text[b:]
    else:
        b = text.index(after) + len(after)
        text = text[:b] + "\n\n" + section + text[b:]
    doc.write_text(text)


def driving(args: argparse.Namespace, argv: list[str]) -> int:
    """``--part driving``: train every method in office, evaluate it greedily in every arena, write the doc."""
    out, runs = Path(args.out), Path(args.runs)
    raw_path = out / "khepera_driving_raw.json"
    if args.doc_only:
        raw = json.loads(raw_path.read_text())
    elif args.merge_from:  # partial runs (--methods subsets run side by side) -> one raw JSON
        parts = [json.loads((Path(d) / "khepera_driving_raw.json").read_text()) for d in args.merge_from.split(",")]
        meta = dict(parts[0]["meta"])
        meta["command"] = " && ".join(
            [*(q["meta"]["command"] for q in parts), f"python scripts/{Path(__file__).name} {' '.join(argv)}"]
        )
        meta["seconds"] = sum(q["meta"]["seconds"] for q in parts)
        meta["wall_note"] = "the partial runs ran side by side; seconds is the sum of their wall times"
        for q in parts[1:]:
            for key in ("seed0", "seeds", "episodes", "eval_episodes", "arenas", "noise_std"):
                if q["meta"][key] != meta[key]:
                    print(f"error: --merge-from: {key} differs between the partial runs")
                    return 2
        methods = {}
        for q in parts:
            methods.update(q["methods"])
        raw = {"meta": meta, "methods": {m: methods[m] for m in DRIVING_METHODS if m in methods}}
        out.mkdir(parents=True, exist_ok=True)
        raw["meta"]["pictures"] = _draw(raw, out)
        raw_path.write_text(json.dumps(raw, indent=1))
    else:
        out.mkdir(parents=True, exist_ok=True)
        runs.mkdir(parents=True, exist_ok=True)
        t_all = time.perf_counter()
        arenas = [a for a in args.arenas.split(",") if a]
        names = [m for m in (args.methods or ",".join(DRIVING_METHODS)).split(",") if m]
        unknown = sorted(set(names) - set(DRIVING_METHODS))
        if unknown:
            print(f"error: --methods: unknown {', '.join(unknown)} (known: {', '.join(DRIVING_METHODS)})")
            return 2
        old = json.loads(raw_path.read_text()) if args.merge and raw_path.is_file() else None
        meta = make_meta(
            "reproduce_khepera.py",
            "khepera_driving_raw.json",
            argv,
            args.seed0,
            args.seeds,
            episodes=args.episodes,
            eval_episodes=args.eval_episodes,
            arenas=arenas,
            noise_std=NOISE_STD,
        )
        k = load_config("khepera.yaml").env
        meta["free_space_distance"] = k.khepera.forward_speed * k.khepera.step_duration * k.max_steps
        methods = dict(old["methods"]) if old else {}
        for name in names:
            methods[name] = _train_method(name, args, runs, arenas)
        meta["seconds"] = time.perf_counter() - t_all + (old["meta"]["seconds"] if old else 0.0)
        if old:
            meta["command"] = old["meta"]["command"] + " && " + meta["command"]
            if "wall_note" in old["meta"]:  # the kept methods' seconds were summed over side-by-side runs
                meta["wall_note"] = old["meta"]["wall_note"]
        order = [m for m in DRIVING_METHODS if m in methods]
        raw = {"meta": meta, "methods": {m: methods[m] for m in order}}
        raw["meta"]["pictures"] = _draw(raw, out)
        raw_path.write_text(json.dumps(raw, indent=1))
    _insert_section(out / "khepera.md", driving_section(raw))
    print(driving_section(raw))
    return 0


THRESHOLDS = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
"""``--part threshold``: the Braitenberg thresholds tried on the tuning arenas."""
THRESHOLD_START = "<!-- threshold: generated by scripts/reproduce_khepera.py from khepera_threshold_raw.json -->"
THRESHOLD_END = "<!-- /threshold -->"


def threshold_section(raw: dict) -> str:
    """The generated table of the Braitenberg threshold tuning (markers included)."""
    meta = raw["meta"]
    arenas = meta["arenas"]
    lines = [
        THRESHOLD_START,
        "",
        f"**The Braitenberg threshold** (`agent.braitenberg.threshold`) was tuned on the tuning arenas with seeds "
        f"{meta['seed0']}-{meta['seed0'] + meta['seeds'] - 1} (below 1000), {meta['eval_episodes']} greedy episodes "
        f"per seed, from [`khepera_threshold_raw.json`](khepera_threshold_raw.json) (`{meta['command']}`): the "
        "most distance at the fewest collisions (medians over seeds, collisions / metres per episode).",
        "",
        "| threshold | " + " | ".join(arenas) + " |",
        "| --- | " + " | ".join("---" for _ in arenas) + " |",
    ]
    for row in raw["rows"]:
        cells = [f"{_median(row[a]['collisions']):.2f} / {_median(row[a]['distance']):.3f} m" for a in arenas]
        lines.append(f"| {row['threshold']:g} | " + " | ".join(cells) + " |")
    lines += ["", THRESHOLD_END]
    return "\n".join(lines)


def threshold(args: argparse.Namespace, argv: list[str]) -> int:
    """``--part threshold``: Braitenberg thresholds on the tuning arenas, seeds below 1000 (no training)."""
    out = Path(args.out)
    seed0 = args.seed0 if args.seed0 < 1000 else 0
    seeds = min(args.seeds, 1000 - seed0)
    t0 = time.perf_counter()
    meta = make_meta(
        "reproduce_khepera.py", "khepera_threshold_raw.json", argv, seed0, seeds, eval_episodes=args.eval_episodes
    )
    meta["arenas"] = list(TUNING_ARENAS)
    rows = []
    for thr in THRESHOLDS:
        row = {"threshold": thr}
        for arena in TUNING_ARENAS:
            over = [
                "agent.learner=braitenberg",
                f"agent.braitenberg.threshold={thr}",
                f"seed={seed0}",
                f"agents={seeds}",
                f"env.khepera.arena={arena}",
                f"env.num_envs={args.eval_episodes}",
            ]
            cfg = load_config("khepera.yaml", over)
            pop = build_population(solo_configs(cfg))
            ev = greedy_episodes(pop.learner, pop.env, pop.seeds)
            row[arena] = {"collisions": ev.collisions.mean(1).tolist(), "distance": ev.distance.mean(1).tolist()}
        rows.append(row)
        print(f"threshold {thr:g}: " + ", ".join(f"{a} {_median(row[a]['distance']):.3f} m" for a in TUNING_ARENAS))
    meta["seconds"] = time.perf_counter() - t0
    raw = {"meta": meta, "rows": rows}
    (out / "khepera_threshold_raw.json").write_text(json.dumps(raw, indent=1))
    section = threshold_section(raw)
    _put_section(out / "khepera.md", section, THRESHOLD_START, THRESHOLD_END, after=DRIVING_END)
    print(section)
    return 0


def figure6(args: argparse.Namespace, argv: list[str]) -> int:
    """``--part figure6``: the learning curves of figure 6 (``khepera_fig6.yaml`` and its variants)."""
    out, runs = Path(args.out), Path(args.runs)
    out.mkdir(parents=True, exist_ok=True)
    if runs.exists():
        shutil.rmtree(runs)
    runs.mkdir(parents=True)
    t_all = time.perf_counter()
    meta = make_meta("reproduce_khepera.py", "khepera_raw.json", argv, args.seed0, args.seeds, episodes=args.episodes)
    methods = [m for m in (args.methods or ",".join(METHODS)).split(",") if m]
    results = {}
    for name in methods:
        overrides = [*METHODS[name], f"seed={args.seed0}", f"agents={args.seeds}", f"episodes={args.episodes}"]
        cfg = load_config("khepera_fig6.yaml", overrides)
        t0 = time.perf_counter()
        pop = build_population(solo_configs(cfg))
        res = run_training(cfg, runs / name, progress=False, pop=pop)
        secs = time.perf_counter() - t0
        rows = res.rows
        per_agent = {k: [r for r in rows if r.agent == k] for k in range(args.seeds)}
        results[name] = {
            "label": LABELS[name],
            "overrides": overrides,
            "seconds": secs,
            "steps": args.seeds * args.episodes * cfg.env.max_steps,
            "seeds": [a["seed"] for a in res.summary["agents"]],
            "first10": [_mean([r.collisions for r in per_agent[k][:10]]) for k in range(args.seeds)],
            "last10": [_mean([r.collisions for r in per_agent[k][-10:]]) for k in range(args.seeds)],
            "dist10": [_mean([r.distance for r in per_agent[k][-10:]]) for k in range(args.seeds)],
            "failed": [bool(a["failed"]) for a in res.summary["agents"]],
            "params": pop.value.num_parameters() if pop.value is not None else 0,
        }
        if name == "som":
            img = khepera_prototypes_image(
                pop.value.w[0].cpu().numpy(),
                pop.value.v[0].cpu().numpy(),
                pop.value.rows,
                pop.value.cols,
                title=f"30x30 map of seed {args.seed0} after training: prototypes coloured by learned value",
            )
            save_png(img, out / "khepera_prototypes.png", max_bytes=None)
        r = results[name]
        print(
            f"{name:>19}: {secs:6.1f}s, collisions first10 {_mean(r['first10']):.2f} last10 "
            f"{_mean(r['last10']):.2f}, distance last10 {_mean(r['dist10']):.3f} m, {sum(r['failed'])} failed",
            flush=True,
        )

    variants = ("som", "som_online_pretrain", "som_model_reward", "som_forward")
    for fname, metric, names in (
        ("khepera.png", "collisions", [m for m in ("som", "table", "random") if m in results]),
        ("khepera_variants.png", "collisions", [m for m in variants if m in results]),
    ):
        if names:
            fig = plot_runs(
                [runs / n for n in names],
                metric=metric,
                labels=[LABELS[n] for n in names],
                smooth_window=5,
                title=f"Khepera, office arena: collisions per episode (mean of last 5, IQR band, seeds "
                f"{args.seed0}-{args.seed0 + args.seeds - 1})",
            )
            save_png(fig, out / fname, max_bytes=None)

    meta["seconds"] = time.perf_counter() - t_all
    raw = {"meta": meta, "methods": results}
    (out / "khepera_raw.json").write_text(json.dumps(raw, indent=1))
    text = khepera_table(raw)
    (out / "khepera_table.md").write_text(text)
    print(text)
    return 0


def diagnosis(args: argparse.Namespace, argv: list[str]) -> int:
    """``--part diagnosis``: the look-ahead terms of V-using robots (``khepera_diagnosis.py``), seeds < 1000."""
    out = Path(args.out)
    seed0 = args.seed0 if args.seed0 < 1000 else 0
    seeds = min(args.seeds, 1000 - seed0)
    names = [m for m in (args.methods or ",".join(khepera_diagnosis.SETTINGS)).split(",") if m]
    unknown = sorted(set(names) - set(khepera_diagnosis.SETTINGS))
    if unknown:
        print(f"error: --methods: unknown {', '.join(unknown)} (known: {', '.join(khepera_diagnosis.SETTINGS)})")
        return 2
    t0 = time.perf_counter()
    meta = make_meta(
        "reproduce_khepera.py",
        "khepera_diagnosis_raw.json",
        argv,
        seed0,
        seeds,
        episodes=args.episodes,
        eval_episodes=args.eval_episodes,
    )
    settings = {}
    for name in names:
        settings[name] = khepera_diagnosis.run_setting(name, seed0, seeds, args.episodes, args.eval_episodes)
        print(f"{name}: {settings[name]['seconds']:.0f} s", flush=True)
    meta["seconds"] = time.perf_counter() - t0
    raw = {"meta": meta, "settings": settings}
    (out / "khepera_diagnosis_raw.json").write_text(json.dumps(raw, indent=1))
    section = khepera_diagnosis.diagnosis_section(raw)
    start, end = khepera_diagnosis.DIAGNOSIS_START, khepera_diagnosis.DIAGNOSIS_END
    _put_section(out / "khepera.md", section, start, end, after=THRESHOLD_END)
    print(section)
    return 0


def reversal(args: argparse.Namespace, argv: list[str]) -> int:
    """``--part reversal``: the turn-reversal cost x gamma on khepera.yaml (``khepera_reversal.py``), seeds < 1000."""
    out = Path(args.out)
    seed0 = args.seed0 if args.seed0 < 1000 else 0
    seeds = min(args.seeds, 1000 - seed0)
    t0 = time.perf_counter()
    meta = make_meta(
        "reproduce_khepera.py",
        "khepera_reversal_raw.json",
        argv,
        seed0,
        seeds,
        episodes=args.episodes,
        eval_episodes=args.eval_episodes,
    )
    costs = []
    for cost in khepera_reversal.COSTS:
        costs.append(khepera_reversal.run_cost(cost, seed0, seeds, args.episodes, args.eval_episodes))
        print(f"cost {cost:g}: {costs[-1]['seconds']:.0f} s", flush=True)
    meta["seconds"] = time.perf_counter() - t0
    raw = {"meta": meta, "costs": costs}
    (out / "khepera_reversal_raw.json").write_text(json.dumps(raw, indent=1))
    section = khepera_reversal.reversal_section(raw)
    start, end = khepera_reversal.REVERSAL_START, khepera_reversal.REVERSAL_END
    _put_section(out / "khepera.md", section, start, end, after=khepera_diagnosis.DIAGNOSIS_END)
    print(section)
    return 0


def contact(args: argparse.Namespace, argv: list[str]) -> int:
    """``--part contact``: contact penalty x sensor noise on khepera.yaml (``khepera_reversal.py``), seeds < 1000."""
    out = Path(args.out)
    seed0 = args.seed0 if args.seed0 < 1000 else 0
    seeds = min(args.seeds, 1000 - seed0)
    t0 = time.perf_counter()
    meta = make_meta(
        "reproduce_khepera.py",
        "khepera_contact_tuning_raw.json",
        argv,
        seed0,
        seeds,
        episodes=args.episodes,
        eval_episodes=args.eval_episodes,
    )
    settings = []
    for noise in khepera_reversal.CONTACT_NOISE:
        for reward in khepera_reversal.CONTACT_REWARDS:
            s = khepera_reversal.run_contact(reward, noise, seed0, seeds, args.episodes, args.eval_episodes)
            settings.append(s)
            figs = ", ".join(
                f"{a} {np.mean(e['collisions']):.2f} coll ({sum(c > 0 for c in e['collisions'])} seeds), "
                f"{np.mean(e['distance']):.3f} m"
                for a, e in s["eval"].items()
            )
            print(f"reward {reward:g} noise {noise:g}: {figs} ({s['seconds']:.0f} s)", flush=True)
    meta["seconds"] = time.perf_counter() - t0
    raw = {"meta": meta, "settings": settings}
    (out / "khepera_contact_tuning_raw.json").write_text(json.dumps(raw, indent=1))
    section = khepera_reversal.contact_section(raw)
    _put_section(
        out / "khepera.md",
        section,
        khepera_reversal.CONTACT_START,
        khepera_reversal.CONTACT_END,
        after=khepera_reversal.REVERSAL_END,
    )
    print(section)
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--part", choices=("driving", "figure6", "threshold", "diagnosis", "reversal", "contact"), default="driving"
    )
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--seed0", type=int, default=1000, help="first seed (held out: tuning used seeds < 1000)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--eval-episodes", type=int, default=20, help="driving: greedy episodes per agent and arena")
    p.add_argument("--arenas", default=",".join(DRIVING_ARENAS), help="driving: evaluation arenas")
    p.add_argument("--out", default=str(ROOT / "docs" / "results"))
    p.add_argument("--runs", default=str(ROOT / "runs" / "reproduce_khepera"))
    p.add_argument("--methods", default="", help="comma-separated subset (default all of the part)")
    p.add_argument("--merge", action="store_true", help="driving: keep the other methods of the existing raw JSON")
    p.add_argument(
        "--merge-from", default="", help="driving: comma-separated --out dirs of partial runs to combine (no training)"
    )
    p.add_argument("--doc-only", action="store_true", help="driving: regenerate the doc section from the raw JSON")
    argv = sys.argv[1:] if argv is None else argv
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    if args.part == "figure6":
        return figure6(args, argv)
    if args.part == "threshold":
        return threshold(args, argv)
    if args.part == "diagnosis":
        return diagnosis(args, argv)
    if args.part == "reversal":
        return reversal(args, argv)
    if args.part == "contact":
        return contact(args, argv)
    return driving(args, argv)


if __name__ == "__main__":
    sys.exit(main())
