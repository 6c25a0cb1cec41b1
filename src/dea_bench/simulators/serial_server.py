"""Line servers for the simulated instruments: TCP on 127.0.0.1 and, for serial devices, a pty.

A simulated instrument is a `LineHandler` (one request line in, one reply line or nothing
out). The servers here move its bytes: `TcpLineServer` listens on loopback (reached by
pyvisa as `TCPIP0::127.0.0.1::<port>::SOCKET` or by pyserial as `socket://127.0.0.1:<port>`)
and `PtyLineServer` serves a pseudo-terminal that pyserial opens like a real port. Both run
in daemon threads, and both apply the instrument's faults (timeout, garbled, disconnect).
"""

from __future__ import annotations

import logging
import os
import select
import socket
import socketserver
import threading
import tty
from typing import Protocol

log = logging.getLogger(__name__)

_MAX_LINE_BYTES = 4096
_POLL_S = 0.02  # how often the serving loops look for stop()


class LineHandler(Protocol):
    """A simulated instrument: handles one request line (no terminator).

    An instrument with state per client session may also have `session() -> LineHandler`,
    which the TCP server calls once per connection.
    """

    def handle_line(self, line: str) -> str | None:
        """Return the reply without terminator, or None when nothing is sent back."""
        ...


class LineGate(Protocol):
    """An instrument's fault state as the line servers see it (see faults.InstrumentGate)."""

    def admit(self) -> str | None: ...
    def disconnected(self) -> bool: ...
    def filter_reply(self, reply: str) -> str: ...


def split_lines(buffer: bytes) -> tuple[list[str], bytes]:
    """Split `buffer` at CR or LF; return the complete non-empty lines and the rest."""
    lines: list[str] = []
    start = 0
    for index, byte in enumerate(buffer):
        if byte in (0x0D, 0x0A):
            chunk = buffer[start:index]
            if chunk:
                lines.append(chunk.decode("ascii", errors="replace"))
            start = index + 1
    return lines, buffer[start:]


class _Session:
    """The byte-level loop shared by TCP and pty: lines in, gated replies out."""

    def __init__(self, handler: LineHandler, gate: LineGate | None, out_terminator: bytes) -> None:
        self.handler = handler
        self.gate = gate
        self.out_terminator = out_terminator
        self.buffer = b""
        self.failures = 0  # lines the handler raised on (a test asserts there are none)

    def feed(self, data: bytes) -> tuple[bytes, bool]:
        """Take received bytes; return (bytes to send, keep the connection open)."""
        self.buffer += data
        lines, self.buffer = split_lines(self.buffer)
        if len(self.buffer) > _MAX_LINE_BYTES:  # no terminator in sight: drop the junk
            self.buffer = b""
        out = b""
        for line in lines:
            if self.gate is not None:
                refusal = self.gate.admit()
                if refusal == "disconnected":
                    return out, False
                if refusal == "timed_out":
                    continue  # a hung instrument neither acts nor answers
            try:
                reply = self.handler.handle_line(line)
            except Exception:  # a simulator bug must not look like a dead instrument to the client
                log.exception("simulated instrument failed on %r: no reply", line[:80])
                self.failures += 1
                continue
            if reply is None:
                continue
            if self.gate is not None:
                reply = self.gate.filter_reply(reply)
            out += reply.encode("ascii", errors="replace") + self.out_terminator
        return out, True


