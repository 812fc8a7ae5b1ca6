"""What a scene file may read (radiosity.io.confine)."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest

from radiosity.errors import SceneError
from radiosity.io.confine import (
    FileAccessError,
    read_limited,
    read_whole,
    resolve_reference,
)


@pytest.fixture
def scene_dir(tmp_path):
    root = tmp_path / "scene"
    (root / "sub").mkdir(parents=True)
    (root / "buf.bin").write_bytes(b"0123456789")
    (root / "sub" / "in sub.bin").write_bytes(b"abc")
    (tmp_path / "secret.txt").write_text("root:x:0:0")
    return root


def test_inside_references_resolve(scene_dir):
    assert resolve_reference(scene_dir, "buf.bin") == (scene_dir / "buf.bin").resolve()
    assert resolve_reference(scene_dir, "sub/in%20sub.bin") == \
        (scene_dir / "sub" / "in sub.bin").resolve()
    assert resolve_reference(scene_dir, "sub/../buf.bin") == (scene_dir / "buf.bin").resolve()
    assert resolve_reference(scene_dir, str(scene_dir / "buf.bin")) == \
        (scene_dir / "buf.bin").resolve()
    # verbatim for OBJ: a literal % stays
    assert resolve_reference(scene_dir, "a%20b", percent_decode=False).name == "a%20b"


@pytest.mark.parametrize("ref", ["../secret.txt", "../../etc/passwd", "/etc/passwd",
                                 "%2e%2e/secret.txt", "%2E%2E%2Fsecret.txt",
                                 "sub/../../secret.txt", "link", "sub/../link"])
def test_outside_references_are_refused(scene_dir, ref):
    (scene_dir / "link").symlink_to(scene_dir.parent / "secret.txt")
    with pytest.raises(FileAccessError) as info:
        resolve_reference(scene_dir, ref, what="buffers[0] URI")
    msg = str(info.value)
    assert "\n" not in msg and repr(ref) in msg and "outside" in msg
    assert "--allow-outside-files" in msg
    assert isinstance(info.value, SceneError)
    assert resolve_reference(scene_dir, ref, allow_outside=True).is_absolute()


def test_symlink_inside_is_fine(scene_dir):
    (scene_dir / "alias.bin").symlink_to(scene_dir / "buf.bin")
    assert resolve_reference(scene_dir, "alias.bin") == (scene_dir / "buf.bin").resolve()


@pytest.mark.parametrize("ref", ["", "a\0b", "a%00b", "%ff%fe"])
def test_bad_references(scene_dir, ref):
    with pytest.raises(FileAccessError):
        resolve_reference(scene_dir, ref)


def test_read_limited_reads_at_most_declared(scene_dir):
    assert read_limited(scene_dir / "buf.bin", 4) == b"0123"
    assert read_limited(scene_dir / "buf.bin", 10) == b"0123456789"
    assert read_limited(scene_dir / "buf.bin", 0) == b""
    with pytest.raises(FileAccessError, match="declares 11 bytes but .* holds only 10"):
        read_limited(scene_dir / "buf.bin", 11)
    with pytest.raises(FileAccessError, match="no such file"):
        read_limited(scene_dir / "nope.bin", 1)
    with pytest.raises(FileAccessError, match="folder"):
        read_limited(scene_dir / "sub", 1)


def _finishes(fn, timeout=5.0):
    """fn()'s exception, run in a thread that must end within ``timeout`` seconds."""
    box = {}

    def run():
        try:
            fn()
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            box["exc"] = exc

    thread = threading.Thread(target=run, daemon=True)
    start = time.perf_counter()
    thread.start()
    thread.join(timeout)
    assert not thread.is_alive(), "blocked"
    return box.get("exc"), time.perf_counter() - start


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_fifo_is_refused_without_blocking(scene_dir):
    os.mkfifo(scene_dir / "pipe")
    for fn in (lambda: read_limited(scene_dir / "pipe", 10),
               lambda: read_whole(scene_dir / "pipe", max_bytes=10)):
        exc, seconds = _finishes(fn)
        assert isinstance(exc, FileAccessError) and "FIFO" in str(exc)
        assert seconds < 1


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero")
def test_devices_are_refused():
    exc, seconds = _finishes(lambda: read_limited("/dev/zero", 1 << 40))
    assert isinstance(exc, FileAccessError) and "device" in str(exc)
    assert seconds < 1


def test_read_whole_bounds_the_size(scene_dir):
    assert read_whole(scene_dir / "buf.bin", max_bytes=10) == b"0123456789"
    with pytest.raises(FileAccessError, match="more than the 9"):
        read_whole(scene_dir / "buf.bin", max_bytes=9)


def _swap_before_open(monkeypatch, target: Path, swap):
    """Call ``swap()`` just before ``os.open`` opens ``target`` (a check-then-open race)."""
    real_open = os.open
    resolved = os.path.realpath(target)

    def racing_open(path, flags, *args, **kwargs):
        if os.fspath(path) == resolved:
            swap()
        return real_open(path, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", racing_open)


@pytest.mark.skipif(not hasattr(os, "O_NOFOLLOW"), reason="no O_NOFOLLOW here")
@pytest.mark.parametrize("reader", [lambda p: read_limited(p, 5),
                                    lambda p: read_whole(p, max_bytes=100)])
def test_symlink_swapped_in_after_the_check_is_not_followed(scene_dir, monkeypatch, reader):
    target = scene_dir / "buf.bin"
    secret = scene_dir.parent / "secret.txt"

    def swap():
        target.unlink()
        target.symlink_to(secret)

    _swap_before_open(monkeypatch, target, swap)
    with pytest.raises(FileAccessError, match="symbolic link") as info:
        reader(target)
    assert "\n" not in str(info.value) and "root:x" not in str(info.value)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_fifo_swapped_in_after_the_check_is_refused_on_the_descriptor(scene_dir, monkeypatch):
    target = scene_dir / "buf.bin"

    def swap():
        target.unlink()
        os.mkfifo(target)

    _swap_before_open(monkeypatch, target, swap)
    exc, seconds = _finishes(lambda: read_whole(target, max_bytes=100))
    assert isinstance(exc, FileAccessError) and "FIFO" in str(exc)
    assert seconds < 1


def test_a_symlinked_scene_file_itself_is_still_read(scene_dir):
    # the path handed in may be a link (the user's own choice): it is resolved, then opened
    (scene_dir / "alias.bin").symlink_to(scene_dir / "buf.bin")
    assert read_whole(scene_dir / "alias.bin", max_bytes=100) == b"0123456789"
    assert read_limited(scene_dir / "alias.bin", 3) == b"012"
