"""The VDA 5050 action types the project sends, in one place (docs/devices.md lists them).

VDA 5050 leaves `actionType` free (a string, section 6.8); the project's own carry the
prefix `lmas:` so they never clash with the predefined ones. Each is a node action: it runs
when the vehicle has reached the order's node. Parameters are VDA 5050 key/value pairs;
every value here is a string but `duration_s` (a number: how long the action takes, in
seconds). The vehicle may take the duration from the case instead (setup and processing
times) when it is left out.
"""

from __future__ import annotations

from dataclasses import dataclass

SETUP = "lmas:setup"
PROCESS = "lmas:process"
DISSOLVE = "lmas:dissolve"
# A transporter's load handling is VDA 5050's own `pick` and `drop` (section 6.8.1), with
# the predefined parameters `loadId` (the sub-assembly) and `stationName` (the station).
PICK = "pick"
DROP = "drop"

# The predefined instant actions master control sends (VDA 5050 section 6.8.1).
START_PAUSE = "startPause"
STOP_PAUSE = "stopPause"
CANCEL_ORDER = "cancelOrder"
STATE_REQUEST = "stateRequest"
FACTSHEET_REQUEST = "factsheetRequest"
INSTANT = (START_PAUSE, STOP_PAUSE, CANCEL_ORDER, STATE_REQUEST, FACTSHEET_REQUEST)


@dataclass(frozen=True)
class ActionType:
    """One of our action types: who performs it and which parameters it carries."""

    action_type: str
    performed_by: str  # "unit" (station equipment) or "transporter"
    blocking: str  # VDA 5050 blockingType
    parameters: tuple[str, ...]  # required keys; `duration_s` is always optional
    meaning: str


ACTION_TYPES: dict[str, ActionType] = {
    a.action_type: a
    for a in (
        ActionType(
            SETUP,
            "unit",
            "HARD",
            ("station", "station_type"),
            "join the station forming at this node and take part in its setup",
        ),
        ActionType(
            PROCESS,
            "unit",
            "HARD",
            ("station", "station_type", "operation", "operation_type", "subassembly"),
            "perform one operation on a sub-assembly in the station",
        ),
        ActionType(DISSOLVE, "unit", "SOFT", ("station",), "leave the dissolved station"),
        ActionType(PICK, "transporter", "HARD", ("loadId", "stationName"), "load a sub-assembly"),
        ActionType(DROP, "transporter", "HARD", ("loadId", "stationName"), "unload it"),
    )
}


def action_types_for(kind: str) -> tuple[str, ...]:
    """The action types an equipment kind must support: a transporter picks and drops, every
    other kind (agv, robot, fixture, tool, metrology) sets up, processes and dissolves."""
    who = "transporter" if kind == "transporter" else "unit"
    return tuple(a.action_type for a in ACTION_TYPES.values() if a.performed_by == who)
