"""Scale-out on a Ray cluster: distributed precompute and configurator batches.

* :func:`precompute` — Precomputed MDLC's particle trace and static lights
  (stages a-b) are made once, deterministically from the seed, and shared
  through Ray's object store; the per-pixel cuts (stage c) run as Ray tasks
  over ranges of cache tiles; the driver merges them into one cache that is
  byte-identical to ``Session.precompute``'s.
* :func:`render_batch` — one actor per worker holds an open
  :class:`lightcuts.Session` (scene, BVH, lights, opened cache) and renders
  its share of the combinations; one image per combination and a manifest
  (``manifest.json``: combination -> file, times).

Both resume: finished tile ranges (``cache_dir/parts/``) and images are
written atomically as they arrive, and a restarted call redoes only what is
missing. Ray's task and actor retries cover a killed worker; a combination
whose actor died past its retries is handed to another actor.

The scene files must be reachable at the same path on every node (a shared
file system), or shipped with ``ray.init(runtime_env={"working_dir": ...})``
and named relative to it. See docs/distributed.md.
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import os
import re
import sys
import time
from typing import Dict, Iterable, List, Mapping, Optional, Sequence, Union

import lightcuts
from lightcuts import _settings_json, _kd_list, cache_file

MANIFEST = "manifest.json"
PARTS = "parts"

Combination = Dict[str, object]


def _ray():
    try:
        import ray  # type: ignore
    except ImportError as e:  # pragma: no cover - exercised only without ray
        raise ImportError("lightcuts.distributed needs Ray: pip install 'ray[default]'") from e
    return ray


def _ensure_ray(address: Optional[str] = None) -> None:
    ray = _ray()
    if not ray.is_initialized():
        ray.init(address=address, log_to_driver=False)


def _atomic_write(path: str, data: bytes) -> None:
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


# ---------------------------------------------------------------------------
# Distributed precompute

# One native session (and its tile worker) per worker process and scene.
_WORKER_SESSIONS: Dict[str, "lightcuts._lightcuts.NativeSession"] = {}


def _native(scene: str):
    s = _WORKER_SESSIONS.get(scene)
    if s is None:
        s = _WORKER_SESSIONS[scene] = lightcuts._lightcuts.NativeSession(scene)
    return s


def _tiles_task(scene, settings_json, kd, shared, start, end, threads):
    """Stage (c) over tiles start..end (a Ray task)."""
    return bytes(_native(scene).precompute_tiles(shared, start, end, None, settings_json, kd, threads))


def _prepare_task(scene, settings_json, kd, threads):
    """Stages (a)-(b) (a Ray task)."""
    return bytes(_native(scene).precompute_prepare(None, settings_json, kd, threads))


def tile_ranges(count: int, tasks: int) -> List[tuple]:
    """``count`` tiles split into ``tasks`` contiguous ranges of near-equal size."""
    tasks = max(1, min(tasks, count))
    edges = [count * i // tasks for i in range(tasks + 1)]
    return [(edges[i], edges[i + 1]) for i in range(tasks) if edges[i] < edges[i + 1]]


def precompute(
    scene: Union[str, os.PathLike],
    cache_dir: Union[str, os.PathLike],
    tiles: int = 16,
    *,
    kd: Optional[Mapping[str, Sequence[float]]] = None,
    cpus_per_task: int = 1,
    max_retries: int = 3,
    address: Optional[str] = None,
    progress=None,
    **settings: object,
) -> dict:
    """Precompute ``scene``'s cache on the Ray cluster.

    Args:
        scene: scene file or built-in scene (reachable by every node).
        cache_dir: where ``precomputed.lcpc`` is written (or a ``.lcpc`` path).
        tiles: number of Ray tasks the cache's tiles are split into.
        kd: diffuse edits, as ``Session.precompute``.
        cpus_per_task: CPUs each task reserves and renders with.
        max_retries: Ray retries of a task whose worker died.
        address: Ray cluster address (``None``: the running one, or a local one).
        progress: callable ``(done_tasks, total_tasks)``.
        **settings: render settings (width, height, spp, ...).

    Returns the precomputation's statistics plus ``tasks``, ``resumed_tasks`` and ``seconds``.
    """
    ray = _ray()
    _ensure_ray(address)
    t0 = time.perf_counter()
    scene = os.fspath(scene)
    settings_json = _settings_json(settings)
    kdl = _kd_list(kd)
    path = cache_file(cache_dir)
    out_dir = os.path.dirname(path) or "."
    os.makedirs(out_dir, exist_ok=True)
    # the driver's own session: tile count and the final merge
    driver = lightcuts._lightcuts.NativeSession(scene)
    count = int(driver.tile_count(None, settings_json, kdl))
    prepare = ray.remote(num_cpus=cpus_per_task, max_retries=max_retries)(_prepare_task)
    shared = ray.get(prepare.remote(scene, settings_json, kdl, cpus_per_task))
    shared_ref = ray.put(shared)
    # parts of an interrupted run of the same inputs are kept under a key of them
    key = hashlib.sha256(shared + json.dumps([scene, settings_json, kdl]).encode()).hexdigest()[:16]
    parts_dir = os.path.join(out_dir, PARTS, key)
    os.makedirs(parts_dir, exist_ok=True)
    ranges = tile_ranges(count, tiles)
    task = ray.remote(num_cpus=cpus_per_task, max_retries=max_retries)(_tiles_task)
    parts: Dict[tuple, bytes] = {}
    pending = {}
    for r in ranges:
        p = os.path.join(parts_dir, f"{r[0]}-{r[1]}.part")
        if os.path.exists(p):
            with open(p, "rb") as f:
                parts[r] = f.read()
        else:
            ref = task.remote(scene, settings_json, kdl, shared_ref, r[0], r[1], cpus_per_task)
            pending[ref] = r
    resumed = len(parts)
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            r = pending.pop(ref)
            data = ray.get(ref)
            _atomic_write(os.path.join(parts_dir, f"{r[0]}-{r[1]}.part"), data)
            parts[r] = data
            if progress is not None:
                progress(len(parts), len(ranges))
    stats = json.loads(driver.precompute_merge(path, shared, [parts[r] for r in ranges], None, settings_json, kdl))
    for r in ranges:
        os.remove(os.path.join(parts_dir, f"{r[0]}-{r[1]}.part"))
    os.rmdir(parts_dir)
    try:
        os.rmdir(os.path.join(out_dir, PARTS))
    except OSError:
        pass
    stats.update(tasks=len(ranges), resumed_tasks=resumed, seconds=time.perf_counter() - t0, cache=path)
    return stats


# ---------------------------------------------------------------------------
# Batches


def all_combinations(scene: Union[str, os.PathLike, "lightcuts.Session"]) -> List[Combination]:
    """Every filling of the scene's sockets (the product of their variants)."""
    s = scene if isinstance(scene, lightcuts.Session) else lightcuts.Session(scene)
    sockets = s.sockets
    names = sorted(sockets)
    return [{"sockets": dict(zip(names, choice))} for choice in itertools.product(*(sockets[n] for n in names))]


