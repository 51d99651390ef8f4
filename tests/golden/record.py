"""Record (or check) the behaviour-freeze recordings of ``cases.py`` into ``tests/golden/recorded/``.

python tests/golden/record.py            # rewrite the recordings (only when numerics change on purpose)
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from cases import CASES, SUMMARY_FIELDS  # noqa: E402


def run_case(name: str, workdir: Path) -> tuple[str, list[dict]]:
    """Train case ``name`` into ``workdir``; returns (episodes.csv text, the summary fields per agent)."""
    import torch

    from somtd.config import load_config
    from somtd.run.training import run_training

    torch.set_num_threads(1)
    cfg_file, overrides = CASES[name]
    cfg = load_config(HERE / "configs" / cfg_file, list(overrides) + ["logging.tensorboard=false"])
    run_dir = workdir / name
    res = run_training(cfg, run_dir, progress=False)
    csv_text = (run_dir / "episodes.csv").read_text()
    agents = [{k: a.get(k) for k in SUMMARY_FIELDS} for a in res.summary["agents"]]
    return csv_text, agents


def main() -> None:
    out = HERE / "recorded"
    out.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name in CASES:
            csv_text, agents = run_case(name, Path(tmp))
            (out / f"{name}.csv").write_text(csv_text)
            (out / f"{name}.json").write_text(json.dumps(agents, indent=1) + "\n")
            print(f"recorded {name}: {csv_text.count(chr(10)) - 1} episodes")


if __name__ == "__main__":
    main()
