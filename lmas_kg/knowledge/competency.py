"""The competency questions of thesis section 6.1.1 (a)-(e), asked of Holontology and of the
reference ontologies the thesis evaluated (its table 8), from live SPARQL queries.

Each question has one SELECT query per ontology under `queries/competency/<ontology>/`,
adapted to that ontology's terminology as the thesis did; a query's rows are the example
terms of a "yes", no rows is a "no". MASON and MSDL are checked against the published table 8;
BaSyS and MaRCO have no public OWL file, so their columns stand as published, and so do MASON's
and MSDL's when their files are not found; SAREF4INMA and IOF Core are modern peers the thesis
did not have. The reference ontologies are read from a
folder (`--reference-dir`, the environment variable `LMAS_REFERENCE_ONTOLOGIES`, or
`../shared/data/ontologies` beside the source checkout), never copied into the project.

The ABox queries under `queries/abox/` ask the same questions of a loaded case
(`abox_answers`).
"""

from __future__ import annotations

import os
import re
import textwrap
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pyoxigraph as ox

from lmas_kg.knowledge.resources import ontology_file, query
from lmas_kg.knowledge.store import ONTOLOGY_FILES, KnowledgeStore
from lmas_kg.knowledge.store import Row as StoreRow

REFERENCE_DIR_ENV = "LMAS_REFERENCE_ONTOLOGIES"
# A source checkout beside the workplace's shared folder: <root>/../shared/data/ontologies.
DEFAULT_REFERENCE_DIR = Path(__file__).resolve().parents[3] / "shared/data/ontologies"


@dataclass(frozen=True)
class Question:
    key: str
    name: str
    text: str
    requirement: str


QUESTIONS: tuple[Question, ...] = (
    Question("a", "a_transport", "Is there the capacity to execute a transport?", "Transport"),
    Question(
        "b",
        "b_move_resources",
        "Is there the capacity to move assembly equipment/resources to a specific place?",
        "Mobile resources",
    ),
    Question(
        "c",
        "c_temporary_stations",
        "Is it possible to group a set of entities capable of executing assembly tasks? "
        "With a temporal character?",
        "Temporary stations",
    ),
    Question(
        "d",
        "d_resource_schedules",
        "Is there the possibility to assign schedules to resources?",
        "Individual order routes",
    ),
    Question(
        "e",
        "e_shop_floor_places",
        "Is it possible to represent physical places of the shop floor?",
        "Organization levels",
    ),
)

# Thesis table 8 as published ("-" = no); the answers of MASON and MSDL are re-checked live.
THESIS_TABLE_8: Mapping[str, Mapping[str, tuple[str, ...]]] = {
    "mason": {
        "a": ("Handling",),
        "b": (),
        "c": (),
        "d": ("Human Operation",),
        "e": ("Shop Floor",),
    },
    "msdl": {"a": ("Stock Material",), "b": (), "c": (), "d": (), "e": ()},
    "basys": {"a": ("C2Transport",), "b": ("C2 MoveToPos",), "c": (), "d": (), "e": ()},
    "marco": {
        "a": ("Transporting", "Collaborative"),
        "b": ("Moving", "Collaborative"),
        "c": ("DeviceCombination", "RealDeviceCombination", "Station"),
        "d": (),
        "e": ("Area/Site/Cell",),
    },
}


@dataclass(frozen=True)
class Ontology:
    """A column of the table: an ontology evaluated live from files, or published answers."""

    key: str
    title: str
    files: tuple[str, ...] = ()  # relative to the reference folder; empty = not live
    published: bool = False
    in_thesis: bool = False


HOLONTOLOGY = "holontology"

COLUMNS: tuple[Ontology, ...] = (
    Ontology("mason", "MASON", ("mason.owl",), in_thesis=True),
    Ontology("msdl", "MSDL", ("MSDL.owl",), in_thesis=True),
    Ontology("basys", "BaSyS", published=True, in_thesis=True),
    Ontology("marco", "MaRCO", published=True, in_thesis=True),
    Ontology("saref4inma", "SAREF4INMA", ("saref4inma.rdf",)),
    Ontology("iof", "IOF Core", ("iof/Core.rdf", "iof/bfo.rdf", "iof/AnnotationVocabulary.rdf")),
    Ontology(HOLONTOLOGY, "Holontology"),
)
COLUMN_KEYS = tuple(c.key for c in COLUMNS)


