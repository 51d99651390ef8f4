"""The one TensorBoard board: one run per agent, tags grouped CleanRL-style.

Each agent gets its own run (``agent_XXX/``, or ``member_XXXX/`` in a sweep); tags are grouped under
``charts/``, ``losses/``, ``eval/``, ``som/``, ``images/`` and ``summary/``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from torch.utils.tensorboard import SummaryWriter
from torch.utils.tensorboard.summary import hparams as hparams_summary

from somtd import viz
from somtd.population import Population
from somtd.run.loop import EpisodeRow
from somtd.run.metrics import map_quality
from somtd.run.rollout import GreedyEpisodes, greedy_rollout


def pictures(pop: Population, k: int, greedy: GreedyEpisodes) -> dict[str, Any]:
    """TensorBoard pictures of agent ``k`` (tag -> [H, W, 3] uint8) for the env kinds that have them."""
    env, title = pop.env, f"agent {k}"
    if env.kind == "gridworld":
        return viz.gridworld_images(env, pop.value, agent=k, path_obs=greedy.path(k), title=title)
    if env.kind == "khepera":
        poses = greedy.pose_path(k) or None
        cols = greedy.collided_path(k) or None
        return viz.khepera_images(env, pop.value, agent=k, poses=poses, collisions=cols, title=title)
    return {}


class AgentBoard:
    """One ``SummaryWriter`` per agent under ``run_dir/<name>``.

    Pictures (``images/...``) go to the first ``max_image_agents`` agents only: rendering costs ~0.1 s each.
    ``purge_steps[k]`` (resume) drops agent k's events past that episode, so a resumed run repeats no step.
    """

    max_image_agents = 4

    def __init__(self, run_dir: Path, names: list[str], purge_steps: list[int] | None = None) -> None:
        """Open one writer per name; ``purge_steps`` [A] episodes already done (resume)."""
        self.run_dir, self.names = Path(run_dir), list(names)
        self.writers = [
            SummaryWriter(
                str(run_dir / name),
                purge_step=(purge_steps[k] + 1) if purge_steps and purge_steps[k] > 0 else None,
            )
            for k, name in enumerate(names)
        ]

    @classmethod
    def for_agents(cls, run_dir: Path, num_agents: int, purge_steps: list[int] | None = None) -> AgentBoard:
        """The board of a training run: ``agent_000``, ``agent_001``, ..."""
        return cls(run_dir, [f"agent_{k:03d}" for k in range(num_agents)], purge_steps)

    def episode(self, k: int, row: EpisodeRow, sps: float | None = None, td_error: float | None = None) -> None:
        """``charts/*`` of a finished episode of writer ``k`` (and ``losses/td_error``), at its episode number."""
        w = self.writers[k]
        ep = row.episode
        w.add_scalar("charts/episodic_return", row.ret, ep)
        w.add_scalar("charts/episodic_length", row.length, ep)
        w.add_scalar("charts/collisions", row.collisions, ep)
        w.add_scalar("charts/distance", row.distance, ep)
        if sps is not None:
            w.add_scalar("charts/SPS", sps, ep)
        if td_error is not None:
            w.add_scalar("losses/td_error", td_error, ep)

    def evaluation(self, pop: Population, steps: list[int], images: bool) -> None:
        """Log greedy evaluation, map quality and (optionally) pictures for every agent.

        Greedy evaluation goes to ``eval/greedy_return`` and ``eval/collisions``, map quality to ``som/...`` and,
        with ``images``, pictures of what was learned; each agent is logged at its current episode count.
        """
        if pop.value is None:
            return
        greedy = greedy_rollout(pop)
        quality = map_quality(pop)
        for k, w in enumerate(self.writers):
            w.add_scalar("eval/greedy_return", float(greedy.ret[k, 0]), steps[k])
            w.add_scalar("eval/collisions", float(greedy.collisions[k, 0]), steps[k])
            length = greedy.greedy_length(k)
            if length is not None:
                w.add_scalar("eval/greedy_length", length, steps[k])
            for name, vals in quality.items():
                w.add_scalar(f"som/{name}", vals[k], steps[k])
        if images:
            for k, w in enumerate(self.writers[: self.max_image_agents]):
                for tag, img in pictures(pop, k, greedy).items():
                    w.add_image(f"images/{tag}", img, steps[k], dataformats="HWC")

    def hparams(self, k: int, hp: dict[str, Any], metrics: dict[str, float], text: bool = True) -> None:
        """Write the HPARAMS entry of writer ``k``, its metrics as scalars and optionally a hyperparameter table.

        The HPARAMS entry maps ``hp`` name -> scalar and ``metrics`` tag -> value; the metrics are also written as
        scalars at step 0, and (``text``) a TEXT table ``hyperparameters`` is added.
        """
        w = self.writers[k]
        hp = {key: (v if isinstance(v, int | float | str | bool) else str(v)) for key, v in hp.items()}
        if text:
            table = "|param|value|\n|-|-|\n" + "\n".join(f"|{key}|{v}|" for key, v in hp.items())
            w.add_text("hyperparameters", table)
        for part in hparams_summary(hp, metrics):
            w.file_writer.add_summary(part)
        for m, v in metrics.items():
            w.add_scalar(m, v, 0)

    def flush(self) -> dict[str, dict[str, int]]:
        """Flush every writer to disk; returns writer name -> {event file name: size in bytes}.

        That is what a checkpoint records, so a resume can cut off what was logged after it
        (``truncate_events``).
        """
        for w in self.writers:
            w.flush()
        return event_sizes(self.run_dir, self.names)

    def close(self) -> None:
        """Flush and close every writer."""
        for w in self.writers:
            w.flush()
            w.close()


def event_sizes(run_dir: Path, names: list[str]) -> dict[str, dict[str, int]]:
    """Writer name -> {event file name: size in bytes} of the event files under ``run_dir/<name>``."""
    out: dict[str, dict[str, int]] = {}
    for name in names:
        d = Path(run_dir) / name
        out[name] = {f.name: f.stat().st_size for f in sorted(d.glob("events.out.tfevents.*"))} if d.is_dir() else {}
    return out


def truncate_events(run_dir: Path, sizes: dict[str, dict[str, int]]) -> None:
    """Cut the event files of a resumed run back to ``sizes`` (from the checkpoint; ``AgentBoard.flush``).

    TFRecord files are append-only, so a file cut at a flushed size holds exactly the events logged up to the
    checkpoint; files created after it are removed. The resumed run then repeats no (tag, step) in the raw
    event files. Writers the checkpoint does not name are left alone.
    """
    for name, files in sizes.items():
        d = Path(run_dir) / name
        if not d.is_dir():
            continue
        for f in d.glob("events.out.tfevents.*"):
            keep = files.get(f.name)
            if keep is None:
                f.unlink()
            elif f.stat().st_size > keep:
                with open(f, "r+b") as fh:
                    fh.truncate(keep)


__all__ = ["AgentBoard", "event_sizes", "pictures", "truncate_events"]
