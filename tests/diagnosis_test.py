"""Stiction diagnosis on generated loops: readers, indices, Hammerstein identification,
verdict, HeStiction.from_diagnosis and the ``diagnose`` command."""
import json

import numpy as np
import pytest

from stictiontools import HeStiction
from stictiontools.cli import main
from stictiontools.diagnosis import (EVIDENCE_ALONE, WEAK_IMPROVEMENT, WEIGHTS,
                                     LoopRecord, curve_fit_index, detect_oscillation,
                                     diagnose, disturbed_loops, fit_hammerstein,
                                     he_positions, horch_index, random_loops, read_csv,
                                     simulate_loop, within_tolerance, write_csv)
from stictiontools.diagnosis.verdict import UNDETERMINED_BAND


def write_table(path, rec, delim=",", header=("Time", "PV", "OP", "SP"), extra=False):
    """A CSV of other layouts than write_csv's: delimiter, header names, an extra column."""
    cols = [np.arange(rec.n) * rec.ts, rec.pv, rec.op, rec.sp]
    names = list(header)
    if extra:
        cols.append(np.zeros(rec.n))
        names.append("Mode")
    with open(path, "w") as fh:
        fh.write(delim.join(names) + "\n")
        for row in zip(*cols):
            fh.write(delim.join(f"{v:.10g}" for v in row) + "\n")
    return path


@pytest.fixture(scope="module")
def sticky():
    return simulate_loop(30.0, 5.0, fs=6.0, fd=3.0, snr=20.0, seed=2)


@pytest.fixture(scope="module")
def healthy():
    return simulate_loop(40.0, 4.0, fs=0.0, fd=0.0, snr=20.0, seed=3)


@pytest.fixture(scope="module")
def sticky_diagnosis(sticky):
    return diagnose(sticky)


@pytest.fixture(scope="module")
def healthy_diagnosis(healthy):
    return diagnose(healthy)


# ---- valve law used by the identification ---------------------------------------
@pytest.mark.parametrize("fs, fd", [(0.0, 0.0), (3.0, 0.0), (4.0, 2.5), (2.0, 2.0)])
@pytest.mark.parametrize("start", [0.0, -1.0, 0.6])
def test_he_positions_is_hes_law_with_unit_overshoot(fs, fd, start):
    u = 50 + np.cumsum(np.random.default_rng(4).normal(size=500))
    x0 = u[0] + start * fs
    expected = HeStiction(fs, fd, M=1.0, limits=None).simulate(u, x0=x0)
    np.testing.assert_allclose(he_positions(u, [fs], [fd], x0)[0], expected, rtol=0,
                               atol=1e-12)


@pytest.mark.parametrize("n, block", [(1, 32), (31, 32), (33, 32), (1000, 32), (1000, 7),
                                      (999, 1)])
def test_he_positions_by_blocks_has_the_bits_of_the_law_sample_by_sample(
        n, block, monkeypatch):
    from stictiontools.diagnosis import hammerstein_id
    rng = np.random.default_rng(n + block)
    u = 50 + np.cumsum(rng.normal(size=n)) + rng.normal(scale=0.3, size=n)
    # rows that slip at nearly every sample, now and then, and never
    fs = np.r_[0.0, 1e-3, rng.uniform(0.05, 4.0, 60), 1e3]
    fd = fs * np.r_[0.0, 1.0, rng.uniform(0.0, 1.0, 60), 0.5]
    x0 = u[0] + fs * rng.uniform(-1.0, 1.0, fs.size)
    monkeypatch.setattr(hammerstein_id, "VALVE_BLOCK", block)
    got = he_positions(u, fs, fd, x0)
    monkeypatch.setattr(hammerstein_id, "VALVE_BLOCK", n + 1)
    one_block = he_positions(u, fs, fd, x0)
    expected = np.array([HeStiction(f, d, M=1.0, limits=None).simulate(u, x0=x)
                         for f, d, x in zip(fs, fd, x0)])
    assert np.array_equal(got, one_block)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


