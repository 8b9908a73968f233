"""Numbers for people: a value with the digits its error bar supports."""

from __future__ import annotations

import math


def format_error(value, err) -> str:
    """``value +- err`` with the digits the error supports: two significant digits of
    the error, and the value rounded to the same decimal place.

    ``format_error(0.0131, 0.000316)`` is ``"0.01310 +- 0.00032"``; far from 1 the two
    share a power of ten: ``format_error(3.4e-6, 1.23e-7)`` is ``"(3.40 +- 0.12)e-06"``.
    Without a usable error (None, NaN, 0) the value gets three significant digits and the
    error reads ``n/a``.
    """
    if value is None or not math.isfinite(value):
        return "n/a" if value is None else f"{value}"
    if err is None or not math.isfinite(err) or err <= 0:
        return f"{value:.3g} +- n/a"
    place = math.floor(math.log10(err)) - 1  # decimal place of the error's second digit
    if round(err, -place) >= 10 ** (place + 2):  # 0.0996 rounds to 0.10: one place less
        place += 1
    err_r, value_r = round(err, -place), round(value, -place)
    top = math.floor(math.log10(max(abs(value_r), err_r)))
    if -3 <= top < 5:
        digits = max(0, -place)
        return f"{value_r:.{digits}f} +- {err_r:.{digits}f}"
    scale = 10.0 ** top
    digits = max(0, top - place)
    return f"({value_r / scale:.{digits}f} +- {err_r / scale:.{digits}f})e{top:+03d}"
