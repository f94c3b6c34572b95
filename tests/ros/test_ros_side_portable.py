"""drake_phri/hardware/ros/ stays portable: Python 3.8 (ROS Noetic), no Drake, nothing of
drake_phri outside it. No ROS master needed.

(a) vermin (and Python's own 3.8 grammar) over every module; (b) every import, found by
walking the AST, is of an allowed package; (c) every module imports in a fresh
interpreter where `pydrake` and `drake` raise ImportError. Each check is first shown to
catch a planted violation.
"""

from __future__ import annotations

import ast
import builtins
import glob
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
ROS_DIR = REPO / "drake_phri" / "hardware" / "ros"
ROS_PACKAGE = "drake_phri.hardware.ros"
MODULES = sorted(p for p in ROS_DIR.rglob("*.py") if "__pycache__" not in p.parts)
# Imported whenever drake_phri.hardware.ros is: they must import nothing.
PARENT_INITS = (
    REPO / "drake_phri" / "__init__.py",
    REPO / "drake_phri" / "hardware" / "__init__.py",
)

ALLOWED_THIRD_PARTY = frozenset(
    {
        "numpy",
        "yaml",
        "lcm",
        "rospy",
        "rosgraph",
        "rosbag",
        "genpy",
        "genmsg",
        "tf2_ros",
        "tf2_msgs",
        "geometry_msgs",
        "std_msgs",
        "sensor_msgs",
        # generated from msg_defs/ by pr2_msgs.py where the PR2's own is not installed
        "pr2_mechanism_msgs",
    }
)
ALLOWED_HINT = (
    "the standard library, " + ", ".join(sorted(ALLOWED_THIRD_PARTY)) + f", {ROS_PACKAGE}"
)


def _rel(path: Path) -> str:
    try:
        return str(path.relative_to(REPO))
    except ValueError:
        return str(path)


def _module_name(path: Path, root: Path = REPO) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def test_the_ros_side_has_modules():
    names = [_module_name(p) for p in MODULES]
    assert ROS_PACKAGE in names and f"{ROS_PACKAGE}.rosenv" in names, names


# --- (a) Python 3.8 ----------------------------------------------------------------------


def _postponed_annotations(tree: ast.Module) -> bool:
    """True where annotations are never evaluated: `from __future__ import annotations`
    and no typing.get_type_hints / __annotations__ use that would evaluate them."""
    future = any(
        isinstance(node, ast.ImportFrom)
        and node.module == "__future__"
        and any(alias.name == "annotations" for alias in node.names)
        for node in tree.body
    )
    evaluates = any(
        (isinstance(node, ast.Name) and node.id in ("get_type_hints", "__annotations__"))
        or (isinstance(node, ast.Attribute) and node.attr in ("get_type_hints", "__annotations__"))
        for node in ast.walk(tree)
    )
    return future and not evaluates


