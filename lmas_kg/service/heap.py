"""Short pauses of the garbage collector in a server process.

A full collection of the cyclic garbage collector holds the GIL while it walks every object
it tracks: with the planner's modules and an h9 case loaded (some 200 000 objects) it took
0.1-0.35 s, and every thread waited, an order's answer among them. `settle` collects once
and freezes what is left (`gc.freeze`): later full collections walk only what came after
(15-40 ms on h9). Frozen objects are still freed when nothing refers to them; only cycles
among them are never collected, so the service settles at a few points: at its start, after
a case is loaded and after its first plan (when the planner's modules are in).
"""

from __future__ import annotations

import gc


def settle() -> None:
    """Collect now, then leave every object the process holds out of later collections."""
    gc.collect()
    gc.freeze()
