"""Which strategy handles a failure, and why: replayed, asked for by the operator, or (AUTO)
predicted and compared.

AUTO predicts both strategies. The reorganisation by a bounded re-plan (`predict_limit_s`),
whose makespan the execution would then follow; its planning time is charged to the
simulated clock, and it is also what the decision itself costs: a local fix chosen after it
calls the spare that much later. The local fix by simulating it forward on a copy of the
state (a fresh in-memory store replaying the same run up to the failure). The earlier
completion wins (a tie: LOCAL_FIX).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import pyoxigraph as ox

from lmas_kg.disruption.local_fix import no_spare_reason
from lmas_kg.disruption.reorganization import Replan, replan
from lmas_kg.disruption.run import LOCAL_FIX, REORGANIZATION, Decision, Handling, SwitchHolon
from lmas_kg.holons.sparql import render
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.plan_graph import store_schedule
from lmas_kg.simulation.engine import Execution


@dataclass
class Choice:
    """What to do about one failure, and why."""

    reason: str
    spare: str | None = None  # LOCAL_FIX with this spare; None: REORGANIZATION
    delay_s: float = 0.0  # LOCAL_FIX: the spare is called this long after the failure
    replan: Replan | None = None  # REORGANIZATION: the plan to put in force (None: re-plan)
    predicted: dict[str, float | None] | None = None  # AUTO: both strategies' completions
    notes: dict[str, Any] = field(default_factory=dict)  # for the record, before the reason

    @property
    def strategy(self) -> str:
        return LOCAL_FIX if self.spare is not None else REORGANIZATION


def decide(smh: SwitchHolon, ctx: Handling, spare: str | None) -> Choice:
    """The strategy for the failure `ctx` (`spare`: the free spare for a local fix, if any)."""
    if smh.run.replay:
        return _replayed(smh.run.replay.pop(0), spare)
    requested = ctx.spec.strategy
    if requested == LOCAL_FIX:
        if spare is None:
            why = no_spare_reason(smh.case, ctx.unit)
            return Choice(why + ": falls back to REORGANIZATION", notes={"fallback": why})
        return Choice("operator: LOCAL_FIX", spare=spare)
    if requested == REORGANIZATION:
        return Choice("operator: REORGANIZATION")
    return _auto(smh, ctx, spare)


def _replayed(d: Decision, spare: str | None) -> Choice:
    if d.strategy == LOCAL_FIX and spare is not None:
        return Choice("replayed decision", spare=spare, delay_s=d.delay_s)
    plan = None if d.plan is None else Replan(d.plan, d.charge_s, None, None)
    return Choice("replayed decision", replan=plan)


def _auto(smh: SwitchHolon, ctx: Handling, spare: str | None) -> Choice:
    options = smh.options
    limit = options.predict_limit_s
    t0 = time.perf_counter()
    ro = replan(smh, smh.clock.now, limit if limit is not None else options.replan_limit_s)
    pred_ro = None if ro.plan is None else ro.plan.makespan_s
    delay = ro.charge_s if ro.plan is not None else 0.0  # what deciding cost
    pred_lf = None
    lf_wall = 0.0
    if spare is not None:
        t1 = time.perf_counter()
        pred_lf = predict_local_fix(smh, delay)
        lf_wall = time.perf_counter() - t1
    smh.run.prediction_wall_s += time.perf_counter() - t0
    predicted = {LOCAL_FIX: pred_lf, REORGANIZATION: pred_ro}
    notes = {
        "prediction_wall_s": {
            REORGANIZATION: round(ro.wall_s or 0.0, 3),
            LOCAL_FIX: round(lf_wall, 3),
        }
    }
    if pred_ro is not None and (pred_lf is None or pred_lf > pred_ro):
        why = f"auto: REORGANIZATION predicted {pred_ro:.1f} s" + (
            f" < LOCAL_FIX {pred_lf:.1f} s"
            if pred_lf is not None
            else f" ({no_spare_reason(smh.case, ctx.unit)})"
        )
        return Choice(why, replan=ro, predicted=predicted, notes=notes)
    if pred_lf is not None and spare is not None:
        why = f"auto: LOCAL_FIX predicted {pred_lf:.1f} s" + (
            f" <= REORGANIZATION {pred_ro:.1f} s"
            if pred_ro is not None
            else " (no new plan without the failed unit)"
        )
        return Choice(why, spare=spare, delay_s=delay, predicted=predicted, notes=notes)
    return Choice("auto: neither strategy can complete", predicted=predicted, notes=notes)


def predict_local_fix(smh: SwitchHolon, delay_s: float) -> float | None:
    """The completion time if this failure is fixed locally, `delay_s` after it: the same
    run replayed on a fresh in-memory store up to the failure, then the local fix,
    simulated to the end (None if it does not complete)."""
    skip = {ns.EXECUTION_GRAPH, ns.PLAN_GRAPH}
    store = KnowledgeStore(load_ontology=False)
    store.add_quads(
        q
        for q in smh.ex.store.quads()
        if not (isinstance(q.graph_name, ox.NamedNode) and q.graph_name.value in skip)
    )
    store_schedule(store, smh.original)
    ex = Execution(store, smh.case, noise=smh.ex.noise)
    smh.replaying_on(ex, [*smh.run.decisions, Decision(LOCAL_FIX, delay_s=delay_s)])
    ex.run()
    rows = store.select(render("executed_operations"))
    ends = [float(end.value) for r in rows if (end := r.get("end")) is not None]
    if len(ends) < len(smh.original.operations):
        return None
    return max(ends)
