"""Brute-force reference over (s, eps): every location and radius error that fits all readings.

Independent of the package's searches and fits: a dense grid of the current
contact s and the relative radius error eps, the chi2 of every reading with the
angle offset taken as the weighted circular mean and the prior's term added,
local minima of that grid, polished by Nelder-Mead (scipy).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from tactloc.geometry.profile import Profile


def chi2_grid(
    prof: Profile,
    u: np.ndarray,
    angle: np.ndarray,
    r: float,
    noise: tuple[float, float],
    prior_sigma: float,
    s_end: np.ndarray,
    eps: np.ndarray,
) -> np.ndarray:
    """chi2 (len(s_end), len(eps)); the path is s_k = s_end - r (1 + eps) (u_k - u_K)."""
    su, sa = noise
    du = u - u[-1]
    y = angle + u
    out = np.empty((s_end.size, eps.size))
    for j, e in enumerate(eps):  # reference code: one eps at a time
        s = s_end[:, None] - r * (1 + e) * du[None, :]
        ev = prof.evaluate(s.ravel())
        psi = ev.psi.reshape(s.shape)
        w2 = 1.0 / (sa**2 + su**2 * (1 + r * ev.kappa.reshape(s.shape)) ** 2)
        res = y[None, :] - psi
        c = np.angle(np.sum(w2 * np.exp(1j * res), axis=1))
        d = np.angle(np.exp(1j * (res - c[:, None])))
        out[:, j] = np.sum(w2 * d**2, axis=1) + (e / prior_sigma) ** 2
    return out


def brute_force_fits(
    prof: Profile,
    u: np.ndarray,
    angle: np.ndarray,
    r: float,
    noise: tuple[float, float],
    prior_sigma: float,
    limit: float,
    reach: float = 3.0,
    grid: tuple[int, int] = (3000, 31),
) -> list[tuple[float, float, float]]:
    """(s_end, eps, chi2) of every local minimum of chi2 within ``reach`` prior sigmas below ``limit``."""
    s = np.linspace(0.0, prof.perimeter, grid[0], endpoint=False)
    e = np.linspace(-reach * prior_sigma, reach * prior_sigma, grid[1])
    c = chi2_grid(prof, u, angle, r, noise, prior_sigma, s, e)
    found = []
    for i in range(s.size):  # reference code: plain loops over the grid
        for j in range(e.size):
            v = c[i, j]
            nb = [
                c[(i + di) % s.size, j + dj]
                for di in (-1, 0, 1)
                for dj in (-1, 0, 1)
                if (di or dj) and 0 <= j + dj < e.size
            ]
            if v <= min(nb) and v <= 10 * limit:

                def f(x: np.ndarray) -> float:
                    return float(
                        chi2_grid(prof, u, angle, r, noise, prior_sigma, x[:1], x[1:])[0, 0]
                    )

                opt = minimize(
                    f, [s[i], e[j]], method="Nelder-Mead", options={"xatol": 1e-9, "fatol": 1e-9}
                )
                if opt.fun <= limit:
                    found.append(
                        (float(np.mod(opt.x[0], prof.perimeter)), float(opt.x[1]), float(opt.fun))
                    )
    out: list[tuple[float, float, float]] = []
    for x in sorted(found, key=lambda t: t[2]):
        if all(min(abs(x[0] - y[0]), prof.perimeter - abs(x[0] - y[0])) > 1e-5 for y in out):
            out.append(x)
    return out
