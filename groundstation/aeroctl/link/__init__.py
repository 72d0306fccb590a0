"""The link to the firmware: LCM message types, serial framing, channel table, command auth,
downlink tags.

Public API::

    from aeroctl.link import (load_channels, encode_frame, FrameDecoder, ErrorKind,
                              Signer, load_key, new_message, make_command, make_gain_entry)

See protocol/README.md and protocol/framing.md.
"""

from .auth import KEY_ENV, Signer, generate_key_file, load_key
from .channels import Channel, ChannelTable, load_channels
from .downauth import down_key, down_tag, tag_ok, tagged_lcm
from .framing import (
    ErrorKind,
    FrameDecoder,
    Received,
    build_raw_frame,
    cobs_decode,
    cobs_encode,
    crc32c,
    encode_frame,
    frame_max,
    body_counter,
    frame_from_body,
    signed_body,
)
from .lcmgen import ensure_lcm_py, import_msgs
from .messages import (
    gain_entry_digest,
    make_command,
    make_gain_entry,
    new_message,
    pack_name,
    unpack_name,
    wire_const,
    wire_names,
)

__all__ = [
    "KEY_ENV",
    "Signer",
    "generate_key_file",
    "load_key",
    "Channel",
    "ChannelTable",
    "down_key",
    "down_tag",
    "tag_ok",
    "tagged_lcm",
    "load_channels",
    "ErrorKind",
    "FrameDecoder",
    "Received",
    "build_raw_frame",
    "cobs_decode",
    "cobs_encode",
    "crc32c",
    "encode_frame",
    "frame_max",
    "body_counter",
    "frame_from_body",
    "signed_body",
    "ensure_lcm_py",
    "import_msgs",
    "gain_entry_digest",
    "make_command",
    "make_gain_entry",
    "new_message",
    "pack_name",
    "unpack_name",
    "wire_const",
    "wire_names",
]
