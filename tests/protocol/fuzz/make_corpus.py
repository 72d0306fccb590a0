"""Write the libFuzzer seed corpus (tests/protocol/fuzz/corpus/) from the golden frames.

Mode byte 0x00 (even): the rest is a wire stream. Mode byte 0x03: the rest is a frame body
(id | LCM) to which the harness adds a valid tag and CRC. Run from the repo root:
``.venv/bin/python tests/protocol/fuzz/make_corpus.py``.
"""

import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
GOLDEN = HERE.parent / "protocol" / "golden" / "vectors.json"


def main():
    vectors = json.loads(GOLDEN.read_text())["vectors"]
    out = HERE / "corpus"
    out.mkdir(exist_ok=True)
    for v in vectors:
        frame = bytes.fromhex(v["frame_hex"])
        (out / f"stream_{v['name']}").write_bytes(b"\x00" + frame)
        body = bytes([v["channel_id"]]) + bytes.fromhex(v["lcm_hex"])
        (out / f"body_{v['name']}").write_bytes(b"\x03" + body)
    (out / "stream_all").write_bytes(b"\x0e" + b"".join(bytes.fromhex(v["frame_hex"]) for v in vectors))


if __name__ == "__main__":
    main()
