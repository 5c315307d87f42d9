"""Text files saved by other tools: their encoding (a byte-order mark, UTF-8, Latin-1) and why
bytes are not readable text. Every text reader (.sto/.mot, CSV EMG, --events) decodes through
:func:`decode_text` and words its own fix.
"""
from __future__ import annotations

from nmsctl.check import line_at

__all__ = ["bom_codec", "decode_text", "is_number", "TextProblem"]

# longest first: the UTF-32 LE mark begins with the UTF-16 LE one
_BOMS = ((b"\xff\xfe\x00\x00", "utf-32"), (b"\x00\x00\xfe\xff", "utf-32"),
         (b"\xff\xfe", "utf-16"), (b"\xfe\xff", "utf-16"))


def bom_codec(raw: bytes) -> str | None:
    """The codec (``"utf-32"``, ``"utf-16"``, which both read their own mark) of a file that
    starts with a UTF-32 or UTF-16 byte-order mark, else None (UTF-8, with or without its mark,
    or another 8-bit text).
    """
    for mark, codec in _BOMS:
        if raw.startswith(mark):
            return codec
    return None


class TextProblem(ValueError):
    """Bytes that are not readable text: ``line`` (1-based, or None) and ``reason`` (the start of
    a message; the reader adds how to fix it).
    """

    def __init__(self, line: int | None, reason: str):
        super().__init__(reason)
        self.line, self.reason = line, reason


def decode_text(raw: bytes, *, latin1_fallback: bool = False) -> str:
    """``raw`` as text: UTF-16/32 when a byte-order mark says so, else UTF-8 (its mark skipped),
    else Latin-1 when ``latin1_fallback`` (headers written on Windows; numbers are ASCII either way).

    Raises
    ------
    TextProblem
        A byte-order mark the bytes do not follow, NUL bytes (UTF-16 without a mark, or a binary
        file: in no 8-bit text), or bytes that are not UTF-8 (without the fallback).
    """
    codec = bom_codec(raw)
    if codec:
        try:
            return raw.decode(codec)
        except UnicodeDecodeError as e:
            raise TextProblem(None, f"starts as {codec.upper()} text but is not ({e.reason})") from None
    nul = raw.find(b"\x00")
    if nul >= 0:
        raise TextProblem(line_at(raw, nul), "holds NUL bytes: UTF-16 without a byte-order mark, or not a text file")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        if latin1_fallback:
            return raw.decode("latin-1")
        raise TextProblem(line_at(raw, e.start), f"byte {raw[e.start:e.start + 1]!r} at offset {e.start} is not "
                          "valid UTF-8") from None


def is_number(token: str) -> bool:
    """Whether a text table's token is a number (``1.5``, ``-2e-3``, ``nan``, ``inf``).

    Python's ``float`` also takes ``1_000``, which data files and other parsers do not: such a
    token is text here.
    """
    try:
        float(token)
    except ValueError:
        return False
    return "_" not in token
