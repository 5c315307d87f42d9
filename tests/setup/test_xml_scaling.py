"""Issue 21, item 13: a setup with many comments must parse in time linear in their number.

``safexml._join_split_text`` scanned every comment's siblings once per comment: 8,000 comments took
6.6 s, 16,000 took 20.9 s, and a 50 MB setup of comments ran past 600 s. The check counts work,
not time (a timing ratio flakes on a loaded machine): the Python and C function calls that parsing
makes (``sys.setprofile``), for two sizes. Four times the comments must cost about four times the
calls (the quadratic version made sixteen times as many: one ``isinstance`` per sibling per comment).
"""
from __future__ import annotations

import sys

import pytest
from lxml import etree
from minimal import write_minimal

from nmsctl.safexml import parse_xml

SMALL, LARGE = 500, 2_000  # 4 times the comments: linear about 4 times the calls, quadratic 16
MAX_RATIO = 6


def _parse_calls(path) -> int:
    """The number of function calls (Python and C) that parsing ``path`` makes."""
    calls = 0

    def count(frame, event, arg):
        nonlocal calls
        if event in ("call", "c_call"):
            calls += 1

    sys.setprofile(count)
    try:
        parse_xml(path)
    finally:
        sys.setprofile(None)
    return calls


@pytest.mark.parametrize("where", ["before-first-element", "inside-a-value", "after-last-element"])
def test_parse_time_grows_linearly_with_the_number_of_comments(tmp_path, where):
    run_xml = write_minimal(tmp_path)
    text = run_xml.read_text()

    def setup_with(n):
        comments = "<!-- a comment -->" * n
        if where == "before-first-element":
            return text.replace("<model>", comments + "<model>", 1)
        if where == "inside-a-value":
            return text.replace("<tendon>elastic</tendon>", f"<tendon>elas{comments}tic</tendon>", 1)
        return text.replace("</nmsctlRun>", comments + "</nmsctlRun>", 1)

    base = tmp_path / "run_0.xml"
    base.write_text(setup_with(0))
    fixed = _parse_calls(base)  # the calls that do not depend on the comments
    calls = {}
    for n in (SMALL, LARGE):
        p = tmp_path / f"run_{n}.xml"
        p.write_text(setup_with(n))
        calls[n] = _parse_calls(p) - fixed
    ratio = calls[LARGE] / max(calls[SMALL], 1)
    assert ratio < MAX_RATIO, (calls, ratio)


def test_comments_inside_a_value_still_join_its_text(tmp_path):
    run_xml = write_minimal(tmp_path)
    run_xml.write_text(run_xml.read_text().replace("<tendon>elastic</tendon>",
                                                   "<tendon>el<!-- 1 -->as<?pi x?>t<!-- 2 --><!-- 3 -->ic</tendon>"))
    root = parse_xml(run_xml).getroot()
    assert root.find("tendon").text == "elastic" and len(root.find("tendon")) == 0
    # comments between elements are kept (provenance is read back from them)
    run_xml.write_text(run_xml.read_text().replace("<model>", "<!-- keep me --><model>"))
    assert any("keep me" in (c.text or "") for c in parse_xml(run_xml).getroot().iter(tag=etree.Comment))
