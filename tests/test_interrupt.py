"""Ctrl-C on a running command: one line, exit code 130, nothing written, no traceback, also
with both cores busy and when the work does not yield to the interrupt."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

MUG = Path(__file__).resolve().parents[1] / "cmt_core" / "assets" / "templates" / "template_mug.ply"

# The child imports the CLI first and says so, so that the interrupt lands inside the command
# rather than during start-up, then runs it exactly as the console script does (argv=None).
# No simulator: a convex decomposition is one long C call, which Python interrupts only after.
CHILD = """
import sys
sys.argv = ["cmt"] + sys.argv[1:]
from cmt_core.cli import main
print("ready", flush=True)
sys.exit(main())
"""


# A command that swallows KeyboardInterrupt and keeps going, as work stuck in a long native
# call behaves: only the watcher of cmt_core.cli can end it.
STUBBORN = """
import sys, time
sys.argv = ["cmt"] + sys.argv[1:]
from cmt_core.cli import main, maps
def stubborn(args):
    open(args.out + ".partial", "w").close()
    from cmt_core.io import in_flight
    with in_flight(args.out + ".partial"):
        print("working", flush=True)
        while True:
            try:
                time.sleep(0.05)
            except KeyboardInterrupt:
                pass
maps.run = stubborn
print("ready", flush=True)
sys.exit(main())
"""

BUSY = "import time\nt = time.time() + 120\nwhile time.time() < t: pass\n"


def _reset_sigint():
    # a terminal's child starts with SIGINT at its default; test runners (xdist workers) may
    # ignore it, and an ignored SIGINT is inherited, so restore the default in the child
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _interrupt(cmd, wait_for: str, delay: float, timeout: float = 60.0):
    """Start ``cmd``, wait for the line ``wait_for`` and ``delay`` s, send SIGINT; returns
    (exit code, stderr, seconds from the signal to the exit)."""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=_reset_sigint)
    try:
        while proc.stdout.readline().strip() != wait_for:
            assert proc.poll() is None, proc.stderr.read()
        time.sleep(delay)
        assert proc.poll() is None, "the command ended before the interrupt"
        proc.send_signal(signal.SIGINT)
        t0 = time.perf_counter()
        _, stderr = proc.communicate(timeout=timeout)
        return proc.returncode, stderr, time.perf_counter() - t0
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.skipif(os.name != "posix", reason="SIGINT delivery to a child is POSIX-only")
@pytest.mark.parametrize("busy", [0, 2], ids=["idle", "both-cores-busy"])
def test_ctrl_c_stops_a_command_cleanly(tmp_path, busy):
    out = tmp_path / "grasps.json"
    cmd = [sys.executable, "-c", CHILD, "synthesize", "--hand", "shadowhand", "--object", str(MUG),
           "--num", "256", "--out", str(out), "--no-progress", "--simulator", "none"]
    loads = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(busy)]
    try:
        code, stderr, _ = _interrupt(cmd, "ready", 3.0)
    finally:
        for p in loads:
            p.kill()
            p.wait()
    assert code == 130, stderr
    assert "interrupted" in stderr
    assert "Traceback" not in stderr and "Exception ignored" not in stderr, stderr
    assert list(tmp_path.iterdir()) == [], "an interrupted command must leave nothing behind"


@pytest.mark.skipif(os.name != "posix", reason="SIGINT delivery to a child is POSIX-only")
def test_ctrl_c_ends_work_that_does_not_yield_to_it(tmp_path):
    """Work that never lets KeyboardInterrupt through still ends soon after Ctrl-C, with
    the one line, exit code 130, and its file in flight removed."""
    from cmt_core.cli import INTERRUPT_GRACE_S

    out = tmp_path / "maps.npz"
    template = MUG.parent / "mug_hold_handle_shadowhand.json"
    code, stderr, seconds = _interrupt([sys.executable, "-c", STUBBORN, "maps", "--grasps", str(template),
                                        "--out", str(out)], "working", 0.5)
    assert code == 130, stderr
    assert stderr.strip().splitlines()[-1].endswith("nothing is half-written"), stderr
    assert stderr.count("interrupted") == 1
    assert list(tmp_path.iterdir()) == []
    assert INTERRUPT_GRACE_S <= seconds < INTERRUPT_GRACE_S + 10.0  # the grace, plus a loaded machine's delay
