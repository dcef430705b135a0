"""Rerun recordings of a run: every process logs its own layers into one shared recording.

Each process (world server, each robot agent, the comms broker) makes one `Recorder` with the same
application id and `recording_id` = the run id, writing its own `.rrd` file (file sinks overwrite,
they do not append); `ir2swarm launch` joins them with `merge_recordings` (the `rerun rrd merge`
CLI). `live=True` also streams to a running viewer (gRPC), file and viewer at once.

Entity paths (positions are (x, y) cells; a cell's centre is drawn at (x + 0.5, y + 0.5) so points
land on the image pixel of that cell):

    world/map                       ground truth (SegmentationImage, static) and world/start (box)
    world/links                     live comms links, one segment per linked pair, coloured by dBm
    world/robots/<id>/trajectory    the path so far; world/robots/<id>/pose its current cell
    robots/<id>/belief              the robot's occupancy belief (SegmentationImage)
    robots/<id>/graph/nodes|edges   its planning graph (Points2D + LineStrips2D, not GraphNodes:
                                    graph views cannot overlay a map)
    robots/<id>/route               its committed route; robots/<id>/surplus its map-surplus path
    metrics/<name>/<id>|team        per-robot (or team) scalars (explored %, distance, bytes ...)
    metrics/rejected_<reason>/<role> messages a process rejected so far, by reason (wire.REASONS)
    logs/<role>                     text logs of each process

Everything time-varying sits on the `tick` sequence timeline. One static AnnotationContext at the
root names the belief classes (unknown / free / occupied) for every image.

Size and cost, measured with `python docs/recording_figure.py --out /tmp/rec --ticks 196 --every E
--graph-every G` (a generated 500x500 hybrid map, 4 robots, the nearest planner, done after 84 ticks;
per tick: links, 4 trajectories, 4 beliefs, graphs of ~200 nodes / ~2000 edges, routes, surplus
paths, 3 scalars each; one world + four robot recorders; Rerun compresses chunks with LZ4):

    every=1, graph_every=1   10.6 MB merged      a belief image: 250 KB raw, ~5 KB stored
    every=5, graph_every=1    9.4 MB             a graph: ~24 KB stored (float32 segment ends)
    every=5, graph_every=5    4.3-4.8 MB         the default: ~55 KB per tick for the whole team

(sizes vary ~10% between identical runs: how Rerun batches rows into chunks depends on timing)

So the graphs, not the beliefs, are the bulk; both are logged only when they changed and at most
every `every` / `graph_every` ticks (the newest held-back one is written on close, so the last
state is always there); poses, routes, links, scalars and text every tick. Logging costs ~1.2 ms
per robot per tick in the caller (graph 0.5, trajectory 0.25, scalars 0.2, surplus / route 0.15
each; a belief 0.03 ms: Rerun compresses in its own thread), ~5 ms for all five recorders in one
process with the machine's two cores otherwise half busy. Per-entity styles (colours, radii, draw
order) are logged once as static data, and line strips are built as Arrow arrays directly: Rerun's
own conversion of a 2000-edge graph walks the edges in Python (~1 ms). A live sink with no viewer
listening delays set-up by ~5 s and close by ~6 s (gRPC retries; the file is still complete and a
warning says so), never a crash.

A recording failure (unwritable file, bad data, a sink error) is logged once through `logging` and
disables that Recorder: logging must never stop a robot from exploring.
"""

from __future__ import annotations

import functools
import logging
import shutil
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from ir2swarm.belief import FREE, OCCUPIED, UNKNOWN
from ir2swarm.maps import GroundTruth

log = logging.getLogger(__name__)

TIMELINE = "tick"
# One time-series tab each in the default blueprint (the runtime's names and the docs script's);
# any other metric still shows under "all metrics".
DEFAULT_METRICS = ("explored", "explored_cells", "explored_min", "distance", "links", "bytes_sent", "bytes_received")
# Belief classes: one palette for the ground truth and every robot's belief.
_CLASSES = ((UNKNOWN, "unknown", (110, 110, 125)), (FREE, "free", (236, 236, 236)),
            (OCCUPIED, "occupied", (28, 28, 28)))
