"""The `lmas` command, an entry point like the FastAPI app: one module per subcommand group,
each parsing its arguments and printing, the work itself done by `lmas_kg.service` and the
engines. `main.py` assembles the parser; `python -m lmas_kg.cli` is `lmas`."""

import argparse
from collections.abc import Callable
from typing import TypeAlias

Subparsers: TypeAlias = "argparse._SubParsersAction[argparse.ArgumentParser]"
"""What `add_subparsers()` returns, that each module adds its subcommand to."""

Handler = Callable[[argparse.Namespace], int]
"""What runs a subcommand: its parsed arguments in, the exit code out."""
