"""Artifacts: round trip, and every kind of bad file fails with a clear ArtifactError."""

import io
import json
import re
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


# ------------------------------------------------------------------ policy content
def _policy_file(path):
    """A small policy with a quadratic mean over three inputs (so every array is used)."""
    from drake_phri.learning.policy import UCBPolicy, UCBSettings
    from drake_phri.learning.q_mean import QuadraticMean
    from drake_phri.learning.q_model import QModel

    rng = np.random.default_rng(0)
    Z = rng.normal(size=(30, 10))
    mean = QuadraticMean([3, 5, 9], [0.0, 0.1, 0.0], [0.3, 0.3, 0.1], 0.5,
                         np.diag([1.0, 0.2, 0.5]))
    model = QModel.restore(Z, rng.normal(size=30), np.full(10, 2.0), 1.0, 0.05,
                           np.full(10, 0.5), 0.1, mean)
    UCBPolicy(model, UCBSettings()).save(path, {"seed": 3, "cost_weights": [1.0, 0.2, 0.0]})
    return path


def _array(name, edit):
    def apply(arrays, meta):
        arrays[name] = edit(arrays[name].copy())
    return apply


def _setting(key, value):
    def apply(arrays, meta):
        *sections, name = key.split(".")
        d = meta["settings"]
        for section in sections:
            d = d[section]
        d[name] = value
    return apply


def _nan_first(a):
    a.flat[0] = np.nan
    return a


POLICY_EDITS = [
    # (what, edit, the message after "<file>: ")
    ("NaN input_scale", _array("input_scale", _nan_first),
     r"array 'input_scale' must be finite, entry \[0\] is nan"),
    ("zero input_scale", _array("input_scale", lambda a: a * 0.0),
     r"array 'input_scale' must be in \[1e-09, 1e\+06\] \(> 0\), entry \[0\] is 0.0"),
    ("input_scale of 9", _array("input_scale", lambda a: a[:9]),
     r"array 'input_scale' must have shape \(10,\), got \[9\]"),
    ("NaN Z", _array("Z", _nan_first), r"array 'Z' must be finite, entry \[0, 0\] is nan"),
    ("bool Z", _array("Z", lambda a: a > 0), r"array 'Z' must hold floats, got dtype bool"),
    ("huge y", _array("y", lambda a: a * 1e300), r"array 'y' must be within \+-1e\+06"),
    ("y of another N", _array("y", lambda a: a[:-1]),
     r"array 'y' must have shape \(N,\) with N = 30, got \[29\]"),
    ("inf lengthscales", _array("lengthscales", lambda a: a * np.inf),
     r"array 'lengthscales' must be finite"),
    ("negative noise_std", _array("noise_std", lambda a: -a),
     r"array 'noise_std' must be in \[1e-09"),
    ("NaN mean_mu", _array("mean_mu", _nan_first), r"array 'mean_mu' must be finite"),
    ("huge mean_sd", _array("mean_sd", lambda a: a * 1e300), r"array 'mean_sd' must be in"),
    ("repeated mean_cols", _array("mean_cols", lambda a: a * 0 + 3),
     r"array 'mean_cols' must be increasing input columns in \[0, 10\), got \[3, 3, 3\]"),
    ("float mean_cols", _array("mean_cols", lambda a: a.astype(float)),
     r"array 'mean_cols' must hold integers, got dtype float64"),
    ("asymmetric mean_H", _array("mean_H", lambda a: a + np.triu(np.ones_like(a), 1)),
     r"array 'mean_H' must be symmetric"),
    ("indefinite mean_H", _array("mean_H", lambda a: -a),
     r"array 'mean_H' must be positive semi-definite, has eigenvalue -1"),
    ("mean_H of another k", _array("mean_H", lambda a: a[:2, :2]),
     r"array 'mean_H' must have shape \(k, k\) with N = 30, k = 3, got \[2, 2\]"),
    ("an extra array", lambda arrays, meta: arrays.update(extra=np.zeros(2)),
     r"array 'extra' is not part of a policy"),
    ("xi of length 2", _setting("xi", [0.1, 0.1]),
     r"setting 'xi' must be a list of 3 numbers, got \[0.1, 0.1\]"),
    ("negative xi", _setting("xi", [0.1, -0.1, 0.2]),
     r"setting 'xi' must be in \(0, 1\], got \[0.1, -0.1, 0.2\]"),
    ("xi as text", _setting("xi", "fast"), r"setting 'xi' must be a list of 3 numbers"),
    ("zero control_period", _setting("control_period", 0.0),
     r"setting 'control_period' must be in \(0, 10\], got 0.0"),
    ("missing control_period", lambda arrays, meta: meta["settings"].pop("control_period"),
     r"setting 'control_period' is missing"),
    ("pivot as a number", _setting("search.pivot", 1),
     r"setting 'search.pivot' must be true or false, got 1"),
    ("delta true", _setting("delta", True), r"setting 'delta' must hold finite numbers"),
    ("fractional max_iter", _setting("search.rprop.max_iter", 1.5),
     r"setting 'search.rprop.max_iter' must be an integer, got 1.5"),
    ("eta_minus 0", _setting("search.rprop.eta_minus", 0.0),
     r"setting 'search.rprop.eta_minus' must be in \(0, 1\), got 0.0"),
    ("step_min above step_max", _setting("search.rprop.step_min", 100.0),
     r"setting 'search.rprop.step_min' must be <= step_max"),
    ("huge n_grid_starts", _setting("search.n_grid_starts", 10**9),
     r"setting 'search.n_grid_starts' must be in \[0, 1000\]"),
    ("unknown setting", _setting("foo", 1), r"setting 'foo' is not a setting of UCBSettings"),
    ("missing setting", lambda arrays, meta: meta["settings"].pop("prune"),
     r"setting 'prune' is missing"),
    ("negative cost weight", lambda arrays, meta: meta.update(cost_weights=[1.0, -1.0, 0.0]),
     r"meta 'cost_weights' must be 3 numbers in \[0, 1e\+06\]"),
]


