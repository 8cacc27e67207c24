"""System knowledge: the seven input files (thesis update_system_knowledge; R1, R22)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from lmas_api.deps import AuthDep, ServiceDep
from lmas_api.schemas import (
    PROBLEMS,
    ExampleList,
    GenerateRequest,
    KnowledgeFiles,
    KnowledgeSummary,
)

router = APIRouter(prefix="/knowledge", tags=["knowledge"], responses=PROBLEMS)


@router.put("", response_model=KnowledgeSummary)
def put_knowledge(files: KnowledgeFiles, service: ServiceDep, _auth: AuthDep) -> dict[str, Any]:
    """Replace the system knowledge by a case's seven files (validated; all or nothing)."""
    return service.put_knowledge(files.files())


@router.get("")
def get_knowledge(service: ServiceDep) -> dict[str, Any]:
    """The seven files, as the knowledge graph holds them."""
    return service.get_knowledge()


@router.get("/summary", response_model=KnowledgeSummary)
def knowledge_summary(service: ServiceDep) -> dict[str, Any]:
    """What the loaded case contains."""
    return service.knowledge_summary()


@router.get("/examples", response_model=ExampleList)
def examples(service: ServiceDep) -> dict[str, Any]:
    """The shipped example cases and the benchmark cases the generator makes."""
    return {"examples": service.examples(), "benchmark_cases": service.benchmark_cases()}


@router.post("/examples/{name}", response_model=KnowledgeSummary)
def load_example(name: str, service: ServiceDep, _auth: AuthDep) -> dict[str, Any]:
    """Load a shipped example case by name."""
    return service.load_example(name)


@router.post("/generate", response_model=KnowledgeSummary)
def generate(body: GenerateRequest, service: ServiceDep, _auth: AuthDep) -> dict[str, Any]:
    """Generate a benchmark case (thesis tables 13/14) and load it."""
    return service.generate_case(body.case, body.seed)