@dataclass(frozen=True)
class Term:
    iri: str
    label: str | None = None

    @property
    def name(self) -> str:
        """The local name, or the label where the local name is an opaque code (BFO_0000029)."""
        local = re.split(r"[#/]", self.iri.rstrip("/#"))[-1]
        if self.label and (not local or re.fullmatch(r"[A-Za-z]+_\d+", local)):
            return self.label
        return local or self.iri


@dataclass(frozen=True)
class Answer:
    """One cell: `live` (from a query), `published` (thesis table 8), `missing` or `error`."""

    status: str
    terms: tuple[str, ...] = ()
    detail: str = ""
    iris: tuple[str, ...] = ()

    @property
    def yes(self) -> bool:
        return bool(self.terms)

    @property
    def available(self) -> bool:
        return self.status in ("live", "published")

    def cell(self) -> str:
        if self.status == "missing":
            return "(not found)"
        if self.status == "error":
            return "(error)"
        return "yes: " + ", ".join(self.terms) if self.terms else "-"


@dataclass
class Row:
    question: Question
    answers: dict[str, Answer] = field(default_factory=dict)


class CompetencyError(RuntimeError):
    """An ontology file could not be read."""


# -- loading ontologies --------------------------------------------------------------------

_FORMATS = {
    ".ttl": ox.RdfFormat.TURTLE,
    ".nt": ox.RdfFormat.N_TRIPLES,
    ".n3": ox.RdfFormat.N3,
    ".owl": ox.RdfFormat.RDF_XML,
    ".rdf": ox.RdfFormat.RDF_XML,
    ".xml": ox.RdfFormat.RDF_XML,
    ".owx": ox.RdfFormat.RDF_XML,
}


def load_ontology(paths: Iterable[Path | str]) -> ox.Store:
    """An in-memory store holding the given RDF/XML or Turtle files in its default graph.

    A file's syntax is chosen by its suffix; a `.owl` that is not RDF/XML is retried as
    Turtle, since Protégé writes both under that suffix.
    """
    store = ox.Store()
    for p in paths:
        path = Path(p)
        if not path.is_file():
            raise CompetencyError(f"{path}: no such file")
        first = _FORMATS.get(path.suffix.lower(), ox.RdfFormat.RDF_XML)
        candidates = [first] + [
            f for f in (ox.RdfFormat.RDF_XML, ox.RdfFormat.TURTLE) if f != first
        ]
        errors = []
        for fmt in candidates:
            try:
                triples = list(ox.parse(path=str(path), format=fmt, rename_blank_nodes=True))
            except (SyntaxError, ValueError, OSError) as exc:
                errors.append(f"{fmt}: {exc}")
                continue
            store.extend(ox.Quad(t.subject, t.predicate, t.object) for t in triples)
            break
        else:
            raise CompetencyError(f"{path}: not RDF/XML or Turtle ({errors[0]})")
    return store


def holontology_files() -> list[Path]:
    return [ontology_file(name) for name in ONTOLOGY_FILES]


def reference_dir(option: str | Path | None = None) -> Path:
    """The folder of reference ontologies: the option, else the environment, else the default."""
    if option:
        return Path(option)
    env = os.environ.get(REFERENCE_DIR_ENV)
    return Path(env) if env else DEFAULT_REFERENCE_DIR


# -- asking the questions ------------------------------------------------------------------


def ask(store: ox.Store, folder: str, question: Question) -> Answer:
    """Run one question's query for one ontology (`queries/competency/<folder>/`)."""
    text = query(f"competency/{folder}/{question.name}.rq")
    labels: dict[str, list[ox.Literal]] = {}
    solutions = store.query(text)
    if not isinstance(solutions, ox.QuerySolutions):
        raise CompetencyError(f"queries/competency/{folder}/{question.name}.rq is not a SELECT")
    for solution in solutions:
        term = solution["term"]
        if isinstance(term, ox.NamedNode):
            found = labels.setdefault(term.value, [])
            label = solution["label"]
            if isinstance(label, ox.Literal) and label not in found:
                found.append(label)
    terms = [Term(iri, _best_label(found)) for iri, found in labels.items()]
    return Answer("live", tuple(t.name for t in terms), iris=tuple(t.iri for t in terms))


