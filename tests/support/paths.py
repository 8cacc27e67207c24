"""Where the tests find the repository and its small real cases."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "tests" / "fixtures"
EXAMPLE = ROOT / "examples" / "pump-c1"
TINY = FIXTURES / "execution_tiny"
TINY_SCHEDULE = FIXTURES / "execution_tiny_schedule.json"
