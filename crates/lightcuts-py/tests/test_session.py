"""The Python API over the session: every method, numpy shapes, the CLI's pixels, errors, cancellation."""

import json
import os
import signal
import threading
import time

import numpy as np
import pytest

import lightcuts
from conftest import SCENE, SMALL


@pytest.fixture(scope="module")
def session():
    return lightcuts.Session(SCENE, **SMALL)


def test_sockets_and_materials(session):
    assert session.sockets["short"][0] == "empty"
    assert "lamp" in session.sockets["short"] and "tall" in session.sockets
    m = session.materials
    assert set(m) >= {"white", "red", "green"}
    assert all(len(v) == 3 for v in m.values())


@pytest.mark.parametrize("method", ["brute", "lightcuts", "mdlc", "hybrid"])
def test_every_method_shapes_and_dtypes(method):
    s = lightcuts.Session(SCENE, width=24, height=16, spp=1, indirect=500, seed=3)
    img = s.render(method=method, sockets={"tall": "block"})
    assert img.rgb.shape == (16, 24, 3) and img.rgb.dtype == np.float32
    assert img.cut_size.shape == (16, 24) and img.cut_size.dtype == np.float32
    assert img.rgb.flags.writeable and np.isfinite(img.rgb).all()
    assert img.rgb.mean() > 0.01
    assert img.stats["method"] == method and img.stats["width"] == 24
    assert img.stats["sockets"] and (img.cut_size >= 0).all() and img.cut_size.max() > 0


def test_pmdlc_through_python(tmp_path):
    s = lightcuts.Session(SCENE, **SMALL)
    st = s.precompute(tmp_path / "k")
    assert (tmp_path / "k" / "precomputed.lcpc").stat().st_size == st["cache_bytes"] > 0
    img = s.render(method="pmdlc", sockets={"short": "lamp"})
    assert img.stats["method"] == "pmdlc" and "OpenCache" in img.ran
    again = s.render(method="pmdlc", sockets={"short": "block"})
    assert "OpenCache" not in again.ran  # the cache stays open
    # a new session opened on the cache directory renders the same image
    s2 = lightcuts.Session(SCENE, cache=tmp_path / "k", **SMALL)
    assert np.array_equal(s2.render(method="pmdlc", sockets={"short": "lamp"}).rgb, img.rgb)
    # the pmdlc image agrees with a from-scratch MDLC render of the filling within a few percent
    ref = s.render(method="mdlc", sockets={"short": "lamp"}).rgb
    assert abs(img.rgb.mean() / ref.mean() - 1) < 0.05


def test_rerender_redoes_only_what_changed(session):
    session.render(method="mdlc", sockets={"tall": "block"})
    img = session.render(method="mdlc", sockets={"tall": "block"}, error=0.05)
    assert img.ran == ["Pixels"]
    img = session.render(method="mdlc", sockets={"tall": "block"}, kd={"white": (0.5, 0.5, 0.5)})
    assert "Lights" in img.ran and "Accel" not in img.ran


def test_kept_results_answer_a_request_made_again():
    s = lightcuts.Session(SCENE, width=24, height=16, spp=1, indirect=300, seed=5)
    s.keep_results(2)
    a = s.render(method="mdlc", sockets={"tall": "block"})
    b = s.render(method="mdlc", sockets={"tall": "board"})
    again = s.render(method="mdlc", sockets={"tall": "block"})
    assert again.stats.get("reused") is True and again.ran == []
    assert np.array_equal(again.rgb, a.rgb) and not np.array_equal(b.rgb, a.rgb)
    assert "reused" not in a.stats  # written only when true
    plain = lightcuts.Session(SCENE, width=24, height=16, spp=1, indirect=300, seed=5)
    plain.render(method="mdlc", sockets={"tall": "block"})
    assert plain.render(method="mdlc", sockets={"tall": "block"}).ran == ["Pixels"]


def test_same_pixels_as_the_cli(tmp_path, cli):
    s = lightcuts.Session(SCENE)
    args = dict(width=32, height=24, spp=2, seed=11, indirect=3000)
    img = s.render(method="mdlc", sockets={"short": "lamp"}, kd={"red": (0.2, 0.6, 0.2)}, **args)
    lightcuts.write_image(tmp_path / "py.exr", img)
    stats = tmp_path / "cli.json"
    cli(
        "render", SCENE, "-o", str(tmp_path / "cli.exr"), "--method", "mdlc", "--width", "32", "--height", "24",
        "--spp", "2", "--seed", "11", "--indirect", "3000", "--socket", "short=lamp", "--kd", "red=0.2,0.6,0.2",
        "--stats", str(stats), "--quiet",
    )
    assert (tmp_path / "py.exr").read_bytes() == (tmp_path / "cli.exr").read_bytes()
    cli_stats = json.loads(stats.read_text())
    assert set(cli_stats) == set(img.stats)
    assert cli_stats["render_stats"] == img.stats["render_stats"]


