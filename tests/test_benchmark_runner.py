"""The benchmark runner and ``bbme bench``: frames, modes, rounds, tables, targets, JSON and --fail-below,
on tiny settings (the real measurements and their targets live in ``bench/``)."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import bbme
from bbme import benchmark
from bbme.backends import get_backend
from bbme.benchmark import specs, targets, timing
from bbme.benchmark.report import Measurement, Report, fill_ratios, merge_runs
from bbme.benchmark.specs import BenchConfig, DetectorSetting
from bbme.cli import main

from conftest import SHARED_DATA, skip_without_data

#: A tiny stand-in for the paper setting, so every mode runs in milliseconds.
TINY = BenchConfig("paper", 96, 64, 2, 8, 4, frames=5,
                   detector=(DetectorSetting("paper", True), DetectorSetting("paper", False),
                             DetectorSetting("default", True), DetectorSetting("default", True, pipelined=True)),
                   busy_cores=(1,))
BASELINES = ["opencv-stereobm", "opencv-sad", "numpy"]


def _kernel_engine() -> tuple[str, str]:
    """A bit-exact kernel (backend, variant) that opens here; skips the test if there is none."""
    _, engines = benchmark.select_engines()
    for name, variant in engines:
        backend = get_backend(name)
        if backend.exact and not backend.comparison and backend.family != "numpy":
            try:
                backend.open_stream(TINY.geometry, variant=variant).close()
            except Exception:  # the conformance suite reports broken engines; any working one serves here
                continue
            return name, variant
    pytest.skip("no exact kernel backend runs here")


@pytest.fixture(scope="module")
def tiny_report():
    return benchmark.run_benchmarks(configs=["paper"], backends=BASELINES, frames=3, batch=2, repeats=2,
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
    outs = []
    for stepwise in (False, True):
        stream, feeder = benchmark.open_primed("numpy", "reference", TINY)
        if stepwise:
            driver = benchmark.StepDriver(stream, feeder, benchmark.find_obstacles_for(TINY))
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
    with pytest.raises(ValueError, match="step must be one of"):
        driver.enqueue("download")


def test_timing_percentiles_by_nearest_rank():
    t = timing.Timing.of([k / 1e3 for k in range(100, 0, -1)])  # 1..100 ms, in any order
    assert (t.count, t.p50_ms, t.p99_ms, t.min_ms, t.max_ms) == (100, pytest.approx(50), pytest.approx(99),
                                                                   pytest.approx(1), pytest.approx(100))
    assert t.median_ms == pytest.approx(50.5)
    few = timing.Timing.of([0.001, 0.003, 0.002])
    assert few.p99_ms == pytest.approx(3) and few.p50_ms == pytest.approx(2)
    with pytest.raises(ValueError, match="at least one"):
        timing.Timing.of([])


def test_busy_cores_start_and_stop_their_processes(monkeypatch):
    started = []
    real = subprocess.Popen

    def popen(*args, **kwargs):
        started.append(real(*args, **kwargs))
        return started[-1]

    monkeypatch.setattr(subprocess, "Popen", popen)
    with timing.busy_cores(2):
        assert len(started) == 2 and all(p.poll() is None for p in started)
    assert all(p.poll() is not None for p in started)


def test_rows_modes_rounds_latency_and_ratios(tiny_report):
    rows = tiny_report.measurements
    keys = {(m.backend, m.mode, m.preset, m.maps, m.load) for m in rows}
    for b in BASELINES:
        assert {(b, "pipeline", None, None, 0), (b, "batch 2", None, None, 0), (b, "detector", "paper", True, 0),
                (b, "detector", "paper", False, 0), (b, "detector", "default", True, 0),
                (b, "detector", "paper", True, 1), (b, "detector", "default", True, 1),
                (b, "detector pipelined", "default", True, 0)} <= keys
    assert len(rows) == len(keys) == 8 * len(BASELINES)  # two rounds merged into one row each
    for m in rows:
        assert len(m.fps_runs) == 2 and m.spread[0] <= m.fps <= m.spread[1]
        assert m.frames_timed == 2 * 3  # three calls in each of the two rounds
        if m.mode == "detector pipelined":
            # A frame's result comes at the end of the call after its own: two calls of latency.
            assert 2 * m.min_ms <= m.p50_ms <= m.p99_ms <= 2 * m.max_ms
        else:
            assert 0 < m.min_ms <= m.p50_ms <= m.p99_ms <= m.max_ms
        assert m.memory_constant and m.memory_end["host"] > 0 and m.search
        assert m.target_fps == 30 and m.frames == "host"
        assert set(m.ratios) == set(BASELINES), m.ratios
        assert m.ratios[m.family] == pytest.approx(1.0)
    sbm = next(m for m in rows if m.family == "opencv-stereobm" and m.mode == "pipeline")
    ref = next(m for m in rows if m.family == "numpy" and m.mode == "pipeline")
    assert ref.ratios["opencv-stereobm"] == pytest.approx(ref.fps / sbm.fps)
    assert [m.family for m in rows][-1] == "numpy"  # kernels, comparison engines, then the reference
    steps = {s.backend: s for s in tiny_report.steps}
    assert set(steps) == set(BASELINES) and steps["numpy"].device_ms is None  # host engines: the host's clock
    assert set(steps["numpy"].median_ms) == set(benchmark.STEPS)
    assert len(tiny_report.machine["load_average_rounds"]) == 2


def test_merging_rounds_takes_medians():
    base = dict(backend="x", variant="v", family="f", kind="cpu", exact=True, comparison=False, config="paper",
                mode="pipeline", search="s", target_fps=30.0, memory_start={}, memory_end={},
                rss_start=0, rss_end=0)
    runs = [Measurement.from_timing(timing.Timing.of([t / 1e3] * 3), 1, **base) for t in (1.0, 4.0, 2.0)]
    (merged,) = merge_runs(runs)
    assert merged.fps == pytest.approx(500) and merged.spread == (pytest.approx(250), pytest.approx(1000))
    assert merged.frames_timed == 9 and merged.median_ms == pytest.approx(2.0)


def test_tables_and_json_are_well_formed(tiny_report, tmp_path):
    header, rows = _parse_table(benchmark.results_table(tiny_report))
    assert header[:12] == ["backend", "variant", "config", "mode", "preset", "maps", "busy", "frames", "fps",
                           "p50 ms", "p99 ms", "device ms"]
    assert {"x StereoBM", "x same SAD", "x DIS", "x reference"} <= set(header)
    assert len(rows) == len(tiny_report.measurements)
    for row, m in zip(rows, tiny_report.measurements):
        assert row[0] == m.backend and float(row[8].split()[0]) == pytest.approx(m.fps, rel=0.01, abs=0.06)
        assert "[" in row[8]  # the rounds' range
    for preset in ("paper", "default"):
        summary_header, summary_rows = _parse_table(benchmark.summary_table(tiny_report, preset))
        assert summary_header[:3] == ["backend", "variant", "paper fps (p50/p99 ms)"]
        assert [r[0] for r in summary_rows] == BASELINES
    _, searches = _parse_table(benchmark.searches_table(tiny_report))
    assert any("numDisparities 16" in r[3] and "bbme searches 9" in r[3] for r in searches)
    _, step_rows = _parse_table(benchmark.steps_table(tiny_report))
    assert len(step_rows) == len(BASELINES)
    text = benchmark.format_report(tiny_report, markdown=True)
    assert "Machine:" in text and "Versions:" in text and "`test`" in text and "default preset" in text
    assert "Thread settings in the environment: " in text

    path = tmp_path / "bench.json"
    tiny_report.write_json(str(path))
    data = json.loads(path.read_text())
    assert data["machine"]["cpu"] and data["machine"]["logical_cores"] >= 1
    for key in ("python", "numpy", "opencv", "warp", "pyopencl", "pocl"):
        assert key in data["versions"]
    assert data["versions"]["numpy"] == np.__version__
    # A run's JSON tabulates again exactly as the run did, also through bench/render_json.py.
    again = benchmark.Report.from_dict(data)
    assert benchmark.format_report(again, markdown=True) == text and again.as_dict() == data
    script = Path(__file__).resolve().parents[1] / "bench" / "render_json.py"
    rendered = subprocess.run([sys.executable, str(script), str(path)], capture_output=True, text=True, check=True)
    assert rendered.stdout == text + "\n"
    assert len(data["measurements"]) == len(tiny_report.measurements)
    assert all(m["memory_constant"] and "memory_per_stream" in m and m["runs"] == 2 for m in data["measurements"])
    assert data["configs"]["paper"]["width"] == TINY.width and data["settings"]["repeats"] == 2


def _row(**fields) -> Measurement:
    base = dict(backend="k", variant="v", family="opencl", kind="cpu", exact=True, comparison=False, config="paper",
                mode="detector", search="s", target_fps=30.0, memory_start={}, memory_end={},
                rss_start=0, rss_end=0, preset="paper", maps=True, load=0)
    fps, batch = fields.pop("fps"), fields.pop("batch", 1)
    return Measurement.from_timing(timing.Timing.of([batch / fps]), batch, **{**base, **fields})


def _report(rows) -> Report:
    report = Report(started="", command=[], quick=False, settings={}, machine={}, versions={}, unavailable={},
                    configs={}, measurements=rows, config_objects={"paper": benchmark.CONFIGS["paper"]})
    fill_ratios(rows)
    return report


def test_targets_aggregate_min_max_best_vs_and_ratios():
    rows = [_row(backend="a", fps=5000.0), _row(backend="a", maps=False, fps=5500.0),
            _row(backend="b", fps=20.0), _row(backend="b", maps=False, fps=100.0),
            _row(backend="a", preset="default", fps=900.0), _row(backend="a", preset="default", maps=False, fps=950.0),
            _row(backend="s", family="opencv-stereobm", exact=False, comparison=True, fps=1000.0)]
    found = {t["target"]: t for t in targets.evaluate_targets(_report(rows))}
    every = found["every kernel backend >= 30 fps at the paper setting, whole detector, both presets, host frames"]
    assert every["met"] is False and every["measured"] == pytest.approx(20.0) and every["by"].startswith("b/")
    best = found["best CPU backend >= 4000 fps at the paper setting, paper preset, whole detector, host frames"]
    assert best["met"] is True and best["by"].startswith("a/") and "p99_ms" in best
    maps = found["paper preset, maps=True within 20 % of maps=False, best CPU backend"]
    assert maps["measured"] == pytest.approx(5000 / 5500, abs=1e-3) and maps["met"] is True
    assert found["Detector() (default preset, maps=True) within 20 % of maps=False, best CPU backend"]["met"]
    assert found["best CPU backend >= 1000 fps at the paper setting, default preset (tracking included)"]["met"] \
        is False
    assert all(t["met"] is not None for t in found.values())  # no busy-core rows: those reports are absent
    # The comparison engine is never a kernel: it neither meets nor fails a kernel target.
    assert all(not t["by"].startswith("s/") for t in found.values())


def test_gpu_targets_carry_the_bound_and_row_targets_come_from_the_spec():
    rows = [_row(backend="g", kind="gpu", mode="resident batch 64", batch=64, preset=None, maps=None,
                 frames="device (preloaded)", fps=70000.0),
            _row(backend="g", kind="gpu", mode="batch 64", batch=64, preset=None, maps=None, fps=15000.0)]
    report = _report(rows)
    report.copy_bandwidth = {"g": {"bytes": 1, "pinned_h2d_bytes_s": 20e9}}
    found = [t for t in targets.evaluate_targets(report) if "batched" in t["target"] or "64 streams" in t["target"]]
    device, host = sorted(found, key=lambda t: t["measured"], reverse=True)
    assert device["met"] is False and device["bound"] == "memory + launches" and device["fraction_of_bound"] < 0.1
    assert host["met"] is None and "20.0 GB/s (measured)" in host["bound"]
    # 64 frames of 921,600 bytes at 20 GB/s take 2.9 ms: the copy bounds host frames near 21,000 frames/s.
    assert 20000 < host["bound_fps"] < 22000 and host["fraction_of_bound"] == pytest.approx(15000 / host["bound_fps"],
                                                                                            rel=1e-3)
    assert benchmark.target_fps("paper", "resident batch 64", "gpu") == 100000
    assert benchmark.target_fps("1080p", "resident", "gpu") == 10000
    assert benchmark.target_fps("paper", "pipeline", "cpu") == 30


def test_every_spec_target_is_well_formed():
    config_names = set(specs.configs())
    assert set(specs.default_configs()) <= config_names and set(specs.quick_configs()) <= config_names
    assert specs.paper_config() in config_names
    for target in specs.targets_spec()["targets"]:
        assert target.get("aggregate", "max") in ("min", "max", "best")
        assert target.get("engines", "kernel") in ("kernel", "any")
        metric = target.get("metric", "fps")
        assert metric in ("fps", "vs") or metric.split(":")[0] == "ratio"
        assert set(target["rows"]) <= {"config", "mode", "preset", "maps", "load", "batch"}
        assert target["rows"].get("config", specs.paper_config()) in config_names
    bound = benchmark.gpu_bound(benchmark.CONFIGS["1080p"])
    assert bound["copy_bound_fps"] == pytest.approx(25e9 / (1920 * 1080 * 3))
    assert bound["host_bound_fps"] < bound["bound_fps"] < bound["launch_bound_fps"]


def test_a_clip_configuration_without_data_is_skipped_with_a_note():
    config = replace(TINY, name="clip", clip="nowhere/%05d.jpg", detector=(), busy_cores=())
    report = benchmark.run_benchmarks(configs=["clip"], backends=["numpy"], frames=1, batch=1,
                                      custom_configs={"clip": config}, command=["test"])
    assert report.measurements == [] and not report.errors
    assert report.notes and report.notes[0].startswith("clip: not measured: no data folder")


def test_real_clip_frames_are_the_centre_of_the_davis_clip():
    skip_without_data("davis2016/JPEGImages/480p/lucia/%05d.jpg")
    config = benchmark.CONFIGS["davis"]
    frames = benchmark.bench_frames(config, SHARED_DATA)
    assert frames.shape == (config.frames, 480, 640, 3) and frames.dtype == np.uint8
    assert all(np.any(a != b) for a, b in zip(frames, frames[1:]))


def test_device_clock_of_an_opencl_stream():
    name = next((n for n in ("opencl:0:0", "opencl") if n in __import__("bbme").backends()), None)
    if name is None:
        pytest.skip("no OpenCL device here")
    stream, feeder = benchmark.open_primed(name, get_backend(name).default_variant, TINY)
    try:
        clock = benchmark.device_clock(stream)
        ordinary = stream.queue
        with clock.active():
            assert stream.queue is not ordinary
            start = clock.mark()
            stream.upload(feeder.next())
            stream.preprocess()
            end = clock.mark()
            assert clock.seconds(start, end) > 0
        assert stream.queue is ordinary
    finally:
        stream.close()
    assert benchmark.device_clock(get_backend("numpy").open_stream(TINY.geometry)) is None


def test_bad_arguments_raise_before_timing():
    with pytest.raises(ValueError, match="configs must be among"):
        benchmark.run_benchmarks(configs=["nope"], backends=["numpy"])
    with pytest.raises(ValueError, match="variants must be variants"):
        benchmark.run_benchmarks(configs=["paper"], backends=["numpy"], variants=["warpdrive"])
    with pytest.raises(ValueError, match="backend must be"):
        benchmark.run_benchmarks(configs=["paper"], backends=["nonsense"])
    with pytest.raises(ValueError, match="seconds must be"):
        benchmark.run_benchmarks(configs=["paper"], backends=["numpy"], seconds=0)
    with pytest.raises(ValueError, match="repeats must be >= 1"):
        benchmark.run_benchmarks(configs=["paper"], backends=["numpy"], repeats=0)


def test_fail_below_selects_only_slow_kernel_rows():
    name, variant = _kernel_engine()
    config = replace(TINY, detector=(DetectorSetting("paper", True),), busy_cores=())
    report = benchmark.run_benchmarks(configs=["paper"], backends=[name] + BASELINES, frames=2, batch=1,
                                      variants=[variant, "stereobm", "sad", "reference"],
                                      custom_configs={"paper": config}, command=["test"])
    assert not report.errors, report.errors
    kernel_rows = [m for m in report.measurements if m.backend == name]
    assert {m.mode for m in kernel_rows} == {"pipeline", "detector"}
    assert benchmark.fail_below(report, 1e12) == kernel_rows  # never the baselines, exact or not
    assert benchmark.fail_below(report, 1e-3) == []


def test_cli_table_json_and_fail_below(tmp_path, capsys):
    out = tmp_path / "b.json"
    assert main(["bench", "--configs", "paper", "--backends", "opencv-stereobm", "--frames", "2",
                 "--batch", "1", "--quick", "--json", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "opencv-stereobm" in printed and "| backend" in printed
    data = json.loads(out.read_text())
    assert data["command"][:6] == ["bbme", "bench", "--configs", "paper", "--backends", "opencv-stereobm"]
    assert {m["backend"] for m in data["measurements"]} == {"opencv-stereobm"}
    # --fail-below needs the paper setting in the run ...
    assert main(["bench", "--configs", "1080p", "--fail-below", "30", "--quiet"]) == 2
    # ... and a kernel backend measured there: comparison engines alone prove nothing.
    assert main(["bench", "--configs", "paper", "--backends", "opencv-stereobm,opencv-sad", "--frames", "1",
                 "--batch", "1", "--quick", "--fail-below", "30", "--quiet"]) == 1
    assert "no bit-exact kernel backend was measured" in capsys.readouterr().err


def test_cli_fail_below_triggers_on_a_kernel_backend(capsys):
    name, variant = _kernel_engine()
    args = ["bench", "--configs", "paper", "--backends", name, "--variants", variant, "--frames", "2",
            "--batch", "1", "--quick", "--quiet"]
    assert main(args + ["--fail-below", "1e9"]) == 1
    assert "below --fail-below" in capsys.readouterr().err
    assert main(args + ["--fail-below", "0.001"]) == 0


def test_the_machine_record_names_the_thread_settings(monkeypatch, tiny_report):
    from bbme.benchmark.machine import THREAD_VARIABLES, machine_info

    for name in THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    assert machine_info()["thread_settings"] == {}
    monkeypatch.setenv("POCL_MAX_PTHREAD_COUNT", "1")
    record = machine_info()
    assert record["thread_settings"] == {"POCL_MAX_PTHREAD_COUNT": "1"}
    text = benchmark.format_report(replace(tiny_report, machine=record), markdown=True)
    assert "Thread settings in the environment: POCL_MAX_PTHREAD_COUNT=1." in text


def test_the_machine_record_names_the_opencl_cpu_devices_and_their_platform(tiny_report):
    """Which PoCL ran (the wheel's or the system's) changes the figures: the record says it."""
    from bbme.backends import get_backend
    from bbme.benchmark.machine import machine_info

    cpus = [n for n in bbme.backends() if n.startswith("opencl:") and get_backend(n).kind == "cpu"]
    if not cpus:
        pytest.skip("no OpenCL CPU device here")  # CI requires one (BBME_REQUIRE_BACKENDS)
    record = machine_info([*cpus, "numpy"])
    assert record["opencl_cpus"] == [f"{n}: {get_backend(n).description}" for n in cpus]
    assert all("platform" in line for line in record["opencl_cpus"])
    text = benchmark.format_report(replace(tiny_report, machine=record), markdown=True)
    assert "OpenCL CPU devices: " + "; ".join(record["opencl_cpus"]) in text
    assert machine_info(["numpy"])["opencl_cpus"] == []
