"""The batch manifest: CSV or JSON Lines, one job a row, every row checked before anything runs.

Columns: ``id``, ``exemplar``, ``target`` or ``prompt``, and any ``svgshade customize`` long
option without its dashes (``iterations``, ``size``, ``dino-model`` or ``dino_model``, ...) or
stage field (``align.min_fit``): :class:`~svgshade.config.CustomizeConfig`'s flat options.
An empty CSV cell or a JSON ``null`` means "not given". Relative paths resolve against the
manifest's folder. A bad row becomes a :class:`RowError` (line number and one-line reason); the
other rows still run.
"""

from __future__ import annotations

import csv
import io
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InputError
from . import job as jobmod

ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")
RESERVED_IDS = {"summary.csv", "index.html"}


@dataclass
class Row:
    line: int
    id: str
    options: dict[str, Any]  # column -> value, paths made absolute; ``exemplar`` included
    key: str = ""
    mode: str = "target"
    fields: dict[str, Any] = field(default_factory=dict)  # the row as written


@dataclass
class RowError:
    line: int
    id: str | None
    reason: str

    def __str__(self) -> str:
        return f"line {self.line}" + (f" ({self.id})" if self.id else "") + f": {self.reason}"


def _records(path: Path) -> list[tuple[int, dict[str, Any]]]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise InputError(f"cannot read manifest {path}: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise InputError(f"manifest {path} is not UTF-8 text") from exc
    jsonl = path.suffix.lower() in (".jsonl", ".ndjson", ".json") or text.lstrip().startswith("{")
    out: list[tuple[int, dict[str, Any]]] = []
    if jsonl:
        for n, line in enumerate(text.splitlines(), 1):
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            try:
                rec = json.loads(line)
            except ValueError as exc:
                rec = {"__error__": f"not a JSON object: {exc.msg} (column {exc.colno})"}
            if not isinstance(rec, dict):
                rec = {"__error__": "not a JSON object"}
            out.append((n, rec))
        return out
    reader = csv.reader(io.StringIO(text))
    header: list[str] | None = None
    for cells in reader:
        n = reader.line_num
        if not cells or all(not c.strip() for c in cells):
            continue
        if header is None:
            header = [c.strip() for c in cells]
            dup = sorted({h for h in header if header.count(h) > 1})
            if dup:
                raise InputError(f"manifest {path}: line {n}: repeated columns {dup}")
            continue
        if len(cells) != len(header):
            out.append((n, {"__error__": f"{len(cells)} cells for {len(header)} columns"}))
            continue
        out.append((n, {h: c.strip() for h, c in zip(header, cells, strict=True) if c.strip() != ""}))
    if header is None:
        raise InputError(f"manifest {path} is empty")
    return out


def check_row(rec: dict[str, Any], root: Path) -> tuple[str, dict[str, Any], str]:
    """(id, options with absolute paths, mode) of one record; InputError says what is wrong."""
    if "__error__" in rec:
        raise InputError(rec["__error__"])
    rec = {jobmod.normalize_name(str(k)): v for k, v in rec.items() if v is not None}
    rid = str(rec.pop("id", "")).strip()
    if not rid:
        raise InputError("no id")
    if not ID_RE.match(rid) or rid in RESERVED_IDS:
        raise InputError(f"id {rid!r} is not a usable folder name (letters, digits, . _ -; 100 at most)")
    has_t, has_p = "target" in rec, "prompt" in rec
    if has_t == has_p:
        raise InputError("give exactly one of target and prompt")
    if "exemplar" not in rec:
        raise InputError("no exemplar")
    for name in jobmod.path_options():
        if name in rec:
            p = Path(str(rec[name])).expanduser()
            rec[name] = str(p if p.is_absolute() else (root / p).resolve())
    return rid, rec, "target" if has_t else "prompt"


def read_manifest(path: str | Path) -> tuple[list[Row], list[RowError]]:
    """Every row of the manifest, checked: (good rows, bad rows). InputError when the file itself
    cannot be read."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"manifest {path} does not exist")
    root = path.resolve().parent
    rows: list[Row] = []
    errors: list[RowError] = []
    seen: dict[str, int] = {}
    for line, rec in _records(path):
        rid = str(rec.get("id", "")).strip() or None
        try:
            rid, options, mode = check_row(rec, root)
            if rid in seen:
                raise InputError(f"id {rid!r} is already used on line {seen[rid]}")
            key = jobmod.job_key(jobmod.parse_options(options))
        except InputError as exc:
            errors.append(RowError(line, rid, str(exc)))
            continue
        seen[rid] = line
        rows.append(Row(line=line, id=rid, options=options, key=key, mode=mode, fields=dict(rec)))
    if not rows and not errors:
        raise InputError(f"manifest {path} has no rows")
    return rows, errors
