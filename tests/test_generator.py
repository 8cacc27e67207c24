"""The benchmark case generator (issue 3): thesis section 6.5, tables 12-14."""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
from collections import Counter
from pathlib import Path

import pytest

from lmas_kg.cli.generate import add_generate_parser, run_generate
from lmas_kg.generator.cases import CASE_IDS, CASES
from lmas_kg.generator.generate import generate
from lmas_kg.generator.params import GeneratorError, GeneratorParams, parse_products
from lmas_kg.generator.pumps import catalogue
from lmas_kg.generator.summary import summary_table
from lmas_kg.knowledge.case import FILES, Case, read_json_files
from support.paths import ROOT

# Thesis tables 13 and 14 (h8, h9: this project's completion, see planning.md).
TABLE = {
    "l1": ("2 x A_1", (16, 6, 4), 32),
    "l2": ("2 x A_1", (16, 12, 6), 32),
    "l3": ("2 x A_1", (8, 12, 8), 32),
    "l4": ("C_1, C_2, C_3", (8, 11, 4), 45),
    "l5": ("C_1, C_2, C_3", (16, 41, 6), 45),
    "l6": ("C_1, C_2, C_3", (32, 41, 8), 45),
    "l7": ("A_3, B_2, C_1", (8, 12, 4), 51),
    "l8": ("A_3, B_2, C_1", (16, 47, 6), 51),
    "l9": ("A_3, B_2, C_1", (32, 47, 8), 51),
    "h1": ("4 x A_1", (16, 6, 4), 64),
    "h2": ("4 x A_1", (16, 12, 6), 64),
    "h3": ("4 x A_1", (8, 12, 8), 64),
    "h4": ("C_1, 2 x C_2, 2 x C_3", (8, 11, 4), 75),
    "h5": ("C_1, 2 x C_2, 2 x C_3", (16, 41, 6), 75),
    "h6": ("C_1, 2 x C_2, 2 x C_3", (32, 41, 8), 75),
    "h7": ("2 x A_3, 3 x B_2, C_1", (8, 12, 4), 107),
    "h8": ("2 x A_3, 3 x B_2, C_1", (16, 47, 6), 107),
    "h9": ("2 x A_3, 3 x B_2, C_1", (32, 47, 8), 107),
}
PUMP_OPERATIONS = {"A": 16, "B": 20, "C": 15}  # thesis table 12


def _products(text: str) -> tuple[tuple[str, int], ...]:
    return parse_products(text.replace(" x ", "x"))


def _case(case_id: str, seed: int = 0, **overrides) -> Case:
    return generate(CASES[case_id].params(**overrides), seed, name=case_id)


def _files_bytes(folder: Path) -> dict[str, bytes]:
    return {name: (folder / name).read_bytes() for name in FILES}


def _kinds(case: Case) -> tuple[set[str], set[str]]:
    spare = {e.id for e in case.equipment_types if e.spare_for is not None}
    transport = {e.id for e in case.equipment_types if e.is_transporter}
    return spare, transport


# --- the table ---------------------------------------------------------------------------


def test_eighteen_cases_match_thesis_tables():
    assert list(CASE_IDS) == list(TABLE)
    for cid, (products, tup, ops) in TABLE.items():
        bench = CASES[cid]
        assert bench.products == _products(products), cid
        assert bench.tuple == tup, cid
        assert bench.operations == ops, cid


def test_pump_catalogue_matches_table_12():
    pumps = catalogue()
    assert len(pumps) == 9
    for pump in pumps.values():
        assert len(pump.operations) == PUMP_OPERATIONS[pump.family], pump.id


def test_shipped_pump_data_is_the_shared_copy():
    shared = ROOT.parent / "shared" / "data" / "pumps.json"
    if not shared.is_file():
        pytest.skip("../shared is not present")
    packaged = ROOT / "lmas_kg" / "data" / "pumps.json"
    assert packaged.read_bytes() == shared.read_bytes()


# --- every case --------------------------------------------------------------------------


