"""``task-recognition batch``: the rows of a Dask run (local cluster, or a separate scheduler + worker) are the
rows of the serial run; a corrupt bag is one error row; re-runs skip what is done; bags are found in trees."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from task_recognition import batch
from task_recognition.errors import ConfigError
from task_recognition.results import DetectedTask, Method, RecognitionResult, SegmentResult

DASK = Path(sys.executable).with_name("dask")
CLI = Path(sys.executable).with_name("task-recognition")


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> Path:
    """Two short simulated bags, one of them also as a bare .mcap, and a bag whose mcap file is truncated."""
    from sot_sim.record_all import record

    root = tmp_path_factory.mktemp("bags")
    record(["2a", "3a"], root / "lab", duration_s=0.5)
    broken = root / "lab" / "motion_broken"
    shutil.copytree(root / "lab" / "motion_2a", broken)
    mcap = next(broken.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    shutil.copy(next((root / "lab" / "motion_3a").glob("*.mcap")), root / "bare.mcap")
    return root


def run(bags: Path, out: Path, *extra: str) -> tuple[int, list[str]]:
    """``batch`` in this process (serial runs only: a Dask client would leave processes behind in this one)."""
    code = batch.main([str(bags), "--out", str(out), "--quiet", *extra])
    return code, out.read_text().splitlines()


def run_cli(bags: Path, out: Path, *extra: str) -> tuple[int, list[str]]:
    """``task-recognition batch`` as a user runs it, in its own process."""
    done = subprocess.run([str(CLI), "batch", str(bags), "--out", str(out), *extra], capture_output=True, text=True,
                          timeout=180)
    assert "Traceback" not in done.stderr, done.stderr
    return done.returncode, out.read_text().splitlines()


@pytest.fixture(scope="module")
def serial_rows(bags, tmp_path_factory) -> list[str]:
    code, lines = run(bags, tmp_path_factory.mktemp("serial") / "results.csv", "--jobs", "1")
    assert code == 1  # one bag failed
    return lines


def test_serial_run_has_one_row_per_motion_and_one_error_row(serial_rows, bags):
    header, *rows = serial_rows
    assert header == ",".join(batch.COLUMNS)
    by_bag = {row.split(",")[0]: row for row in rows}
    assert sorted(by_bag) == sorted(str(p) for p in [bags / "bare.mcap", *(bags / "lab").iterdir()])
    assert len(rows) == 4
    broken = by_bag[str(bags / "lab" / "motion_broken")]
    assert ",error," in broken and "cannot open" in broken
    ok = by_bag[str(bags / "lab" / "motion_2a")].split(",")
    assert ok[1:5] == ["0", "0.0", ok[3], "ok"] and "right_grab" in ok[5].split(";")


def test_local_cluster_of_two_processes_gives_the_serial_rows(serial_rows, bags, tmp_path):
    code, lines = run_cli(bags, tmp_path / "results.csv", "--jobs", "2")
    assert code == 1
    assert lines == serial_rows


def test_separate_scheduler_and_worker_give_the_serial_rows(serial_rows, bags, tmp_path):
    """A `dask scheduler` and a `dask worker` process on 127.0.0.1, stopped at the end (bounded waits)."""
    scheduler_file = tmp_path / "scheduler.json"
    common = ["--no-dashboard"]
    procs = [subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0", *common,
                               "--scheduler-file", str(scheduler_file)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60.0
        while not scheduler_file.exists() and time.monotonic() < deadline:
            assert procs[0].poll() is None, "dask scheduler exited"
            time.sleep(0.2)
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen([str(DASK), "worker", address, "--host", "127.0.0.1", "--nworkers", "1",
                                       "--nthreads", "1", *common], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        wait = ("from dask.distributed import Client\n"
                f"with Client({address!r}, timeout=30) as c: c.wait_for_workers(1, timeout=60)")
        subprocess.run([sys.executable, "-c", wait], check=True, timeout=120)
        code, lines = run_cli(bags, tmp_path / "results.csv", "--scheduler", address)
        assert code == 1
        assert lines == serial_rows
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in reversed(procs):
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)


def test_rerun_skips_bags_in_the_output_and_force_redoes_them(serial_rows, bags, tmp_path):
    out = tmp_path / "results.csv"
    out.write_text("\n".join(serial_rows[:2]) + "\n")  # the first bag is done
    code, lines = run(bags, out, "--jobs", "1")
    assert code == 1 and sorted(lines) == sorted(serial_rows)
    code, lines = run(bags, out, "--jobs", "1")
    assert code == 0 and sorted(lines) == sorted(serial_rows)  # nothing left to do, nothing appended
    code, lines = run(bags, out, "--jobs", "1", "--force")
    assert code == 1 and lines == serial_rows


def test_json_lines_carry_the_rows(bags, tmp_path, capsys):
    batch.main([str(bags / "bare.mcap"), "--out", str(tmp_path / "r.csv"), "--quiet", "--json", "--jobs", "1"])
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(rows) == 1 and rows[0]["status"] == "ok" and rows[0]["bag"] == str(bags / "bare.mcap")
    assert set(rows[0]["gains"]) == set(rows[0]["tasks"])


def test_bags_are_found_in_trees_and_bad_paths_are_one_line_errors(bags, tmp_path):
    found = batch.find_bags([bags])
    assert found == sorted([bags / "bare.mcap", bags / "lab" / "motion_2a", bags / "lab" / "motion_3a",
                            bags / "lab" / "motion_broken"])
    assert batch.find_bags([bags / "lab" / "motion_2a", bags]) [0] == bags / "lab" / "motion_2a"
    with pytest.raises(ConfigError, match="no such file or directory"):
        batch.find_bags([tmp_path / "missing"])
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(ConfigError, match="not a bag"):
        batch.find_bags([tmp_path / "notes.txt"])
    with pytest.raises(ConfigError, match="no bags found"):
        batch.find_bags([tmp_path])
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ConfigError, match="not a batch output"):
        batch.main([str(bags), "--out", str(tmp_path / "other.csv"), "--quiet"])


def test_the_local_workers_forkserver_starts_before_batch_imports_numpy_yaml_or_tqdm(bags, tmp_path):
    """The forkserver's imports are the critical path of the cluster's start (issue 12): ``batch`` starts it
    before its own imports. The forkserver's start is replaced by a stop that tells which of those modules this
    process had imported by then (none), and that it was asked to preload the analysis."""
    script = (
        "import sys\n"
        "from task_recognition import batch, parallel\n"
        "def stop(modules):\n"
        "    print(sorted(m for m in ('numpy', 'yaml', 'tqdm', 'distributed') if m in sys.modules), modules)\n"
        "    raise SystemExit(0)\n"
        "parallel.start_forkserver = stop\n"
        f"batch.main([{str(bags)!r}, '--out', {str(tmp_path / 'r.csv')!r}, '--jobs', '2', '--quiet'])\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("[] ['task_recognition.batch', 'task_recognition.analyze'"), done.stdout


def test_a_recording_with_several_motions_gives_one_row_per_segment():
    def result(names, segments=()):
        tasks = [DetectedTask(n, k + 1, 0.0, None if n == "com" else 2.0, [0.0]) for k, n in enumerate(names)]
        return RecognitionResult(Method.ROBUST, tasks, 1.0, [0.1], 0.1, 1e-6, 100, 9.0, segments=list(segments))

    segments = [SegmentResult(0.5, 3.0, result(["com", "gaze"])), SegmentResult(4.0, 9.0, result(["right_grab"]))]
    whole = result(["com", "gaze", "right_grab"], segments)
    whole.warnings = ["12 duplicate samples dropped"]
    rows = batch.motion_rows("b", whole)
    assert [(r["motion"], r["start_s"], r["end_s"], r["tasks"]) for r in rows] == [
        (0, 0.5, 3.0, ["com", "gaze"]), (1, 4.0, 9.0, ["right_grab"])]
    assert rows[0]["warnings"] == ["12 duplicate samples dropped"]
    assert batch.to_csv(rows[0])["gains"] == "com=hold;gaze=2.0"


def _stderr_on_a_terminal(args: list[str]) -> str:
    """Run ``task-recognition`` with stderr on a pseudo-terminal; return what it wrote there."""
    import fcntl
    import os
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # a 100-column terminal
    try:
        done = subprocess.run([str(CLI), *args], stdout=subprocess.DEVNULL, stderr=slave, timeout=120)
        os.close(slave)
        slave = -1
        chunks = []
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # EIO: the terminal has no writer left
                break
            if not chunk:
                break
            chunks.append(chunk)
    finally:
        if slave >= 0:
            os.close(slave)
        os.close(master)
    assert done.returncode == 0
    return b"".join(chunks).decode(errors="replace")


def test_progress_bar_shows_done_total_and_rate_on_a_terminal_and_not_with_quiet(bags, tmp_path):
    shown = _stderr_on_a_terminal(["batch", str(bags / "bare.mcap"), "--out", str(tmp_path / "a.csv"), "--jobs", "1"])
    assert "batch: 100%" in shown and "1/1" in shown and ("bag/s" in shown or "s/bag" in shown), shown
    quiet = _stderr_on_a_terminal(["batch", str(bags / "bare.mcap"), "--out", str(tmp_path / "b.csv"), "--jobs", "1",
                                   "--quiet"])
    assert "%|" not in quiet, quiet
