import json
import threading

import numpy as np
import pytest

import sanding
from conftest import THREADS, same_run


def test_run_writes_what_the_cli_writes(tiny, reference, tmp_path):
    run = sanding.run(tiny, out=tmp_path / "py", threads=THREADS, progress=False)
    assert run.finished
    same_run(run.path, reference)


def test_run_reads_the_folder_through_typed_tables(reference):
    run = sanding.open_run(reference)
    s = run.summary
    assert s["name"] == "tiny" and s["flow_iterations"] >= 4
    series = run.series
    n = s["flow_iterations"]
    assert len(series) == n
    assert list(series.columns)[:4] == ["time_s", "step", "load_step", "produced_mass_g"]
    assert series["step"].dtype == np.uint64 and series["time_s"].dtype == np.float64
    assert series["produced_mass_g"].iloc[-1] == pytest.approx(s["produced_mass_g"], rel=1e-12)
    breaks = run.breaks
    assert set(breaks["mode"]) <= {"tension", "shear", "removal"}
    assert len(breaks) == len((reference / "breaks.csv").read_text().splitlines()) - 1
    assert len(run.produced) > 0 and len(run.blocks) > 0 and len(run.rings) > 0
    assert run.scenario["run.name"] == "tiny"
    figs = [p.name for p in run.figures]
    assert "sand.png" in figs and all(p.exists() for p in run.figures)
    with pytest.raises(KeyError):
        run.table("nope")


def test_tables_without_pandas_are_numpy_columns(reference, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_pandas(name, *a, **k):
        if name == "pandas":
            raise ImportError("no pandas here")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    series = sanding.open_run(reference).series
    assert isinstance(series, dict)
    assert isinstance(series["time_s"], np.ndarray) and series["time_s"].dtype == np.float64


def test_open_run_of_a_missing_folder_names_it(tmp_path):
    with pytest.raises(sanding.RunError, match="not a run folder"):
        sanding.open_run(tmp_path / "missing")


def test_a_finished_folder_is_not_overwritten(reference, tiny):
    with pytest.raises(sanding.RunError, match="finished run"):
        sanding.run(tiny, out=reference, progress=False)


def test_two_runs_in_two_threads_are_independent(tiny, reference, tmp_path):
    outs = [tmp_path / "a", tmp_path / "b"]
    errors = []

    def go(out):
        try:
            sanding.run(tiny, out=out, threads=1, progress=False)
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    ts = [threading.Thread(target=go, args=(o,)) for o in outs]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert errors == []
    # Results do not depend on the thread count, so both equal the two-thread CLI run.
    for o in outs:
        same_run(o, reference)


def test_cases_of_an_ensemble_folder(reference, tmp_path):
    import shutil

    top = tmp_path / "ensemble"
    top.mkdir()
    (top / "scenario.toml").write_text((reference / "scenario.toml").read_text())
    for k in (2, 1):
        shutil.copytree(reference, top / f"seed={k}")
    cases = sanding.open_run(top).cases
    assert [c.path.name for c in cases] == ["seed=1", "seed=2"]
    assert all(c.finished and len(c.series) > 0 for c in cases)
    assert sanding.open_run(reference).cases == []
