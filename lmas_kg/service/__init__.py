"""The broker holon's services as one facade (`Service`) that the REST API or any other client
calls; see `facade.py`. It knows nothing of HTTP."""

from lmas_kg.service.config import ServiceConfig
from lmas_kg.service.errors import Conflict, NotFound, ServiceError
from lmas_kg.service.facade import Service
from lmas_kg.service.jobs import Job
from lmas_kg.service.system_knowledge import knowledge_summary

__all__ = [
    "Conflict",
    "Job",
    "NotFound",
    "Service",
    "ServiceConfig",
    "ServiceError",
    "knowledge_summary",
]
