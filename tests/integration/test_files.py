"""What quadctl reads and writes on the file system: no write through a link out of a folder, no read
that can hang, a full disk named.

* Links: a subfolder quadctl makes inside a folder of its own (a sweep's ``show/``, a paper study's
  ``table3/``) that is a link out of that folder is refused before anything is flown or written; a
  link where an output file goes is replaced, never written through (attitude, track, analyze
  ``--out``); a link that stays inside the folder is harmless.
* FIFOs and devices given as the files quadctl reads (config, campaign, tuning, vehicle, trajectory)
  are refused at once instead of blocking on the read.
* A full disk: the message names the file or folder that could not be written.
"""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from sweeps import finished_sweep

from quadctl.cli import main

pytestmark = pytest.mark.integration

CAMPAIGN = """[campaign]
name = "links"
controllers = ["lqr"]
samples = 1
duration = 0.4
dt = 0.002
transient_s = 0.2
[[scenario]]
name = "nominal"
"""


def _tree(folder: Path) -> dict[str, tuple[int, int]]:
    """Every path under ``folder`` (links not followed) with its size and modification time."""
    return {str(p.relative_to(folder)): (p.lstat().st_size, p.lstat().st_mtime_ns) for p in folder.rglob("*")}


def _one_error(capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("quadctl: error: "), err
    assert all(n in err[0] for n in needles), (needles, err)
    return err[0]


@pytest.fixture(scope="module")
def swept(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished one-run sweep, made in this process."""
    return finished_sweep(tmp_path_factory.mktemp("links"), CAMPAIGN)


# --------------------------------------------------------------------------- links
@pytest.mark.parametrize("where", ["show", "show/lqr_nominal_00000"])
def test_sweep_show_does_not_write_through_a_link_out_of_the_sweep_folder(
        where: str, swept: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """OUT/show (or the run's folder in it) a link elsewhere: refused before the flight; nothing written there
    (it wrote the run's 6 files and the folder through the link)."""
    out = Path(shutil.copytree(swept, tmp_path / "out", symlinks=True))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (out / where).parent.mkdir(parents=True, exist_ok=True)
    (out / where).symlink_to(elsewhere)
    before, outside = _tree(out), _tree(tmp_path)
    capsys.readouterr()
    assert main(["sweep-show", str(out), "lqr/nominal/0"]) == 2
    _one_error(capsys, f"{out / where} is a symbolic link to {elsewhere}, out of the folder")
    assert list(elsewhere.iterdir()) == [] and _tree(out) == before and _tree(tmp_path) == outside


def test_a_link_that_stays_inside_the_folder_is_harmless(tmp_path: Path) -> None:
    """check_inside, which the commands call: a link to a folder inside is followed, one out of it refused,
    and the folder itself may be a link (the user named it)."""
    from quadctl.files import OutputError, check_inside, check_output_folder

    real, elsewhere = tmp_path / "real", tmp_path / "elsewhere"
    (real / "show" / "kept").mkdir(parents=True)
    elsewhere.mkdir()
    (tmp_path / "named").symlink_to(real)
    (real / "show" / "inside").symlink_to(real / "show" / "kept")
    (real / "show" / "outside").symlink_to(elsewhere)
    (real / "show" / "up").symlink_to("../..")
    for folder in (real, tmp_path / "named"):
        check_output_folder(folder / "show" / "inside" / "run", "OUT", inside=folder)
        check_inside(folder / "show" / "new" / "run", folder)
        for bad in ("outside", "up"):
            with pytest.raises(OutputError, match="out of the folder"):
                check_output_folder(folder / "show" / bad / "run", "OUT", inside=folder)


@pytest.mark.parametrize(("part", "folder"), [("table3", "table3"), ("closed-loop", "closed_loop"),
                                              ("sensitivity", "sensitivity"), (None, "closed_loop")])
def test_paper_does_not_write_through_a_link_out_of_its_folder(part: str | None, folder: str, tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    """A part's subfolder of the study's folder a link elsewhere: refused before the study starts."""
    out, elsewhere = tmp_path / "paper", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / folder).symlink_to(elsewhere)
    before = _tree(tmp_path)
    capsys.readouterr()
    assert main(["paper", *([part] if part else []), "--out", str(out)]) == 2
    _one_error(capsys, f"{out / folder} is a symbolic link to {elsewhere}, out of the folder")
    assert _tree(tmp_path) == before


FLIGHTS = {
    "attitude": ["attitude", "--controller", "lqr", "--duration", "0.2"],
    "track": ["track", "--trajectory", "helix", "--duration", "0.2", "--report"],
    "analyze": ["analyze", "--controller", "lqr"],
    "sweep-show": ["sweep-show", "{sweep}", "lqr/nominal/00000"],
}


@pytest.mark.parametrize("command", [c if c == "attitude" else pytest.param(c, marks=pytest.mark.slow)
                                     for c in sorted(FLIGHTS)])
def test_a_link_inside_out_is_replaced_not_written_through(command: str, swept: Path, tmp_path: Path) -> None:
    """Every file the command writes planted as a link to a victim outside, and a link to a folder outside:
    the victims keep their bytes, the files are written in --out, the folder link is left alone."""
    if command == "track":
        pytest.importorskip("plotly")
    argv = [a.replace("{sweep}", str(swept)) for a in FLIGHTS[command]]
    flag = "--dest" if command == "sweep-show" else "--out"
    first = tmp_path / "first"
    assert main([*argv, flag, str(first)]) == 0
    names = sorted(p.name for p in first.iterdir())
    assert names, command
    out, victims, data = tmp_path / "out", tmp_path / "victims", tmp_path / "data"
    for folder in (out, victims, data):
        folder.mkdir()
    (data / "kept.txt").write_text("data\n", encoding="utf-8")
    (out / "data").symlink_to(data)
    for name in names:
        (victims / name).write_text("keep me\n", encoding="utf-8")
        (out / name).symlink_to(victims / name)
    assert main([*argv, flag, str(out)]) == 0
    assert all((victims / n).read_text(encoding="utf-8") == "keep me\n" for n in names)
    assert all((out / n).is_file() and not (out / n).is_symlink() for n in names)
    assert sorted(p.name for p in data.iterdir()) == ["kept.txt"] and (out / "data").is_symlink()


# --------------------------------------------------------------------------- FIFOs and devices
READERS = {
    "config": ["attitude", "--controller", "lqr", "--config", "{f}"],
    "track-config": ["track", "--trajectory", "helix", "--config", "{f}"],
    "campaign": ["sweep", "{f}", "--out", "{d}/new"],
    "tuning": ["tune", "{f}", "--out", "{d}/new"],
    "vehicle": ["vehicle", "--vehicle", "{f}"],
    "trajectory": ["track", "--trajectory", "{f}"],
    "plugin": ["controllers", "--plugin", "{f}"],
}
KINDS = {"config": "config file", "track-config": "config file", "campaign": "campaign file",
         "tuning": "tuning file", "vehicle": "vehicle file", "trajectory": "trajectory file", "plugin": "plugin"}


@pytest.mark.parametrize("reader", sorted(READERS))
def test_a_fifo_is_refused_not_waited_on(reader: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """A named pipe with no writer (the read would block forever): one line, exit 2, at once. The command
    runs in a thread with a time limit; a read that blocks is released by opening the pipe's other end, so
    that a hang fails the test instead of stalling the suite."""
    import threading

    fifo = tmp_path / ("f.py" if reader == "plugin" else "f.csv" if reader == "trajectory" else "f.toml")
    os.mkfifo(fifo)
    monkeypatch.chdir(tmp_path)
    argv = [a.replace("{f}", str(fifo)).replace("{d}", str(tmp_path)) for a in READERS[reader]]
    codes: list[int] = []
    thread = threading.Thread(target=lambda: codes.append(main(argv)), daemon=True)
    thread.start()
    thread.join(timeout=30)
    if thread.is_alive():
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))  # the blocked read sees the end of the file
        thread.join(timeout=30)
        pytest.fail(f"{reader}: quadctl waited on the FIFO")
    assert codes == [2]
    _one_error(capsys, f"{KINDS[reader]} {fifo}: a named pipe (FIFO), not a regular file")
    assert sorted(p.name for p in tmp_path.iterdir()) == [fifo.name]


def test_a_device_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    """A device is refused before it is read (/dev/null here: /dev/zero, read to its end, would fill the memory of
    a quadctl that regressed, and of the machine)."""
    assert main(["vehicle", "--vehicle", "/dev/null"]) == 2
    _one_error(capsys, "vehicle file /dev/null: a device, not a regular file")


def test_a_link_to_a_regular_file_is_read(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Only the kind of the file that is read matters: a link to a regular file is read as that file."""
    (tmp_path / "v.toml").write_text('[vehicle]\nname = "v"\nbase = "rinaldi2023"\nmass = 0.7\n', encoding="utf-8")
    (tmp_path / "link.toml").symlink_to(tmp_path / "v.toml")
    assert main(["vehicle", "--vehicle", str(tmp_path / "link.toml"), "--json"]) == 0
    assert '"mass": 0.7' in capsys.readouterr().out


# --------------------------------------------------------------------------- a full disk
def test_a_full_disk_names_the_lock_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    """The first write of a sweep into a full disk is its lock's owner record, whose OSError names no file:
    the message names it (it was 'No space left on device' alone)."""
    import quadctl.folder_lock

    def full(*_: object) -> int:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    (tmp_path / "c.toml").write_text(CAMPAIGN, encoding="utf-8")
    monkeypatch.setattr(quadctl.folder_lock.os, "pwrite", full)
    assert main(["sweep", str(tmp_path / "c.toml"), "--out", str(tmp_path / "out"), "--workers", "1"]) == 2
    _one_error(capsys, f"{tmp_path / 'out' / '.lock'}: cannot record the lock's owner (No space left on device)")


@pytest.fixture
def full_disk(tmp_path: Path) -> Iterator[Path]:
    """A 64 kB tmpfs filled to the last block (root only: skipped elsewhere)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(disk)],
                                           capture_output=True, check=False).returncode != 0:
        pytest.skip("mounting a tmpfs needs root")
    try:
        with open(disk / "fill", "wb") as fh:
            fh.write(b"\0" * 200_000)
    except OSError:
        pass
    yield disk
    subprocess.run(["umount", str(disk)], check=False)


@pytest.mark.slow
@pytest.mark.parametrize("command", ["attitude", "sweep", "tune", "analyze", "paper"])
def test_a_full_disk_from_the_start_names_what_could_not_be_written(command: str, full_disk: Path,
                                                                  tmp_path: Path) -> None:
    """Every command that writes, into a disk full from the start: exit 2, one line naming the path (the sweep's:
    the free space its parts need, before anything is written)."""
    (tmp_path / "c.toml").write_text(CAMPAIGN, encoding="utf-8")
    (tmp_path / "t.toml").write_text('[tune]\ncontrollers = ["pid"]\nbudgets = [2.0]\nevaluations = 4\n'
                                     'population = 2\n[evaluation]\nstates = 2\nduration = 0.3\n[held_out]\n'
                                     'states = 2\nhelices = false\n[controllers.pid]\nparameters = ["kp"]\n',
                                     encoding="utf-8")
    out = full_disk / "out"
    argv = {"attitude": ["attitude", "--controller", "lqr", "--duration", "0.2", "--out", str(out)],
            "sweep": ["sweep", str(tmp_path / "c.toml"), "--out", str(out), "--workers", "1"],
            "tune": ["tune", str(tmp_path / "t.toml"), "--out", str(out), "--workers", "1"],
            "analyze": ["analyze", "--controller", "lqr", "--out", str(out)],
            "paper": ["paper", "table3", "--out", str(out)]}[command]
    res = subprocess.run([sys.executable, "-m", "quadctl", *argv], cwd=tmp_path, capture_output=True, text=True,
                         timeout=600, check=False)
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("quadctl: error: ")]
    assert res.returncode == 2 and len(errors) == 1, (res.returncode, res.stderr)
    if command == "sweep":  # the sweep's job-size guard measures the free space first and writes nothing
        assert "free for its output folder; free some space" in errors[0] and not out.exists(), errors
        return
    assert "No space left on device" in errors[0] and str(out.relative_to(full_disk.parent)) in errors[0], errors