@pytest.mark.parametrize("what,edit,message", POLICY_EDITS, ids=[e[0] for e in POLICY_EDITS])
def test_every_policy_field_is_checked_at_load(tmp_path, what, edit, message):
    """An edit with the checksums recomputed (the checksum cannot catch it): one
    ArtifactError naming the file and the field, whichever loader reads the file."""
    from drake_phri.learning.policy import UCBPolicy

    good = _policy_file(tmp_path / "good.npz")
    UCBPolicy.load(good)  # the base is a good file: each case fails for its one edit
    arrays, meta = artifacts.load_npz(good, "policy")
    edit(arrays, meta)
    bad = tmp_path / "bad.npz"
    artifacts.save_npz(bad, "policy", arrays, meta)
    for load in (lambda: artifacts.load_npz(bad, "policy"), lambda: UCBPolicy.load(bad)):
        with pytest.raises(ArtifactError) as err:
            load()
        text = str(err.value)
        assert text.startswith(f"{bad}: ") and "\n" not in text, text
        assert re.match(message, text[len(f"{bad}: "):]), text


def test_every_setting_range_names_a_real_setting():
    """POLICY_SETTING_RANGES cannot drift from UCBSettings unnoticed."""
    from dataclasses import asdict

    from drake_phri.learning.ucb_settings import POLICY_SETTING_RANGES, UCBSettings

    def keys(d, prefix=""):
        for k, v in d.items():
            yield from keys(v, f"{prefix}{k}.") if isinstance(v, dict) else [prefix + k]

    assert set(POLICY_SETTING_RANGES) <= set(keys(asdict(UCBSettings())))


def test_an_array_of_a_non_numeric_dtype_is_refused_at_load(tmp_path, monkeypatch):
    """A file written by something else with a complex or text array (checksums right)."""
    monkeypatch.setattr(artifacts, "_ALLOWED_KINDS", "biufcU")
    artifacts.save_npz(tmp_path / "c.npz", "thing", {"w": np.ones(3) * 1j})
    artifacts.save_npz(tmp_path / "u.npz", "thing", {"w": np.array(["1.0"])})
    monkeypatch.undo()
    with pytest.raises(ArtifactError, match=r"c.npz: array 'w' has non-numeric dtype complex"):
        artifacts.load_npz(tmp_path / "c.npz", "thing")
    with pytest.raises(ArtifactError, match=r"u.npz: array 'w' has non-numeric dtype <U3"):
        artifacts.load_npz(tmp_path / "u.npz", "thing")


def _npy_declaring(raw: bytes, shape: tuple) -> bytes:
    """The .npy member `raw` with its header rewritten to declare `shape` (data kept)."""
    f = io.BytesIO(raw)
    version = np.lib.format.read_magic(f)
    _, fortran, dtype = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                         else np.lib.format.read_array_header_2_0)(f)
    data = raw[f.tell():]
    out = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        out, {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": fortran,
              "shape": shape})
    return out.getvalue() + data


BAD_POLICY_FILES = {
    "NaN input_scale": (_array("input_scale", _nan_first), "array 'input_scale' must be finite"),
    "xi of length 2": (_setting("xi", [0.1, 0.1]), "setting 'xi' must be a list of 3 numbers"),
    "negative xi": (_setting("xi", [0.1, 0.1, -0.2]), "setting 'xi' must be in (0, 1]"),
    "a member declaring 2^43": (None, "array 'Z' declares shape [8796093022208]"),
}


def _bad_policy(tmp_path, what):
    good = _policy_file(tmp_path / "good.npz")
    bad = tmp_path / "bad.npz"
    edit = BAD_POLICY_FILES[what][0]
    if edit is None:
        with zipfile.ZipFile(good) as z:
            members = {n: z.read(n) for n in z.namelist()}
        members["Z.npy"] = _npy_declaring(members["Z.npy"], (2**43,))
        with zipfile.ZipFile(bad, "w") as z:
            for n, b in members.items():
                z.writestr(n, b)
        return bad
    arrays, meta = artifacts.load_npz(good, "policy")
    edit(arrays, meta)
    artifacts.save_npz(bad, "policy", arrays, meta)
    return bad


@pytest.mark.parametrize("what", sorted(BAD_POLICY_FILES))
@pytest.mark.parametrize("command", ["run-hardware", "evaluate"])
def test_a_bad_policy_file_exits_2_with_one_line_before_any_lcm_traffic(
    tmp_path, capsys, monkeypatch, command, what
):
    """Through the CLI entry point: exit 2, one line naming the file and the field, and for
    run-hardware no LCM bus opened (the issue: xi of length 2 crashed at the first decision
    after commands were sent; a 2^43 member was a MemoryError)."""
    from drake_phri import cli
    from drake_phri.hardware import runner

    def no_bus(*args):
        raise AssertionError("an LCM bus was opened for a bad policy file")

    monkeypatch.setattr(runner, "DrakeLcm", no_bus)
    bad = _bad_policy(tmp_path, what)
    if command == "run-hardware":
        argv = [command, "--policy", str(bad), "--scenario", "hardware_pr2", "--duration", "1",
                "--log", str(tmp_path / "hw.npz")]
    else:
        argv = [command, "--policy", str(bad), "--trials", "1", "--no-progress"]
    capsys.readouterr()
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"drake-phri {command}: {bad}: "), lines[0]
    assert BAD_POLICY_FILES[what][1] in lines[0], lines[0]
    assert not (tmp_path / "hw.npz").exists()
