"""tools/unseen_pairs.py's pairing rules: pairs by the sets' names only, base first."""

from __future__ import annotations

import importlib.util
from pathlib import Path

SPEC = importlib.util.spec_from_file_location("unseen_pairs", Path(__file__).resolve().parents[1] / "tools"
                                              / "unseen_pairs.py")
up = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(up)  # type: ignore[union-attr]


def test_codepoint_pairs_take_zwj_sequences_and_skin_tones_to_their_base() -> None:
    stems = ["1f468", "1f468-200d-1f373", "1f468-1f3fd", "1f468-1f3fd-200d-1f373", "1f3c3",
             "1f3c3-200d-2642-fe0f", "1f9d1-200d-1f692", "2764-fe0f-200d-1f525", "2764", "1F469",
             "1F469-200D-1F9B0"]
    got = up.codepoint_pairs(stems)
    assert ("1f468", "1f468-200d-1f373", "zwj") in got
    assert ("1f468", "1f468-1f3fd", "skin-tone") in got
    assert ("1f3c3", "1f3c3-200d-2642-fe0f", "zwj") in got
    assert ("2764", "2764-fe0f-200d-1f525", "zwj") in got  # fe0f dropped from the base
    assert ("1F469", "1F469-200D-1F9B0", "zwj") in got  # OpenMoji's upper case kept
    assert not any(t == "1f468-1f3fd-200d-1f373" for _, t, _ in got)  # a toned profession
    assert not any(t == "1f9d1-200d-1f692" for _, t, _ in got)  # no base file
    assert all(e != t for e, t, _ in got)


def test_name_pairs_take_whole_words_and_tones() -> None:
    names = ["man", "man-cook", "dog", "service-dog", "hot-dog", "person-running",
             "person-running-medium", "mango", "man-cook-dark"]
    got = up.name_pairs(names)
    assert ("man", "man-cook", "name-variant") in got
    assert ("dog", "service-dog", "name-variant") in got
    assert ("person-running", "person-running-medium", "skin-tone") in got
    assert ("man-cook", "man-cook-dark", "skin-tone") in got
    assert not any(t == "mango" for _, t, _ in got)  # "man" is not a word of "mango"
    assert not any(t == "man-cook-dark" and e == "man" for e, t, _ in got)  # tones go to the toneless name


def test_take_caps_skin_tones_and_an_offset_gives_the_next_pairs() -> None:
    items = [(f"e{i}", f"t{i}", "skin-tone" if i % 2 else "zwj") for i in range(12)]
    first = up.take(iter(items), 4, tones=1)
    assert [x[0] for x in first] == ["e0", "e1", "e2", "e4"]  # e3: the one tone allowed was taken
    stream = iter(items)
    skipped = up.take(stream, 4, tones=1)  # --offset 4: the default set's pairs, left out
    second = up.take(stream, 4, tones=1)
    assert skipped == first and not set(second) & set(first)
    assert [x[0] for x in second] == ["e5", "e6", "e8", "e10"]  # its own quota of tones
    assert up.take(iter(items[:2]), 5, tones=0) == [items[0]]  # a short stream ends the take