class TcpLineServer:
    """Serve a LineHandler on 127.0.0.1:`port` (0 = a free port) in daemon threads."""

    def __init__(
        self,
        handler: LineHandler,
        *,
        name: str,
        out_terminator: bytes = b"\n",
        gate: LineGate | None = None,
        port: int = 0,
        lock: threading.RLock | None = None,
    ) -> None:
        self.name = name
        self._handler = handler
        self._gate = gate
        self._out_terminator = out_terminator
        # One lock per instrument: a real instrument handles one command at a time.
        self._lock = lock or threading.RLock()
        self._connections: set[socket.socket] = set()
        self._connections_lock = threading.Lock()
        self._stopped = threading.Event()
        server = self

        class _Handler(socketserver.BaseRequestHandler):
            def handle(self) -> None:
                server._serve_connection(self.request)

        class _Server(socketserver.ThreadingTCPServer):
            daemon_threads = True
            allow_reuse_address = True
            block_on_close = False

        self._server = _Server(("127.0.0.1", port), _Handler)
        self.port: int = self._server.server_address[1]
        self._thread = threading.Thread(
            target=self._server.serve_forever,
            kwargs={"poll_interval": _POLL_S},
            name=f"sim-{name}",
            daemon=True,
        )
        self._started = False

    def start(self) -> TcpLineServer:
        """Start accepting connections; returns self."""
        self._thread.start()
        self._started = True
        log.info("simulated %s listening on 127.0.0.1:%d", self.name, self.port)
        return self

    def _serve_connection(self, sock: socket.socket) -> None:
        if self._gate is not None and self._gate.disconnected():
            sock.close()  # a disconnected device refuses new sessions too
            return
        with self._connections_lock:
            self._connections.add(sock)
        make_session = getattr(self._handler, "session", None)
        handler = make_session() if callable(make_session) else self._handler
        session = _Session(handler, self._gate, self._out_terminator)
        try:
            while not self._stopped.is_set():
                try:
                    data = sock.recv(4096)
                except OSError:
                    break
                if not data:
                    break
                with self._lock:
                    out, keep_open = session.feed(data)
                if out:
                    sock.sendall(out)
                if not keep_open:
                    log.info("simulated %s drops the connection (fault)", self.name)
                    break
        except OSError:
            pass
        finally:
            with self._connections_lock:
                self._connections.discard(sock)
            _close_socket(sock)

    @property
    def running(self) -> bool:
        """True while the accept loop's thread is alive."""
        return self._thread.is_alive()

    def drop_connections(self) -> None:
        """Close every open client connection (as a serial disconnect does)."""
        with self._connections_lock:
            sockets = list(self._connections)
        for sock in sockets:
            _close_socket(sock)

    def stop(self) -> None:
        """Stop serving and close every connection; idempotent."""
        if self._stopped.is_set():
            return
        self._stopped.set()
        if self._started:
            self._server.shutdown()
        self.drop_connections()
        self._server.server_close()
        if self._started:
            self._thread.join(timeout=5.0)


def _close_socket(sock: socket.socket) -> None:
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
    sock.close()


class PtyLineServer:
    """Serve a LineHandler on a pseudo-terminal; `.address` is the slave's device path."""

    def __init__(
        self,
        handler: LineHandler,
        *,
        name: str,
        out_terminator: bytes = b"\r\n",
        gate: LineGate | None = None,
        lock: threading.RLock | None = None,
    ) -> None:
        self.name = name
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no CR/LF translation: bytes as on a real line
        self.address: str = os.ttyname(self._slave)
        self._session = _Session(handler, gate, out_terminator)
        self._lock = lock or threading.RLock()
        self._stopped = threading.Event()
        self._hangup = threading.Event()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=f"sim-{name}-pty", daemon=True)

    def start(self) -> PtyLineServer:
        """Start serving the pty; returns self."""
        self._thread.start()
        log.info("simulated %s on %s", self.name, self.address)
        return self

    def _run(self) -> None:
        while not self._stopped.is_set():
            if self._hangup.is_set():  # closed here, so no other thread races on the fds
                self._close_fds()
                break
            try:
                ready, _, _ = select.select([self._master], [], [], _POLL_S)
            except (OSError, ValueError):
                break
            if not ready:
                continue
            try:
                data = os.read(self._master, 4096)
            except OSError:
                continue  # EIO while no client has the slave open
            with self._lock:
                out, keep_open = self._session.feed(data)
            if out:
                os.write(self._master, out)
            if not keep_open:
                log.info("simulated %s hangs up the pty (fault)", self.name)
                self._close_fds()
                break

    @property
    def running(self) -> bool:
        """True while the serving thread is alive."""
        return self._thread.is_alive()

    def drop_connections(self) -> None:
        """Hang up the line: the client's next read or write fails."""
        self._hangup.set()
        if not self._thread.is_alive():
            self._close_fds()

    def _close_fds(self) -> None:
        if self._closed:
            return
        self._closed = True
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def stop(self) -> None:
        """Stop serving and close the pty; idempotent."""
        if self._stopped.is_set():
            return
        self._stopped.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self._close_fds()
