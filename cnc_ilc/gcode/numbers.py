"""Numbers written as G-code words, many at once: the text :func:`fmt_number` gives each value (Python's
``f"{v:.{d}f}"``, its trailing fractional zeros dropped, the point kept, a negative zero written ``0.``),
from one compiled loop.

Why not Python's formatting: a learned program of an hour-long part has millions of words, and
formatting them one at a time, then stripping their zeros with a regular expression, was a third of
a learning pass. Python (and C's printf) round the exact binary value of ``v`` to ``d`` decimals,
halves to even; :func:`_digits` does the same: ``v·10^d`` is split exactly into a double and its
rounding error (Dekker's product), and the error decides the cases the double alone cannot
(``tests/test_numbers.py`` compares the two on random, tie and edge values).
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: the largest v·10^d handled by the compiled loop (beyond it, or for NaN/inf, Python formats)
_P_MAX = 2.0 ** 52
_SPLIT = 134217729.0           # 2^27 + 1: Veltkamp's split of a double into two 26-bit halves


@numba.njit(cache=True, inline="always")
def _two_product(a, b):
    """(p, e) with p = fl(a·b) and p + e = a·b exactly (Dekker 1971; no FMA needed)."""
    p = a * b
    c = _SPLIT * a
    ah = c - (c - a)
    al = a - ah
    c = _SPLIT * b
    bh = c - (c - b)
    bl = b - bh
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, e


@numba.njit(cache=True, inline="always")
def _digits(a, scale):
    """round(a·scale) for a ≥ 0, a·scale < 2^52: the nearest integer to the exact product, halves
    to even (C's printf on the binary value)."""
    p, e = _two_product(a, scale)
    n = np.floor(p)
    frac = p - n                              # exact: n ≤ p < n + 1, both on p's grid
    if frac > 0.5 or (frac == 0.5 and (e > 0.0 or (e == 0.0 and n % 2.0 == 1.0))):
        n += 1.0
    # otherwise n: below the half, |e| ≤ ulp(p)/2 cannot reach it, since 0.5 and frac lie on p's grid
    return np.int64(n)


@numba.njit(cache=True)
def _fixed_text(vals, letters, decimals):
    """The words of vals (M, n) as text: row by row, ``letter`` + number, words joined by a space and
    rows by a newline. Returns (bytes as uint8, ok); ok False: a value the loop cannot write (NaN,
    inf, or |v|·10^d ≥ 2^52), and the caller formats in Python."""
    m, k = vals.shape
    scale = 10.0 ** decimals
    ipow = np.int64(10) ** decimals
    out = np.empty(m * k * 28 + m, np.uint8)
    digits = np.empty(24, np.uint8)
    w = 0
    for i in range(m):
        if i:
            out[w] = 10
            w += 1
        for j in range(k):
            if j:
                out[w] = 32
                w += 1
            v = vals[i, j]
            a = abs(v)
            if not (a * scale < _P_MAX):      # NaN, inf, or too large
                return out[:0], False
            n = _digits(a, scale)
            out[w] = letters[j]
            w += 1
            neg = v < 0.0 or (v == 0.0 and math.copysign(1.0, v) < 0.0)
            if n != 0 and neg:
                out[w] = 45                   # '-'
                w += 1
            ip = n // ipow
            fp = n - ip * ipow
            c = 0                             # the integer part's digits, least significant first
            while True:
                digits[c] = 48 + ip % 10
                c += 1
                ip //= 10
                if ip == 0:
                    break
            while c:
                c -= 1
                out[w] = digits[c]
                w += 1
            if decimals or (n == 0 and neg):  # '.'; with no decimals only a negative zero's "0."
                out[w] = 46
                w += 1
            if fp:                            # (fp is 0 when decimals is 0)
                div = ipow // 10
                while fp:                     # the fraction's digits, its trailing zeros left out
                    out[w] = 48 + fp // div
                    w += 1
                    fp %= div
                    div //= 10
    return out[:w], True


def fmt_number(v: float, decimals: int) -> str:
    """One number as a G-code word writes it: ``f"{v:.{decimals}f}"``, trailing fractional zeros
    dropped (``10.``), a negative zero as ``0.``."""
    s = f"{v:.{decimals}f}"
    if "." in s:
        s = s.rstrip("0").rstrip(".")
        if "." not in s:
            s += "."
    if s in ("-0.", "-0"):
        s = "0."
    return s


def _python_text(vals: np.ndarray, letters: str, decimals: int) -> str:
    """What :func:`_fixed_text` writes, word by word in Python (its reference and its fallback)."""
    return "\n".join(" ".join(a + fmt_number(v, decimals) for a, v in zip(letters, row, strict=True))
                     for row in vals.tolist())


def fixed_text(vals, letters: str, decimals: int) -> str:
    """The words ``letters[j]`` + ``vals[i, j]`` of vals (M, n), each number as :func:`fmt_number` writes
    it: words
    joined by a space, rows by a newline (no final newline). ``decimals``: 0 to 15."""
    vals = np.ascontiguousarray(vals, dtype=np.float64)
    if vals.ndim != 2 or vals.shape[1] != len(letters) or not 0 <= decimals <= 15:
        raise ValueError("fixed_text: vals (M, len(letters)) and decimals 0 to 15")
    if not len(vals):
        return ""
    buf, ok = _fixed_text(vals, np.frombuffer(letters.encode("ascii"), np.uint8), int(decimals))
    return buf.tobytes().decode("ascii") if ok else _python_text(vals, letters, decimals)


# --------------------------------------------------------------------------- reading
#: the axis letters a plain line may hold (the reader's ``_PLAIN``)
_AXIS_BYTES = np.zeros(256, np.bool_)
_AXIS_BYTES[np.frombuffer(b"XYZABCUVW", np.uint8)] = True


@numba.njit(cache=True)
def _plain_kernel(buf, axis, n_lines):
    """Per line of ``buf`` (lines joined by newlines): whether it is one or more words, each an axis
    letter and a number (``[-+]? (digits [. digits] | . digits)``), spaces before words and at the
    end, nothing else: the reader's regular expression ``_PLAIN``, matched by hand."""
    out = np.zeros(n_lines, np.bool_)
    i, n, line = 0, len(buf), 0
    while line < n_lines:
        words, ok = 0, True
        while True:
            while i < n and buf[i] == 32:
                i += 1
            if i == n or buf[i] == 10:
                break
            if not axis[buf[i]]:
                ok = False
                break
            i += 1
            if i < n and (buf[i] == 45 or buf[i] == 43):
                i += 1
            nd = 0
            while i < n and 48 <= buf[i] <= 57:
                i += 1
                nd += 1
            nf = 0
            if i < n and buf[i] == 46:
                i += 1
                while i < n and 48 <= buf[i] <= 57:
                    i += 1
                    nf += 1
                if nd == 0 and nf == 0:
                    ok = False
                    break
            elif nd == 0:
                ok = False
                break
            words += 1
        out[line] = ok and words > 0
        while i < n and buf[i] != 10:            # to the next line
            i += 1
        i += 1
        line += 1
    return out


def plain_lines(lines: list[str]) -> np.ndarray | None:
    """Which of ``lines`` are axis words alone, upper case, as cncilc writes a polyline's blocks:
    bool (len(lines),), the reader's ``_PLAIN.fullmatch`` of each, in one compiled pass (matching
    that expression line by line was half of reading a learned program), except that its digits are
    ASCII ones only (``\\d`` also matches other scripts' digits, which the batch reading could not
    encode: such a line now goes to the full reading). None if a line holds a newline."""
    buf = np.frombuffer("\n".join(lines).encode("utf-8", "surrogatepass"), np.uint8)
    if int(np.count_nonzero(buf == 10)) != len(lines) - 1:
        return None
    return _plain_kernel(buf, _AXIS_BYTES, len(lines))


#: exact powers of ten as doubles: 10^0 … 10^22 (10^23 is not a double)
_POW10 = np.array([10.0 ** i for i in range(23)])


@numba.njit(cache=True)
def _plain_values(buf, col_of, pow10, m, n):
    """The words of ``m`` plain lines (``buf``: the lines joined by newlines, each matching the
    reader's ``_PLAIN``): values (m, n) and given (m, n), by axis column (``col_of``: byte → column,
    −1 for a letter the machine lacks), and whether every word was read exactly here.

    A number of at most 15 significant digits is its digits as an integer (exact in a double)
    divided by 10^(digits after the point) (exact up to 10^22): one correctly rounded operation,
    so the double that ``float()`` or ``strtod`` give (Clinger 1990, the fast path). False, and the
    caller reads the run as before, for a longer number, a letter the machine lacks, or one given
    twice on a line."""
    vals = np.zeros((m, n))
    given = np.zeros((m, n), np.bool_)
    i, nb, row = 0, len(buf), 0
    while i < nb:
        c = buf[i]
        if c == 10:
            row += 1
            i += 1
            continue
        if c == 32:
            i += 1
            continue
        j = col_of[c]
        if j < 0 or given[row, j]:
            return vals, given, False
        i += 1
        neg = False
        if buf[i] == 45 or buf[i] == 43:
            neg = buf[i] == 45
            i += 1
        mant, sig, frac, point = 0, 0, 0, False
        while i < nb:
            d = buf[i]
            if d == 46:
                point = True
            elif 48 <= d <= 57:
                if mant > 0 or d > 48:
                    sig += 1
                mant = mant * 10 + (d - 48) if sig <= 15 else mant
                if point:
                    frac += 1
            else:
                break
            i += 1
        if sig > 15 or frac > 22:
            return vals, given, False
        v = mant / pow10[frac]
        vals[row, j] = -v if neg else v
        given[row, j] = True
    return vals, given, True


def plain_values(text: str, col_of: np.ndarray, m: int, n: int):
    """:func:`_plain_values` of ``text`` (``m`` plain lines joined by newlines, ``n`` axes)."""
    buf = np.frombuffer(text.encode("ascii"), np.uint8)
    return _plain_values(buf, col_of, _POW10, m, n)