# Robot colours (matplotlib's tab10), by robot id modulo its length.
_ROBOT_COLOURS = np.array([(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
                           (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)], np.uint8)
_PROXIMITY_LINK = (0, 190, 255)
_CELL_CENTRE = 0.5
_CLOSE_TIMEOUT_S = 10.0  # bound on the final flush (a live sink with no viewer retries ~5 s)
_CLI_TIMEOUT_S = 600.0


def _robot_colour(robot_id: int) -> tuple[int, int, int]:
    return tuple(int(c) for c in _ROBOT_COLOURS[robot_id % len(_ROBOT_COLOURS)])


def _strength_colours(dbm: np.ndarray, weak: float, strong: float) -> np.ndarray:
    """RGB uint8 [k, 3] for received powers: red at `weak` (the link threshold), yellow, green at `strong`."""
    t = np.clip((np.asarray(dbm, dtype=np.float64) - weak) / max(strong - weak, 1e-9), 0.0, 1.0)
    red = np.where(t < 0.5, 1.0, 2.0 * (1.0 - t))
    green = np.where(t < 0.5, 2.0 * t, 1.0)
    return (np.stack([red, green, np.full_like(t, 0.15)], axis=1) * 230).astype(np.uint8)


def _guarded(method: Callable) -> Callable:
    """Run a logging call under the recorder's lock; on any error disable the recorder (once)."""

    @functools.wraps(method)
    def wrapper(self: "Recorder", *args: Any, **kwargs: Any) -> None:
        if self._rec is None:  # off: skip the lock too
            return
        with self._lock:
            if self._rec is None:  # closed by another thread meanwhile
                return
            try:
                if self._tick is not None:  # time is per thread in Rerun: set it for whichever thread logs
                    self._rec.set_time(TIMELINE, sequence=self._tick)
                method(self, *args, **kwargs)
            except Exception as exc:  # noqa: BLE001 -- a recording must never take the caller down
                self._disable(f"{method.__name__} failed", exc)

    return wrapper


class Recorder:
    """One process's part of a run's recording (see the module docstring for the entity paths).

    every / graph_every: log a robot's belief / graph at most every so many ticks, and only when it
        changed (the newest held-back one is written on close).
    live_url: the viewer's gRPC proxy for `live=True` (default: Rerun's, 127.0.0.1:9876).
    dbm_range: (weak, strong) received power mapped from red to green on the links.
    """

    def __init__(self, run_id: str, role: str, path: str | Path | None, *, live: bool = False,
                 application_id: str = "ir2swarm", every: int = 5, graph_every: int = 5,
                 live_url: str | None = None, dbm_range: tuple[float, float] = (-70.0, -20.0)):
        for name, value in (("every", every), ("graph_every", graph_every)):
            if int(value) < 1:
                raise ValueError(f"{name} must be >= 1, got {value!r}")
        self.run_id, self.role = str(run_id), str(role)
        self.path = None if path is None else Path(path)
        self.every, self.graph_every = int(every), int(graph_every)
        self.dbm_range = (float(dbm_range[0]), float(dbm_range[1]))
        self._lock = threading.RLock()
        self._tick: int | None = None
        self._trajectories: dict[int, list[tuple[float, float]]] = {}
        self._written: dict[tuple[str, int], tuple[int, tuple]] = {}  # (layer, robot) -> (tick, arrays) last written
        self._held: dict[tuple[str, int], tuple] = {}  # (layer, robot) -> (tick, arrays, writer) held back by `every`
        self._styled: set[str] = set()  # entities whose static look is logged
        self._rec = None
        try:
            sinks = []
            if self.path is not None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                sinks.append(rr.FileSink(str(self.path)))
            if live:
                sinks.append(rr.GrpcSink(live_url) if live_url else rr.GrpcSink())
            if not sinks:  # nowhere to write (a stream without sinks would buffer in memory forever)
                return
            rec = rr.RecordingStream(application_id, recording_id=self.run_id)
            rec.set_sinks(*sinks)
            classes = [rr.AnnotationInfo(id=i, label=name, color=c) for i, name, c in _CLASSES]
            rec.log("/", rr.AnnotationContext(classes), static=True)
            self._rec = rec
        except Exception as exc:  # noqa: BLE001
            self._disable("could not open the recording", exc)

    @property
    def enabled(self) -> bool:
        return self._rec is not None

    def _disable(self, what: str, exc: BaseException) -> None:
        log.warning("recording %s/%s disabled: %s: %s: %s", self.run_id, self.role, what, type(exc).__name__, exc)
        rec, self._rec = self._rec, None
        if rec is not None:
            try:
                rec.disconnect()
            except Exception:  # noqa: BLE001
                pass

    # -- time -------------------------------------------------------------------------------------
    @_guarded
    def set_tick(self, tick: int) -> None:
        self._tick = int(tick)
        self._rec.set_time(TIMELINE, sequence=self._tick)

    # -- world ------------------------------------------------------------------------------------
    def _style(self, entity: str, make: Callable[[], Any]) -> None:
        """Log an entity's look (colours, radii, draw order) once, statically: per tick only the data
        travels (Rerun's colour conversion costs ~0.1 ms a call), and the viewer joins the two."""
        if entity not in self._styled:
            self._rec.log(entity, make(), static=True)
            self._styled.add(entity)

    @_guarded
    def ground_truth(self, gt: GroundTruth) -> None:
        image = np.where(gt.free, FREE, OCCUPIED).astype(np.uint8)
        self._rec.log("world/map", rr.SegmentationImage(image, draw_order=-10.0), static=True)
        x0, y0, x1, y1 = gt.start
        self._rec.log("world/start", rr.Boxes2D(mins=[(x0, y0)], sizes=[(x1 - x0, y1 - y0)], labels=["start"],
                                                colors=[(60, 160, 255)]), static=True)

    @_guarded
    def trajectory(self, robot_id: int, xy) -> None:
        rid = int(robot_id)
        point = _point(xy)
        path = self._trajectories.setdefault(rid, [])
        if path and path[-1] == point:  # standing still: nothing new to draw
            return
        path.append(point)
        base = f"world/robots/{rid}"
        colour = _robot_colour(rid)
        self._style(f"{base}/pose", lambda: rr.Points2D.from_fields(
            radii=2.5, colors=[colour], labels=[f"r{rid}"], draw_order=30.0))
        self._rec.log(f"{base}/pose", rr.Points2D.from_fields(positions=[point]))
        if len(path) > 1:
            self._style(f"{base}/trajectory", lambda: rr.LineStrips2D.from_fields(
                radii=0.6, colors=[colour], draw_order=20.0))
            self._rec.log(f"{base}/trajectory", rr.LineStrips2D.from_fields(strips=_strips([np.asarray(path)])))

    @_guarded
    def links(self, positions: np.ndarray, links: np.ndarray, strength: np.ndarray | None = None) -> None:
        pos = np.asarray(positions, dtype=np.float32).reshape(-1, 2) + _CELL_CENTRE
        adj = np.asarray(links, dtype=bool)
        if adj.shape != (len(pos), len(pos)):
            raise ValueError(f"links must be [{len(pos)}, {len(pos)}], got {adj.shape}")
        i, j = np.nonzero(np.triu(adj, k=1))
        self._style("world/links", lambda: rr.LineStrips2D.from_fields(radii=1.0, show_labels=False, draw_order=25.0))
        if strength is None:
            colours, labels = np.tile(np.array(_PROXIMITY_LINK, np.uint8), (len(i), 1)), None
        else:
            dbm = np.asarray(strength, dtype=np.float64)[i, j]
            colours, labels = _strength_colours(dbm, *self.dbm_range), [f"{v:.0f} dBm" for v in dbm]
        self._rec.log("world/links", rr.LineStrips2D.from_fields(strips=_segments(pos[i], pos[j]), colors=colours,
                                                                 labels=labels))

    # -- each robot -------------------------------------------------------------------------------
    def _throttled(self, key: tuple[str, int], payload: tuple, every: int, write: Callable[..., None]) -> None:
        """Write `payload` (arrays) when it differs from the last one written and `every` ticks have
        passed since; otherwise hold the newest for later (the last held one is written on close)."""
        last = self._written.get(key)
        if last is not None and all(np.array_equal(a, b) for a, b in zip(last[1], payload)):
            self._held.pop(key, None)
            return
        if last is not None and self._tick is not None and self._tick - last[0] < every:
            self._held[key] = (self._tick, tuple(np.array(a) for a in payload), write)
            return
        payload = tuple(np.array(a) for a in payload)  # copies: callers update their arrays in place
        write(key[1], *payload)
        self._written[key] = (self._tick if self._tick is not None else 0, payload)
        self._held.pop(key, None)

    @_guarded
    def robot_belief(self, robot_id: int, grid: np.ndarray) -> None:
        grid = np.asarray(grid, dtype=np.uint8)
        if grid.ndim != 2:
            raise ValueError(f"a belief grid is 2-D, got shape {grid.shape}")
        self._throttled(("belief", int(robot_id)), (grid,), self.every, self._write_belief)

    def _write_belief(self, rid: int, grid: np.ndarray) -> None:
        self._style(f"robots/{rid}/belief", lambda: rr.SegmentationImage.from_fields(draw_order=-10.0))
        self._rec.log(f"robots/{rid}/belief", rr.SegmentationImage(grid))

    @_guarded
    def robot_graph(self, robot_id: int, node_xy: np.ndarray, edges: np.ndarray, route=None) -> None:
        xy = np.asarray(node_xy, dtype=np.float32).reshape(-1, 2) + _CELL_CENTRE
        e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        if e.size and (e.min() < 0 or e.max() >= len(xy)):
            raise ValueError(f"edge indices must lie in [0, {len(xy)}), got [{e.min()}, {e.max()}]")
        base = f"robots/{int(robot_id)}"
        self._throttled(("graph", int(robot_id)), (xy, e), self.graph_every, self._write_graph)
        if route is not None:
            self._path(f"{base}/route", route, radius=1.0, colour=(230, 40, 160), draw_order=15.0)

    def _write_graph(self, rid: int, xy: np.ndarray, e: np.ndarray) -> None:
        base = f"robots/{rid}/graph"
        self._style(f"{base}/nodes", lambda: rr.Points2D.from_fields(
            radii=1.2, colors=[_robot_colour(rid)], draw_order=12.0))
        self._style(f"{base}/edges", lambda: rr.LineStrips2D.from_fields(
            radii=0.35, colors=[(120, 150, 200)], draw_order=11.0))
        self._rec.log(f"{base}/nodes", rr.Points2D.from_fields(positions=xy))
        self._rec.log(f"{base}/edges", rr.LineStrips2D.from_fields(strips=_segments(xy[e[:, 0]], xy[e[:, 1]])))

    @_guarded
    def surplus_path(self, robot_id: int, path_xy) -> None:
        self._path(f"robots/{int(robot_id)}/surplus", path_xy, radius=0.9, colour=(250, 200, 0), draw_order=14.0)

    def _path(self, entity: str, xys, *, radius: float, colour: tuple, draw_order: float) -> None:
        """One polyline; fewer than two points log an empty strip list (the old path disappears)."""
        pts = _points(xys)
        self._style(entity, lambda: rr.LineStrips2D.from_fields(radii=radius, colors=[colour], draw_order=draw_order))
        self._rec.log(entity, rr.LineStrips2D.from_fields(strips=_strips([pts] if len(pts) >= 2 else [])))

    @_guarded
    def scalars(self, robot_id: int, **values: float) -> None:
        """Per-robot series under metrics/<name>/<id>; a negative id is the whole team (metrics/<name>/team)."""
        rid = int(robot_id)
        who, label, colour = (str(rid), f"robot {rid}", _robot_colour(rid)) if rid >= 0 else ("team", "team", (0, 0, 0))
        for name, value in values.items():
            entity = f"metrics/{name}/{who}"
            self._style(entity, lambda: rr.SeriesLines(names=[label], colors=[colour]))
            self._rec.log(entity, rr.Scalars([float(value)]))

    @_guarded
    def text(self, msg: str, level: str = "INFO") -> None:
        self._rec.log(f"logs/{self.role}", rr.TextLog(str(msg), level=str(level).upper()))

    @_guarded
    def rejections(self, counts: dict) -> None:
        """This process's rejected messages so far, by reason: one series each under
        metrics/rejected_<reason>/<role>, and a text line, logged only when a count changed."""
        counts = {str(k): int(v) for k, v in sorted(dict(counts).items())}
        if not counts or counts == getattr(self, "_rejections", None):
            return
        self._rejections = counts
        for reason, n in counts.items():
            entity = f"metrics/rejected_{reason}/{self.role}"
            self._style(entity, lambda: rr.SeriesLines(names=[f"{self.role} {reason}"]))
            self._rec.log(entity, rr.Scalars([float(n)]))
        self._rec.log(f"logs/{self.role}", rr.TextLog(
            "rejected messages: " + ", ".join(f"{r} {n}" for r, n in counts.items()), level="WARN"))

    # -- the end ----------------------------------------------------------------------------------
    def close(self) -> None:
        """Write held-back beliefs, flush and close the sinks; safe to call twice."""
        with self._lock:
            rec = self._rec
            if rec is None:
                return
            try:
                for (_, rid), (tick, payload, write) in sorted(self._held.items(), key=lambda kv: kv[0]):
                    if tick is not None:
                        rec.set_time(TIMELINE, sequence=tick)
                    write(rid, *payload)
                self._held.clear()
                rec.flush(timeout_sec=_CLOSE_TIMEOUT_S)
            except Exception as exc:  # noqa: BLE001
                log.warning("recording %s/%s: final flush failed: %s", self.run_id, self.role, exc)
            finally:
                self._rec = None
                try:
                    rec.disconnect()
                except Exception as exc:  # noqa: BLE001
                    log.warning("recording %s/%s: close failed: %s", self.run_id, self.role, exc)

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _point(xy) -> tuple[float, float]:
    x, y = np.asarray(xy, dtype=np.float64).reshape(-1)[:2]
    return (float(x) + _CELL_CENTRE, float(y) + _CELL_CENTRE)


def _points(xys) -> np.ndarray:
    if xys is None:
        return np.zeros((0, 2), np.float32)
    return np.asarray(xys, dtype=np.float32).reshape(-1, 2) + _CELL_CENTRE


_STRIPS_TYPE = rr.components.LineStrip2DBatch._ARROW_DATATYPE


def _strips(parts: Sequence[np.ndarray]) -> pa.ListArray:
    """Line strips as the Arrow array Rerun stores: built from numpy in one go (Rerun's own
    conversion walks the strips in Python, ~1 ms for a 2000-edge graph against ~30 us here)."""
    lengths = np.array([len(p) for p in parts], dtype=np.int32)
    flat = (np.concatenate(parts) if len(parts) else np.zeros((0, 2))).astype(np.float32).reshape(-1)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int32)
    inner = pa.FixedSizeListArray.from_arrays(pa.array(flat), type=_STRIPS_TYPE.value_type)
    return pa.ListArray.from_arrays(pa.array(offsets), inner, type=_STRIPS_TYPE)


