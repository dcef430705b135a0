"""Record a short in-process run the way the runtime does, measure it, and draw docs/recording.png.

One world Recorder (ground truth, trajectories, links, text) and one per robot (belief, graph,
route, map-surplus path, scalars), each to its own file under OUT, merged into OUT/recording.rrd and
verified. The figure is drawn with matplotlib from the merged file read back (`rerun.chunk`), at
the last tick: the same data the viewer shows, not a screenshot of it.

    python docs/recording_figure.py --out /tmp/rec --every 5 --png docs/recording.png
    python docs/recording_figure.py --out /tmp/rec --every 1      # size / time with every belief
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from scipy.sparse import triu

from ir2swarm.config import Config
from ir2swarm.eval.episode import exchange, views
from ir2swarm.maps import generate
from ir2swarm.planners import make_planner
from ir2swarm.recording import Recorder, merge_recordings, send_default_blueprint, verify_recording
from ir2swarm.sim import Simulator


def graph_layers(planner, position):
    """(node_xy, edges, route) of a graph planner's current combined graph."""
    g = planner.graph.combined
    upper = triu(g.adjacency).tocoo()
    route = [tuple(int(v) for v in position)] + [tuple(p) for p in planner.route]
    return g.xy, np.stack([upper.row, upper.col], axis=1), route


def surplus_layer(planner, view):
    """Graph path to the teammate this robot holds the most map for (the map-surplus idea)."""
    if not view.teammates:
        return []
    k, rec = max(view.teammates.items(), key=lambda kv: view.belief.free_cells - kv[1].explored_cells)
    path, _ = planner.graph.shortest_path(view.position, rec.position)
    return path


def record_run(out: Path, *, kind="hybrid", seed=0, robots=4, ticks=120, every=5, graph_every=5,
               run_id="demo") -> dict:
    cfg = Config()
    cfg.sim.n_robots = robots
    gt = generate(kind, seed)
    sim = Simulator(cfg.sim, cfg.comms)
    info = sim.reset(gt, seed=seed)
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(robots)]
    planners = [make_planner("nearest", i, robots, gt.shape, cfg.planner, rngs[i], graph=cfg.graph)
                for i in range(robots)]
    files = [out / "world.rrd"] + [out / f"robot-{i}.rrd" for i in range(robots)]
    world = Recorder(run_id, "world", files[0], every=every, graph_every=graph_every)
    bots = [Recorder(run_id, f"robot-{i}", files[i + 1], every=every, graph_every=graph_every)
            for i in range(robots)]
    send_default_blueprint(world, robots)
    world.ground_truth(gt)
    log_s, tick = [], 0
    while not (info.done or info.truncated) and tick < ticks:
        exchange(planners, info)
        decided = [(p.decide(v), v) for p, v in zip(planners, views(sim, info))]
        # the layers first (graph exports, surplus paths are the planner's work), then time the logging
        strength = sim.model.received_power(gt.free, sim.positions()) if hasattr(sim.model, "received_power") else None
        layers = [(graph_layers(p, v.position), surplus_layer(p, v)) for p, (_, v) in zip(planners, decided)]
        t0 = time.perf_counter()
        world.set_tick(tick)
        world.links(sim.positions(), info.links, strength)
        for r, (rec, (graph, surplus)) in enumerate(zip(bots, layers)):
            world.trajectory(r, sim.robots[r].position)
            rec.set_tick(tick)
            rec.robot_belief(r, sim.robots[r].belief.grid)
            rec.robot_graph(r, *graph)
            rec.surplus_path(r, surplus)
            rec.scalars(r, explored=100.0 * info.explored[r], distance=sim.robots[r].distance,
                        bytes_sent=float(info.bytes_sent) / robots)
        if tick % 20 == 0:
            world.text(f"tick {tick}: explored {min(info.explored):.0%} (least robot)")
        log_s.append(time.perf_counter() - t0)
        info = sim.step([d.target for d, _ in decided], [d.intent for d, _ in decided])
        tick += 1
    world.text(f"finished after {tick} ticks", level="INFO")
    t0 = time.perf_counter()
    for rec in [world, *bots]:
        rec.close()
    close_s = time.perf_counter() - t0
    merged = merge_recordings(files, out / "recording.rrd")
    verify_recording(merged)
    return {"ticks": tick, "log_ms_per_tick": 1e3 * float(np.median(log_s)), "close_s": close_s,
            "files_bytes": sum(f.stat().st_size for f in files), "merged_bytes": merged.stat().st_size,
            "merged": merged, "gt": gt}


# -- reading the recording back -------------------------------------------------------------------
def latest(path: Path, tick: int) -> dict[str, dict]:
    """Entity -> {component: value} as of `tick`, each component's newest row at or before it (static
    rows, such as the style logged once, count as older than any tick)."""
    from rerun.chunk import RrdReader

    best: dict[str, dict[str, tuple[float, object]]] = {}
    for chunk in RrdReader(path).stream():
        rb = chunk.to_record_batch()
        columns = {name: rb.column(name).to_pylist() for name in rb.schema.names if ":" in name}
        ticks = rb.column("tick").to_pylist() if "tick" in rb.schema.names else [None] * chunk.num_rows
        entity = best.setdefault(chunk.entity_path.lstrip("/"), {})
        for row, t in enumerate(ticks):
            t = -np.inf if t is None else t
            if t > tick:
                continue
            for name, values in columns.items():
                if values[row] is not None and t >= entity.get(name, (-np.inf - 1, None))[0]:
                    entity[name] = (t, values[row])
    return {e: {k: v for k, (_, v) in comps.items()} for e, comps in best.items()}


