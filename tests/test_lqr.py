"""The plain-Python LQR (core/lqr.py) against python-control's, and closed-form cases."""

from __future__ import annotations

import subprocess
import sys

import control
import numpy as np
import pytest

from uavswarm.core.lqr import RiccatiError, _subsystems, lqr, solve_care
from uavswarm.core.position_control import LqrWeights, design_lqr, linear_model


def augmented(weights: LqrWeights) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    a, b = (np.asarray(m) for m in linear_model())
    c = np.hstack([np.eye(3), np.zeros((3, 3))])
    a_aug = np.block([[a, np.zeros((6, 3))], [c, np.zeros((3, 3))]])
    b_aug = np.vstack([b, np.zeros((3, 4))])
    return a_aug, b_aug, np.diag(weights.q), np.diag(weights.r)


@pytest.mark.parametrize(
    "weights",
    [
        LqrWeights(),
        LqrWeights(q=(1.0, 2.0, 3.0, 0.5, 0.5, 0.5, 0.1, 0.1, 0.1), r=(1.0, 1.0, 1.0, 1.0)),
        LqrWeights(q=(60.0, 60.0, 100.0, 25.0, 25.0, 30.0, 100.0, 100.0, 30.0), r=(4.0, 4.0, 1.0, 400.0)),
    ],
)
def test_equals_python_control(weights: LqrWeights) -> None:
    a, b, q, r = augmented(weights)
    k, s = lqr(a, b, q, r)
    k_ref, s_ref, poles_ref = control.lqr(a, b, q, r)
    poles = np.linalg.eigvals(a - b @ np.asarray(k))
    np.testing.assert_allclose(k, k_ref, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(s, s_ref, rtol=1e-9, atol=1e-10)
    # Repeated complex poles come in any order: compare the characteristic polynomials.
    np.testing.assert_allclose(np.poly(poles).real, np.poly(poles_ref).real, rtol=1e-8)


def test_independent_axes_are_solved_apart_to_the_same_gains() -> None:
    """The position loop is three axes, each (position, velocity, integral) with its own
    input, and yaw drives no state: solved block by block, to python-control's gains,
    and to the same gains as when weights too small to matter couple them (solved whole)."""
    a, b, q, r = augmented(LqrWeights())
    parts = _subsystems(*(m.tolist() for m in (a, b, q, r)))
    assert parts is not None
    assert sorted(sorted(states) for states, _ in parts) == [[0, 3, 6], [1, 4, 7], [2, 5, 8]]
    k, _ = lqr(a, b, q, r)
    assert k[2] == [0.0] * 9  # yaw: no state to drive
    coupled = q.copy()
    coupled[0, 1] = coupled[1, 0] = coupled[1, 2] = coupled[2, 1] = 1e-300
    assert _subsystems(*(m.tolist() for m in (a, b, coupled, r))) is None
    k_whole, _ = lqr(a, b, coupled, r)
    np.testing.assert_allclose(k, k_whole, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(k, control.lqr(a, b, q, r)[0], rtol=1e-9, atol=1e-10)


def test_agent_gains_equal_python_control() -> None:
    gains = design_lqr()
    k_ref, _, _ = control.lqr(*augmented(LqrWeights()))
    np.testing.assert_allclose(np.hstack([gains.k_state, gains.k_int]), k_ref, rtol=1e-9, atol=1e-10)


def test_double_integrator_with_integral_action_closed_form() -> None:
    """Double integrator with integral action, Q = diag(10, 1, 5), R = 0.1: python-control
    0.10's lqr gives K = [13.652, 6.108, 7.071]."""
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    b = np.array([[0.0], [1.0], [0.0]])
    k, _ = lqr(a, b, np.diag([10.0, 1.0, 5.0]), np.array([[0.1]]))
    np.testing.assert_allclose(k, [[13.652, 6.108, 7.071]], atol=1e-3)
    # K_I = sqrt(q_i / r) exactly for this structure.
    assert k[0][2] == pytest.approx(np.sqrt(5.0 / 0.1), rel=1e-12)
    assert np.all(np.linalg.eigvals(a - b @ np.asarray(k)).real < 0.0)


def test_scalar_riccati_closed_form() -> None:
    # a = 1, b = 1, q = 1, r = 1: 2 s - s^2 + 1 = 0, s = 1 + sqrt(2).
    s = solve_care(np.array([[1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[1.0]]))
    assert s[0][0] == pytest.approx(1.0 + np.sqrt(2.0), rel=1e-14)


def test_refusals() -> None:
    with pytest.raises(ValueError, match="R must be 1x1"):
        lqr(np.zeros((2, 2)), np.zeros((2, 1)), np.eye(2), np.eye(2))
    with pytest.raises(ValueError, match="A must be square"):
        lqr(np.zeros((2, 3)), np.zeros((2, 1)), np.eye(2), np.eye(1))
    # An unstable mode that the input cannot reach: no stabilising solution.
    with pytest.raises(RiccatiError, match="not stabilisable"):
        lqr(np.diag([1.0, -1.0]), np.array([[0.0], [1.0]]), np.eye(2), np.eye(1))


def test_agent_imports_neither_control_nor_scipy_nor_numpy() -> None:
    """numpy alone is 15 MB of an agent's RSS (10.8 MB bare, 26.0 MB after import numpy)."""
    code = (
        "import sys; import uavswarm.agent.cli, uavswarm.agent.node; "
        "from uavswarm.agent.config import AgentConfig; "
        "from uavswarm.agent.controller import AgentController; "
        "AgentController(AgentConfig(id=1)); "
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('control', 'scipy', 'numpy')); "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
