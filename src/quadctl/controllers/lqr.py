"""LQR attitude controller, eqs. (28)-(31) and Table 2 (Section 2.2.2).

The gain is designed on the linear attitude model of eq. (26),
x = (phi, theta, psi, phi', theta', psi'), u = (U2, U3, U4),
A = [[0, I], [0, 0]], B = [[0], [diag(L/Ix, L/Iy, 1/Iz)]]
(:func:`quadctl.linearisation.attitude_linear_model`): P solves the
continuous algebraic Riccati equation (30), K = R^-1 B^T P (29), and the
command is u = -K (x - x_ref) (28) with x = (angles, body rates), the rates
taken equal to the Euler rates as in the design model.

Table 2 prints q = (0, 0, 0, 1, 1, 1), which in the state order of (26)
weighs only the rates. Then the three angle modes (eigenvalue 0 of A) are
not seen by Q, (A, Q^1/2) is not detectable and no stabilising solution of
(30) exists. ``scipy.linalg.solve_continuous_are`` does not fail on it: it
returns the P whose angle block is zero (Riccati residual ~1e-16), i.e.
K = [0 | sqrt(q_rate / r) I] = [0 | 100 I] for the vehicle of Table 1, whose
closed loop keeps three eigenvalues at 0 -- the angles are not regulated at
all. :func:`lqr_gain` therefore checks detectability (PBH test) first and
raises a :class:`~quadctl.errors.ConfigError` naming ``lqr.q``. The option
``q_order = "rates_angles"`` reads the printed q in the order
(rates, angles), i.e. Q = diag(1, 1, 1, 0, 0, 0) on (26)'s state, which is
detectable (see the reproduction notes for how it compares with Table 3).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from quadctl._compile import kernel
from quadctl.config import Group, Tune, param, section
from quadctl.controllers.base import KernelController, sample_time_field
from quadctl.controllers.registry import register
from quadctl.errors import ConfigError
from quadctl.linearisation import attitude_linear_model
from quadctl.params import ModelParams, Saturation
from quadctl.records import Vec6, as_floats

#: Tuned groups of q (either q_order): roll and pitch together, yaw apart, the first three and the last three.
Q_GROUPS: tuple[Group, ...] = (Group("q1_q2", (0, 1)), Group("q3", (2,)), Group("q4_q5", (3, 4)), Group("q6", (5,)))

#: Relative tolerance of the PBH rank test and of "eigenvalue on or right of the imaginary axis".
_RANK_TOL = 1e-9


@section("lqr")
class LQRConfig:
    """Weights of the LQR attitude controller, eq. (31) and Table 2."""

    q: tuple[float, ...] = param(
        default=(0.0, 0.0, 0.0, 1.0, 1.0, 1.0), unit="1/rad^2 (angles), s^2/rad^2 (rates)",
        doc="diagonal of Q, [q1..q6] as printed in Table 2, in the order given by q_order", min=0.0, length=6,
        tune=Tune(1e-4, 1e5, groups=Q_GROUPS),
    )
    r: tuple[float, ...] = param(
        default=(1e-4, 1e-4, 1e-4), unit="1/N^2 (1/(N m)^2 for U4)", doc="diagonal of R, [r1, r2, r3]", gt=0.0,
        length=3, tune=Tune(1e-7, 1.0),
        per_vehicle="input_weight",
    )
    q_order: str = param(
        default="rates_angles", unit="-",
        doc="which state each q_i weighs: 'angles_rates' (the state order of eq. 26, as printed; Table 2's q "
        "then weighs only the rates and cannot be designed) or 'rates_angles' (q1..q3 weigh the rates, "
        "q4..q6 the angles; the default, the reading under which Table 2's q is usable)",
        choices=("angles_rates", "rates_angles"),
    )
    undetectable: str = param(
        default="error", unit="-",
        doc="when (A, Q^1/2) is not detectable: 'error' (refuse the design) or 'accept' (use the gain the "
        "Riccati solver returns, which leaves those modes unregulated; the 'printed' preset does this)",
        choices=("error", "accept"),
    )
    sample_time: float = sample_time_field()

    def q_matrix(self) -> np.ndarray:
        """Q of eq. (31), shape (6, 6), on the state (phi, theta, psi, phi', theta', psi')."""
        q = np.asarray(self.q, dtype=float)
        if self.q_order == "rates_angles":
            q = np.concatenate([q[3:], q[:3]])
        return np.diag(q)


def _undetectable_modes(a: np.ndarray, q: np.ndarray) -> list[complex]:
    """Eigenvalues of A with Re >= 0 that fail the PBH test rank [A - lam I; Q^1/2] = n."""
    n = a.shape[0]
    sqrt_q = np.sqrt(np.diag(q))
    scale = max(1.0, float(np.abs(a).max()), float(sqrt_q.max()))
    bad = []
    for lam in np.unique(np.round(np.linalg.eigvals(a), 12)):
        if lam.real < -_RANK_TOL * scale:
            continue
        pbh = np.vstack([a - lam * np.eye(n), np.diag(sqrt_q)])
        if np.linalg.matrix_rank(pbh, tol=_RANK_TOL * scale) < n:
            bad.append(complex(lam))
    return bad


def lqr_gain(prm: ModelParams, config: LQRConfig) -> np.ndarray:
    """K of eq. (29), shape (3, 6), from the ARE (30) on the model (26).

    Units: N/rad and N s/rad (N m/rad, N m s/rad for U4). Unless
    ``config.undetectable == "accept"``, raises :class:`ConfigError` when (A, Q^1/2)
    is not detectable -- then no
    stabilising solution exists (Table 2's q read in the order of (26) is
    such a case).
    """
    a, b = attitude_linear_model(prm)
    q = config.q_matrix()
    bad = _undetectable_modes(a, q)
    if bad and config.undetectable == "error":
        weights = ", ".join(f"{w:g}" for w in np.diag(q))
        raise ConfigError(
            f"lqr.q = {list(config.q)} (q_order = {config.q_order!r}) gives Q = diag({weights}) on "
            "(phi, theta, psi, phi', theta', psi'): the modes of A at "
            f"{', '.join(f'{lam.real:g}' for lam in bad)} are not weighted (A, Q^1/2 not detectable), so the "
            "Riccati equation (30) has no stabilising solution and the angles would not be regulated; "
            "give every angle a weight > 0 (e.g. q_order = 'rates_angles' for Table 2's values), "
            "or set lqr.undetectable = 'accept' to use the solver's gain anyway"
        )
    r = np.diag(np.asarray(config.r, dtype=float))
    import scipy.linalg  # 0.1-0.2 s to import: only where an LQR is designed

    p = scipy.linalg.solve_continuous_are(a, b, q, r)
    return np.linalg.solve(r, b.T @ p)


class LQRParams(NamedTuple):
    """What :func:`lqr_step` reads: the gain K of eq. (29), row i for input U_{i+2}.

    Units: N/rad and N s/rad (N m/rad, N m s/rad for U4), on
    (phi, theta, psi, p, q, r).
    """

    gain: tuple[Vec6, Vec6, Vec6]


@kernel
def lqr_step(t, x, ref, params, state, u_out):  # noqa: ANN001, ANN201, ARG001
    """u = -K (x - x_ref), eq. (28): (U2, U3, U4) in N, N, N m into ``u_out``.

    ``params`` an :class:`LQRParams`; ``x_ref`` = ref[0:6] (angles, rates).
    """
    for i in range(3):
        row = params.gain[i]
        acc = 0.0
        for j in range(6):
            acc += row[j] * (x[j] - ref[j])
        u_out[i] = -acc


@register("lqr")
class LQR(KernelController):
    """LQR on the linear attitude model (26); gain from the ARE (30), computed at construction."""

    Config = LQRConfig
    _step = lqr_step

    def __init__(
        self, prm: ModelParams, config: LQRConfig | None = None, saturation: Saturation | None = None
    ) -> None:
        super().__init__(prm, config, saturation)
        self.gain = lqr_gain(prm, self.config)

    def _kernel_params(self, dt: float) -> LQRParams:  # noqa: ARG002  (KernelController's interface)
        """The gain K (3 rows of 6)."""
        return LQRParams(tuple(as_floats(row) for row in self.gain))  # type: ignore[arg-type]


__all__ = ["LQR", "LQRConfig", "LQRParams", "lqr_gain", "lqr_step"]
