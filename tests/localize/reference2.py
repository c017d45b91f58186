"""Independent brute-force reference for two-finger pairs (never imported by the package):
a dense 2-D grid of exact residuals, every cell where both residuals change sign over its
corners, and plain Newton polishing (numpy's batched solve) from the cell centres."""

from __future__ import annotations

import numpy as np

from tactloc.geometry.profile import Profile


def _residuals(prof: Profile, x: np.ndarray, lengths0, lengths1, deltas) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.stack(
        [
            prof.window(x[:, 0], lengths0[k]) - prof.window(x[:, 1], lengths1[k]) - deltas[k]
            for k in range(2)
        ],
        axis=1,
    )


def brute_force_pairs(prof: Profile, lengths0, lengths1, deltas, m: int = 600) -> np.ndarray:  # type: ignore[no-untyped-def]
    p = prof.perimeter
    g = np.linspace(0.0, p, m, endpoint=False)
    f = [
        prof.window(g, lengths0[k])[:, None] - prof.window(g, lengths1[k])[None, :] - deltas[k]
        for k in range(2)
    ]

    def changes(a: np.ndarray) -> np.ndarray:
        c = np.stack([a, np.roll(a, -1, 0), np.roll(a, -1, 1), np.roll(np.roll(a, -1, 0), -1, 1)])
        return (c.min(axis=0) <= 0) & (c.max(axis=0) >= 0)

    cand = np.argwhere(changes(f[0]) & changes(f[1]))
    step = p / m
    x = np.column_stack([g[cand[:, 0]], g[cand[:, 1]]]) + step / 2
    for _ in range(40):
        r = _residuals(prof, x, lengths0, lengths1, deltas)
        jac = np.empty((x.shape[0], 2, 2))
        for k in range(2):
            jac[:, k, 0] = prof.window_derivative(x[:, 0], lengths0[k])
            jac[:, k, 1] = -prof.window_derivative(x[:, 1], lengths1[k])
        det = np.linalg.det(jac)
        ok = np.abs(det) > 1e-300
        dx = np.zeros_like(x)
        dx[ok] = np.linalg.solve(jac[ok], r[ok][:, :, None])[:, :, 0]
        x = x - np.clip(dx, -step, step)
    r = _residuals(prof, x, lengths0, lengths1, deltas)
    sols = np.mod(x[np.all(np.abs(r) < 1e-10, axis=1)], p)
    out: list[np.ndarray] = []
    for sol in sols:  # distinct solutions
        if not any(np.all(np.abs((sol - o + p / 2) % p - p / 2) < 1e-8) for o in out):
            out.append(sol)
    return np.array(out).reshape(-1, 2)
