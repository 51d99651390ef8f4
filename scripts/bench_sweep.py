"""Benchmark of somtd-sweep: a 64-member gridworld sweep as one population vs the same members one by one.

Both sides run the same code (``somtd.sweep.members.run_members``): the batched side gets all members at once (one
population, since only per-agent keys are swept), the sequential side one member at a time, same process.
The episodes of every member are checked to be identical on both sides. Then the Optuna overhead per trial:
``ask`` + ``tell`` with TPE, in memory and on a journal file, raw and through the sweep's ``ask_batch`` (which
also counts the study's live trials before and after asking).

    .venv/bin/python scripts/bench_sweep.py            # tiny5, 64 members x 30 episodes (about a minute)
    .venv/bin/python scripts/bench_sweep.py --quick    # smoke run: 16 members x 5 episodes

Raw output: full runs write docs/benchmarks/bench_sweep.json (every printed line, the figures, machine info, load
average); ``--json PATH`` elsewhere; quick runs write nothing unless given ``--json``.
"""

from __future__ import annotations

import argparse
import itertools
import platform
import random
import sys
import tempfile
import time
import warnings
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import _bench_util as bu  # noqa: E402

from somtd.sweep.members import OBJECTIVES, make_members, run_members  # noqa: E402
from somtd.sweep.space import SearchDim  # noqa: E402
from somtd.sweep.study import ask_batch, distribution  # noqa: E402

BASE = {
    "seed": 0,
    "episodes": 30,
    "env": {"name": "gridworld", "map": "tiny5", "max_steps": 200},
    "agent": {"epsilon": 0.05, "som": {"rows": 4, "cols": 4}},
    "pretrain": {"epochs": 20},
    "online": {"sigma": 0.5, "eta": 0.0, "eta2": 0.5, "refine": False},
    "logging": {"checkpoint_every": 0, "tensorboard": False},
}


def bench_population(args: argparse.Namespace) -> dict:
    base = {**BASE, "episodes": args.episodes, "env": {**BASE["env"], "map": args.map}}
    # 4 x 4 configurations x 4 seeds = 64 members (quick: 2 x 2 x 4 = 16)
    n = 2 if args.quick else 4
    sigmas = [0.25, 0.5, 1.0, 2.0][:n]
    eta2s = [0.2, 0.4, 0.6, 0.8][:n]
    configs = [{"online.sigma": s, "online.eta2": e} for s, e in itertools.product(sigmas, eta2s)]
    members = make_members(configs, base, seeds=4)
    obj = OBJECTIVES["episodes_to_optimal"]
    steps = sum(1 for _ in members)
    print(
        f"sweep: {len(configs)} configurations x 4 seeds = {steps} members, map {args.map}, "
        f"{args.episodes} episodes each, SOM 4x4, torch threads {torch.get_num_threads()}"
    )

    run_members(members[:2], obj)  # warm-up (imports, allocator)
    t = time.perf_counter()
    batched = run_members(members, obj)
    t_pop = time.perf_counter() - t
    t = time.perf_counter()
    sequential = [run_members([m], obj)[0] for m in members]
    t_seq = time.perf_counter() - t
    same = all(a.rows == b.rows for a, b in zip(batched, sequential, strict=True))
    eps = sum(len(r.rows) for r in batched)
    print(f"  one population of {len(members):3d}: {t_pop:8.2f} s   ({eps / t_pop:8.0f} episodes/s)")
    print(f"  one after another      : {t_seq:8.2f} s   ({eps / t_seq:8.0f} episodes/s)")
    print(f"  speed-up               : {t_seq / t_pop:8.1f}x   (target >= 20x)   same episodes: {same}")
    if not same:
        raise SystemExit("bench_sweep: the batched and sequential episodes differ")
    return {
        "members": len(members),
        "episodes": eps,
        "population_s": t_pop,
        "sequential_s": t_seq,
        "speedup": t_seq / t_pop,
        "same_episodes": same,
    }


def _tell_loop(study, dims, trials: int, via_sweep: bool) -> float:
    rnd = random.Random(0)
    dists = {d.key: distribution(d) for d in dims}
    t = time.perf_counter()
    for _ in range(trials):
        if via_sweep:
            (tr,) = ask_batch(study, dims, 1, 10**9)
        else:
            tr = study.ask(dists)
        study.tell(tr, rnd.random())
    return (time.perf_counter() - t) / trials


def bench_optuna(args: argparse.Namespace) -> dict:
    import optuna
    from optuna.storages.journal import JournalFileBackend, JournalStorage

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.simplefilter("ignore")
    dims = [SearchDim("online.sigma", "float", 0.1, 3.0, True), SearchDim("agent.som.rows", "int", 2, 12)]
    trials = 30 if args.quick else 200
    print(f"optuna {optuna.__version__}: ask + tell per trial (TPE, 2 parameters, {trials} trials)")
    out = {"optuna": optuna.__version__, "trials": trials}
    with tempfile.TemporaryDirectory() as tmp:
        for label, make in (
            ("in memory", lambda i: optuna.storages.InMemoryStorage()),
            ("journal file", lambda i: JournalStorage(JournalFileBackend(str(Path(tmp) / f"j{i}.log")))),
        ):
            for i, via in enumerate((False, True)):
                study = optuna.create_study(storage=make(i), sampler=optuna.samplers.TPESampler(seed=0))
                per = _tell_loop(study, dims, trials, via)
                how = "somtd ask_batch + tell" if via else "raw ask + tell        "
                print(f"  {label:12s} {how}: {1000 * per:8.2f} ms/trial")
                out[f"{label}, {how.strip()} ms/trial"] = 1000 * per
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="small smoke run (CI)")
    p.add_argument("--map", default="tiny5", help="gridworld map (default tiny5)")
    p.add_argument("--episodes", type=int, default=None, help="episodes per member (default 30; quick 5)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    bu.add_json_arg(p, "bench_sweep")
    args = p.parse_args()
    rec = bu.Recorder("bench_sweep", args.json, args.quick)
    args.episodes = args.episodes or (5 if args.quick else 30)
    torch.set_num_threads(args.threads)
    print(
        f"somtd bench_sweep: python {platform.python_version()}, torch {torch.__version__}, "
        f"{platform.processor() or platform.machine()}, {time.strftime('%Y-%m-%d %H:%M')}"
    )
    rec.add("population", bench_population(args))
    rec.add("optuna", bench_optuna(args))
    rec.write()


if __name__ == "__main__":
    main()