# ---- indices ----------------------------------------------------------------------
def test_oscillation_of_a_sticky_loop_and_not_of_a_healthy_one(sticky, healthy):
    assert detect_oscillation(sticky.error).oscillating
    assert not detect_oscillation(healthy.error).oscillating


def test_horch_and_curve_fit_indices_separate_shapes():
    t = np.arange(3000)
    square = np.sign(np.sin(2 * np.pi * t / 80))
    triangle = np.cumsum(square) - np.mean(np.cumsum(square))
    sine = np.sin(2 * np.pi * t / 80)
    # OP a triangle a quarter period ahead of a square PV: stiction-like
    assert horch_index(triangle, square, 80) > 0.8
    assert curve_fit_index(triangle, square, 80) > 0.6
    # PV in antiphase with a sinusoidal OP (aggressive tuning): not stiction-like
    assert horch_index(sine, -sine, 80) < 0.1
    assert curve_fit_index(sine, -sine, 80) < 0.45


# ---- quantification -----------------------------------------------------------------
def test_open_loop_friction_and_delay_are_recovered():
    rng = np.random.default_rng(1)
    op = 50 + np.cumsum(rng.normal(size=3000))
    x = he_positions(op, [4.0], [1.5])[0]
    from scipy.signal import lfilter
    pv = lfilter([0.1], [1, -0.9], np.r_[np.zeros(4), x[:-4]])
    fit = fit_hammerstein(op, pv + rng.normal(scale=0.02, size=pv.size))
    assert abs(fit.fs - 4.0) <= 0.3 and abs(fit.fd - 1.5) <= 0.3
    assert fit.delay == 4 and fit.improvement > 1.2 and fit.evidence > 50


def test_constant_valve_rows_skipped_get_the_cost_of_the_bias_alone(monkeypatch):
    from stictiontools.diagnosis import hammerstein_id
    rec = simulate_loop(20.0, 3.0, fs=3.0, fd=1.0, n=800, seed=5)
    fast = fit_hammerstein(rec.op, rec.pv)
    # large fS: rows whose valve never slips, which the fit skips
    xf = hammerstein_id.he_positions(rec.op, [0.5, 50.0, 2.0, 80.0], [0.1, 10.0, 2.0, 0.0])
    pre = hammerstein_id._Prefilter([1.0, -1.0], [1.0, -0.7])
    args = (pre(xf), pre(rec.pv), hammerstein_id._poles(80), np.arange(1, 11))
    cost, gain = hammerstein_id._costs(*args)
    live = [0, 2]
    np.testing.assert_array_equal(hammerstein_id._live_rows(args[0])[0], live)
    monkeypatch.setattr(hammerstein_id, "_live_rows", lambda x: (np.arange(len(x)), x))
    every_cost, every_gain = hammerstein_id._costs(*args)
    # the skipped rows: bit for bit what the least squares give them; the others
    # only as a matrix product of fewer rows rounds (BLAS picks its kernel by size)
    assert np.array_equal(cost[[1, 3]], every_cost[[1, 3]]) and not gain[[1, 3]].any()
    assert np.array_equal(gain[[1, 3]], every_gain[[1, 3]])
    np.testing.assert_allclose(cost[live], every_cost[live], rtol=1e-12, atol=0)
    np.testing.assert_allclose(gain[live], every_gain[live], rtol=1e-9, atol=1e-12)
    assert fit_hammerstein(rec.op, rec.pv) == fast


@pytest.mark.parametrize("fs_hat, fd_hat, fs, fd, ok", [
    (1.5, 0.5, 1.0, 0.0, True),       # the 0.5 floor for a small fS, on both
    (1.51, 0.0, 1.0, 0.0, False),
    (0.0, 0.0, 0.4, 0.3, True),       # no stiction found for a tiny friction
    (9.6, 5.0, 8.0, 2.6, True),       # 0.2 fS and 0.3 fS for a large one
    (9.7, 2.0, 8.0, 2.0, False),
    (8.0, 4.5, 8.0, 2.0, False),
    (None, None, 2.0, 1.0, False),    # undetermined
])
def test_within_tolerance_is_the_benchmarks_bar(fs_hat, fd_hat, fs, fd, ok):
    assert within_tolerance(fs_hat, fd_hat, fs, fd) is ok


