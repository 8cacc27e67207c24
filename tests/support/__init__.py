"""Helpers the tests import (`from support.paths import EXAMPLE`): the repository's paths
and a real `lmas serve` in a subprocess. `tests/` is on pytest's `pythonpath`."""
