"""A real ``dtapp serve`` process for the service tests: a temporary SQLite file, a free
port, started and killed for real (SIGKILL for the crash tests)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx

TOKENS = {
    "token-uss-a-0123456789": {"name": "uss-a", "role": "operator"},
    "token-uss-b-0123456789": {"name": "uss-b", "role": "operator"},
    "token-authority-012345": {"name": "caa", "role": "authority"},
}
USS_A, USS_B, AUTHORITY = list(TOKENS)
GEO = {"lat": 47.3769, "lng": 8.5417, "alt_m": 420.0}
ORIGIN = "2024-05-01T08:00:00Z"


def tiny_map(shape: tuple[int, int, int] = (12, 12, 3), **top: Any) -> dict[str, Any]:
    """An open-air map with no UAVs, with a WGS84 origin and a time origin (F3548)."""
    return {
        "format": "dtapp-scenario/1",
        "name": "service-map",
        "grid": {"shape": list(shape), "voxel_size": 1.0, "corner_cutting": True, "geo": GEO},
        "time_origin": ORIGIN,
        "safety_buffer": 0.2,
        "uavs": [],
        **top,
    }


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    """``dtapp serve`` on ``folder/db.sqlite``; ``start`` waits until ``/healthz`` answers."""

    def __init__(
        self,
        folder: Path,
        the_map: dict[str, Any] | None = None,
        *,
        clock: str = "manual",
        window: float = 0.0,
        fault: str | None = None,
        extra: tuple[str, ...] = (),
    ) -> None:
        self.folder = folder
        self.map_file = folder / "map.json"
        if not self.map_file.exists():
            self.map_file.write_text(json.dumps(the_map or tiny_map()))
        self.tokens_file = folder / "tokens.json"
        self.tokens_file.write_text(json.dumps(TOKENS))
        self.db = folder / "db.sqlite"
        self.clock = clock
        self.window = window
        self.fault = fault
        self.extra = extra
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc: subprocess.Popen[bytes] | None = None

    def start(
        self, fault: str | None = None, timeout: float = 180.0, extra: tuple[str, ...] = ()
    ) -> Server:
        env = {**os.environ, "DTAPP_SERVICE_FAULT": fault or self.fault or ""}
        argv = [
            sys.executable, "-m", "dtapp.cli", "serve", str(self.map_file),
            "--db", str(self.db), "--port", str(self.port), "--tokens", str(self.tokens_file),
            "--clock", self.clock, "--batch-window", str(self.window), "--quiet",
            *self.extra, *extra,
        ]  # fmt: skip
        self.log = open(self.folder / "server.log", "ab")  # noqa: SIM115 - closed in stop
        self.proc = subprocess.Popen(argv, env=env, stdout=self.log, stderr=self.log)
        give_up = time.monotonic() + timeout
        while time.monotonic() < give_up:
            if self.proc.poll() is not None:
                raise RuntimeError(f"dtapp serve exited: {self.log_text()}")
            try:
                if httpx.get(self.url + "/healthz", timeout=2.0).status_code == 200:
                    return self
            except httpx.TransportError:
                pass
            time.sleep(0.2)
        raise RuntimeError(f"dtapp serve did not start: {self.log_text()}")

    def log_text(self) -> str:
        return (self.folder / "server.log").read_text(errors="replace")[-3000:]

    def client(self, token: str | None = USS_A) -> httpx.Client:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=300.0)

    def kill(self) -> None:
        """SIGKILL, as a power cut: nothing of the server runs after it."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
        self.wait()

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self.wait()

    def wait(self) -> int | None:
        code = None
        if self.proc is not None:
            code = self.proc.wait(timeout=60)
            self.log.close()
        self.proc = None
        return code


def put_operation(
    http: httpx.Client, uid: str, uav: dict[str, Any], request_id: str | None = None
) -> httpx.Response:
    return http.put(f"/v1/operations/{uid}", json={"request_id": request_id or uid, "uav": uav})


def uav(
    hub: tuple[int, int, int], delivery: tuple[int, int, int], t_init: float, **fields: Any
) -> dict[str, Any]:
    return {
        "hub": list(hub),
        "delivery": list(delivery),
        "t_init": t_init,
        "speed": 1.0,
        "radius": 0.4,
        "wait": 2.0,
        **fields,
    }