def within(fit, fs, fd):
    """A fit's or a diagnosis's friction within the benchmark's tolerance."""
    return within_tolerance(fit.fs, fit.fd, fs, fd)


@pytest.mark.parametrize("tau, theta, fs, fd, seed", [(40.0, 3.0, 4.5, 1.8, 2),
                                                      (17.0, 4.0, 3.3, 1.8, 3)])
def test_the_dense_stage_finds_the_narrow_minimum_beside_the_dead_band(tau, theta, fs, fd,
                                                                       seed):
    rec = simulate_loop(tau, theta, fs, fd, snr=30.0, seed=seed)
    coarse = fit_hammerstein(rec.op, rec.pv, n_dense=0)
    assert not within(coarse, fs, fd) and coarse.fd > 0.9 * coarse.fs   # a dead band
    fit = fit_hammerstein(rec.op, rec.pv)
    assert within(fit, fs, fd)


@pytest.mark.parametrize("tau, theta, fs, fd, seed", [(30.0, 8.0, 6.0, 2.0, 2),
                                                      (25.0, 5.0, 5.0, 1.0, 2)])
def test_the_valve_start_is_identified(tau, theta, fs, fd, seed):
    # the simulated valve starts at 50, the first OP is 50 plus the controller's
    # reaction to the first noise sample: started there, the model slips at other
    # instants for the whole record
    rec = simulate_loop(tau, theta, fs, fd, snr=30.0, seed=seed)
    assert not within(fit_hammerstein(rec.op, rec.pv, starts=(0.0,)), fs, fd)
    fit = fit_hammerstein(rec.op, rec.pv)
    assert within(fit, fs, fd) and abs(fit.x0 - rec.op[0]) > 2.0


@pytest.mark.parametrize("tau, theta, fs, fd, snr, detune, seed", [
    (47.0, 13.0, 3.0, 2.2, 15.0, 0.8, 3), (74.0, 11.0, 3.4, 1.6, 19.0, 0.6, 2)])
def test_the_search_goes_on_under_the_valve_laws_own_noise_model(tau, theta, fs, fd,
                                                                 snr, detune, seed):
    # under c = 0.5, a noise model 0.2 off the one of the valve law's coarse fit, the
    # closed loop lets the linear block explain as much as any valve law: no friction
    rec = simulate_loop(tau, theta, fs, fd, snr=snr, detune=detune, seed=seed)
    assert fit_hammerstein(rec.op, rec.pv, noise_c=0.5).fs < 0.5
    fit = fit_hammerstein(rec.op, rec.pv)
    assert within(fit, fs, fd) and fit.noise_c == 0.7


@pytest.mark.parametrize("shape", ["sine", "square"])
def test_an_external_oscillation_enters_pv_and_leaves_the_other_draws(shape):
    plain = simulate_loop(30.0, 5.0, 0.0, 0.0, seed=4)
    none = simulate_loop(30.0, 5.0, 0.0, 0.0, oscillation=(0.0, 300.0),
                         oscillation_shape=shape, seed=4)
    np.testing.assert_array_equal(none.pv, plain.pv)   # its phase has its own stream
    rec = simulate_loop(30.0, 5.0, 0.0, 0.0, oscillation=(3.0, 300.0),
                        oscillation_shape=shape, seed=4)
    # the controller's output cancels it (a well-rejected square wave leaves PV only
    # short pulses at its edges)
    osc = detect_oscillation(rec.op - rec.op.mean())
    assert osc.oscillating and abs(osc.period - 300.0) < 15.0
    assert not detect_oscillation(plain.op - plain.op.mean()).oscillating


@pytest.mark.parametrize("kwargs, message", [
    ({"oscillation": (-1.0, 300.0)}, "amplitude must be finite and >= 0"),
    ({"oscillation": (np.nan, 300.0)}, "amplitude must be finite and >= 0"),
    ({"oscillation": (1.0, 2.0)}, "period must be finite and over two sample times"),
    ({"oscillation": (1.0, 300.0), "oscillation_shape": "triangle"},
     "oscillation_shape must be one of"),
    ({"oscillation": 3.0}, r"oscillation must be \(amplitude, period\)")])