def _normalise(c: Mapping[str, object]) -> Combination:
    unknown = set(c) - {"name", "sockets", "kd", "settings"}
    if unknown:
        raise ValueError(f"combination {dict(c)!r}: unknown key(s) {', '.join(sorted(unknown))}")
    out: Combination = {
        "sockets": {str(k): str(v) for k, v in dict(c.get("sockets") or {}).items()},
        "kd": {str(k): [float(x) for x in v] for k, v in dict(c.get("kd") or {}).items()},
    }
    if c.get("settings"):
        out["settings"] = dict(c["settings"])  # type: ignore[arg-type]
    if c.get("name"):
        out["name"] = str(c["name"])
    return out


def combination_id(c: Combination) -> str:
    """A stable file-name-safe id: the given name, or the sockets' variants plus a hash."""
    canon = json.dumps({k: c.get(k) for k in ("sockets", "kd", "settings")}, sort_keys=True)
    h = hashlib.sha1(canon.encode()).hexdigest()[:8]
    if c.get("name"):
        base = str(c["name"])
    else:
        base = "-".join(f"{k}={v}" for k, v in sorted(dict(c["sockets"]).items())) or "empty"  # type: ignore[arg-type]
    base = re.sub(r"[^A-Za-z0-9_.=-]+", "_", base)[:80]
    return f"{base}-{h}"


