"""Fixtures shared by test files."""

import pytest


@pytest.fixture(params=["numpy", "compiled"])
def twin(request, monkeypatch):
    """Run a test with the numpy twin of the peak corrections, then with the compiled one."""
    from impmob_uq.physics import spectral

    if request.param == "compiled":
        pytest.importorskip("numba")
    monkeypatch.setattr(spectral, "HAVE_PEAK_FUSED", request.param == "compiled")
    return request.param
