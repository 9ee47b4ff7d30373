"""Outputs never destroy what is not vizlf's (issue 13, class 1).

vizlf replaces only what it can prove it wrote: a field directory (its own
layout, :func:`vizlf.store.is_field_directory`) or a regular file it is
asked to write.  A directory that is not a field, a socket, a block device
and an input of the command are refused in one line before any work; ``-``,
``/dev/stdout``, character devices and FIFOs are written directly; a symlink
is followed to the file it names and stays a link.
"""

from __future__ import annotations

import json
import os
import socket
import stat
import threading

import pytest

from vizlf import _io, store
from vizlf.errors import OutputError
from vizlf.cli import main

PNG = b"\x89PNG\r\n\x1a\n"
JPEG = b"\xff\xd8\xff"


def cli(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, [ln for ln in err.splitlines() if ln.strip()]


def assert_refused(result, *fragments):
    code, _, err = result
    assert code == 2 and len(err) == 1 and err[0].startswith("vizlf: error: "), err
    for frag in fragments:
        assert frag in err[0], (frag, err[0])


@pytest.fixture
def notes_dir(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    (d / "notes.txt").write_text("keep")
    return d


@pytest.mark.parametrize("args", [
    ["build", "--rebuild"],
    ["build"],
    ["build", "--field", "lightfield", "--rebuild"],
])
def test_a_directory_that_is_not_a_field_is_never_replaced(capsys, small_scene_path,
                                                            notes_dir, args):
    result = cli(capsys, args[0], small_scene_path, "--out", notes_dir, *args[1:])
    assert_refused(result, str(notes_dir), "not a vizlf field")
    assert sorted(p.name for p in notes_dir.parent.iterdir()) == ["d"]
    assert (notes_dir / "notes.txt").read_text() == "keep"


def test_relight_lf_field_that_is_not_a_field_is_never_replaced(capsys, small_scene_path,
                                                                  notes_dir, tmp_path):
    result = cli(capsys, "render", small_scene_path, "--mode", "relight", "--size", "8x8",
                 "--lf-field", notes_dir, "--rebuild", "--out", tmp_path / "x.png")
    assert_refused(result, str(notes_dir), "not a vizlf field")
    assert (notes_dir / "notes.txt").read_text() == "keep"
    assert not (tmp_path / "x.png").exists()


def test_a_regular_file_is_not_turned_into_a_field(capsys, small_scene_path, tmp_path):
    f = tmp_path / "f.txt"
    f.write_text("keep")
    assert_refused(cli(capsys, "build", small_scene_path, "--out", f),
                   str(f), "is a regular file, not a vizlf field")
    assert f.read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]  # nothing hidden


def test_a_device_is_not_a_field_output(capsys, small_scene_path):
    assert_refused(cli(capsys, "build", small_scene_path, "--out", "/dev/null"),
                   "/dev/null: is a character device, not a vizlf field")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_the_current_directory_as_field_output_is_one_line(capsys, small_scene_path,
                                                           tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "keep.txt").write_text("keep")
    assert_refused(cli(capsys, "build", small_scene_path, "--out", ".", "--rebuild"),
                   "not a vizlf field")
    assert (tmp_path / "keep.txt").read_text() == "keep"


def test_a_vizlf_field_is_replaced_on_rebuild(capsys, small_scene_path, tmp_path):
    out = tmp_path / "f.zarr"
    assert cli(capsys, "build", small_scene_path, "--out", out)[0] == 0
    assert store.is_field_directory(out)
    code, stdout, _ = cli(capsys, "build", small_scene_path, "--out", out, "--rebuild")
    assert code == 0 and "built in" in stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.zarr"]


def render(capsys, scene, out, *extra):
    return cli(capsys, "render", scene, "--size", "8x8", "--out", out, *extra)


def test_devices_are_written_directly_not_replaced(capsys, small_scene_path):
    code, _, err = render(capsys, small_scene_path, "/dev/null")
    assert code == 0, err
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


@pytest.mark.parametrize("name", ["-", "/dev/stdout"])
def test_json_to_stdout_prints(capfdbinary, small_scene_path, tmp_path, name):
    code = main(["render", str(small_scene_path), "--size", "8x8",
                 "--out", str(tmp_path / "x.png"), "--json", name])
    out = capfdbinary.readouterr().out.decode()
    assert code == 0
    stats = json.loads(out[out.index("{\n"):])
    assert stats["mode"] == "full"


def test_a_symlink_is_followed_and_kept(capsys, small_scene_path, tmp_path):
    real = tmp_path / "real.png"
    real.write_bytes(b"old")
    link = tmp_path / "link.png"
    link.symlink_to(real)
    code, _, err = render(capsys, small_scene_path, link)
    assert code == 0, err
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_bytes().startswith(PNG)


def test_a_fifo_is_written_directly(capsys, small_scene_path, tmp_path):
    fifo = tmp_path / "pipe.png"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(open(fifo, "rb").read()))
    reader.start()
    code, _, err = render(capsys, small_scene_path, fifo)
    reader.join(timeout=60)
    assert code == 0, err
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert got and got[0].startswith(PNG)


