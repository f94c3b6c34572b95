"""Artifacts on disk: .npz arrays (allow_pickle=False) with a JSON header, and JSON files.

Every .npz written here holds the named numeric arrays plus one entry `__header__`: the
UTF-8 bytes of a JSON object
  {"format": "drake_phri-artifact", "version": 1, "kind": <kind>, "meta": {...},
   "arrays": {name: {"shape": [...], "dtype": "float64", "sha256": hex}}, "header_sha256": hex}
where header_sha256 is the SHA-256 of the canonical JSON of the other fields. Loading checks
the format tag, version, kind, the set of arrays, each array's shape, dtype and checksum,
and the header's checksum; a corrupted, truncated, edited or foreign file fails with an
ArtifactError that names the file and what was wrong. The content of a policy (and the
Q-model arrays of a Q-function) is checked as well, since a file edited with its checksums
recomputed passes the checksums: every array's shape, dtype, finiteness and range, and
every setting's type and range (q_arrays.check_q_model_content,
ucb_settings.check_policy_content), one line naming the field. Nothing
is unpickled, so loading never executes code. JSON files carry the same format/version/kind
and a checksum. Files are written atomically: a temporary file in the same folder, fsync,
os.replace.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from drake_phri.learning.q_arrays import check_q_model_content
from drake_phri.learning.ucb_settings import check_policy_content

FORMAT = "drake_phri-artifact"
VERSION = 3  # 3: physics mean of the forward model, quadratic mean and cost of Q
_HEADER = "__header__"
_ALLOWED_KINDS = "biuf"  # bool, int, uint, float numpy dtype kinds


class ArtifactError(ValueError):
    """An artifact file is missing, corrupted, edited, foreign or of the wrong kind."""


def _canonical(obj: Any) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _array_sha(a: np.ndarray) -> str:
    return _sha(a.tobytes(order="C"))


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Writes `data` to `path` atomically (tmp file in the same folder + os.replace)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def save_npz(
    path: str | Path, kind: str, arrays: Mapping[str, np.ndarray], meta: Mapping | None = None
) -> None:
    """Writes numeric arrays and JSON-able `meta` as a checked .npz artifact of `kind`."""
    import io

    entries: dict[str, np.ndarray] = {}
    manifest: dict[str, dict] = {}
    for name, value in arrays.items():
        if name == _HEADER or not name.isidentifier():
            raise ArtifactError(f"{path}: bad array name {name!r}")
        a = np.asarray(value)
        if not a.flags.c_contiguous:  # (np.ascontiguousarray would turn 0-d into 1-d)
            a = a.copy(order="C")
        if a.dtype.kind not in _ALLOWED_KINDS:
            raise ArtifactError(f"{path}: array {name!r} has non-numeric dtype {a.dtype}")
        entries[name] = a
        manifest[name] = {"shape": list(a.shape), "dtype": a.dtype.str, "sha256": _array_sha(a)}
    header = {
        "format": FORMAT,
        "version": VERSION,
        "kind": kind,
        "meta": dict(meta or {}),
        "arrays": manifest,
    }
    header["header_sha256"] = _sha(_canonical(header))
    entries[_HEADER] = np.frombuffer(_canonical(header), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **entries)
    atomic_write_bytes(path, buf.getvalue())


def load_npz(path: str | Path, kind: str) -> tuple[dict[str, np.ndarray], dict]:
    """Reads a .npz artifact of `kind`; returns (arrays, meta). Raises ArtifactError."""
    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"{path}: artifact file not found")
    try:
        _check_member_sizes(path)
        with np.load(path, allow_pickle=False) as z:
            names = list(z.files)
            if _HEADER not in names:
                raise ArtifactError(f"{path}: not a drake_phri artifact (no {_HEADER} entry)")
            raw = z[_HEADER]
            data = {n: z[n] for n in names if n != _HEADER}
    except ArtifactError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as err:
        why = f"{type(err).__name__}: {err}"
        raise ArtifactError(f"{path}: unreadable or corrupted .npz ({why})") from None
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise ArtifactError(f"{path}: malformed {_HEADER} entry")
    try:
        header = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ArtifactError(f"{path}: header is not valid JSON ({err})") from None
    _check_header(path, header, kind)
    manifest = header["arrays"]
    if not isinstance(manifest, dict) or set(manifest) != set(data):
        missing = sorted(set(manifest) - set(data)) if isinstance(manifest, dict) else []
        extra = sorted(set(data) - set(manifest)) if isinstance(manifest, dict) else []
        raise ArtifactError(
            f"{path}: array set differs from header (missing {missing}, extra {extra})"
        )
    for name, a in data.items():
        m = manifest[name]
        if not isinstance(m, dict):
            raise ArtifactError(f"{path}: header entry for array {name!r} is malformed")
        if list(a.shape) != m.get("shape") or a.dtype.str != m.get("dtype"):
            raise ArtifactError(
                f"{path}: array {name!r} has shape {list(a.shape)} dtype {a.dtype.str}, "
                f"header says {m.get('shape')} {m.get('dtype')}"
            )
        if _array_sha(a) != m.get("sha256"):
            raise ArtifactError(
                f"{path}: array {name!r} fails its checksum (file edited or corrupted)"
            )
        if a.dtype.kind not in _ALLOWED_KINDS:
            raise ArtifactError(f"{path}: array {name!r} has non-numeric dtype {a.dtype}")
    _check_content(path, kind, data, header["meta"])
    return data, header["meta"]


def _check_member_sizes(path: Path) -> None:
    """ArtifactError when an .npy member's header declares more data than the member holds
    (read before anything is allocated: a shape of 2^43 would otherwise be a MemoryError)."""
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            with zf.open(info) as f:
                try:
                    version = np.lib.format.read_magic(f)
                    read = {(1, 0): np.lib.format.read_array_header_1_0,
                            (2, 0): np.lib.format.read_array_header_2_0}.get(version)
                    if read is None:
                        raise ValueError(f"unsupported .npy version {version}")
                    shape, _, dtype = read(f, max_header_size=10_000)
                except (ValueError, TypeError, SyntaxError) as err:
                    raise ArtifactError(f"{path}: member {info.filename!r} is not an .npy "
                                        f"array ({err})") from None
                data_bytes = info.file_size - f.tell()
            name = info.filename.removesuffix(".npy")
            if dtype.hasobject:
                raise ArtifactError(f"{path}: unreadable or corrupted .npz (array {name!r} "
                                    "holds pickled objects, refused)")
            declared = int(np.prod(shape, dtype=object)) * dtype.itemsize
            if declared != data_bytes:
                raise ArtifactError(
                    f"{path}: array {name!r} declares shape "
                    f"{list(shape)} ({declared} bytes) but holds {data_bytes} bytes")


def _check_header(path: Path, header: Any, kind: str) -> None:
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ArtifactError(f"{path}: foreign file (format tag is not {FORMAT!r})")
    if header.get("version") != VERSION:
        raise ArtifactError(
            f"{path}: unsupported artifact version {header.get('version')!r} (expected {VERSION})"
        )
    if header.get("kind") != kind:
        raise ArtifactError(f"{path}: artifact kind is {header.get('kind')!r}, expected {kind!r}")
    body = {k: v for k, v in header.items() if k != "header_sha256"}
    try:
        ok = _sha(_canonical(body)) == header.get("header_sha256")
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ArtifactError(f"{path}: header fails its checksum (file edited or corrupted)")
    if not isinstance(header.get("meta"), dict):
        raise ArtifactError(f"{path}: header 'meta' is not an object")


# ------------------------------------------------------------------ content
def _check_q_function_content(arrays: Mapping[str, np.ndarray], meta: dict) -> None:
    check_q_model_content(arrays)


# kind -> its content check, a ValueError naming the field (load_npz prefixes the file)
_CONTENT_CHECKS = {"policy": check_policy_content, "q_function": _check_q_function_content}


def _check_content(path: Path, kind: str, arrays: Mapping[str, np.ndarray], meta: dict) -> None:
    """ArtifactError naming the file and the field unless the content of a file of `kind`
    passes its check (a policy's and a Q-function's: every array's shape, dtype,
    finiteness and range, every setting's type and range)."""
    if kind not in _CONTENT_CHECKS:
        return
    try:
        _CONTENT_CHECKS[kind](arrays, meta)
    except ValueError as err:
        raise ArtifactError(f"{path}: {err}") from None


def check_policy_scenario(path: str | Path, settings, max_velocity, control_period: float
                          ) -> None:
    """ArtifactError naming the file and the setting when a policy's settings (UCBSettings:
    what it was trained with) disagree with the scenario it is to run in: its control
    period another than the scenario's control_period (its Q values a period of another
    length), or its action bounds xi another than command_limits.max_velocity in any
    entry (above, it would choose actions that the SafetyFilter clamps at run time; below,
    its Q was learned for other bounds than the task's). Refused at load."""
    if not np.isclose(settings.control_period, control_period, rtol=1e-9, atol=0.0):
        raise ArtifactError(
            f"{path}: setting 'control_period' is {settings.control_period:g} s, the "
            f"scenario's control_period is {control_period:g} s (the policy decides at the "
            "period it was trained at)"
        )
    _check_xi(path, settings.xi, max_velocity)


def _check_xi(path: str | Path, xi, max_velocity, key: str = "command_limits.max_velocity"
              ) -> None:
    xi = np.asarray(xi, dtype=float).reshape(-1)
    limit = np.asarray(max_velocity, dtype=float).reshape(-1)
    names = ("x_dot", "z_dot", "theta_dot")
    for i, (value, bound) in enumerate(zip(xi, limit, strict=True)):
        if not np.isclose(value, bound, rtol=1e-9, atol=0.0):
            side = "above" if value > bound else "below"
            raise ArtifactError(
                f"{path}: setting 'xi' entry {i} ({names[i]}) is {value:g}, {side} the "
                f"scenario's {key} {bound:g} (xi {xi.tolist()} against {limit.tolist()})"
            )


def save_json(path: str | Path, kind: str, data: Mapping) -> None:
    """Writes a JSON artifact {format, version, kind, data, sha256} atomically."""
    body = {"format": FORMAT, "version": VERSION, "kind": kind, "data": dict(data)}
    body["sha256"] = _sha(_canonical(body))
    text = json.dumps(body, indent=2, sort_keys=True, allow_nan=False) + "\n"
    atomic_write_bytes(path, text.encode())


def load_json(path: str | Path, kind: str) -> dict:
    """Reads a JSON artifact of `kind` written by save_json; returns its data."""
    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"{path}: artifact file not found")
    try:
        body = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ArtifactError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(body, dict) or body.get("format") != FORMAT:
        raise ArtifactError(f"{path}: foreign file (format tag is not {FORMAT!r})")
    if body.get("version") != VERSION:
        raise ArtifactError(f"{path}: unsupported artifact version {body.get('version')!r}")
    if body.get("kind") != kind:
        raise ArtifactError(f"{path}: artifact kind is {body.get('kind')!r}, expected {kind!r}")
    rest = {k: v for k, v in body.items() if k != "sha256"}
    if _sha(_canonical(rest)) != body.get("sha256"):
        raise ArtifactError(f"{path}: fails its checksum (file edited or corrupted)")
    if not isinstance(body.get("data"), dict):
        raise ArtifactError(f"{path}: 'data' is not an object")
    return body["data"]


def require(arrays: Mapping[str, np.ndarray], name: str, path: str | Path, ndim: int | None = None):
    """Returns arrays[name], or raises ArtifactError naming the file and missing array."""
    if name not in arrays:
        raise ArtifactError(f"{path}: missing array {name!r}")
    a = arrays[name]
    if ndim is not None and a.ndim != ndim:
        raise ArtifactError(f"{path}: array {name!r} must be {ndim}-D, got shape {a.shape}")
    return a
