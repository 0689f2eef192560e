"""The contact constraint (17) of JIS-MPC's QP: each sole in contact held still, its height, roll and pitch to the
ground plane fed back; with heel-off, held at a toe (or heel) edge instead (jismpc.control.heel_off)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from jismpc.control import anchoring, torso
from jismpc.control.heel_off import edge_linearization, pivot_offset, planned_pitch, strike_pitch
from jismpc.control.params import _DOWN, _LANDED, FEET


def _held(mask: np.ndarray) -> np.ndarray:
    """A foot in contact (or support) now stays held down until node k+1 (``mask`` at k..k+C): the nodes
    are delta apart, so a contact ending before k+1 would otherwise free the foot up to delta early."""
    mask[1] |= mask[0]
    return mask


def _without(W: np.ndarray, nodes: list[int]) -> np.ndarray:
    """Task weights ``W`` (C, rows) with the rows of ``nodes`` zeroed (a copy if any)."""
    if not nodes:
        return W
    W = W.copy()
    W[nodes] = 0.0
    return W


def _strike_reference(
    theta: np.ndarray, rate: np.ndarray, hard: np.ndarray, half_sole: float, pos: np.ndarray, vel: np.ndarray
) -> None:
    """The swing's pose errors ``pos``, ``vel`` (C, 6) against a reference that ends toe-up on its heel edge
    (heel-strike): pitched by ``theta`` (rate ``rate``, per node) about the heel edge, which stays on the
    nominal path; nothing where the sole is held down (``hard``)."""
    theta, rate = np.where(hard, 0.0, theta), np.where(hard, 0.0, rate)
    (dx, dz), (dx_dot, dz_dot) = pivot_offset(theta, rate, half_sole)
    pos[:, 0] -= dx
    pos[:, 2] -= dz
    pos[:, 4] -= theta
    vel[:, 0] -= dx_dot
    vel[:, 2] -= dz_dot
    vel[:, 4] -= rate


def _sole_pose(lin, tag: str, yaw: float) -> np.ndarray:
    """6-D sole task r of (8) now: its position, and its orientation error to a flat sole at ``yaw``."""
    pos, R = getattr(lin, f"{tag}_pos")[0], getattr(lin, f"{tag}_rot")[0]
    return np.concatenate([pos, pin.log3(R @ pin.rpy.rpyToMatrix(0.0, 0.0, yaw).T)])


def _pose_error(lin, tag: str, target: np.ndarray, depth: float = 0.0) -> np.ndarray:
    """6-D sole error to a flat footprint at ``target = (x, y, yaw)``, ``depth`` below the ground z = 0."""
    error = _sole_pose(lin, tag, target[2])
    error[:3] -= (target[0], target[1], -depth)
    return error


def _pose_errors(lin, tag: str, targets: np.ndarray, depth: float = 0.0) -> np.ndarray:
    """:func:`_pose_error` for each row of ``targets`` (C, 3), computed once per run of equal targets."""
    out, last = np.empty((len(targets), 6)), None
    for i, target in enumerate(targets.tolist()):
        if target != last:
            error, last = _pose_error(lin, tag, np.array(target), depth), target
        out[i] = error
    return out


class ContactRows:
    """JIS-MPC's (17) blocks (a mixin of :class:`jismpc.control.mpc.JISMPC`, whose state they read)."""

    def _contact_rows(self, lin, v, tag: str, targets: np.ndarray, nodes=None) -> tuple[np.ndarray, np.ndarray]:
        """(17) for one foot at k+1..k+C as ``A w = rhs``: zero sole velocity, with the pose error
        to its footprint fed back, ``v + lambda e = 0`` (``e``: height, roll, pitch to the ground
        plane; x, y, yaw to ``targets[a]``). A foot landing late settles onto the ground instead of
        freezing above it, and a landing velocity does not leave a drift."""
        p, C = self.params, self.params.C
        J, d = getattr(lin, f"{tag}_J"), getattr(lin, f"{tag}_d")
        P_v, p_v = self.k.condense(self.Psi_v, J, d)
        P_p, p_p = self.k.condense(self.Psi, J, d)
        pos, vel = self.k.free_evolution(np.zeros(6), J[0] @ v, C, p.delta)
        depth = self._press(lin, tag)
        pos += _pose_errors(lin, tag, targets, depth)
        if nodes is not None:  # anchored: the sole's velocity and pose error at the auxiliary nodes
            self._anchor_sole(
                nodes, tag, J, d, targets[:, 2], np.column_stack([targets[:, :2], np.full(C, -depth)]), pos, vel
            )
        gain = self._contact_gains
        return P_v + gain[:, None] * P_p, -(p_v + vel.reshape(-1) + gain * (p_p + pos.reshape(-1)))

    def _sole_prediction(self, nodes, tag: str, J, d, yaw, pos, vel) -> None:
        """The swing task's prediction (8) of sole ``tag`` (``pos``, ``vel``: (C, 6), in place) against the plan's
        ``yaw`` at k..k+C: anchored to the auxiliary ``nodes`` (:meth:`_anchor_sole`); else (the paper's, its
        orientation error taken against ``yaw[0]``) less the reference's turn from k to each node, as the torso's
        (first order; 0 on a straight plan). Without it a turning swing chased its yaw and landed short."""
        if nodes is not None:
            self._anchor_sole(nodes, tag, J, d, yaw[1:], np.zeros((len(yaw) - 1, 3)), pos, vel)
        else:
            pos[:, 3:] -= torso.turns(yaw)

    def _anchor_sole(self, nodes, tag: str, J, d, yaw, origin, pos, vel) -> None:
        """Anchor (8)'s prediction of sole ``tag`` (``pos``, ``vel``: (C, 6), in place) to the auxiliary ``nodes``:
        its pose there (position less ``origin`` (C, 3), orientation error to a flat sole at ``yaw``) and velocity."""
        exact = anchoring.sole_poses(getattr(nodes, f"{tag}_pos"), getattr(nodes, f"{tag}_rot"), yaw)
        exact[:, :3] -= origin
        pos += anchoring.defect(self.Psi, J, d, self._w_shift, pos, exact)
        vel += anchoring.defect(
            self.Psi_v, J, d, self._w_shift, vel, anchoring.velocities(getattr(nodes, f"{tag}_J"), nodes.v)
        )

    def _press(self, lin, tag: str) -> float:
        """The depth (17)'s height is fed back to: contact_press, or deeper for a landing sole (planned in
        contact, not yet down in this contact) so that it comes down at landing_speed at least
        (``gain (h + depth) >= landing_speed``). A sole that was down and rocks up on an edge is not pressed."""
        p, h = self.params, float(getattr(lin, f"{tag}_pos")[0, 2])
        if p.landing_speed > 0 and not self._landed[tag] and h > _LANDED:
            return max(p.contact_press, p.landing_speed / p.contact_gain - h)
        return p.contact_press

    def _footprints(self, foot: str, lin, tag: str, ref: dict, contact: np.ndarray) -> np.ndarray:
        """(x, y, yaw) that ``foot`` is held at, per node k+1..k+C: for its current contact, where it
        first was down (within ``_DOWN``); the planned footprint for a later one. Also notes
        whether the sole has landed in its current contact (within ``_LANDED``), which :meth:`_press` reads
        (a lower bar than ``_DOWN``'s: a sole 1 mm up is still landing)."""
        h = getattr(lin, f"{tag}_pos")[0, 2]
        self._landed[tag] = bool(contact[0]) and (self._landed[tag] or h <= _LANDED)
        if not contact[0]:
            self._anchors[foot], self._down[foot] = None, False
        elif not self._down[foot]:
            # anchored where it first is down: a sole still in the air (landing late) is not pulled back
            pos, R = getattr(lin, f"{tag}_pos")[0], getattr(lin, f"{tag}_rot")[0]
            self._anchors[foot] = np.array([pos[0], pos[1], np.arctan2(R[1, 0], R[0, 0])])
            self._down[foot] = bool(pos[2] <= _DOWN)
        targets = np.column_stack([ref["pos"][:, :2], ref["yaw"][1:]])
        if self._anchors[foot] is not None:
            targets[np.cumprod(contact[1:]).astype(bool)] = self._anchors[foot]
        return targets

    def _edge_pitches(self, t: float) -> dict[str, dict[str, np.ndarray]]:
        """Planned pitch and its rate, (2, C) at the nodes k+1..k+C, of each sole's toe edge
        (:func:`heel_off.planned_pitch`) and heel edge (:func:`heel_off.strike_pitch`)."""
        p = self.params
        times = t + p.delta * np.arange(1, p.C + 1)
        return {
            foot: {
                edge: np.array([pitch(self._strides, p.heel_off, foot, ti) for ti in times]).T
                for edge, pitch in (("toe", planned_pitch), ("heel", strike_pitch))
            }
            for foot in FEET
        }

    def _pivot_nodes(self, tg: dict, prints: dict, edges: dict | None) -> dict[str, dict[str, list[int]]]:
        """Nodes (0 = k+1) where (17) holds a sole's edge (heel_off), per foot: "toe" where the sole is held
        down and the ZMP box lies within ``pivot_tolerance`` of its toe edge or beyond, "heel" where a
        landing sole rolls flat on its heel edge (heel-strike)."""
        ho, C = self.params.heel_off, self.params.C
        if ho is None:
            return {foot: {"toe": [], "heel": []} for foot in FEET}
        toe = self.robot.sole_length / 2 - ho.pivot_tolerance
        out = {}
        for foot in FEET:
            hard = tg["hard"][foot][1:]
            toes = [i for i in range(C) if hard[i] and tg["lo"][i + 1, 0] >= prints[foot][i, 0] + toe]
            heels = [i for i in range(C) if hard[i] and i not in toes and edges[foot]["heel"][0, i] < 0]
            out[foot] = {"toe": toes, "heel": heels}
        return out

    def _pivot_rows(self, lin, v, tag, prints, edge, nodes, pitch, A, lo, hi) -> None:
        """(17) on the sole's ``edge`` ("toe" or "heel") at ``nodes``, written into the foot's rows ``A``, ``lo``,
        ``hi``: the edge point, roll and yaw held. On the toe the pitch goes heel-up only, by at least the
        planned ``pitch`` (theta, theta_dot per node: ``omega_pitch + lambda (e_pitch - theta) >= theta_dot``);
        on the heel it follows it (the same row, an equality)."""
        p, half = self.params, self.robot.sole_length / 2
        sign = 1.0 if edge == "toe" else -1.0
        points = prints.copy()
        points[:, 0] += sign * half
        lin_e = edge_linearization(lin, tag, np.array([sign * half, 0.0, 0.0]))
        A6, rhs = self._contact_rows(lin_e, v, tag, points)
        for i in nodes:
            rows = slice(6 * i, 6 * i + 6)
            A[rows], lo[rows], hi[rows] = A6[rows], rhs[rows], rhs[rows]
            lo[6 * i + 4] += p.contact_gain * pitch[0, i] + pitch[1, i]
            hi[6 * i + 4] = np.inf if edge == "toe" else lo[6 * i + 4]
        self.pivot_nodes += len(nodes)

    @property
    def anchors(self) -> dict[str, np.ndarray | None]:
        """(x, y, yaw) where each sole in contact first was down (None while it swings): heel-off's toe edges."""
        return {foot: None if a is None else a.copy() for foot, a in self._anchors.items()}
