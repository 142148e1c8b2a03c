"""The served model's front door: MLflow's scoring app behind a guard on the request body.

MLflow's scoring server parses a JSON body with Python's recursive decoder: a body nested
deeper than the interpreter's recursion limit (``[[[[...]]]]`` 100 000 deep, 200 kB)
ends in a ``RecursionError`` and a 500. ``BodyGuard`` reads the body first and answers
413 above ``MAX_BODY_BYTES`` and 400 where arrays and objects nest deeper than
``MAX_DEPTH`` (a scan that skips strings), before the app sees it; a request within both
is replayed to the app unchanged. ``hst serve`` runs ``uvicorn`` on ``app`` below, with
the model MLflow's app loads named by ``MLFLOW_..._MODEL_PATH`` as ``mlflow models serve``
sets it (``pipelines.tracking.serve.serve_process``).
"""
from __future__ import annotations

import json

MAX_BODY_BYTES = 50_000_000
MAX_DEPTH = 32
"""A scoring request is ``{"dataframe_records": [{...}, ...]}``: depth 3."""


def nesting_depth(body: bytes, limit: int = MAX_DEPTH) -> int:
    """The deepest nesting of arrays and objects in JSON ``body`` (strings skipped), or
    ``limit + 1`` as soon as it is passed.

    >>> nesting_depth(b'{"a": [1, {"b": "[[["}]}'), nesting_depth(b"[" * 99, 10)
    (3, 11)
    """
    depth = deepest = 0
    in_str = escape = False
    for ch in body:
        if in_str:
            if escape:
                escape = False
            elif ch == 0x5C:            # backslash
                escape = True
            elif ch == 0x22:            # quote
                in_str = False
        elif ch == 0x22:
            in_str = True
        elif ch in (0x5B, 0x7B):        # [ {
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > limit:
                    return limit + 1
        elif ch in (0x5D, 0x7D):
            depth -= 1
    return deepest


class BodyGuard:
    """ASGI middleware: the body checked (module docstring), then the app called with it."""

    def __init__(self, app, max_bytes: int = MAX_BODY_BYTES, max_depth: int = MAX_DEPTH):
        self.app, self.max_bytes, self.max_depth = app, max_bytes, max_depth

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope.get("method") not in ("POST", "PUT"):
            return await self.app(scope, receive, send)
        chunks, size, more = [], 0, True
        while more:
            msg = await receive()
            if msg["type"] == "http.disconnect":
                return
            part = msg.get("body", b"")
            size += len(part)
            if size > self.max_bytes:
                return await _answer(send, 413, f"request body over {self.max_bytes} bytes")
            chunks.append(part)
            more = msg.get("more_body", False)
        body = b"".join(chunks)
        if nesting_depth(body, self.max_depth) > self.max_depth:
            return await _answer(send, 400, f"the JSON body nests deeper than "
                                 f"{self.max_depth} levels; a scoring request is "
                                 '{"dataframe_records": [{design parameter: value}]}')
        sent = False

        async def replay():
            nonlocal sent
            if sent:
                return await receive()
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}

        return await self.app(scope, replay, send)


async def _answer(send, status: int, message: str) -> None:
    payload = json.dumps({"error_code": "BAD_REQUEST", "message": message}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(payload)).encode())]})
    await send({"type": "http.response.body", "body": payload})


def _app():
    from mlflow.pyfunc.scoring_server.app import app as scoring
    return BodyGuard(scoring)


def __getattr__(name):          # ``uvicorn pipelines.tracking.serve_guard:app``
    if name == "app":
        return _app()
    raise AttributeError(name)
