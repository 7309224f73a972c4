"""The benchmark runner and ``bbme bench``: frames, tables, JSON and --fail-below, on tiny settings."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bbme import benchmark
from bbme.backends import get_backend
from bbme.cli import main

#: A tiny stand-in for the paper setting, so batched mode and --fail-below run in milliseconds.
TINY = benchmark.BenchConfig("paper", 96, 64, 2, 8, 4, frames=5)
BASELINES = ["opencv-stereobm", "numpy"]


def _kernel_engine() -> tuple[str, str]:
    """A bit-exact kernel (backend, variant) that opens here; skips the test if there is none."""
    _, engines = benchmark.select_engines()
    for name, variant in engines:
        backend = get_backend(name)
        if backend.exact and backend.family != "numpy":
            try:
                backend.open_stream(TINY.geometry, variant=variant).close()
            except Exception:  # the conformance suite reports broken engines; any working one serves here
                continue
            return name, variant
    pytest.skip("no exact kernel backend runs here")


@pytest.fixture(scope="module")
def tiny_report():
    return benchmark.run_benchmarks(configs=["paper"], backends=BASELINES, frames=3, batch=2,
                                    custom_configs={"paper": TINY}, command=["test"])


def _parse_table(text: str) -> tuple[list[str], list[list[str]]]:
    lines = text.strip().splitlines()
    cells = [[c.strip() for c in line.strip().strip("|").split("|")] for line in lines]
    assert all(set(c) <= set("-:") for c in cells[1]), "second line must be the rule"
    assert all(len(row) == len(cells[0]) for row in cells), "every row must have the header's columns"
    return cells[0], cells[2:]


def test_feeder_walks_neighbouring_frames_and_streams_differ():
    frames = np.arange(5, dtype=np.uint8)[:, None, None, None] * np.ones((1, 4, 4, 3), np.uint8)
    feeder = benchmark.FrameFeeder(frames)
    seen = [int(feeder.next()[0, 0, 0, 0]) for _ in range(20)]
    assert set(seen) == set(range(5))
    assert all(abs(a - b) == 1 for a, b in zip(seen, seen[1:])), seen
    batched = benchmark.FrameFeeder(frames, batch=3)
    first = batched.next().copy()
    second = batched.next()
    assert first.shape == (3, 4, 4, 3)
    assert len({int(first[j, 0, 0, 0]) for j in range(3)}) == 3
    assert not np.shares_memory(first, second)


def test_step_driver_computes_what_run_computes():
    config = TINY
    outs = []
    for stepwise in (False, True):
        stream, feeder = benchmark.open_primed("numpy", "reference", config)
        if stepwise:
            driver = benchmark.StepDriver(stream, feeder, benchmark.find_obstacles_for(config))
            driver.prepare()
            for step in benchmark.STEPS:
                driver.step(step)
            outs.append(driver._outputs[0])
        else:
            outs.append(stream.run(feeder.next(), maps=False)[0])
    for key in ("histogram", "projection", "column_top", "column_bottom"):
        np.testing.assert_array_equal(getattr(outs[0], key), getattr(outs[1], key))
    with pytest.raises(ValueError, match="step must be one of"):
        driver.step("teleport")


def test_report_rows_ratios_and_memory(tiny_report):
    rows = tiny_report.measurements
    assert {(m.backend, m.mode) for m in rows} == {
        (b, mode) for b in BASELINES for mode in ("pipeline", "batch 2")}
    for m in rows:
        assert m.frames_timed == 3 and m.fps > 0 and m.median_ms > 0
        assert m.fps == pytest.approx(m.batch * 1e3 / m.median_ms)
        assert m.memory_constant and m.memory_end["host"] > 0
        assert m.target_fps == benchmark.REALTIME_FPS
    sbm = next(m for m in rows if m.family == "opencv-stereobm" and m.mode == "pipeline")
    ref = next(m for m in rows if m.family == "numpy" and m.mode == "pipeline")
    assert sbm.ratio_stereobm == pytest.approx(1.0) and ref.ratio_reference == pytest.approx(1.0)
    assert ref.ratio_stereobm == pytest.approx(ref.fps / sbm.fps)
    # Rows are ordered kernels, comparison engines, then the reference.
    assert [m.family for m in rows][-1] == "numpy"
    steps = {s.backend: s for s in tiny_report.steps}
    assert set(steps) == set(BASELINES)
    assert set(steps["numpy"].median_ms) == set(benchmark.STEPS)
    assert steps["numpy"].costliest in benchmark.STEPS


def test_table_and_json_are_well_formed(tiny_report, tmp_path):
    header, rows = _parse_table(benchmark.results_table(tiny_report))
    assert header[:6] == ["backend", "variant", "config", "mode", "fps", "ms/frame"]
    assert len(rows) == len(tiny_report.measurements)
    for row, m in zip(rows, tiny_report.measurements):
        assert row[0] == m.backend and float(row[4]) == pytest.approx(m.fps, rel=0.01, abs=0.06)
    _, step_rows = _parse_table(benchmark.steps_table(tiny_report))
    assert len(step_rows) == 2
    summary_header, summary_rows = _parse_table(benchmark.summary_table(tiny_report))
    assert summary_header == ["backend", "variant", "paper", "paper batch 2"]
    assert [r[0] for r in summary_rows] == BASELINES
    assert summary_rows[1][2].endswith("x)")  # the reference's ratio to StereoBM
    text = benchmark.format_report(tiny_report, markdown=True)
    assert "Machine:" in text and "Versions:" in text and "`test`" in text

    path = tmp_path / "bench.json"
    tiny_report.write_json(str(path))
    data = json.loads(path.read_text())
    assert data["machine"]["cpu"] and data["machine"]["logical_cores"] >= 1
    for key in ("python", "numpy", "opencv", "warp", "pyopencl", "pocl"):
        assert key in data["versions"]
    assert data["versions"]["numpy"] == np.__version__
    assert len(data["measurements"]) == len(tiny_report.measurements)
    assert all(m["memory_constant"] and "memory_per_stream" in m for m in data["measurements"])
    assert data["configs"]["paper"]["width"] == TINY.width


def test_bad_arguments_raise_before_timing():
    with pytest.raises(ValueError, match="configs must be among"):
        benchmark.run_benchmarks(configs=["nope"], backends=["numpy"])
    with pytest.raises(ValueError, match="variants must be variants"):
        benchmark.run_benchmarks(configs=["paper"], backends=["numpy"], variants=["warpdrive"])
    with pytest.raises(ValueError, match="backend must be"):
        benchmark.run_benchmarks(configs=["paper"], backends=["nonsense"])
    with pytest.raises(ValueError, match="seconds must be"):
        benchmark.run_benchmarks(configs=["paper"], backends=["numpy"], seconds=0)


def test_fail_below_selects_only_slow_kernel_rows():
    name, variant = _kernel_engine()
    report = benchmark.run_benchmarks(configs=["paper"], backends=[name] + BASELINES, frames=2, batch=1,
                                      variants=[variant, "stereobm", "reference"],
                                      custom_configs={"paper": TINY}, command=["test"])
    assert not report.errors, report.errors
    kernel_rows = [m for m in report.measurements if m.backend == name]
    assert kernel_rows
    assert benchmark.fail_below(report, 1e12) == kernel_rows  # never the baselines
    assert benchmark.fail_below(report, 1e-3) == []


def test_cli_table_json_and_fail_below(tmp_path, capsys):
    out = tmp_path / "b.json"
    assert main(["bench", "--configs", "paper", "--backends", "opencv-stereobm", "--frames", "2",
                 "--batch", "1", "--json", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "opencv-stereobm" in printed and "| backend" in printed
    data = json.loads(out.read_text())
    assert data["command"][:6] == ["bbme", "bench", "--configs", "paper", "--backends", "opencv-stereobm"]
    assert [m["backend"] for m in data["measurements"]] == ["opencv-stereobm"]
    # --fail-below needs the paper setting in the run.
    assert main(["bench", "--configs", "1080p", "--fail-below", "30", "--quiet"]) == 2


def test_cli_fail_below_triggers_on_a_kernel_backend(capsys):
    name, variant = _kernel_engine()
    args = ["bench", "--configs", "paper", "--backends", name, "--variants", variant, "--frames", "2",
            "--batch", "1", "--quiet"]
    assert main(args + ["--fail-below", "1e9"]) == 1
    assert "below --fail-below" in capsys.readouterr().err
    assert main(args + ["--fail-below", "0.001"]) == 0
