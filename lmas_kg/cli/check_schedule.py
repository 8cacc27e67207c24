"""`lmas check-schedule CASE_DIR SCHEDULE.json`: is a schedule valid for a case?

The case is validated as input first (JSON shape, then SHACL); then every validity rule
of docs/planning.md is checked (`lmas_kg.planning.checker`).
"""

from __future__ import annotations

from pathlib import Path

from lmas_kg.knowledge.case import Case, read_json_files
from lmas_kg.knowledge.validation import validate_case_dir
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule


def run_check_schedule(case_dir: Path, schedule_path: Path) -> int:
    """Print the verdict; 0 if the schedule is valid, else 1."""
    case_dir, schedule_path = Path(case_dir), Path(schedule_path)
    problems = validate_case_dir(case_dir)
    if problems:
        print(f"✗ the case in {case_dir} is not valid input:")
        for line in problems:
            print(f"  {line}")
        return 1
    try:
        case = Case.from_json_files(read_json_files(case_dir), name=case_dir.name)
        schedule = Schedule.read(schedule_path)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"✗ cannot read the case or the schedule: {exc}")
        return 1
    violations = check_schedule(case, schedule)
    if not violations:
        print(f"✓ valid: {len(schedule.operations)} operations, makespan {schedule.makespan_s:g} s")
        return 0
    for v in violations:
        print(str(v))
    print(f"✗ {len(violations)} violation(s)")
    return 1
