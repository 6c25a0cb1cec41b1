"""Byte transports for the instruments: VISA (pyvisa) and serial (pyserial).

Drivers never see an address: they get a `Transport` and speak text commands through
it. The base class logs every message once at DEBUG and turns each stack's failures
into `InstrumentTimeout` (no reply in time) or `InstrumentError` (closed port, lost
connection, bad bytes), each naming the instrument and the command.
"""

from __future__ import annotations

import logging
import select
import socket
import threading
import time
from collections.abc import Iterator, MutableMapping
from contextlib import contextmanager
from typing import Any, Protocol

from dea_bench.core.errors import InstrumentError, InstrumentTimeout

log = logging.getLogger(__name__)

SERIAL_URL_PREFIXES = ("socket://", "loop://", "rfc2217://", "spy://", "/dev/", "COM")


class Transport(Protocol):
    """A line-oriented link to one instrument."""

    def write(self, message: str) -> None:
        """Send one command (the terminator is added by the transport)."""
        ...

    def read(self) -> str:
        """Return one reply, without its terminator."""
        ...

    def query(self, message: str) -> str:
        """Send one command and return exactly one reply."""
        ...

    def close(self) -> None:
        """Release the port (idempotent). Does not make the instrument safe."""
        ...


class BaseTransport:
    """Logging, closed-state and error-naming shared by the concrete transports.

    Subclasses implement `_write(message)`, `_read() -> str` and `_close()`; they raise
    `TimeoutError` for a missing reply and `OSError` (or their own InstrumentError) for
    a broken link.
    """

    def __init__(self, name: str, timeout_s: float) -> None:
        self.name = name
        self.timeout_s = timeout_s
        self._closed = False
        self._last_command: str | None = None

    @property
    def closed(self) -> bool:
        """True after `close()` or after the link was found broken."""
        return self._closed

    def write(self, message: str) -> None:
        """Send `message` (one command, terminator added)."""
        self._require_open(message)
        self._last_command = message
        log.debug("%s <- %r", self.name, message)
        try:
            self._write(message)
        except InstrumentError:
            raise
        except TimeoutError:
            raise InstrumentTimeout(f"{self.name}: timed out after {self.timeout_s} s sending {message!r}") from None
        except OSError as exc:
            raise InstrumentError(f"{self.name}: link failed sending {message!r}: {exc}") from exc

    def read(self) -> str:
        """Return one reply (terminator stripped); InstrumentTimeout if none comes in time."""
        command = self._last_command
        self._require_open(command)
        try:
            reply = self._read()
        except InstrumentError:
            raise
        except TimeoutError:
            raise InstrumentTimeout(f"{self.name}: no reply to {command!r} within {self.timeout_s} s") from None
        except OSError as exc:
            raise InstrumentError(f"{self.name}: link failed reading the reply to {command!r}: {exc}") from exc
        log.debug("%s -> %r", self.name, reply)
        return reply

    def query(self, message: str) -> str:
        """Send `message` and return its one reply."""
        self.write(message)
        return self.read()

    def close(self) -> None:
        """Release the port; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            self._close()
        except Exception:  # closing a dead link must not mask the error that killed it
            log.warning("%s: error while closing", self.name, exc_info=True)

    def _require_open(self, command: str | None) -> None:
        if self._closed:
            raise InstrumentError(f"{self.name}: port is closed (command {command!r} not sent)")

    def _write(self, message: str) -> None:
        raise NotImplementedError

    def _read(self) -> str:
        raise NotImplementedError

    def _close(self) -> None:
        raise NotImplementedError


class VisaTransport(BaseTransport):
    """An instrument reached through pyvisa, newline-terminated both ways."""

    def __init__(self, resource: Any, name: str, timeout_s: float, resource_manager: Any = None) -> None:
        super().__init__(name, timeout_s)
        self._resource = resource
        self._resource_manager = resource_manager
        resource.read_termination = "\n"
        resource.write_termination = "\n"
        resource.timeout = round(timeout_s * 1000)  # pyvisa counts milliseconds
        self._stale = False  # a reply may still be on its way (timeout, interrupted query)
        _disable_nagle(resource)

    def write(self, message: str) -> None:
        """Send `message`, first dropping any late reply to an earlier, unfinished query."""
        self._clear_if_stale(message)
        super().write(message)

    def query(self, message: str) -> str:
        """Send `message` and return its reply; an interrupted query leaves the link stale.

        From before the command is sent until its reply is read, a reply may be in
        flight, whatever stops us (a timeout, Ctrl-C or SIGTERM even in the middle of the
        write): the next command then clears the input first, so make_safe after an
        interrupt never reads that late reply as the answer to its own query.
        """
        self._clear_if_stale(message)
        self._stale = True
        super().write(message)
        reply = self.read()
        self._stale = False
        return reply

    def _clear_if_stale(self, message: str) -> None:
        if self._stale:
            self._require_open(message)
            try:
                with _translate_visa_errors(self, message):
                    self._clear_input(message)
            except OSError as exc:
                raise InstrumentError(f"{self.name}: link failed clearing the input before {message!r}: {exc}") from exc
            self._stale = False

    def _clear_input(self, message: str) -> None:
        """Drop whatever the instrument has sent that nobody has read yet."""
        session, sock = _socket_session(self._resource)
        if sock is None:
            self._resource.clear()  # a VISA device clear (USB, GPIB, NI backends)
            return
        # pyvisa-py's own clear() spins for ever on a socket the peer has closed
        # (recv returns b"" at once, again and again), so drain the socket here.
        pending = getattr(session, "_pending_buffer", None)
        if pending is not None:
            pending.clear()  # bytes pyvisa-py has received but not handed out
        while select.select([sock], [], [], 0.1)[0]:
            if not sock.recv(4096):
                raise InstrumentError(f"{self.name}: connection closed by the instrument (before {message!r})")

    def _write(self, message: str) -> None:
        with _translate_visa_errors(self, message):
            self._resource.write(message)

    def _read(self) -> str:
        try:
            with _translate_visa_errors(self, self._last_command):
                return self._resource.read()
        except TimeoutError:
            self._stale = True
            raise

    def _close(self) -> None:
        try:
            self._resource.close()
        finally:
            if self._resource_manager is not None:
                _release_manager(self._resource_manager)


# pyvisa hands out one ResourceManager per VISA library while it is open, and closing it
# closes every resource it opened: so it is closed with the last transport that uses it,
# never with the first (a second session to an instrument, the watchdog's, must not close
# the bench's own).
_MANAGER_USERS: dict[int, int] = {}
_MANAGER_LOCK = threading.Lock()


def _hold_manager(manager: Any) -> None:
    with _MANAGER_LOCK:
        _MANAGER_USERS[id(manager)] = _MANAGER_USERS.get(id(manager), 0) + 1


def _release_manager(manager: Any) -> None:
    with _MANAGER_LOCK:
        users = _MANAGER_USERS.get(id(manager), 1) - 1
        if users > 0:
            _MANAGER_USERS[id(manager)] = users
            return
        _MANAGER_USERS.pop(id(manager), None)
        for key, pooled in list(_POOLS.items()):
            if pooled is manager:
                del _POOLS[key]
    manager.close()


def _socket_session(resource: Any) -> tuple[Any, socket.socket | None]:
    """Return (pyvisa-py session, its TCP socket) for a socket resource, else (None, None)."""
    try:
        session = resource.visalib.sessions[resource.session]
    except (AttributeError, KeyError, TypeError):
        return None, None
    sock = getattr(session, "interface", None)
    if isinstance(sock, socket.socket) and sock.type == socket.SOCK_STREAM:
        return session, sock
    return None, None


def _disable_nagle(resource: Any) -> None:
    """Set TCP_NODELAY on a pyvisa-py socket session, if the resource has one.

    A command written right after another (a setpoint, then SYSTem:ERRor?) is otherwise
    held by Nagle's algorithm until the instrument's delayed ACK, about 40 ms on Linux:
    most of a step's time on a LAN instrument. Other backends are left as they are.
    """
    _, sock = _socket_session(resource)
    if sock is not None:
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)


@contextmanager
def _translate_visa_errors(transport: VisaTransport, command: str | None) -> Iterator[None]:
    """Turn pyvisa's exceptions into ours, naming the instrument and the command."""
    import pyvisa

    try:
        yield
    except pyvisa.errors.VisaIOError as exc:
        if exc.error_code == pyvisa.constants.StatusCode.error_timeout:
            raise TimeoutError from None
        raise InstrumentError(f"{transport.name}: VISA error on {command!r}: {exc}") from exc
    except (pyvisa.errors.Error, UnicodeError) as exc:
        raise InstrumentError(f"{transport.name}: VISA error on {command!r}: {exc}") from exc


