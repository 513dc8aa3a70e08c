"""Ctrl-C on a running command: one line, exit code 130, nothing written, no traceback."""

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


@pytest.mark.skipif(os.name != "posix", reason="SIGINT delivery to a child is POSIX-only")
def test_ctrl_c_stops_a_command_cleanly(tmp_path):
    out = tmp_path / "grasps.json"
    cmd = [sys.executable, "-c", CHILD, "synthesize", "--hand", "shadowhand", "--object", str(MUG),
           "--num", "256", "--out", str(out), "--no-progress", "--simulator", "none"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    # a terminal's child starts with SIGINT at its default; test runners (xdist workers) may
    # ignore it, and an ignored SIGINT is inherited, so restore the default in the child
    reset = lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)  # noqa: E731
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, preexec_fn=reset)
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(3.0)
        assert proc.poll() is None, "256 grasps take far longer than 3 s; the command ended early"
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr
    assert "Traceback" not in stderr and "Exception ignored" not in stderr, stderr
    assert list(tmp_path.iterdir()) == [], "an interrupted command must leave nothing behind"
