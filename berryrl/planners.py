"""Omniscient planners: they probe the environment's reward oracle where no policy can look.

References for what any policy could do, and the teachers of ``berryrl.demos``:

* ``shortest_first_reward``: the fewest steps from j0 to a first reward on one plant;
* ``reward_map``: which poses around j0 are rewarded on one plant;
* ``search_path``: the one search path, the same for every plant, that finds the first rewards of
  several plants soonest on average (from their reward maps).

They probe with ``ViewpointEnv.probe`` (the truth oracle answers exactly as a step there would).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["shortest_first_reward", "reward_map", "search_path", "PATH_STEPS", "PATH_BEAM", "PATH_MISS_COST"]

PATH_STEPS = 16  # the search path's length
PATH_BEAM = 64
PATH_MISS_COST = 26.0  # a plant the path never rewards counts as found at this step (the path's length + 10)


def _on_start_side(ws, rel0: float, dtheta: float) -> bool:
    """Whether the start's theta (``rel0`` above theta_min) plus ``dtheta`` stays in a partial theta
    range without crossing its gap (always on the full circle)."""
    return ws.full_circle or 0 <= rel0 + dtheta <= ws.theta_max - ws.theta_min


def shortest_first_reward(env, plant_id: int, max_steps: int = 20, grid: int = 2,
                          seed: int = 0) -> tuple[int, float, float, int]:
    """The fewest steps to a first +R_detect on plant ``plant_id`` for a policy that knows the reward
    map (an omniscient planner: a lower reference for any policy's ``first_reward``).

    A pose within Chebyshev distance k * action_bound of the start (in (theta, phi)) is reachable in
    exactly k steps along the straight line, which stays in J when the pose does (phi is an interval;
    theta wraps on the full circle, and on a partial range the pose is taken unwrapped, on the
    start's side of the gap).
    Poses are probed ring by ring, k = 1, 2, ... ``max_steps``, on a grid of spacing
    action_bound / ``grid`` (ring 1 includes the start: a standing step is rewarded there). Returns
    (k, theta, phi, probes) of the first rewarded grid pose, or (-1, nan, nan, probes) when none is
    found within ``max_steps``. Refining the grid by an integer factor can only lower k: a reward region
    narrower than the spacing can be missed, so k is exact up to the grid."""
    base = env.unwrapped
    base.reset(seed=seed, options={"plant_id": plant_id})
    cfg = base.config
    th0, ph0, d = base.theta, base.phi, cfg.action_bound / grid
    ws = base.workspace
    rel0 = (th0 - ws.theta_min) % (2 * math.pi)  # the start's theta above theta_min, unwrapped
    probes = 0
    for k in range(1, max_steps + 1):
        n, inner = k * grid, (k - 1) * grid if k > 1 else -1
        ring = [(i, j) for i in range(-n, n + 1) for j in range(-n, n + 1) if max(abs(i), abs(j)) > inner]
        ring.sort(key=lambda ij: (abs(ij[0]) + abs(ij[1]), ij))  # nearer offsets first: fewer probes on average
        for i, j in ring:
            th, ph = th0 + i * d, ph0 + j * d
            if not ws.contains(th, ph) or not _on_start_side(ws, rel0, i * d):
                continue
            probes += 1
            if base.probe(th, ph).confidence >= cfg.p_thresh:
                return k, th, ph, probes
    return -1, float("nan"), float("nan"), probes


def reward_map(env, plant_id: int, radius: int, seed: int = 0) -> tuple[np.ndarray, int]:
    """The reward map around j0 on plant ``plant_id`` (reset with ``seed``): whether the pose
    j0 + (i, j) * action_bound is rewarded, for i = -radius .. radius (theta) and j = j_min .. radius
    (phi, j_min the lowest offset inside J). Returns (mask of shape (2 radius + 1, radius - j_min + 1),
    j_min); ``mask[i + radius, j - j_min]``, poses outside J False. One probe per pose (the truth
    oracle answers as a step there would), so (2 r + 1)(r - j_min + 1) renders: an analysis tool."""
    base = env.unwrapped
    base.reset(seed=seed, options={"plant_id": plant_id})
    cfg, ws = base.config, base.workspace
    th0, ph0, d = base.theta, base.phi, cfg.action_bound
    j_min = -int(math.floor((ph0 - ws.phi_min) / d + 1e-9))
    rel0 = (th0 - ws.theta_min) % (2 * math.pi)
    mask = np.zeros((2 * radius + 1, radius - j_min + 1), bool)
    for i in range(-radius, radius + 1):
        if not _on_start_side(ws, rel0, i * d):
            continue
        for j in range(j_min, radius + 1):
            th, ph = th0 + i * d, ph0 + j * d
            if ws.contains(th, ph):
                mask[i + radius, j - j_min] = base.probe(th, ph).confidence >= cfg.p_thresh
    return mask, j_min


def search_path(maps: np.ndarray, j_min: int, steps: int = PATH_STEPS, width: int = PATH_BEAM,
                miss_cost: float = PATH_MISS_COST) -> list[tuple[int, int]]:
    """The one search path, the same for every plant, that reaches the plants' first rewards soonest on
    average: grid offsets (i, j) from j0, in action bounds, starting (0, 0), each step one king move
    (a full-bound action per component), never revisiting a pose.

    ``maps``: (plants, 2 r + 1, r - j_min + 1) reward maps (``reward_map``). A plant's time is
    1 when its start view is rewarded (a standing first step), else the first k whose pose is
    rewarded, else ``miss_cost``; the path minimises the sum by beam search (``width`` partial paths
    kept per length, those reaching the same pose with the same plants found merged)."""
    maps = np.asarray(maps, bool)
    r = (maps.shape[1] - 1) // 2
    found0 = maps[:, r, -j_min].copy()
    beams = [(0.0, [(0, 0)], found0)]
    moves = [(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1) if (a, b) != (0, 0)]
    for k in range(1, steps + 1):
        cand: dict = {}
        for cost, path, found in beams:
            i0, j0 = path[-1]
            for a, b in moves:
                i, j = i0 + a, j0 + b
                if abs(i) > r or not j_min <= j <= r or (i, j) in path:
                    continue
                hit = maps[:, i + r, j - j_min] & ~found
                nf = found | hit
                c = cost + k * int(hit.sum())
                key = ((i, j), nf.tobytes())
                score = c + miss_cost * int((~nf).sum())
                if key not in cand or cand[key][0] > score:
                    cand[key] = (score, c, path + [(i, j)], nf)
        if not cand:
            break
        beams = [(c, p, f) for _, c, p, f in sorted(cand.values(), key=lambda x: (x[0], x[2]))[:width]]
    return min(beams, key=lambda b: (b[0] + miss_cost * int((~b[2]).sum()), b[1]))[1]
