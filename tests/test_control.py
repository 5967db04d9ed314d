"""The mixer inverts eq. 1; saturation keeps attitude authority first."""

from __future__ import annotations

import pytest

from autopilot.control.base import Airframe
from autopilot.control.mixer import mix
from sitl.dynamics.quadrotor import QuadParams, Quadrotor

AF = Airframe()


def test_mixer_inverts_eq1_when_unsaturated():
    q = Quadrotor(QuadParams())
    for u in ((14.715, 0.0, 0.0, 0.0), (16.0, 0.05, -0.03, 0.01), (12.0, -0.1, 0.08, -0.02)):
        w, u_out = mix(*u, AF)
        assert u_out == pytest.approx(u, abs=1e-9)
        assert q.inputs(w) == pytest.approx(u, abs=1e-9)


def test_saturation_keeps_roll_pitch_and_drops_yaw_first():
    # full thrust, a roll demand and a large yaw demand: the roll torque survives, yaw is cut
    w, u = mix(38.0, 0.3, 0.0, 0.5, AF)
    assert all(0.0 <= wi <= AF.w_max_radps + 1e-9 for wi in w)
    assert u[1] == pytest.approx(0.3, rel=1e-9)
    assert abs(u[3]) < 0.5
    # collective gives way before the differential
    assert u[0] < 38.0


def test_zero_thrust_request_stays_nonnegative():
    w, u = mix(0.0, 0.2, -0.2, 0.0, AF)
    assert all(wi >= 0.0 for wi in w)
    assert u[1] == pytest.approx(0.2) and u[2] == pytest.approx(-0.2)


def test_yaw_at_full_thrust_is_bought_with_thrust_as_px4_mix_yaw():
    """PX4's mixYaw: at full collective a yaw demand is not simply cut; the rotors may go 15 % of the range
    over the top along the yaw column, then the collective (never raised) brings them back under it. So some
    yaw torque is given, the collective drops to pay for it, and roll/pitch are untouched."""
    fmax = AF.f_max_n
    w, u = mix(4.0 * fmax, 0.0, 0.0, 0.2, AF)
    assert all(0.0 <= wi <= AF.w_max_radps * (1 + 1e-12) for wi in w)
    assert 0.0 < u[3] <= 0.2 + 1e-12 and u[0] < 4.0 * fmax
    assert u[1] == pytest.approx(0.0, abs=1e-9) and u[2] == pytest.approx(0.0, abs=1e-9)
    # nothing to desaturate: everything is given as asked
    w, u = mix(14.715, 0.1, -0.05, 0.05, AF)
    assert u == pytest.approx((14.715, 0.1, -0.05, 0.05), abs=1e-9)


def test_saturation_flags_the_directions_that_push_a_rotor_past_its_limit():
    from autopilot.control.mixer import saturation

    top = AF.w_max_radps
    # rotor 1 (front right in eq. 1: +roll, -pitch, +yaw) at its maximum, the others in range
    (rp, rn), (pp, pn), (yp, yn) = saturation((top, 600.0, 600.0, 600.0), AF)
    assert (rp, rn, pp, pn, yp, yn) == (True, False, False, True, True, False)
    assert saturation((600.0, 600.0, 600.0, 600.0), AF) == ((False, False), (False, False), (False, False))
