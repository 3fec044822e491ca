"""match._eq1: paper Eq. 1 by hand, angle wrapping and codes, the fast search against the plain loop."""

import numpy as np
import pytest

from hairgraph.types.sketch import angle_codes, wrap_angle
from hairgraph_nodes.match._eq1 import eq1, exact_angles_from_uv, search, search_loop_reference


def test_wrap_to_minus_pi_pi_closed_above():
    w = wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi, 2 * np.pi + 0.1, -0.1]))
    assert np.allclose(w, [np.pi, np.pi, np.pi, 0.1, -0.1])
    assert np.all(w > -np.pi) and np.all(w <= np.pi)


def test_eq1_hand_computed():
    s = np.array([0.0, 0.5, 1.0])
    d = np.array([0.1, 0.3, 1.0])
    err, ok = eq1(s, d, th=0.25)
    assert np.isclose(err, (0.1 + 0.2 + 0.0) / 3)
    assert bool(ok) is True
    err, ok = eq1(s, d, th=0.2)  # 0.2 is not below 0.2: every difference must be under th
    assert not ok
    # wrapping: 3.1 and -3.1 are 0.083 rad apart, not 6.2
    err, ok = eq1(np.array([3.1]), np.array([-3.1]), th=0.1)
    assert np.isclose(err, 2 * np.pi - 6.2) and ok


def test_codes_wrap_like_angles():
    a, b = np.array([3.1, -3.1, 0.5]), np.array([-3.1, 3.1, -0.5])
    d = (angle_codes(a) - angle_codes(b)).astype(np.uint16)
    q = np.minimum(d, (-d).astype(np.uint16)) * (2 * np.pi / 65536)
    assert np.allclose(q, np.abs(wrap_angle(a - b)), atol=2e-4)


@pytest.mark.parametrize("th", [0.05, 0.3, 1.0, 3.14])
def test_fast_search_equals_plain_loop(setup, th):
    db, sk, proj, _ = setup
    rng = np.random.default_rng(9)
    ang = rng.uniform(-np.pi, np.pi, (1, 16)) * 0.2 + np.pi / 2  # some arbitrary hanging shape
    for locks in (np.array([2]), np.array([0, 3])):
        a = np.repeat(ang, len(locks), 0)
        fast = search(proj.codes[0], exact_angles_from_uv(proj.uv[0]), locks, a, th)
        ref = search_loop_reference(proj.uv[0], locks, a, th)
        assert fast[0] == ref[0] and fast[2] == ref[2] and np.isclose(fast[1], ref[1], rtol=0, atol=1e-12)