@pytest.mark.parametrize("case_id", CASE_IDS)
def test_case_is_byte_identical_across_runs(case_id, tmp_path):
    _case(case_id).write(tmp_path / "a")
    _case(case_id).write(tmp_path / "b")
    a, b = _files_bytes(tmp_path / "a"), _files_bytes(tmp_path / "b")
    assert a == b
    # and it reads back to the same case
    again = Case.from_json_files(read_json_files(tmp_path / "a"), name=case_id)
    assert again.to_json_files() == _case(case_id).to_json_files()


@pytest.mark.parametrize("case_id", CASE_IDS)
def test_case_invariants(case_id):
    bench = CASES[case_id]
    s, k, l_ = bench.tuple
    case = _case(case_id)
    spare, transport = _kinds(case)

    # products and operation counts (tables 12-14)
    order = case.orders.orders
    assert len(order) == 1
    assert tuple((i.assembly_type, i.quantity) for i in order[0].items) == bench.products
    assert order[0].earliest_start_s == 0.0
    instances = case.assemblies()
    n_ops = sum(len(case.assembly_type(a.assembly_type).operations) for a in instances)
    assert n_ops == TABLE[case_id][2]
    assert case.orders.optimization.time_limit_s == 60
    assert case.orders.optimization.completion_graph is True

    # S station types, named STATION_TYPE_i, each offering at most K operation types
    assert [st.id for st in case.station_types] == [f"STATION_TYPE_{i}" for i in range(1, s + 1)]
    ordered_ops = {op.operation_type for a in case.assembly_types for op in a.operations}
    for st in case.station_types:
        offered = [c.operation_type for c in st.capabilities]
        assert 1 <= len(offered) <= k
        assert len(offered) == min(k, len(ordered_ops))
        assert len(set(offered)) == len(offered)
        assert set(offered) <= ordered_ops
        # rt1 once in every station type; spares and transporters never build stations
        eq = Counter({e.equipment_type: e.count for e in st.equipment})
        assert eq["rt1"] == 1
        assert not set(eq) & (spare | transport)
        assert all(c >= 1 for c in eq.values())
    # every ordered operation type is offered
    offered_all = {c.operation_type for st in case.station_types for c in st.capabilities}
    assert offered_all == ordered_ops
    # combinations unique where the numbers allow it
    combos = [frozenset(c.operation_type for c in st.capabilities) for st in case.station_types]
    if min(k, len(ordered_ops)) < len(ordered_ops):
        assert len(set(combos)) == len(combos)

    # processing times: base x factor in [0.9, 1.1], rounded to 0.1 s; zero stays zero
    base = {op.operation_type: op.base_time_s for a in case.assembly_types for op in a.operations}
    for st in case.station_types:
        for cap in st.capabilities:
            b = base[cap.operation_type]
            if b == 0:
                assert cap.processing_time_s == 0.0
            else:
                assert 0.9 * b - 0.05 <= cap.processing_time_s <= 1.1 * b + 0.05
                assert round(cap.processing_time_s, 1) == cap.processing_time_s
        assert 120.0 <= st.setup_time_s <= 600.0

    # equipment: rt1 has exactly L units
    units = Counter(u.equipment_type for u in case.equipment)
    assert units["rt1"] == l_
    # every station type can be built from non-spare units
    for st in case.station_types:
        for req in st.equipment:
            assert units[req.equipment_type] >= req.count, (st.id, req.equipment_type)
    # any L distinct station types can coexist as far as rt2, rt3, ... go (default supply)
    building = {e.equipment_type for st in case.station_types for e in st.equipment}
    for t in building - {"rt1"}:
        needs = sorted(
            (e.count for st in case.station_types for e in st.equipment if e.equipment_type == t),
            reverse=True,
        )
        assert units[t] == sum(needs[:l_])
    # every station-building type has a spare type with at least one unit
    spare_of = {e.spare_for: e.id for e in case.equipment_types if e.spare_for is not None}
    for t in building:
        assert spare_of[t] == f"{t}_SPARE"
        assert units[spare_of[t]] >= 1
        assert case.equipment_type(spare_of[t]).kind == case.equipment_type(t).kind
    # at least one transporter; no equipment type without units
    assert sum(units[t] for t in transport) >= 1
    assert units["TRANSPORTER"] == 2
    assert all(units[e.id] >= 1 for e in case.equipment_types)
    kinds = {e.kind for e in case.equipment_types}
    assert kinds <= {"agv", "robot", "fixture", "tool", "metrology", "transporter"}

    # shop floor and unit placement
    sf = case.shop_floor
    assert (sf.rows, sf.cols, sf.cell_size_m, sf.resource_area) == (10, 10, 5.0, (0, 0))
    assert sf.station_cells is None
    assert all(u.location == (0, 0) for u in case.equipment)
    # ids unique and well-formed
    ids = [u.id for u in case.equipment]
    assert len(ids) == len(set(ids))
    parts = {p.id for p in case.part_types}
    for a in case.assembly_types:
        for op in a.operations:
            assert set(op.parts) <= parts