def _best_label(labels: Sequence[ox.Literal]) -> str | None:
    """An English (or untagged) label if there is one, else any."""
    ranked = sorted(
        labels,
        key=lambda x: (x.language not in (None, "en"), not (x.language or "en").startswith("en")),
    )
    return ranked[0].value if ranked else None


def ask_all(store: ox.Store, folder: str) -> dict[str, Answer]:
    return {q.key: ask(store, folder, q) for q in QUESTIONS}


def _published(key: str) -> dict[str, Answer]:
    return {q: Answer("published", terms) for q, terms in THESIS_TABLE_8[key].items()}


def _without_files(key: str, absent: Sequence[Path]) -> dict[str, Answer]:
    """A column whose files are not found: the thesis's published answers where it has them
    (MASON, MSDL), else `missing`."""
    if key in THESIS_TABLE_8:
        return _published(key)
    note = f"not found: {', '.join(str(p) for p in absent)}"
    return {q.key: Answer("missing", detail=note) for q in QUESTIONS}


def competency_table(
    ontologies_dir: Path | str | None = None, *, holontology: Path | str | None = None
) -> list[Row]:
    """Table 8 reproduced: one row per question, one answer per column of `COLUMNS`.

    `ontologies_dir` is the folder of reference ontologies (default: `reference_dir()`);
    `holontology` a file to evaluate in Holontology's column instead of the shipped sources
    (e.g. an exported OWL). A missing folder or file gives `missing` answers in its column.
    """
    ref = reference_dir(ontologies_dir)
    columns: dict[str, dict[str, Answer]] = {}
    for column in COLUMNS:
        if column.published:
            columns[column.key] = _published(column.key)
            continue
        if column.key == HOLONTOLOGY:
            paths = [Path(holontology)] if holontology else holontology_files()
        else:
            paths = [ref / f for f in column.files]
            absent = [p for p in paths if not p.is_file()]
            if absent:
                columns[column.key] = _without_files(column.key, absent)
                continue
        try:
            columns[column.key] = ask_all(load_ontology(paths), column.key)
        except (CompetencyError, SyntaxError, ValueError, OSError) as exc:
            columns[column.key] = {q.key: Answer("error", detail=str(exc)) for q in QUESTIONS}
    return [Row(q, {k: columns[k][q.key] for k in COLUMN_KEYS}) for q in QUESTIONS]


def thesis_agreement(rows: Sequence[Row]) -> list[tuple[str, str, bool, bool]]:
    """For MASON and MSDL answered live: (column, question, live yes, thesis yes) per cell."""
    out = []
    for row in rows:
        for key in ("mason", "msdl"):
            answer = row.answers[key]
            if answer.status == "live":
                thesis = bool(THESIS_TABLE_8[key][row.question.key])
                out.append((key, row.question.key, answer.yes, thesis))
    return out


# -- printing ------------------------------------------------------------------------------


def _wrap(text: str, width: int) -> list[str]:
    return textwrap.wrap(text, width, break_long_words=False, break_on_hyphens=False) or [""]


