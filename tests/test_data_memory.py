"""A procedure ten times the paper's size streams in bounded memory."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

N_APPS, N = 4610, 5000  # 10 x 461 applications of 50 s at 100 Hz = 23 million samples


@pytest.fixture(scope="module")
def big_file(tmp_path_factory):
    """Cheap to write: values repeat per application, so Parquet dictionary-encodes them."""
    path = tmp_path_factory.mktemp("big") / "big.parquet"
    t = np.arange(N) * 0.01                      # time restarts in every application
    mu = 0.4 + 0.01 * np.sin(t)
    per_group = 200
    schema = pa.schema([(c, pa.int64() if c == "application" else pa.float64()) for c in
                        ("time", "application", "mu", "temperature", "normal_force", "velocity")])
    with pq.ParquetWriter(path, schema) as writer:
        for lo in range(0, N_APPS, per_group):
            k = min(per_group, N_APPS - lo)
            rows = k * N
            writer.write_table(pa.table({
                "time": np.tile(t, k), "application": np.repeat(np.arange(lo + 1, lo + k + 1), N),
                "mu": np.tile(mu, k), "temperature": np.full(rows, 120.0),
                "normal_force": np.full(rows, 200.0), "velocity": np.full(rows, 3.0)},
                schema=schema))
    return path


@pytest.mark.slow
def test_streaming_peak_memory(big_file):
    # VmHWM is the peak of the child's own memory; ru_maxrss would also count the parent's
    # resident size at fork time (Linux keeps the high-water mark across exec)
    script = (
        "import sys\n"
        "from modelgen.data import open_procedure\n"
        "proc = open_procedure(sys.argv[1])\n"
        "n = sum(a.n_samples for a in proc.applications() if a.status == 'ok')\n"
        "hwm = [line.split()[1] for line in open('/proc/self/status') if line.startswith('VmHWM')][0]\n"
        "print(len(proc.index), n, hwm)\n"
    )
    out = subprocess.run([sys.executable, "-c", script, str(big_file)], capture_output=True,
                         text=True, check=True).stdout.split()
    n_apps, n_samples, peak_kb = int(out[0]), int(out[1]), int(out[2])
    assert n_apps == N_APPS and n_samples == N_APPS * N
    # holding the samples would take 23e6 * 6 * 8 B = 1.1 GB; streaming stays far below
    assert peak_kb < 1024 * 1024
    assert peak_kb < 400 * 1024
