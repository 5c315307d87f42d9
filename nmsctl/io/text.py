"""Text files saved by other tools: which Unicode encoding their byte-order mark declares."""
from __future__ import annotations

__all__ = ["bom_codec"]

# longest first: the UTF-32 LE mark begins with the UTF-16 LE one
_BOMS = ((b"\xff\xfe\x00\x00", "utf-32"), (b"\x00\x00\xfe\xff", "utf-32"),
         (b"\xff\xfe", "utf-16"), (b"\xfe\xff", "utf-16"))


def bom_codec(raw: bytes) -> str | None:
    """The codec (``"utf-32"``, ``"utf-16"``, which both read their own mark) of a file that
    starts with a UTF-32 or UTF-16 byte-order mark, else None (UTF-8, with or without its mark,
    or another 8-bit text)."""
    for mark, codec in _BOMS:
        if raw.startswith(mark):
            return codec
    return None
