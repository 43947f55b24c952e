"""The evaluation data's tables: pairs.tsv / pairs_generated.tsv (exemplar -> target pairs) and
pairs_matches.tsv (the listed counterparts), read the same way by every tool.

Shape indices of pairs_matches.tsv follow match_paths.py's shapes() order (the data folder's own
script); they are mapped to Scene paths by walking both lists in document order and comparing
bounding boxes.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import warnings
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path as FsPath
from types import ModuleType

import numpy as np

from ..geometry import outline_points
from ..scene import Scene
from ..svg import load_svg


def key_value(text: str) -> tuple[str, float]:
    """argparse type of a ``KEY=VALUE`` option with a number value."""
    key, sep, value = text.partition("=")
    try:
        if sep:
            return key, float(value)
    except ValueError:
        pass
    raise argparse.ArgumentTypeError(f"expected KEY=NUMBER, got {text!r}")


def load_match_paths(data: FsPath) -> ModuleType:
    """The data folder's match_paths.py (its shapes() order and matching rules), as a module."""
    spec = importlib.util.spec_from_file_location("match_paths", data / "match_paths.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


def read_pairs(data: FsPath, names: Sequence[str]) -> list[dict[str, str]]:
    """The rows of these pair tables, each with its ``table`` name and its degradation seed
    ``_seed`` (its index in them all, so a pair's target is the same in any subset)."""
    rows: list[dict[str, str]] = []
    for name in names:
        with open(data / name, newline="") as f:
            rows += [dict(r, table=name) for r in csv.DictReader(f, delimiter="\t")]
    for i, r in enumerate(rows):
        r["_seed"] = str(i)
    return rows


def read_matches(data: FsPath) -> tuple[dict, dict]:
    """pairs_matches.tsv as ({(exemplar, target): [(exemplar shape, target shape)]},
    {(exemplar, target): {exemplar shape: the listing's level}})."""
    gt: dict = defaultdict(list)
    levels: dict = defaultdict(dict)  # the listing's kind of match per exemplar shape
    with open(data / "pairs_matches.tsv", newline="") as f:
        for r in csv.DictReader(f, delimiter="\t"):
            key = (r["exemplar_file"], r["target_file"])
            gt[key].append((int(r["exemplar_shape"]), int(r["target_shape"])))
            levels[key][int(r["exemplar_shape"])] = r["level"]
    return gt, levels


def shape_to_path(shapes: list[dict], w_norm: float, scene: Scene) -> dict[int, int]:
    """Shape index (match_paths order) -> Scene path index, by bounding boxes in document order."""
    boxes = []
    for p in scene.paths:
        o = outline_points(p, np.eye(3), 64)
        boxes.append((o.min(0), o.max(0)) if len(o) else None)
    out, j = {}, 0
    tol = 0.02 * w_norm
    for i, s in enumerate(shapes):
        lo, hi = s["bb"][0] * w_norm, s["bb"][1] * w_norm
        for k in range(j, min(j + 6, len(boxes))):
            b = boxes[k]
            if b is not None and max(np.abs(b[0] - lo).max(), np.abs(b[1] - hi).max()) < tol:
                out[i] = k
                j = k + 1
                break
    return out


def load_pair(row: dict, data: FsPath, mp: ModuleType, gt: dict) -> tuple[Scene, Scene, dict, int]:
    """Both scenes of a pairs.tsv row, the ground truth as {exemplar path: target path}, and the
    number of listed matches (shape indices mapped through match_paths.py's shape order)."""
    ex_fn, tg_fn = data / row["exemplar_file"], data / row["target_file"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exemplar = load_svg(ex_fn)
        target = load_svg(tg_fn)
    ex_shapes, ex_w = mp.shapes(str(ex_fn))
    tg_shapes, tg_w = mp.shapes(str(tg_fn))
    ex_map = shape_to_path(ex_shapes, ex_w, exemplar)
    tg_map = shape_to_path(tg_shapes, tg_w, target)
    pairs = gt.get((row["exemplar_file"], row["target_file"]), [])
    counterpart = {ex_map[e]: tg_map[t] for e, t in pairs if e in ex_map and t in tg_map}
    return exemplar, target, counterpart, len(pairs)
