"""Layer order: occlusion evidence, exemplar order kept, acyclic and deterministic."""

from __future__ import annotations

import numpy as np
from skimage.draw import disk

from svgshade.align.layers import layer_order


def _disk(cy: int, cx: int, r: int, shape: tuple[int, int] = (100, 100)) -> np.ndarray:
    m = np.zeros(shape, bool)
    rr, cc = disk((cy, cx), r, shape=shape)
    m[rr, cc] = True
    return m


def test_enclosed_region_goes_above() -> None:
    face, eye = _disk(50, 50, 40), _disk(40, 40, 8)
    labels = np.full((100, 100), -1)
    labels[face] = 0
    labels[eye] = 1  # the image shows the eye where both cover
    order, dropped = layer_order([eye, face], [[1], [0]], labels, [None, None])
    assert order == [1, 0] and dropped == 0


def test_exemplar_order_is_kept_even_against_evidence() -> None:
    a, b = _disk(50, 50, 30), _disk(50, 50, 10)
    labels = np.full((100, 100), -1)
    labels[a] = 0
    labels[b] = 1
    order, _ = layer_order([a, b], [[0], [1]], labels, [5, 2])  # exemplar says b (2) below a (5)
    assert order == [1, 0]


def test_cycle_is_broken_deterministically() -> None:
    # three items where every pair's evidence says "the next one is above": a cycle
    a = _disk(40, 40, 20)
    b = _disk(40, 60, 20)
    c = _disk(58, 50, 20)
    labels = np.full((100, 100), -1)
    labels[a & b] = 1  # b above a
    labels[b & c] = 2  # c above b
    labels[c & a] = 0  # a above c
    labels[a & b & c] = -1
    masks, owners, fixed = [a, b, c], [[0], [1], [2]], [None, None, None]
    order, dropped = layer_order(masks, owners, labels, fixed)
    assert sorted(order) == [0, 1, 2] and dropped >= 1
    for _ in range(3):
        assert layer_order(masks, owners, labels, fixed) == (order, dropped)


def test_order_is_a_topological_order_of_the_evidence() -> None:
    rng = np.random.default_rng(0)
    masks, owners = [], []
    labels = np.full((100, 100), -1)
    for i in range(12):
        m = _disk(int(rng.integers(20, 80)), int(rng.integers(20, 80)), int(rng.integers(5, 25)))
        labels[m] = i  # later ones are painted on top: a consistent occlusion story
        masks.append(m)
        owners.append([i])
    order, dropped = layer_order(masks, owners, labels, [None] * 12)
    assert dropped == 0
    pos = {v: k for k, v in enumerate(order)}
    for i in range(12):
        for j in range(i + 1, 12):
            ov = masks[i] & masks[j]
            if (labels[ov] == j).sum() >= 3:
                assert pos[i] < pos[j]


def test_cycle_break_drops_only_edges_on_the_cycle() -> None:
    # matched a below matched b (exemplar order); the image puts the face above b and a above the
    # face: a cycle. The eye inside the face waits behind it with the weakest edge of all, which
    # is sound and must survive the break (it once went first, and the face hid the eye).
    a, b, face, eye = _disk(38, 50, 15), _disk(50, 50, 25), _disk(60, 50, 20), _disk(68, 50, 4)
    labels = np.full((100, 100), -1)
    labels[a] = 0
    labels[b] = 1
    labels[face] = 2
    labels[a & face] = 0
    labels[eye] = 3
    order, dropped = layer_order([a, b, face, eye], [[0], [1], [2], [3]], labels, [0, 1, None, None])
    pos = {v: k for k, v in enumerate(order)}
    assert dropped == 1
    assert pos[0] < pos[1] and pos[2] < pos[3]


def test_an_overlap_in_both_items_colour_is_no_evidence() -> None:
    """A reused black outline (exemplar order: above the face) under a traced black ring that owns
    the merged black component, the ring's filled shape over the face: counting the shared black
    pixels for the ring makes a cycle (face < outline < ring < face) whose weakest edge is the
    true one; counted only where the image differs from the other item's colour, there is none."""
    h = w = 100
    face = _disk(50, 50, 30)
    outline = _disk(50, 50, 33) & ~_disk(50, 50, 29)
    ring = _disk(50, 50, 34)  # a traced ring: its filled shape covers the face
    black_px = _disk(50, 50, 34) & ~_disk(50, 50, 28)
    labels = np.full((h, w), -1)
    labels[face & ~black_px] = 0
    labels[black_px] = 1
    yellow, black = np.array([90.0, -5.0, 80.0]), np.array([5.0, 0.0, 0.0])
    img = np.zeros((h, w, 3))
    img[labels == 0] = yellow
    img[labels == 1] = black
    masks, owners, fixed = [face, outline, ring], [[0], [], [1]], [0, 1, None]
    _, dropped = layer_order(masks, owners, labels, fixed)
    assert dropped == 1
    order, dropped = layer_order(masks, owners, labels, fixed, colours=[yellow, black, black], img_lab=img,
                                 delta_e=20.0)
    assert dropped == 0 and order.index(0) < order.index(1)
    assert order.index(2) < order.index(0)  # the face owns what it covers of the ring's shape
    # a gradient (no colour) still counts every owned pixel
    _, dropped = layer_order(masks, owners, labels, fixed, colours=[yellow, None, black], img_lab=img,
                             delta_e=20.0)
    assert dropped == 1
