"""What routes are given: the service, the settings, and the bearer-token check."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, Header, HTTPException, Request

from lmas_api.settings import Settings
from lmas_kg.service import Service


def get_service(request: Request) -> Service:
    service: Service = request.app.state.service  # set by create_app's lifespan
    return service


def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings  # set by create_app
    return settings


ServiceDep = Annotated[Service, Depends(get_service)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


def token_matches(settings: Settings, authorization: str | None) -> bool:
    """Whether `authorization` carries the configured bearer token (False when none is set)."""
    if settings.token is None or not authorization:
        return False
    scheme, _, presented = authorization.partition(" ")
    return scheme.lower() == "bearer" and hmac.compare_digest(
        presented.strip().encode(), settings.token.encode()
    )


def require_token(
    settings: SettingsDep,
    authorization: Annotated[str | None, Header(include_in_schema=False)] = None,
) -> None:
    """Mutating calls need the bearer token when one is configured."""
    if settings.token is not None and not token_matches(settings, authorization):
        raise HTTPException(
            401,
            "This call changes the system: send Authorization: Bearer <token>.",
            headers={"WWW-Authenticate": "Bearer"},
        )


def is_authorised(
    settings: SettingsDep,
    authorization: Annotated[str | None, Header(include_in_schema=False)] = None,
) -> bool:
    return token_matches(settings, authorization)


AuthDep = Annotated[None, Depends(require_token)]
AuthorisedDep = Annotated[bool, Depends(is_authorised)]
