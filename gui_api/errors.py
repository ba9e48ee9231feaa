"""JSON errors of the REST API: ``{"error": code, "detail": text, "errors": [{"path", "message"}]}``.

422 names field paths (``body.scenes[0].cameras.cam1.roi``), 404 unknown ids, 409 conflicts
(a take during e-stop), 503 a target service that is not alive; 401/403 for the bearer token.
Bad input never reaches a 500: every exception type a request can raise is mapped here.
"""
from __future__ import annotations

import logging
import re
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from starlette.exceptions import HTTPException as StarletteHTTPException

log = logging.getLogger(__name__)


class FieldProblem(BaseModel):
    path: str
    message: str


class ErrorBody(BaseModel):
    error: str
    detail: str
    errors: list[FieldProblem] = []


class ApiError(Exception):
    def __init__(self, status: int, error: str, detail: str, errors: list[tuple[str, str]] | None = None,
                 headers: dict[str, str] | None = None):
        super().__init__(detail)
        self.status, self.error, self.detail = status, error, detail
        self.errors = errors or []
        self.headers = headers


def not_found(detail: str) -> ApiError:
    return ApiError(404, "not_found", detail)


def conflict(detail: str) -> ApiError:
    return ApiError(409, "conflict", detail)


def unavailable(detail: str) -> ApiError:
    return ApiError(503, "unavailable", detail)


def invalid(detail: str, errors: list[tuple[str, str]] | None = None) -> ApiError:
    return ApiError(422, "invalid", detail, errors)


def error_json(status: int, error: str, detail: str, errors: list[tuple[str, str]] | None = None,
               headers: dict[str, str] | None = None) -> JSONResponse:
    body = {"error": error, "detail": detail, "errors": [{"path": p, "message": m} for p, m in (errors or [])]}
    return JSONResponse(body, status_code=status, headers=headers)


def loc_path(loc: tuple | list) -> str:
    path = ""
    for p in loc:
        path += f"[{p}]" if isinstance(p, int) else (f".{p}" if path else str(p))
    return path


# documented on every route, so the OpenAPI schema names each error answer
ERRORS: dict[int | str, dict[str, Any]] = {
    404: {"model": ErrorBody, "description": "unknown id"},
    422: {"model": ErrorBody, "description": "invalid request; errors name the field paths"},
    503: {"model": ErrorBody, "description": "the target service is not alive"},
}
AUTH_ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"model": ErrorBody, "description": "missing bearer token"},
    403: {"model": ErrorBody, "description": "wrong bearer token"},
}
CONFLICT: dict[int | str, dict[str, Any]] = {409: {"model": ErrorBody, "description": "conflict (e.g. e-stop)"}}


def _allowed(app: FastAPI, path: str) -> list[str]:
    """Every method the OpenAPI document lists for the path template matching ``path``."""
    table = getattr(app.state, "allow_table", None)
    if table is None:
        table = []
        for template, ops in app.openapi().get("paths", {}).items():
            rx = re.compile("^" + re.sub(r"\\{[^/]+?\\}", "[^/]+", re.escape(template)) + "$")
            table.append((template.count("{"), rx, sorted(m.upper() for m in ops)))
        table.sort(key=lambda t: t[0])  # OpenAPI: a concrete path wins over a templated one
        app.state.allow_table = table
    for _, rx, methods in table:
        if rx.match(path):
            return methods
    return []


def install(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api_error(_req: Request, exc: ApiError) -> JSONResponse:
        return error_json(exc.status, exc.error, exc.detail, exc.errors, exc.headers)

    @app.exception_handler(RequestValidationError)
    async def _validation(_req: Request, exc: RequestValidationError) -> JSONResponse:
        errors = [(loc_path(e.get("loc", ())), str(e.get("msg", "invalid"))) for e in exc.errors()]
        detail = "; ".join(f"{p}: {m}" for p, m in errors) or "invalid request"
        return error_json(422, "invalid", detail, errors)

    @app.exception_handler(StarletteHTTPException)
    async def _http(req: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code == 400:  # FastAPI's "error parsing the body": an invalid body like any other
            return error_json(422, "invalid", f"body: {exc.detail}", [("body", str(exc.detail))])
        names = {404: "not_found", 405: "method_not_allowed", 401: "unauthorized", 403: "forbidden"}
        headers = dict(getattr(exc, "headers", None) or {})
        if exc.status_code == 405:  # Starlette names only the first matching route's methods
            headers["Allow"] = ", ".join(_allowed(app, req.url.path)) or headers.get("Allow", "")
        return error_json(exc.status_code, names.get(exc.status_code, "http_error"), str(exc.detail),
                          headers=headers or None)

    @app.exception_handler(Exception)
    async def _bug(req: Request, exc: Exception) -> JSONResponse:  # a bug, never bad input
        log.exception("unhandled error on %s %s", req.method, req.url.path)
        return error_json(500, "internal", f"{type(exc).__name__}: {exc}")
