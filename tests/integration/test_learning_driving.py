"""The driving robot (issue 16): in a short run the default config's greedy robot drives farther than the random
policy and collides at most as often as the Braitenberg reference policy, both as documented in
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
def test_default_robot_drives_farther_than_random_and_collides_no_more_than_braitenberg():
    cfg = load_config(ROOT / "configs" / "khepera.yaml", SHORT)
    pop = build_population(solo_configs(cfg))
    train_steps(pop, initial_loop_state(pop))
    ev = evaluation_episodes(pop)
    assert ev is not None and ev.distance is not None
    collisions, distance = float(ev.collisions.mean()), float(ev.distance.mean())
    # the random policy's documented distance, and within 10% of the documented driving SOM's figure (0.42 m
    # in this short run against 0.41 documented; robots whose V takes part drive less: khepera.md's diagnosis)
    assert distance > _documented("random", "distance"), distance
    assert distance >= 0.9 * _documented("som", "distance"), (distance, _documented("som", "distance"))
    # at most the Braitenberg avoider's documented collisions per episode (0 there: one collision in the 24
    # episodes is allowed, for the short run)
    assert collisions <= _documented("braitenberg", "collisions") + 1 / 24 + 1e-9, collisions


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
    documented ``som_v_contact`` row, gamma 0.7) collides far less than the same config with V out of the score
    (gamma 0: it drives into walls, 25.4 per episode in khepera_diagnosis_raw.json), in a short run (~15 s)."""
    raw = json.loads(RAW.read_text())["methods"]["som_v_contact"]
    over = [o for o in raw["overrides"] if not o.startswith(("agents=", "episodes=", "seed="))]
    got = {}
    for gamma in ("0.0", "0.7"):
        cfg = load_config(ROOT / "configs" / "khepera.yaml", [*over, *SHORT, f"agent.gamma={gamma}"])
        pop = build_population(solo_configs(cfg))
        train_steps(pop, initial_loop_state(pop))
        ev = evaluation_episodes(pop)
        got[gamma] = float(ev.collisions.mean())
    # measured: 25.1 collisions per episode at gamma 0 (always forward), 5.4 at gamma 0.7 after these 10
    # episodes (the documented 100-episode row: 1.40 in office, median over seeds 1000-1019)
    diagnosis = json.loads((RAW.parent / "khepera_diagnosis_raw.json").read_text())["settings"]
    v_zeroed = [r for r in diagnosis["soft_near_v_contact"]["rows"] if r["gamma"] == 0.0][0]
    assert got["0.0"] >= 0.5 * statistics.mean(v_zeroed["collisions"]), got  # no avoidance without V
    assert got["0.7"] < 0.3 * got["0.0"], got  # the learned V avoids most of them already
