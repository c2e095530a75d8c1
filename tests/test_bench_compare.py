"""The benchmarks' run comparison (benchmarks/compare_runs.py) and bench_run's baseline of a
git revision (exported tree first on PYTHONPATH)."""

import json
import subprocess
import sys

from benchmark_module import ROOT, benchmark


def _output(folder, p_stable=0.25, seconds=1.0, csv="id,max_re\n1,-0.5\n"):
    folder.mkdir()
    (folder / "applications.csv").write_text(csv)
    summary = {"results": {"m": {"p_stable": {"nominal": p_stable}, "x": [1.0, float("nan")]}},
               "data": {"path": str(folder / "p.parquet"), "sha256": str(folder)},
               "provenance": {"seed": 0, "timings": {"data": seconds}, "cpu_timings": {"data": seconds / 2},
                              "executor": {"kind": "in-process"}}}
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder


def test_runs_that_differ_in_timings_only_are_the_same_numbers(tmp_path):
    compare = benchmark("compare_runs").compare
    a, b = _output(tmp_path / "a"), _output(tmp_path / "b", seconds=7.0)
    assert compare(a, b) == ["summary.json .data.path: " + repr(str(a / "p.parquet")) + " against "
                             + repr(str(b / "p.parquet")), f"summary.json .data.sha256: {str(a)!r} against {str(b)!r}"]
    assert compare(a, b, ignore_data_path=True) == []


def test_a_changed_number_or_table_byte_is_reported(tmp_path):
    compare = benchmark("compare_runs").compare
    a = _output(tmp_path / "a")
    b = _output(tmp_path / "b", p_stable=0.2500000000000001)
    c = _output(tmp_path / "c", csv="id,max_re\n1,-0.50\n")
    assert compare(a, b, True) == ["summary.json .results.m.p_stable.nominal: 0.25 against 0.2500000000000001"]
    assert compare(a, c, True) == ["applications.csv: the bytes differ"]
    status = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "compare_runs.py"), str(a), str(b),
                             "--ignore-data-path"], capture_output=True, text=True)
    assert status.returncode == 1 and "p_stable.nominal" in status.stdout


def test_a_baseline_revision_runs_from_its_exported_tree(tmp_path):
    bench = benchmark("bench_run")
    tree = bench.export_revision("HEAD", tmp_path / "src")
    assert (tree / "modelgen" / "__init__.py").is_file() and (tree / "benchmarks" / "bench_run.py").is_file()
    key = f"{sys.executable}@HEAD"
    bench.SOURCES[key] = tree
    try:
        env = bench._source_path(key)
        where = subprocess.run([bench._python(key), "-c", "import modelgen; print(modelgen.__file__)"],
                               env={**bench._env(), **env}, cwd=tmp_path, capture_output=True, text=True, check=True)
    finally:
        del bench.SOURCES[key]
    assert where.stdout.strip() == str(tree / "modelgen" / "__init__.py")
    assert bench._source_path(sys.executable) == {} and bench._python(key) == sys.executable
