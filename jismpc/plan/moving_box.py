"""The moving ZMP box of paper IV-A on a footstep plan (a mixin of :class:`jismpc.plan.footstep_plan.FootstepPlan`):
on the support footprint in single support, sliding to the next one in double support; world-aligned, as the
region (18) takes it (:meth:`MovingBox.zmp_box`), and turned with the feet, as (10) constrains it
(:meth:`MovingBox.zmp_box_turned`)."""

from __future__ import annotations

import math

import numpy as np

from jismpc.errors import ConfigError
from jismpc.plan import footsteps, sole_box


class MovingBox:
    """Needs the plan's ``footsteps``, ``footprints``, ``gait``, ``step_times``, ``duration``, ``box_size``,
    ``sole_size``, ``zmp_margin``, ``boxes`` and the knots the plan's construction stores from these methods."""

    def _fit_boxes(self) -> np.ndarray:
        """The ZMP box (steps + 2, 2) of each footprint (jismpc.plan.sole_box.fitted_box): the preset's where it fits the
        turned sole with the margin, else shrunk; ConfigError naming the footprint if a side is under MIN_BOX_SIDE."""
        n = len(self.footprints) - 2
        boxes = np.array(
            [sole_box.fitted_box(self.box_size, self.sole_size, f.yaw, self.zmp_margin) for f in self.footprints]
        )
        for i, (f, box) in enumerate(zip(self.footprints, boxes)):
            if box.min() < sole_box.MIN_BOX_SIDE and np.any(box != self.box_size):  # a given small box stands
                raise ConfigError(
                    f"{footsteps.entry(i, n, f.side)}: at yaw {f.yaw:.3f} rad the world-aligned ZMP box "
                    f"{tuple(float(x) for x in self.box_size)} shrinks to ({box[0]:.4f}, {box[1]:.4f}) m to fit inside "
                    f"the {f.side} sole (sole_length={self.sole_size[0]}, sole_width={self.sole_size[1]}, "
                    f"zmp_margin={self.zmp_margin}), under MIN_BOX_SIDE = {sole_box.MIN_BOX_SIDE} m"
                )
        return boxes

    def _box_knots(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Knots (times, centers, sizes) of the piecewise-linear moving box (paper IV-A): on the support footprint,
        its box (:meth:`_fit_boxes`), in single support; center and size sliding to the next one's in double
        support; at the feet's midpoint, the mean of their two boxes, before the first step and after the last."""
        f, boxes = self.footsteps, self.boxes
        start = (f[0].position[:2] + f[1].position[:2]) / 2
        end = (f[-1].position[:2] + f[-2].position[:2]) / 2
        start_size, end_size = (boxes[0] + boxes[1]) / 2, (boxes[-1] + boxes[-2]) / 2
        times, centers, sizes = [0.0], [start], [start_size]
        if self.gait.steps:
            # hold at the midpoint, then slide to the first support foot in one double-support
            # time: a box leaving at t = 0 would leave a robot at rest outside its feasibility region
            step, single = self.step_times[0]  # the box slides over the first step's double support
            times.append(max(0.0, f[2].t_lift - (step - single)))
            centers.append(start)
            sizes.append(start_size)
        for k, step in enumerate(f[2:]):
            support = f[k + 1].position[:2]
            times += [step.t_lift, step.t_land]
            centers += [support, support]
            sizes += [boxes[k + 1], boxes[k + 1]]
        if not self.gait.steps:
            times.append(self.gait.initial_double_support)
            centers.append(start)
            sizes.append(start_size)
        times.append(self.duration)
        centers.append(end)
        sizes.append(end_size)
        return np.array(times), np.array(centers), np.array(sizes)

    def _box_yaw_knots(self) -> np.ndarray:
        """The moving box's yaw at :meth:`_box_knots`' times: the support footprint's in single support, turning
        to the next one's in double support, halfway between the two soles' before the first step and after
        the last (the footprints' yaws are unwrapped, so the box turns the short way)."""
        f = self.footsteps

        def between(a, b) -> float:  # two Footsteps
            return b.yaw + ((a.yaw - b.yaw + math.pi) % (2.0 * math.pi) - math.pi) / 2.0

        start, end = between(f[0], f[1]), between(f[-1], f[-2])
        yaws = [start, start] if self.gait.steps else [start]
        for k in range(len(f) - 2):
            yaws += [f[k + 1].yaw, f[k + 1].yaw]
        if not self.gait.steps:
            yaws.append(start)
        return np.array(yaws + [end])

    def zmp_reference(self, times: np.ndarray) -> np.ndarray:
        """Moving-box center (N, 2): the ZMP approximation x̃_z of the anticipative tail (14)."""
        t = self._times(times)
        return np.stack([np.interp(t, self._knot_t, self._knot_c[:, i]) for i in (0, 1)], axis=1)

    def zmp_box_size(self, times: np.ndarray) -> np.ndarray:
        """The moving box's size (N, 2) at N times: ``box_size`` throughout unless a footprint's box shrinks
        (jismpc.plan.sole_box), then interpolated between the footprints' boxes as the center is."""
        t = self._times(times)
        if self._box_constant:
            return np.broadcast_to(self.box_size, (t.size, 2))
        return np.stack([np.interp(t, self._knot_t, self._knot_s[:, i]) for i in (0, 1)], axis=1)

    def zmp_box(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Moving box of paper IV-A: bounds (lo, hi), each (N, 2), of X_z^min/X_z^max (center
        :meth:`zmp_reference`, size :meth:`zmp_box_size`); clamped to the initial box for t < 0 and to
        the final one for t > duration."""
        center = self.zmp_reference(times)
        if self._box_constant:
            return center - self.box_size / 2.0, center + self.box_size / 2.0
        half = self.zmp_box_size(times) / 2.0
        return center - half, center + half

    def zmp_box_turned(
        self, times: np.ndarray, center: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The moving box in its own frame, turned with the feet (paper IV-A in the feet's frames): its yaw
        ``psi`` (N,) and the bounds ``lo``, ``hi`` (N, 2) of ``R(psi)^T x_z``, the preset's ``box_size`` about
        :meth:`zmp_reference` turned by psi. At psi = 0 they are :meth:`zmp_box`'s, bit for bit. ``center``:
        :meth:`zmp_reference` at ``times`` when the caller has it already."""
        center = self.zmp_reference(times) if center is None else center
        psi = np.interp(self._times(times), self._knot_t, self._knot_y)
        c, s = np.cos(psi), np.sin(psi)
        local = np.stack([c * center[:, 0] + s * center[:, 1], c * center[:, 1] - s * center[:, 0]], axis=1)
        return psi, local - self.box_size / 2.0, local + self.box_size / 2.0
