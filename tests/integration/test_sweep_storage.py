"""somtd-sweep --search: Optuna ask/tell, trial accounting, resume, and shared storages (a journal file, and a
real PostgreSQL server on loopback) with several worker processes."""

from __future__ import annotations

import csv
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import pytest
import yaml

optuna = pytest.importorskip("optuna", reason="somtd[sweep] extra (optuna) not installed")

from somtd.cli.sweep import main  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
TINY = {
    "seed": 0,
    "episodes": 4,
    "env": {"name": "gridworld", "gridworld": {"map": "tiny5"}, "max_steps": 100},
    "agent": {"som": {"rows": 3, "cols": 3}},
    "pretrain": {"epochs": 3},
    "online": {"sigma": 0.5, "eta": 0.0, "eta2": 0.5, "refine": False},
    "logging": {"checkpoint_every": 0, "tensorboard": False},
}
SEARCH = ["--search", "online.eta2=0.05:1:log", "--search", "agent.som.rows=2:4", "--sampler-seed", "1"]


@pytest.fixture
def base_yaml(tmp_path: Path) -> Path:
    p = tmp_path / "base.yaml"
    p.write_text(yaml.safe_dump(TINY))
    return p


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path) as f:
        return list(csv.DictReader(f))


def load(storage, name: str):
    return optuna.load_study(study_name=name, storage=storage)


def states(study) -> dict[str, int]:
    out: dict[str, int] = {}
    for t in study.get_trials(deepcopy=False):
        out[t.state.name] = out.get(t.state.name, 0) + 1
    return out


def test_search_in_memory_batches_seeds_and_best(base_yaml: Path, tmp_path: Path, capsys):
    argv = ["--config", str(base_yaml), *SEARCH, "--trials", "5", "--batch", "2", "--seeds", "2"]
    rc = main([*argv, "--logdir", str(tmp_path), "--run-name", "m"])
    assert rc == 0
    rows = read_csv(tmp_path / "m" / "sweep.csv")
    assert len(rows) == 10  # 5 trials x 2 seeds
    assert sorted({r["trial"] for r in rows}) == ["0", "1", "2", "3", "4"]
    for r in rows:
        assert r["agent.som.rows"] in ("2", "3", "4")  # an int key suggests ints
        assert 0.05 <= float(r["online.eta2"]) <= 1
        assert r["status"] == "ok"
    # table: one line per trial, best first, mean over the 2 seeds
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("study base_sweep: 5 complete trials")
    mean = {t: sum(float(r["objective"]) for r in rows if r["trial"] == t) / 2 for t in "01234"}
    best_trial = out[2].split()[1]
    assert mean[best_trial] == min(mean.values())
    best = yaml.safe_load((tmp_path / "m" / "best.yaml").read_text())
    winner = next(r for r in rows if r["trial"] == best_trial)
    assert best["agent"]["som"]["rows"] == int(winner["agent.som.rows"]) and best["agents"] == 2


def test_journal_resume_interrupt_and_total_trials(base_yaml: Path, tmp_path: Path):
    journal = tmp_path / "study.log"
    argv = ["--config", str(base_yaml), *SEARCH, "--trials", "4", "--batch", "2", "--quiet"]
    argv += ["--storage", f"journal:{journal}", "--study", "s", "--logdir", str(tmp_path)]

    def inject(pop, group):  # Ctrl-C once the second batch (trials 2 and 3) starts training
        if {m.trial for m in group} & {2, 3}:
            os.kill(os.getpid(), signal.SIGINT)

    assert main([*argv, "--run-name", "a"], _inject=inject) == 130
    from optuna.storages.journal import JournalFileBackend, JournalStorage

    storage = JournalStorage(JournalFileBackend(str(journal)))
    s = load(storage, "s")
    assert states(s) == {"COMPLETE": 2, "FAIL": 2}  # interrupted trials are told FAIL, not left RUNNING
    rows = read_csv(tmp_path / "a" / "sweep.csv")
    assert {r["status"] for r in rows if r["trial"] in ("2", "3")} == {"interrupted"}
    # re-running the same command resumes the study (only the missing 2 trials are asked) into the same
    # sweep directory, keeping its earlier rows
    assert main([*argv, "--run-name", "a"]) == 0
    s = load(storage, "s")
    assert states(s) == {"COMPLETE": 4, "FAIL": 2}
    rows = read_csv(tmp_path / "a" / "sweep.csv")
    assert [r["member"] for r in rows] == ["0", "1", "2", "3", "4", "5"]
    assert [r["status"] for r in rows[4:]] == ["ok", "ok"] and {r["trial"] for r in rows[4:]} == {"4", "5"}
    assert {e["member"] for e in read_csv(tmp_path / "a" / "episodes.csv")} == {"0", "1", "4", "5"}
    # the study is complete: a third run asks nothing
    assert main([*argv, "--run-name", "c"]) == 0
    assert read_csv(tmp_path / "c" / "sweep.csv") == []
    assert (tmp_path / "c" / "best.yaml").is_file()
    # and a different search space on the same study is refused
    bad = [a if a != "agent.som.rows=2:4" else "agent.som.rows=2:5" for a in argv]
    assert main([*bad, "--run-name", "d"]) == 2
    # a grid run never reuses a directory
    assert (
        main(
            ["--config", str(base_yaml), "--grid", "online.sigma=1,2", "--logdir", str(tmp_path)] + ["--run-name", "a"]
        )
        == 2
    )


