"""lightcuts.distributed on an in-process Ray cluster (ray.init(num_cpus=2)): a byte-identical
distributed cache, batches equal to sequential renders, resume, and a worker killed mid-batch."""

import json
import os
import signal
import threading
import time

import pytest

import lightcuts
from conftest import SCENE

ray = pytest.importorskip("ray")
from lightcuts import distributed  # noqa: E402

SET = dict(width=96, height=64, spp=1, indirect=2000, seed=5)


@pytest.fixture(scope="module", autouse=True)
def cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=200 * 2**20)
    yield
    ray.shutdown()


def combos():
    """9 combinations: socket fillings and wall colours."""
    out = [{"sockets": {"short": a, "tall": b}} for a, b in [("empty", "empty"), ("lamp", "block"),
           ("block", "board"), ("board", "empty"), ("lamp", "empty"), ("empty", "board")]]
    out += [{"sockets": {"short": "lamp"}, "kd": {"white": rgb}} for rgb in [(0.6, 0.5, 0.4), (0.2, 0.3, 0.8)]]
    out.append({"name": "green walls", "sockets": {"tall": "block"}, "kd": {"red": (0.1, 0.7, 0.1)}})
    return out


def sequential(tmp, method, combos, cache=None, **settings):
    """The images of one in-process session, one after another, as files."""
    s = lightcuts.Session(SCENE, cache=cache, **settings)
    files = {}
    for c in combos:
        cid = distributed.combination_id(distributed._normalise(c))
        img = s.render(method, sockets=c.get("sockets"), kd=c.get("kd"))
        p = os.path.join(tmp, cid + ".exr")
        lightcuts.write_image(p, img)
        files[cid] = p
    return files


def read(p):
    with open(p, "rb") as f:
        return f.read()


def test_distributed_precompute_is_byte_identical_and_resumes(tmp_path):
    single = tmp_path / "single"
    lightcuts.Session(SCENE, **SET).precompute(single)
    st = distributed.precompute(SCENE, tmp_path / "dist", tiles=3, **SET)
    assert st["tasks"] == 3 and st["resumed_tasks"] == 0
    assert read(tmp_path / "dist" / "precomputed.lcpc") == read(single / "precomputed.lcpc")
    assert not (tmp_path / "dist" / "parts").exists()

    # interrupted after its first finished task: the rerun redoes only the others
    def stop(done, total):
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        distributed.precompute(SCENE, tmp_path / "again", tiles=6, progress=stop, **SET)
    assert not (tmp_path / "again" / "precomputed.lcpc").exists()
    st = distributed.precompute(SCENE, tmp_path / "again", tiles=6, **SET)
    assert st["tasks"] == 6 and st["resumed_tasks"] >= 1
    assert read(tmp_path / "again" / "precomputed.lcpc") == read(single / "precomputed.lcpc")


def test_batch_equals_sequential_renders_and_resumes(tmp_path):
    cs = combos()
    m = distributed.render_batch(SCENE, cs, tmp_path / "out", method="mdlc", workers=2, **SET)
    assert m["rendered"] == len(cs) >= 8 and len(m["images"]) == len(cs)
    ref = sequential(str(tmp_path), "mdlc", cs, **SET)
    for e in m["images"]:
        assert read(tmp_path / "out" / e["file"]) == read(ref[e["id"]]), e["id"]
    assert len({e["pid"] for e in m["images"]}) == 2  # both actors rendered
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert [e["id"] for e in manifest["images"]] == list(ref)
    # resume: two images lost, a restarted batch renders only those
    for e in m["images"][:2]:
        os.remove(tmp_path / "out" / e["file"])
    m2 = distributed.render_batch(SCENE, cs, tmp_path / "out", method="mdlc", workers=2, **SET)
    assert m2["rendered"] == 2 and m2["resumed"] == len(cs) - 2
    for e in m2["images"]:
        assert read(tmp_path / "out" / e["file"]) == read(ref[e["id"]])


def test_pmdlc_batch_of_all_combinations(tmp_path):
    small = dict(SET, width=48, height=32)
    distributed.precompute(SCENE, tmp_path / "k", tiles=2, **small)
    m = distributed.render_batch(SCENE, "all", tmp_path / "out", cache=tmp_path / "k", workers=2, **small)
    s = lightcuts.Session(SCENE)
    assert len(m["images"]) == 4 * 3 == m["rendered"]
    assert m["method"] == "pmdlc"
    ref = sequential(str(tmp_path), "pmdlc", distributed.all_combinations(s), cache=tmp_path / "k", **small)
    for e in m["images"]:
        assert read(tmp_path / "out" / e["file"]) == read(ref[e["id"]])


def test_killed_worker_mid_batch_loses_nothing(tmp_path):
    cs = combos()
    heavy = dict(SET, spp=4, indirect=20000)
    out = tmp_path / "out"
    killed = []

    def kill_one(actors):
        pid = ray.get(actors[0].pid.remote())

        def later():
            deadline = time.time() + 60
            while time.time() < deadline:  # after the first image is written
                if any(f.endswith(".exr") for f in os.listdir(out)):
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                    return
                time.sleep(0.02)

        threading.Thread(target=later, daemon=True).start()

    m = distributed.render_batch(SCENE, cs, out, method="mdlc", workers=2, on_actors=kill_one, **heavy)
    assert killed, "no worker was killed"
    ids = [e["id"] for e in m["images"]]
    assert len(ids) == len(set(ids)) == len(cs)
    files = sorted(f for f in os.listdir(out) if f.endswith(".exr"))
    assert files == sorted(e["file"] for e in m["images"])
    assert not [f for f in os.listdir(out) if ".tmp" in f]
    ref = sequential(str(tmp_path), "mdlc", cs, **heavy)
    for e in m["images"]:
        assert read(out / e["file"]) == read(ref[e["id"]])
    # the killed worker's render was redone by a restarted or another actor
    assert killed[0] not in {e["pid"] for e in m["images"][-3:]} or any(e["attempts"] > 1 for e in m["images"])


def test_cli_entry_points(tmp_path):
    combos_file = tmp_path / "c.json"
    combos_file.write_text(json.dumps(combos()[:3]))
    args = ["--width", "32", "--height", "24", "--spp", "1", "--indirect", "1000"]
    assert distributed.main(["precompute", SCENE, "--cache", str(tmp_path / "k"), "--tiles", "2", *args]) == 0
    assert (tmp_path / "k" / "precomputed.lcpc").exists()
    assert distributed.main(["batch", SCENE, "--out", str(tmp_path / "o"), "--combinations", str(combos_file),
                             "--cache", str(tmp_path / "k"), "--format", "png", *args]) == 0
    m = json.loads((tmp_path / "o" / "manifest.json").read_text())
    assert len(m["images"]) == 3 and all(e["file"].endswith(".png") for e in m["images"])
    # bad input: exit 2 with the library's message
    assert distributed.main(["batch", SCENE, "--out", str(tmp_path / "p"), "--combinations", "all",
                             "--cache", str(tmp_path / "missing"), *args]) == 2
