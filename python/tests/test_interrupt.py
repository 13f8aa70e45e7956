import _thread
import threading
import time

import pytest

import sanding
from conftest import THREADS, same_run


def test_keyboard_interrupt_checkpoints_and_resume_finishes_identically(tiny, reference, tmp_path):
    out = tmp_path / "stopped"
    # Early enough to land in preparation or the first iterations: either way the run
    # stops at the end of a flow iteration with a checkpoint.
    timer = threading.Timer(1.0, _thread.interrupt_main)
    timer.start()
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt, match="resume"):
        sanding.run(tiny, out=out, threads=THREADS, progress=False)
    timer.join()
    assert time.monotonic() - t0 < 60
    assert (out / "checkpoint.bin").exists()
    assert not (out / "summary.json").exists()
    stopped = sanding.open_run(out)
    assert not stopped.finished
    assert 1 <= len(stopped.series) < sanding.open_run(reference).summary["flow_iterations"]
    # The interpreter is alive and the folder continues to the same end.
    run = sanding.resume(out, threads=THREADS, progress=False)
    assert run.finished
    same_run(out, reference)


def test_stop_after_then_resume(tiny, reference, tmp_path):
    out = tmp_path / "partial"
    with pytest.raises(sanding.RunError, match="interrupted at flow iteration 2"):
        sanding.run(tiny, out=out, threads=THREADS, progress=False, stop_after=2)
    sanding.resume(out, threads=THREADS, progress=False)
    same_run(out, reference)
