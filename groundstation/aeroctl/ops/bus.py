"""The LCM bus: which URL, and opening it with a one-line error."""

from __future__ import annotations

import os

from ..errors import UserError

# LCM's own default: multicast with ttl=0, so nothing leaves this machine.
DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
URL_ENV = "LCM_DEFAULT_URL"


def lcm_url(arg: str | None = None) -> str:
    """``--lcm-url``, else ``$LCM_DEFAULT_URL``, else the local-only multicast default.

    Parameters
    ----------
    arg : str or None
        The ``--lcm-url`` value.

    Returns
    -------
    str
        The LCM URL to open.
    """
    return arg or os.environ.get(URL_ENV) or DEFAULT_LCM_URL


def with_recv_buffer(url: str, nbytes: int) -> str:
    """``url`` asking LCM for an ``nbytes`` socket receive buffer when it is a udpm URL that
    names none.

    A receiver that is descheduled for a moment then finds its messages still there, not
    dropped (the kernel caps the buffer at net.core.rmem_max).

    Parameters
    ----------
    url : str
        An LCM URL.
    nbytes : int
        The receive buffer to ask for [bytes].

    Returns
    -------
    str
        The URL with ``recv_buf_size`` added, or ``url`` unchanged (not udpm, or it names one).
    """
    if not url.startswith("udpm://") or "recv_buf_size=" in url:
        return url
    return url + ("&" if "?" in url else "?") + f"recv_buf_size={int(nbytes)}"


def open_lcm(url: str | None = None):
    """An ``lcm.LCM`` on ``url`` (see :func:`lcm_url`).

    Parameters
    ----------
    url : str or None
        The ``--lcm-url`` value (None: the environment's or the default).

    Returns
    -------
    lcm.LCM
        The bus; a one-line :class:`UserError` when it cannot be opened (no multicast route).
    """
    import lcm

    url = lcm_url(url)
    try:
        return lcm.LCM(url)
    except (RuntimeError, OSError, ValueError) as exc:
        raise UserError(
            f"cannot open LCM bus {url}: {exc} (multicast needs a route, e.g. 'ip route add 224.0.0.0/4 dev lo')"
        ) from None


def add_lcm_arg(parser) -> None:
    """``--lcm-url URL``: the bus a verb talks on (default ``$LCM_DEFAULT_URL``, else the
    local-only multicast default).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The verb's parser.
    """
    parser.add_argument(
        "--lcm-url", metavar="URL", default=None, help=f"LCM bus (default: ${URL_ENV}, else {DEFAULT_LCM_URL})"
    )


class LcmPump:
    """``handle_timeout`` that survives EINTR (a signal handler runs right after it returns) but
    gives up with a one-line error when the bus keeps failing (100 errors in a row)."""

    def __init__(self, lc, max_errors: int = 100):
        self.lc, self.max_errors, self.errors = lc, max_errors, 0

    def handle(self, timeout_ms: int = 50) -> bool:
        """Handle what arrives within ``timeout_ms``; False when the call was interrupted."""
        try:
            self.lc.handle_timeout(timeout_ms)
        except OSError:
            self.errors += 1
            if self.errors > self.max_errors:
                raise UserError("LCM bus: handle() keeps failing") from None
            return False
        self.errors = 0
        return True

    def handle_many(self, timeout_ms: int = 50, most: int = 1024) -> int:
        """Wait up to ``timeout_ms`` for a message, then handle up to ``most`` in all without
        waiting again (what is queued, without the caller's per-message bookkeeping); the number
        handled, or -1 when a call was interrupted."""
        try:
            if self.lc.handle_timeout(timeout_ms) <= 0:
                self.errors = 0
                return 0
            n, h = 1, self.lc.handle_timeout
            while n < most and h(0) > 0:
                n += 1
        except OSError:
            self.errors += 1
            if self.errors > self.max_errors:
                raise UserError("LCM bus: handle() keeps failing") from None
            return -1
        self.errors = 0
        return n


def close_lcm(lc, subscriptions) -> None:
    """Let go of an ``lcm.LCM`` whose handlers are bound methods of its owner.

    lcm-python has no ``close`` and its subscriptions are not seen by Python's cycle collector,
    so an object that holds an LCM subscribed to its own methods is never freed: each such LCM
    keeps its sockets, pipes and receive thread (six descriptors) until the process exits.
    A process that opens one per request (an operator's script, a long soak) then passes
    descriptor 1024, where LCM's ``select()`` overruns and the process crashes. Unsubscribing
    breaks the cycle; the caller then drops its last reference, which closes them.

    Parameters
    ----------
    lc : lcm.LCM or None
        The bus (None: nothing to do).
    subscriptions : iterable
        What ``lc.subscribe`` returned.
    """
    if lc is None:
        return
    for sub in subscriptions:
        try:
            lc.unsubscribe(sub)
        except (ValueError, RuntimeError):  # already gone
            pass
