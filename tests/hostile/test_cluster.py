"""Class 2, the embedded Dask cluster: nobody but this process gets in. Another process, with no
credentials or with TLS credentials of its own, cannot submit to the scheduler; the HTTP
servers Dask starts answer no route; nothing listens on 8787."""

from __future__ import annotations

import subprocess
import sys
import urllib.error
import urllib.request

import pytest

pytest.importorskip("distributed")
pytest.importorskip("cryptography")

from factorgraph_ai.sims.sweeps.engine import EngineOptions, open_engine  # noqa: E402

INTRUDER = """
import os, sys
from distributed import Client
from distributed.security import Security
address = sys.argv[1]
attempts = [(address, None), (address.replace("tls://", "tcp://"), None), (address, Security.temporary())]
for where, security in attempts:
    try:
        client = Client(where, security=security, timeout="5s")
        print("GOT IN", where, client.submit(os.getuid).result(timeout=10))
    except Exception as exc:
        print("refused", where, type(exc).__name__)
"""


def _status(port: int, path: str) -> int:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=5) as response:
            return response.status
    except urllib.error.HTTPError as exc:
        return exc.code


def test_another_process_cannot_submit_and_no_http_route_answers():
    with open_engine(EngineOptions(workers=1)) as engine:
        client = engine.client
        address = client.scheduler.address
        assert address.startswith("tls://127.0.0.1:") and not address.endswith(":8786")
        assert client.submit(sum, [1, 2]).result() == 3  # this process, with the credentials, gets in
        probe = subprocess.run(
            [sys.executable, "-c", INTRUDER, address], capture_output=True, text=True, timeout=120
        )
        assert "GOT IN" not in probe.stdout, probe.stdout
        assert probe.stdout.count("refused") == 3, probe.stdout + probe.stderr[-2000:]
        info = client.scheduler_info()
        ports = [info["services"]["dashboard"]] + [
            w["services"]["dashboard"] for w in info["workers"].values()
        ]
        assert 8787 not in ports
        for port in ports:
            for path in ("/", "/health", "/metrics", "/status", "/info/main/workers.html"):
                assert _status(port, path) == 404, (port, path)
