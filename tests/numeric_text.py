"""Compare generated text files with committed ones across machines.

A file regenerated on another machine (another libm, BLAS, CPU) can print the same float with
different last digits (``0.49218783966635166`` vs ``0.492187839666355``). Such files are compared
token by token: every number parsed and compared with a tight relative tolerance, everything
between the numbers (tags, names, labels, separators) compared exactly. Bit-identity of reruns on
one machine is tested elsewhere with plain equality.
"""
from __future__ import annotations

import math
import re

# a decimal number as Python and C print it (sign, digits, fraction, exponent), not inside a word
_NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?(?![\w.])")

#: relative tolerance: far above the ~1e-15 relative differences between machines, far below any
#: change of the generating code that matters
RTOL = 1e-9
#: absolute tolerance for values that should be 0 (round-off around zero)
ATOL = 1e-12


def split_numbers(text: str) -> tuple[list[str], list[str]]:
    """Split ``text`` into the text between numbers and the numbers (``len(parts) == len(numbers) + 1``)."""
    parts, numbers, last = [], [], 0
    for m in _NUMBER.finditer(text):
        parts.append(text[last:m.start()])
        numbers.append(m.group())
        last = m.end()
    parts.append(text[last:])
    return parts, numbers


def numeric_text_differences(new: str, old: str, *, rtol: float = RTOL, atol: float = ATOL,
                             limit: int = 5) -> list[str]:
    """Describe where ``new`` differs from ``old`` beyond rounding (up to ``limit`` items, lines of ``old``).

    Lines are compared pairwise; a line differs when its text between numbers differs, it has
    another count of numbers, or one of its numbers differs by more than ``atol + rtol * |old|``
    (integers, NaN and inf included: those must match exactly).
    """
    a, b = new.splitlines(), old.splitlines()
    problems = []
    if len(a) != len(b):
        problems.append(f"{len(a)} lines, expected {len(b)}")
    for k, (la, lb) in enumerate(zip(a, b, strict=False), start=1):
        if la == lb:
            continue
        pa, na = split_numbers(la)
        pb, nb = split_numbers(lb)
        if pa != pb or len(na) != len(nb):
            problems.append(f"line {k}: text differs: {la[:120]!r} vs {lb[:120]!r}")
        else:
            for x, y in zip(na, nb, strict=True):
                if x == y:
                    continue
                fx, fy = float(x), float(y)
                if not (math.isfinite(fx) and math.isfinite(fy) and abs(fx - fy) <= atol + rtol * abs(fy)):
                    problems.append(f"line {k}: {x} vs {y} (relative difference "
                                    f"{abs(fx - fy) / max(abs(fy), 1e-300):.2g} > {rtol:g})")
                    break
        if len(problems) >= limit:
            break
    return problems


def assert_text_numerically_equal(new: str, old: str, what: str = "", **kw) -> None:
    """Assert :func:`numeric_text_differences` finds nothing."""
    problems = numeric_text_differences(new, old, **kw)
    assert not problems, f"{what}: " + "; ".join(problems)


def assert_matches_printed(value: float, printed: str, what: str = "") -> None:
    """Assert that ``value`` is the figure ``printed`` (e.g. ``"0.739"`` in the README) to within one
    unit of its last printed digit.

    On the machine that printed it, ``value`` rounds to ``printed`` (within half a unit); another
    machine's last-digit differences can flip the rounding of a value near a boundary, so exact
    equality of the formatted strings would fail there for no change of the numbers.
    """
    decimals = len(printed.split(".", 1)[1]) if "." in printed else 0
    unit = 10.0 ** -decimals
    assert math.isfinite(value) and abs(value - float(printed)) <= unit * (1 + 1e-9), (
        f"{what}: {value!r} is not {printed} (within {unit:g})")


def printed_line_problem(line: str, doc: str) -> str | None:
    """Why ``line`` (figures printed as a document prints them) is not a line of ``doc``, or None.

    A line of ``doc`` with the same text between its numbers (and as many numbers) must hold
    every number to within one unit of the document's last printed digit (the document was made
    on another machine, whose last-digit differences can flip a rounding).
    """
    parts, numbers = split_numbers(line)
    candidates = [split_numbers(d)[1] for d in doc.splitlines() if split_numbers(d)[0] == parts]
    if not candidates:
        return f"no line like {line!r} in the document"
    for printed in candidates:
        try:
            for value, p in zip(numbers, printed, strict=True):
                assert_matches_printed(float(value), p)
        except AssertionError:
            continue
        return None
    return f"{line!r}: the document's line with these labels has other figures ({candidates[0]})"
