"""The cross-machine text comparison of regenerated files (tests/numeric_text.py) can fail."""
from __future__ import annotations

import pytest
from numeric_text import (
    assert_text_numerically_equal,
    numeric_text_differences,
    split_numbers,
)


def test_last_digit_differences_of_printed_floats_are_equal():
    """Floats printed with other last digits on another machine compare equal."""
    old = '<mtu name="rect_fem_r" rmsError="3.853e-06">0.492187839666355 0.4891896556704207 -1e-300</mtu>'
    new = '<mtu name="rect_fem_r" rmsError="3.853e-06">0.49218783966635166 0.4891896556704224 0</mtu>'
    assert numeric_text_differences(new, old) == []


@pytest.mark.parametrize("new", [
    '<mtu name="rect_fem_l" rmsError="3.853e-06">0.492187839666355</mtu>',   # a name
    '<mtu name="rect_fem_r" rmsError="3.853e-06">0.4921878</mtu>',            # a number beyond 1e-9
    '<mtu name="rect_fem_r" rmsError="3.853e-06">0.492187839666355 1</mtu>',  # one more number
    '<mtu name="rect_fem_r" rmsError="3.853e-05">0.492187839666355</mtu>',    # an exponent
    '<mtu name="rect_fem_r" rmsError="nan">0.492187839666355</mtu>',
])
def test_other_text_or_numbers_differ(new):
    """A changed name, number, count or exponent is a difference."""
    old = '<mtu name="rect_fem_r" rmsError="3.853e-06">0.492187839666355</mtu>'
    assert numeric_text_differences(new, old)
    with pytest.raises(AssertionError):
        assert_text_numerically_equal(new, old, "m.xml")


def test_numbers_inside_names_are_text():
    """Digits inside a word are text, compared exactly."""
    parts, numbers = split_numbers("R2_hip 12 gait2392 x1.5 -3e+2")
    assert numbers == ["12", "-3e+2"] and "gait2392" in parts[1] and "x1.5" in parts[1]


def test_line_count_differs():
    """A missing line is a difference."""
    assert numeric_text_differences("a 1\nb 2", "a 1") == ["2 lines, expected 1"]


def test_a_printed_figure_matches_within_one_unit_of_its_last_digit():
    """0.7385 printed as 0.739 on one machine may print as 0.738 on another: both match."""
    from numeric_text import assert_matches_printed

    for value in (0.7385, 0.73849999, 0.7395, 0.738):
        assert_matches_printed(value, "0.739")
    for value in (0.7379, 0.7401, float("nan")):
        with pytest.raises(AssertionError):
            assert_matches_printed(value, "0.739")
    assert_matches_printed(183.44, "183.4")
    with pytest.raises(AssertionError):
        assert_matches_printed(183.6, "183.4")


def test_a_printed_table_row_is_found_with_its_figures_to_one_unit():
    from numeric_text import printed_line_problem

    doc = "| walk_a | 0.91 / 0.88 (12.3 / 4.5) |\n| walk_b | 0.70 / 0.66 (20.1 / 9.9) |\n"
    assert printed_line_problem("| walk_b | 0.71 / 0.66 (20.1 / 9.8) |", doc) is None
    assert "other figures" in printed_line_problem("| walk_b | 0.73 / 0.66 (20.1 / 9.9) |", doc)
    assert "no line like" in printed_line_problem("| walk_c | 0.70 / 0.66 (20.1 / 9.9) |", doc)
