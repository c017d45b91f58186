"""Brute-force antipodal reference (tests only): a dense 2-D grid of exact residuals
sin(psi(b) - psi(a)) and (alpha(b) - alpha(a)) . T(a), cells where both change sign,
plain Newton with numerical Jacobians, then the side conditions."""

from __future__ import annotations

import numpy as np

from tactloc.geometry.profile import Profile


def _res(prof: Profile, x: np.ndarray) -> np.ndarray:
    ea, eb = prof.evaluate(x[:, 0]), prof.evaluate(x[:, 1])
    f1 = np.sin(eb.psi - ea.psi)
    f2 = np.sum((eb.point - ea.point) * np.column_stack([np.cos(ea.psi), np.sin(ea.psi)]), axis=1)
    return np.column_stack([f1, f2])


def brute_force_antipodal(prof: Profile, m: int = 700) -> np.ndarray:
    p = prof.perimeter
    g = np.linspace(0, p, m, endpoint=False)
    aa, bb = np.meshgrid(g, g, indexing="ij")
    x = np.column_stack([aa.ravel(), bb.ravel()])
    r = _res(prof, x).reshape(m, m, 2)

    def changes(a: np.ndarray) -> np.ndarray:
        c = np.stack([a, np.roll(a, -1, 0), np.roll(a, -1, 1), np.roll(np.roll(a, -1, 0), -1, 1)])
        return (c.min(axis=0) <= 0) & (c.max(axis=0) >= 0)

    cand = np.argwhere(changes(r[..., 0]) & changes(r[..., 1]))
    step = p / m
    x = np.column_stack([g[cand[:, 0]], g[cand[:, 1]]]) + step / 2
    eps = 1e-7
    for _ in range(30):
        f = _res(prof, x)
        ja = (_res(prof, x + np.array([eps, 0.0])) - _res(prof, x - np.array([eps, 0.0]))) / (
            2 * eps
        )
        jb = (_res(prof, x + np.array([0.0, eps])) - _res(prof, x - np.array([0.0, eps]))) / (
            2 * eps
        )
        jac = np.stack([ja, jb], axis=2)
        ok = np.abs(np.linalg.det(jac)) > 1e-300
        dx = np.zeros_like(x)
        dx[ok] = np.linalg.solve(jac[ok], f[ok][:, :, None])[:, :, 0]
        x = x - np.clip(dx, -step, step)
    f = _res(prof, x)
    x = np.mod(x[np.all(np.abs(f) < 1e-10, axis=1)], p)
    x[x > p * (1 - 1e-12)] = 0.0  # p itself is the start point
    ea, eb = prof.evaluate(x[:, 0]), prof.evaluate(x[:, 1])
    d = eb.point - ea.point
    opposite = np.cos(eb.psi - ea.psi) < 0
    inward = np.sum(d * np.column_stack([-np.sin(ea.psi), np.cos(ea.psi)]), axis=1) > 0
    far = np.hypot(d[:, 0], d[:, 1]) > 1e-9 * p
    x = np.sort(x[opposite & inward & far], axis=1)
    out: list[np.ndarray] = []
    for y in x:
        if not any(np.all(np.abs(y - o) < 1e-8) for o in out):
            out.append(y)
    return np.array(out).reshape(-1, 2)


def brute_force_families(prof: Profile, m: int = 3000) -> list[tuple[float, float, float, float]]:
    """Continua of antipodal pairs by brute force: grid points a having a grid point b with
    exactly opposite tangents (|sin| < 1e-12), the chord within half a grid step of a's
    normal and b on a's inner side; runs of at least 3 such a are one family, reported
    as (a first, a last, b at a first, b at a last)."""
    p = prof.perimeter
    g = np.linspace(0, p, m, endpoint=False)
    ev = prof.evaluate(g)
    t = np.column_stack([np.cos(ev.psi), np.sin(ev.psi)])
    n_in = np.column_stack([-t[:, 1], t[:, 0]])
    d = ev.point[None, :, :] - ev.point[:, None, :]  # [a, b]
    opposite = np.abs(np.sin(ev.psi[None, :] - ev.psi[:, None])) < 1e-12
    opposite &= np.cos(ev.psi[None, :] - ev.psi[:, None]) < 0
    along = np.abs(np.einsum("abk,ak->ab", d, t)) <= 0.5 * p / m
    inner = np.einsum("abk,ak->ab", d, n_in) > 1e-9 * p
    hit = opposite & along & inner
    has = hit.any(axis=1)
    out = []
    k = 0
    while k < m:  # runs of a along the grid
        if not has[k]:
            k += 1
            continue
        j = k
        while j + 1 < m and has[j + 1]:
            j += 1
        if j - k + 1 >= 3:
            b0 = g[np.flatnonzero(hit[k])[0]]
            b1 = g[np.flatnonzero(hit[j])[0]]
            out.append((float(g[k]), float(g[j]), float(b0), float(b1)))
        k = j + 1
    return out


def brute_force_continua(prof: Profile, pairs: np.ndarray, m: int = 700) -> int:
    """How many continua the brute-force pairs (``brute_force_antipodal``, a < b) form:
    runs of at least 5 pairs whose a and b both move by less than 3 grid steps from one
    to the next (isolated pairs are single points; a family is a dotted line)."""
    p = prof.perimeter
    step = 3 * p / m
    if len(pairs) == 0:
        return 0
    left = sorted(map(tuple, pairs))
    runs = 0
    while left:  # a few hundred points: greedy chaining in a from the smallest
        run = [left.pop(0)]
        grown = True
        while grown:
            grown = False
            for k, q in enumerate(left):
                if any(
                    abs((q[0] - r[0] + p / 2) % p - p / 2) < step
                    and abs((q[1] - r[1] + p / 2) % p - p / 2) < step
                    for r in run
                ):
                    run.append(left.pop(k))
                    grown = True
                    break
        runs += len(run) >= 5
    return runs


def antipodal_residual(prof: Profile, a: float, b: float) -> float:
    """The largest of the two antipodal residuals at (a, b) (0 for an antipodal pair)."""
    return float(np.max(np.abs(_res(prof, np.array([[a, b]])))))
