#!/usr/bin/env bash
# One-command check of somtd on a CUDA machine (issue 17), in under 10 minutes:
#   1. the suite's GPU tests (`pytest -m gpu`: the `device` fixture's cuda cases, e.g. the kernels' torch
#      fallback agreeing with the CPU kernels),
#   2. every benchmark in quick mode (the Makefile's bench-quick lines; they time the CPU paths and must run),
#   3. a short CUDA timing of the torch fallbacks (online_epoch over 64 maps, winners) next to the CPU kernels.
# Usage: scripts/gpu_check.sh            (PY=path/to/python to use another interpreter)
# Each step has its own timeout; the script stops at the first failure and says which step failed.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
step() { echo; echo "== $1"; }
trap 'echo "gpu_check: FAILED at: ${CURRENT:-setup}" >&2' ERR

CURRENT="CUDA present"
step "$CURRENT"
"$PY" -c "import torch; assert torch.cuda.is_available(), 'no CUDA device'; print(torch.__version__, torch.cuda.get_device_name(0))"

CURRENT="pytest -m gpu"
step "$CURRENT"
timeout 240 "$PY" -m pytest -m gpu -q tests

CURRENT="benchmarks, quick mode"
step "$CURRENT"
timeout 90 "$PY" scripts/bench_core.py --quick
timeout 90 "$PY" scripts/bench_som.py --quick
timeout 60 "$PY" scripts/bench_khepera_env.py --quick
timeout 60 "$PY" scripts/bench_khepera.py --quick
timeout 60 "$PY" scripts/bench_sweep.py --quick
timeout 60 "$PY" scripts/bench_planning.py --quick

CURRENT="CUDA timing of the torch fallbacks"
step "$CURRENT"
timeout 60 "$PY" - <<'PY'
import time

import torch

from somtd.som import grid_coords, grid_sq_dists, online_epoch, winners

g = torch.Generator().manual_seed(0)
w = torch.rand(64, 900, 8, generator=g)  # [A, N, D]
x = torch.rand(64, 1000, 8, generator=g)  # [A, M, D]
gd = grid_sq_dists(grid_coords(30, 30))  # [N, N]
for dev in ("cpu", "cuda"):
    wd, xd, gdd = w.to(dev), x.to(dev), gd.to(dev)
    online_epoch(wd[:2], xd[:2, :200], gdd, 2.0, 0.1)
    if dev == "cuda":
        torch.cuda.synchronize()
    t = time.perf_counter()
    out = online_epoch(wd, xd, gdd, 2.0, 0.1)  # [A, N, D]
    idx = winners(xd.reshape(1, -1, 8)[:, :4096], wd[:1])[0]  # [1, 4096]
    if dev == "cuda":
        torch.cuda.synchronize()
    print(f"{dev}: 64 maps x 1000 samples online_epoch + one 4096x900 winner search: {time.perf_counter() - t:.3f} s")
    if dev == "cpu":
        ref, ref_idx = out, idx
    else:
        rel = ((out.cpu() - ref).abs() / ref.abs().clamp_min(1e-3)).max().item()
        print(f"cuda vs cpu kernel: max relative difference {rel:.2e}, winners equal: {torch.equal(idx.cpu(), ref_idx)}")
        assert rel < 1e-3, rel
PY
CURRENT="done"
echo; echo "gpu_check: all steps passed"