def test_a_socket_is_refused(capsys, small_scene_path, tmp_path):
    path = tmp_path / "s.png"
    sock = socket.socket(socket.AF_UNIX)
    try:
        sock.bind(str(path))
        assert_refused(render(capsys, small_scene_path, path), "is a socket")
    finally:
        sock.close()
    assert stat.S_ISSOCK(os.stat(path).st_mode)


def test_the_scene_file_is_never_an_output(capsys, small_scene_path, tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_bytes(small_scene_path.read_bytes())
    before = scene.read_bytes()
    assert_refused(render(capsys, scene, scene), str(scene), "scene file this command reads")
    assert_refused(cli(capsys, "render", scene, "--size", "8x8", "--out", tmp_path / "x.png",
                       "--json", scene), str(scene), "scene file this command reads")
    assert scene.read_bytes() == before
    assert not (tmp_path / "x.png").exists()  # refused before the work


def test_the_policy_refuses_an_input_named_through_a_symlink(tmp_path):
    scene = tmp_path / "in.toml"
    scene.write_text("x")
    link = tmp_path / "alias.toml"
    link.symlink_to(scene)
    _io.note_input(scene, "scene file")
    try:
        with pytest.raises(OutputError, match="alias.toml: is the scene file"):
            _io.atomic_write_text(link, "y")
    finally:
        _io.forget_inputs()
    assert scene.read_text() == "x"


def test_block_devices_are_refused(tmp_path):
    blocks = [f"/dev/{n}" for n in sorted(os.listdir("/dev"))
              if stat.S_ISBLK(os.stat(f"/dev/{n}").st_mode)] if os.path.isdir("/dev") else []
    if not blocks:
        pytest.skip("no block device here")
    with pytest.raises(OutputError, match="is a block device"):
        _io.atomic_write_bytes(blocks[0], b"x")


@pytest.mark.parametrize("suffix, magic", [(".jpg", JPEG), (".JPEG", JPEG), (".png", PNG)])
def test_the_image_type_follows_the_suffix(capsys, small_scene_path, tmp_path, suffix,
                                           magic):
    out = tmp_path / f"x{suffix}"
    code, _, err = render(capsys, small_scene_path, out)
    assert code == 0, err
    assert out.read_bytes().startswith(magic)


def test_an_unknown_image_type_is_refused_before_the_work(capsys, small_scene_path,
                                                          tmp_path):
    assert_refused(render(capsys, small_scene_path, tmp_path / "x.bmp"),
                   "x.bmp", "unknown image type '.bmp'", ".png, .jpg, .jpeg")
    assert list(tmp_path.iterdir()) == []


def test_disk_errors_name_the_output_not_a_temporary(tmp_path, monkeypatch):
    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OutputError, match=r"^cannot write .*out\.json: No space left") as info:
        _io.atomic_write_json(tmp_path / "out.json", {})
    assert ".tmp" not in str(info.value)
    assert list(tmp_path.iterdir()) == []