def test_write_image_png_and_array(tmp_path, session):
    img = session.render(method="mdlc")
    img.write(tmp_path / "a.png", exposure=1.0)
    lightcuts.write_image(tmp_path / "b.exr", img.rgb * 2)
    assert (tmp_path / "a.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "b.exr").stat().st_size > 0
    with pytest.raises(lightcuts.LightcutsError, match="extension|format"):
        lightcuts.write_image(tmp_path / "c.bmp", img)
    with pytest.raises(lightcuts.ParameterError):
        lightcuts.write_image(tmp_path / "d.exr", np.zeros((4, 4)))


def test_missing_textures_are_an_error_unless_allowed(tmp_path):
    (tmp_path / "m.mtl").write_text("newmtl t\nKd 1 1 1\nmap_Kd gone.png\n")
    (tmp_path / "m.obj").write_text("mtllib m.mtl\nv -1 -1 0\nv 1 -1 0\nv 0 1 0\nusemtl t\nf 1 2 3\n")
    scene = tmp_path / "s.toml"
    scene.write_text(
        "[camera]\nposition = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n[film]\nwidth = 8\nheight = 8\n"
        '[[mesh]]\nfile = "m.obj"\n[[light]]\ntype = "point"\nposition = [0, 2, 2]\nintensity = 1\n'
    )
    with pytest.raises(lightcuts.SceneError, match="gone.png"):
        lightcuts.Session(scene)
    s = lightcuts.Session(scene, allow_missing_assets=True, indirect=10)
    assert s.render(method="lightcuts").rgb.shape == (8, 8, 3)


def test_errors_carry_the_library_messages(tmp_path, session):
    bad = tmp_path / "bad.toml"
    bad.write_text("[camera\nposition = 1")
    with pytest.raises(lightcuts.SceneError, match="bad.toml"):
        lightcuts.Session(bad)
    with pytest.raises(lightcuts.RenderIOError, match="missing.toml"):
        lightcuts.Session(tmp_path / "missing.toml")
    with pytest.raises(lightcuts.ParameterError, match="unknown built-in scene"):
        lightcuts.Session("builtin:nope")
    with pytest.raises(lightcuts.ParameterError, match="no variant `nope`"):
        session.render(sockets={"tall": "nope"})
    with pytest.raises(lightcuts.ParameterError, match="socket"):
        session.render(sockets={"attic": "block"})
    with pytest.raises(lightcuts.ParameterError, match="method"):
        session.render(method="raytrace")
    with pytest.raises(lightcuts.ParameterError, match="material"):
        session.render(kd={"no-such-material": (0.1, 0.1, 0.1)})
    with pytest.raises(lightcuts.ParameterError):
        session.render(error=2.0)
    with pytest.raises(TypeError, match="unknown setting"):
        session.render(colour=1)
    # a corrupt cache, a cache of other settings, no cache at all
    junk = tmp_path / "junk.lcpc"
    junk.write_bytes(b"not a cache" * 10)
    s = lightcuts.Session(SCENE, cache=junk, **SMALL)
    with pytest.raises(lightcuts.CacheError, match="junk.lcpc"):
        s.render(method="pmdlc")
    s.precompute(tmp_path / "k")
    with pytest.raises(lightcuts.CacheError, match="precomputed.lcpc"):
        s.render(method="pmdlc", spp=3)
    with pytest.raises(lightcuts.ParameterError, match="cache"):
        lightcuts.Session(SCENE).render(method="pmdlc")
    # the session still renders after every error
    assert session.render(method="mdlc").rgb.shape == (32, 32, 3)


def test_progress_callback(session):
    seen = []
    session.render(method="mdlc", spp=1, kd={"white": (0.3, 0.3, 0.3)}, progress=lambda *a: seen.append(a))
    stages = [a[0] for a in seen]
    assert "pixels" in stages and "lights" in stages
    last = [a for a in seen if a[0] == "pixels"][-1]
    assert last[1] == last[2] == 32 * 32
    session.render(method="mdlc", progress=True)  # tqdm or a text line, whichever is there


def test_callback_exception_cancels(session):
    def boom(stage, done, total):
        raise ValueError("stop here")

    with pytest.raises(ValueError, match="stop here"):
        session.render(method="brute", width=64, height=64, progress=boom)
    assert session.render(method="mdlc").rgb.shape == (32, 32, 3)


def _slow():
    # brute force over every light: long enough (seconds) to be interrupted
    return dict(method="brute", width=64, height=64, spp=1, indirect=20000)


def test_ctrl_c_cancels_the_render_and_releases_the_gil():
    s = lightcuts.Session(SCENE)
    ticks = []
    stop = threading.Event()

    def count():  # runs only while the GIL is free
        while not stop.is_set():
            ticks.append(1)
            time.sleep(0.01)

    threading.Thread(target=count, daemon=True).start()
    timer = threading.Timer(1.0, lambda: os.kill(os.getpid(), signal.SIGINT))
    t = time.perf_counter()
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        s.render(**_slow())
    elapsed = time.perf_counter() - t
    stop.set()
    # it stopped soon after the signal, and Python threads ran meanwhile
    assert elapsed < 20
    assert len(ticks) > 20
    # the session is usable afterwards
    full = s.render(**dict(_slow(), width=8, height=8))
    assert full.rgb.shape == (8, 8, 3)


def test_cancel_leaves_no_partial_output(tmp_path):
    s = lightcuts.Session(SCENE)
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        img = s.render(**_slow())
        img.write(tmp_path / "never.exr")
    assert not (tmp_path / "never.exr").exists()
