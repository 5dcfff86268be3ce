"""Particle-swarm state and pure operators, shared by the ``paper`` and ``swarm`` planners.

After pyswarms (``backend/operators.py``): the swarm is one value, :class:`Swarm`, and
the operators return new arrays or a new ``Swarm``; a planner's loop only composes
them with its own cost, which scores the whole swarm at once,
``(n_particles, d) -> (n_particles,)``. Randomness comes in as an explicit
``numpy.random.Generator``. Sub-swarms (``n_groups``) each keep their own global best,
so several routes survive (particles ``g * m ... (g + 1) * m - 1`` form group ``g``).

>>> rng = np.random.default_rng(0)
>>> s = Swarm.start(np.arange(8.0).reshape(4, 2), np.zeros((4, 2)), np.array([3.0, 1.0, 2.0, 0.5]), n_groups=2)
>>> s.best_index().tolist()  # particle 1 leads group 0, particle 3 group 1
[1, 3]
>>> global_best(s)[:, 0].tolist()
[2.0, 2.0, 6.0, 6.0]
>>> v = compute_velocity(s, rng, w=0.5, c1=1.5, c2=1.5, v_max=1.0)
>>> bool(np.all(np.abs(v) <= 1.0))
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Swarm", "global_best", "compute_velocity", "compute_position", "wrap_angles"]


@dataclass(frozen=True)
class Swarm:
    """One swarm's state.

    position: (n, d) current particles
    velocity: (n, d)
    pbest_pos: (n, d) each particle's best position so far
    pbest_cost: (n,) its cost
    n_groups: independent sub-swarms of ``n // n_groups`` particles each
    """

    position: np.ndarray
    velocity: np.ndarray
    pbest_pos: np.ndarray
    pbest_cost: np.ndarray
    n_groups: int = 1

    @staticmethod
    def start(position: np.ndarray, velocity: np.ndarray, cost: np.ndarray, n_groups: int = 1) -> "Swarm":
        """The swarm before its first step: every particle's best is where it starts."""
        position = np.array(position, dtype=float)
        return Swarm(position, np.array(velocity, dtype=float), position.copy(), np.array(cost, dtype=float), int(n_groups))

    def best_index(self) -> np.ndarray:
        """Index of each group's best particle, ``(n_groups,)``."""
        m = len(self.pbest_cost) // self.n_groups
        grouped = self.pbest_cost[: m * self.n_groups].reshape(self.n_groups, m)
        return np.argmin(grouped, axis=1) + np.arange(self.n_groups) * m

    def moved(self, position: np.ndarray, velocity: np.ndarray, cost: np.ndarray) -> "Swarm":
        """The swarm at new positions with their costs; personal bests kept where not beaten."""
        better = cost < self.pbest_cost
        return Swarm(
            position,
            velocity,
            np.where(better[:, None], position, self.pbest_pos),
            np.where(better, cost, self.pbest_cost),
            self.n_groups,
        )


def global_best(swarm: Swarm) -> np.ndarray:
    """Each particle's group best position, ``(n, d)``."""
    m = len(swarm.pbest_cost) // swarm.n_groups
    return np.repeat(swarm.pbest_pos[swarm.best_index()], m, axis=0)


def wrap_angles(delta: np.ndarray, angle_dims: np.ndarray | list[int] | None) -> np.ndarray:
    """``delta (n, d)`` with the angle columns wrapped into [-pi, pi) (a new array)."""
    if angle_dims is None or len(angle_dims) == 0:
        return delta
    out = np.array(delta, dtype=float)
    out[:, angle_dims] = (out[:, angle_dims] + np.pi) % (2 * np.pi) - np.pi
    return out


def compute_velocity(
    swarm: Swarm,
    rng: np.random.Generator,
    *,
    w: float,
    c1: float,
    c2: float,
    v_max: np.ndarray | float,
    angle_dims: list[int] | None = None,
) -> np.ndarray:
    """Inertia + cognitive + social velocity, clipped to ``v_max``, ``(n, d)``.

    ``angle_dims``: columns that are angles; their pulls go the short way round.
    Draws ``r1`` then ``r2``, each ``(n, d)`` uniform, from ``rng``.
    """
    r1 = rng.uniform(size=swarm.position.shape)
    r2 = rng.uniform(size=swarm.position.shape)
    to_p = wrap_angles(swarm.pbest_pos - swarm.position, angle_dims)
    to_g = wrap_angles(global_best(swarm) - swarm.position, angle_dims)
    v = w * swarm.velocity + c1 * r1 * to_p + c2 * r2 * to_g
    return np.clip(v, -np.asarray(v_max), np.asarray(v_max))


def compute_position(
    swarm: Swarm,
    velocity: np.ndarray,
    lo: np.ndarray | None = None,
    hi: np.ndarray | None = None,
    angle_dims: list[int] | None = None,
) -> np.ndarray:
    """``position + velocity``, angles wrapped, clipped to the box ``[lo, hi]`` if given, ``(n, d)``."""
    x = swarm.position + velocity
    if angle_dims:
        x = wrap_angles(x, angle_dims)
    if lo is not None:
        x = np.clip(x, lo, hi)
    return x