def test_bad_oscillations_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        simulate_loop(30.0, 5.0, 0.0, 0.0, **kwargs)


def test_disturbed_loops_are_healthy_and_oscillate_by_turns_of_shape():
    loops = disturbed_loops(4, seed=3)
    assert [s for _, s in loops] == ["sine", "square", "sine", "square"]
    assert all(rec.source == "fs=0.0,fd=0.0" for rec, _ in loops)
    assert all(detect_oscillation(rec.op - rec.op.mean()).oscillating for rec, _ in loops)


@pytest.mark.parametrize("n, q", [(3000, 1), (12000, 3)])
def test_only_long_records_with_long_periods_are_decimated(n, q):
    t = np.arange(n)
    square = np.sign(np.sin(2 * np.pi * t / 600))      # period 600 samples
    op = 50 + np.cumsum(square) / 30
    rec = LoopRecord("slow", pv=50 + square + 0.01 * np.sin(t), op=op, sp=np.full(n, 50.0),
                     ts=1.0)
    assert diagnose(rec).decimation == q


def test_sticky_loop_is_flagged_and_its_friction_recovered(sticky_diagnosis):
    d = sticky_diagnosis
    assert d.stiction is True and d.oscillating
    assert within(d, 6.0, 3.0)
    assert 0 <= d.score <= 1
    # one std, calibrated on simulated loops: the error is of its order
    assert abs(d.fs - 6.0) <= 2 * d.fs_std and abs(d.fd - 3.0) <= 2 * d.fd_std
    assert d.fs_std < 0.5


def test_friction_share_separates_a_sticky_limit_cycle_from_a_healthy_loop(
        sticky_diagnosis, healthy_diagnosis):
    # the limit cycle moves OP by about fS; the valve law fitted to a healthy loop
    # takes the smallest fS of the grids
    assert sticky_diagnosis.indices["friction_share"] > 0.3
    assert healthy_diagnosis.indices["friction_share"] < 0.1


def test_fd_ratio_is_the_fitted_law_and_a_dead_band_raises_the_score(
        sticky_diagnosis):
    d = sticky_diagnosis
    assert d.indices["fd_ratio"] == pytest.approx(d.model.fd / d.model.fs, rel=1e-12)
    assert d.indices["fd_ratio"] == pytest.approx(3.0 / 6.0, abs=0.15)
    # the score is the logistic of WEIGHTS on the indices, and a sticky valve's fit
    # leans to a dead band (fD near fS) while a valve law fitted to a healthy loop
    # jumps (fD << fS), so fd_ratio raises the score
    z = WEIGHTS["bias"] + sum(w * d.indices[k] for k, w in WEIGHTS.items() if k != "bias")
    assert d.score == pytest.approx(1 / (1 + np.exp(-z)), rel=1e-12)
    assert WEIGHTS["fd_ratio"] > 0


def test_healthy_loop_is_not_flagged_and_gets_zero_friction(healthy_diagnosis):
    d = healthy_diagnosis
    assert d.stiction is False and d.fs == 0.0 and d.fd == 0.0
    law = HeStiction.from_diagnosis(d)
    assert bool(law.healthy.item())


@pytest.mark.parametrize("flip", ["pv", "op"])
def test_a_reverse_acting_loop_gets_the_same_diagnosis(sticky, sticky_diagnosis, flip):
    # a negative process gain (PV and SP mirrored) or a valve that closes as OP rises
    # (OP mirrored in its range) changes the sign of the gain, not the friction
    r = sticky
    rec = (LoopRecord("m", -r.pv, r.op, -r.sp) if flip == "pv"
           else LoopRecord("m", r.pv, 100.0 - r.op, r.sp))
    d, ref = diagnose(rec), sticky_diagnosis
    np.testing.assert_allclose([d.score, d.fs, d.fd], [ref.score, ref.fs, ref.fd],
                               rtol=1e-6)
    assert np.sign(d.model.gain) == -np.sign(ref.model.gain)


