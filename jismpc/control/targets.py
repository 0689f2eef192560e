"""The plan sampled on JIS-MPC's grid: what the tasks track at the nodes k..k+C, the ZMP box of (10) turned with the
feet at k..k+C-1, and the world-aligned box over the preview k..k+C+H that the region (18) takes (a mixin of
:class:`jismpc.control.mpc.JISMPC`)."""

from __future__ import annotations

import numpy as np

from jismpc.control import torso
from jismpc.control.contacts import _held
from jismpc.control.heel_off import slide_boxes
from jismpc.control.params import FEET


class PlanTargets:
    """``_targets(t)``: needs ``params``, ``plan``, ``robot``, ``R_torso_ref`` and heel-off's ``_strides``."""

    def _targets(self, t: float) -> dict:
        """Plan samples over the horizon: feet references and contacts at k+1..k+C, boxes at k..k+C+H, the torso's
        reference R_ref,i (jismpc.control.torso) at k..k+C, its turns from k and the heading's rate at k+1..k+C."""
        p = self.params
        times = t + p.delta * np.arange(p.C + p.H + 1)  # k..k+C+H
        nodes = times[: p.C + 1]  # k..k+C
        feet, contact = {}, {}
        for foot in FEET:
            pos, vel, _, yaw = self.plan.foot_references(foot, nodes)
            feet[foot] = dict(now=pos[0], pos=pos[1:], vel=vel[1:], yaw=yaw)  # yaw: at k..k+C
            contact[foot] = _held(self.plan.contacts(foot, nodes))
        z_ref = self.plan.zmp_reference(times)
        lo, hi = self.plan.zmp_box(times)  # world-aligned, shrunk inside a turned sole: the region (18)'s
        # (10)'s box, turned with the feet: yaw, lo, hi at k..k+C-1
        box = self.plan.zmp_box_turned(times[: p.C], z_ref[: p.C])
        if p.heel_off is not None:  # heel-off plans along x: the turned box is the world-aligned one, slid
            slide_boxes(
                self._strides, p.heel_off, times, lo, hi, z_ref, self.plan.box_size[0], self.robot.sole_length / 2
            )
            box = (box[0], lo[: p.C], hi[: p.C])
        heading = self.plan.heading_at(nodes)
        torso_ref = dict(
            R=torso.references(self.R_torso_ref, heading),
            turn=torso.turns(heading),
            rate=torso.heading_rates(self.plan.heading_at, nodes[1:]),
        )
        return dict(feet=feet, contact=contact, hard=contact, lo=lo, hi=hi, box=box, z_ref=z_ref, torso=torso_ref)