def image_of(entry: dict) -> np.ndarray:
    (fmt,), (buffer,) = entry["SegmentationImage:format"], entry["SegmentationImage:buffer"]
    return np.asarray(buffer, np.uint8).reshape(fmt["height"], fmt["width"])


def draw(path: Path, tick: int, png: Path, robots: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    from ir2swarm.recording import _CLASSES

    data = latest(path, tick)
    cmap = ListedColormap([np.array(c) / 255 for _, _, c in _CLASSES])

    def strips(ax, entity, default="#888", lw=1.0, z=2):
        e = data.get(entity)
        if not e:
            return
        colours = e.get("LineStrips2D:colors")
        for k, strip in enumerate(e["LineStrips2D:strips"]):
            xy = np.asarray(strip)
            c = default if not colours else "#%06x" % (colours[min(k, len(colours) - 1)] >> 8)
            ax.plot(xy[:, 0], xy[:, 1], color=c, lw=lw, zorder=z)

    def points(ax, entity, s=6, z=3):
        e = data.get(entity)
        if e:
            xy = np.asarray(e["Points2D:positions"])
            colours = e.get("Points2D:colors") or [0x888888FF]
            ax.scatter(xy[:, 0], xy[:, 1], s=s, color="#%06x" % (colours[0] >> 8), zorder=z, linewidths=0)

    height, width = image_of(data["world/map"]).shape
    cols = (robots + 1) // 2
    fig = plt.figure(figsize=(3.2 * (2 + cols), 6.6), dpi=80)
    grid = fig.add_gridspec(2, 2 + cols)
    ax = fig.add_subplot(grid[:, :2])
    axes = [ax]
    ax.imshow(image_of(data["world/map"]), cmap=cmap, vmin=0, vmax=2)
    strips(ax, "world/links", lw=2.2, z=4)
    for r in range(robots):
        strips(ax, f"world/robots/{r}/trajectory", lw=1.2, z=3)
        points(ax, f"world/robots/{r}/pose", s=40, z=5)
    ax.set_title("world: ground truth, links (red weak .. green strong), trajectories", fontsize=9)
    for r in range(robots):
        ax = fig.add_subplot(grid[r % 2, 2 + r // 2])
        axes.append(ax)
        ax.imshow(image_of(data[f"robots/{r}/belief"]), cmap=cmap, vmin=0, vmax=2)
        strips(ax, f"robots/{r}/graph/edges", lw=0.3, z=2)
        points(ax, f"robots/{r}/graph/nodes", s=3, z=3)
        strips(ax, f"robots/{r}/surplus", lw=1.4, z=4)
        strips(ax, f"robots/{r}/route", lw=1.8, z=5)
        points(ax, f"world/robots/{r}/pose", s=22, z=6)
        ax.set_title(f"robot {r}: belief, graph, route, surplus path", fontsize=8)
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_xlim(0, width)
        ax.set_ylim(height, 0)
    fig.suptitle(f"{path.name} at tick {tick} (drawn with matplotlib from the recording's data)", fontsize=10)
    fig.tight_layout()
    fig.savefig(png, dpi=80)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--kind", default="hybrid")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robots", type=int, default=4)
    ap.add_argument("--ticks", type=int, default=120)
    ap.add_argument("--every", type=int, default=5)
    ap.add_argument("--graph-every", type=int, default=5)
    ap.add_argument("--png", type=Path)
    ap.add_argument("--png-tick", type=int, help="tick to draw (default: the last)")
    ap.add_argument("--draw-only", action="store_true", help="draw OUT/recording.rrd as it is, record nothing")
    a = ap.parse_args()
    if a.draw_only:
        if a.png is None:
            ap.error("--draw-only needs --png")
        draw(a.out / "recording.rrd", a.png_tick if a.png_tick is not None else 10**9, a.png, a.robots)
        return
    res = record_run(a.out, kind=a.kind, seed=a.seed, robots=a.robots, ticks=a.ticks, every=a.every,
                     graph_every=a.graph_every)
    print(f"{res['ticks']} ticks, every={a.every}, graph_every={a.graph_every}: "
          f"logging {res['log_ms_per_tick']:.2f} ms/tick (median, all recorders), "
          f"close {res['close_s']:.2f} s, files {res['files_bytes'] / 1e6:.2f} MB, "
          f"merged {res['merged_bytes'] / 1e6:.2f} MB")
    if a.png:
        draw(res["merged"], a.png_tick if a.png_tick is not None else res["ticks"] - 1, a.png, a.robots)
        print(f"wrote {a.png} ({a.png.stat().st_size / 1e3:.0f} KB)")


if __name__ == "__main__":
    main()