def test_from_diagnosis_feeds_the_estimate_to_a_valve_law(sticky_diagnosis):
    d = sticky_diagnosis
    law = HeStiction.from_diagnosis(d)
    np.testing.assert_allclose([law.fs.item(), law.fd.item(), law.M.item()],
                               [d.fs, d.fd, 1.0])


def test_a_flagged_external_oscillation_is_marked_weak_evidence(
        tmp_path, capsys, sticky_diagnosis, healthy_diagnosis):
    rec, shape = disturbed_loops(7, seed=1)[6]
    d = diagnose(rec)
    # the score takes this healthy loop with a sine from outside for stiction (the
    # method's limit); its valve law explains under 1 % of the prediction error
    assert shape == "sine" and d.stiction is True
    assert d.model.improvement < WEAK_IMPROVEMENT and d.weak_evidence
    assert d.to_dict()["weak_evidence"] is True
    assert sticky_diagnosis.stiction and not sticky_diagnosis.weak_evidence
    assert sticky_diagnosis.model.improvement > WEAK_IMPROVEMENT
    assert not healthy_diagnosis.weak_evidence
    assert main(["diagnose", str(write_csv(rec, tmp_path / "d.csv")), "--no-progress"]) == 0
    assert "weak evidence: an oscillation from outside the loop" in capsys.readouterr().out


def test_a_quiet_sticky_loop_is_decided_by_the_evidence_alone(
        tmp_path, capsys, sticky_diagnosis, healthy_diagnosis):
    # no oscillation, a valve that jumps (fS 1.27, fD 0.15): the shape indices say
    # nothing and the score calls it healthy, but no healthy loop's valve law explains
    # as much
    rec, fs, fd = random_loops(19, seed=11)[18]
    d = diagnose(rec)
    assert not d.oscillating and d.score < 0.5 - UNDETERMINED_BAND
    assert d.indices["evidence"] > EVIDENCE_ALONE
    assert d.stiction is True and d.evidence_alone and d.to_dict()["evidence_alone"]
    assert within_tolerance(d.fs, d.fd, fs, fd)
    assert diagnose(rec, evidence_alone=np.inf).stiction is False
    assert sticky_diagnosis.stiction and not sticky_diagnosis.evidence_alone
    assert healthy_diagnosis.indices["evidence"] < EVIDENCE_ALONE
    assert not healthy_diagnosis.evidence_alone
    for bad in (np.nan, None, "3.2"):
        with pytest.raises(ValueError, match="evidence_alone must be a number"):
            diagnose(rec, evidence_alone=bad)
    assert main(["diagnose", str(write_csv(rec, tmp_path / "q.csv")), "--no-progress"]) == 0
    assert "decided by the evidence alone" in capsys.readouterr().out


def test_an_undetermined_diagnosis_has_no_friction_but_its_model_has(sticky):
    # score 0.5, and the evidence may not decide alone: undetermined
    d = diagnose(sticky, weights={"bias": 0.0}, evidence_alone=np.inf)
    assert d.stiction is None and d.score == 0.5 and d.fs is None and d.fd is None
    with pytest.raises(ValueError, match="undetermined.*pass its .model"):
        HeStiction.from_diagnosis(d)
    law = HeStiction.from_diagnosis(d.model)
    np.testing.assert_allclose([law.fs.item(), law.fd.item()], [d.model.fs, d.model.fd])
    assert within(d.model, 6.0, 3.0)


# ---- readers --------------------------------------------------------------------------
@pytest.mark.parametrize("delimiter, breaks", [(",", ()), (";", ()), (",", (1200, 2500))])
def test_write_csv_reads_back_the_same_record(tmp_path, sticky, delimiter, breaks):
    # PV in millionths: numbers in exponent form, which a decimal comma must survive
    rec = LoopRecord("loop", sticky.pv * 1e-6, sticky.op, sticky.sp, ts=sticky.ts,
                     breaks=breaks)
    back = read_csv(write_csv(rec, tmp_path / "loop.csv", delimiter=delimiter))
    for key in ("pv", "op", "sp"):
        np.testing.assert_array_equal(getattr(back, key), getattr(rec, key))
    assert (back.name, back.ts, back.breaks) == ("loop", rec.ts, breaks)
    text = (tmp_path / "loop.csv").read_text()
    assert text.startswith(delimiter.join(("Time", "PV", "OP", "SP")))
    assert ("." in text) == (delimiter == ",")


