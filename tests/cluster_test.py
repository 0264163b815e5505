"""Sweeps and batch diagnosis on a Dask cluster: the numbers of the local run, the
cache kept by the client, the tasks on the workers, an unreachable scheduler an error."""
import json
import os
import time

import pytest

distributed = pytest.importorskip("distributed")

from stictiontools.cli import main  # noqa: E402
from stictiontools.experiments import sweep as sweep_mod  # noqa: E402
from stictiontools.experiments.fig14 import simulate  # noqa: E402


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as lc:
        yield lc


JOBS = [(f"{n}_quick", dict(name=n, scale=0.1)) for n in ("SU", "SI", "SE")]


def numbers(runs):
    """Every recorded signal of the runs but the wall-clock solve times."""
    return json.dumps({k: {f: v for f, v in r.items() if f != "solve_time"}
                       for k, r in runs.items()}, sort_keys=True)


def test_sweep_on_a_local_cluster_equals_the_local_sweep(cluster, tmp_path):
    local = sweep_mod.sweep(simulate, JOBS, tmp_path / "local", n_jobs=1)
    remote = sweep_mod.sweep(simulate, JOBS, tmp_path / "remote",
                             scheduler=cluster.scheduler_address)
    assert numbers(local) == numbers(remote)            # bit for bit
    with distributed.Client(cluster.scheduler_address) as client:
        worker_pids = set(client.run(os.getpid).values())
    ran_on = sweep_mod._on_cluster.last_worker_pids
    assert ran_on and ran_on <= worker_pids and os.getpid() not in ran_on
    # the client wrote the cache: a rerun sends nothing to the cluster
    assert sorted(p.name for p in (tmp_path / "remote").iterdir()) == \
        sorted(f"{k}.json" for k, _ in JOBS)
    again = sweep_mod.sweep(simulate, JOBS, tmp_path / "remote",
                            scheduler=cluster.scheduler_address)
    assert again == remote and sweep_mod._on_cluster.last_worker_pids == set()


def test_diagnose_directory_on_the_cluster_equals_local(cluster, tmp_path, capsys):
    from stictiontools.diagnosis import simulate_loop, write_csv

    write_csv(simulate_loop(30.0, 5.0, fs=6.0, fd=3.0, seed=2), tmp_path / "s.csv")
    write_csv(simulate_loop(40.0, 4.0, fs=0.0, fd=0.0, seed=3), tmp_path / "h.csv")
    assert main(["diagnose", str(tmp_path), "--json", "--no-progress", "--jobs", "1"]) == 0
    local = capsys.readouterr().out
    assert main(["diagnose", str(tmp_path), "--json", "--no-progress",
                 "--scheduler", cluster.scheduler_address]) == 0
    assert capsys.readouterr().out == local


@pytest.mark.parametrize("command", [["reproduce", "fig9", "--quick"],
                                     ["diagnose", "."]])
def test_unreachable_scheduler_is_exit_2_not_a_hang(command, tmp_path, capsys,
                                                    monkeypatch):
    monkeypatch.setattr(sweep_mod, "CONNECT_TIMEOUT", 2.0)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "x.csv").write_text("Time,PV,OP\n" + "".join(
        f"{i},{i % 7},{i % 5}\n" for i in range(200)))
    t0 = time.perf_counter()
    code = main(command + ["--out", str(tmp_path / "o")] * (command[0] == "reproduce")
                + ["--scheduler", "tcp://127.0.0.1:9"])
    assert code == 2 and time.perf_counter() - t0 < 30
    err = capsys.readouterr().err
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in err
