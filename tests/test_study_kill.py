"""A killed study leaves no "leaked semaphore" warnings: multiprocessing's resource tracker still
removes the pool's semaphores, without a warning on the study's stderr after its last line."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

CHILD = r"""
import time
from hsc.study.pool import TrialPool, TrialJob
from hsc.study.design import TrialSpec

pool = TrialPool("local", workers=2)
print("pool", flush=True)
list(pool.run([TrialJob(k, TrialSpec(k, "SHR", 1, False, k), "tests.test_study_kill:slow_trial", {}, None, None,
                        1.0) for k in range(2)]))
"""


def slow_trial(condition, **kwargs):  # the pool's trial function: runs until the kill
    time.sleep(60)


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="no SIGKILL here")
@pytest.mark.parametrize("sig", ["SIGKILL", "SIGTERM"])
def test_a_killed_pool_leaves_no_semaphore_warning(sig: str) -> None:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([os.getcwd(), os.environ.get("PYTHONPATH", "")])}
    child = subprocess.Popen([sys.executable, "-c", CHILD], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env=env)
    assert child.stdout is not None and child.stdout.readline().strip() == "pool"
    time.sleep(2.0)  # the workers run their trials
    child.send_signal(getattr(signal, sig))
    child.wait(10)  # reaped: the workers see their parent gone and leave, the tracker cleans up
    _, err = child.communicate(timeout=30)  # until every process holding its stderr has ended
    assert "Traceback" not in err, err
    assert "leaked semaphore" not in err, err
