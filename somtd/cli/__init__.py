"""Command-line tools: one module per command, plus the shared ``args`` module.

The commands are ``train``, ``sweep``, ``eval``, ``export`` and ``plot``; ``args`` holds the shared parser, flags
and error boundary. argparse and exit codes live here and nowhere else.
"""