def _segments(a: np.ndarray, b: np.ndarray) -> pa.ListArray:
    """One two-point strip per row pair (a[k], b[k])."""
    flat = np.stack([a, b], axis=1).astype(np.float32).reshape(-1)
    offsets = np.arange(0, 2 * len(a) + 1, 2, dtype=np.int32)
    inner = pa.FixedSizeListArray.from_arrays(pa.array(flat), type=_STRIPS_TYPE.value_type)
    return pa.ListArray.from_arrays(pa.array(offsets), inner, type=_STRIPS_TYPE)


# -- blueprint ------------------------------------------------------------------------------------
def send_default_blueprint(recorder: Recorder, n_robots: int, metrics: Sequence[str] = DEFAULT_METRICS) -> None:
    """The viewer layout: the world (ground truth, links, trajectories) beside one 2-D view per robot
    (its belief, graph, route, surplus path, and its own pose), a tab of time series per metric and the logs."""
    if recorder._rec is None:
        return
    try:
        world = rrb.Spatial2DView(origin="world", name="world")
        robots = [rrb.Spatial2DView(origin=f"robots/{i}", name=f"robot {i}",
                                    contents=["$origin/**", f"world/robots/{i}/pose"]) for i in range(int(n_robots))]
        series = [rrb.TimeSeriesView(origin=f"metrics/{m}", name=m) for m in metrics]
        series.append(rrb.TimeSeriesView(origin="metrics", name="all metrics"))
        bottom = rrb.Tabs(*series, rrb.TextLogView(origin="logs", name="logs"))
        layout = rrb.Horizontal(rrb.Vertical(world, bottom, row_shares=[3, 2]),
                                rrb.Grid(*robots) if robots else rrb.TextLogView(origin="logs"),
                                column_shares=[2, 3])
        recorder._rec.send_blueprint(rrb.Blueprint(layout, collapse_panels=False), make_active=True, make_default=True)
    except Exception as exc:  # noqa: BLE001
        recorder._disable("send_default_blueprint failed", exc)


