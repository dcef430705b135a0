"""The training buffers (BC dataset, SAC replay) on disk, so a resumed run samples from what the
stopped one held instead of refilling from empty (which also changes the curve it continues).

One uncompressed `.npz` beside `checkpoint.pt`, read with `allow_pickle=False`: every graph input
of every buffer is stored once (a transition's s' is the next transition's s, the same object)
as concatenated arrays, and each item as indices into them plus its scalar fields. Too large for
git (10,000 transitions of ~100 nodes are ~90 MB), so it is git-ignored: a run resumed from a
fresh clone starts with empty buffers and says so.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

from ir2swarm.policy.batch import GraphInput

FORMAT = 1


class BufferFileError(ValueError):
    pass


def _table(graphs: list[GraphInput]) -> dict[str, np.ndarray]:
    nodes = np.cumsum([0] + [g.n_nodes for g in graphs])
    edges = np.cumsum([0] + [len(g.indices) for g in graphs])
    f = graphs[0].features.shape[1] if graphs else 0
    k = len(graphs[0].slots) if graphs else 0
    if any(g.features.shape[1] != f or len(g.slots) != k for g in graphs):
        raise BufferFileError("graph inputs of differing widths in one buffer")
    cat = (lambda xs, dt, shape: np.concatenate(xs).astype(dt, copy=False) if xs else np.zeros(shape, dt))
    return {"nodes": nodes, "edges": edges,
            "features": cat([g.features for g in graphs], np.float32, (0, f)),
            "indptr": cat([g.indptr for g in graphs], np.int32, (0,)),
            "indices": cat([g.indices for g in graphs], np.int32, (0,)),
            "current": np.array([g.current for g in graphs], np.int64),
            "slots": np.stack([g.slots for g in graphs]).astype(np.int64) if graphs else np.zeros((0, k), np.int64),
            "slot_mask": np.stack([g.slot_mask for g in graphs]).astype(bool) if graphs else np.zeros((0, k), bool)}


def _graphs(t: dict[str, np.ndarray]) -> list[GraphInput]:
    nodes, edges = t["nodes"], t["edges"]
    out = []
    for j in range(len(t["current"])):
        a, b = int(nodes[j]), int(nodes[j + 1])
        out.append(GraphInput(t["features"][a:b].copy(), t["indptr"][a + j:b + j + 1].copy(),
                              t["indices"][edges[j]:edges[j + 1]].copy(), int(t["current"][j]),
                              t["slots"][j].copy(), t["slot_mask"][j].copy()))
    return out


def _fields(items: list) -> tuple[str, list]:
    """("dict", keys) or ("tuple", positions) of a buffer's items, which share one shape."""
    if not items:
        return "dict", []
    first = items[0]
    kind, keys = ("dict", sorted(first)) if isinstance(first, dict) else ("tuple", list(range(len(first))))
    for it in items:
        if (isinstance(it, dict)) != (kind == "dict") or (sorted(it) if kind == "dict" else list(range(len(it)))) != keys:
            raise BufferFileError("items of differing shapes in one buffer")
    return kind, keys


def save_buffers(path: str | Path, buffers: dict, stamp: dict[str, int]) -> None:
    """Write `buffers` ({name: SampleBuffer}) atomically, tagged with `stamp` (the checkpoint's
    episode/updates counters) so that a load can tell whether it belongs to that checkpoint."""
    arrays: dict[str, np.ndarray] = {"format": np.array(FORMAT)}
    arrays.update({f"stamp.{k}": np.array(int(v)) for k, v in stamp.items()})
    graphs: list[GraphInput] = []
    index: dict[int, int] = {}

    def ref(g: GraphInput) -> int:
        if id(g) not in index:
            index[id(g)] = len(graphs)
            graphs.append(g)
        return index[id(g)]

    for name, buf in buffers.items():
        items = list(buf.items)
        kind, keys = _fields(items)
        arrays[f"{name}.kind"] = np.array(kind)
        arrays[f"{name}.added"] = np.array(buf.added)
        arrays[f"{name}.count"] = np.array(len(items))
        for key in keys:
            values = [it[key] for it in items]
            if isinstance(values[0], GraphInput):
                arrays[f"{name}.graph.{key}"] = np.array([ref(v) for v in values], np.int64)
            else:
                arrays[f"{name}.value.{key}"] = np.asarray(values)
    arrays.update({f"graphs.{k}": v for k, v in _table(graphs).items()})
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)  # no half-written file left beside the run
        raise


def load_buffers(path: str | Path, buffers: dict, stamp: dict[str, int]) -> str | None:
    """Fill `buffers` from `path` if it was written with this `stamp`. Returns None when restored,
    else why not (missing, from another point of the run); a damaged file raises BufferFileError."""
    path = Path(path)
    if not path.exists():
        return f"{path.name} not found"
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:  # e.g. cut short by a full disk
        raise BufferFileError(f"{path}: unreadable buffer file ({exc})") from None
    if int(data.get("format", -1)) != FORMAT:
        raise BufferFileError(f"{path}: buffer file format {data.get('format')} (this code reads {FORMAT})")
    saved = {k[len("stamp."):]: int(v) for k, v in data.items() if k.startswith("stamp.")}
    if saved != {k: int(v) for k, v in stamp.items()}:
        return f"{path.name} is from another point of the run ({saved}, checkpoint {stamp})"
    try:
        graphs = _graphs({k[len("graphs."):]: v for k, v in data.items() if k.startswith("graphs.")})
        restored = {}
        for name in buffers:
            if f"{name}.kind" not in data:
                raise KeyError(name)
            n = int(data[f"{name}.count"])
            cols: dict = {}
            for k, v in data.items():
                if k.startswith(f"{name}.graph."):
                    cols[k[len(f"{name}.graph."):]] = [graphs[int(i)] for i in v]
                elif k.startswith(f"{name}.value."):
                    cols[k[len(f"{name}.value."):]] = v.tolist()  # back to Python scalars
            if any(len(c) != n for c in cols.values()):
                raise ValueError(f"{name}: column lengths differ")
            if str(data[f"{name}.kind"]) == "dict":
                items = [{k: c[i] for k, c in cols.items()} for i in range(n)]
            else:
                items = [tuple(cols[str(p)][i] for p in range(len(cols))) for i in range(n)]
            restored[name] = (items, int(data[f"{name}.added"]))
    except (KeyError, IndexError, ValueError) as exc:
        raise BufferFileError(f"{path}: damaged buffer file ({exc!r})") from None
    for name, (items, added) in restored.items():
        buffers[name].items.clear()
        buffers[name].items.extend(items)
        buffers[name].added = added
    return None
