"""The conformance kit itself: its integrator is exact, it catches broken plugins,
and it never makes pytest a dependency of the application."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from appedit_viz.core.brdf import BRDFModel, ParamSpec
from appedit_viz.core.errors import InputError
from appedit_viz.core.formats import DatasetFormat
from appedit_viz.testing import (
    INCIDENCE_DEG,
    check_albedo,
    check_brdf_model,
    check_format,
    check_reciprocity,
    check_shapes,
    directional_albedo,
)


def test_quadrature_integrates_lambert_and_a_sharp_lobe():
    from appedit_builtins.brdf.cook_torrance import CookTorranceModel

    lambert = np.array([[1.0, 0.5, 0.25, 0, 0, 0, 0.3, 0.5]])
    ct = CookTorranceModel()
    for a in INCIDENCE_DEG[:3]:
        np.testing.assert_allclose(directional_albedo(ct, lambert, np.radians(a))[0],
                                   [1.0, 0.5, 0.25], rtol=2e-3)
    # f0 = 1, smooth lobe at normal incidence: albedo = int D G (h.n) ~ 1 (G ~ 1 at m = 0.01).
    sharp = np.array([[0, 0, 0, 1.0, 1.0, 1.0, 0.01, 1.0]])
    np.testing.assert_allclose(directional_albedo(ct, sharp, 0.0)[0], 1.0, rtol=5e-3)


class Broken(BRDFModel):
    """kd without the 1/pi and a non-reciprocal cos_i^2 factor: both must be caught."""

    name = "broken"

    def parameters(self):
        return tuple(ParamSpec(f"kd_{c}", "kd", 0.0, 1.0, 0.5) for c in "rgb")

    def evaluate(self, params, wi, wo):
        wi, wo = np.broadcast_arrays(np.asarray(wi, float), np.asarray(wo, float))
        shape = np.maximum(wi[..., 2], 0) ** 2 * (wo[..., 2] > 0)
        return params[:, None, :] * np.broadcast_to(shape, (len(params),) + shape.shape[-1:])[
            ..., None]

    def sample_valid(self, rng, n):
        return rng.uniform(0.5, 1.0, (n, 3))


def test_the_kit_rejects_a_broken_model():
    broken, rng = Broken(), np.random.default_rng(0)
    check_shapes(broken, rng)
    with pytest.raises(AssertionError, match="rho"):
        check_reciprocity(broken, rng)
    with pytest.raises(AssertionError, match="albedo"):
        check_albedo(broken, np.full((2, 3), 0.9))
    with pytest.raises(AssertionError):
        check_brdf_model(broken)


def test_check_brdf_model_reports_what_it_covered():
    from appedit_builtins.brdf.ward import WardModel

    report = check_brdf_model(WardModel())
    assert 0.0 < report["albedo"] <= 1.005
    assert report["edit_cases"] >= 2 * len(WardModel().groups) and report["identity_cases"] >= 2

    class NoDraws(WardModel):
        sample_valid = BRDFModel.sample_valid  # the base default: no draws

    assert check_brdf_model(NoDraws())["albedo"] is None


def test_check_format_round_trips_a_builtin_writer(tmp_path, patches_small):
    from appedit_builtins.formats.npz import NpzFormat

    back = check_format(NpzFormat(), tmp_path / "patches.npz", patches_small)
    np.testing.assert_array_equal(back.params, patches_small.params)


class Lossy(DatasetFormat):
    """Writes params rounded to 2 decimals and accepts any file: both must be caught."""

    name = "lossy"
    extensions = (".lossy",)
    can_write = True

    def read(self, path, **options):
        from appedit_builtins.formats.npz import NpzFormat

        try:
            return NpzFormat().read(path)
        except InputError:
            return self.last

    def write(self, path, dataset, **options):
        from appedit_builtins.formats.npz import NpzFormat

        self.last = dataset.with_params(np.round(dataset.params, 2))
        NpzFormat().write(path, self.last)


def test_check_format_catches_a_lossy_and_lenient_format(tmp_path, patches_small):
    with pytest.raises(AssertionError, match="params differ"):
        check_format(Lossy(), tmp_path / "a.lossy", patches_small)
    with pytest.raises(AssertionError, match="read the malformed garbage-b.lossy silently"):
        check_format(Lossy(), tmp_path / "b.lossy", patches_small, atol=0.01)


def test_the_application_does_not_import_pytest():
    code = ("import sys, appedit_viz.cli, appedit_viz.testing, appedit_viz.plugins; "
            "print('pytest' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
