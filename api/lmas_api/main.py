"""The FastAPI application: a thin layer over `lmas_kg.service.Service`."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from anyio import to_thread
from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.staticfiles import StaticFiles
from fastapi_offline import FastAPIOffline

from lmas_api import errors
from lmas_api.routes import (
    disruptions,
    equipment,
    events,
    floor,
    holons,
    jobs,
    knowledge,
    ontology,
    orders,
    planning,
    schedule,
    simulation,
    snapshot,
    sparql,
    ui,
)
from lmas_api.settings import Settings
from lmas_kg import __version__
from lmas_kg.knowledge.sparql_endpoint import EndpointConfig
from lmas_kg.service import Service, ServiceConfig

STATIC = Path(__file__).parent / "static"


def service_config(settings: Settings) -> ServiceConfig:
    return ServiceConfig(
        plan_time_limit_s=settings.plan_time_limit_s,
        live_time_limit_s=settings.live_time_limit_s,
        live_mode=settings.live_mode,
        plan_threads=settings.plan_threads,
        default_speed=settings.simulation_speed,
        devices=settings.devices,
        mqtt_url=settings.mqtt,
        device_speed=settings.device_speed,
        settle_heap=True,
        sparql=EndpointConfig(
            timeout_s=settings.sparql_timeout_s,
            max_result_bytes=settings.sparql_max_result_bytes,
            max_concurrent=settings.sparql_max_concurrent,
            allow_update=settings.sparql_update,
            allow_load=settings.sparql_load,
            allow_service=settings.sparql_service,
            isolation=settings.sparql_isolation,
        ),
    )


def create_app(settings: Settings | None = None, service: Service | None = None) -> FastAPI:
    """The app for `settings` (default: from the environment). The service (and its store)
    is opened at startup and closed at shutdown, unless one is given."""
    settings = settings or Settings.from_env()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        own = service is None
        # routes are plain functions run in a thread pool; a burst of order submissions
        # waiting for their turn must not take every thread from the reads
        to_thread.current_default_thread_limiter().total_tokens = settings.worker_threads
        svc = service or Service.open(settings.store_path, service_config(settings))
        app.state.service = svc
        svc.start()
        try:
            yield
        finally:
            if own:
                svc.close()

    # /docs (Swagger UI) and /redoc from the package's own copies, not a CDN: the service
    # runs on factory networks without internet access, like the operator page
    app = FastAPIOffline(
        title="lmas-kg",
        version=__version__,
        summary="Knowledge-graph control service for Line-Less Mobile Assembly Systems",
        description="The broker holon's services over REST, a SPARQL 1.1 endpoint at "
        "/sparql, the ontology at /ontology and the operator page at /.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    errors.install(app)
    for module in (knowledge, orders, jobs, planning, schedule, snapshot, holons, simulation,
                   disruptions, equipment, events, floor, sparql, ontology, ui):  # fmt: skip
        app.include_router(module.router)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    app.add_middleware(errors.JsonBodyGuard, max_depth=settings.max_json_depth)
    app.add_middleware(errors.BodySizeLimit, max_bytes=settings.max_body_bytes)
    if settings.cors_origins:  # outermost: a refused request's problem carries it too
        app.add_middleware(
            CORSMiddleware,
            allow_origins=list(settings.cors_origins),
            allow_methods=["GET", "POST", "PUT", "DELETE"],
            allow_headers=["Authorization", "Content-Type", "Idempotency-Key", "Accept"],
        )
    return app
