"""The channel table (``protocol/channels.toml``): frame channel id -> LCM channel, type,
direction and whether the channel is signed, and the ``[frame]`` sizes (key, counter, tag,
CRC). The one source of truth, also rendered to C by ``protocol/gen_channels.py``."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

from ..errors import UserError
from .lcmgen import PROTOCOL_DIR, import_msgs

CHANNELS_FILE = PROTOCOL_DIR / "channels.toml"
DIRECTIONS = ("down", "up")  # index = C proto_direction_t value


def _frame_sizes(path: Path = CHANNELS_FILE) -> dict:
    """The ``[frame]`` table of the channel table: ``key_bytes``, ``counter_bytes``, ...."""
    try:
        frame = tomllib.loads(Path(path).read_text()).get("frame", {})
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise UserError(f"channel table {path}: {exc}") from None
    for k in ("key_bytes", "counter_bytes", "tag_bytes", "crc_bytes"):
        if not isinstance(frame.get(k), int) or not 0 < frame[k] < 256:
            raise UserError(f"channel table {path}: [frame] {k} must be an int in 1..255")
    return frame


FRAME = _frame_sizes()


@dataclass(frozen=True)
class Channel:
    """One row of the channel table."""

    id: int
    name: str
    type_name: str
    direction: str
    signed: bool

    @property
    def stem(self) -> str:
        """Type name without ``_t``: the C union member and enum suffix (``gain_entry``)."""
        return self.type_name[:-2]

    @cached_property
    def msg_class(self):
        """The generated LCM Python class of this channel."""
        return getattr(import_msgs(), self.type_name)

    @cached_property
    def lcm_size(self) -> int:
        """Encoded LCM size in bytes (fingerprint included); every type is fixed-size."""
        from .messages import new_message

        return len(new_message(self.type_name).encode())


class ChannelTable:
    """The loaded table, indexed by id, LCM channel name and type name."""

    def __init__(self, channels: list[Channel], protocol_version: int):
        self.channels = sorted(channels, key=lambda c: c.id)
        self.protocol_version = protocol_version
        self.by_id = {c.id: c for c in self.channels}
        self.by_name = {c.name: c for c in self.channels}
        self.by_type = {c.type_name: c for c in self.channels}

    def __iter__(self):
        return iter(self.channels)

    def __len__(self):
        return len(self.channels)

    def get(self, key: int | str) -> Channel:
        """Look a channel up by id, LCM channel name or type name."""
        for table in (self.by_id, self.by_name, self.by_type):
            if key in table:
                return table[key]
        raise UserError(f"unknown channel {key!r}")

    @cached_property
    def max_lcm_size(self) -> int:
        return max(c.lcm_size for c in self.channels)


def load_channels(path: Path = CHANNELS_FILE) -> ChannelTable:
    """Read and check the channel table; a mistake gives a one-line :class:`UserError`.

    Parameters
    ----------
    path : Path
        The table (default ``protocol/channels.toml``).

    Returns
    -------
    ChannelTable
        The protocol version and every channel: id, name, LCM type, direction, signed or not.
    """
    try:
        data = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise UserError(f"channel table {path} not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"channel table {path}: {exc}") from None
    version = data.get("protocol_version")
    if not isinstance(version, int) or not 0 < version < 32768:
        raise UserError(f"channel table {path}: protocol_version must be an int in 1..32767")
    rows = data.get("channel")
    if not isinstance(rows, list) or not rows:
        raise UserError(f"channel table {path}: no [[channel]] entries")
    channels = []
    for i, row in enumerate(rows):
        where = f"channel table {path}: entry {i + 1}"
        try:
            ch = Channel(int(row["id"]), str(row["name"]), str(row["type"]), str(row["direction"]), row["signed"])
        except KeyError as exc:
            raise UserError(f"{where}: missing key {exc.args[0]!r}") from None
        if not 1 <= ch.id <= 255:
            raise UserError(f"{where}: id must be 1..255, got {ch.id}")
        if ch.direction not in DIRECTIONS:
            raise UserError(f"{where}: direction must be 'up' or 'down', got {ch.direction!r}")
        if not isinstance(ch.signed, bool):
            raise UserError(f"{where}: signed must be true or false")
        if not ch.type_name.endswith("_t") or not (PROTOCOL_DIR / f"{ch.type_name}.lcm").exists():
            raise UserError(f"{where}: type {ch.type_name!r} has no protocol/{ch.type_name}.lcm")
        channels.append(ch)
    for attr in ("id", "name", "type_name"):
        values = [getattr(c, attr) for c in channels]
        dup = {v for v in values if values.count(v) > 1}
        if dup:
            raise UserError(f"channel table {path}: duplicate {attr} {sorted(dup)[0]!r}")
    return ChannelTable(channels, version)
