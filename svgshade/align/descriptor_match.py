"""Match phase: descriptors of the exemplar's segments and the image's components, and the
dual-softmax match (:mod:`.matching`) of the paths not kept in place against the components
they left."""

from __future__ import annotations

import numpy as np

from .features import Features, get_features
from .frame import Draft, Frame
from .matching import cosine, match


def describe(frame: Frame, features: str | Features, dino_model: str | None,
             dino_stride: int | None) -> tuple[Features, np.ndarray, np.ndarray]:
    """(the descriptor, path descriptors [P, D], component descriptors [C, D])."""
    segs, comps, n_paths = frame.segs, frame.comps, frame.n_paths
    feats = get_features(features, **({"model_dir": dino_model, "stride": dino_stride}
                                      if features == "dino" else {}))
    if frame.valid.any():
        pdesc = feats.describe(segs.image, segs.ids, n_paths, segs.ids >= 0)
        cdesc = feats.describe(comps.image, comps.labels, comps.n, comps.fg)
    else:
        pdesc, cdesc = np.zeros((n_paths, 1)), np.zeros((comps.n, 1))
    return feats, pdesc, cdesc


def match_rest(frame: Frame, draft: Draft, pdesc: np.ndarray, cdesc: np.ndarray) -> None:
    """Each component not taken in place goes to its dual-softmax path (above the threshold)."""
    opt, comps = frame.opt.match, frame.comps
    draft.sim = cosine(pdesc, cdesc)
    taken = {c for p in draft.placed for c in draft.regions[p]}
    cidx = np.array([c for c in range(comps.n) if c not in taken], np.int64)
    rest = frame.valid.copy()
    rest[list(draft.placed)] = False
    mres = match(pdesc, cdesc[cidx], temperature=opt.temperature, threshold=opt.threshold, valid_paths=rest)
    draft.prob[:, cidx] = mres.probability
    for k, p in enumerate(mres.assignment):
        if p >= 0:
            draft.regions[int(p)].append(int(cidx[k]))
    # many-to-one: a path left without a component takes its own best one when that pair passes the
    # threshold too (one image component standing for several same-coloured exemplar paths)
    if opt.share_components and len(cidx):
        for p in np.nonzero(rest)[0]:
            p = int(p)
            if draft.regions[p]:
                continue
            c = int(np.argmax(draft.prob[p]))
            if draft.prob[p, c] >= opt.threshold:
                draft.regions[p] = [c]
                draft.shared.add(p)