def test_safe_url_masks_passwords():
    from somtd.sweep.study import safe_url

    assert safe_url("postgresql://u:secret@db.example:5432/x") == "postgresql://u:***@db.example:5432/x"
    assert safe_url("postgresql://u@h/x") == "postgresql://u@h/x"
    assert safe_url("journal:/tmp/j.log") == "journal:/tmp/j.log"


def _worker(base_yaml: Path, logdir: Path, name: str, storage: str, trials: int, env=None) -> Any:
    code = "import sys; from somtd.cli.sweep import main; sys.exit(main(sys.argv[1:]))"
    argv = ["--config", str(base_yaml), *SEARCH[:4], "--trials", str(trials), "--batch", "2", "--quiet"]
    argv += ["--storage", storage, "--study", "shared", "--logdir", str(logdir), "--run-name", name]
    cmd = [sys.executable, "-c", code, *argv]
    return subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def _check_shared(study, logdir: Path, names: list[str], trials: int) -> None:
    from optuna.trial import TrialState

    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    assert len(complete) == trials
    assert not study.get_trials(deepcopy=False, states=(TrialState.RUNNING, TrialState.WAITING))
    # any FAIL trial is a surplus ask from a race, told FAIL at once and never run
    fails = study.get_trials(deepcopy=False, states=(TrialState.FAIL,))
    assert all(t.user_attrs.get("surplus") for t in fails)
    ran: list[str] = []
    for n in names:
        ran += [r["trial"] for r in read_csv(logdir / n / "sweep.csv")]
    assert sorted(ran, key=int) == sorted(str(t.number) for t in complete)  # none lost, none run twice
    assert all(len(read_csv(logdir / n / "sweep.csv")) > 0 for n in names), "both workers did trials"


def _run_two(base_yaml: Path, logdir: Path, storage: str, trials: int) -> None:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    procs = [_worker(base_yaml, logdir, f"w{i}", storage, trials, env) for i in range(2)]
    for p in procs:
        out, _ = p.communicate(timeout=300)
        assert p.returncode == 0, out.decode()


def test_two_processes_share_a_journal_file(base_yaml: Path, tmp_path: Path):
    journal = tmp_path / "shared.log"
    _run_two(base_yaml, tmp_path, f"journal:{journal}", trials=8)
    from optuna.storages.journal import JournalFileBackend, JournalStorage

    study = load(JournalStorage(JournalFileBackend(str(journal))), "shared")
    _check_shared(study, tmp_path, ["w0", "w1"], 8)


def test_sqlite_storage_url(base_yaml: Path, tmp_path: Path):
    url = f"sqlite:///{tmp_path / 'o.db'}"
    argv = ["--config", str(base_yaml), *SEARCH, "--trials", "3", "--batch", "3", "--quiet", "--storage", url]
    assert main([*argv, "--study", "q", "--logdir", str(tmp_path), "--run-name", "s"]) == 0
    assert states(load(url, "q")) == {"COMPLETE": 3}


# -- PostgreSQL ----------------------------------------------------------------------------------------------


