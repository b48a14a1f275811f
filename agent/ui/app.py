"""The sketch pad's web app (FastAPI): the page and its JSON API.

* ``GET /``: the page (``index.html`` with ``sketchpad.js``: a canvas, no build step);
* ``GET /api/terrains``: the classes and their ranges;
* ``POST /api/query``: ``SketchQuery`` -> ``QueryAnswer``; read as JSON whatever its content
  type says (``curl -d`` sends a form's), since a query changes nothing;
* ``POST /api/run`` (JSON only, so another site's form cannot start one): ``RunRequest`` ->
  the run's id; ``GET /api/run/ID``: its state, progress, summary and decisions;
  ``GET /api/run/ID/video``: its ``run.mp4``. A run is found by the id the server made,
  never by a path the client names.

Bad input gets a 422 naming the field; only the hosts given are served (another name for
127.0.0.1 is refused: DNS rebinding).
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from importlib import resources
from pathlib import Path
from typing import Annotated, TypeVar

from fastapi import FastAPI, HTTPException, Request
from fastapi import Path as PathParam
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.trustedhost import TrustedHostMiddleware
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from pydantic import BaseModel, ValidationError

from agent.ui.api import QueryAnswer, RunRequest, SketchQuery, answer_query, terrain_classes
from agent.ui.runs import Busy, Run, RunWorker
from rsg.graph.cli import load_graph
from rsg.skills.library import SkillLibrary

MAX_BODY_BYTES = 1_000_000  # a stroke of the longest sketch is about 150 kB of JSON
RunId = Annotated[str, PathParam(pattern=r"^[0-9a-f]{32}$")]
M = TypeVar("M", bound=BaseModel)


def json_body(model: type[M], raw: bytes) -> M:
    """``raw`` JSON as ``model``; its errors as FastAPI's 422, located in the body."""
    try:
        return model.model_validate_json(raw)
    except ValidationError as err:
        raise RequestValidationError([{**e, "loc": ("body", *e["loc"])}
                                      for e in err.errors(include_url=False)]) from None


async def invalid(_: Request, err: Exception) -> JSONResponse:
    """A 422 naming each bad field (``loc``) and what is wrong, without echoing the input
    (it may be long, or hold a NaN that JSON cannot carry)."""
    assert isinstance(err, RequestValidationError)
    return JSONResponse({"detail": [{"loc": list(e["loc"]), "msg": e["msg"], "type": e["type"]}
                                    for e in err.errors()]}, status_code=422)


def page(name: str) -> str:
    """A file of the page, shipped beside this module."""
    return (resources.files("agent.ui") / name).read_text(encoding="utf-8")


def create_app(library: Path, out: Path, hosts: list[str]) -> FastAPI:
    """The app on the library at ``library`` (its graph loaded once, here), runs written
    under ``out``, answering requests addressed to ``hosts``."""
    graph = load_graph(library)
    worker = RunWorker(graph, SkillLibrary(library), out)

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        yield
        worker.close()

    app = FastAPI(title="RSG sketch pad", lifespan=lifespan, max_body_size=MAX_BODY_BYTES,
                  docs_url=None, redoc_url=None)  # their pages load scripts from a CDN
    app.add_middleware(TrustedHostMiddleware, allowed_hosts=hosts)
    app.add_exception_handler(RequestValidationError, invalid)
    index, script = page("index.html"), page("sketchpad.js")

    def found(run_id: str) -> Run:
        run = worker.get(run_id)
        if run is None:
            raise HTTPException(404, f"no run {run_id}")
        return run

    @app.get("/", response_class=HTMLResponse)
    def home() -> str:
        return index

    @app.get("/sketchpad.js")
    def sketchpad() -> Response:
        return Response(script, media_type="text/javascript")

    @app.get("/api/terrains")
    def terrains() -> list[dict]:
        return terrain_classes()

    @app.post("/api/query")
    async def query(request: Request) -> QueryAnswer:
        return answer_query(graph, json_body(SketchQuery, await request.body()))

    @app.post("/api/run", status_code=202)
    def start_run(request: RunRequest) -> dict:
        try:
            return worker.submit(request).view()
        except Busy as err:
            raise HTTPException(429, str(err)) from None

    @app.get("/api/run/{run_id}")
    def run_state(run_id: RunId) -> dict:
        return found(run_id).view()

    @app.get("/api/run/{run_id}/video")
    def run_video(run_id: RunId) -> FileResponse:
        run = found(run_id)
        if run.view()["video"] is None:
            raise HTTPException(404, f"run {run_id} has no video (yet)")
        return FileResponse(run.out / "run.mp4", media_type="video/mp4")

    return app
