"""A local HTTP server that answers like the Gemini REST API (``generateContent``), for
testing the real ``google-genai`` client without the network (base URL override)."""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


@dataclass
class Reply:
    """One scripted reply: HTTP status, raw body, and a delay before it is sent."""

    status: int = 200
    body: bytes = b""
    delay_s: float = 0.0

    @classmethod
    def text(cls, text: str) -> Reply:
        """A successful answer whose candidate's text is ``text``."""
        body = {"candidates": [{"content": {"role": "model", "parts": [{"text": text}]},
                                "finishReason": "STOP", "index": 0}],
                "usageMetadata": {"promptTokenCount": 10, "candidatesTokenCount": 5},
                "modelVersion": "fake"}
        return cls(200, json.dumps(body).encode())

    @classmethod
    def error(cls, status: int, message: str = "fake error") -> Reply:
        body = {"error": {"code": status, "message": message, "status": "UNAVAILABLE"}}
        return cls(status, json.dumps(body).encode())


@dataclass
class FakeGemini:
    """Serves ``replies`` in order (the last repeats) to a POST on any path, or only on
    ``path`` when it is set (else 404); ``requests`` records (path, headers, names lower-case,
    JSON body) of every
    request."""

    replies: list[Reply]
    requests: list[tuple[str, dict, dict]] = field(default_factory=list)
    path: str = ""

    def __enter__(self) -> FakeGemini:
        fake = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:
                length = int(self.headers.get("Content-Length", 0))
                body = json.loads(self.rfile.read(length) or b"{}")
                headers = {k.lower(): v for k, v in self.headers.items()}
                fake.requests.append((self.path, headers, body))
                reply = fake.replies[min(len(fake.requests), len(fake.replies)) - 1]
                if fake.path and self.path != fake.path:
                    reply = Reply(404, b'{"error": {"message": "no such path"}}')
                time.sleep(reply.delay_s)
                try:
                    self.send_response(reply.status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(reply.body)))
                    self.end_headers()
                    self.wfile.write(reply.body)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (a timeout test)

            def log_message(self, *args) -> None:
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()
        return self

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.server.server_address[1]}"

    def __exit__(self, *exc) -> None:
        self.server.shutdown()
        self.server.server_close()