class _Renderer:
    """A Ray actor holding one open session."""

    def __init__(self, scene, cache, method, defaults, threads):
        self.session = lightcuts.Session(scene, cache=cache, threads=threads, **defaults)
        self.method = method

    def pid(self):
        return os.getpid()

    def render(self, combo, path, exposure):
        t = time.perf_counter()
        img = self.session.render(
            self.method, sockets=combo.get("sockets"), kd=combo.get("kd"), **dict(combo.get("settings") or {})
        )
        render_s = time.perf_counter() - t
        if path.endswith(".npy"):
            import io

            import numpy as np

            buf = io.BytesIO()
            np.save(buf, img.rgb)
            _atomic_write(path, buf.getvalue())
        else:
            lightcuts.write_image(path, img, exposure=exposure)
        return {
            "seconds": time.perf_counter() - t,
            "render_s": render_s,
            "ran": img.ran,
            "pid": os.getpid(),
            "node": _node_ip(),
            "cut_mean": img.stats.get("cut_size", {}).get("mean"),
        }


def _node_ip():
    try:
        return _ray().util.get_node_ip_address()
    except Exception:  # pragma: no cover
        return None


def _load_manifest(out_dir: str) -> Dict[str, dict]:
    p = os.path.join(out_dir, MANIFEST)
    if not os.path.exists(p):
        return {}
    with open(p) as f:
        return {e["id"]: e for e in json.load(f)["images"]}


def _write_manifest(out_dir: str, meta: dict, entries: Dict[str, dict], order: List[str]) -> None:
    images = [entries[i] for i in order if i in entries]
    data = dict(meta, images=images)
    _atomic_write(os.path.join(out_dir, MANIFEST), json.dumps(data, indent=2).encode())


