"""Safe XML parsing: the bottom layer every XML reader of nmsctl uses (setups, models, .osim).

Entity resolution, DTD loading and network access are off, DOCTYPEs are refused, bytes invalid in
the declared encoding are reported with their line; every problem is a
:class:`~nmsctl.errors.SetupError` with file:line. Comments and processing instructions inside a
value (``<maxIsometricForce>10<!-- -->00</maxIsometricForce>``) are dropped and the text around
them joined, so readers that take an element's ``.text`` see the whole value; comments between
elements are kept (nmsctl reads its provenance back from them).
"""
from __future__ import annotations

import io
import re
from pathlib import Path

from lxml import etree

from nmsctl.errors import SetupError

__all__ = ["parse_xml"]

_PARSER_OPTIONS = dict(
    resolve_entities=False, no_network=True, load_dtd=False, dtd_validation=False,
    huge_tree=False, remove_comments=False,
)


def parse_xml(path: Path) -> etree._ElementTree:
    """Parse an XML file safely; raise :class:`SetupError` with file:line on syntax errors."""
    path = Path(path)
    if not path.is_file():
        raise SetupError.at(path, None, None, "file not found; check the path "
                            "(relative paths resolve against the folder of the XML that names it)")
    parser = etree.XMLParser(**_PARSER_OPTIONS)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SetupError.at(path, None, None, f"cannot be read ({exc.strerror or exc}); check its permissions") from None
    if _check_encoding(raw, path):
        # XML's end-of-line rule reads CR LF and a lone CR as LF; libxml2 applies it to the values
        # but counts lines by LF only, so a CR-only file gave line 1 in every message. Normalising
        # first changes no value and makes the lines count (ASCII-compatible encodings only).
        raw = raw.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    try:
        tree = etree.parse(io.BytesIO(raw), parser, base_url=str(path))
    except OSError as exc:  # libxml2 reports encoding errors it finds as I/O errors
        raise SetupError.at(path, None, None, f"cannot be read as XML ({exc}); save it as UTF-8") from None
    except etree.XMLSyntaxError as exc:
        line = exc.lineno if exc.lineno else None
        msg = exc.msg or str(exc)
        msg = re.sub(r",? line \d+, column \d+$", "", msg)
        raise SetupError.at(path, line, None, f"not well-formed XML: {msg}") from None
    if tree.docinfo.internalDTD is not None:
        raise SetupError.at(path, 1, "!DOCTYPE", "DOCTYPE and entity declarations are not allowed in "
                            "nmsctl files (they are never resolved); remove the <!DOCTYPE ...> block")
    _join_split_text(tree)
    return tree


def _join_split_text(tree: etree._ElementTree) -> None:
    """Drop comments and processing instructions inside elements that hold text only, joining the
    text on both sides (lxml keeps only the part before the first one in ``.text``).

    One pass over the elements, each one's children looked at once: linear in the size of the
    file (a per-comment scan of the siblings made a setup of 50 MB of comments take hours).
    """
    for parent in tree.getroot().iter(tag=etree.Element):
        kids = list(parent)
        if not kids or any(isinstance(k.tag, str) for k in kids):
            continue  # no children, or elements among them: comments there are not part of a value
        if all(isinstance(k, (etree._Comment, etree._ProcessingInstruction)) for k in kids):
            parent.text = (parent.text or "") + "".join(k.tail or "" for k in kids)
            del parent[:]
            continue
        for node in kids:  # other nodes (entity references) stay, with the text around them
            if not isinstance(node, (etree._Comment, etree._ProcessingInstruction)):
                continue
            previous = node.getprevious()
            tail = node.tail or ""
            if previous is None:
                parent.text = (parent.text or "") + tail
            else:
                previous.tail = (previous.tail or "") + tail
            parent.remove(node)


_DECLARED_ENCODING = re.compile(rb"""^\s*<\?xml[^>]*encoding\s*=\s*["']([A-Za-z0-9._-]+)["']""")


def _check_encoding(raw: bytes, path: Path) -> bool:
    """Bytes that are not valid in the file's declared encoding (UTF-8 when none is declared)
    are reported with their line, instead of libxml2's bare I/O error. Returns whether the
    encoding is ASCII-compatible (False for UTF-16/32, which libxml2 reads itself).
    """
    m = _DECLARED_ENCODING.match(raw[:200])
    encoding = m.group(1).decode("ascii").lower() if m else "utf-8"
    if (raw.startswith((b"\xff\xfe", b"\xfe\xff", b"\x00\x00\xfe\xff"))
            or b"\x00" in raw[:4]  # UTF-16/32 without a byte-order mark (XML 1.0 appendix F)
            or encoding.startswith(("utf-16", "utf-32", "ucs"))):
        return False  # libxml2 reads UTF-16 itself
    try:
        raw.decode(encoding)
    except LookupError:
        raise SetupError.at(path, 1, "?xml", f"unknown encoding {encoding!r} in the XML declaration; "
                            "save the file as UTF-8 and declare encoding=\"UTF-8\"") from None
    except UnicodeDecodeError as exc:
        line = len(re.findall(rb"\r\n|\r|\n", raw[:exc.start])) + 1  # any line end
        raise SetupError.at(path, line, None, f"byte {raw[exc.start:exc.start + 1]!r} at offset {exc.start} is not "
                            f"valid {encoding.upper()} (the file was probably saved as Latin-1/Windows-1252); "
                            "save it as UTF-8, or declare its real encoding in <?xml ... encoding=\"...\"?>") from None
    return True
