"""lightcuts.distributed on a two-node Ray cluster started with `ray start`: a head node and a second
worker node, both on 127.0.0.1 with free ports; the driver runs in a separate process."""

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import textwrap
import time

import pytest

pytest.importorskip("ray")

DRIVER = textwrap.dedent(
    """
    import os, sys, ray, lightcuts
    from lightcuts import distributed
    address, tmp = sys.argv[1], sys.argv[2]
    ray.init(address=address, log_to_driver=False)
    deadline = __import__("time").time() + 60
    while len([n for n in ray.nodes() if n["Alive"]]) < 2:
        assert __import__("time").time() < deadline, "the second node never joined"
        __import__("time").sleep(0.5)
    S = "builtin:cornell-sockets"
    SET = dict(width=64, height=48, spp=1, indirect=2000, seed=9)
    lightcuts.Session(S, **SET).precompute(os.path.join(tmp, "single"))
    st = distributed.precompute(S, os.path.join(tmp, "dist"), tiles=4, **SET)
    a = open(os.path.join(tmp, "single", "precomputed.lcpc"), "rb").read()
    b = open(os.path.join(tmp, "dist", "precomputed.lcpc"), "rb").read()
    assert a == b, "distributed cache differs"
    combos = [{"sockets": {"short": x, "tall": y}} for x in ["empty", "lamp", "block", "board"] for y in ["empty", "block"]]
    m = distributed.render_batch(S, combos, os.path.join(tmp, "out"), method="mdlc", workers=2, **SET)
    assert m["rendered"] == 8
    s = lightcuts.Session(S, **SET)
    for c, e in zip(combos, m["images"]):
        p = os.path.join(tmp, "ref.exr")
        lightcuts.write_image(p, s.render("mdlc", sockets=c["sockets"]))
        assert open(p, "rb").read() == open(os.path.join(tmp, "out", e["file"]), "rb").read(), e["id"]
    nodes = {e["node"] for e in m["images"]}
    print("OK", len(m["images"]), "images over", len([n for n in ray.nodes() if n["Alive"]]), "nodes;",
          "pids", len({e["pid"] for e in m["images"]}))
    """
)


def free_ports(n):
    socks, ports = [], []
    for _ in range(n):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        socks.append(s)
        ports.append(s.getsockname()[1])
    for s in socks:
        s.close()
    return ports


def node_ports(head):
    p = free_ports(8)
    args = [
        "--node-ip-address=127.0.0.1",
        f"--node-manager-port={p[0]}",
        f"--object-manager-port={p[1]}",
        f"--dashboard-agent-listen-port={p[2]}",
        f"--dashboard-agent-grpc-port={p[3]}",
        f"--metrics-export-port={p[4]}",
        f"--runtime-env-agent-port={p[5]}",
        f"--min-worker-port={20000 + (p[6] % 20000)}",
        f"--max-worker-port={20000 + (p[6] % 20000) + 40}",
        "--num-cpus=1",
        "--object-store-memory=150000000",
        "--disable-usage-stats",
        "--block",
    ]
    if head:
        args += [f"--ray-client-server-port={p[7]}", "--include-dashboard=false"]
    return args


def wait_for_port(port, timeout=180):
    """Until something accepts connections on 127.0.0.1:`port` (the head's GCS), instead of a fixed
    sleep: the worker and the driver need it up (a driver once hung on "Failed to connect to the
    observability pubsub"; why was not found)."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1):
                return
        except OSError:
            time.sleep(0.5)
    raise AssertionError(f"the head node's GCS never listened on port {port}")


def run_on_cluster(tmp):
    """Start a head and a worker node, run DRIVER against them and stop them; the driver's
    CompletedProcess, or None when it did not finish within its time (the cluster never came up)."""
    ray_bin = shutil.which("ray") or os.path.join(os.path.dirname(sys.executable), "ray")
    gcs = free_ports(1)[0]
    temp = tempfile.mkdtemp(prefix="lcray-", dir="/tmp")  # short: Ray's socket paths
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", RAY_AUTH_MODE="disabled")
    procs = []
    try:
        head = subprocess.Popen(
            [ray_bin, "start", "--head", f"--port={gcs}", f"--temp-dir={temp}", *node_ports(True)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True, env=env,
        )
        procs.append(head)
        address = f"127.0.0.1:{gcs}"
        wait_for_port(gcs)
        time.sleep(8)  # the head's raylet registers after its GCS listens
        worker = subprocess.Popen(
            [ray_bin, "start", f"--address={address}", *node_ports(False)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True, env=env,
        )
        procs.append(worker)
        os.makedirs(tmp, exist_ok=True)
        try:
            return subprocess.run(
                [sys.executable, "-c", DRIVER, address, str(tmp)],
                capture_output=True, text=True, timeout=240, env=env,
            )
        except subprocess.TimeoutExpired as e:
            print("the driver timed out:", (e.stderr or b"")[-2000:])
            return None
    finally:
        for p in reversed(procs):  # each node's process group: the ones this test started
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
        shutil.rmtree(temp, ignore_errors=True)


def test_two_node_cluster(tmp_path):
    # A second cluster when the first never came up: seen once on a CI machine (the driver hung after
    # "Failed to connect to the observability pubsub"); a driver that finishes is never retried.
    r = run_on_cluster(tmp_path / "first") or run_on_cluster(tmp_path / "second")
    assert r is not None, "the driver timed out on two clusters"
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "OK 8 images over 2 nodes" in r.stdout, r.stdout
