"""The symmetries of a frame's layout, as training augmentation (``TrainConfig.symmetry``).

A flat multirotor whose motors sit on one circle, each with its spin, is unchanged by some turns
about its vertical axis and some mirror images. Read through such a symmetry, a simulated flight
with rotor 1 damaged is a flight of the same vehicle with another rotor damaged: the rotor
channels and labels change places, and the body-frame states turn (or mirror) with the axes. One
flight then teaches the network the damage of every rotor it maps onto, and every combination of
several damaged rotors it maps onto: the hexa-X layout (three-fold, spins alternating) has six
symmetries, quad-X four.

``mirror`` (the body's y axis reversed, every spin reversed, as in a mirror) keeps a flight what
it was: a vehicle flying forward still flies forward. A turn makes a forward flight one at 120
degrees to the nose (hexa-X): the same physics, other flight directions than the missions fly.
``TrainConfig.symmetry``: ``none``, ``mirror`` (the identity and the mirror through the nose) or
``all`` (every symmetry of the layout).

The map holds where the simulated vehicles are drawn as symmetrically as their layout: the
reference airframe of ``sitl.airframe`` (equal arms, motors and propellers, equal roll and pitch
inertia and body drag), or airframes whose motors are drawn one by one from one spread, with a
centre-of-gravity shift drawn alike in every direction: the symmetry maps such a vehicle onto
another draw. :func:`check_airframes` refuses training flights whose airframe is not.

States (``monitor.pipeline.resample.FEATURES_BASE``): ``pn pe pd`` (m, NED), ``roll pitch yaw``
(rad), ``u v w`` (m/s, body FRD), ``p q r`` (rad/s, body), then one channel per rotor. Under the
mirror, a polar vector's y component changes sign, an axial one's (the body rates) x and z
components; roll and yaw change sign. Under a turn of the body axes by ``turn_deg`` (clockwise
seen from above, the sense of the arm angles), the x-y components of velocity and rates turn by
``-turn_deg``, the tilt (gravity in the body frame) with them, and the heading grows by the turn.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from monitor.errors import ConfigError
from monitor.pipeline.frames import frame_by_name

MODES = ("none", "mirror", "all")
_TOL_DEG = 1e-6


@dataclass(frozen=True)
class Symmetry:
    """Mirror first (when ``mirror``), then the body axes turned by ``turn_deg``. Entry ``j`` of
    ``rotors`` is the source rotor (0-based) whose channel and label the new rotor ``j`` takes."""

    mirror: bool
    turn_deg: float
    rotors: tuple[int, ...]

    @property
    def identity(self) -> bool:
        return not self.mirror and self.turn_deg == 0.0


def _same_angle(a: float, b: float) -> bool:
    return abs((a - b + 180.0) % 360.0 - 180.0) < _TOL_DEG


def layout_symmetries(angles_deg: Sequence[float], spins: Sequence[int]) -> list[Symmetry]:
    """Every mirror and turn that maps each motor (arm angle clockwise from the nose, spin) onto a
    motor of the same layout, the identity first. Coaxial layouts (two motors on one arm) have
    none but the identity: an upper and a lower rotor are not alike."""
    angles, n = [float(a) for a in angles_deg], len(angles_deg)
    if len(spins) != n:
        raise ConfigError("symmetry: one spin per motor angle")
    if any(_same_angle(angles[i], angles[j]) for i in range(n) for j in range(i)):
        return [Symmetry(False, 0.0, tuple(range(n)))]
    found: list[Symmetry] = []
    for mirror in (False, True):
        src = [-a if mirror else a for a in angles]
        spin = [-s if mirror else s for s in spins]
        turns = sorted({round((src[0] - b) % 360.0, 9) for b in angles})
        for turn in turns:
            rotors = []
            for j in range(n):
                k = [
                    k
                    for k in range(n)
                    if _same_angle(src[k] - turn, angles[j]) and spin[k] == spins[j]
                ]
                if len(k) != 1:
                    break
                rotors.append(k[0])
            if len(rotors) == n and len(set(rotors)) == n:
                found.append(Symmetry(mirror, 0.0 if turn == 0.0 else float(turn), tuple(rotors)))
    return found


def frame_symmetries(frame: str, mode: str) -> list[Symmetry]:
    """The symmetries that ``mode`` draws from for ``frame`` (the simulator's arm angles, the
    spins of ``monitor.pipeline.frames``)."""
    if mode not in MODES:
        raise ConfigError(f"training config: symmetry must be one of {MODES}, got {mode!r}")
    from sitl.airframe import MOTOR_ANGLES_DEG  # the simulated layout: training data only

    if frame not in MOTOR_ANGLES_DEG:
        raise ConfigError(f"symmetry: no simulated layout for frame {frame!r}")
    spins = [m.rotation for m in frame_by_name(frame).motors]
    every = layout_symmetries(MOTOR_ANGLES_DEG[frame], spins)
    if mode == "none":
        return every[:1]
    if mode == "mirror":
        return [s for s in every if s.identity or (s.mirror and s.turn_deg == 0.0)]
    return every


def check_airframes(airframes: Sequence[Mapping[str, Any]]) -> None:
    """Refuse airframes (label files' ``airframe`` entries) whose roll and pitch inertia or body
    drag differ: a turn of the body axes maps them onto no airframe the simulator draws. Motors,
    arms and propellers drawn one by one from one spread, and a centre-of-gravity shift drawn the
    same in every direction, map onto other draws of the same spread."""
    for af in airframes:
        missing = [k for k in ("inertia_kgm2", "body_cda_m2") if k not in af]
        if missing:
            raise ConfigError(
                f"symmetry: airframe {af.get('id', '?')!r} has no {' or '.join(missing)} to "
                "check; train it with symmetry: none"
            )
        why = []
        inertia = af["inertia_kgm2"]
        if abs(float(inertia[0]) - float(inertia[1])) > 1e-9 * abs(float(inertia[0])):
            why.append("roll and pitch inertia (inertia_kgm2)")
        cda = af["body_cda_m2"]
        if abs(float(cda[0]) - float(cda[1])) > 1e-12:
            why.append("x and y body drag (body_cda_m2)")
        if why:
            raise ConfigError(
                f"symmetry: airframe {af.get('id', '?')!r} is not symmetric: its "
                f"{' and '.join(why)} differ; train it with symmetry: none"
            )


class Augment:
    """Draws one symmetry per window of a batch and applies it to the raw (denormalised)
    windows and their labels."""

    def __init__(
        self,
        symmetries: Sequence[Symmetry],
        feature_names: Sequence[str],
        rotor_index: Sequence[int],
        offset: Sequence[float],
        scale: Sequence[float],
    ) -> None:
        self.symmetries = list(symmetries)
        self.col = {n: i for i, n in enumerate(feature_names)}
        self.rotor_index = torch.as_tensor(list(rotor_index))
        self.off = torch.as_tensor(np.asarray(offset, np.float32))
        self.inv = torch.as_tensor((1.0 / np.asarray(scale, np.float64)).astype(np.float32))

    def __call__(
        self, z: torch.Tensor, y: torch.Tensor, rng: np.random.Generator
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised windows ``z (B, T, F)`` and labels ``y (B, R)``, each window read through
        a symmetry drawn uniformly (the identity among them)."""
        if len(self.symmetries) < 2:
            return z, y
        pick = rng.integers(len(self.symmetries), size=z.shape[0])
        z, y = z.clone(), y.clone()
        for i, s in enumerate(self.symmetries):
            m = torch.from_numpy(pick == i)
            if s.identity or not bool(m.any()):
                continue
            x = z[m] / self.inv + self.off  # a copy: transformed in place
            z[m] = (self._transform(s, x) - self.off) * self.inv
            y[m] = y[m][:, list(s.rotors)]
        return z, y

    def apply(self, s: Symmetry, x: torch.Tensor) -> torch.Tensor:
        """Raw windows ``x (..., F)`` read through ``s`` (``x`` left as it is)."""
        return self._transform(s, x.clone())

    def _transform(self, s: Symmetry, out: torch.Tensor) -> torch.Tensor:
        """:meth:`apply` on ``out`` itself."""
        c = self.col
        if s.mirror:
            for name in ("pe", "roll", "yaw", "v", "p", "r"):
                if name in c:
                    out[..., c[name]] = -out[..., c[name]]
        if s.turn_deg:
            t = math.radians(s.turn_deg)
            ct, st = math.cos(t), math.sin(t)
            for a, b in (("u", "v"), ("p", "q")):
                if a in c and b in c:
                    xa, xb = out[..., c[a]].clone(), out[..., c[b]].clone()
                    out[..., c[a]] = ct * xa + st * xb
                    out[..., c[b]] = -st * xa + ct * xb
            if "roll" in c and "pitch" in c:
                phi, th = out[..., c["roll"]].clone(), out[..., c["pitch"]].clone()
                gx, gy, gz = (
                    -torch.sin(th),
                    torch.sin(phi) * torch.cos(th),
                    torch.cos(phi) * torch.cos(th),
                )
                gx, gy = ct * gx + st * gy, -st * gx + ct * gy
                out[..., c["roll"]] = torch.atan2(gy, gz)
                out[..., c["pitch"]] = torch.atan2(-gx, torch.sqrt(gy * gy + gz * gz))
            if "yaw" in c:
                out[..., c["yaw"]] = (
                    torch.remainder(out[..., c["yaw"]] + t + math.pi, 2 * math.pi) - math.pi
                )
        rotors = out[..., self.rotor_index]
        out[..., self.rotor_index] = rotors[..., list(s.rotors)]
        return out
