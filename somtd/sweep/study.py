"""Everything Optuna: storages, the study and its fingerprint, asking batches, heartbeats and telling results.

Optuna is an optional extra (``pip install 'somtd[sweep]'``), so it is imported inside the functions that use
it; nothing else in ``somtd.sweep`` imports it. Several workers may share one study through ``--storage`` (an
RDB URL, or ``journal:PATH`` on one machine): ``--trials`` is the study's total over all of them, and a trial
that died with its worker is failed on the next worker's heartbeat check.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib.util
import json
import os
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from somtd.config import config_from_dict, config_to_dict
from somtd.sweep.members import MemberResult, Objective
from somtd.sweep.report import ConfigStats
from somtd.sweep.space import SearchDim, SweepError

LIVE_STATES = ("COMPLETE", "RUNNING", "WAITING")
"""Trial states that count towards ``--trials``."""


def require_optuna() -> None:
    """Raise a one-line ``SweepError`` when Optuna cannot be imported."""
    try:
        import optuna  # noqa: F401
    except ImportError:
        raise SweepError("--search needs Optuna: pip install 'somtd[sweep]'") from None


def distribution(dim: SearchDim) -> Any:
    """The Optuna distribution of a search dimension."""
    from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

    if dim.kind == "int":
        return IntDistribution(int(dim.low), int(dim.high), log=dim.log)
    if dim.kind == "float":
        return FloatDistribution(float(dim.low), float(dim.high), log=dim.log)
    return CategoricalDistribution(list(dim.choices))


def safe_url(url: str | None) -> str | None:
    """The storage URL with any password masked, for meta.json and error messages."""
    if url is None or "://" not in url or "@" not in url:
        return url
    scheme, rest = url.split("://", 1)
    cred, _, host = rest.rpartition("@")
    user = cred.split(":", 1)[0]
    return f"{scheme}://{user}{':***' if ':' in cred else ''}@{host}"


def _importable(name: str) -> bool:
    return importlib.util.find_spec(name) is not None


def open_storage(url: str | None) -> Any:
    """None: in memory; ``journal:PATH``: a journal file (several processes, one machine); else an RDB URL.

    Raises:
        SweepError: a journal without a path, or a URL without a scheme.
    """
    import optuna

    if url is None:
        return optuna.storages.InMemoryStorage()
    if url.startswith("journal:"):
        from optuna.storages.journal import JournalFileBackend, JournalStorage

        path = url[len("journal:") :]
        if not path:
            raise SweepError("--storage journal:PATH: missing the journal file path")
        Path(path).expanduser().resolve().parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(JournalFileBackend(str(Path(path).expanduser())))
    if "://" not in url:
        raise SweepError(f"--storage {url}: expected sqlite:///FILE, postgresql://..., or journal:PATH")
    if url.startswith("postgresql://") and not _importable("psycopg") and _importable("psycopg2"):
        url = "postgresql+psycopg2://" + url[len("postgresql://") :]  # SQLAlchemy 2.1 defaults to psycopg 3
    # heartbeats let a re-run fail the RUNNING trials of a worker that died (not Ctrl-C: that tells them)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.storages.RDBStorage(
            url, heartbeat_interval=60, grace_period=300, engine_kwargs={"pool_pre_ping": True}
        )


def open_study(url: str | None, study_name: str, sampler_seed: int | None, direction: str) -> tuple[Any, Any]:
    """Create or load the study ``study_name`` in storage ``url`` (TPE sampler with a constant liar).

    Workers started together on a fresh database race to create Optuna's tables: a failure is retried three
    times before it is reported.

    Returns:
        (study, storage).

    Raises:
        SweepError: one line naming the storage and the error (unreachable database, bad URL, locked file).
    """
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=sampler_seed, constant_liar=True)
    for attempt in range(4):
        try:
            storage = open_storage(url)
            study = optuna.create_study(
                study_name=study_name,
                storage=storage,
                sampler=sampler,
                direction=direction,
                load_if_exists=True,
            )
            return study, storage
        except SweepError:
            raise
        except Exception as exc:  # unreachable database, bad URL, locked file: one line, no traceback
            # workers started together on a fresh database race to create Optuna's tables: retry
            if attempt < 3 and not isinstance(exc, ImportError):
                time.sleep(0.5 * (attempt + 1) + 0.1 * (os.getpid() % 5))
                continue
            raise SweepError(
                f"--storage {safe_url(url)}: cannot open study {study_name!r}: "
                f"{exc.__class__.__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            ) from None
    raise AssertionError  # pragma: no cover


def study_fingerprint(base: dict[str, Any], dims: list[SearchDim], objective: Objective, seeds: int) -> dict:
    """What every worker of one study must agree on (logging settings may differ)."""
    cfg = config_from_dict(copy.deepcopy(base))
    d = config_to_dict(cfg)
    d.pop("logging", None)
    return {
        "objective": objective.name,
        "seeds": seeds,
        "search": [dataclasses.asdict(x) | {"choices": list(x.choices)} for x in dims],
        "base": d,
    }


def check_fingerprint(study: Any, fp: dict, study_name: str) -> None:
    """Stamp a new study with ``fp``, or check that a stored study's stamp equals it.

    Raises:
        SweepError: naming the fields in which the stored study differs.
    """
    old = study.user_attrs.get("somtd")
    if old is None:
        study.set_user_attr("somtd", json.loads(json.dumps(fp, default=str)))
    elif old != json.loads(json.dumps(fp, default=str)):
        diff = [k for k in fp if json.loads(json.dumps(fp[k], default=str)) != old.get(k)]
        raise SweepError(
            f"--study {study_name}: the stored study differs in {', '.join(diff)} "
            "(use the same base config, --search, --objective and --seeds, or another --study)"
        )


def heartbeat(storage: Any) -> Callable[[list[Any]], None] | None:
    """A function recording a heartbeat for each of a list of trials, or None where the storage has none."""
    enabled = getattr(storage, "is_heartbeat_enabled", None)
    if enabled is None or not enabled():
        return None
    beat = storage.record_heartbeat

    def beat_all(trials: list[Any]) -> None:
        for t in trials:
            beat(t._trial_id)

    return beat_all


def fail_stale_trials(study: Any) -> None:
    """Fail the RUNNING trials of a worker that died (its heartbeat stopped)."""
    import optuna

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)


def live_trials(study: Any) -> list[Any]:
    """The study's trials in ``LIVE_STATES`` (over all workers)."""
    from optuna.trial import TrialState

    return study.get_trials(deepcopy=False, states=tuple(TrialState[s] for s in LIVE_STATES))