def _pg_bin() -> Path | None:
    """The server's bin directory (initdb, pg_ctl, createdb): Debian's versioned one, else initdb on PATH."""
    cands = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"), key=lambda p: int(p.parts[-3]))
    if cands:
        return cands[-1].parent
    found = shutil.which("initdb")
    return Path(found).resolve().parent if found else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def postgres_url():
    """A throwaway PostgreSQL server on 127.0.0.1 (trust auth, temp data dir), stopped afterwards."""
    _need_pg_driver()
    bindir = _pg_bin()
    if bindir is None:  # the one case that may skip: the binaries could not be installed (issue 18)
        why = os.environ.get("SOMTD_POSTGRES_UNAVAILABLE", "PostgreSQL server binaries not found")
        if os.environ.get("SOMTD_REQUIRE_POSTGRES"):
            pytest.fail(f"SOMTD_REQUIRE_POSTGRES is set but {why}")
        pytest.skip(f"{why} (Debian: apt-get install -y postgresql)")
    root = Path(tempfile.mkdtemp(prefix="somtd-pg-"))
    data = root / "data"
    prefix: list[str] = []
    if os.geteuid() == 0:  # initdb refuses to run as root: run the server as the postgres user
        if shutil.which("runuser") is None:
            pytest.fail("running as root without runuser: cannot start PostgreSQL as another user")
        shutil.chown(root, "postgres")
        prefix = ["runuser", "-u", "postgres", "--"]
    port = _free_port()

    def run(*cmd: str) -> subprocess.CompletedProcess:
        return subprocess.run([*prefix, *cmd], capture_output=True, text=True, timeout=120)

    r = run(str(bindir / "initdb"), "-D", str(data), "-U", "postgres", "--auth=trust", "-E", "UTF8")
    if r.returncode != 0:
        shutil.rmtree(root, ignore_errors=True)
        pytest.fail(f"the PostgreSQL binaries are there but initdb failed: {r.stderr.strip()[-300:]}")
    opts = f"-h 127.0.0.1 -p {port} -k {root} -c fsync=off"
    r = run(str(bindir / "pg_ctl"), "-D", str(data), "-o", opts, "-l", str(root / "log"), "-w", "start")
    if r.returncode != 0:
        shutil.rmtree(root, ignore_errors=True)
        pytest.fail(f"the PostgreSQL binaries are there but the server did not start: {r.stderr.strip()[-300:]}")
    try:
        r = run(str(bindir / "createdb"), "-h", "127.0.0.1", "-p", str(port), "-U", "postgres", "somtd")
        assert r.returncode == 0, r.stderr
        yield f"postgresql://postgres@127.0.0.1:{port}/somtd"
    finally:
        run(str(bindir / "pg_ctl"), "-D", str(data), "-m", "fast", "-w", "stop")
        shutil.rmtree(root, ignore_errors=True)


def _need_pg_driver() -> None:
    """SQLAlchemy reaches PostgreSQL through psycopg 3 (the sweep extra) or psycopg2."""
    import importlib.util

    if importlib.util.find_spec("psycopg") is None and importlib.util.find_spec("psycopg2") is None:
        msg = "no PostgreSQL driver installed (pip install 'psycopg[binary]', the sweep extra)"
        if os.environ.get("SOMTD_REQUIRE_POSTGRES"):
            pytest.fail(msg)
        pytest.skip(msg)


def test_two_processes_share_a_postgresql_study(base_yaml: Path, tmp_path: Path, postgres_url: str):
    _run_two(base_yaml, tmp_path, postgres_url, trials=8)
    study = load(postgres_url, "shared")
    _check_shared(study, tmp_path, ["w0", "w1"], 8)
    # resuming against the server: raising the total asks only the difference
    argv = ["--config", str(base_yaml), *SEARCH[:4], "--trials", "10", "--batch", "4", "--quiet"]
    argv += ["--storage", postgres_url, "--study", "shared", "--logdir", str(tmp_path), "--run-name", "w2"]
    assert main(argv) == 0
    assert len(read_csv(tmp_path / "w2" / "sweep.csv")) == 2
    assert states(load(postgres_url, "shared")).get("COMPLETE") == 10


def test_unreachable_postgresql_is_one_line(base_yaml: Path, tmp_path: Path, capsys):
    _need_pg_driver()
    url = f"postgresql://postgres@127.0.0.1:{_free_port()}/none"
    argv = ["--config", str(base_yaml), *SEARCH, "--trials", "2", "--storage", url, "--logdir", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("somtd-sweep: error: --storage postgresql://")


def test_a_sweep_directory_in_use_is_refused(base_yaml: Path, tmp_path: Path, capsys):
    import fcntl

    journal = tmp_path / "j.log"
    argv = ["--config", str(base_yaml), *SEARCH, "--trials", "1", "--quiet", "--storage", f"journal:{journal}"]
    argv += ["--study", "l", "--logdir", str(tmp_path), "--run-name", "busy"]
    assert main(argv) == 0
    with open(tmp_path / "busy" / ".lock", "w") as held:  # another worker holds the directory
        fcntl.flock(held.fileno(), fcntl.LOCK_EX)
        assert main([*argv, "--trials", "2"]) == 2
    assert "in use by another worker" in capsys.readouterr().err


def test_an_error_mid_batch_leaves_no_trial_running(base_yaml: Path, tmp_path: Path):
    journal = tmp_path / "e.log"
    argv = ["--config", str(base_yaml), *SEARCH, "--trials", "4", "--batch", "2", "--quiet"]
    argv += ["--storage", f"journal:{journal}", "--study", "e", "--logdir", str(tmp_path), "--run-name", "e"]

    def boom(pop, group):
        raise RuntimeError("bug in training")

    assert main(argv, _inject=boom) == 1  # a bug: one line naming its traceback file, exit 1 (error boundary)
    from optuna.storages.journal import JournalFileBackend, JournalStorage

    assert states(load(JournalStorage(JournalFileBackend(str(journal))), "e")) == {"FAIL": 2}
    assert main([*argv[:-1], "e2"]) == 0  # the next run asks all 4
    assert states(load(JournalStorage(JournalFileBackend(str(journal))), "e")) == {"FAIL": 2, "COMPLETE": 4}
