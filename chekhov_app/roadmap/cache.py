"""Roadmap cache: one ``.npz`` of arrays and one ``.json`` of metadata, never a pickle.

The key is a sha256 over everything the compiled roadmap depends on (robot model text and limits, the static
scene, pre-grasp poses, roadmap parameters, tube settings, the code version). The json records the key and
the sha256 of the npz bytes; ``load`` rebuilds (returns None) when either file is missing, truncated, of
another format version, stale (key differs) or corrupt (digest differs). Both files are written to temporary
names and renamed into place, npz first, so a killed writer leaves the previous cache intact.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np

FORMAT_VERSION = 1


def _p(stem: Path, suffix: str) -> Path:
    """``stem`` + suffix (``with_suffix`` would eat a dotted stem such as ``x.roadmap``)."""
    stem = Path(stem)
    return stem.parent / (stem.name + suffix)


def digest(parts: Mapping[str, Any]) -> str:
    """Stable sha256 of a JSON-able mapping (keys sorted, floats as repr)."""
    text = json.dumps(parts, sort_keys=True, separators=(",", ":"), default=_jsonable)
    return hashlib.sha256(text.encode()).hexdigest()


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, (tuple, set, frozenset)):
        return list(v)
    if isinstance(v, Path):
        return str(v)
    raise TypeError(f"cannot hash {type(v).__name__}")


def _atomic_write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def save(stem: Path, key: str, arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> None:
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    blob = buf.getvalue()
    head = {"format": FORMAT_VERSION, "key": key, "npz_sha256": hashlib.sha256(blob).hexdigest(), "meta": meta}
    _atomic_write(_p(stem, ".npz"), blob)
    _atomic_write(_p(stem, ".json"), json.dumps(head, indent=1, default=_jsonable).encode())


def load(stem: Path, key: str) -> tuple[dict[str, np.ndarray], dict[str, Any]] | tuple[None, str]:
    """(arrays, meta) when the cache is present and valid for ``key``; else (None, reason)."""
    jpath, npath = _p(stem, ".json"), _p(stem, ".npz")
    try:
        head = json.loads(jpath.read_text())
        blob = npath.read_bytes()
    except FileNotFoundError:
        return None, "missing"
    except (OSError, ValueError) as err:
        return None, f"unreadable ({type(err).__name__})"
    if not isinstance(head, dict) or head.get("format") != FORMAT_VERSION:
        return None, "other format version"
    if head.get("key") != key:
        return None, "stale"
    if hashlib.sha256(blob).hexdigest() != head.get("npz_sha256"):
        return None, "corrupt"
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (ValueError, OSError, EOFError) as err:
        return None, f"corrupt ({type(err).__name__})"
    return arrays, head.get("meta", {})