def vermin_violations(paths) -> list[str]:
    """`path:line: feature (needs Python X)` for everything vermin finds newer than 3.8.

    Annotations count where Python 3.8 evaluates them: --eval-annotations for a module
    without `from __future__ import annotations` (or one that evaluates its annotations),
    the default (annotations are strings) for the others.
    """
    groups: dict[bool, list[str]] = {True: [], False: []}
    for path in paths:
        tree = ast.parse(Path(path).read_text(), str(path))
        groups[not _postponed_annotations(tree)].append(str(path))
    found = []
    for evaluate, files in groups.items():
        if not files:
            continue
        args = [
            "--no-config-file",
            "--target=3.8-",
            "--violations",
            "--no-tips",
            "--pessimistic",  # a syntax error counts as incompatible
            "--format",
            "parsable",
            "--processes=1",
            "--eval-annotations" if evaluate else "--no-eval-annotations",
            *files,
        ]
        run = subprocess.run(
            [sys.executable, "-c", "import sys; from vermin.main import main; sys.exit(main())"]
            + args,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert "No module named" not in run.stderr, f"vermin is not installed: {run.stderr}"
        for line in run.stdout.splitlines():
            # file:line:column:py2:py3:feature; the verdict lines have no line number
            path, lineno, _, _, py3, feature = (line.split(":", 5) + [""] * 6)[:6]
            if lineno:
                found.append(f"{_rel(Path(path))}:{lineno}: {feature} (needs Python {py3})")
        if run.returncode != 0 and not found:
            found.append(f"vermin exited {run.returncode}: {run.stdout}{run.stderr}")
    return sorted(found)


_BUILTIN_TYPES = frozenset(
    name for name in dir(builtins) if isinstance(getattr(builtins, name), type)
)


def _annotation_nodes(tree: ast.Module) -> set[int]:
    ids: set[int] = set()
    for node in ast.walk(tree):
        roots = []
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            args = node.args
            every = args.posonlyargs + args.args + args.kwonlyargs + [args.vararg, args.kwarg]
            roots += [a.annotation for a in every if a is not None] + [node.returns]
        elif isinstance(node, ast.AnnAssign):
            roots.append(node.annotation)
        ids.update(id(sub) for root in roots if root is not None for sub in ast.walk(root))
    return ids


def grammar_violations(path: Path) -> list[str]:
    """Python 3.8's grammar (ast feature_version), and `X | Y` unions of types evaluated
    at run time (3.10+; vermin's detection of them cannot tell annotations apart)."""
    source = path.read_text()
    try:
        ast.parse(source, str(path), feature_version=(3, 8))
    except SyntaxError as err:
        return [f"{_rel(path)}:{err.lineno}: {err.msg}"]
    tree = ast.parse(source, str(path))
    skip = _annotation_nodes(tree) if _postponed_annotations(tree) else set()

    def is_type(node: ast.AST) -> bool:
        return (
            (isinstance(node, ast.Constant) and node.value is None)
            or (isinstance(node, ast.Name) and node.id in _BUILTIN_TYPES)
            or isinstance(node, ast.Subscript)
        )

    return [
        f"{_rel(path)}:{node.lineno}: `X | Y` union of types (needs Python 3.10)"
        for node in ast.walk(tree)
        if isinstance(node, ast.BinOp)
        and isinstance(node.op, ast.BitOr)
        and id(node) not in skip
        and (is_type(node.left) or is_type(node.right))
    ]


def test_the_ros_side_runs_on_python_3_8():
    found = vermin_violations(MODULES)
    found += [v for path in MODULES for v in grammar_violations(path)]
    assert not found, "newer than Python 3.8 (ROS Noetic):\n" + "\n".join(found)


def _python38() -> str | None:
    candidates = [os.environ.get("DRAKE_PHRI_PYTHON38", ""), shutil.which("python3.8") or ""]
    candidates += sorted(glob.glob(os.path.expanduser("~/.pyenv/versions/3.8*/bin/python3.8")))
    for exe in filter(None, candidates):
        try:
            run = subprocess.run(
                [exe, "-c", "import sys; print(sys.version_info[:2] == (3, 8))"],
                capture_output=True,
                text=True,
                timeout=30,
            )
        except OSError:
            continue
        if run.stdout.strip() == "True":
            return exe
    return None


def test_a_real_python_3_8_compiles_the_ros_side():
    """Where a Python 3.8 is installed (python3.8 on PATH, pyenv, or DRAKE_PHRI_PYTHON38):
    byte-compile every module with it (syntax only; nothing is imported)."""
    exe = _python38()
    if exe is None:
        pytest.skip("no Python 3.8 interpreter here (set DRAKE_PHRI_PYTHON38)")
    script = (
        "import sys\n"
        "bad = 0\n"
        "for path in sys.argv[1:]:\n"
        "    try:\n"
        "        compile(open(path, encoding='utf-8').read(), path, 'exec')\n"
        "    except SyntaxError as err:\n"
        "        bad = 1\n"
        "        print(f'{path}:{err.lineno}: {err.msg}')\n"
        "sys.exit(bad)\n"
    )
    run = subprocess.run(
        [exe, "-c", script, *map(str, MODULES)], capture_output=True, text=True, timeout=60
    )
    assert run.returncode == 0, f"Python 3.8 ({exe}) cannot compile:\n{run.stdout}{run.stderr}"


# --- (b) imports -------------------------------------------------------------------------


def _imported_names(tree: ast.Module, module: str, is_package: bool):
    """(line, dotted name) of every import anywhere in the module (function bodies, try
    blocks, importlib.import_module / __import__ with a literal name); `from a import b`
    gives a.b, a relative import its absolute name."""
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parent = parts[: len(parts) - (node.level - 1)] if node.level > 1 else parts
                base = ".".join(parent + ([node.module] if node.module else []))
            for alias in node.names:
                yield node.lineno, base if alias.name == "*" else f"{base}.{alias.name}"
        elif isinstance(node, ast.Call):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            if name in ("import_module", "__import__") and node.args:
                first = node.args[0]
                if isinstance(first, ast.Constant) and isinstance(first.value, str):
                    if not first.value.startswith("."):
                        yield node.lineno, first.value


def _allowed(name: str) -> bool:
    top = name.split(".")[0]
    if top == "drake_phri":
        return name == ROS_PACKAGE or name.startswith(ROS_PACKAGE + ".")
    return top in sys.stdlib_module_names or top in ALLOWED_THIRD_PARTY


def import_violations(path: Path, root: Path = REPO) -> list[str]:
    """`path:line: imports NAME` for each import outside the allowed packages."""
    tree = ast.parse(path.read_text(), str(path))
    module = _module_name(path, root)
    return [
        f"{_rel(path)}:{line}: imports {name} (allowed: {ALLOWED_HINT})"
        for line, name in _imported_names(tree, module, path.name == "__init__.py")
        if not _allowed(name)
    ]


def any_imports(path: Path, root: Path = REPO) -> list[str]:
    """`path:line: imports NAME` for each import but `from __future__ import ...`."""
    tree = ast.parse(path.read_text(), str(path))
    module = _module_name(path, root)
    return [
        f"{_rel(path)}:{line}: imports {name} (it is imported with {ROS_PACKAGE}: keep it "
        "import-free)"
        for line, name in _imported_names(tree, module, True)
        if name.split(".")[0] != "__future__"
    ]


def test_the_ros_side_imports_only_allowed_packages():
    found = [v for path in MODULES for v in import_violations(path)]
    found += [v for path in PARENT_INITS for v in any_imports(path)]
    assert not found, "not allowed on the ROS side:\n" + "\n".join(found)


# --- (c) no Drake at run time ------------------------------------------------------------

_NO_DRAKE = r"""
import importlib, importlib.abc, json, os, sys, traceback

BLOCKED = ("pydrake", "drake")

class NoDrake(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"{name}: Drake is not available on the ROS side")
        return None

sys.meta_path.insert(0, NoDrake())
report = {"hook": True, "errors": {}, "leaked": []}
try:
    import drake  # noqa
    report["hook"] = False
except ImportError:
    pass
from drake_phri.hardware.ros import rosenv
rosenv.ensure_rospy()
for name in sys.argv[2:]:
    try:
        importlib.import_module(name)
    except BaseException as err:
        # the innermost frame in the code under test: the module's own line
        every = traceback.extract_tb(err.__traceback__)
        roots = tuple(sys.argv[1].split(os.pathsep))
        frames = [f for f in every if f.filename.startswith(roots)] or every
        where = f"{frames[-1].filename}:{frames[-1].lineno}" if frames else "?"
        report["errors"][name] = f"{where}: {type(err).__name__}: {err}"
report["leaked"] = sorted(
    m for m in sys.modules
    if m.split(".")[0] in BLOCKED
    or (m.startswith("drake_phri.") and m not in ("drake_phri.hardware",)
        and not (m == "drake_phri.hardware.ros" or m.startswith("drake_phri.hardware.ros.")))
)
print("REPORT " + json.dumps(report))
"""


def import_without_drake(modules, extra_path: str = "") -> dict:
    """Imports `modules` in a fresh interpreter with Drake blocked and ROS's folders
    appended (rosenv): {"hook": the block works, "errors": {module: "file:line: error"},
    "leaked": Drake or non-ROS drake_phri modules left in sys.modules}."""
    from drake_phri.hardware.ros.rosenv import subprocess_env

    env = subprocess_env()
    env["PYTHONPATH"] = os.pathsep.join(
        p for p in [str(REPO), extra_path, env.get("PYTHONPATH", "")] if p
    )
    run = subprocess.run(
        [sys.executable, "-c", _NO_DRAKE, os.pathsep.join([str(REPO), extra_path]), *modules],
        capture_output=True,
        text=True,
        timeout=180,
        cwd=REPO,
        env=env,
    )
    lines = [line for line in run.stdout.splitlines() if line.startswith("REPORT ")]
    assert run.returncode == 0 and lines, f"the import check crashed:\n{run.stdout}{run.stderr}"
    return json.loads(lines[-1][len("REPORT ") :])


def test_every_ros_module_imports_without_drake():
    report = import_without_drake([_module_name(p) for p in MODULES])
    assert report["hook"], "the import hook did not block `import drake`"
    errors = [f"{name}: {error}" for name, error in sorted(report["errors"].items())]
    assert not errors, "cannot import without Drake:\n" + "\n".join(errors)
    assert not report["leaked"], f"imported Drake or drake_phri outside the ROS side: {report}"


# --- the checks catch what they are there for --------------------------------------------

_BAD_MODULE = '''\
"""A module that breaks every rule."""
import os
from drake import lcmt_robot_state
from ..lcm_messages import decode_robot_status


def later():
    import pydrake.all

    return pydrake.all, zip([1], [2], strict=True)


def hints(x: list[int]) -> dict[str, int]:
    return {}


KIND = int | None
'''


def test_the_checks_catch_violations(tmp_path):
    package = tmp_path / "drake_phri" / "hardware" / "ros"
    package.mkdir(parents=True)
    bad = package / "bad.py"
    bad.write_text(_BAD_MODULE)
    found = import_violations(bad, root=tmp_path)
    assert [v.split(" (")[0] for v in found] == [
        f"{bad}:3: imports drake.lcmt_robot_state",
        f"{bad}:4: imports drake_phri.hardware.lcm_messages.decode_robot_status",
        f"{bad}:8: imports pydrake.all",
    ]
    assert any_imports(bad, root=tmp_path)[0].startswith(f"{bad}:2: imports os")

    found = "\n".join(vermin_violations([bad]) + grammar_violations(bad))
    assert f"{bad}:10: 'zip(strict)'" in found, found
    assert f"{bad}:13: builtin generic type annotation (list[..])" in found, found
    assert f"{bad}:17: `X | Y` union" in found, found
    # The same annotations are fine once they are never evaluated.
    bad.write_text("from __future__ import annotations\n\n" + _BAD_MODULE.split("\n", 1)[1])
    found = "\n".join(vermin_violations([bad]) + grammar_violations(bad))
    assert "annotation" not in found and "zip(strict)" in found and "`X | Y`" in found, found
    bad.write_text("match 1:\n    case 1:\n        pass\n")
    (found,) = grammar_violations(bad)
    assert found.startswith(f"{bad}:") and "Pattern matching is only supported" in found, found

    (tmp_path / "uses_drake.py").write_text("import os\n\nimport drake\n")
    (tmp_path / "uses_lcm_messages.py").write_text(
        "from drake_phri.hardware.ros import frames\nimport drake_phri.learning.actions\n"
    )
    report = import_without_drake(["uses_drake", "uses_lcm_messages"], extra_path=str(tmp_path))
    assert report["hook"]
    assert report["errors"] == {
        "uses_drake": f"{tmp_path}/uses_drake.py:3: ImportError: drake: Drake is not available "
        "on the ROS side"
    }, report
    assert "drake_phri.learning.actions" in report["leaked"], report
