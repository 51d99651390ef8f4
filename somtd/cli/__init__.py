"""Command-line tools: one module per command (``train``, ``sweep``, ``eval``, ``export``, ``plot``) and
``args`` (the shared parser, flags and error boundary). argparse and exit codes live here and nowhere else."""
