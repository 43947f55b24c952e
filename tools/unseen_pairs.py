#!/usr/bin/env python
"""Pairs that are not in ../shared/data: the same emoji sets, fetched from npm, paired by their names.

Issue 18 asks for every number on the held third *and* on pairs not in shared/. This builds such
a set, in the layout ``tools/eval.py --data DIR`` and ``tools/eval_alignment.py --data DIR`` read:
``DIR/<set>/<file>.svg``, ``pairs.tsv``, an empty ``pairs_generated.tsv``, ``pairs_matches.tsv``
(the listing, computed by shared/data's own ``match_paths.py``, copied beside it) and a README
with the sources and licences.

Pairs come from the sets' naming, not from looking at pictures, so they are chosen blind:

* Twemoji (npm ``@twemoji/svg`` 15.0.0) and OpenMoji (npm ``openmoji`` 17.0.0, ``color/svg``):
  a ZWJ sequence ``B-200d-X`` (a profession, an accessory, a gender) is paired with its base ``B``
  (``fe0f`` dropped), and a skin-tone variant ``B-1f3fb`` .. ``B-1f3ff`` with ``B``;
* Fluent Emoji flat (npm ``@iconify-json/fluent-emoji-flat`` 1.2.6): ``name-rest`` and
  ``rest-name`` with ``name`` (``man`` -> ``man-cook``, ``dog`` -> ``service-dog``), and skin
  tones (``-light``, ``-medium`` ...) with the toneless name.

Pairs already in shared/data's tables are left out; so are files outside 3-80 shapes and pairs
whose listing has no shared shape (recall would be undefined). From what is left, ``--per-set``
pairs of each set are kept, the smallest by sha256 of the two names (a fixed choice that no
result influences), at most ``--tones`` of them skin-tone pairs: those are recolourings in place,
the easy kind, and half the candidates; shared/data has 3 in its 52 built pairs.

    python tools/unseen_pairs.py --out ../unseen [--per-set 20] [--cache DIR] [--data ../shared/data]
    python tools/eval_alignment.py --data ../unseen --features weightfree --variants degraded
    python tools/eval.py --data ../unseen --methods svgshade,gt --backend shader
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import importlib.util
import json
import shutil
import subprocess
import sys
import tarfile
import warnings
from collections.abc import Iterable, Iterator
from pathlib import Path as FsPath

PACKAGES = {
    "twemoji": ("@twemoji/svg", "15.0.0", "CC BY 4.0, Twitter and jdecked"),
    "openmoji": ("openmoji", "17.0.0", "CC BY-SA 4.0, the OpenMoji project"),
    "fluent-emoji-flat": ("@iconify-json/fluent-emoji-flat", "1.2.6", "MIT, Microsoft"),
}
TONES_CP = ("1f3fb", "1f3fc", "1f3fd", "1f3fe", "1f3ff")
TONES_NAME = ("light", "medium-light", "medium", "medium-dark", "dark")
COLUMNS = ["exemplar_file", "target_file", "category", "n_paths_exemplar", "n_paths_target",
           "n_shared_paths", "n_exact", "n_recolored", "n_translated", "n_rigid", "n_scaled", "n_similar",
           "palette_overlap", "source", "description"]
LEVELS = ["exact", "recolored", "translated", "rigid", "scaled", "similar"]


def codepoint_pairs(stems: Iterable[str]) -> list[tuple[str, str, str]]:
    """(exemplar stem, target stem, rule) from codepoint file names, case kept as given."""
    have = {s.lower(): s for s in stems}
    out = []
    for low, stem in sorted(have.items()):
        parts = low.split("-")
        if "200d" in parts:
            base = "-".join(p for p in parts[: parts.index("200d")] if p != "fe0f")
            rule = "zwj"
        elif len(parts) == 2 and parts[1] in TONES_CP:
            base, rule = parts[0], "skin-tone"
        else:
            continue
        if any(t in parts for t in TONES_CP) and rule == "zwj":
            continue  # a toned profession: its toneless one is the variant to pair
        if base in have and base != low:
            out.append((have[base], stem, rule))
    return out


def name_pairs(names: Iterable[str]) -> list[tuple[str, str, str]]:
    """(exemplar, target, rule) from hyphenated names: a name and a longer name containing it whole."""
    have = set(names)
    out = []
    for name in sorted(have):
        for tone in TONES_NAME:
            if name.endswith("-" + tone) and name[: -len(tone) - 1] in have:
                base = name[: -len(tone) - 1]
                if not any(base.endswith("-" + t) for t in TONES_NAME):
                    out.append((base, name, "skin-tone"))
                break
        else:
            words = name.split("-")
            for k in range(1, len(words)):
                for base in ("-".join(words[:k]), "-".join(words[k:])):
                    if base in have and not any(w in TONES_NAME for w in words):
                        out.append((base, name, "name-variant"))
    return sorted(set(out))


def npm_package(name: str, version: str, cache: FsPath) -> FsPath:
    """The unpacked package folder (``npm pack`` into the cache once)."""
    dest = cache / f"{name.replace('/', '_')}-{version}"
    if (dest / "package").is_dir():
        return dest / "package"
    dest.mkdir(parents=True, exist_ok=True)
    if shutil.which("npm") is None:
        raise SystemExit("unseen_pairs: npm is not installed (Debian: apt-get install npm)")
    got = subprocess.run(["npm", "pack", f"{name}@{version}", "--silent"], cwd=dest, capture_output=True,
                         text=True, timeout=600)
    if got.returncode != 0:
        raise SystemExit(f"unseen_pairs: npm pack {name}@{version} failed: {got.stderr.strip()[-300:]}")
    tgz = dest / got.stdout.strip().splitlines()[-1]
    with tarfile.open(tgz) as t:
        t.extractall(dest, filter="data")
    return dest / "package"


def set_files(key: str, pkg: FsPath, tmp: FsPath) -> dict[str, FsPath]:
    """stem -> SVG file of one set (Fluent's icons written out as the shared files are)."""
    if key == "twemoji":
        return {f.stem: f for f in pkg.glob("*.svg")}
    if key == "openmoji":
        return {f.stem: f for f in (pkg / "color" / "svg").glob("*.svg")}
    icons = json.loads((pkg / "icons.json").read_text())
    w, h = icons.get("width", 16), icons.get("height", 16)
    tmp.mkdir(parents=True, exist_ok=True)
    out = {}
    for name, icon in icons["icons"].items():
        fn = tmp / f"{name}.svg"
        fn.write_text('<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" '
                      f'viewBox="0 0 {icon.get("width", w)} {icon.get("height", h)}">{icon["body"]}</svg>')
        out[name] = fn
    return out


def pair_key(a: str, b: str) -> str:
    return hashlib.sha256(f"{a}|{b}".encode()).hexdigest()


def take(stream: Iterator[tuple], n: int, tones: int) -> list[tuple]:
    """The next ``n`` pairs of ``stream``, at most ``tones`` of them skin tones (the rest of
    those passed over)."""
    out: list[tuple] = []
    while len(out) < n:
        item = next(stream, None)
        if item is None:
            break
        if item[2] == "skin-tone":
            if tones <= 0:
                continue
            tones -= 1
        out.append(item)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=FsPath, required=True)
    ap.add_argument("--data", type=FsPath, default=FsPath(__file__).resolve().parents[2] / "shared" / "data")
    ap.add_argument("--cache", type=FsPath, default=FsPath.home() / ".cache" / "svgshade-unseen")
    ap.add_argument("--per-set", type=int, default=20)
    ap.add_argument("--tones", type=int, default=4,
                    help="at most this many skin-tone pairs per set (recolourings in place: the easy kind)")
    ap.add_argument("--sets", default=",".join(PACKAGES))
    ap.add_argument("--offset", type=int, default=0,
                    help="leave out the first N pairs of each set (chosen as --per-set N chooses them): "
                         "--offset 20 gives a second set, disjoint from the default one")
    args = ap.parse_args(argv)
    mp_file = args.data / "match_paths.py"
    if not mp_file.is_file():
        print(f"unseen_pairs: no match_paths.py in {args.data}", file=sys.stderr)
        return 2
    spec = importlib.util.spec_from_file_location("match_paths", mp_file)
    mp = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mp)  # type: ignore[union-attr]
    shared = set()
    for table in ("pairs.tsv", "pairs_generated.tsv"):
        if (args.data / table).is_file():
            with open(args.data / table, newline="") as f:
                shared |= {(r["exemplar_file"].lower(), r["target_file"].lower())
                           for r in csv.DictReader(f, delimiter="\t")}
    args.out.mkdir(parents=True, exist_ok=True)
    rows, matches, readme = [], [], []
    for key in args.sets.split(","):
        name, version, licence = PACKAGES[key]
        files = set_files(key, npm_package(name, version, args.cache), args.cache / f"{key}-svg")
        cands = codepoint_pairs(files) if key != "fluent-emoji-flat" else name_pairs(files)
        cands = [c for c in cands if (f"{key}/{c[0]}.svg".lower(), f"{key}/{c[1]}.svg".lower()) not in shared]
        cands.sort(key=lambda c: pair_key(c[0], c[1]))
        def listed(cands=cands, files=files):  # noqa: ANN202 - the pairs that pass, in hash order
            for ex, tg, rule in cands:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    try:
                        n_a, n_b, lv, m = mp.match(str(files[ex]), str(files[tg]))
                    except Exception:  # noqa: BLE001 - a file svgelements cannot read is skipped
                        continue
                if 3 <= n_a <= 80 and 3 <= n_b <= 80 and m:
                    yield ex, tg, rule, n_a, n_b, lv, m

        stream = listed()
        take(stream, args.offset, args.tones)  # an earlier set's pairs: left out
        kept = 0
        for ex, tg, rule, n_a, n_b, lv, m in take(stream, args.per_set, args.tones):
            (args.out / key).mkdir(exist_ok=True)
            for stem in (ex, tg):
                shutil.copyfile(files[stem], args.out / key / f"{stem}.svg")
            ef, tf = f"{key}/{ex}.svg", f"{key}/{tg}.svg"
            rows.append([ef, tf, f"unseen-{rule}", n_a, n_b, len(m), *lv, "", key, f"{ex} -> {tg}"])
            matches += [[ef, tf, i, j, LEVELS[lev], f"{d:.5f}"] for i, j, lev, d in m]
            kept += 1
        readme.append(f"| `{key}/` | npm `{name}` {version} | {licence} | {kept} of {len(cands)} |")
        print(f"{key}: {kept} pairs kept of {len(cands)} candidates", file=sys.stderr)
    with open(args.out / "pairs.tsv", "w", newline="") as f:
        w = csv.writer(f, delimiter="\t", lineterminator="\n")
        w.writerow(COLUMNS)
        w.writerows(rows)
    (args.out / "pairs_generated.tsv").write_text("\t".join(COLUMNS) + "\n")
    with open(args.out / "pairs_matches.tsv", "w", newline="") as f:
        w = csv.writer(f, delimiter="\t", lineterminator="\n")
        w.writerow(["exemplar_file", "target_file", "exemplar_shape", "target_shape", "level", "distance"])
        w.writerows(matches)
    shutil.copyfile(mp_file, args.out / "match_paths.py")
    (args.out / "README.md").write_text(
        "# Pairs not in shared/data (tools/unseen_pairs.py)\n\nPaired by the sets' names, chosen by a "
        "hash of the names; the listing is shared/data's match_paths.py (copied here).\n\n"
        "| folder | source | licence | pairs |\n|---|---|---|---|\n" + "\n".join(readme) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