@pytest.mark.parametrize("case_id", CASE_IDS)
def test_case_passes_validation(case_id, tmp_path):
    from lmas_kg.knowledge.validation import validate_case_dir

    _case(case_id).write(tmp_path)
    result = validate_case_dir(tmp_path)
    conforms = getattr(result, "conforms", None)
    if conforms is None:  # a plain list of violations
        assert not result, result
    else:
        assert conforms, getattr(result, "text", result)


# --- determinism beyond one process --------------------------------------------------------


def test_l3_seed_0_golden_digest(tmp_path):
    """Pins the exact bytes of l3 at seed 0, so another machine or Python that draws
    differently fails here. Update the digest only when a default changes on purpose."""
    _case("l3").write(tmp_path)
    digest = hashlib.sha256()
    for name in FILES:
        digest.update(name.encode())
        digest.update((tmp_path / name).read_bytes())
    assert digest.hexdigest() == GOLDEN_L3_SEED_0


GOLDEN_L3_SEED_0 = "027ee4da4f47f76ce4fa05fc786cc927c19035339234469103a17114c58aa239"


def test_seed_changes_the_draws():
    a, b = _case("l3", 0), _case("l3", 1)
    assert a.station_types != b.station_types
    assert a.assembly_types == b.assembly_types


def test_quantities_do_not_change_the_factory():
    low, high = _case("l1"), _case("h1")
    for attr in ("station_types", "equipment_types", "equipment", "shop_floor", "part_types"):
        assert getattr(low, attr) == getattr(high, attr), attr
    assert low.orders != high.orders


def test_tuple_and_products_draw_the_same_case_as_the_id():
    by_id = _case("l7")
    by_hand = generate(
        GeneratorParams(8, 12, 4, parse_products("PUMP_TYPE_A_3,B_2,1xC_1")), 0, name="l7"
    )
    assert by_id.to_json_files() == by_hand.to_json_files()


# --- parameters ----------------------------------------------------------------------------


def test_k_beyond_the_operation_types_offers_all():
    case = generate(GeneratorParams(3, 50, 2, parse_products("A_1")), 0)
    for st in case.station_types:
        assert len(st.capabilities) == 16


def test_min_ops_per_station_keeps_coverage():
    case = _case("l4", min_ops_per_station=3)
    counts = [len(st.capabilities) for st in case.station_types]
    assert all(3 <= c <= 11 for c in counts)
    assert sum(counts) >= 45
    offered = {c.operation_type for st in case.station_types for c in st.capabilities}
    assert len(offered) == 45


def test_normal_spread_stays_within_bounds():
    case = _case("l5", time_distribution="normal", time_spread=0.2)
    base = {op.operation_type: op.base_time_s for a in case.assembly_types for op in a.operations}
    for st in case.station_types:
        for cap in st.capabilities:
            b = base[cap.operation_type]
            assert 0.8 * b - 0.05 <= cap.processing_time_s <= 1.2 * b + 0.05


def test_lean_supply_builds_each_station_type_once():
    case = _case("l6", supply_stations=1)
    units = Counter(u.equipment_type for u in case.equipment)
    for t, n in units.items():
        if t.startswith("rt") and "_SPARE" not in t and t != "rt1":
            assert n == max(
                e.count for st in case.station_types for e in st.equipment if e.equipment_type == t
            )


