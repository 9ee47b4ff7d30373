import json
import os
import stat

import pytest

from vizlf._io import atomic_path, atomic_write_json, atomic_write_text


def test_atomic_write_replaces_and_uses_normal_permissions(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    atomic_write_text(target, "new")
    assert target.read_text() == "new"
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~mask
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_interrupted_write_keeps_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "out.json"
    atomic_write_json(target, {"a": 1})
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise KeyboardInterrupt
    assert json.loads(target.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_directory_replace_and_failure(tmp_path):
    from vizlf.store import replace_directory

    target = tmp_path / "store"

    def writer(*names, fail=False):
        def write(tmp):
            for name in names:
                (tmp / name).mkdir()
                (tmp / name / "zarr.json").write_text("{}")
            (tmp / "zarr.json").write_text("{}")
            if fail:
                raise RuntimeError("boom")
        return write

    replace_directory(target, writer("a"))
    with pytest.raises(RuntimeError):
        replace_directory(target, writer("b", fail=True))
    assert sorted(p.name for p in target.iterdir()) == ["a", "zarr.json"]
    replace_directory(target, writer("c"))
    assert sorted(p.name for p in target.iterdir()) == ["c", "zarr.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["store"]


def test_json_refuses_nan(tmp_path):
    with pytest.raises(ValueError):
        atomic_write_json(tmp_path / "x.json", {"a": float("nan")})
    assert not (tmp_path / "x.json").exists()


def test_sigterm_while_a_field_is_written_leaves_no_partial_file(tmp_path):
    """SIGTERM acts as Ctrl-C: the CLI exits 143 without a traceback, the
    store's temporary directory is removed and nothing appears under the
    final name."""
    import subprocess
    import sys

    out = tmp_path / "field.zarr"
    child = f"""
import os, signal
import vizlf.store as store
write = store._write_array
def write_then_terminate(*args, **kwargs):
    write(*args, **kwargs)
    os.kill(os.getpid(), signal.SIGTERM)
store._write_array = write_then_terminate
from vizlf.cli import main
raise SystemExit(main(["build", "default", "--out", {str(out)!r}]))
"""
    proc = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 143, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "interrupted" in proc.stderr
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_unwritable_target_is_a_one_line_user_error(tmp_path):
    from vizlf.errors import OutputError

    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(OutputError, match=r"^cannot write .*file/out.json: Not a directory$"):
        atomic_write_json(blocker / "out.json", {})
    from vizlf.store import replace_directory
    with pytest.raises(OutputError, match="cannot write /proc/x.zarr"):
        replace_directory("/proc/x.zarr", lambda tmp: None)


def test_cli_reports_file_system_errors_in_one_line(capsys, tmp_path):
    from vizlf.cli import main

    assert main(["build", "default", "--out", "/proc/x.zarr"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["vizlf: error: cannot write /proc/x.zarr: No such file or directory"]
    assert main(["render", "default", "--camera", str(tmp_path / "missing.json"),
                 "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing.json" in err[0] and "Traceback" not in err[0]