def format_table(rows: Sequence[Row], *, titles: Mapping[str, str] | None = None) -> str:
    """The table as text: questions as rows, ontologies as columns, cells wrapped.

    A column whose ontology files were not found at all is left out.
    """
    titles = {c.key: c.title for c in COLUMNS} | dict(titles or {})
    keys = [k for k in COLUMN_KEYS if any(r.answers[k].status != "missing" for r in rows)]
    marks = {k: "*" for k in keys if all(r.answers[k].status == "published" for r in rows)}
    heads = {k: titles[k] + marks.get(k, "") for k in keys}
    widths = {}
    for k in keys:
        texts = [r.answers[k].cell() for r in rows]
        longest_word = max((len(w) for c in texts for w in c.split()), default=1)
        widths[k] = max(len(heads[k]), min(30, max(longest_word + 5, 12)))
    first = max(len("Query"), *(len(f"({r.question.key})") for r in rows))

    def line(cells: Sequence[list[str]], col_widths: Sequence[int]) -> list[str]:
        height = max(len(c) for c in cells)
        return [
            " | ".join(
                (c[i] if i < len(c) else "").ljust(w)
                for c, w in zip(cells, col_widths, strict=True)
            ).rstrip()
            for i in range(height)
        ]

    col_widths = [first, *(widths[k] for k in keys)]
    header: list[list[str]] = [["Query"], *([heads[k]] for k in keys)]
    out = line(header, col_widths)
    out.append("-+-".join("-" * w for w in col_widths))
    for r in rows:
        cells = [[f"({r.question.key})"]]
        cells += [_wrap(r.answers[k].cell(), widths[k]) for k in keys]
        out.extend(line(cells, col_widths))
        out.append("-+-".join("-" * w for w in col_widths))
    return "\n".join(out)


def _published_for_lack_of_files(rows: Sequence[Row]) -> bool:
    live_columns = {c.key for c in COLUMNS if c.files}
    return any(r.answers[k].status == "published" for r in rows for k in live_columns)


def format_report(
    rows: Sequence[Row], ref: Path, *, titles: Mapping[str, str] | None = None
) -> str:
    parts = [
        "Competency questions (thesis 6.1.1) and ontology evaluation (thesis table 8),",
        "reproduced from live SPARQL queries (queries/competency/<ontology>/*.rq):",
        "",
    ]
    for q in QUESTIONS:
        parts += textwrap.wrap(
            f"({q.key}) {q.text} ({q.requirement})",
            96,
            initial_indent="  ",
            subsequent_indent="      ",
        )
    parts += ["", format_table(rows, titles=titles), ""]
    parts.append(
        "* as published in thesis table 8: no public OWL file to query"
        + (", or its file was not found." if _published_for_lack_of_files(rows) else ".")
    )
    parts.append("SAREF4INMA and IOF Core (with BFO 2020) were not in the thesis: modern peers.")
    problems = {
        (k, a.status, a.detail)
        for r in rows
        for k, a in r.answers.items()
        if a.status in ("missing", "error")
    }
    if any(status == "missing" for _, status, _ in problems) and not ref.is_dir():
        parts += textwrap.wrap(
            f"The reference ontologies folder {ref} is missing: MASON and MSDL are shown as "
            "published, SAREF4INMA and IOF Core are left out (give --reference-dir DIR or set "
            f"{REFERENCE_DIR_ENV} to query them live).",
            96,
            break_long_words=False,
            break_on_hyphens=False,
        )
    else:
        for key, status, detail in sorted(problems):
            parts.append(f"{dict((c.key, c.title) for c in COLUMNS)[key]}: {status}: {detail}")
    agreement = thesis_agreement(rows)
    if agreement:
        same = sum(live == thesis for _, _, live, thesis in agreement)
        parts.append(
            f"MASON and MSDL agree with thesis table 8 in {same} of {len(agreement)} "
            "yes/no answers."
        )
        for key, question_key, live, thesis in agreement:
            if live != thesis:
                parts.append(
                    f"  differs: {key.upper()} ({question_key}) live {'yes' if live else 'no'}, "
                    f"thesis {'yes' if thesis else 'no'}"
                )
    return "\n".join(parts)


# -- ABox questions about a loaded case ----------------------------------------------------

ABOX_QUERIES: Mapping[str, str] = {
    "a": "abox/a_transporters.rq",
    "b": "abox/b_mobile_units.rq",
    "c": "abox/c_formable_stations.rq",
    "d": "abox/d_resource_schedules.rq",
    "e": "abox/e_shop_floor_cells.rq",
}


def abox_answers(
    store: KnowledgeStore, keys: Iterable[str] = ABOX_QUERIES
) -> dict[str, list[StoreRow]]:
    """The ABox questions asked of a `KnowledgeStore` holding a case (and maybe a plan)."""
    return {k: store.select(query(ABOX_QUERIES[k])) for k in keys}
