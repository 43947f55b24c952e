"""OUTDIR/index.html: exemplar, target, result and metrics per job, readable without a server.

Every image is a relative link inside OUTDIR (exemplars and targets are copied into
``_gallery/``), so the folder can be zipped, moved or opened from a file manager.
"""

from __future__ import annotations

import html
import os
import shutil
from pathlib import Path
from typing import Any

from ..fileio import atomic_write, atomic_write_text

METRICS = ("sim_s", "smoothness", "sim_cus", "sim_clip")
STYLE = """
body{font-family:system-ui,sans-serif;margin:1.5em;color:#222}
table{border-collapse:collapse}td,th{border-bottom:1px solid #ddd;padding:.4em .6em;vertical-align:middle}
th{text-align:left;background:#f4f4f4}img{width:128px;height:128px;object-fit:contain;background:#fff;
border:1px solid #eee}.failed,.invalid{color:#b00;max-width:24em;overflow-wrap:anywhere}
.ok,.skipped{color:#070}
td.m{font-variant-numeric:tabular-nums}
"""


def _copy(src: str, dest: Path) -> bool:
    if not src or not Path(src).is_file():
        return False
    if not dest.is_file() or dest.stat().st_size != Path(src).stat().st_size:
        atomic_write(dest, lambda tmp: shutil.copyfile(src, tmp))
    return True


def _readable(path: Path) -> bool:
    """Whether a browser can show this raster (a failed row may name an unreadable file)."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            im.verify()
        return True
    except Exception:  # noqa: BLE001 - any decoding failure
        return False


def _img(outdir: Path, path: Path | None, alt: str) -> str:
    if path is None or not path.is_file():
        return "<td>&mdash;</td>"
    rel = html.escape(os.path.relpath(path, outdir).replace(os.sep, "/"), quote=True)
    return f'<td><a href="{rel}"><img src="{rel}" alt="{html.escape(alt, quote=True)}"></a></td>'


def write_gallery(outdir: Path, records: list[dict[str, Any]]) -> Path:
    """Write index.html (atomically) for the summary ``records``."""
    gal = outdir / "_gallery"
    gal.mkdir(exist_ok=True)
    n_ok = sum(r["status"] in ("ok", "skipped") for r in records)
    rows = []
    for r in records:
        rid = r.get("id") or ""
        ex = tg = res = None
        if r["status"] != "invalid" and rid:
            if _copy(str(r.get("exemplar", "")), gal / f"{rid}.exemplar.svg"):
                ex = gal / f"{rid}.exemplar.svg"
            target = str(r.get("target", ""))
            if r.get("mode") == "prompt":
                tg = Path(target) if target else None
            else:
                suffix = Path(target).suffix.lower() or ".png"
                if _readable(Path(target)) and _copy(target, gal / f"{rid}.target{suffix}"):
                    tg = gal / f"{rid}.target{suffix}"
            if r["status"] in ("ok", "skipped"):
                res = outdir / rid / "result.svg"
        metrics = "<br>".join(f"{k} {r[k]:.4f}" for k in METRICS if isinstance(r.get(k), (int, float)))
        paths = ""
        if r.get("paths_result") is not None:
            paths = (f"{r['paths_result']} paths from {r.get('paths_exemplar')}, "
                     f"{r.get('reused_paths')} reused, {r.get('traced_paths')} traced")
        secs = f"{r['seconds']:.1f} s" if isinstance(r.get("seconds"), (int, float)) else ""
        contact = outdir / rid / "contact.png" if rid else None
        link = (f'<br><a href="{html.escape(rid)}/contact.png">contact sheet</a>'
                if contact is not None and contact.is_file() and res is not None else "")
        reason = f"<br>{html.escape(str(r['reason']))}" if r.get("reason") else ""
        status = html.escape(r["status"]) + reason
        prompt = f"<br><i>{html.escape(str(r['prompt']))}</i>" if r.get("prompt") else ""
        rows.append(
            f'<tr id="job-{html.escape(rid)}"><td>{r["line"]}</td><td>{html.escape(rid)}{prompt}</td>'
            f'<td class="{html.escape(r["status"])}">{status}</td>'
            + _img(outdir, ex, f"exemplar {rid}") + _img(outdir, tg, f"target {rid}")
            + _img(outdir, res, f"result {rid}")
            + f'<td class="m">{metrics}</td><td>{html.escape(paths)}<br>{secs}{link}</td></tr>')
    page = (
        "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>svgshade batch</title>"
        f"<style>{STYLE}</style></head><body>\n<h1>svgshade batch</h1>\n"
        f"<p>{n_ok} of {len(records)} jobs done. <a href=\"summary.csv\">summary.csv</a></p>\n"
        "<table><thead><tr><th>line</th><th>id</th><th>status</th><th>exemplar</th><th>target</th>"
        "<th>result</th><th>metrics</th><th>paths, time</th></tr></thead><tbody>\n"
        + "\n".join(rows) + "\n</tbody></table></body></html>\n")
    return atomic_write_text(outdir / "index.html", page)
