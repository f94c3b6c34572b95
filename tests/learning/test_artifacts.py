"""Artifacts: round trip, and every kind of bad file fails with a clear ArtifactError."""

import io
import json
import zipfile

import numpy as np
import pytest

from drake_phri.learning import artifacts
from drake_phri.learning.artifacts import ArtifactError
from drake_phri.learning.data import Transitions


def _write(tmp_path):
    path = tmp_path / "a.npz"
    arrays = {"w": np.arange(6.0).reshape(2, 3), "n": np.array([1, 2, 3])}
    artifacts.save_npz(path, "thing", arrays, {"note": "hi"})
    return path, arrays


def test_round_trip(tmp_path):
    path, arrays = _write(tmp_path)
    got, meta = artifacts.load_npz(path, "thing")
    assert meta == {"note": "hi"}
    for k, v in arrays.items():
        np.testing.assert_array_equal(got[k], v)
        assert got[k].dtype == v.dtype
    assert [p.name for p in tmp_path.iterdir()] == ["a.npz"]  # no temporary left over


def test_wrong_kind_and_missing_file(tmp_path):
    path, _ = _write(tmp_path)
    with pytest.raises(ArtifactError, match="kind is 'thing', expected 'policy'"):
        artifacts.load_npz(path, "policy")
    with pytest.raises(ArtifactError, match="not found"):
        artifacts.load_npz(tmp_path / "nope.npz", "thing")


def test_truncated_file(tmp_path):
    path, _ = _write(tmp_path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ArtifactError, match="corrupted"):
        artifacts.load_npz(path, "thing")


def test_flipped_byte_in_array_data(tmp_path):
    path, _ = _write(tmp_path)
    # Rewrite array 'w' with one changed value, keeping the header: the checksum must catch it.
    with zipfile.ZipFile(path) as z:
        members = {n: z.read(n) for n in z.namelist()}
    buf = io.BytesIO()
    np.save(buf, np.array([[0.0, 1, 2], [3, 4, 99]]))
    members["w.npy"] = buf.getvalue()
    with zipfile.ZipFile(path, "w") as z:
        for n, b in members.items():
            z.writestr(n, b)
    with pytest.raises(ArtifactError, match="'w' fails its checksum"):
        artifacts.load_npz(path, "thing")


def test_edited_header(tmp_path):
    path, _ = _write(tmp_path)
    with np.load(path) as z:
        entries = {n: z[n] for n in z.files}
    header = json.loads(entries["__header__"].tobytes())
    header["meta"]["note"] = "edited"
    entries["__header__"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(path, **entries)
    with pytest.raises(ArtifactError, match="header fails its checksum"):
        artifacts.load_npz(path, "thing")


def test_foreign_npz_and_pickled_object(tmp_path):
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, x=np.zeros(3))
    with pytest.raises(ArtifactError, match="not a drake_phri artifact"):
        artifacts.load_npz(foreign, "thing")
    evil = tmp_path / "evil.npz"
    np.savez(evil, __header__=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ArtifactError, match="corrupted"):  # allow_pickle=False refuses
        artifacts.load_npz(evil, "thing")
    notzip = tmp_path / "text.npz"
    notzip.write_text("hello")
    with pytest.raises(ArtifactError):
        artifacts.load_npz(notzip, "thing")


def test_a_member_declaring_more_data_than_it_holds_is_refused_before_allocating(tmp_path):
    """An .npy header edited to shape 2^43 (checksums recomputed would not help: the
    array is never read) is an ArtifactError naming the array, not a MemoryError."""
    path, _ = _write(tmp_path)
    with zipfile.ZipFile(path) as z:
        members = {n: z.read(n) for n in z.namelist()}
    raw = members["w.npy"]
    members["w.npy"] = raw.replace(b"(2, 3)", b"(8796093022208,)".ljust(6))
    assert members["w.npy"] != raw
    with zipfile.ZipFile(path, "w") as z:
        for n, b in members.items():
            z.writestr(n, b)
    with pytest.raises(ArtifactError, match=r"array 'w' declares shape \[8796093022208\]"):
        artifacts.load_npz(path, "thing")


def test_non_numeric_arrays_are_refused_on_save(tmp_path):
    with pytest.raises(ArtifactError, match="non-numeric"):
        artifacts.save_npz(tmp_path / "x.npz", "thing", {"s": np.array(["a"])})


def test_json_round_trip_and_edit(tmp_path):
    path = tmp_path / "m.json"
    artifacts.save_json(path, "metadata", {"a": [1, 2], "b": {"c": 0.5}})
    assert artifacts.load_json(path, "metadata") == {"a": [1, 2], "b": {"c": 0.5}}
    body = json.loads(path.read_text())
    body["data"]["a"] = [1, 3]
    path.write_text(json.dumps(body))
    with pytest.raises(ArtifactError, match="checksum"):
        artifacts.load_json(path, "metadata")
    path.write_text("{not json")
    with pytest.raises(ArtifactError, match="not valid JSON"):
        artifacts.load_json(path, "metadata")


def test_transitions_round_trip_and_validation(tmp_path):
    rng = np.random.default_rng(0)
    states = rng.normal(size=(6, 7))
    states[3, 2] = np.nan  # a dropout: removes the transitions into and out of row 3
    actions = rng.normal(size=(5, 3))
    tr = Transitions.from_trajectory(states, actions, episode=4)
    assert len(tr) == 3
    np.testing.assert_array_equal(tr.states, states[[0, 1, 4]])
    np.testing.assert_array_equal(tr.next_states, states[[1, 2, 5]])
    assert set(tr.episode) == {4}
    path = tmp_path / "t.npz"
    tr.save(path)
    back = Transitions.load(path)
    np.testing.assert_array_equal(back.inputs, tr.inputs)
    with pytest.raises(ValueError, match="'actions' must have shape"):
        Transitions(states[:2], actions[:3], states[:2])
    with pytest.raises(ValueError, match="'states' has non-finite values in row 3"):
        Transitions(states, rng.normal(size=(6, 3)), states)