def complete_trials(study: Any) -> int:
    """How many trials of the study are complete (over all workers)."""
    from optuna.trial import TrialState

    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))


def ask_batch(study: Any, dims: list[SearchDim], batch: int, total: int) -> list[Any]:
    """Ask up to ``batch`` trials without taking the study past ``total`` live trials.

    The count is checked before asking; a trial that another worker's concurrent ask pushed past the total
    (trial numbers are assigned atomically, so the first ``total`` live numbers win) is told FAIL, never run.
    """
    from optuna.trial import TrialState

    need = min(batch, total - len(live_trials(study)))
    dists = {d.key: distribution(d) for d in dims}
    asked = []
    for _ in range(max(0, need)):
        with warnings.catch_warnings():  # we record heartbeats ourselves (Optuna expects Study.optimize)
            warnings.filterwarnings("ignore", "Heartbeat of storage", UserWarning)
            t = study.ask(dists)
        before = sum(1 for x in live_trials(study) if x.number < t.number)
        if before >= total:
            t.set_user_attr("surplus", True)
            study.tell(t, state=TrialState.FAIL)
            break
        asked.append(t)
    return asked


@contextmanager
def told_or_failed(study: Any, trials: list[Any]) -> Iterator[set[int]]:
    """Yield the set of told trial numbers; on leaving, tell FAIL every trial of ``trials`` not in it.

    An error mid-batch thus never leaves trials RUNNING in a shared study.
    """
    from optuna.trial import TrialState

    told: set[int] = set()
    try:
        yield told
    finally:
        for t in trials:
            if t.number not in told:
                study.tell(t, state=TrialState.FAIL)


def tell_batch(study: Any, trials: list[Any], results: list[MemberResult], told: set[int]) -> None:
    """Tell each trial the mean objective over its members (seeds), adding each told number to ``told``.

    A trial with an interrupted member is told FAIL (not counted: a re-run asks it again). A complete trial
    keeps its members' objectives, seeds and failed count as user attributes.
    """
    from optuna.trial import TrialState

    for t in trials:
        mine = [r for r in results if r.member.trial == t.number]
        if any(r.status == "interrupted" for r in mine):
            t.set_user_attr("interrupted", True)
            study.tell(t, state=TrialState.FAIL)  # not counted: a re-run asks it again
            told.add(t.number)
            continue
        vals = [float(r.objective) for r in mine]
        t.set_user_attr("objectives", vals)
        t.set_user_attr("seeds", [r.member.cfg.seed for r in mine])
        t.set_user_attr("failed", sum(r.status == "failed" for r in mine))
        study.tell(t, sum(vals) / len(vals))
        told.add(t.number)


def trial_stats(study: Any) -> list[ConfigStats]:
    """The statistics of every complete trial of the study (over all workers)."""
    from optuna.trial import TrialState

    out = []
    for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        vals = [float(v) for v in t.user_attrs.get("objectives", [t.value])]
        out.append(ConfigStats(t.number, dict(t.params), vals, int(t.user_attrs.get("failed", 0))))
    return out


__all__ = [
    "LIVE_STATES",
    "ask_batch",
    "check_fingerprint",
    "complete_trials",
    "distribution",
    "fail_stale_trials",
    "heartbeat",
    "live_trials",
    "open_storage",
    "open_study",
    "require_optuna",
    "safe_url",
    "study_fingerprint",
    "tell_batch",
    "told_or_failed",
    "trial_stats",
]
