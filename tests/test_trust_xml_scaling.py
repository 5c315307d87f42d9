"""Issue 21, item 13: a setup with many comments must parse in time linear in their number.

``safexml._join_split_text`` scanned every comment's siblings once per comment: 8,000 comments took
6.6 s, 16,000 took 20.9 s, and a 50 MB setup of comments ran past 600 s. The check compares two
sizes within one process (the best of five parses each, with the garbage collector paused so that
its passes over the many node proxies do not blur the algorithm's cost), with a ratio far above
linear and far below quadratic, and no absolute time limit.
"""
from __future__ import annotations

import gc
import time

import pytest
from lxml import etree

from minimal import write_minimal
from nmsctl.safexml import parse_xml

SMALL, LARGE = 2_000, 32_000  # linear: 16 times the time (about 40 measured: caches); quadratic: 256 times
MAX_RATIO = 100


def _best_parse_time(path, repeats=5) -> float:
    best = float("inf")
    gc.collect()
    gc.disable()
    try:
        for _ in range(repeats):
            t0 = time.perf_counter()
            parse_xml(path)
            best = min(best, time.perf_counter() - t0)
    finally:
        gc.enable()
    return best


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

    times = {}
    for n in (SMALL, LARGE):
        p = tmp_path / f"run_{n}.xml"
        p.write_text(setup_with(n))
        times[n] = _best_parse_time(p)
    ratio = times[LARGE] / max(times[SMALL], 1e-6)
    assert ratio < MAX_RATIO, (times, ratio)


def test_comments_inside_a_value_still_join_its_text(tmp_path):
    run_xml = write_minimal(tmp_path)
    run_xml.write_text(run_xml.read_text().replace("<tendon>elastic</tendon>",
                                                   "<tendon>el<!-- 1 -->as<?pi x?>t<!-- 2 --><!-- 3 -->ic</tendon>"))
    root = parse_xml(run_xml).getroot()
    assert root.find("tendon").text == "elastic" and len(root.find("tendon")) == 0
    # comments between elements are kept (provenance is read back from them)
    run_xml.write_text(run_xml.read_text().replace("<model>", "<!-- keep me --><model>"))
    assert any("keep me" in (c.text or "") for c in parse_xml(run_xml).getroot().iter(tag=etree.Comment))
