"""Helpers for driving `biped-sim serve` from Python: start it on a free port, talk
socketcand to it with python-can, bridge it to a python-can virtual bus, read its
counters."""

from __future__ import annotations

import contextlib
import logging
import os
import re
import socket
import subprocess
import threading
import time
import uuid
from pathlib import Path

import can
import cantools

# python-can logs a warning each time a recv() chunk ends inside a message: normal.
logging.getLogger("can.interfaces.socketcand").setLevel(logging.ERROR)

ROOT = Path(__file__).resolve().parents[2]
DBC_PATH = ROOT / "firmware" / "biped.dbc"


def sim_binary() -> str:
    """The biped-sim executable: $BIPED_SIM (set by run.sh), else target/release."""
    env = os.environ.get("BIPED_SIM")
    if env:
        return env
    for d in [os.environ.get("CARGO_TARGET_DIR"), str(ROOT / "target")]:
        if d and Path(d, "release", "biped-sim").exists():
            return str(Path(d, "release", "biped-sim"))
    raise RuntimeError("biped-sim not built: run tests/python/run.sh or set BIPED_SIM")


def load_dbc() -> cantools.database.Database:
    return cantools.database.load_file(str(DBC_PATH))


class OutputReader:
    """Drains a child's stdout and stderr into lists from the moment it starts.

    Reading the child's stdout with `select` and `readline` loses lines: `readline` pulls
    every line the pipe holds into the file's buffer, where `select` no longer sees them,
    so a second line printed in the same burst as the first is waited for in vain. Two
    threads own the pipes instead, and the caller waits on a condition."""

    def __init__(self, proc: subprocess.Popen):
        self.proc = proc
        self.stdout: list[str] = []
        self.stderr: list[str] = []
        self._cv = threading.Condition()
        self._open = 2
        for stream, sink in [(proc.stdout, self.stdout), (proc.stderr, self.stderr)]:
            threading.Thread(target=self._drain, args=(stream, sink), daemon=True).start()

    def _drain(self, stream, sink):
        for line in stream:
            with self._cv:
                sink.append(line)
                self._cv.notify_all()
        with self._cv:
            self._open -= 1
            self._cv.notify_all()

    def wait_for(self, pattern: str, timeout: float) -> re.Match | None:
        """The first stdout line matching `pattern` (re.match), waiting up to `timeout` s;
        None when the time runs out or the child closes its stdout first."""
        deadline = time.monotonic() + timeout
        seen = 0
        with self._cv:
            while True:
                for line in self.stdout[seen:]:
                    if m := re.match(pattern, line):
                        return m
                seen = len(self.stdout)
                left = deadline - time.monotonic()
                if left <= 0 or self._open == 0:
                    return None
                self._cv.wait(min(left, 0.1))

    def wait_closed(self, timeout: float):
        """Waits (up to `timeout` s) until both pipes are drained to their end."""
        deadline = time.monotonic() + timeout
        with self._cv:
            while self._open and time.monotonic() < deadline:
                self._cv.wait(0.1)

    def stderr_text(self) -> str:
        with self._cv:
            return "".join(self.stderr)


class SimServer:
    """`biped-sim serve --port 0 ARGS...`, its port read from stdout."""

    def __init__(self, *args: str, startup_timeout: float = 20.0):
        self.args = ["serve", "--port", "0", *args]
        self.proc = subprocess.Popen(
            [sim_binary(), *self.args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            bufsize=1,
        )
        self.output = OutputReader(self.proc)
        # Every line of stdout and stderr, as the child printed them.
        self.lines = self.output.stdout
        self.stderr = self.output.stderr
        m = self.output.wait_for(r"listening on ([0-9.]+):(\d+)", startup_timeout)
        if not m:
            self.stop()
            self.output.wait_closed(5)
            raise RuntimeError(
                f"biped-sim did not start within {startup_timeout} s: "
                f"stdout {self.output.stdout!r}, stderr {self.output.stderr_text()!r}"
            )
        self.host, self.port = m.group(1), int(m.group(2))

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    def bus(self, **kw) -> can.BusABC:
        return can.Bus(interface="socketcand", host=self.host, port=self.port, channel="can0", **kw)

    def raw(self, timeout: float = 5.0) -> "RawClient":
        return RawClient(self.host, self.port, timeout)

    def stats(self) -> dict[str, float | str]:
        with self.raw() as c:
            return c.stats()


class RawClient:
    """A bare TCP client speaking socketcand by hand."""

    def __init__(self, host: str, port: int, timeout: float = 5.0):
        self.sock = socket.create_connection((host, port), timeout=timeout)
        self.buf = b""
        assert self.read_element() == "< hi >"

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        with contextlib.suppress(OSError):
            self.sock.close()

    def send(self, data: bytes | str):
        if isinstance(data, str):
            data = data.encode("ascii")
        self.sock.sendall(data)

    def read_element(self) -> str:
        """The next `< ... >` element."""
        while True:
            start = self.buf.find(b"<")
            end = self.buf.find(b">", start + 1) if start >= 0 else -1
            if start >= 0 and end >= 0:
                el = self.buf[start : end + 1].decode("ascii", "replace")
                self.buf = self.buf[end + 1 :]
                return el
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("closed")
            self.buf += chunk

    def expect(self, prefix: str) -> str:
        """Reads elements until one starts with `prefix` (frames in between skipped)."""
        while True:
            el = self.read_element()
            if el.startswith(prefix):
                return el

    def handshake(self, channel: str = "can0"):
        self.send(f"< open {channel} >")
        assert self.read_element() == "< ok >"
        self.send("< rawmode >")
        assert self.read_element() == "< ok >"

    def stats(self) -> dict[str, float | str]:
        """The `< stats >` extension's counters (numbers as floats)."""
        self.send("< stats >")
        el = self.expect("< stats")
        out: dict[str, float | str] = {}
        for kv in el[len("< stats") : -1].split():
            k, _, v = kv.partition("=")
            try:
                out[k] = float(v)
            except ValueError:
                out[k] = v
        return out


@contextlib.contextmanager
def bridged(server: SimServer):
    """A python-can virtual bus bridged in-process to the simulator's socketcand bus
    (can.Notifier + can.RedirectReader both ways). Yields the application's end."""
    sc = server.bus()
    channel = f"biped-sim-{uuid.uuid4()}"
    bridge_end = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    app_end = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    to_app = can.Notifier(sc, [can.RedirectReader(bridge_end)], timeout=0.05)
    to_sim = can.Notifier(bridge_end, [can.RedirectReader(sc)], timeout=0.05)
    try:
        yield app_end
    finally:
        to_app.stop()
        to_sim.stop()
        app_end.shutdown()
        bridge_end.shutdown()
        sc.shutdown()
