"""Text from files and options, made safe to show: control characters (C0 but newline, DEL,
C1, terminal escape sequences) and lone surrogates become visible escapes, and Rich markup
is escaped, so no input is ever interpreted by the terminal or by Rich."""

from __future__ import annotations

import re

_UNSAFE = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f\ud800-\udfff]")
_UNSAFE_CELL = re.compile("[\x00-\x1f\x7f-\x9f\ud800-\udfff]")


def _code(m: re.Match) -> str:
    c = ord(m.group())
    return f"\\x{c:02x}" if c < 0x100 else f"\\u{c:04x}"


def printable(text, newlines: bool = True) -> str:
    """``text`` with every control character and lone surrogate as ``\\xNN`` / ``\\uNNNN``
    (newlines kept unless ``newlines`` is false)."""
    return (_UNSAFE if newlines else _UNSAFE_CELL).sub(_code, str(text))


def markup_safe(text, newlines: bool = True) -> str:
    """:func:`printable` text with Rich markup escaped: for titles, cells and messages."""
    from rich.markup import escape

    return escape(printable(text, newlines))


def md_cell(text) -> str:
    """A Markdown table cell: printable, one line, pipes, backslashes and markup characters escaped."""
    t = printable(text, newlines=False).replace("\\", "\\\\")
    return re.sub(r"([|*_`\[\]<>#~])", r"\\\1", t)
