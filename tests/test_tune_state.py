"""Tune's state files kept whole for --resume: a cut one is put back from the last whole set (zoo/sweep/tune_state.py);
the kill-and-resume test in test_faults.py cuts a real sweep's."""
import json
import pickle

import pytest

from registry import ConfigError
from zoo.sweep.tune_state import COPY, keep, mend, whole


def _folder(tmp_path, trials=3):
    (tmp_path / "experiment_state-2026-12-23_01-00-00.json").write_text(json.dumps({"trial_data": list(range(trials))}))
    (tmp_path / "basic-variant-state-2026-12-23_01-00-00.json").write_bytes(pickle.dumps({"n": trials}))  # as Tune does
    (tmp_path / "searcher-state-2026-12-23_01-00-00.pkl").write_bytes(pickle.dumps({"n": trials}))
    return tmp_path


def _cut(path):
    path.write_bytes(path.read_bytes()[:-3])


@pytest.mark.parametrize("data", [b'{"a": [1, 2', b"", pickle.dumps([1, 2])[:-1]], ids=["json", "empty", "pickle"])
def test_a_cut_file_is_not_whole(data):
    assert not whole(data)


def test_whole_files_are_whole():
    assert whole(b'{"a": 1}') and whole(pickle.dumps({"a": [1]}))


@pytest.mark.parametrize("victim", ["experiment_state", "basic-variant-state", "searcher-state"])
def test_a_cut_state_file_is_put_back_from_the_last_whole_set(tmp_path, victim, capsys):
    folder = _folder(tmp_path)
    assert keep(folder)
    _folder(tmp_path, trials=4)  # Tune saved again since
    path = next(folder.glob(f"{victim}-*"))
    _cut(path)
    assert not keep(folder), "a set with a cut file must not replace the whole copy"
    assert mend(folder)
    assert json.loads(next(folder.glob("experiment_state-*")).read_text()) == {"trial_data": [0, 1, 2]}
    assert pickle.loads(next(folder.glob("searcher-state-*")).read_bytes()) == {"n": 3}
    assert "resuming from its last whole copy" in capsys.readouterr().out


def test_a_later_session_s_files_go_when_the_set_is_put_back(tmp_path):
    folder = _folder(tmp_path)
    keep(folder)
    later = folder / "experiment_state-2026-12-23_02-00-00.json"
    later.write_text('{"trial_data": [0, 1')
    mend(folder)
    assert not later.exists() and len(list(folder.glob("experiment_state-*"))) == 1


def test_whole_state_is_left_alone(tmp_path):
    folder = _folder(tmp_path)
    keep(folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    assert not mend(folder)
    assert before == {p.name: p.read_bytes() for p in folder.iterdir()}


def test_a_cut_state_with_no_copy_is_one_line(tmp_path):
    folder = _folder(tmp_path)
    _cut(next(folder.glob("experiment_state-*")))
    with pytest.raises(ConfigError, match=r"was cut .* no whole copy was kept; run the sweep again without --resume"):
        mend(folder)
    assert not (folder / COPY).exists()
