"""Alignment options, one group per phase.

``AlignOptions(keep=KeepOptions(...), register=RegisterOptions(...), ...)`` builds them grouped;
every field also has a flat name, unique across the groups (the name it had when the options were
one flat list), so command lines and option dicts can say ``min_fit=0.5`` without knowing the
group: :meth:`AlignOptions.with_flat` sets fields by those names and refuses unknown ones.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
from typing import Any

from ..errors import InputError
from .components import ComponentOptions
from .matching import DEFAULT_TEMPERATURE, DEFAULT_THRESHOLD


@dataclass
class KeepOptions:
    """Keep in place: reuse paths whose visible segment is still there, in its colour."""

    in_place: bool = True  # first reuse paths whose visible segment is still there in its colour
    in_place_cover: float = 0.5  # a path is in place if one component covers this share of it
    in_place_delta_e: float = 18.0  # ... and has its colour within this Delta E (after calibration)
    recolor_iou: float = 0.8  # paths tiling one image component this well stay in place, recoloured
    recolor_cover: float = 0.85  # ... each with at least this share of its visible pixels inside it
    residual_split: bool = True  # a kept component's pieces its kept paths leave unexplained are matched
    residual_reach: int = 1  # ... outside the kept paths' shapes grown by this many pixels
    residual_width: int = 3  # ... at least this many pixels wide
    residual_min_px: int = 20  # ... and this large
    residual_min_share: float = 0.001  # ... or this share of the working image, whichever is more


@dataclass
class MatchOptions:
    """Descriptor match of the paths not kept in place against the components not taken."""

    temperature: float = DEFAULT_TEMPERATURE
    threshold: float = DEFAULT_THRESHOLD
    share_components: bool = True  # a path may take its best component even if another path won it


@dataclass
class RegisterOptions:
    """Registration of each matched path onto its region."""

    registration: str = "similarity"  # or "affine" (the paper); similarity is the released code's
    min_fit: float = 0.6  # a descriptor match whose moved segment fits its region worse is dropped
    refine: int = 2  # a fitting move is polished by a local search from this many best candidates
    refine_rescue: float = 0.85  # ... and one that does not fit is taken when polished it fits this well
    render_register: bool = False  # choose each matched path's move by its renders (render_register.py)
    render_min: float = 0.75  # ... a best rendered score under this: the path is left unmatched
    render_replace: bool = False  # ... also for moves that fit (else only those under min_fit)
    render_margin: float = 0.03  # ... a confident point-set move within this of the best stays
    render_confident: float = 0.5  # ... confident: its descriptor probability at least this
    render_agree: float = 0.85  # ... and a confident move whose render scores this is not searched
    render_delta_e: float = 25.0  # ... an image pixel shows the path's colour within this Delta E
    render_affine: bool = True  # ... refine the similarity as an affine move as well
    render_accepts: bool = True  # ... its score replaces the accept phase's agreement test
    render_match: bool = False  # decide each unplaced path's component by its renders (render_match.py)
    render_candidates: int = 4  # ... among its descriptor region and the best-ranked ones of its colour


@dataclass
class AcceptOptions:
    """Acceptance of each placement by per-pixel colour evidence (agreement, spill, outline)."""

    keep_agree: float = 0.6  # a path whose visible pixels agree this much in place stays there
    keep_agree_unmatched: float = 0.85  # ... this much when no descriptor match supports it either
    agree_delta_e: float = 30.0  # a pixel agrees when its image colour is within this Delta E
    agree_reach: int = 1  # ... anywhere within this many pixels of where it lands
    accept_agree: float = 0.8  # a moved path whose moved pixels agree less is dropped
    occluded_floor: float = 0.6  # ... unless they agree this much and pass once those landing on
    # other foreground (what a part over it may hide) are left out
    max_spill: float = 0.5  # a reused path whose surroundings show its colour more is a reshaped part
    soft_spill: float = 0.2  # ... or more than this while its own pixels agree less than
    soft_spill_agree: float = 0.95  # ... this share
    spill_fit: float = 0.85  # ... unless its moved segment and its region coincide this well (IoU)
    min_edges: float = 0.2  # a path left in place must show this share of its outline on steady parts
    min_edge_samples: int = 20  # ... when it has at least this many outline samples there
    colors: str = "exemplar"  # matched paths keep the exemplar fill, or "image": the region's colour


@dataclass
class FollowOptions:
    """Containers and hidden parts: parts that stay with, or move with, the parts holding them."""

    container_share: float = 0.5  # a moved part must keep this share inside its reused container
    follow_container: bool = True  # a part left out may move with the reused part that holds it
    follow_agree: float = 0.95  # ... when this share of its pixels agrees there (no match of its own)
    follow_min_visible: int = 50  # ... and it shows at least this many pixels
    follow_any: bool = False  # ... or with any reused part that moved (opt-in: docs/alignment.md)
    group_tolerance: float = 0.04  # ... or with two reused parts held alike that moved alike (share of frame)
    keep_hidden: bool = True  # paths hidden in the exemplar move with the matched path covering them


@dataclass
class TraceOptions:
    """Tracing of the components no reused path stands for."""

    trace_tolerance: float = 0.5  # px at the working resolution
    claim_cover: float = 0.5  # a claimed component its reused paths cover less is traced as well
    leftover_share: float = 0.005  # ... and one they cover more of: each piece they leave, at least
    # this share of the working image (and residual_width wide), is traced (0: off; residual.py)


@dataclass
class LayerOptions:
    """Layer order from occlusion evidence (layers.py)."""

    # an overlap pixel counts for "this part on top" only where the image differs from the other
    # part's colour by more than this Delta E: where both parts have its colour, either order draws
    # it, and the part that owns the merged component would win every such pixel (0: count all)
    order_delta_e: float = 20.0


_GROUPS = ("keep", "match", "register", "accept", "follow", "trace", "layers", "components")


@dataclass
class AlignOptions:
    """All of alignment's options: the working frame's, then one group per phase."""

    size: int = 224  # working resolution (long side), as the released code
    backend: str = "auto"  # exemplar ID pass: auto (shader, else reference), shader, reference, polygon
    min_visible: int = 4  # exemplar paths with fewer visible pixels cannot be matched
    calibrate: bool = True  # fit the image's global colour shift before the colour tests
    keep: KeepOptions = field(default_factory=KeepOptions)
    match: MatchOptions = field(default_factory=MatchOptions)
    register: RegisterOptions = field(default_factory=RegisterOptions)
    accept: AcceptOptions = field(default_factory=AcceptOptions)
    follow: FollowOptions = field(default_factory=FollowOptions)
    trace: TraceOptions = field(default_factory=TraceOptions)
    layers: LayerOptions = field(default_factory=LayerOptions)
    components: ComponentOptions = field(default_factory=ComponentOptions)

    @classmethod
    def flat_names(cls) -> dict[str, str | None]:
        """Every settable flat name -> its group (None: a field of AlignOptions itself, a group
        included, so ``components=ComponentOptions(...)`` replaces the whole group)."""
        out: dict[str, str | None] = {f.name: None for f in dataclasses.fields(cls)}
        defaults = cls()
        for g in _GROUPS:
            for f in dataclasses.fields(getattr(defaults, g)):
                if f.name in out:  # a name in two places could not be set by its flat name
                    raise AssertionError(f"alignment option {f.name!r} is not unique")
                out[f.name] = g
        return out

    def with_flat(self, **values: Any) -> AlignOptions:
        """A copy with fields set by flat name (``min_fit=0.5``); an unknown name is an InputError."""
        names = self.flat_names()
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise InputError(f"unknown alignment option {unknown[0]!r}" if len(unknown) == 1
                             else f"unknown alignment options {unknown}")
        out = copy.deepcopy(self)
        for k, v in values.items():
            g = names[k]
            setattr(out if g is None else getattr(out, g), k, v)
        return out

    @classmethod
    def from_flat(cls, **values: Any) -> AlignOptions:
        """The defaults with fields set by flat name (see :meth:`with_flat`)."""
        return cls().with_flat(**values)

    def flat(self, name: str) -> Any:
        """The value of a field by its flat name."""
        g = self.flat_names().get(name, "")
        if g == "":
            raise InputError(f"unknown alignment option {name!r}")
        return getattr(self if g is None else getattr(self, g), name)

    def to_flat(self) -> dict[str, Any]:
        """Every field by its flat name, groups unfolded: ``AlignOptions.from_flat(**o.to_flat()) == o``
        (for reports and resume keys, which want plain values)."""
        return {k: self.flat(k) for k, g in self.flat_names().items()
                if not (g is None and k in _GROUPS)}

    def validate(self) -> None:
        """InputError for values no phase can work with (checked before any work)."""
        if self.register.registration not in ("similarity", "affine"):
            raise InputError("registration must be 'similarity' or 'affine', "
                             f"got {self.register.registration!r}")
        if self.accept.colors not in ("exemplar", "image"):
            raise InputError(f"colors must be 'exemplar' or 'image', got {self.accept.colors!r}")
        if not (isinstance(self.size, int) and 16 <= self.size <= 4096):
            raise InputError(f"working size must be an integer in 16..4096, got {self.size!r}")
        if self.match.temperature <= 0:
            raise InputError("temperature must be positive")
