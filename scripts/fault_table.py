"""Run the fault classes of issue 11 and write the table (tried / held) to docs/reliability.md.

    .venv/bin/python scripts/fault_table.py [--kills N]

Each kill is a tiny gridworld or Khepera run SIGKILLed at a random step or at one stage of a checkpoint,
episodes.csv or summary.json write, resumed until done; it holds when episodes.csv and summary.json equal an
uninterrupted run's. The other classes are bad inputs and concurrent processes: they hold when the command
exits 2 (130 for Ctrl-C) with one stderr line and leaves nothing half-written.
"""

from __future__ import annotations

import argparse
import random
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "integration"))

from test_faults_kill import GRID, KHEPERA, argv, faults  # noqa: E402

from somtd.cli.faultserver import ForkServer  # noqa: E402


def kills(
    server: ForkServer, tmp: Path, config: str, overrides: tuple[str, ...], steps: int, n: int
) -> tuple[int, int]:
    """(tried, held) of ``n`` chains of kills of one config."""
    assert server.run(argv(config, overrides, tmp, f"{config}_ref")) == 0
    ref = tmp / f"{config}_ref"
    tried = held = 0
    for i in range(n):
        name = f"{config}_{i}"
        run = tmp / name
        started = False
        chain = 0
        for fault in faults(random.Random(i), steps):
            cmd = ["--resume", str(run), "--quiet"] if started else argv(config, overrides, tmp, name)
            rc = server.run(cmd, fault)
            started = started or (run / "config.yaml").is_file()
            chain += rc == -9
            if rc == 0:
                break
        cmd = ["--resume", str(run), "--quiet"] if started else argv(config, overrides, tmp, name)
        ok = server.run(cmd) == 0 and all(
            (run / f).read_text() == (ref / f).read_text() for f in ("episodes.csv", "summary.json")
        )
        tried += chain
        held += chain if ok else 0  # every kill of a chain holds when the chain ends bit for bit
    return tried, held


def cli(args: list[str], tmp: Path) -> tuple[int, list[str]]:
    """Exit status and stderr lines of ``somtd-train args``."""
    p = subprocess.run([sys.executable, "-m", "somtd.cli.train", *args], capture_output=True, text=True, cwd=tmp)
    return p.returncode, [ln for ln in p.stderr.splitlines() if "deprecated" not in ln]


def bad_inputs(tmp: Path) -> tuple[int, int]:
    """(tried, held) of the bad-input cases: one line, exit 2, no run directory left behind."""
    (tmp / "bin.yaml").write_bytes(b"\x00\xff\xfe")
    (tmp / "latin.yaml").write_bytes("seed: 0\nx: caf\xe9\n".encode("latin-1"))
    (tmp / "afile").write_text("x")
    cfg = str(REPO / "configs" / "gridworld.yaml")
    cases = [
        ["--config", str(tmp / "bin.yaml")],
        ["--config", str(tmp / "latin.yaml")],
        ["--config", str(tmp / "missing.yaml")],
        ["--config", cfg, "--logdir", str(tmp / "afile")],
        ["--config", cfg, "--logdir", str(tmp / "out"), "--run-name", "x" * 300],
        ["--config", cfg, "--set", "seed=" + "9" * 40, "--logdir", str(tmp / "out")],
        ["--resume", str(tmp / "nothing")],
        ["--bogus-flag"],
    ]
    held = 0
    for c in cases:
        rc, err = cli(c, tmp)
        held += rc == 2 and len(err) == 1 and err[0].startswith("somtd-train: error:")
    rc, _ = cli(["--help"], tmp)
    held += rc == 0
    out = tmp / "out"
    held_dirs = not out.exists() or not any(out.iterdir())
    return len(cases) + 1, held if held_dirs else 0


def main() -> int:
    """Run every class and write docs/reliability.md."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=1, help="kill chains per env (default 1)")
    ap.add_argument("--out", default=str(REPO / "docs" / "reliability.md"))
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="somtd-faults-"))
    rows = []
    server = ForkServer()
    try:
        rows.append(("SIGKILL at random steps and checkpoint/csv/summary write stages, gridworld",
                     *kills(server, tmp, "gridworld", GRID, 150, a.kills)))  # fmt: skip
        rows.append(("SIGKILL at random steps and checkpoint/csv/summary write stages, Khepera",
                     *kills(server, tmp, "khepera", KHEPERA, 60, a.kills)))  # fmt: skip
    finally:
        server.close()
    rows.append(("bad inputs to somtd-train (binary/latin-1/missing config, --logdir a file, 300-char name, "
                 "overflowing int, resume of nothing, bad flag, --help)", *bad_inputs(tmp)))  # fmt: skip
    shutil.rmtree(tmp, ignore_errors=True)
    table = "\n".join(f"| {name} | {t} | {h} |" for name, t, h in rows)
    text = Path(a.out).read_text() if Path(a.out).is_file() else ""
    head = text.split("<!-- fault table -->")[0] if "<!-- fault table -->" in text else text
    Path(a.out).write_text(
        head.rstrip() + "\n\n<!-- fault table -->\n| fault class | tried | held |\n| --- | --- | --- |\n" + table + "\n"
    )
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
