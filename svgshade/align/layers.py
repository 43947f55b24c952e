"""Layer order of the aligned Scene: occlusion evidence -> DAG -> deterministic topological sort.

Matched paths keep their exemplar order (hard edges). Every other overlapping pair gets a soft
edge from the evidence of the customized image: in the pixels both cover, whichever path owns
more of them (they belong to its components) is on top, counting only pixels whose colour the
other path would not draw (a reused black outline under a traced black line shows the same
either way, and the traced one, owning the merged component, would otherwise win them all).
A region enclosed by another therefore goes above it, since the enclosing path's filled shape
covers it while the pixels are its own.
Kahn's algorithm picks, among the free nodes, the largest first (lower layers), index breaking
ties; a cycle (only soft edges can make one) is broken by dropping its weakest soft edge: the weakest
among the edges that lie on a cycle (inside one strongly connected component), never an edge that
merely waits behind the cycle. (Dropping the weakest remaining edge anywhere, as this module once
did, cut a dozen sound "eye above face" edges before it reached the cycle they waited on.)
"""

from __future__ import annotations

import numpy as np

from ..lab import fill_lab, to_lab
from ..scene import Path


def layer_order(masks: list[np.ndarray], owners: list[list[int]], labels: np.ndarray,
                fixed: list[int | None], min_overlap: int = 3, colours: list[np.ndarray | None] | None = None,
                img_lab: np.ndarray | None = None, delta_e: float = 0.0) -> tuple[list[int], int]:
    """Bottom-to-top order of the items and the number of soft edges dropped to break cycles.

    ``masks``: each item's filled shape at the working resolution; ``owners``: the image
    components each item stands for; ``fixed``: the exemplar index of matched items (None for new).
    With ``colours`` (each item's Lab colour, None for a gradient), ``img_lab`` and ``delta_e`` > 0,
    an owned overlap pixel counts only where the image differs from the *other* item's colour by
    more than ``delta_e``: where it shows both items' colour, either order draws it.
    """
    n = len(masks)
    hard: set[tuple[int, int]] = set()
    chain = sorted((f, i) for i, f in enumerate(fixed) if f is not None)
    for (_, a), (_, b) in zip(chain, chain[1:], strict=False):
        hard.add((a, b))
    soft: dict[tuple[int, int], float] = {}
    area = [int(m.sum()) for m in masks]
    telling = None
    if colours is not None and img_lab is not None and delta_e > 0:
        def telling(px: np.ndarray, k: int) -> np.ndarray:
            """The pixels whose colour item ``k`` on top would not draw."""
            c = colours[k]
            return np.ones(len(px), bool) if c is None else np.linalg.norm(px - c, axis=-1) > delta_e

    boxes = []
    for m in masks:
        ys, xs = np.nonzero(m)
        boxes.append((ys.min(), ys.max() + 1, xs.min(), xs.max() + 1) if len(ys) else None)
    for i in range(n):
        for j in range(i + 1, n):
            if fixed[i] is not None and fixed[j] is not None:
                continue
            bi, bj = boxes[i], boxes[j]
            if bi is None or bj is None:
                continue
            y0, y1 = max(bi[0], bj[0]), min(bi[1], bj[1])
            x0, x1 = max(bi[2], bj[2]), min(bi[3], bj[3])
            if y0 >= y1 or x0 >= x1:
                continue
            ov = masks[i][y0:y1, x0:x1] & masks[j][y0:y1, x0:x1]
            if ov.sum() < min_overlap:
                continue
            lab = labels[y0:y1, x0:x1][ov]
            own_i = np.isin(lab, owners[i]) if owners[i] else np.zeros(lab.shape, bool)
            own_j = np.isin(lab, owners[j]) if owners[j] else np.zeros(lab.shape, bool)
            if telling is not None:
                px = img_lab[y0:y1, x0:x1][ov]
                own_i &= telling(px, j)
                own_j &= telling(px, i)
            a, b = int(own_i.sum()), int(own_j.sum())
            if a > b:
                soft[(j, i)] = float(a - b)  # j below i
            elif b > a:
                soft[(i, j)] = float(b - a)
    edges = set(hard) | set(soft)
    dropped = 0
    order: list[int] = []
    remaining = set(range(n))
    while remaining:
        indeg = {v: 0 for v in remaining}
        for a, b in edges:
            if a in remaining and b in remaining:
                indeg[b] += 1
        free = [v for v in remaining if indeg[v] == 0]
        if not free:  # a cycle: drop the weakest soft edge that lies on one
            live = [e for e in edges if e[0] in remaining and e[1] in remaining]
            comp = _strong_components(remaining, live)
            cand = [(soft[e], e) for e in live if e in soft and comp[e[0]] == comp[e[1]]]
            _, e = min(cand)
            edges.discard(e)
            dropped += 1
            continue
        v = min(free, key=lambda k: (-area[k], k))
        order.append(v)
        remaining.discard(v)
    return order, dropped


def _strong_components(nodes: set[int], edges: list[tuple[int, int]]) -> dict[int, int]:
    """Each node's strongly connected component (Kosaraju, iterative): an edge lies on a cycle
    exactly when both its ends share one."""
    succ: dict[int, list[int]] = {v: [] for v in nodes}
    pred: dict[int, list[int]] = {v: [] for v in nodes}
    for a, b in edges:
        succ[a].append(b)
        pred[b].append(a)
    seen: set[int] = set()
    finish: list[int] = []
    for root in sorted(nodes):
        if root in seen:
            continue
        seen.add(root)
        stack = [(root, iter(succ[root]))]
        while stack:
            v, it = stack[-1]
            nxt = next((u for u in it if u not in seen), None)
            if nxt is None:
                stack.pop()
                finish.append(v)
            else:
                seen.add(nxt)
                stack.append((nxt, iter(succ[nxt])))
    comp: dict[int, int] = {}
    for root in reversed(finish):
        if root in comp:
            continue
        comp[root] = root
        todo = [root]
        while todo:
            v = todo.pop()
            for u in pred[v]:
                if u not in comp:
                    comp[u] = root
                    todo.append(u)
    return comp


def item_colours(paths: list[Path], sources: list[int | None], seg_lab: np.ndarray,
                 seg_ids: np.ndarray) -> list[np.ndarray | None]:
    """Each item's Lab colour as the image would show it: a reused path's median over its visible
    pixels in the calibrated exemplar render, else its own plain fill (or stroke) colour; None for
    a gradient. A recoloured reused part is given its exemplar colour: its overlaps then count as
    before this rule wherever the image differs from that colour (a known limit, not measured)."""
    out: list[np.ndarray | None] = []
    for path, src in zip(paths, sources, strict=True):
        if src is not None:
            vis = seg_ids == src
            if vis.any():
                out.append(np.median(seg_lab[vis], axis=0))
                continue
        if path.fill is not None or path.stroke is None or path.stroke.paint is not None:
            out.append(fill_lab(path))
        else:
            out.append(to_lab(path.stroke.color[:3].detach().cpu().numpy().astype(np.float32)))
    return out
