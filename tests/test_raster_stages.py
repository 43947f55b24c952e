"""Every shader stage against its numpy twin, driven by the stage table (``svgshade.raster.stages``).

Why table-driven: a stage added to ``shaders/`` without a twin, without a check here, or with
bindings that disagree with the table fails by name instead of going unnoticed. Each check feeds
the shader the twin's output of the previous stage, so a mismatch points at one shader.
Tolerances as in test_raster_shader_forward.py / test_raster_shader_backward.py.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from _stages import stage_case

from svgshade.errors import RenderError
from svgshade.raster import contract, gl, gl_core, stroke_expand
from svgshade.raster.fine import tile_map
from svgshade.raster.stages import STAGES

try:
    gl.context()
    HAVE_GL = True
except RenderError:  # no EGL / OpenGL 4.3 here
    HAVE_GL = False


@pytest.fixture(scope="module", params=["ramp", "exact"])
def case(request) -> dict:
    """``_stages.stage_case``: strokes as the stages' distance-ramp items and as outlines."""
    return stage_case(request.param)


def _bin_args(c):
    d, t = c["d"], c["t"]
    return (t["lines"], t["line_seg"], d["seg_item"], d["items"], d["item_width"], c["w"], c["h"])


def _fine_args(c):
    d, t = c["d"], c["t"]
    return (c["b"], t["lines"], t["line_flags"], d["items"], d["item_color"], d["item_width"], d["paints"],
            c["w"], c["h"])


def _gl_binned(glr, c):
    d, t = c["d"], c["t"]
    return glr.binning(t["lines"], t["line_seg"], t["line_flags"], d["seg_item"], d["items"], d["item_width"],
                       c["w"], c["h"])


def _rel(a, b) -> float:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.linalg.norm(a - b) / (np.linalg.norm(b) + 1e-6))


def check_tessellate_count(glr, c, twin):
    d = c["d"]
    got = glr.tessellate(d["cubics"], d["seg_flags"], c["w"], c["h"])
    np.testing.assert_array_equal(got["seg_count"], twin(d["cubics"], d["seg_flags"]))


def check_tessellate_emit(glr, c, twin):
    d = c["d"]
    got = glr.tessellate(d["cubics"], d["seg_flags"], c["w"], c["h"])
    ref = twin(d["cubics"], d["seg_flags"], got["seg_count"], got["line_offset"])
    for k in ("line_seg", "line_flags"):
        np.testing.assert_array_equal(got[k], ref[k], err_msg=k)
    np.testing.assert_allclose(got["line_t"], ref["line_t"], atol=1e-6)
    assert np.all(np.abs(got["lines"] - ref["lines"]) <= 1e-5 * np.maximum(1.0, np.abs(ref["lines"])))
    if c["mode"] == "ramp":
        assert (ref["line_flags"] & contract.LINE_END_CAP).any()  # caps were exercised
    else:
        assert (d["seg_flags"] & contract.SEG_STRAIGHT).any()  # expanded outlines were exercised


def check_binning_count(glr, c, twin):
    got, ref = _gl_binned(glr, c), twin(*_bin_args(c))
    np.testing.assert_array_equal(got["item_bbox"], ref["item_bbox"])
    np.testing.assert_array_equal(got["item_tile_offset"], ref["item_tile_offset"])
    np.testing.assert_array_equal(np.diff(got["tile_start"]), ref["tile_count"])


def check_binning_fill(glr, c, twin):
    got, ref = _gl_binned(glr, c), twin(*_bin_args(c))
    np.testing.assert_array_equal(got["tile_start"], ref["tile_start"])
    st = ref["tile_start"]
    for a, b in zip(st[:-1], st[1:], strict=True):  # the sets; their order is backdrop.comp's job
        np.testing.assert_array_equal(np.sort(got["tile_refs"][a:b]), ref["tile_refs"][a:b])


def check_backdrop(glr, c, twin):
    got, ref = _gl_binned(glr, c), twin(*_bin_args(c))
    np.testing.assert_array_equal(got["tile_refs"], ref["tile_refs"])  # sorted per tile
    np.testing.assert_allclose(got["tile_backdrop"], ref["tile_backdrop"], atol=1e-5)
    assert np.abs(ref["tile_backdrop"]).max() > 0.5  # backdrops were exercised


def check_fine(glr, c, twin):
    got, ref = glr.fine(*_fine_args(c)), twin(*_fine_args(c))
    assert ref[..., 3].max() > 0.5 and (c["d"]["items"][:, 1] >= 0).any()  # a paint was drawn
    items = c["d"]["items"]
    aliased = (items[:, 0] != contract.KIND_STROKE) & (items[:, 2] & contract.ITEM_ALIASED != 0)
    assert aliased.sum() == (2 if c["mode"] == "exact" else 1)  # the fill; the outline of a stroke
    np.testing.assert_allclose(got, ref, atol=1e-4)


def check_backward_prep(glr, c, twin):
    fresh = ({k: v.copy() for k, v in c["b"].items()}, *_fine_args(c)[1:])  # not the chained frame:
    glr.backward(*fresh, c["g"])  # uploaded inputs, into the rasterizer's own pool
    n_lines = c["t"]["lines"].shape[0]
    info = gl.read(glr.pool.buffers["bw_line_info"], np.int32, 2 * n_lines).reshape(n_lines, 2)
    ref = twin(tile_map(c["b"]), c["d"]["items"], n_lines)
    np.testing.assert_array_equal(info[:, 0], ref["line_item"])
    np.testing.assert_array_equal(info[:, 1], ref["line_cmax"])
    assert (ref["line_item"] >= 0).sum() > n_lines // 2


