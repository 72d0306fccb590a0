"""The LCM bus: which URL, and opening it with a one-line error."""

from __future__ import annotations

import os

from ..errors import UserError

# LCM's own default: multicast with ttl=0, so nothing leaves this machine.
DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
URL_ENV = "LCM_DEFAULT_URL"


def lcm_url(arg: str | None = None) -> str:
    """``--lcm-url``, else ``$LCM_DEFAULT_URL``, else the local-only multicast default."""
    return arg or os.environ.get(URL_ENV) or DEFAULT_LCM_URL


def open_lcm(url: str | None = None):
    """An ``lcm.LCM`` on ``url`` (see :func:`lcm_url`)."""
    import lcm

    url = lcm_url(url)
    try:
        return lcm.LCM(url)
    except (RuntimeError, OSError, ValueError) as exc:
        raise UserError(f"cannot open LCM bus {url}: {exc} (multicast needs a route, e.g. "
                        "'ip route add 224.0.0.0/4 dev lo')") from None


def add_lcm_arg(parser) -> None:
    parser.add_argument("--lcm-url", metavar="URL", default=None,
                        help=f"LCM bus (default: ${URL_ENV}, else {DEFAULT_LCM_URL})")
