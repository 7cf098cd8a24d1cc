"""Results: structured arrays on the grid, CSV that fmpy reads, partial results."""

from __future__ import annotations

import math

import tracemalloc

import numpy as np
import pytest
from fmpy.util import read_csv as fmpy_read_csv

from fmi_pd.blocks import Expression, PDLaw
from fmi_pd.sim import FMUBlock, Loop, read_csv, write_csv
from fmi_pd.sim.results import Recorder, read_rows, result_dtype
from fmi_pd.build import builtin_fmu


def _result():
    loop = Loop(step=0.01)
    loop.add("plant", FMUBlock(builtin_fmu("AGV"), "CS"))
    loop.add("ref", Expression(lambda t: (math.sin(t), math.cos(t)), ["r", "dr"]))
    loop.add("pd", PDLaw(a=5.0, G=3.0))
    loop.connect(["ref.r", "ref.dr", "plant.y", "plant.dy"], ["pd.r", "pd.dr", "pd.y", "pd.dy"])
    loop.connect("pd.u", "plant.u")
    return loop.signal_names(), loop.run(1.0)


def test_result_is_a_structured_array_time_first():
    names, result = _result()
    assert result.dtype.names == tuple(names)
    assert names[:3] == ["time", "plant.y", "plant.dy"]  # FMU ports as in modelDescription
    assert all(result.dtype[name] == np.float64 for name in names)
    assert result.shape == (101,) and result["time"][-1] == 1.0


def test_csv_round_trips_through_fmpy(tmp_path):
    _, result = _result()
    path = tmp_path / "run.csv"
    write_csv(result, path)
    assert path.read_text().splitlines()[0].startswith('"time","plant.y","plant.dy"')
    back = fmpy_read_csv(path)
    assert back.dtype.names == result.dtype.names
    for name in result.dtype.names:
        assert np.array_equal(back[name], result[name])  # 17 digits: bit for bit
    assert np.array_equal(read_csv(path), back)


def test_csv_keeps_non_finite_values_of_a_failed_run(tmp_path):
    recorder = Recorder(["time", "x"], 3)
    recorder.chunk(0)[:2] = [[0.0, 1.0], [0.1, -np.inf]]
    recorder.counter.value = 2
    partial = recorder.result()
    write_csv(partial, tmp_path / "partial.csv")
    back = fmpy_read_csv(tmp_path / "partial.csv")
    assert len(back) == 2 and back["x"][1] == -np.inf


def test_bad_names_are_refused():
    with pytest.raises(ValueError):
        result_dtype(["t", "x"])
    with pytest.raises(ValueError):
        result_dtype(["time", "x", "x"])
    table = np.zeros(2, dtype=[("time", float), ('a,b', float)])
    with pytest.raises(ValueError):
        write_csv(table, "unused.csv")


def test_a_recorder_file_keeps_the_completed_rows_for_another_reader(tmp_path):
    """Rows go to the file in chunks as they come; a reader gets the completed ones (and the
    block that was active), e.g. after the writing process died."""
    Recorder.CHUNK_ROWS, chunk = 4, Recorder.CHUNK_ROWS
    try:
        recorder = Recorder(["time", "x"], 10, tmp_path / "rows", blocks=["plant", "pd"])
        for n in range(7):
            recorder.chunk(n // recorder.chunk_rows)[n % recorder.chunk_rows] = [0.1 * n, n]
            recorder.counter.value = n + 1
        recorder.active.value = 1
        rows, active = read_rows(tmp_path / "rows")
        assert len(rows) == 7 and rows["x"].tolist() == list(range(7)) and active == "pd"
        assert len(recorder._chunks) == 2  # nothing allocated for rows not yet reached
        np.testing.assert_array_equal(recorder.result()["x"], rows["x"])
        recorder.close()
    finally:
        Recorder.CHUNK_ROWS = chunk


def test_a_recorder_for_5e7_rows_allocates_one_chunk_at_a_time():
    """stop_time = 50000 s at 1 ms: the rows of the whole run (3.2 GB for 8 columns) are not
    allocated; the first row makes one chunk of CHUNK_ROWS rows."""
    names = ["time", *(f"c{i}" for i in range(7))]
    tracemalloc.start()
    try:
        recorder = Recorder(names, 50_000_000)
        recorder.chunk(0)[0] = np.arange(8.0)
        recorder.counter.value = 1
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    chunk_bytes = Recorder.CHUNK_ROWS * len(names) * 8
    assert chunk_bytes <= peak < 2 * chunk_bytes + 2**20
    assert recorder.result()["c6"].tolist() == [7.0]
