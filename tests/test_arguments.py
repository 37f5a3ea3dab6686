"""Messages that carry the argument they concern (simulate.arguments)."""

from __future__ import annotations

import pickle

import pytest

from simulate.arguments import MARK, ArgumentText, prefixed, spelled, text_of


def test_the_library_spelling_is_the_str_and_a_flag_map_respells_only_the_argument():
    t = ArgumentText(f"the given {MARK} Hz disagrees", "fs", "50")
    assert t == "the given fs=50 Hz disagrees"
    assert t.spelled({"fs": "--fs"}) == "the given --fs 50 Hz disagrees"
    assert t.spelled({"rpm": "--rpm"}) == str(t)  # an unmapped argument keeps its name
    assert ArgumentText(f"no {MARK} given", "fs").spelled({"fs": "--fs"}) == "no --fs given"


def test_a_template_that_does_not_name_its_argument_is_refused():
    with pytest.raises(ValueError, match="does not name its argument"):
        ArgumentText("no fs given", "fs")


def test_prefixes_and_line_folding_keep_the_argument():
    t = prefixed("row 3: ", ArgumentText(f"no  {MARK}\n given", "fs")).one_line()
    assert isinstance(t, ArgumentText) and t.argument == "fs"
    assert spelled(t, {"fs": "--fs"}) == "row 3: no --fs given"
    assert prefixed("row 3: ", ValueError("plain")) == "row 3: plain"


def test_the_argument_survives_pickling_to_a_worker_and_back():
    from features.readers import RecordingError

    t = ArgumentText(f"no {MARK} given", "fs")
    back = pickle.loads(pickle.dumps(t))
    assert type(back) is ArgumentText and back.argument == "fs" and back == t
    err = pickle.loads(pickle.dumps(RecordingError("x.csv", t)))
    assert isinstance(err, RecordingError) and err.argument == "fs" and err.path == "x.csv"
    assert spelled(err, {"fs": "--fs"}) == "x.csv: no --fs given"


def test_an_exception_without_an_argument_is_its_str():
    assert text_of(ValueError("a", "b")) == "('a', 'b')"
    assert spelled(KeyError("k"), {"k": "--k"}) == "'k'"
