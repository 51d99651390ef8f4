"""The driving robot (issue 16): in a short run the default config's greedy robot drives farther than the random
policy and than the Braitenberg reference policy, collides at most as often as the latter, and drives farther than
the same config at gamma 0 (V out of the score: the learned V is what adds the distance), all as documented in
docs/results/khepera_driving_raw.json (``scripts/reproduce_khepera.py``, office, seeds from 1000)."""

import json
import statistics
from pathlib import Path

import pytest

from somtd.config import load_config
from somtd.population import build_population, solo_configs
from somtd.run.loop import initial_loop_state, train_steps
from somtd.run.rollout import evaluation_episodes

ROOT = Path(__file__).resolve().parents[2]
RAW = ROOT / "docs" / "results" / "khepera_driving_raw.json"
SHORT = ["seed=1000", "agents=3", "episodes=10", "logging.tensorboard=false", "logging.eval_episodes=8"]
"""The first three documented seeds, 10 training episodes (of the documented 100), 8 greedy episodes each."""


def _documented(method: str, key: str) -> float:
    """Median over seeds of ``method``'s office evaluation figure ``key`` in the committed raw JSON."""
    return statistics.median(json.loads(RAW.read_text())["methods"][method]["eval"]["office"][key])


@pytest.mark.slow
def test_default_robot_drives_farther_than_braitenberg_and_than_without_v():
    """khepera.yaml (gamma 0.7, contact penalty -2) and the documented ablation (the same at gamma 0) in one
    population, 3 seeds x the documented 100 training episodes (~20 s): measured 0.435 m against 0.421 m per
    episode, 0 collisions (documented over 20 seeds: 0.427 m against 0.412 m, no seed colliding). After 50
    episodes the gap is only 0.003 m (0.424 m against 0.421 m), too small to check. Without the turn-reversal
    cost the V robot rocks at walls (tests/unit/test_khepera_env_reversal.py checks the cost)."""
    over = [o for o in SHORT if not o.startswith("episodes=")] + ["episodes=100"]
    path = ROOT / "configs" / "khepera.yaml"
    cfgs = [c for g in ("0.7", "0.0") for c in solo_configs(load_config(path, [*over, f"agent.gamma={g}"]))]
    pop = build_population(cfgs)
    train_steps(pop, initial_loop_state(pop))
    ev = evaluation_episodes(pop)
    assert ev is not None and ev.distance is not None
    v_dist, abl_dist = float(ev.distance[:3].mean()), float(ev.distance[3:].mean())  # V robots, ablation
    collisions = float(ev.collisions[:3].mean())
    assert v_dist > _documented("random", "distance"), v_dist
    assert v_dist >= _documented("braitenberg", "distance"), (v_dist, _documented("braitenberg", "distance"))
    assert v_dist >= 0.95 * _documented("som", "distance"), (v_dist, _documented("som", "distance"))
    # the learned V matters: V out of the score (gamma 0, the same config and seeds) drives less far
    assert abl_dist < v_dist - 0.01, (abl_dist, v_dist)
    # at most the Braitenberg avoider's documented median collisions per episode (0): no bump in any of the 24
    # greedy episodes (with the contact penalty -1 some seeds bumped; documented: no seed does with -2)
    assert collisions <= _documented("braitenberg", "collisions"), collisions


def test_khepera_md_sections_are_generated_from_the_committed_raw_json():
    """The driving and diagnosis sections of docs/results/khepera.md are what scripts/reproduce_khepera.py makes
    of khepera_driving_raw.json and khepera_diagnosis_raw.json."""
    import importlib.util
    import sys

    sys.path.insert(0, str(ROOT / "scripts"))
    spec = importlib.util.spec_from_file_location("reproduce_khepera", ROOT / "scripts" / "reproduce_khepera.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    results = ROOT / "docs" / "results"
    doc = (results / "khepera.md").read_text()
    assert mod.driving_section(json.loads(RAW.read_text())) in doc
    diagnosis = json.loads((results / "khepera_diagnosis_raw.json").read_text())
    assert mod.khepera_diagnosis.diagnosis_section(diagnosis) in doc


@pytest.mark.slow
def test_with_contact_left_to_v_the_learned_v_is_what_avoids():
    """``env.khepera.model_contact: false`` (the model predicts the progress only): the V-using robot (the
    documented ``som_contact`` row, gamma 0.7) collides far less than the same config with V out of the score
    (gamma 0: it drives into walls, 25.4 per episode in khepera_diagnosis_raw.json), in a short run (~10 s)."""
    raw = json.loads(RAW.read_text())["methods"]["som_contact"]
    over = [o for o in raw["overrides"] if not o.startswith(("agents=", "episodes=", "seed="))]
    got = {}
    for gamma in ("0.0", "0.7"):
        cfg = load_config(ROOT / "configs" / "khepera.yaml", [*over, *SHORT, f"agent.gamma={gamma}"])
        pop = build_population(solo_configs(cfg))
        train_steps(pop, initial_loop_state(pop))
        ev = evaluation_episodes(pop)
        got[gamma] = float(ev.collisions.mean())
    # measured: 25.1 collisions per episode at gamma 0 (always forward), 7.4 at gamma 0.7 after these 10
    # episodes (contact penalty -2; the documented 100-episode row: 0.28 in office, median over seeds 1000-1019)
    diagnosis = json.loads((RAW.parent / "khepera_diagnosis_raw.json").read_text())["settings"]
    v_zeroed = [r for r in diagnosis["soft_near_v_contact"]["rows"] if r["gamma"] == 0.0][0]
    assert got["0.0"] >= 0.5 * statistics.mean(v_zeroed["collisions"]), got  # no avoidance without V
    assert got["0.7"] < 0.3 * got["0.0"], got  # the learned V avoids most of them already
