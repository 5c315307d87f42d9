"""Schema validation of setups and models, and helpers to walk them, with file:line messages.

Parsing itself is :func:`nmsctl.safexml.parse_xml` (re-exported here), the bottom layer shared with
:mod:`nmsctl.io`. Schema errors from libxml2 are rewritten into one line each that names the file,
the line, the element, and, for a misspelling, the closest valid name.
"""
from __future__ import annotations

import math
import os
import re
from functools import cache
from pathlib import Path

from lxml import etree

from nmsctl.check import closest, input_file_problem, path_length_problem, short_text, suggestion  # noqa: F401 (re-exported)
from nmsctl.errors import Issue
from nmsctl.safexml import _PARSER_OPTIONS, parse_xml  # noqa: F401 (re-exported)

_XS = "{http://www.w3.org/2001/XMLSchema}"


def _allowed_children(doc) -> dict[str, set]:
    """Element name -> names of the child elements the schema allows (merged over contexts)."""
    types = {t.get("name"): t for t in doc.iter(_XS + "complexType") if t.get("name")}
    groups = {g.get("name"): g for g in doc.iter(_XS + "group") if g.get("name")}

    def collect(node, out):
        for c in node:
            if c.tag == _XS + "element":
                out.add(c.get("name") or c.get("ref"))
            elif c.tag == _XS + "group" and c.get("ref"):
                collect(groups[c.get("ref")], out)
            elif c.tag in (_XS + "choice", _XS + "sequence", _XS + "all", _XS + "complexType",
                           _XS + "complexContent", _XS + "extension"):
                collect(c, out)
        return out

    allowed: dict[str, set] = {}
    for el in doc.iter(_XS + "element"):
        name = el.get("name")
        if not name:
            continue
        ctype = types.get(el.get("type")) if el.get("type") else el.find(_XS + "complexType")
        if ctype is not None:
            allowed.setdefault(name, set()).update(collect(ctype, set()))
    return allowed


@cache
def _schema(name: str):
    path = Path(__file__).parent / "schemas" / name
    # parsed from its file so that <xs:include> of the shared types resolves beside it
    doc = etree.parse(str(path), etree.XMLParser(**_PARSER_OPTIONS)).getroot()
    for inc in doc.findall(_XS + "include"):  # merge included definitions for the name tables
        inc_doc = etree.parse(str(path.parent / inc.get("schemaLocation")), etree.XMLParser(**_PARSER_OPTIONS)).getroot()
        merged = etree.Element(_XS + "schema")
        merged.extend([etree.fromstring(etree.tostring(c)) for c in (*inc_doc, *doc) if c.tag != _XS + "include"])
        names_doc = merged
        break
    else:
        names_doc = doc
    attributes = frozenset(a.get("name") for a in names_doc.iter(_XS + "attribute"))
    return etree.XMLSchema(doc), attributes, _allowed_children(names_doc)


_UNEXPECTED = re.compile(r"Element '([^']+)': This element is not expected\.(?: Expected is(?: one of)? \( ([^)]*) \))?")
_ATTR_NOT_ALLOWED = re.compile(r"Element '([^']+)', attribute '([^']+)': The attribute '[^']+' is not allowed")
_ATTR_MISSING = re.compile(r"Element '([^']+)': The attribute '([^']+)' is required but missing")
_ENUM = re.compile(r"Element '([^']+)'(?:, attribute '([^']+)')?: \[facet 'enumeration'\] The value '([^']*)' is not an element of the set \{([^}]*)\}")
_ATOMIC = re.compile(r"Element '([^']+)'(?:, attribute '([^']+)')?: '([^']*)' is not a valid value of the (?:atomic|list|local (?:atomic|list)) type '?([^'.]*)'?")
_MISSING_CHILD = re.compile(r"Element '([^']+)': Missing child element\(s\)\. Expected is(?: one of)? \( ([^)]*) \)")
_TYPE_NAMES = {"xs:double": "a number", "doubleList": "a list of numbers", "xs:positiveInteger": "a positive whole number",
               "xs:boolean": "true or false", "xs:integer": "a whole number"}


def _rewrite(message: str, attributes, parent_allowed=None) -> tuple[str | None, str]:
    """(element, message) for a libxml2 schema error message."""
    message = message.strip()
    m = _UNEXPECTED.match(message)
    if m:
        element, expected = m.group(1), m.group(2)
        allowed = [e.strip() for e in expected.split(",")] if expected else sorted(parent_allowed or ())
        allowed = [a.split("}")[-1] for a in allowed]
        hint = suggestion(element, allowed)
        listed = f" (allowed here: {', '.join(allowed)})" if allowed else ""
        return element, f"unknown or misplaced element{hint or ''}{listed if not hint else ''}"
    m = _ATTR_NOT_ALLOWED.match(message)
    if m:
        return m.group(1), f"unknown attribute '{m.group(2)}'{suggestion(m.group(2), attributes)}"
    m = _ATTR_MISSING.match(message)
    if m:
        return m.group(1), f"attribute '{m.group(2)}' is required; add {m.group(2)}=\"...\""
    m = _ENUM.match(message)
    if m:
        element, attr, value, allowed = m.groups()
        options = [o.strip().strip("'") for o in allowed.split(",")]
        what = f"attribute '{attr}'" if attr else "value"
        return element, (f"{what} '{value}' is not allowed{suggestion(value, options)} "
                         f"(allowed: {', '.join(options)})")
    m = _ATOMIC.match(message)
    if m:
        element, attr, value, type_name = m.groups()
        wanted = _TYPE_NAMES.get(type_name, type_name)
        what = f"attribute '{attr}'" if attr else "content"
        return element, f"{what} '{value}' is not {wanted}"
    m = _MISSING_CHILD.match(message)
    if m:
        wanted = [e.strip() for e in m.group(2).split(",")]
        return m.group(1), f"missing child element <{wanted[0]}>" + (
            f" (one of {', '.join(wanted)})" if len(wanted) > 1 else "")
    m = re.match(r"Element '([^']+)'(?:, attribute '[^']+')?: (.*)", message)
    if m:
        return m.group(1), m.group(2)
    return None, message