class SerialTransport(BaseTransport):
    """An instrument on a pyserial port (a device path, `socket://host:port`, `loop://`, ...).

    Each reply is read up to `read_termination`, bounded by `max_reply_bytes`; the input
    buffer is flushed before every query, so a reply that arrives after a timeout
    cannot be taken for the answer to the next command. A reply is read in chunks (one
    byte blocking, then whatever has already arrived), not byte by byte as pyserial's
    `read_until` does: on a `socket://` link that is one `select` per byte.
    """

    def __init__(
        self,
        port: Any,
        name: str,
        timeout_s: float,
        write_termination: str,
        read_termination: str,
        max_reply_bytes: int = 1024,
    ) -> None:
        super().__init__(name, timeout_s)
        self._port = port
        self._write_termination = write_termination.encode("ascii")
        self._read_termination = read_termination.encode("ascii")
        self._max_reply_bytes = max_reply_bytes
        self._pending = b""  # bytes read past the last reply's terminator

    def query(self, message: str) -> str:
        """Flush stale input, send `message` and return its one reply."""
        self._require_open(message)
        try:
            self._pending = b""
            self._port.reset_input_buffer()
        except Exception as exc:  # a dead socket fails here first
            raise InstrumentError(f"{self.name}: link failed before sending {message!r}: {exc}") from exc
        return super().query(message)

    def _write(self, message: str) -> None:
        import serial

        try:
            self._port.write(message.encode("ascii") + self._write_termination)
            self._port.flush()
        except serial.SerialTimeoutException as exc:
            raise TimeoutError(str(exc)) from exc
        except (serial.SerialException, UnicodeEncodeError) as exc:
            raise InstrumentError(f"{self.name}: cannot send {message!r}: {exc}") from exc

    def _read(self) -> str:
        import serial

        command = self._last_command
        term, limit = self._read_termination, self._max_reply_bytes
        buffer, self._pending = self._pending, b""
        deadline_s = time.monotonic() + self.timeout_s
        try:
            while (end := buffer.find(term)) < 0:
                if len(buffer) >= limit:
                    raise InstrumentError(
                        f"{self.name}: reply to {command!r} longer than {limit} bytes "
                        f"without a terminator: {buffer[:80]!r}..."
                    )
                chunk = self._read_chunk(limit + len(term) - len(buffer))
                buffer += chunk
                if not chunk or (time.monotonic() > deadline_s and term not in buffer):
                    if buffer:
                        raise InstrumentTimeout(
                            f"{self.name}: incomplete reply to {command!r} within {self.timeout_s} s: {buffer!r}"
                        )
                    raise TimeoutError
        except serial.SerialException as exc:
            raise InstrumentError(
                f"{self.name}: port disconnected while waiting for the reply to {command!r}: {exc}"
            ) from exc
        if end > limit:
            raise InstrumentError(f"{self.name}: reply to {command!r} longer than {limit} bytes: {buffer[:80]!r}...")
        self._pending = buffer[end + len(term) :]
        try:
            return buffer[:end].decode("ascii")
        except UnicodeDecodeError:
            raise InstrumentError(f"{self.name}: reply to {command!r} is not ASCII: {buffer[:end]!r}") from None

    def _read_chunk(self, most: int) -> bytes:
        """Return one byte (waiting up to the port's timeout; b"" if none came) and whatever
        else has already arrived, `most` bytes in all."""
        first = self._port.read(1)
        if not first or most <= 1:
            return bytes(first)
        sock = getattr(self._port, "_socket", None)
        # socket:// only (in_waiting there says "some", not how many); never rfc2217://,
        # whose socket carries telnet escapes that only its own read() undoes.
        if isinstance(sock, socket.socket) and type(self._port).__module__.endswith("protocol_socket"):
            try:
                return bytes(first) + sock.recv(most - 1, socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                return bytes(first)
        waiting = self._port.in_waiting
        return bytes(first) + (self._port.read(min(waiting, most - 1)) if waiting else b"")

    def _close(self) -> None:
        # pyserial's socket:// close() sleeps 0.3 s "in case of quick reconnects"; we never
        # reconnect a closed transport, so shut the socket ourselves and skip the wait.
        sock = getattr(self._port, "_socket", None)
        if sock is not None and type(self._port).__module__.endswith("protocol_socket"):
            self._port._socket = None
            self._port.is_open = False
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass  # already disconnected by the peer
            sock.close()
            return
        self._port.close()


# The session pool of the second HV-off path (the interlock, the watchdog's sessions):
# a VISA library instance and ResourceManager of its own, so that closing the shared one
# (`pyvisa.ResourceManager("@py").close()`, the step loop's) does not close these.
SAFETY_POOL = "safety"
_POOLS: dict[tuple[str, str], Any] = {}


def resource_manager(visa_library: str, pool: str | None = None) -> Any:
    """The ResourceManager for `visa_library`: pyvisa's shared one, or `pool`'s own.

    pyvisa keeps one library wrapper per (backend, library path) and one ResourceManager
    per wrapper, so `pyvisa.ResourceManager("@py")` anywhere in the process returns (and
    may close) the same one. A pool gets a second wrapper of the same backend and library,
    made outside that cache, with its own ResourceManager session and (pyvisa-py) its own
    session table: closing either manager leaves the other's sessions open. A pool's
    manager is made again once every transport of it was closed (or it was closed).
    """
    import pyvisa
    from pyvisa import highlevel

    if pool is None:
        return pyvisa.ResourceManager(visa_library) if visa_library else pyvisa.ResourceManager()
    key = (visa_library, pool)
    with _MANAGER_LOCK:
        manager = _POOLS.get(key)
        if manager is not None and getattr(manager, "_session", None) is not None:
            return manager
        shared = highlevel.open_visa_library(visa_library)
        cls, path = type(shared), shared.library_path
        registry = getattr(cls, "_registry", None)  # pyvisa's cache of wrappers (not public API)
        if not isinstance(registry, MutableMapping):
            log.warning(
                "this pyvisa keeps no wrapper cache dea-bench knows: the %s pool shares pyvisa's "
                "ResourceManager (closing it would close both HV-off paths' sessions)",
                pool,
            )
            return pyvisa.ResourceManager(visa_library) if visa_library else pyvisa.ResourceManager()
        cached = registry.pop((cls, path), None)
        try:
            library = cls(path)  # not in the cache: a new wrapper, its own sessions
        finally:
            registry.pop((cls, path), None)
            if cached is not None:
                registry[(cls, path)] = cached
        manager = pyvisa.ResourceManager(library)
        _POOLS[key] = manager
        return manager


def open_visa(
    address: str,
    *,
    name: str = "instrument",
    visa_library: str = "@py",
    timeout_s: float = 2.0,
    pool: str | None = None,
) -> VisaTransport:
    """Open a VISA resource (`visa_library` "@py" = pyvisa-py, "" = the system VISA, e.g. NI).

    `pool`: None for pyvisa's shared ResourceManager; a name (`SAFETY_POOL`) for a library
    instance and ResourceManager of that pool's own (see `resource_manager`).
    """
    import pyvisa

    try:
        manager = resource_manager(visa_library, pool)
    except (OSError, ValueError, pyvisa.errors.Error) as exc:
        raise InstrumentError(f"{name}: cannot load VISA library {visa_library!r}: {exc}") from exc
    _hold_manager(manager)
    try:
        resource = manager.open_resource(address)
    except Exception as exc:  # pyvisa raises many kinds here, none of them ours
        _release_manager(manager)
        raise InstrumentError(f"{name}: cannot open {address!r}: {exc}") from exc
    log.info("%s: opened %s (VISA library %r)", name, address, visa_library or "default")
    return VisaTransport(resource, name, timeout_s, manager)


def open_serial(
    url: str,
    *,
    name: str = "instrument",
    baudrate: int = 9600,
    timeout_s: float = 2.0,
    write_termination: str = "\n",
    read_termination: str = "\r\n",
) -> SerialTransport:
    """Open a serial port, 8-N-1, by pyserial URL or device path."""
    import serial

    try:
        port = serial.serial_for_url(
            url,
            baudrate=baudrate,
            bytesize=serial.EIGHTBITS,
            parity=serial.PARITY_NONE,
            stopbits=serial.STOPBITS_ONE,
            timeout=timeout_s,
            write_timeout=timeout_s,
        )
    except (serial.SerialException, ValueError, OSError) as exc:
        raise InstrumentError(f"{name}: cannot open serial port {url!r}: {exc}") from exc
    log.info("%s: opened %s at %d baud", name, url, baudrate)
    return SerialTransport(port, name, timeout_s, write_termination, read_termination)


def is_serial_address(address: str) -> bool:
    """True for a pyserial URL or device path, False for a VISA resource string."""
    return address.startswith(SERIAL_URL_PREFIXES)


def open_transport(address: str, *, name: str = "instrument", timeout_s: float = 2.0, **options: Any) -> Transport:
    """Open `address` with the stack it names: serial for URLs and device paths, else VISA."""
    if is_serial_address(address):
        return open_serial(address, name=name, timeout_s=timeout_s, **options)
    return open_visa(address, name=name, timeout_s=timeout_s, **options)