def test_layout_flags():
    case = _case(
        "l3",
        rows=6,
        cols=8,
        cell_size_m=4.0,
        resource_area=(5, 7),
        station_cell_count=12,
        unit_placement="random",
        transporters=3,
        spares_per_type=2,
        parts="none",
    )
    sf = case.shop_floor
    assert (sf.rows, sf.cols, sf.cell_size_m, sf.resource_area) == (6, 8, 4.0, (5, 7))
    assert len(sf.station_cells) == 12 and (5, 7) not in sf.station_cells
    assert all(0 <= u.location[0] < 6 and 0 <= u.location[1] < 8 for u in case.equipment)
    units = Counter(u.equipment_type for u in case.equipment)
    assert units["TRANSPORTER"] == 3
    assert all(n == 2 for t, n in units.items() if t.endswith("_SPARE"))
    assert case.part_types == ()


def test_uncoverable_tuple_is_an_error():
    with pytest.raises(GeneratorError, match="cannot offer all 16"):
        generate(GeneratorParams(2, 3, 1, parse_products("A_1")), 0)


# --- CLI -----------------------------------------------------------------------------------


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="lmas")
    add_generate_parser(parser.add_subparsers(dest="command", required=True))
    return run_generate(parser.parse_args(argv))


def test_cli_case(tmp_path, capsys):
    assert _run(["generate", "--case", "l3", "--seed", "0", str(tmp_path / "l3")]) == 0
    assert _files_bytes(tmp_path / "l3")
    _case("l3").write(tmp_path / "ref")
    assert _files_bytes(tmp_path / "l3") == _files_bytes(tmp_path / "ref")
    assert "32 operations" in capsys.readouterr().out