# -- files ----------------------------------------------------------------------------------------
def _rerun_cli() -> str:
    """The `rerun` CLI of this environment (the one bundled with the installed rerun-sdk)."""
    beside = Path(sys.executable).with_name("rerun")
    if beside.exists():
        return str(beside)
    found = shutil.which("rerun")
    if found is None:
        raise RuntimeError("the `rerun` CLI was not found (pip install 'rerun-sdk>=0.46,<0.47')")
    return found


def _run_cli(args: list[str], what: str) -> subprocess.CompletedProcess:
    try:
        done = subprocess.run([_rerun_cli(), *args], capture_output=True, text=True, timeout=_CLI_TIMEOUT_S)
    except subprocess.TimeoutExpired as exc:
        raise RuntimeError(f"{what}: `rerun {' '.join(args[:2])}` took over {_CLI_TIMEOUT_S:.0f} s") from exc
    if done.returncode != 0:
        tail = (done.stderr or done.stdout).strip().splitlines()[-5:]
        raise RuntimeError(f"{what} failed (exit {done.returncode}): " + " | ".join(tail))
    return done


def merge_recordings(files: list[Path], out: Path) -> Path:
    """Join per-process recordings into one file with `rerun rrd merge`."""
    files = [Path(f) for f in files]
    if not files:
        raise ValueError("merge_recordings: no files to merge")
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        raise FileNotFoundError(f"merge_recordings: missing recording file(s): {', '.join(missing)}")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    _run_cli(["rrd", "merge", *map(str, files), "-o", str(out)], f"merging {len(files)} recordings into {out}")
    return out


def verify_recording(path: Path) -> None:
    """Check that the viewer of this SDK version can load the file (`rerun rrd verify`)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"verify_recording: no such file: {path}")
    _run_cli(["rrd", "verify", str(path)], f"verifying {path}")
