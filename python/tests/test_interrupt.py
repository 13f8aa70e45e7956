import _thread
import threading
import time

import pytest

import sanding
from conftest import THREADS, same_run


def test_keyboard_interrupt_checkpoints_and_resume_finishes_identically(tiny, reference, tmp_path):
    out = tmp_path / "stopped"
    # A run in another thread at the same time: the interrupt is the main thread's alone.
    other = tmp_path / "other"
    errors = []

    def go():
        try:
            sanding.run(tiny, out=other, threads=1, progress=False)
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    bystander = threading.Thread(target=go)
    bystander.start()
    # Early enough to land in preparation or the first iterations: either way the run
    # stops at the end of a flow iteration with a checkpoint.
    timer = threading.Timer(1.0, _thread.interrupt_main)
    timer.start()
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt, match="resume"):
        sanding.run(tiny, out=out, threads=THREADS, progress=False)
    timer.join()
    assert time.monotonic() - t0 < 90
    assert (out / "checkpoint.bin").exists()
    assert not (out / "summary.json").exists()
    stopped = sanding.open_run(out)
    assert not stopped.finished
    assert 1 <= len(stopped.series) < sanding.open_run(reference).summary["flow_iterations"]
    # The interpreter is alive and the folder continues to the same end.
    run = sanding.resume(out, threads=THREADS, progress=False)
    assert run.finished
    same_run(out, reference)
    bystander.join()
    assert errors == []
    same_run(other, reference)


def test_a_cancel_token_stops_a_run_in_another_thread(tiny, reference, tmp_path):
    out = tmp_path / "cancelled"
    token = sanding.Cancel()
    errors = []

    def go():
        try:
            sanding.run(tiny, out=out, threads=THREADS, progress=False, cancel=token)
        except BaseException as e:  # noqa: BLE001 - inspected below
            errors.append(e)

    t = threading.Thread(target=go)
    t.start()
    time.sleep(0.5)
    assert token.request()
    t.join()
    assert len(errors) == 1 and isinstance(errors[0], sanding.RunError)
    assert "interrupted at flow iteration 1" in str(errors[0])
    assert (out / "checkpoint.bin").exists() and not (out / "summary.json").exists()
    token.reset()
    sanding.resume(out, threads=THREADS, progress=False, cancel=token)
    same_run(out, reference)


def test_stop_after_then_resume(tiny, reference, tmp_path):
    out = tmp_path / "partial"
    with pytest.raises(sanding.RunError, match="interrupted at flow iteration 2"):
        sanding.run(tiny, out=out, threads=THREADS, progress=False, stop_after=2)
    sanding.resume(out, threads=THREADS, progress=False)
    same_run(out, reference)