def test_cli_tuple_and_flags(tmp_path):
    out = tmp_path / "c"
    argv = [
        "generate",
        "--tuple",
        "4,8,2",
        "--products",
        "2xPUMP_TYPE_A_1,PUMP_TYPE_C_1",
        "--seed",
        "3",
        "--transporters",
        "4",
        "--speed",
        "agv=2.5",
        "--resource-area",
        "1,1",
        "--time-limit",
        "30",
        "--no-completion-graph",
        str(out),
    ]
    assert _run(argv) == 0
    files = read_json_files(out)
    items = files["customer_order.json"]["orders"][0]["items"]
    assert items == [
        {"assembly_type": "PUMP_TYPE_A_1", "quantity": 2},
        {"assembly_type": "PUMP_TYPE_C_1", "quantity": 1},
    ]
    assert len(files["station_type.json"]) == 4
    assert sum(u["equipment_type"] == "TRANSPORTER" for u in files["assembly_equipment.json"]) == 4
    assert all(
        e["speed_m_s"] == 2.5 for e in files["assembly_equipment_type.json"] if e["kind"] == "agv"
    )
    assert files["shop_floor.json"]["resource_area"] == [1, 1]
    assert files["customer_order.json"]["optimization"]["time_limit_s"] == 30
    assert files["customer_order.json"]["optimization"]["completion_graph"] is False
    json.dumps(files)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--case", "l10"], "unknown case id 'l10'"),
        (["--tuple", "8,x,8", "--products", "A_1"], "bad tuple"),
        (["--tuple", "8,12,8", "--products", "2xPUMP_TYPE_Z_1"], "unknown pump type"),
        (["--tuple", "8,12,8"], "needs --products"),
        (["--case", "l3", "--products", "A_1"], "goes with --tuple"),
        (["--tuple", "1,2,1", "--products", "A_1"], "cannot offer all"),
        (["--case", "l3", "--speed", "boat=3"], "bad --speed"),
        (["--case", "l3", "--resource-area", "20,20"], "outside the grid"),
        (["--case", "l1", "--equipment", "dedicated"], "L must equal S"),
    ],
)
def test_cli_errors_are_one_line(argv, message, tmp_path, capsys):
    assert _run(["generate", *argv, str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_summary_table_lists_all_cases():
    table = summary_table(0)
    lines = table.splitlines()
    assert len(lines) == 2 + 18
    for cid, (_p, _t, ops) in TABLE.items():
        row = next(line for line in lines if line.startswith(f"| {cid} |"))
        assert f"| {ops} |" in row


def test_params_are_frozen_and_replaceable():
    p = CASES["l1"].params()
    q = dataclasses.replace(p, transporters=5)
    assert p.transporters == 2 and q.transporters == 5


# --- shapes beyond the thesis: job shops and distinct products -----------------------------


def _job_shop(k: int) -> Case:
    """h7's product mix (51 operation types) on 51 one-machine station types, no setup."""
    params = dataclasses.replace(
        CASES["h7"].params(equipment="dedicated", setup_time_min_s=0.0, setup_time_max_s=0.0),
        station_types=51,
        max_ops_per_station=k,
        max_stations=51,
    )
    return generate(params, 0, name=f"js{k}")


@pytest.mark.parametrize("k", [1, 3])
def test_dedicated_equipment_makes_a_job_shop(k, tmp_path):
    from lmas_kg.knowledge.validation import validate_case_dir

    case = _job_shop(k)
    spare, transport = _kinds(case)
    units = Counter(u.equipment_type for u in case.equipment)
    offered_by = Counter(c.operation_type for st in case.station_types for c in st.capabilities)
    assert len(offered_by) == 51  # every operation type offered
    if k == 1:  # a pure job shop: each operation type on one machine
        assert set(offered_by.values()) == {1}
    for n, st in enumerate(case.station_types, start=1):
        assert len(st.capabilities) == k and st.setup_time_s == 0.0
        # one unit of a type of its own, and that type has exactly one unit: one machine
        assert [(e.equipment_type, e.count) for e in st.equipment] == [(f"rt{n}", 1)]
        assert units[f"rt{n}"] == 1 and units[f"rt{n}_SPARE"] == 1
    building = {e.equipment_type for st in case.station_types for e in st.equipment}
    assert building == set(units) - spare - transport
    # the order and the processing times are those of drawn equipment: only equipment differs
    drawn = generate(
        dataclasses.replace(
            CASES["h7"].params(), station_types=51, max_ops_per_station=k, max_stations=51
        ),
        0,
    )
    assert [st.capabilities for st in case.station_types] == [
        st.capabilities for st in drawn.station_types
    ]
    case.write(tmp_path)
    assert not validate_case_dir(tmp_path)


def test_distinct_products_order_each_unit_as_its_own_type(tmp_path):
    from lmas_kg.knowledge.validation import validate_case_dir

    params = CASES["h9"].params(distinct_products=True)
    case = generate(params, 0, name="distinct")
    items = [(i.assembly_type, i.quantity) for i in case.orders.orders[0].items]
    assert items == [
        ("PUMP_TYPE_A_3", 1), ("PUMP_TYPE_A_3_COPY2", 1),
        ("PUMP_TYPE_B_2", 1), ("PUMP_TYPE_B_2_COPY2", 1), ("PUMP_TYPE_B_2_COPY3", 1),
        ("PUMP_TYPE_C_1", 1),
    ]  # fmt: skip
    ops = [{o.operation_type for o in a.operations} for a in case.assembly_types]
    assert len(ops) == 6 and sum(map(len, ops)) == len(set().union(*ops)) == 107
    copy = case.assembly_type("PUMP_TYPE_B_2_COPY3")
    pump = catalogue()["PUMP_TYPE_B_2"]
    assert copy.precedence == tuple((f"{a}_COPY3", f"{b}_COPY3") for a, b in pump.precedence)
    assert [o.base_time_s for o in copy.operations] == [o.base_time_s for o in pump.operations]
    # every operation type, copies included, is offered by some station type
    offered = {c.operation_type for st in case.station_types for c in st.capabilities}
    assert offered == set().union(*ops)
    # a factory of its own: the copies' operation types change the draws
    assert case.station_types != generate(CASES["h9"].params(), 0).station_types
    case.write(tmp_path)
    assert not validate_case_dir(tmp_path)


def test_cli_equipment_and_distinct_products(tmp_path):
    out = tmp_path / "js"
    argv = ["generate", "--tuple", "32,1,32", "--products", "2xA_1", "--equipment",
            "dedicated", "--distinct-products", str(out)]  # fmt: skip
    assert _run(argv) == 0
    files = read_json_files(out)
    items = files["customer_order.json"]["orders"][0]["items"]
    assert [i["assembly_type"] for i in items] == ["PUMP_TYPE_A_1", "PUMP_TYPE_A_1_COPY2"]
    assert {len(st["equipment"]) for st in files["station_type.json"]} == {1}
