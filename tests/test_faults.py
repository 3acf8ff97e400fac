"""Faults around a run: hostile command lines, folder locks, concurrent runs, signals.

The promise (``docs/robustness.md``): one error line and exit 2, or success;
never a traceback, a hang or a lost file. Every attack class of issue 12 is
run from ``tests/attacks.py`` in a child process; the lock, two concurrent
``main`` runs and SIGTERM/SIGINT at several moments of ``main`` and of an
exact plan are tested here with a small gear, signalled early.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import attacks as A
from gearsight.errors import InputError
from gearsight.io.output import LOCK_NAME, atomic_write, folder_lock
from runner import run_cli

PYTHON = [sys.executable, "-m", "gearsight.cli"]
#: Table 1's gear with one tooth, two sections, four points per profile: the
#: main job takes a minute instead of several.
T1_SMALL = (
    Path(A.TABLE1)
    .read_text(encoding="utf-8")
    .replace("teeth = [1, 2, 3]", "teeth = [1]")
    .replace("sections = 8", "sections = 2")
    .replace("points_per_profile = 40", "points_per_profile = 4")
)


def _broken_promise(attack: A.Attack, o: A.Outcome, d: Path) -> str | None:
    if o.rc is None:
        return "hang"
    if "Traceback" in o.stderr:
        return "traceback"
    if o.rc not in (0, 2):
        return f"exit code {o.rc}"
    if o.stderr.count("\n") > 1:
        return "more than one stderr line"
    if o.rc == 2 and not o.stderr.startswith("gearsight: error: "):
        return "not an error line"
    if not o.intact:
        return "a protected file changed or a stray file is left"
    if list(d.glob(".gs-*.tmp")):
        return "a temporary file is left"
    return None


def test_every_attack_keeps_the_promise(tmp_path):
    """Each attack class of issue 12 (tests/attacks.py), in a fresh folder, in a child process."""
    cache = tmp_path / "cache"
    attacks = A.prepare(cache)
    assert len(attacks) >= 30
    broken = []
    for k, a in enumerate(attacks):
        d = tmp_path / f"attack-{k:02d}"
        a = A.prepare(d, cache)[k]
        o = A.run(a, d)
        why = _broken_promise(a, o, d)
        if why:
            broken.append(f"{a.name}: {why}: {o.message}")
    assert not broken, "\n".join(broken)


# ---------------------------------------------------------------------------
# outputs: links, devices, names


def test_a_symbolic_link_output_keeps_the_link(tmp_path):
    target = tmp_path / "target.json"
    target.write_text("old\n")
    link = tmp_path / "link.json"
    link.symlink_to(target.name)
    gear = tmp_path / "g.toml"
    gear.write_text(A.SMALL)
    rc, _, err = run_cli("points", gear, "-o", link)
    assert (rc, err) == (0, "")
    assert link.is_symlink() and os.readlink(link) == target.name
    assert json.loads(target.read_text())["points"]


@pytest.mark.skipif(os.geteuid() != 0, reason="mknod needs root")
def test_a_device_output_stays_a_device(tmp_path):
    import stat

    null = tmp_path / "null"
    os.mknod(null, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    atomic_write(null, "x" * 100_000)
    assert stat.S_ISCHR(os.lstat(null).st_mode)
    full = tmp_path / "full"
    os.mknod(full, stat.S_IFCHR | 0o666, os.makedev(1, 7))
    with pytest.raises(InputError, match="No space left on device"):
        atomic_write(full, "x")
    assert stat.S_ISCHR(os.lstat(full).st_mode)


def test_a_fifo_output_is_written_directly(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    reader = subprocess.Popen(["cat", str(fifo)], stdout=subprocess.PIPE)
    atomic_write(fifo, "through the pipe\n")
    assert reader.communicate(timeout=10)[0] == b"through the pipe\n"
    assert fifo.is_fifo()


def test_a_streamed_write_that_fails_leaves_the_previous_file(tmp_path):
    p = tmp_path / "out.csv"
    p.write_text("previous\n")

    def pieces():
        yield "a,b\n"
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(p, pieces())
    assert p.read_text() == "previous\n"
    assert [q.name for q in tmp_path.iterdir()] == ["out.csv"]


# ---------------------------------------------------------------------------
# the folder lock


def _hold_lock(folder: Path, command: str = "main") -> subprocess.Popen:
    code = (
        "import sys, time\n"
        "from gearsight.io.output import folder_lock\n"
        f"with folder_lock({str(folder)!r}, {command!r}):\n"
        "    print('held', flush=True)\n"
        "    time.sleep(60)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline() == "held\n"
    return p


def test_a_held_lock_refuses_a_second_run(tmp_path):
    out = tmp_path / "out"
    holder = _hold_lock(out)
    try:
        rc, stdout, err = run_cli("figures", "--paper", "-o", out)
        assert rc == 2 and stdout == ""
        assert err == f"gearsight: error: -o: {out} is in use by another gearsight main " \
            f"(pid {holder.pid})\n"  # fmt: skip
    finally:
        holder.kill()
        holder.wait()


def test_a_stale_lock_is_taken_over(tmp_path):
    """The kernel drops a killed holder's flock: the file left behind is no lock."""
    out = tmp_path / "out"
    holder = _hold_lock(out)
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    assert (out / LOCK_NAME).exists()  # left by the killed run
    with folder_lock(out, "main"):
        assert (out / LOCK_NAME).read_text() == f"{os.getpid()} main\n"
    assert not (out / LOCK_NAME).exists()
    (out / LOCK_NAME).write_text("garbage that is no pid\n")  # any content is stale too
    with folder_lock(out, "figures"):
        pass
    assert list(out.iterdir()) == []


