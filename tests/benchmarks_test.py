"""The benchmark scripts still run against today's API (their smallest cases): a
benchmark that no test runs rots (linear_mpc.py did, three ways)."""
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"


def load(name):
    spec = importlib.util.spec_from_file_location(f"bench_{name}", BENCH / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("valves", [1, 2])
def test_se_mpc_case_reports_its_timing(valves):
    r = load("se_mpc").case(valves=valves, samples=3)
    assert r["valves"] == valves and r["Nb"] == 5 and r["N"] == 50
    assert 0 < r["median_s"] <= r["p95_s"] <= r["max_s"]
    assert set(r["statuses"]) <= {"ok", "fallback"}


def test_linear_mpc_same_optimum_as_python_control():
    bench = load("linear_mpc")
    median, p95 = bench.closed_loop_times("osqp", samples=9)
    assert 0 < median <= p95
    out = bench.same_problem()
    assert out["objective_rel_diff"] < 1e-6
    np.testing.assert_allclose(out["u0_ours"], np.ravel(out["u0_python_control"]),
                               atol=1e-3)


def test_open_loop_matches_input_output_response(capsys, monkeypatch):
    monkeypatch.setattr("sys.argv", ["open_loop.py", "--samples", "50", "--json"])
    load("open_loop").main()
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 2 and all(r["max_abs_diff"] < 1e-9 for r in rows)


def test_diagnosis_benchmark_on_simulated_loops(capsys):
    load("diagnosis").main(["--sim", "4", "--jobs", "1", "--json"])
    sim = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["sim"]
    assert sim["loops"] == 4 and 0.0 <= sim["detection_accuracy"] <= 1.0
    assert sum(n for row in sim["confusion"].values() for n in row.values()) == 4
    assert sim["time_per_3000_samples_s"]["max"] > 0


def test_diagnosis_search_counts_against_the_defaults(capsys):
    load("diagnosis_search").main(["--seeds", "7", "--loops", "4", "--jobs", "1",
                                   "--config", '{"n_dense": 0}', "--json"])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    base, coarse = out["rows"]
    assert base["config"] == {} and coarse["config"] == {"n_dense": 0}
    assert base["loops"] == coarse["loops"] >= 1 and base["time_ratio"] == 1.0
    assert 0 <= coarse["within"] <= coarse["loops"] and coarse["time_ratio"] > 0
