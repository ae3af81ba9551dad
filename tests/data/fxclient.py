"""A minimal Foxglove WebSocket client (foxglove.websocket.v1) for the tests,
on the `websockets` package: what Foxglove's app does to watch a topic."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import time
from typing import Dict, List, Optional, Tuple

from conftest import ROOT
from websockets.sync.client import connect

# the protocol's names: foxglove-sdk 0.30 accepts "foxglove.sdk.v1" (the current
# name; Foxglove's app offers it first), older servers "foxglove.websocket.v1"
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
OP_MESSAGE_DATA = 0x01


def start_server(cfg: str, port: int = 0, extra: Optional[List[str]] = None) -> tuple:
    """`furuta-rt foxglove` in a subprocess; (process, port) once it listens."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "furuta_rt", "foxglove", "--config", cfg, "--port", str(port),
         *(extra or [])],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if "ws://" not in line:
        proc.kill()
        raise AssertionError(f"foxglove did not start: {line!r} {proc.communicate()[1]}")
    return proc, int(line.split("ws://", 1)[1].split()[0].rsplit(":", 1)[1])


class Client:
    def __init__(self, port: int) -> None:
        self._cm = connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, open_timeout=10)
        self.ws = self._cm.__enter__()
        self.server_info: Dict = {}
        self.channels: Dict[str, Dict] = {}  # topic -> advertised channel
        self.subs: Dict[int, str] = {}  # subscription id -> topic

    def handshake(self, topics: List[str], timeout_s: float = 10.0) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and not set(topics) <= set(self.channels):
            msg = self.ws.recv(timeout=max(0.01, end - time.monotonic()))
            if isinstance(msg, str):
                j = json.loads(msg)
                if j.get("op") == "serverInfo":
                    self.server_info = j
                elif j.get("op") == "advertise":
                    self.channels.update({c["topic"]: c for c in j["channels"]})
        missing = set(topics) - set(self.channels)
        assert not missing, f"not advertised: {missing}"
        subs = [{"id": i + 1, "channelId": self.channels[t]["id"]} for i, t in enumerate(topics)]
        self.subs = {s["id"]: t for s, t in zip(subs, topics)}
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def collect(
        self, n: int, topic: str = "/loop", timeout_s: float = 30.0
    ) -> Dict[str, List[Tuple[int, Dict]]]:
        """(log time ns, message) per topic until ``topic`` has ``n`` messages
        (or ``timeout_s`` passed: a loaded machine is slow, never wrong)."""
        out: Dict[str, List[Tuple[int, Dict]]] = {t: [] for t in self.subs.values()}
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and len(out[topic]) < n:
            try:
                msg = self.ws.recv(timeout=max(0.01, end - time.monotonic()))
            except TimeoutError:
                break
            if isinstance(msg, bytes) and msg[0] == OP_MESSAGE_DATA:
                sub, t_ns = struct.unpack_from("<IQ", msg, 1)
                out[self.subs[sub]].append((t_ns, json.loads(msg[13:])))
        return out

    def close(self) -> None:
        self._cm.__exit__(None, None, None)
