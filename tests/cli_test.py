"""The stictiontools command line: valve subcommand and error handling."""
import numpy as np
import pytest

from stictiontools.cli import main
from stictiontools.valves import HeStiction


def test_valve_command_roundtrip(tmp_path):
    u = 50 + 10 * np.sin(np.linspace(0, 20, 200))
    np.savetxt(tmp_path / "in.csv", u[:, None], delimiter=",")
    assert main(["valve", "--fs", "5", "--fd", "2", "--x0", "50",
                 "--input", str(tmp_path / "in.csv"),
                 "--output", str(tmp_path / "out.csv")]) == 0
    out = np.loadtxt(tmp_path / "out.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(out[:, 1], HeStiction(5.0, 2.0).simulate(u, 50.0))


def test_valve_command_bad_input(tmp_path, capsys):
    np.savetxt(tmp_path / "in.csv", np.ones((5, 1)), delimiter=",")
    assert main(["valve", "--fs", "1", "--fd", "2", "--input", str(tmp_path / "in.csv"),
                 "--output", str(tmp_path / "o.csv")]) == 2
    assert "fd" in capsys.readouterr().err
    assert main(["valve", "--fs", "1", "--fd", "0", "--input", str(tmp_path / "nope.csv"),
                 "--output", str(tmp_path / "o.csv")]) == 2


def test_unknown_subcommand():
    with pytest.raises(SystemExit) as exc:
        main(["frobnicate"])
    assert exc.value.code == 2
