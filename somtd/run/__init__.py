"""The training engine, and the readers of finished runs.

The engine: the loop (``loop``), the one greedy rollout (``rollout``), summaries (``metrics``), the TensorBoard
board (``tblog``), the run directory and checkpoints (``rundir``), Ctrl-C (``interrupt``) and
``training.run_training`` wiring them; ``agents`` (``somtd.load``), ``evaluate``, ``export`` and ``plot`` read
finished runs.
"""