@pytest.mark.parametrize("kwargs, message", [
    ({"delimiter": "\t"}, "delimiter must be ',' or ';'"),
    ({"record": "loop.csv"}, "record must be a LoopRecord"),
])
def test_write_csv_refuses_bad_arguments(tmp_path, sticky, kwargs, message):
    args = {"record": sticky, "path": tmp_path / "x.csv", **kwargs}
    with pytest.raises(ValueError, match=message):
        write_csv(**args)


def test_csv_reader_semicolons_any_case_extra_columns(tmp_path, sticky):
    path = write_table(tmp_path / "loop7.csv", sticky, delim=";",
                       header=("time", "Pv", "op", "sP"), extra=True)
    rec = read_csv(path)
    assert rec.name == "loop7" and rec.ts == 1.0 and rec.n == sticky.n
    np.testing.assert_allclose(rec.pv, sticky.pv, rtol=1e-9)
    np.testing.assert_allclose(rec.op, sticky.op, rtol=1e-9)


def test_csv_reader_decimal_commas_in_a_semicolon_file(tmp_path, sticky):
    path = write_table(tmp_path / "eu.csv", sticky, delim=";")
    path.write_text(path.read_text().replace(".", ","))
    rec = read_csv(path)
    np.testing.assert_allclose(rec.pv, sticky.pv, rtol=1e-9)
    np.testing.assert_allclose(rec.sp, sticky.sp, rtol=1e-9)


@pytest.mark.parametrize("encoding", ["utf-8-sig", "latin-1"])
def test_csv_reader_byte_order_mark_and_latin1(tmp_path, sticky, encoding):
    # spreadsheet exports: a byte-order mark before "Time" (which must still give the
    # sample time, not the default 1), a unit in Latin-1 in an extra column
    rec = LoopRecord("x", sticky.pv, sticky.op, sticky.sp, ts=2.5)
    path = write_table(tmp_path / "x.csv", rec, extra=True)
    path.write_bytes(path.read_text().replace("Mode", "T [\u00b0C]", 1).encode(encoding))
    got = read_csv(path)
    assert got.ts == 2.5
    np.testing.assert_allclose(got.pv, sticky.pv, rtol=1e-9)


def with_time_column(path, cells):
    lines = path.read_text().splitlines()
    lines[1:] = [c + ln[ln.index(","):] for c, ln in zip(cells, lines[1:])]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("start, fmt", [
    ("2024-05-01 23:50:00", "%Y-%m-%d %H:%M:%S"),            # crosses midnight
    ("2024-05-01 12:00:00", "%Y-%m-%dT%H:%M:%SZ"),
    ("2024-05-01 12:00:00.500+02:00", None),                 # isoformat, milliseconds
])
def test_csv_reader_iso_datetimes_give_the_sample_time(tmp_path, sticky, start, fmt):
    from datetime import datetime, timedelta
    # every third step 5 s, the others 1 s: the median step is 1 s
    steps = np.where(np.arange(sticky.n) % 3 == 0, 5, 1)
    seconds = np.r_[0, np.cumsum(steps[1:])]
    t0 = datetime.fromisoformat(start)
    stamps = [t0 + timedelta(seconds=int(k)) for k in seconds]
    cells = [t.strftime(fmt) if fmt else t.isoformat(timespec="milliseconds")
             for t in stamps]
    rec = read_csv(with_time_column(write_csv(sticky, tmp_path / "hist.csv"), cells))
    assert rec.ts == 1.0 and rec.n == sticky.n
    np.testing.assert_allclose(rec.pv, sticky.pv, rtol=1e-9)