def test_a_failed_start_removes_the_folder_it_created(tmp_path):
    out = tmp_path / "new"
    with pytest.raises(RuntimeError), folder_lock(out, "main"):
        raise RuntimeError("before the first file")
    assert not out.exists()


def _main(gear: Path, out: Path, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [*PYTHON, "main", str(gear), "-o", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def test_two_concurrent_main_runs_into_one_folder(tmp_path):
    gear = tmp_path / "t1.toml"
    gear.write_text(T1_SMALL)
    out = tmp_path / "out"
    first = _main(gear, out)
    deadline = time.monotonic() + 60
    while not (out / LOCK_NAME).exists():  # the first run holds the folder
        assert time.monotonic() < deadline and first.poll() is None
        time.sleep(0.05)
    second = _main(gear, out)
    out2, err2 = second.communicate(timeout=120)
    out1, err1 = first.communicate(timeout=600)
    assert second.returncode == 2 and out2 == ""
    assert err2 == (
        f"gearsight: error: -o: {out} is in use by another gearsight main (pid {first.pid})\n"
    )
    assert first.returncode == 0, err1
    names = sorted(p.name for p in out.iterdir())
    assert "plan.json" in names and "points.json" in names
    assert not [n for n in names if n.startswith(".")], names  # no lock, no temporary file
    # every file is the first run's: the second wrote nothing
    started = os.stat(gear).st_mtime
    assert all(os.stat(out / n).st_mtime >= started for n in names)


# ---------------------------------------------------------------------------
# signals


def _previous(out: Path) -> dict[str, bytes]:
    out.mkdir(parents=True, exist_ok=True)
    files = {"points.json": b'{"previous": true}\n', "plan.json": b'{"previous": true}\n'}
    for name, data in files.items():
        (out / name).write_bytes(data)
    return files


def _catches(pid: int, sig: int) -> bool:
    """Whether process ``pid`` has a handler for ``sig`` (Linux: SigCgt in /proc)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    mask = next(ln.split()[1] for ln in status.splitlines() if ln.startswith("SigCgt:"))
    return bool(int(mask, 16) >> (sig - 1) & 1)


def _started(proc: subprocess.Popen, sig: int) -> None:
    """Wait until the command catches SIGTERM: the interpreter's own start-up is over.

    Before that, Python has not run a line of gearsight (a signal then ends
    the process as it would any program); the tests time their signals from
    here, so that a slow machine does not move them into that window.
    gearsight catches SIGINT before SIGTERM, and Python catches SIGINT from
    its own start, so SIGTERM is the one that tells (``cli/signals.py``).
    """
    if not Path("/proc/self/status").exists():
        time.sleep(0.5)
        return
    deadline = time.monotonic() + 60
    while not _catches(proc.pid, signal.SIGTERM):
        assert proc.poll() is None and time.monotonic() < deadline, "the command never started"
        time.sleep(0.002)


def _check_interrupted(proc: subprocess.Popen, sig: int, out: Path, previous: dict) -> None:
    stdout, err = proc.communicate(timeout=120)
    if proc.returncode == 0:  # finished before the signal: nothing to check
        pytest.skip("the run ended before the signal")
    assert proc.returncode == 128 + sig, (proc.returncode, err)
    assert err.endswith("gearsight: interrupted\n"), err
    assert "Traceback" not in err, err
    assert err.count("\n") == 1 or err.splitlines()[-1] == "gearsight: interrupted"
    left = [p for p in out.rglob("*") if p.name.startswith(".") and p.name != LOCK_NAME]
    assert not left, left
    assert not (out / LOCK_NAME).exists()
    for name, data in previous.items():  # the previous output, or a complete new one
        text = (out / name).read_bytes()
        assert text == data or json.loads(text), name


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
@pytest.mark.parametrize("delay", [1.0, 4.0, 10.0])
def test_signal_during_main(tmp_path, sig, delay):
    gear = tmp_path / "t1.toml"
    gear.write_text(T1_SMALL)
    out = tmp_path / "out"
    previous = _previous(out)
    proc = _main(gear, out)
    _started(proc, sig)
    time.sleep(delay)
    proc.send_signal(sig)
    _check_interrupted(proc, sig, out, previous)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_while_the_command_starts_is_one_line_too(tmp_path, sig):
    """A signal while the command line and numpy are still being imported."""
    gear = tmp_path / "t1.toml"
    gear.write_text(T1_SMALL)
    out = tmp_path / "out"
    previous = _previous(out)
    proc = _main(gear, out)
    _started(proc, sig)  # the handler is in: the imports (about 0.3 s) begin now
    proc.send_signal(sig)
    _check_interrupted(proc, sig, out, previous)
    assert not (out / LOCK_NAME).exists()


def test_the_entry_point_catches_signals_before_it_imports_the_library():
    code = (
        "import sys, signal; import gearsight.cli as c; "
        "from gearsight.cli.signals import catch_signals; "
        "assert 'numpy' not in sys.modules and 'gearsight.cli.app' not in sys.modules; "
        "old = catch_signals(); assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
@pytest.mark.parametrize("delay", [1.0, 2.5, 4.0])
def test_signal_during_an_exact_plan(tmp_path, sig, delay):
    pytest.importorskip("trimesh")
    gear = A.TABLE1  # three teeth, eight sections: an exact plan of some 20 s
    previous = _previous(tmp_path / "o")
    proc = subprocess.Popen(
        [*PYTHON, "plan", str(gear), "--visibility", "exact", "--allow-partial", "-o",
         str(tmp_path / "o" / "plan.json")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    _started(proc, sig)
    time.sleep(delay)
    proc.send_signal(sig)
    _check_interrupted(proc, sig, tmp_path / "o", previous)


# ---------------------------------------------------------------------------
# streaming writers: the same bytes, a piece at a time


@pytest.mark.parametrize("chunk", [1, 2, 7, 16384])
def test_streamed_csv_and_json_equal_the_whole_documents(chunk):
    from gearsight.io.output import csv_chunks, csv_text, json_chunks, to_json

    rows = [[i, f"r{i}", i / 3] for i in range(20)]
    assert "".join(csv_chunks(["a", "b", "c"], rows, chunk)) == csv_text(["a", "b", "c"], rows)
    assert "".join(csv_chunks(["a"], [], chunk)) == csv_text(["a"], [])
    items = [{"k": i, "v": [i, {"w": "é\n"}]} for i in range(chunk % 5)]
    doc = {"head": 1, "items": [], "tail": {"x": [1, 2]}}
    assert "".join(json_chunks(doc, "items", iter(items))) == to_json({**doc, "items": items})


def test_streamed_windows_equal_the_whole_documents(tmp_path):
    from gearsight.geometry.points import inspection_points
    from gearsight.io.files import load_gear, load_head, load_probe
    from gearsight.io.output import to_json
    from gearsight.io.windows_out import (
        windows_csv,
        windows_csv_chunks,
        windows_json,
        windows_json_chunks,
    )
    from gearsight.sight.windows import compute_windows

    gear = tmp_path / "g.toml"
    gear.write_text(A.SMALL)
    gf = load_gear(gear)
    pts = inspection_points(gf.gear, gf.points)
    probe, head = load_probe("typical-plt"), load_head("smith-zheng-fig14-15")
    w = compute_windows(gf.gear, pts, head.positions, probe)
    args = (gf, pts, probe, head.positions, head.name, w)
    assert "".join(windows_json_chunks(*args)) == to_json(windows_json(*args))
    assert "".join(windows_csv_chunks(pts, head.positions, w)) == windows_csv(
        pts, head.positions, w
    )


def test_too_many_window_pairs_are_refused_before_the_work(tmp_path, monkeypatch):
    import gearsight.jobs.plan as job
    from gearsight.io.windows_out import MAX_WINDOW_PAIRS

    def no_work(*a, **k):
        raise AssertionError("the windows were computed before the refusal")

    monkeypatch.setattr(job, "job_windows", no_work)

    gear = tmp_path / "big.toml"
    gear.write_text(
        A.SMALL.replace("teeth = 24", "teeth = 10000").replace("teeth = [1]", 'teeth = "all"')
    )
    rc, out, err = run_cli("windows", gear, "-o", tmp_path / "w.csv")
    assert rc == 2 and out == ""
    assert err.startswith("gearsight: error: points: 160000 points x 720 index positions")
    assert f"limit of {MAX_WINDOW_PAIRS}" in err and not (tmp_path / "w.csv").exists()


def test_the_plan_csv_streams_the_same_bytes(tmp_path):
    """write_plan streams the measurement CSV in chunks: the same bytes as the whole text."""
    from conftest import TABLE1
    from gearsight.io.plan_out import measurements_csv, measurements_csv_chunks, write_plan

    plan = tmp_path / "plan.json"
    rc, _, err = run_cli("plan", TABLE1, "--teeth", "1", "--visibility", "planes", "-o", plan)
    assert rc == 0, err
    doc = json.loads(plan.read_text())
    chunks = list(measurements_csv_chunks(doc, chunk=100))
    n_rows = sum(len(s["measurements"]) for s in doc["setups"])
    assert n_rows > 300 and len(chunks) == -(-n_rows // 100)
    assert "".join(chunks) == measurements_csv(doc)
    write_plan(doc, tmp_path / "again.json")
    assert (tmp_path / "again.csv").read_bytes() == plan.with_suffix(".csv").read_bytes()
