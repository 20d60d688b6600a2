"""Security defaults that hold for the whole package: no pickle, no eval/exec, numpy loads without pickles."""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "chekhov_app"
FORBIDDEN_MODULES = {"pickle", "cPickle", "dill", "shelve", "marshal", "cloudpickle"}


def _trees():
    for path in sorted(PKG.rglob("*.py")):
        yield path, ast.parse(path.read_text(), str(path))


def test_no_pickle_eval_or_exec_anywhere():
    found = []
    for path, tree in _trees():
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                found += [f"{path}:{node.lineno} import {a.name}" for a in node.names if a.name.split(".")[0] in FORBIDDEN_MODULES]
            elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in FORBIDDEN_MODULES:
                found.append(f"{path}:{node.lineno} from {node.module}")
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("eval", "exec"):
                found.append(f"{path}:{node.lineno} {node.func.id}()")
    assert not found, found


def test_numpy_loads_never_allow_pickles():
    bad = []
    for path, tree in _trees():
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "load":
                src = ast.unparse(node.func.value)
                if src in ("np", "numpy"):
                    kw = {k.arg: ast.unparse(k.value) for k in node.keywords}
                    if kw.get("allow_pickle") != "False":
                        bad.append(f"{path}:{node.lineno}")
    assert not bad, bad


def test_this_scan_sees_the_package():
    assert sum(1 for _ in _trees()) > 40