def test_a_time_that_is_neither_a_number_nor_a_datetime_is_refused(tmp_path, sticky):
    cells = [f"2024-05-01 12:{i // 60 % 60:02d}:{i % 60:02d}" for i in range(sticky.n)]
    cells[18] = "yesterday"
    path = with_time_column(write_csv(sticky, tmp_path / "t.csv"), cells)
    with pytest.raises(ValueError, match="row 19 is neither a number nor an ISO 8601"):
        read_csv(path)


def test_gaps_in_time_split_the_record_and_the_longest_run_is_diagnosed(
        tmp_path, capsys, sticky, healthy):
    # a historian export that joins three days: another loop's samples before a jump
    # of a day (sample 700) and after a step back in time (sample 2600); the step of
    # 5 sample times at sample 300 is an irregular stamp, not a gap
    pv = np.r_[healthy.pv[:700], sticky.pv[700:2600], healthy.pv[2600:]]
    op = np.r_[healthy.op[:700], sticky.op[700:2600], healthy.op[2600:]]
    path = write_csv(LoopRecord("days", pv, op, sticky.sp), tmp_path / "days.csv")
    steps = np.ones(sticky.n)
    steps[300], steps[700], steps[2600] = 5.0, 86400.0, -2 * 86400.0
    seconds = np.cumsum(np.r_[0.0, steps[1:]])
    rec = read_csv(with_time_column(path, [f"{v:.10g}" for v in seconds]))
    assert rec.ts == 1.0 and rec.breaks == (700, 2600)
    assert rec.runs == [(0, 700), (700, 2600), (2600, sticky.n)]
    d = diagnose(rec)
    alone = diagnose(LoopRecord("run", rec.pv[700:2600], rec.op[700:2600],
                                rec.sp[700:2600]))
    assert d.samples == (700, 2600) and alone.samples == (0, 1900)
    assert d.stiction is True and within(d, 6.0, 3.0)
    np.testing.assert_allclose([d.score, d.fs, d.fd], [alone.score, alone.fs, alone.fd],
                               rtol=1e-12)
    assert json.loads(json.dumps(d.to_dict()))["samples"] == [700, 2600]
    assert main(["diagnose", str(path), "--no-progress"]) == 0
    assert "samples 700-2600)" in capsys.readouterr().out


@pytest.mark.parametrize("breaks, message", [
    ((0,), "breaks must be increasing sample indices in 1..199"),
    ((120, 60), "breaks must be increasing"),
    ((60.5,), "breaks must be increasing sample indices"),
    ((50, 120), "longest continuous run .* has 80 samples"),
])
def test_bad_breaks_are_refused(breaks, message):
    with pytest.raises(ValueError, match=message):
        LoopRecord("b", pv=np.zeros(200), op=np.arange(200.0), breaks=breaks)


@pytest.mark.parametrize("problem, message", [
    ("no_pv", "no PV column"),
    ("text", "non-numeric"),
    ("short", "at least 100"),
    ("nan", "missing"),
])
def test_bad_records_name_the_file_and_the_problem(tmp_path, sticky, problem, message):
    path = tmp_path / f"{problem}.csv"
    rec = sticky
    if problem == "no_pv":
        write_table(path, rec, header=("Time", "Flow", "OP", "SP"))
    elif problem == "short":
        write_csv(LoopRecord("s", rec.pv[:150], rec.op[:150]), path)
        lines = path.read_text().splitlines()[:60]
        path.write_text("\n".join(lines) + "\n")
    else:
        write_csv(rec, path)
        lines = path.read_text().splitlines()
        cells = lines[10].split(",")
        cells[1] = "bad" if problem == "text" else ""
        lines[10] = ",".join(cells)
        path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=message) as err:
        read_csv(path)
    assert str(path) in str(err.value)
    assert main(["diagnose", str(path), "--no-progress"]) == 2


def test_a_constant_op_is_refused_by_name_and_a_rarely_moving_one_diagnosed(
        tmp_path, sticky):
    manual = LoopRecord("manual", sticky.pv, np.full(sticky.n, 40.0), sticky.sp)
    with pytest.raises(ValueError, match="manual: OP is constant"):
        diagnose(manual)
    with pytest.raises(ValueError, match="op is constant"):
        fit_hammerstein(manual.op, manual.pv)
    path = write_csv(manual, tmp_path / "manual.csv")
    assert main(["diagnose", str(path), "--no-progress"]) == 2
    # an OP that moves on 1 % of the samples has no 2-98 % range; its whole range
    # bounds the friction
    op = np.full(sticky.n, 40.0)
    op[::100] = 45.0
    d = diagnose(LoopRecord("rare", sticky.pv, op, sticky.sp))
    assert 0.0 <= d.score <= 1.0 and 0.0 <= d.model.fs <= 5.0


