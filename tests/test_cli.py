"""Every CLI command runs; JSON outputs parse and carry the documented fields."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bayeslag.cli import main


def run_json(capsys, argv):
    rc = main(argv)
    out = capsys.readouterr().out
    assert rc == 0
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert len(lines) == 1, f"--json must print exactly one line, got {out!r}"
    return json.loads(lines[0])


def test_models_table(capsys):
    assert main(["models"]) == 0
    out = capsys.readouterr().out
    for name in ("JP", "kappa_poincare", "RekaP", "SpaM", "CInd", "DSR1", "DSR2", "JP2"):
        assert name in out


def test_models_json(capsys):
    obj = run_json(capsys, ["models", "--json"])
    names = {m["name"] for m in obj["models"]}
    assert {"JP", "DSR", "mixed", "SpaM2"} <= names
    dsr = next(m for m in obj["models"] if m["name"] == "DSR")
    assert dsr["parameters"] == ["eta1", "eta2", "eta3"] and dsr["references"]


def test_kappa_json_fields(capsys):
    """Documented object; value against the paper's DSR2 closed integrand by scipy quad."""
    from scipy.integrate import quad

    obj = run_json(capsys, ["kappa", "--model", "DSR2", "--z", "0.55", "--json"])
    assert set(obj) >= {"model", "order", "H0", "Om0", "z", "kappa_star"}
    assert obj["model"] == "DSR2" and obj["order"] == 1 and obj["z"] == [0.55]
    assert obj["H0"] == 73.0 and obj["Om0"] == 0.315

    def e(z):
        return np.sqrt(0.315 * (1 + z) ** 3 + 0.685)

    def hi(z):
        return e(z) * quad(lambda x: 1 / e(x), 0, z, epsabs=0, epsrel=1e-13)[0]

    def integrand(z):  # paper eq. (DSR2)
        x = 1 - hi(z) / (1 + z)
        return (1 + z) / e(z) * (4 * (1 - x**2) - 3 * (1 - x**4))

    ref = quad(integrand, 0, 0.55, epsabs=0, epsrel=1e-12)[0]
    # 1e-8 relative: the accuracy target of the issue, well above quad's 1e-12 request.
    assert obj["kappa_star"][0] == pytest.approx(ref, rel=1e-8)
    assert obj["kappa_star"][0] < 0  # DSR2 is negative below z ≈ 0.95 (paper sec. II.C)


def test_kappa_several_z_params_and_cosmology(capsys):
    obj = run_json(capsys, ["kappa", "--model", "DSR", "--z", "0.1", "--z", "0.5,1.0",
                            "--param", "eta2=4", "--param", "eta3=-3", "--H0", "70",
                            "--json"])
    assert obj["z"] == [0.1, 0.5, 1.0] and obj["H0"] == 70.0
    ref = run_json(capsys, ["kappa", "--model", "DSR2", "--z", "0.1,0.5,1.0", "--json"])
    # κ_* is independent of H0 (dimensionless); η = (0, 4, -3) is DSR2.
    np.testing.assert_allclose(obj["kappa_star"], ref["kappa_star"], rtol=1e-13)


def test_kappa_table(capsys):
    assert main(["kappa", "--model", "JP", "--z", "1"]) == 0
    assert "kappa_star" in capsys.readouterr().out


def test_kappa_user_card_path(tmp_path, capsys):
    card = tmp_path / "half_jp.toml"
    card.write_text('name = "halfJP"\norder = 1\n[[terms]]\nm = 1\ncoefficient = 0.5\n')
    a = run_json(capsys, ["kappa", "--model", str(card), "--z", "0.7", "--json"])
    b = run_json(capsys, ["kappa", "--model", "JP", "--z", "0.7", "--json"])
    assert a["model"] == "halfJP"
    assert a["kappa_star"][0] == pytest.approx(0.5 * b["kappa_star"][0], rel=1e-14)


@pytest.mark.parametrize("argv, needle", [
    (["kappa", "--model", "JP3", "--z", "1"], "unknown model 'JP3'"),
    (["kappa", "--model", "JP", "--z", "abc"], "expected a number"),
    (["kappa", "--model", "JP", "--z", "-1"], "redshifts must be >= 0"),
    (["kappa", "--model", "DSR", "--z", "1", "--param", "eta9=1"], "eta9"),
    (["kappa", "--model", "JP", "--z", "1", "--Om0", "1.5"], "Om0"),
    (["kappa", "--model", "JP"], "at least one --z"),
])
def test_kappa_errors(capsys, argv, needle):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert needle in captured.err and captured.out == ""


def test_kappa_plot(tmp_path, capsys):
    target = tmp_path / "fig1.png"
    assert main(["kappa", "--plot", str(target)]) == 0
    assert target.stat().st_size > 10_000 and target.with_suffix(".pdf").stat().st_size > 5_000
    prov = json.loads((tmp_path / "fig1.provenance.json").read_text())
    assert prov["config"]["models"] == ["JP", "SpaM", "RekaP", "CInd", "DSR1", "DSR2"]
    assert "jax" in prov["versions"]


def test_console_script_installed(tmp_path):
    """The `bayeslag` entry point of the installed package works in a subprocess."""
    exe = shutil.which("bayeslag") or str(Path(sys.executable).parent / "bayeslag")
    if not Path(exe).exists():
        pytest.skip("bayeslag console script not installed in this environment")
    res = subprocess.run([exe, "kappa", "--model", "JP", "--z", "0.5", "--json"],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["model"] == "JP"
