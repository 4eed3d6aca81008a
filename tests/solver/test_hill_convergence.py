"""The incremental scheme (eqs. 4–8) is implicit Euler on NOTES.md's continuous model: it must
converge at first order in Δt to a Radau (rtol 1e-10) integration of that model."""

import numpy as np

from myomesh.solver.materials.hill import FibreType, HillMuscle, hill_update

SLOW = FibreType("slow", sigma0=0.3, lambda_dot_m0=4.0, c=6.0, alpha=100.0, beta=0.01)
FAST = FibreType("fast", sigma0=0.25, lambda_dot_m0=12.0, c=3.5, alpha=80.0, beta=0.02)
T_END, T_RAMP = 0.6, 0.2


def stretch(t):
    """Shortening and lengthening within ±4 % at 2 Hz, across the Gordon plateau edges."""
    return 1.0 + 0.04 * np.sin(2 * np.pi * 2.0 * t)


def stretch_rate(t):
    return 0.04 * 2 * np.pi * 2.0 * np.cos(2 * np.pi * 2.0 * t)


def activation(t):
    """Smooth (C¹) ramp 0.05 → 1 over 0.2 s, then full activation. It starts above 0 because
    with α_a ∝ t² the continuous model is singular at t = 0 (σ_s ≤ 1.8 σ0 g α_a forces an
    unbounded CE rate), which would test Radau rather than the scheme."""
    ramp = 0.5 * (1 - np.cos(np.pi * np.minimum(t, T_RAMP) / T_RAMP))
    return 0.05 + 0.95 * np.where(t < T_RAMP, ramp, 1.0)


def discrete_history(dt):
    muscle = HillMuscle((SLOW, FAST), phi=0.8, E_E=0.05)
    t = np.arange(round(T_END / dt) + 1) * dt  # (T,)
    lam, act = stretch(t), activation(t)
    sigma = np.zeros((t.size, 2))  # (T, M)
    for n in range(1, t.size):
        sigma[n] = hill_update(muscle, lam[n - 1:n], lam[n:n + 1], dt, act[n:n + 1],
                               sigma[n - 1:n], [[0.5, 0.5]]).sigma_s[0]
    return t, sigma


def test_first_order_convergence_to_radau(hill_continuous):
    """Max error over t ∈ [0, 0.6] s (sampled every 8 ms) for Δt = 4, 2, 1, 0.5 ms; the fitted
    slope of log(error) against log(Δt) is 1 ± 0.15 for each fibre type (the Radau reference
    error, ~1e-10 relative, is far below the smallest scheme error, ~1e-3)."""
    dts = np.array([4e-3, 2e-3, 1e-3, 5e-4])
    t_cmp = np.arange(0, T_END + 1e-12, 8e-3)
    types = [dict(sigma0=f.sigma0, lambda_dot_m0=f.lambda_dot_m0, c=f.c, alpha=f.alpha,
                  beta=f.beta) for f in (SLOW, FAST)]
    reference = hill_continuous(types, stretch, stretch_rate, activation, [T_RAMP], t_cmp)
    errors = []
    for dt in dts:
        t, sigma = discrete_history(dt)
        idx = np.searchsorted(t, t_cmp - 1e-12)
        assert np.allclose(t[idx], t_cmp, atol=1e-12)
        errors.append(np.abs(sigma[idx] - reference).max(axis=0))
    errors = np.array(errors)  # (len(dts), M)
    peak = reference.max(axis=0)
    assert np.all(errors[-1] < 0.01 * peak)  # and the scheme is accurate at Δt = 0.5 ms
    for m in range(2):
        slope = np.polyfit(np.log(dts), np.log(errors[:, m]), 1)[0]
        assert abs(slope - 1.0) < 0.15, (m, slope, errors[:, m])
