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
import socket
import threading
import time
import uuid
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


DEFAULT_HEARTBEAT = 60
"""Seconds between a worker's trial heartbeats (``--heartbeat``); a trial is stale after twice that."""


def open_storage(url: str | None, heartbeat_s: int = DEFAULT_HEARTBEAT) -> Any:
    """None: in memory; ``journal:PATH``: a journal file (several processes, one machine); else an RDB URL.

    RDB storages get Optuna's heartbeat (``heartbeat_s``, grace period twice that); journals have none and get
    ``Leases`` instead (``heartbeat``).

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
            url,
            heartbeat_interval=int(heartbeat_s),
            grace_period=2 * int(heartbeat_s),
            engine_kwargs={"pool_pre_ping": True},
        )


def open_study(
    url: str | None,
    study_name: str,
    sampler_seed: int | None,
    direction: str,
    heartbeat_s: int = DEFAULT_HEARTBEAT,
) -> tuple[Any, Any]:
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
            storage = open_storage(url, heartbeat_s)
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


WORKER_ATTR = "somtd_worker"
"""Trial user attribute naming the worker (its lease) that runs it (journal storages)."""


class Leases:
    """Liveness for storages without Optuna heartbeats (``journal:PATH``): one lease file per worker.

    ``<journal>.leases/<worker>`` is rewritten at every beat; a RUNNING trial whose worker's lease is older
    than the grace period (or missing, and the trial older than it) belongs to a dead worker and is failed.
    """

    def __init__(self, journal: str, heartbeat_s: int) -> None:
        """Leases beside the journal file ``journal``; beats every ``heartbeat_s`` seconds, grace twice that."""
        self.dir = Path(journal).expanduser().with_name(Path(journal).name + ".leases")
        self.dir.mkdir(parents=True, exist_ok=True)
        self.worker = f"{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        self.grace = 2 * heartbeat_s

    def beat(self, trials: list[Any]) -> None:
        """Renew this worker's lease (naming its trials)."""
        (self.dir / self.worker).write_text(" ".join(str(t.number) for t in trials))

    def release(self) -> None:
        """Drop this worker's lease (its trials were told)."""
        (self.dir / self.worker).unlink(missing_ok=True)

    def stale(self, trial: Any, now: float) -> bool:
        """Whether RUNNING ``trial``'s worker is dead (its lease expired)."""
        worker = trial.user_attrs.get(WORKER_ATTR)
        lease = self.dir / worker if isinstance(worker, str) and "/" not in worker else None
        if lease is not None and lease.is_file():
            return now - lease.stat().st_mtime > self.grace
        start = trial.datetime_start.timestamp() if trial.datetime_start is not None else 0.0
        return now - start > self.grace


def _storage_of(study: Any) -> Any:
    return getattr(study, "_storage", None)


def optuna_heartbeat_enabled(study: Any) -> bool:
    """Whether the study's storage records Optuna heartbeats (RDB with ``heartbeat_interval``).

    Asked of the installed Optuna (``optuna.storages._heartbeat.is_heartbeat_enabled``, Optuna 3 to 5).
    """
    from optuna.storages._heartbeat import BaseHeartbeat, is_heartbeat_enabled

    storage = _storage_of(study)
    return isinstance(storage, BaseHeartbeat) and bool(is_heartbeat_enabled(storage))


def heartbeat(study: Any, leases: Leases | None = None) -> Callable[[list[Any]], None] | None:
    """A function recording a heartbeat for each of a list of trials, or None where the storage has none.

    Optuna's own heartbeat for RDB storages; the worker's lease for journals (``leases``); None in memory.
    """
    if leases is not None:
        return leases.beat
    if not optuna_heartbeat_enabled(study):
        return None
    storage = _storage_of(study)

    def beat_all(trials: list[Any]) -> None:
        for t in trials:
            storage.record_heartbeat(t._trial_id)

    return beat_all


class Beater:
    """A daemon thread that beats ``beat(trials)`` every ``interval`` seconds while a batch trains.

    The beats go on through the pre-classification too (a context manager; the first beat is sent on entry).
    """

    def __init__(self, beat: Callable[[list[Any]], None] | None, trials: list[Any], interval: float) -> None:
        """Beat ``trials`` with ``beat`` (None: do nothing) every ``interval`` seconds."""
        self.beat, self.trials, self.interval = beat, trials, max(0.2, float(interval))
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            try:
                self.beat(self.trials)  # type: ignore[misc]
            except Exception:  # a missed beat is retried; the grace period covers one or two
                pass

    def __enter__(self) -> Beater:
        """Send the first beat and start the thread."""
        if self.beat is not None:
            self.beat(self.trials)
            self._thread = threading.Thread(target=self._run, name="somtd-heartbeat", daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        """Stop the thread."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()


def fail_stale_trials(study: Any, leases: Leases | None = None) -> int:
    """Fail the RUNNING trials of a worker that died (its heartbeat or lease stopped); returns how many."""
    import optuna
    from optuna.trial import TrialState

    if leases is not None:
        now = time.time()
        n = 0
        for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            if leases.stale(t, now):
                try:
                    study.tell(t.number, state=TrialState.FAIL)
                    n += 1
                except Exception:  # another worker failed it first
                    pass
        return n
    if not optuna_heartbeat_enabled(study):
        return 0
    before = len(study.get_trials(deepcopy=False, states=(TrialState.FAIL,)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)
    return len(study.get_trials(deepcopy=False, states=(TrialState.FAIL,))) - before


def live_trials(study: Any) -> list[Any]:
    """The study's trials in ``LIVE_STATES`` (over all workers)."""
    from optuna.trial import TrialState

    return study.get_trials(deepcopy=False, states=tuple(TrialState[s] for s in LIVE_STATES))


def running_trials(study: Any) -> int:
    """How many trials of the study are RUNNING (over all workers)."""
    from optuna.trial import TrialState

    return len(study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)))


def complete_trials(study: Any) -> int:
    """How many trials of the study are complete (over all workers)."""
    from optuna.trial import TrialState

    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))


def ask_batch(study: Any, dims: list[SearchDim], batch: int, total: int, worker: str | None = None) -> list[Any]:
    """Ask up to ``batch`` trials without taking the study past ``total`` live trials.

    ``worker`` (journal leases) is stored on each trial. The count is checked before asking; a trial that
    another worker's concurrent ask pushed past the total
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
        if worker is not None:
            t.set_user_attr(WORKER_ATTR, worker)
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
    "DEFAULT_HEARTBEAT",
    "LIVE_STATES",
    "WORKER_ATTR",
    "Beater",
    "Leases",
    "ask_batch",
    "check_fingerprint",
    "complete_trials",
    "distribution",
    "fail_stale_trials",
    "heartbeat",
    "live_trials",
    "open_storage",
    "optuna_heartbeat_enabled",
    "open_study",
    "require_optuna",
    "running_trials",
    "safe_url",
    "study_fingerprint",
    "tell_batch",
    "told_or_failed",
    "trial_stats",
]
