"""The paper's qualitative findings on shortened scenarios, and the reproduce command."""
import json
import subprocess
import sys

import numpy as np
import pytest

from stictiontools.experiments import fig9, fig14, fig15, table2


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    """One output directory for the module: the nominal runs are cached and shared."""
    return tmp_path_factory.mktemp("results")


def test_fig9_inverse_exact_then_not(out):
    data, _ = fig9.run(out)
    assert data["in_domain_before_1500s"]
    assert data["max_error_before_1500s"] < 1e-9
    assert data["max_error_after_1500s"] > 1.0
    assert (out / "fig9.png").exists() and (out / "fig9.csv").exists()


def test_fig14_nominal_se_below_a_tenth(out):
    data, text = fig14.run(out, quick=True)
    c = data["controllers"]
    assert c["SE"]["J_CL"] < c["SU"]["J_CL"] / 10       # paper: 0.10 vs 1.65
    assert c["SE"]["J_CL"] < c["SI"]["J_CL"] / 10       # paper: 0.10 vs 1.75
    assert c["SE"]["y1_peak_to_peak"] < 0.05 and c["NMPC-SF"]["y1_peak_to_peak"] < 0.05
    assert c["SU"]["y1_peak_to_peak"] > 0.2 and c["SI"]["y1_peak_to_peak"] > 0.2
    assert json.loads((out / "fig14.json").read_text())["study"] == "fig14"
    assert "paper" in text


@pytest.mark.slow   # a study: Table 2 at three noise levels (-m slow)
def test_table2_paper_se_grows_with_noise_robust_se_does_not(out):
    levels = [0.0, 1e-3, 0.1]
    data, _ = table2.run(out, quick=True, levels=levels)
    J = data["J_CL"]
    # the paper's SE: best when clean, worst under heavy noise
    P = J["SE-paper"]
    assert all(P[i] > 10 * P[0] for i in (1, 2))
    assert P[2] > J["SU"][2] and P[2] > J["SI"][2]
    # the robust SE (the default) stays below both at every level
    assert all(J["SE"][i] < min(J["SU"][i], J["SI"][i]) for i in range(3))
    assert max(J["SI"]) < 3 * min(J["SI"])                # SI roughly flat
    assert data["paper"]["SE"][0] == pytest.approx(0.1009)


@pytest.mark.slow   # a study: Figure 15 (-m slow)
def test_fig15_se_best_at_zero_error_si_more_robust(out):
    data, _ = fig15.run(out, quick=True)
    for kind in ("e_S", "e_D"):
        es = data[kind]
        se, si = np.array(data["J_CL"]["SE"][kind]), np.array(data["J_CL"]["SI"][kind])
        assert np.argmin(se) == es.index(0.0)
        # SI varies less than SE over the same errors (as a ratio: J spans decades)
        assert si.max() / si.min() < se.max() / se.min()


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "stictiontools", "reproduce", *args],
                          capture_output=True, text=True)


@pytest.mark.parametrize("args, word", [
    (["fig99"], "unknown study"),
    (["table2", "--noise-levels", "-0.001"], "noise levels"),
])
def test_reproduce_bad_input(tmp_path, args, word):
    res = run_cli(*args, "--out", str(tmp_path / "o"))
    assert res.returncode == 2
    assert word in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_reproduce_unwritable_dir(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    res = run_cli("fig9", "--out", str(blocker / "sub"))
    assert res.returncode == 2 and "writable" in res.stderr
    assert blocker.read_text() == "not a directory"


def test_reproduce_fig9_json(tmp_path):
    res = run_cli("fig9", "--out", str(tmp_path), "--json")
    assert res.returncode == 0
    assert json.loads(res.stdout)["study"] == "fig9"


@pytest.mark.slow   # a study over noise levels (-m slow)
def test_su_is_flat_in_noise_at_a_fixed_estimator(out):
    """Why our SU is not flat in Table 2: R_kf = R_wn, not the noise. With R_kf held
    at the floor 1e-4, SU's J_CL barely moves from R_wn = 0 to 0.1 (the paper's
    finding); at zero noise, R_kf = 1e-3 alone gives the drop Table 2 shows."""
    from stictiontools.experiments import common
    nom, scale = fig14.nominal(out, quick=True)
    chi_se = nom["SE"].chi
    J = {v: common.score("SU", common.run("SU", R_wn=v, R_kf=1e-4, scale=scale), chi_se)
         for v in (0.0, 1e-3, 0.1)}
    assert max(J.values()) < 2 * min(J.values())
    slow = common.score("SU", common.run("SU", R_kf=1e-3, scale=scale), chi_se)
    assert slow < J[0.0] / 10


def test_robustness_map_quick(tmp_path):
    from stictiontools.experiments import robustness
    data, text = robustness.run(tmp_path, quick=True)
    assert data["runs"] == 6 and (tmp_path / "robustness.png").exists()
    med = data["median"]
    for name in ("SU", "SI", "SE"):
        cells = [c for row in med[name].values() for c in row.values()]
        assert all(np.isfinite(c["sse"]) and c["sse"] >= 0 for c in cells)
    # more static friction than the model knows makes every controller's error grow,
    # and the unaware MPC, which ignores the valve, hunts (reverses) more than SE
    for name in ("SU", "SI", "SE"):
        assert med[name]["9/2"]["0"]["sse"] > 0
    assert med["SU"]["9/2"]["0"]["reversals"] >= med["SE"]["9/2"]["0"]["reversals"]
    assert set(data["best_by_sse"]["3/2"].values()) <= {"SU", "SI", "SE"}
