"""Roadmap cache: one ``.npz`` of arrays and one ``.json`` of metadata, never a pickle.

The key is a sha256 over everything the compiled roadmap depends on (robot model text and limits, the static
scene, pre-grasp poses, roadmap parameters, tube settings, the code version). The json records the key, the
sha256 of the npz bytes and the sha256 of its own metadata; ``load`` rebuilds (returns None) when either file
is missing, truncated, of another format version, stale (key differs) or corrupt (a digest differs).

Both files are fully written and fsynced under temporary names before either is renamed into place (npz,
then json), so a killed writer leaves the previous cache, or the new one, or -- killed between the two
renames -- a pair whose digests disagree, which ``load`` reports as corrupt (rebuilt, never half-used).
Temp files of writers killed mid-write are removed by the next save (docs/reliability.md).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..scene.save import remove_stale_temps, temp_path

FORMAT_VERSION = 3  # 3: metadata digest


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


def _write_temp(path: Path, data: bytes, staged: list[Path]) -> None:
    """Write ``data`` to a fresh temp file next to ``path`` (appended to ``staged`` before any byte)."""
    staged.append(temp_path(path))
    with open(staged[-1], "xb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def save(stem: Path, key: str, arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> None:
    buf = io.BytesIO()
    # load reads with allow_pickle=False: an object array (which only pickling could store) fails here, at save
    np.savez(buf, allow_pickle=False, **{k: np.asarray(v) for k, v in arrays.items()})
    blob = buf.getvalue()
    meta = json.loads(json.dumps(meta, default=_jsonable))  # exactly what load will read back
    head = {"format": FORMAT_VERSION, "key": key, "npz_sha256": hashlib.sha256(blob).hexdigest(),
            "meta_sha256": digest(meta), "meta": meta}
    npath, jpath = _p(stem, ".npz"), _p(stem, ".json")
    npath.parent.mkdir(parents=True, exist_ok=True)
    for path in (npath, jpath):
        remove_stale_temps(path)
    staged: list[Path] = []
    try:
        _write_temp(npath, blob, staged)
        _write_temp(jpath, json.dumps(head, indent=1).encode(), staged)
        os.replace(staged[0], npath)
        os.replace(staged[1], jpath)
    except BaseException:
        for tmp in staged:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        raise


def peek(stem: Path, key: str) -> dict[str, Any] | str:
    """The metadata of a current cache for ``key`` without reading the arrays (the npz digest is not checked:
    ``load`` does that); else why there is none. Lets ``chekhov scene check`` report connectivity cheaply."""
    try:
        head = json.loads(_p(stem, ".json").read_text())
    except FileNotFoundError:
        return "missing"
    except (OSError, ValueError) as err:
        return f"unreadable ({type(err).__name__})"
    if not isinstance(head, dict) or head.get("format") != FORMAT_VERSION:
        return "other format version"
    if head.get("key") != key:
        return "stale"
    meta = head.get("meta")
    if not isinstance(meta, dict) or digest(meta) != head.get("meta_sha256"):
        return "corrupt (metadata)"
    if not _p(stem, ".npz").is_file():
        return "missing"
    return meta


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
    meta = head.get("meta")
    if not isinstance(meta, dict) or digest(meta) != head.get("meta_sha256"):
        return None, "corrupt (metadata)"
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (ValueError, OSError, EOFError) as err:
        return None, f"corrupt ({type(err).__name__})"
    return arrays, meta