def _check_grads(glr, c, monkeypatch, atomics: str):
    from svgshade.raster.backward import backward

    monkeypatch.setenv("SVGSHADE_FLOAT_ATOMICS", atomics)
    got, ref = glr.backward(*_fine_args(c), c["g"]), backward(*_fine_args(c), c["g"])
    for k in ("grad_lines", "grad_color", "grad_width"):
        if k == "grad_width" and c["mode"] == "exact":  # no stroke items: widths reach autograd
            assert not np.any(got[k]) and not np.any(ref[k])  # through the expanded outlines
            continue
        assert np.linalg.norm(ref[k]) > 1e-2, k
        assert _rel(got[k], ref[k]) < 1e-3, (k, _rel(got[k], ref[k]))


def check_backward(glr, c, twin, monkeypatch):
    _check_grads(glr, c, monkeypatch, "1")  # float atomics where offered, else the slots


def check_reduce(glr, c, twin, monkeypatch):
    _check_grads(glr, c, monkeypatch, "0")  # the slot fallback: reduce.comp sums every slot


def check_stroke_expand(glr, c, twin):
    from test_raster_stroke_twin import CASES, check_stage, stage_inputs  # the stroke cases

    assert twin is stroke_expand.stroke_expand
    assert check_stage(glr, stage_inputs(CASES["two-strokes-and-a-fill"] + CASES["dashes-dots"])) > 0


CHECKS = {name[len("check_"):]: f for name, f in globals().items() if name.startswith("check_")}


@pytest.mark.parametrize("st", STAGES, ids=[s.name for s in STAGES])
def test_stage_has_twin_named_after_shader(st):
    assert (gl_core.shader_dir() / f"{st.name}.comp").is_file()
    assert st.twin.__name__ == st.name, f"{st.name}.comp's twin is {st.twin.__name__}"
    assert st.name in CHECKS, f"no shader-vs-twin check for {st.name}.comp"


def test_every_shader_is_in_the_table():
    shaders = {p.stem for p in gl_core.shader_dir().glob("*.comp")}
    assert shaders == {s.name for s in STAGES}


_LAYOUT = re.compile(r"layout\(std430,\s*binding\s*=\s*(\w+)\)[^{]*\{\s*\w+\s+(\w+)\[\];")


@pytest.mark.parametrize("st", STAGES, ids=[s.name for s in STAGES])
def test_stage_bindings_match_shader(st):
    """The table's binding list is what the shader declares (paints through PAINTS_BINDING)."""
    src = (gl_core.shader_dir() / f"{st.name}.comp").read_text(encoding="utf-8")
    found = _LAYOUT.findall(src)
    assert found
    for k, name in found:
        assert name in st.bindings[int(k)].split("|"), (st.name, k, name, st.bindings[int(k)])
    m = re.search(r"#define PAINTS_BINDING (\d+)", src)
    if m or "PAINTS_BINDING" in src and st.name == "backward":
        k = int(m.group(1)) if m else 5  # backward.comp gets it from gl_backward: 5
        assert st.bindings[k] == "paints"
    assert len(st.bindings) == 1 + max([int(k) for k, _ in found] + ([k] if m else []))


def test_contract_numbers_are_written_once():
    """No shader #defines a contract name: the loader's block is the only source."""
    for p in [*gl_core.shader_dir().glob("*.comp"), gl_core.shader_dir() / "common.glsl"]:
        for name in contract.GLSL_NAMES:
            assert not re.search(rf"#\s*define\s+{name}\b", p.read_text(encoding="utf-8")), (p.name, name)
    full, _ = gl_core._assemble("void main() {}\n", "x.comp", {"FOO": 1})
    lines = full.splitlines()
    block = contract.glsl_defines()
    start = lines.index(block[0])
    assert lines[start:start + len(block)] == block and lines[start + len(block)] == "#define FOO 1"
    assert "#define TILE 16" in block and "#define KIND_STROKE 2" in block


@pytest.mark.skipif(not HAVE_GL, reason="no OpenGL 4.3 context over EGL")
@pytest.mark.parametrize("st", STAGES, ids=[s.name for s in STAGES])
def test_shader_matches_twin(glr, case, st, monkeypatch):
    check = CHECKS[st.name]
    if "monkeypatch" in check.__code__.co_varnames[: check.__code__.co_argcount]:
        check(glr, case, st.twin, monkeypatch)
    else:
        check(glr, case, st.twin)


def test_raster_modules_import_no_cycle():
    """The rooms stack: contract → gl_core → gl_frame → gl_backward → gl (no module imports one
    that imports it back; today's gl.py / gl_backward.py pair did)."""
    import ast
    from pathlib import Path

    root = Path(gl_core.__file__).parent
    graph: dict[str, set[str]] = {}
    for p in root.glob("*.py"):
        deps = set()
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                mod = node.module or ""
                if node.level == 1:
                    deps.add(mod.split(".")[0]) if mod else deps.update(a.name for a in node.names)
                elif mod.startswith("svgshade.raster"):
                    rest = mod[len("svgshade.raster"):].lstrip(".")
                    deps.add(rest.split(".")[0]) if rest else deps.update(a.name for a in node.names)
        graph[p.stem] = {d for d in deps if (root / f"{d}.py").is_file() and d != p.stem}
    assert graph["gl_backward"] >= {"gl_core", "gl_frame"} and "gl" not in graph["gl_backward"]
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for d in graph.get(m, ()):
            assert state.get(d) != 1, f"import cycle: {' -> '.join([*path, m, d])}"
            if d not in state:
                visit(d, [*path, m])
        state[m] = 2

    for m in graph:
        if m not in state:
            visit(m, [])