def render_batch(
    scene: Union[str, os.PathLike],
    combinations: Union[str, Iterable[Mapping[str, object]]],
    out_dir: Union[str, os.PathLike],
    *,
    cache: Optional[Union[str, os.PathLike]] = None,
    method: Optional[str] = None,
    workers: Optional[int] = None,
    cpus_per_worker: int = 1,
    fmt: str = "exr",
    exposure: float = 0.0,
    max_attempts: int = 3,
    address: Optional[str] = None,
    progress=None,
    on_actors=None,
    **settings: object,
) -> dict:
    """Render every combination with one actor (one open session) per worker.

    Args:
        scene: scene file or built-in scene (reachable by every node).
        combinations: ``"all"`` (every socket filling) or dicts
            ``{"sockets": {socket: variant}, "kd": {material: rgb}, "name": ..., "settings": {...}}``.
        out_dir: one image per combination (``ID.exr``/``.png``/``.npy``) and ``manifest.json``.
        cache: a Precomputed MDLC cache (directory or ``.lcpc``); ``method`` defaults to pmdlc then.
        workers: actors (default: the cluster's CPUs / ``cpus_per_worker``).
        cpus_per_worker: CPUs each actor reserves and renders with.
        fmt: ``"exr"``, ``"png"`` or ``"npy"`` (the linear RGB array).
        max_attempts: renders of a combination before the batch gives up on it.
        address: Ray cluster address.
        progress: callable ``(done, total)``.
        on_actors: callable given the list of actor handles once they started (for tests).
        **settings: render settings for every combination.

    Images already in ``out_dir`` (from an interrupted run) are kept, not
    rendered again. Returns the manifest as a dict (plus ``rendered``, ``resumed``).
    """
    ray = _ray()
    _ensure_ray(address)
    t0 = time.perf_counter()
    scene = os.fspath(scene)
    if fmt not in ("exr", "png", "npy"):
        raise ValueError(f"fmt must be exr, png or npy, not {fmt!r}")
    if isinstance(combinations, str):
        if combinations != "all":
            raise ValueError("combinations: 'all' or a list of combinations")
        combinations = all_combinations(scene)
    combos = [_normalise(c) for c in combinations]
    _settings_json(settings)  # unknown names fail here, not in every actor
    cache_path = None if cache is None else os.path.abspath(cache_file(cache))
    if method is None and cache_path is not None:
        method = "pmdlc"
    out_dir = os.path.abspath(os.fspath(out_dir))
    os.makedirs(out_dir, exist_ok=True)
    ids = [combination_id(c) for c in combos]
    if len(set(ids)) != len(ids):
        raise ValueError("combinations: the same combination is given twice")
    entries = _load_manifest(out_dir)
    meta = {"scene": scene, "method": method, "cache": cache_path, "settings": settings, "format": fmt}
    todo = []
    resumed = 0
    for cid, c in zip(ids, combos):
        f = os.path.join(out_dir, f"{cid}.{fmt}")
        if os.path.exists(f):
            resumed += 1
            entries.setdefault(cid, dict(id=cid, file=os.path.basename(f), resumed=True, **c))
        else:
            entries.pop(cid, None)
            todo.append((cid, c, f))
    _write_manifest(out_dir, meta, entries, ids)
    rendered = 0
    if todo:
        if workers is None:
            workers = max(1, int(ray.cluster_resources().get("CPU", 1) // cpus_per_worker))
        workers = max(1, min(workers, len(todo)))
        actor_cls = ray.remote(num_cpus=cpus_per_worker, max_restarts=2, max_task_retries=2)(_Renderer)
        actors = [
            actor_cls.remote(scene, cache_path, method, dict(settings), cpus_per_worker) for _ in range(workers)
        ]
        if on_actors is not None:
            on_actors(actors)
        queue = list(reversed(todo))
        attempts: Dict[str, int] = {}
        inflight = {}
        idle = list(range(workers))
        errors = []
        while queue or inflight:
            while queue and idle:
                a = idle.pop()
                cid, c, f = queue.pop()
                attempts[cid] = attempts.get(cid, 0) + 1
                inflight[actors[a].render.remote(c, f, exposure)] = (a, cid, c, f)
            done, _ = ray.wait(list(inflight), num_returns=1)
            for ref in done:
                a, cid, c, f = inflight.pop(ref)
                idle.append(a)
                try:
                    info = ray.get(ref)
                except ray.exceptions.RayError as e:
                    if isinstance(e, ray.exceptions.RayTaskError) and not isinstance(
                        e, ray.exceptions.RayActorError
                    ):
                        # the render itself failed (bad socket, ...): not a worker's death
                        errors.append((cid, str(e)))
                        continue
                    if attempts[cid] >= max_attempts:
                        errors.append((cid, str(e)))
                    else:
                        queue.append((cid, c, f))
                    continue
                entries[cid] = dict(id=cid, file=os.path.basename(f), attempts=attempts[cid], **info, **c)
                rendered += 1
                _write_manifest(out_dir, meta, entries, ids)
                if progress is not None:
                    progress(len(entries), len(ids))
        for a in actors:
            ray.kill(a)
        if errors:
            raise lightcuts.LightcutsError(
                "batch: " + "; ".join(f"{cid}: {msg.splitlines()[-1] if msg else msg}" for cid, msg in errors)
            )
    manifest = dict(meta, images=[entries[i] for i in ids])
    manifest.update(rendered=rendered, resumed=resumed, seconds=time.perf_counter() - t0)
    return manifest


# ---------------------------------------------------------------------------
# lightcuts-ray


def _settings_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--width", type=int)
    p.add_argument("--height", type=int)
    p.add_argument("--spp", type=int)
    p.add_argument("--indirect", type=int)
    p.add_argument("--error", type=float)
    p.add_argument("--max-cut", type=int, dest="max_cut")
    p.add_argument("--seed", type=int)
    p.add_argument("--area-samples", type=int, dest="area_samples")
    p.add_argument("--clamp", type=float)
    p.add_argument("--env-lights", type=int, dest="env_lights")
    p.add_argument("--specular-depth", type=int, dest="specular_depth")
    p.add_argument("--fast-rays", action="store_true", dest="fast_rays")
    p.add_argument(
        "--no-clamp-compensation",
        action="store_true",
        dest="no_clamp_compensation",
        help="leave out the clamp's bias compensation",
    )
    p.add_argument("--address", help="Ray cluster address (default: the running cluster, else a local one)")


def _settings_of(a: argparse.Namespace) -> dict:
    return {k: getattr(a, k) for k in lightcuts.SETTINGS if getattr(a, k) not in (None, False)}


def main(argv: Optional[List[str]] = None) -> int:
    """``lightcuts-ray precompute|batch``."""
    ap = argparse.ArgumentParser(prog="lightcuts-ray", description="lightcuts on a Ray cluster")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("precompute", help="distributed Precomputed MDLC precompute")
    p.add_argument("scene")
    p.add_argument("--cache", required=True, help="cache directory (precomputed.lcpc) or .lcpc file")
    p.add_argument("--tiles", type=int, default=16, help="Ray tasks the cache's tiles are split into")
    p.add_argument("--cpus-per-task", type=int, default=1)
    _settings_args(p)
    b = sub.add_parser("batch", help="render every combination, one actor per worker")
    b.add_argument("scene")
    b.add_argument("--out", required=True, help="output directory (images and manifest.json)")
    b.add_argument("--combinations", default="all", help="'all' or a JSON file: a list of combinations")
    b.add_argument("--cache", help="Precomputed MDLC cache (method pmdlc)")
    b.add_argument("--method")
    b.add_argument("--workers", type=int)
    b.add_argument("--cpus-per-worker", type=int, default=1)
    b.add_argument("--format", default="exr", choices=["exr", "png", "npy"])
    b.add_argument("--exposure", type=float, default=0.0)
    _settings_args(b)
    a = ap.parse_args(argv)
    try:
        if a.cmd == "precompute":
            st = precompute(
                a.scene,
                a.cache,
                tiles=a.tiles,
                cpus_per_task=a.cpus_per_task,
                address=a.address,
                progress=lambda d, n: print(f"tiles: {d}/{n} tasks", file=sys.stderr),
                **_settings_of(a),
            )
            print(json.dumps(st, indent=2))
        else:
            if a.combinations == "all":
                combos: Union[str, list] = "all"
            else:
                with open(a.combinations) as f:
                    combos = json.load(f)
            m = render_batch(
                a.scene,
                combos,
                a.out,
                cache=a.cache,
                method=a.method,
                workers=a.workers,
                cpus_per_worker=a.cpus_per_worker,
                fmt=a.format,
                exposure=a.exposure,
                address=a.address,
                progress=lambda d, n: print(f"images: {d}/{n}", file=sys.stderr),
                **_settings_of(a),
            )
            print(
                json.dumps(
                    {k: m[k] for k in ("rendered", "resumed", "seconds")} | {"manifest": os.path.join(a.out, MANIFEST)}
                )
            )
    except (lightcuts.LightcutsError, OSError, ValueError) as e:
        print(f"lightcuts-ray: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
