"""What a jump achieves: its flights, and how far each carries the trunk along its command.

A jump is a flight (no foot on the ground) of at least ``MIN_FLIGHT_S``. A directional jump
does its task when each of its jumps carries the trunk ``JUMP_TRAVEL_M`` along the commanded
direction within ``JUMP_OFF_AXIS_M`` of it, with a flight of ``MIN_AIRBORNE_S`` or more: the
report judges the library by that (``travelled``) and the build tunes the directional jumps
on ``travel_score``, since the table's jump reward pays for height and barely for travel
(its velocity kernel exp(-|v - v_cmd|^2 / 0.25) is 0.02 at a standstill and 0.37 at half
the commanded 1 m/s).
"""

from __future__ import annotations

import numpy as np

MIN_FLIGHT_S = 0.1  # a time with no foot on the ground that counts as a jump
MIN_AIRBORNE_S = 0.15  # the longest flight of an episode, at least
JUMP_TRAVEL_M = 0.20  # per jump, along its direction
JUMP_OFF_AXIS_M = 0.10  # per jump, off that direction
TRAVEL_CAP = 1.5  # travel_score counts at most this many JUMP_TRAVEL_M per jump
# Upright: the projected gravity's z below this, the trunk within 37 degrees of level
UPRIGHT_GRAVITY_Z = -0.8


def along_and_left(displacement: np.ndarray, direction: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Planar displacements [..., 2] (m) split into their signed parts along ``direction``
    [2] and to that direction's left (rotated +90 degrees), each [...]; zeros for a zero
    direction (the robot starts facing +x, so the body-frame command is the world
    direction)."""
    d = np.asarray(displacement, dtype=float)
    norm = float(np.linalg.norm(direction))
    if norm == 0.0:
        return np.zeros(d.shape[:-1]), np.zeros(d.shape[:-1])
    u = np.asarray(direction, dtype=float) / norm
    return d @ u, d @ np.array([-u[1], u[0]])


def per_jump(along_m: np.ndarray, left_m: np.ndarray, jumps: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """An episode's travel and off-axis displacement per jump (m), each [...]: the whole
    displacement over ``max(jumps, 1)``."""
    n = np.maximum(np.asarray(jumps, dtype=float), 1.0)
    return np.asarray(along_m) / n, np.asarray(left_m) / n


def travelled(along_m: np.ndarray, left_m: np.ndarray, jumps: np.ndarray) -> np.ndarray:
    """[...] bool: the episode jumped, and every jump travelled ``JUMP_TRAVEL_M`` along its
    direction within ``JUMP_OFF_AXIS_M`` of it (on average over its jumps)."""
    travel, off_axis = per_jump(along_m, left_m, jumps)
    return ((np.asarray(jumps) > 0) & (travel >= JUMP_TRAVEL_M)
            & (np.abs(off_axis) <= JUMP_OFF_AXIS_M))


def travel_score(along_m: np.ndarray, left_m: np.ndarray, jumps: np.ndarray,
                 airborne_s: np.ndarray, fell: np.ndarray, upright: np.ndarray) -> np.ndarray:
    """What the build maximises for a directional jump, per episode [...]:

        s = min(d / JUMP_TRAVEL_M, TRAVEL_CAP) - |o| / JUMP_OFF_AXIS_M
            - [airborne_s < MIN_AIRBORNE_S] - 2 [fell or not upright at the end],

    with ``d`` and ``o`` the travel and off-axis displacement per jump (``per_jump``), ``d``
    counted 0 in an episode without a jump. The cap makes a mean over instances pay for
    every instance reaching the travel rather than one flying far; ``upright`` (projected
    gravity's z below ``UPRIGHT_GRAVITY_Z`` at the end, as the report judges a landing) pays
    for landing: without it, Jump Forward's anchor was tuned to one 0.59 m jump that left it
    sitting tipped back."""
    travel, off_axis = per_jump(along_m, left_m, jumps)
    travel = np.where(np.asarray(jumps) > 0, travel, 0.0)
    down = np.asarray(fell, dtype=bool) | ~np.asarray(upright, dtype=bool)
    return (np.minimum(travel / JUMP_TRAVEL_M, TRAVEL_CAP)
            - np.abs(off_axis) / JUMP_OFF_AXIS_M
            - (np.asarray(airborne_s) < MIN_AIRBORNE_S) - 2.0 * down)


class FlightCounter:
    """Per robot [N]: the flights of at least ``MIN_FLIGHT_S`` that have ended (``jumps``)
    and the longest time with no foot on the ground (``longest_s``), over policy steps."""

    def __init__(self, n: int, dt_s: float):
        self.dt_s = dt_s
        self.flight_s = np.zeros(n)
        self.jumps = np.zeros(n, dtype=int)
        self.longest_s = np.zeros(n)

    def update(self, foot_contact: np.ndarray, live: np.ndarray | bool = True) -> None:
        """One step: ``foot_contact`` [N, 4] bool; robots not ``live`` [N] are left as
        they are."""
        grounded = np.asarray(foot_contact).any(axis=1)
        live = np.broadcast_to(live, grounded.shape)
        self.jumps += live & grounded & (self.flight_s >= MIN_FLIGHT_S)
        flight = np.where(grounded, 0.0, self.flight_s + self.dt_s)
        self.flight_s = np.where(live, flight, self.flight_s)
        self.longest_s = np.where(live, np.maximum(self.longest_s, self.flight_s),
                                  self.longest_s)
