"""Internal XML entities, expanded by svgshade itself within a fixed budget before the XML parse.

Adobe Illustrator's exports (and resvg's tests) declare internal entities in the DTD's internal
subset (``<!ENTITY ns_svg "http://www.w3.org/2000/svg">``) and use them in attributes and
content. The XML parser keeps refusing every entity declaration (defusedxml); this module first
rewrites the document: it reads the internal subset, refuses external and parameter entities
(nothing is ever fetched), computes every entity's expanded size before building any string (a
billion-laughs file fails at once instead of growing), replaces ``&name;`` references in the
document body, and drops the declarations.
"""

from __future__ import annotations

import re

from ..errors import SvgParseError

MAX_EXPANSION = 1 << 20  # bytes that entity expansion may add to a document, in all
MAX_DEPTH = 16  # entities nested deeper than this are refused
PREDEFINED = {b"amp", b"lt", b"gt", b"quot", b"apos"}

_DOCTYPE_RE = re.compile(rb"<!DOCTYPE\s[^\[>]*(\[)?", re.IGNORECASE)
_DECL_RE = re.compile(
    rb"<!ENTITY\s+(%\s+)?([A-Za-z_:][\w.:-]*)\s+(?:\"([^\"]*)\"|'([^']*)'|(SYSTEM|PUBLIC)\b[^>]*)\s*>"
)
_REF_RE = re.compile(rb"&([A-Za-z_:][\w.:-]*);")
_COMMENT_RE = re.compile(rb"<!--.*?-->", re.S)
_PI_RE = re.compile(rb"<\?.*?\?>", re.S)
_VERBATIM_RE = re.compile(rb"(<!--.*?-->|<!\[CDATA\[.*?\]\]>)", re.S)  # no references inside


def _internal_subset(data: bytes, open_at: int) -> int:
    """Index of the ``]`` that ends the internal subset opened at ``open_at`` (quotes and
    comments skipped), or raise."""
    i, n = open_at, len(data)
    while i < n:
        c = data[i:i + 1]
        if data.startswith(b"<!--", i):
            j = data.find(b"-->", i + 4)
            if j < 0:
                break
            i = j + 3
            continue
        if c in (b'"', b"'"):
            j = data.find(c, i + 1)
            if j < 0:
                break
            i = j + 1
            continue
        if c == b"]":
            return i
        i += 1
    raise SvgParseError("malformed XML: unterminated DTD internal subset")


def expand(data: bytes) -> bytes:
    """``data`` with its internal entities expanded and its internal subset removed; unchanged
    when it declares none. Raises SvgParseError for external or parameter entities, cycles,
    undefined entities and expansions over the budget."""
    if b"<!ENTITY" not in data:
        return data
    m = _DOCTYPE_RE.search(data)
    if m is None or m.group(1) is None:
        raise SvgParseError("malformed XML: <!ENTITY outside a DTD internal subset")
    start, end = m.end(), _internal_subset(data, m.end())
    subset = data[start:end]
    close = data.find(b">", end)
    if close < 0:
        raise SvgParseError("malformed XML: unterminated DOCTYPE")
    values: dict[bytes, bytes] = {}
    rest = _PI_RE.sub(b" ", _COMMENT_RE.sub(b" ", subset))
    for d in _DECL_RE.finditer(rest):
        if d.group(1) is not None:
            raise SvgParseError("SVG declares a parameter entity (refused)")
        if d.group(5) is not None:
            raise SvgParseError("SVG references an external XML entity or DTD (refused)")
        name = d.group(2)
        if name not in values:  # XML: the first declaration binds
            values[name] = d.group(3) if d.group(3) is not None else d.group(4)
    if rest.count(b"<!ENTITY") != len(_DECL_RE.findall(rest)):
        raise SvgParseError("malformed or unsupported <!ENTITY declaration (refused)")

    sizes: dict[bytes, int] = {}

    def size(name: bytes, depth: int, active: tuple[bytes, ...]) -> int:
        if name in sizes:
            return sizes[name]
        if name in active:
            raise SvgParseError(f"XML entity {name.decode(errors='replace')!r} references itself (refused)")
        if depth > MAX_DEPTH:
            raise SvgParseError("XML entities nested too deep (refused)")
        v = values[name]
        total = len(v)
        for r in _REF_RE.finditer(v):
            ref = r.group(1)
            if ref in PREDEFINED:
                continue
            if ref not in values:
                raise SvgParseError(f"undefined XML entity {ref.decode(errors='replace')!r}")
            total += size(ref, depth + 1, active + (name,)) - len(r.group(0))
            if total > MAX_EXPANSION:
                raise SvgParseError("XML entity expansion exceeds its budget (refused)")
        sizes[name] = total
        return total

    body = data[close + 1:]
    pieces = _VERBATIM_RE.split(body)  # odd pieces are comments and CDATA sections
    growth = 0
    for r in (r for i, p in enumerate(pieces) if i % 2 == 0 for r in _REF_RE.finditer(p)):
        ref = r.group(1)
        if ref in PREDEFINED:
            continue
        if ref not in values:
            raise SvgParseError(f"undefined XML entity {ref.decode(errors='replace')!r}")
        growth += size(ref, 0, ())
        if growth > MAX_EXPANSION:
            raise SvgParseError("XML entity expansion exceeds its budget (refused)")

    memo: dict[bytes, bytes] = {}

    def text(name: bytes) -> bytes:
        if name not in memo:
            memo[name] = _REF_RE.sub(lambda r: r.group(0) if r.group(1) in PREDEFINED else text(r.group(1)),
                                     values[name])
        return memo[name]

    def sub(piece: bytes) -> bytes:
        return _REF_RE.sub(lambda r: r.group(0) if r.group(1) in PREDEFINED else text(r.group(1)), piece)

    expanded = b"".join(p if i % 2 else sub(p) for i, p in enumerate(pieces))
    # Keep the DOCTYPE's name and external id (never fetched), drop the internal subset.
    return data[:start - 1] + data[close:close + 1] + expanded
