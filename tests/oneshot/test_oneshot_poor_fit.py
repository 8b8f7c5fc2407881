"""The poor_fit warning of server.oneshot: flagged from the final relative data loss."""

from server.oneshot.method import POOR_FIT_LOSS, _fit_warnings


def test_good_fits_carry_no_warning():
    assert _fit_warnings(0.02) == [] and _fit_warnings(POOR_FIT_LOSS) == []


def test_a_loss_near_a_black_rendering_is_a_poor_fit():
    (warning,) = _fit_warnings(0.8)
    assert warning["code"] == "poor_fit" and warning["severity"] == "warning"
    assert warning["value"] == 0.8 and warning["threshold"] == POOR_FIT_LOSS
    assert "0.80" in warning["message"] and "single material" in warning["message"]