#: The file format version every nmsctl XML file (setups, models) is written in and read as.
FORMAT_VERSION = 1


def check_format_version(root, path: Path) -> list[Issue]:
    """The root's ``version`` attribute: absent or :data:`FORMAT_VERSION`; a later version is a
    file for a newer nmsctl (its elements may mean something this one does not know), anything
    else a typo.
    """
    v = root.get("version")
    try:
        number = float(v) if v is not None else FORMAT_VERSION
    except ValueError:
        number = math.nan
    if number == FORMAT_VERSION:  # "1", " 1", "1.0"
        return []
    where = f"{root.tag} version"
    if math.isfinite(number) and number > FORMAT_VERSION:
        return [Issue(path, root.sourceline, where, f"format version {v.strip()} is newer than this nmsctl reads "
                      f"({FORMAT_VERSION}); upgrade nmsctl, or write the file for version {FORMAT_VERSION}")]
    return [Issue(path, root.sourceline, where, f"'{v}' is not a format version; use version=\"{FORMAT_VERSION}\" "
                  "(or leave it out)")]


def validate(tree: etree._ElementTree, schema_name: str, path: Path) -> list[Issue]:
    """Validate ``tree`` against a packaged schema; return every problem as an :class:`Issue`
    (the root's format version too, :func:`check_format_version`).
    """
    schema, attributes, allowed = _schema(schema_name)
    version = check_format_version(tree.getroot(), path)
    if schema.validate(tree):
        return version
    by_line = {}
    for el in tree.iter():
        if isinstance(el.tag, str):
            by_line.setdefault((el.sourceline, el.tag), el)
    issues = []
    for err in schema.error_log:
        m = _UNEXPECTED.match(err.message.strip())
        parent_allowed = None
        if m:
            el = by_line.get((err.line, m.group(1)))
            parent = el.getparent() if el is not None else None
            parent_allowed = allowed.get(parent.tag) if parent is not None else None
        element, message = _rewrite(err.message, attributes, parent_allowed)
        if (message.endswith("is not a list of numbers") and issues and issues[-1].line == err.line
                and issues[-1].element == element):
            continue  # libxml2 reports the bad item, then the whole list: keep the item
        issues.append(Issue(path, err.line or None, element, message))
    return version + issues


def children(element, tag: str):
    """The child elements of ``element`` named ``tag`` (comments skipped)."""
    return [c for c in element if isinstance(c.tag, str) and c.tag == tag]


def text(element) -> str:
    """The element's text, stripped ('' when empty)."""
    return (element.text or "").strip()


def once(element, tag: str, path: Path, issues: list[Issue], *, required: bool = False):
    """The single child ``tag`` of ``element``; records an issue when repeated or missing."""
    found = children(element, tag)
    if len(found) > 1:
        issues.append(Issue(path, found[1].sourceline, tag,
                            f"appears {len(found)} times in <{element.tag}> (first at line "
                            f"{found[0].sourceline}); keep one"))
    if not found:
        if required:
            issues.append(Issue(path, element.sourceline, element.tag, f"missing required child <{tag}>"))
        return None
    return found[0]


def resolve(base: Path, value: str) -> Path:
    """Resolve a path written in an XML file against that file's folder."""
    p = Path(value.strip()).expanduser()
    # absolute, so that messages ("not found (looked for ...)") and provenance name the real place
    return Path(os.path.normpath(p if p.is_absolute() else (Path(base).absolute().parent / p)))


def named_files(path) -> list[Path]:
    """Every file a setup names (``file=`` attributes and ``<model>``), resolved; best effort.

    For a setup that cannot be read yet (its model is made by another setup of the same batch):
    which results directories it reads. An XML that cannot be parsed names none.
    """
    from nmsctl.errors import NmsctlError

    try:
        root = parse_xml(Path(path)).getroot()
    except NmsctlError:
        return []
    out = []
    for el in root.iter():
        if not isinstance(el.tag, str):
            continue
        if el.get("file"):
            out.append(resolve(path, el.get("file")))
        if el.tag == "model" and text(el):
            out.append(resolve(path, text(el)))
    return out


def missing_files(root, path: Path) -> list[Issue]:
    """Files named by a setup (``file=`` attributes and ``<model>``) that do not exist.

    Called when the schema check failed, so that a misspelt element does not hide a wrong path
    that can be checked on its own: the user fixes both in one go.
    """
    issues = []
    for el in root.iter():
        if not isinstance(el.tag, str):
            continue
        named = [("file", el.get("file"))] if el.get("file") else []
        if el.tag == "model" and text(el):
            named.append(("model", text(el)))
        for what, value in named:
            problem = input_file_problem(what, value, resolve(path, value))
            if problem:
                issues.append(Issue(path, el.sourceline, el.tag, problem))
    return issues
