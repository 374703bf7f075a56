"""Terrain: packaged ARIMA(8,1,0) fit, its stability and PSD, classes, the fit procedure."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lfilter, welch

from can_mass.errors import ConfigError
from can_mass.sim.terrain import (
    ISO_CLASSES,
    ArTerrainModel,
    ar_roots,
    class_gd0,
    fit_ar_model,
    load_default_ar_model,
    psd_fit_error_db,
    target_psd,
    yule_walker,
)

ROOT = Path(__file__).resolve().parents[2]


def test_iso_classes_are_the_geometric_means():
    assert list(ISO_CLASSES) == list("ABCDEFGH")
    assert [ISO_CLASSES[c] / 1e-6 for c in "ABCDEFGH"] == pytest.approx(
        [16, 64, 256, 1024, 4096, 16384, 65536, 262144]
    )
    with pytest.raises(ConfigError, match=r"terrain_class 'Z' is not an ISO 8608 class"):
        class_gd0("Z")


def test_packaged_ar8_polynomial_is_stable():
    m = load_default_ar_model()
    assert m.order == 8
    assert m.ds == 0.02
    assert np.max(np.abs(ar_roots(np.asarray(m.phi)))) < 0.95


def test_packaged_model_psd_matches_its_target_within_half_a_db():
    assert psd_fit_error_db(load_default_ar_model(), 0.05, 5.0) < 0.5


def test_generated_profile_psd_follows_the_class():
    # Tolerance: Welch estimate (16384-sample segments, linear detrend) averaged in
    # 20 log-spaced bands over 0.05-5 cycles/m within 1.5 dB of the target
    # ISO 8608 class F PSD x the tire-enveloping gain.
    m = load_default_ar_model()
    gd0 = class_gd0("F")
    z = m.generate(np.random.default_rng(5), 1 << 19, gd0)
    n, psd = welch(z, fs=1 / m.ds, nperseg=1 << 14, detrend="linear")
    sel = (n >= 0.05) & (n <= 5.0)
    ratio = psd[sel] / target_psd(n[sel], gd0, m.envelope_cutoff, m.envelope_order)
    band = np.digitize(n[sel], np.geomspace(0.05, 5.0, 21))
    err_db = [10 * np.log10(ratio[band == b].mean()) for b in range(1, 21)]
    assert np.max(np.abs(err_db)) < 1.5


def test_class_scales_the_amplitude_by_sqrt_of_gd0():
    m = load_default_ar_model()
    zf = m.generate(np.random.default_rng(3), 5000, class_gd0("F"))
    zg = m.generate(np.random.default_rng(3), 5000, class_gd0("G"))
    np.testing.assert_allclose(zg, 2.0 * zf, rtol=1e-12, atol=1e-15)


def test_yule_walker_recovers_a_known_ar2():
    rng = np.random.default_rng(11)
    x = lfilter([1.0], [1.0, -1.5, 0.7], rng.standard_normal(200_000) * 0.3)
    phi, sigma = yule_walker(x, 2)
    np.testing.assert_allclose(phi, [1.5, -0.7], atol=0.01)
    assert sigma == pytest.approx(0.3, rel=0.01)


def test_fit_on_a_short_profile_is_stable_and_close():
    m, u = fit_ar_model(np.random.default_rng(1), n_samples=1 << 17, envelope_cutoff=2.2)
    assert len(u) == 1 << 17
    assert np.max(np.abs(ar_roots(np.asarray(m.phi)))) < 1
    assert psd_fit_error_db(m) < 1.0


def test_json_round_trip():
    m = load_default_ar_model()
    assert ArTerrainModel.from_json(m.to_json(note="x")) == m


def test_unstable_or_bad_models_are_refused():
    with pytest.raises(ConfigError, match=r"root of modulus 1.1"):
        ArTerrainModel(
            phi=(1.1,), sigma_e=1.0, ds=0.02, gd0_ref=1e-6, envelope_cutoff=2.0, envelope_order=2
        )
    with pytest.raises(ConfigError, match=r"terrain ds -0.02 m must be > 0"):
        ArTerrainModel(
            phi=(0.5,), sigma_e=1.0, ds=-0.02, gd0_ref=1e-6, envelope_cutoff=2.0, envelope_order=2
        )
    with pytest.raises(ConfigError, match=r"terrain sigma_e 0.0 m must be > 0"):
        ArTerrainModel(
            phi=(0.5,), sigma_e=0.0, ds=0.02, gd0_ref=1e-6, envelope_cutoff=2.0, envelope_order=2
        )


def test_fit_tool_regenerates_the_packaged_coefficients(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("fit_terrain", ROOT / "tools" / "fit_terrain.py")
    assert spec is not None and spec.loader is not None
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    out = tmp_path / "ar8.json"
    assert tool.main(["--out", str(out)]) == 0
    assert "stable" in capsys.readouterr().out
    new = json.loads(out.read_text())
    shipped = json.loads((ROOT / "can_mass/sim/data/terrain_ar8.json").read_text())
    np.testing.assert_allclose(new["phi"], shipped["phi"], rtol=1e-9)
    assert new["sigma_e"] == pytest.approx(shipped["sigma_e"], rel=1e-9)
