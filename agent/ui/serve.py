"""``rsg ui``: serve the sketch pad (``agent.ui.app``) until interrupted."""

from __future__ import annotations

import argparse
import socket
import sys
from pathlib import Path

from rsg.errors import UserError

EXTRA = "pip install 'rsg-a1[ui]'"
LOCAL_HOSTS = ("127.0.0.1", "localhost", "[::1]")  # as a Host header names them
ANY_ADDRESS = ("0.0.0.0", "::", "")


def allowed_hosts(host: str) -> list[str]:
    """The Host headers to answer: the local names, and the address served on; any host
    when every address is served (the user's choice to share it)."""
    if host in ANY_ADDRESS:
        return ["*"]
    return list(dict.fromkeys([f"[{host}]" if ":" in host else host, *LOCAL_HOSTS]))


def serve(args: argparse.Namespace) -> int:
    """Load the graph, bind ``--host``:``--port`` (0: a free port), say where on stderr and
    serve until interrupted."""
    try:
        import uvicorn

        from agent.ui.app import create_app
    except ImportError as err:
        raise UserError(f"rsg ui needs the ui extra ({err.name} is missing): {EXTRA}"
                        ) from None
    app = create_app(Path(args.path), Path(args.out), allowed_hosts(args.host))
    family = socket.AF_INET6 if ":" in args.host else socket.AF_INET
    with socket.create_server((args.host, args.port), family=family) as sock:
        host, port = sock.getsockname()[:2]
        shown = f"[{host}]" if ":" in host else host
        print(f"rsg ui: the sketch pad at http://{shown}:{port}/ (Ctrl-C stops it)",
              file=sys.stderr)
        uvicorn.Server(uvicorn.Config(app, log_level="warning")).run(sockets=[sock])
    return 0
