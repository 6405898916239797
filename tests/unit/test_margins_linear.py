"""The whole stack's all-input margins (quadctl.margins.linear): the sampled closed loop with all inputs scaled or
delayed, against the recursion it stands for and a scalar loop's closed form."""

from __future__ import annotations

import numpy as np
import pytest

from quadctl.analysis import LinearLaw
from quadctl.margins.linear import _spectral_radius, _stack_loop


def test_the_stack_loop_is_the_recursion_of_plant_law_and_delay_line() -> None:
    """x+ = Phi x + k Gamma u_(t-N), u = C z + D e, z+ = A z + B e, e = -x: stepped by hand from a random start,
    against the loop matrix's powers, for N = 0, 1, 3 and k = 1, 2.5."""
    rng = np.random.default_rng(3)
    n, nz, nu = 4, 2, 3
    phi, gamma = rng.normal(size=(n, n)) * 0.5, rng.normal(size=(n, nu))
    law = LinearLaw(rng.normal(size=(nz, nz)) * 0.5, rng.normal(size=(nz, n)), rng.normal(size=(nu, nz)),
                    rng.normal(size=(nu, n)))
    for delay in (0, 1, 3):
        for gain in (1.0, 2.5):
            m = _stack_loop(phi, gamma, law, gain, delay)
            x, z = rng.normal(size=n), rng.normal(size=nz)
            line = [rng.normal(size=nu) for _ in range(delay)]  # line[0] the newest command, line[-1] applied next
            state = np.concatenate([x, z, *line])
            for _ in range(6):
                e = -x
                u = law.c @ z + law.d @ e
                applied = u if delay == 0 else line[-1]
                x, z = phi @ x + gain * gamma @ applied, law.a @ z + law.b @ e
                line = [u, *line[:-1]] if delay else line
                state = m @ state
                assert np.allclose(state, np.concatenate([x, z, *line]), rtol=1e-12, atol=1e-12), (delay, gain)


def test_a_scalar_loops_gain_and_delay_margins_are_its_closed_form() -> None:
    """x+ = a x + k g u, u = -d x: unstable from k = (1 + a) / (g d) (the pole a - k g d at -1); with the command
    N steps late the poles solve z^N (z - a) + g d = 0 (numpy's roots)."""
    a, g, d = 0.9, 0.2, 1.5
    law = LinearLaw(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[d]]))
    phi, gamma = np.array([[a]]), np.array([[g]])
    k_star = (1 + a) / (g * d)
    assert _spectral_radius(_stack_loop(phi, gamma, law, k_star * (1 - 1e-9), 0)) < 1.0
    assert _spectral_radius(_stack_loop(phi, gamma, law, k_star * (1 + 1e-9), 0)) > 1.0
    for delay in (1, 2, 5):
        poly = np.zeros(delay + 2)
        poly[0], poly[1], poly[-1] = 1.0, -a, g * d
        assert _spectral_radius(_stack_loop(phi, gamma, law, 1.0, delay)) == pytest.approx(
            np.abs(np.roots(poly)).max(), rel=1e-10)
