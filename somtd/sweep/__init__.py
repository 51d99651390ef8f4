"""Hyperparameter sweeps run as batched populations (grid search, or Optuna ask/tell).

The CLI is ``somtd.cli.sweep`` (``somtd-sweep``).

A sweep is a list of *members*: one configuration (the base config with some keys set) times K seeds
(``seed_j = seed + j``). Members whose shapes and schedule names agree (``somtd.population.group_key``) train
together as one population, one member per agent; members that differ in a shape key (``agent.som.rows``,
``env.gridworld.map``, ...) land in separate populations automatically. Randomness is counter-based per agent, so
member k of a population is bit for bit the solo run of its config.

- ``--grid KEY=V1,V2,...`` (repeatable): the cartesian product of the values, times ``--seeds`` K.
- ``--search KEY=LOW:HIGH[:log]`` (or ``KEY=A,B,C`` for a categorical key) with ``--trials N``: an Optuna
  study; ``--batch P`` trials are asked at a time and trained as one population of P x K agents, then told
  back (the mean objective over the K seeds). ``--trials`` is the study's total over every worker sharing
  ``--storage``; re-running the same command resumes the study.

Sweep directory ``<logdir>/<run-name>/``: ``config.yaml`` (the base config), ``meta.json``, ``sweep.csv`` (one
row per member), ``episodes.csv`` (every member's episodes), ``member_XXXX/`` TensorBoard runs with the
member's hyperparameters and summary metrics (the HPARAMS tab compares them), and ``best.yaml``: the best
configuration by its mean over seeds, runnable with ``somtd-train --config best.yaml`` (``agents`` = K).

Modules: ``space`` (``--grid``/``--search`` parsing on the config's key walker), ``members`` (members, their
objective, training them as populations), ``report`` (``sweep.csv``, ``episodes.csv``, ranking, table,
``best.yaml``), ``study`` (everything Optuna), ``driver`` (options, plan, sweep directory, the grid and search
drivers). See docs/sweeps.md.
"""