def write_isdb(path, sticky, healthy):
    """An isdb10.mat-shaped file: cdata.<sector>.loopN structures (MATLAB v5)."""
    from scipy.io import savemat
    loop = lambda r, **kw: dict(PV=r.pv, OP=r.op, SP=r.sp, **kw)
    savemat(path, {"cdata": {
        "chemicals": {"loop1": loop(sticky, Ts=10.0, comments="valve stiction"),
                      "loop2": dict(PV=healthy.pv, Ts=1.0)},        # no OP: skipped
        "pulpPapers": {"loop3": dict(PV=healthy.pv, OP=healthy.op, SP=healthy.sp[:50],
                                     Ts=0.0, comments="good")}}})
    return path


def test_isdb_reader_loops_fields_and_sector(tmp_path, sticky, healthy):
    from stictiontools.diagnosis import read_isdb
    path = write_isdb(tmp_path / "isdb10.mat", sticky, healthy)
    loops = read_isdb(path)
    assert sorted(loops) == ["chemicals/loop1", "pulpPapers/loop3"]
    one, three = loops["chemicals/loop1"], loops["pulpPapers/loop3"]
    assert one.ts == 10.0 and one.source == "valve stiction"
    np.testing.assert_allclose(one.pv, sticky.pv)
    np.testing.assert_allclose(one.op, sticky.op)
    np.testing.assert_allclose(one.sp, sticky.sp)
    # a set point of another length is not this loop's: the default (mean PV) instead
    assert three.ts == 1.0 and float(three.sp[0]) == pytest.approx(np.mean(healthy.pv))
    assert list(read_isdb(path, sector="pulpPapers")) == ["pulpPapers/loop3"]
    with pytest.raises(ValueError, match="no loops found in sector 'mining'"):
        read_isdb(path, sector="mining")


def test_isdb_reader_refuses_other_files(tmp_path):
    from scipy.io import savemat
    from stictiontools.diagnosis import read_isdb
    savemat(tmp_path / "other.mat", {"x": np.arange(3.0)})
    with pytest.raises(ValueError, match="no 'cdata'"):
        read_isdb(tmp_path / "other.mat")
    (tmp_path / "text.mat").write_text("not a MATLAB file")
    with pytest.raises(ValueError, match="cannot read as a MATLAB file"):
        read_isdb(tmp_path / "text.mat")


def test_directory_without_csv_is_an_error(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("nothing")
    assert main(["diagnose", str(tmp_path), "--no-progress"]) == 2
    assert "without CSV" in capsys.readouterr().err


# ---- the command ------------------------------------------------------------------------
def test_diagnose_command_json_over_a_directory(tmp_path, capsys, sticky, healthy):
    write_csv(sticky, tmp_path / "a_sticky.csv")
    write_csv(healthy, tmp_path / "b_healthy.csv")
    (tmp_path / "c_bad.csv").write_text("Time,OP\n1,2\n")
    plots = tmp_path / "plots"
    code = main(["diagnose", str(tmp_path), "--json", "--plot", str(plots),
                 "--no-progress"])
    out, err = capsys.readouterr()
    assert code == 2 and "c_bad.csv" in err          # reported, the others went on
    rows = json.loads(out)
    assert [r["loop"] for r in rows] == ["a_sticky", "b_healthy"]
    a, b = rows
    assert a["stiction"] is True and a["oscillating"] is True and a["fs"] > 0
    assert b["stiction"] is False and b["fs"] is None and b["fd"] is None
    assert all(0 <= r["score"] <= 1 for r in rows)
    assert sorted(p.name for p in plots.iterdir()) == ["a_sticky.png", "b_healthy.png"]
