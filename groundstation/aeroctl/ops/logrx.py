"""The logger's receiver of LCM's UDP multicast transport in C (``build/host/liblogrx.so``, from
``groundstation/csrc/logrx.c``; ``make setup`` builds it), through ctypes.

Its own thread reads the socket in batches (``recvmmsg``) and keeps every message of the
logger's channels as an LCM event-log event in one of two buffers, the telemetry payloads back
to back beside them; :meth:`Receiver.take` hands over a whole buffer in one call, so Python
does nothing per message: the events go to ``lcm.log`` as they are and the telemetry is
decoded with one ``np.frombuffer``. What it drops is counted: a full buffer, the kernel's
drops on the socket (its receive buffer full), datagrams that are not LCM.

Only ``udpm://`` URLs (every other LCM transport goes through lcm-python); :func:`open_receiver`
says why when it cannot be used.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from urllib.parse import parse_qsl

import numpy as np

from ..paths import BUILD_DIR

LIB_PATH = BUILD_DIR / "host" / "liblogrx.so"
DEFAULT_GROUP, DEFAULT_PORT = "239.255.76.67", 7667  # LCM's udpm default


class _Batch(ctypes.Structure):
    _fields_ = [
        ("log", ctypes.c_void_p),
        ("log_len", ctypes.c_uint64),
        ("n_events", ctypes.c_uint64),
        ("first_event", ctypes.c_uint64),
        ("tlm", ctypes.c_void_p),
        ("n_tlm", ctypes.c_uint64),
        ("tlm_events", ctypes.c_uint64),
        ("other", ctypes.c_void_p),
        ("n_other", ctypes.c_uint64),
        ("datagrams", ctypes.c_uint64),
        ("events", ctypes.c_uint64),
        ("dropped_full", ctypes.c_uint64),
        ("dropped_socket", ctypes.c_uint64),
        ("malformed", ctypes.c_uint64),
        ("too_big", ctypes.c_uint64),
        ("ignored", ctypes.c_uint64),
        ("done", ctypes.c_int32),
        ("error", ctypes.c_int32),
    ]


COUNTERS = ("datagrams", "events", "dropped_full", "dropped_socket", "malformed", "too_big", "ignored")


@dataclass
class Take:
    """One buffer handed over: ``log`` the events (event-log format, numbered from
    ``first_event``), ``tlm`` the telemetry payloads of the right size back to back
    (``n_tlm`` of them), ``tlm_events`` the events on the telemetry channel of any size,
    ``other`` the offsets in ``log`` of the events on other channels; ``totals`` the receiver's
    counters since it opened; ``done`` once it has stopped and drained.

    ``log`` and ``tlm`` are views of the receiver's buffer, valid until the next take or close:
    whatever is kept of them must be copied."""

    log: memoryview
    n_events: int
    first_event: int
    tlm: memoryview
    n_tlm: int
    tlm_events: int
    other: np.ndarray
    totals: dict
    done: bool
    error: int


def parse_udpm(url: str) -> tuple[str, int, int] | None:
    """Where a ``udpm://`` URL listens, as LCM reads it.

    Parameters
    ----------
    url : str
        An LCM URL.

    Returns
    -------
    tuple of (str, int, int) or None
        (multicast group, port, ``recv_buf_size`` or 0); None for another transport. A bad
        port or buffer size raises ``ValueError``.
    """
    if not url.startswith("udpm://"):
        return None
    rest = url[len("udpm://") :]
    net, _, query = rest.partition("?")
    group, _, port = net.partition(":")
    group = group or DEFAULT_GROUP
    try:
        port_n = int(port, 0) if port else DEFAULT_PORT
    except ValueError:
        raise ValueError(f"bad multicast port {port!r}") from None
    rcvbuf = 0
    for k, v in parse_qsl(query, keep_blank_values=True):
        if k == "recv_buf_size":
            try:
                rcvbuf = int(v, 0)
            except ValueError:
                raise ValueError(f"bad recv_buf_size {v!r}") from None
    return group, port_n, rcvbuf


_LIB = None


def load_library():
    """The C library, loaded once.

    Returns
    -------
    tuple of (ctypes.CDLL or None, str)
        The library and "", or None and a one-line reason why it cannot be loaded.
    """
    global _LIB
    if _LIB is not None:
        return _LIB, ""
    if not LIB_PATH.exists():
        return None, f"{LIB_PATH} is not built (make setup)"
    try:
        lib = ctypes.CDLL(str(LIB_PATH))
    except OSError as exc:
        return None, f"{LIB_PATH}: {exc}"
    lib.logrx_batch_size.restype = ctypes.c_size_t
    if lib.logrx_batch_size() != ctypes.sizeof(_Batch):
        return None, f"{LIB_PATH} is out of date (rebuild: make setup)"
    lib.logrx_open.restype = ctypes.c_void_p
    lib.logrx_open.argtypes = [
        ctypes.c_char_p,
        ctypes.c_int,
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_char_p,
        ctypes.c_uint32,
        ctypes.c_uint64,
        ctypes.c_long,
        ctypes.c_char_p,
        ctypes.c_int,
    ]
    lib.logrx_take.restype = ctypes.c_uint64
    lib.logrx_take.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(_Batch)]
    lib.logrx_stop.argtypes = [ctypes.c_void_p]
    lib.logrx_close.argtypes = [ctypes.c_void_p]
    _LIB = lib
    return lib, ""


def _view(addr: int | None, n: int) -> memoryview:
    """``n`` bytes of C memory at ``addr`` as a read-only view (no copy)."""
    if not n:
        return memoryview(b"")
    return memoryview((ctypes.c_char * n).from_address(addr)).cast("B").toreadonly()


class Receiver:
    """An open C receiver (see the module docstring)."""

    def __init__(self, lib, handle: int, tlm_size: int):
        self._lib, self._h, self.tlm_size = lib, handle, tlm_size
        self._b = _Batch()

    def take(self, timeout_ms: int = 0) -> Take:
        """What arrived since the last take, waiting up to ``timeout_ms`` for a first event."""
        b = self._b
        self._lib.logrx_take(self._h, int(timeout_ms), ctypes.byref(b))
        return Take(
            log=_view(b.log, b.log_len),
            n_events=b.n_events,
            first_event=b.first_event,
            tlm=_view(b.tlm, b.n_tlm * self.tlm_size),
            n_tlm=b.n_tlm,
            tlm_events=b.tlm_events,
            other=(
                np.frombuffer(ctypes.string_at(b.other, 4 * b.n_other), dtype=np.uint32)
                if b.n_other
                else np.zeros(0, dtype=np.uint32)
            ),
            totals={k: int(getattr(b, k)) for k in COUNTERS},
            done=bool(b.done),
            error=int(b.error),
        )

    def stop(self) -> None:
        """Stop receiving once the socket is read empty (takes then say ``done``)."""
        if self._h:
            self._lib.logrx_stop(self._h)

    def close(self) -> None:
        if self._h:
            self._lib.logrx_close(self._h)
            self._h = None


def open_receiver(
    url: str, prefix: str, tlm_channel: str, tlm_size: int, buf_bytes: int, idle_us: int
) -> tuple[Receiver | None, str]:
    """Open the C receiver on a ``udpm://`` URL (its thread starts receiving at once).

    Parameters
    ----------
    url : str
        The LCM URL (``recv_buf_size`` is honoured).
    prefix : str
        Messages on channels that start with it are kept.
    tlm_channel : str
        The telemetry channel, whose payloads of ``tlm_size`` bytes are handed over back to back.
    tlm_size : int
        The encoded telemetry message's size [bytes].
    buf_bytes : int
        The event-log room of each of its two buffers [bytes].
    idle_us : int
        Its sleep after it read the socket empty [us].

    Returns
    -------
    tuple of (Receiver or None, str)
        The receiver and "", or None and a one-line reason (another transport, the library not
        built, the socket not set up).
    """
    try:
        where = parse_udpm(url)
    except ValueError as exc:
        return None, f"{url}: {exc}"
    if where is None:
        return None, f"{url.split('://')[0]}:// is not udpm://"
    lib, why = load_library()
    if lib is None:
        return None, why
    group, port, rcvbuf = where
    err = ctypes.create_string_buffer(256)
    h = lib.logrx_open(
        group.encode(), port, rcvbuf, prefix.encode(), tlm_channel.encode(), tlm_size, buf_bytes, idle_us, err, 256
    )
    if not h:
        return None, f"{url}: {err.value.decode(errors='replace')}"
    return Receiver(lib, h, tlm_size), ""
