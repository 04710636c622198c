"""Ctrl-C and SIGTERM end any command with one line and exit 130 / 143, leaving no partial output.

Signals are sent at seeded random instants to the real program: during the compiled FROLS
of ``identify`` on a long record, during ``reproduce``'s numba compilation (a fresh, empty
compilation cache), during its report-writing phase (into a folder holding an older report)
and during a large ``-o`` write. Before the fix, SIGINT in FROLS could segfault (exit -11)
and SIGINT while compiling was swallowed (exit 0).
"""

from __future__ import annotations

import os
import random
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hystnarx.data import save_columns
from hystnarx.narx.model import paper_model

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")

MESSAGE = {signal.SIGINT: "hystnarx: interrupted (SIGINT)",
           signal.SIGTERM: "hystnarx: interrupted (SIGTERM)"}


def _default_signals() -> None:  # the test runner may have been started with SIGINT ignored
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def start(args: list[object], cwd: Path, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hystnarx", *map(str, args)], cwd=cwd,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env=env, preexec_fn=_default_signals)


def wait_for(proc: subprocess.Popen, text: str, timeout: float = 300) -> str:
    """Read stderr (raw: progress lines end only when their step does) until ``text``."""
    fd = proc.stderr.fileno()
    sel = selectors.DefaultSelector()
    sel.register(fd, selectors.EVENT_READ)
    seen = b""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if not sel.select(timeout=1.0):
            continue
        chunk = os.read(fd, 65536)
        if not chunk:
            break
        seen += chunk
        if text.encode() in seen:
            return seen.decode()
    raise AssertionError(f"never saw {text!r}: {seen.decode()!r}")


def interrupt(proc: subprocess.Popen, sig: int, seen: str) -> tuple[int, list[str]]:
    """Send ``sig``; return the exit status and every stderr line of the run.

    ``proc.finished_first`` tells whether the command had already ended (its work done)
    before the signal could be sent: such a try says nothing about signal handling.
    """
    proc.finished_first = proc.poll() is not None
    if not proc.finished_first:
        proc.send_signal(sig)
    _, rest = proc.communicate(timeout=300)
    return proc.returncode, [ln for ln in (seen + rest.decode()).splitlines() if ln.strip()]


def assert_interrupted(rc: int, lines: list[str], sig: int) -> None:
    """Exit 128 + signal; the last stderr line says so, and it is the only new one: the
    others are progress lines (a running step's line has no newline yet: the message ends
    it)."""
    assert rc == 128 + sig, (rc, lines)
    assert lines and lines[-1].endswith(MESSAGE[sig]), lines
    assert sum("interrupted" in ln for ln in lines) == 1, lines
    text = "\n".join(lines)
    assert "Traceback" not in text and "error" not in text and "warning" not in text, lines


def leftovers(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if p.name.endswith((".tmp", ".old"))]


@pytest.fixture(scope="module")
def long_record(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("signals")
    rng = np.random.default_rng(0)
    n = 150_000
    u = 8 * np.sin(np.arange(n) / 300) + 0.3 * rng.standard_normal(n)
    y = paper_model().free_run(u[:, None], [0.0])
    save_columns(root / "long.csv", {"u": u, "y": y}, fs=800.0)
    return root


def _identify_tries(root: Path, tries: int, seed: int) -> None:
    rng = random.Random(seed)
    longest = 1.5  # s after FROLS starts; shortened when the run ends first (a fast machine)
    done = 0
    for _ in range(4 * tries):
        out = root / "model.json"
        out.unlink(missing_ok=True)
        proc = start(["identify", "long.csv", "--input", "u", "--output", "y", "--degree", "2",
                      "--y-lags", "3", "--x-lags", "3", "-o", out], root)
        seen = wait_for(proc, "identifying from")  # the compiled FROLS starts now
        time.sleep(rng.uniform(0.0, longest))
        rc, lines = interrupt(proc, signal.SIGINT, seen)
        if proc.finished_first or (rc == 0 and out.exists()):
            # the run had ended, or its work was done and written (a signal while the
            # process shuts down is ignored): nothing interrupted; try sooner
            assert rc == 0 and out.exists(), (rc, lines)
            longest /= 2
            continue
        assert_interrupted(rc, lines, signal.SIGINT)
        assert not out.exists() and not leftovers(root)
        done += 1
        if done == tries:
            return
    raise AssertionError(f"only {done} of {tries} runs were still going when signalled")


def test_sigint_during_identify(long_record):
    _identify_tries(long_record, tries=3, seed=1)


@pytest.mark.slow
def test_sigint_during_identify_ten_tries(long_record):
    _identify_tries(long_record, tries=10, seed=2)


def _reproduce_compile_tries(root: Path, tries: int, seed: int) -> None:
    rng = random.Random(seed)
    for i in range(tries):
        env = dict(os.environ, NUMBA_CACHE_DIR=str(root / f"numba-cache-{seed}-{i}"))
        out = root / f"report-{seed}-{i}"
        proc = start(["reproduce", "--quick", "--out", out], root, env=env)
        seen = wait_for(proc, "[1/")
        time.sleep(rng.uniform(0.2, 4.0))  # compiling the plant and FROLS kernels
        rc, lines = interrupt(proc, signal.SIGINT, seen)
        assert_interrupted(rc, lines, signal.SIGINT)
        assert not out.exists() and not leftovers(root)


def test_sigint_while_reproduce_compiles(long_record):
    _reproduce_compile_tries(long_record, tries=2, seed=3)


@pytest.mark.slow
def test_sigint_while_reproduce_compiles_ten_tries(long_record):
    _reproduce_compile_tries(long_record, tries=10, seed=4)


@pytest.mark.slow
def test_sigint_while_reproduce_writes_keeps_the_old_report(long_record):
    root = long_record
    out = root / "old-report"
    out.mkdir()
    (out / "metrics.json").write_text('{"old": true}\n')
    (out / "report.html").write_text("<p>old</p>\n")
    rng = random.Random(5)
    for _ in range(10):
        proc = start(["reproduce", "--quick", "--out", out], root)
        seen = wait_for(proc, "writing the report")
        time.sleep(rng.uniform(0.0, 1.0))
        rc, lines = interrupt(proc, signal.SIGINT, seen)
        assert not leftovers(root)
        new = (out / "metrics.json").read_text() != '{"old": true}\n'
        if new:  # the swap was done before the signal: a whole new report, nothing old
            assert rc in (0, 130)
            assert (out / "report.html").read_text() != "<p>old</p>\n"
            assert len(list(out.glob("*.png"))) > 3
            break
        assert_interrupted(rc, lines, signal.SIGINT)
        assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "report.html"]
        assert (out / "report.html").read_text() == "<p>old</p>\n"


def test_sigterm_during_a_large_output_write(long_record):
    """Either the whole file or none (exit 143), and no temporary left."""
    root = long_record
    paper_model().save(root / "eq13.json")
    rng = random.Random(6)
    for _ in range(3):
        out = root / "sim.csv"
        out.unlink(missing_ok=True)
        proc = start(["simulate", "eq13.json", "long.csv", "--input", "u", "--output", "y",
                      "-o", out], root)
        seen = wait_for(proc, "simulating")
        time.sleep(rng.uniform(0.0, 1.0))
        rc, lines = interrupt(proc, signal.SIGTERM, seen)
        assert not leftovers(root)
        if out.exists():  # written whole before the signal (exit 0, or 143 if it came
            # between the final rename and the end of the command): never a partial file
            assert rc in (0, 128 + signal.SIGTERM), (rc, lines)
            assert out.read_text().count("\n") == 150_000 + 2
        else:
            assert_interrupted(rc, lines, signal.SIGTERM)
