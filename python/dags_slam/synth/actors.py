"""Moving actors of the synthetic benchmark and their behaviour scripts.

- ``Person``: an articulated body of 14 textured ellipsoids (head, neck, chest, hips, arms, legs,
  feet) driven by a gait cycle (hip/knee/arm swing proportional to walking speed), that walks,
  turns, stops, sits down on a chair and stands up again, or carries a box.
- ``CutoutPerson``: a real RGBA person photo on a card (alpha = mask) facing the camera's mean
  position, walking or swaying behind the desk; a COCO detector sees a real person.
- ``Balloon``: a floating, slowly spinning ellipsoid; ``CarriedBox``: a box held by a person.

Every actor's state is tabulated at ``STATE_RATE`` Hz from its script and linearly interpolated,
so ``primitives(t)`` can be evaluated at any time (the renderer differentiates surface positions
over a few milliseconds to get per-pixel surface speed).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import cv2
import numpy as np

from dags_slam.synth import textures as tex
from dags_slam.synth.raycast import Box, Card, Ellipsoid, Primitive, Texture

STATE_RATE = 200.0  # Hz, tabulation of actor states (proposed)
STRIDE_M = 1.3  # metres per gait cycle (two steps) (proposed, typical adult)


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


@dataclass
class StateTable:
    """Tabulated actor state: floor position, heading, gait phase and amplitude, sitting amount."""

    t0: float
    pos: np.ndarray  # (N, 2)
    heading: np.ndarray  # (N,) unwrapped radians
    phase: np.ndarray  # (N,)
    amp: np.ndarray  # (N,) gait amplitude in [0, 1]
    sit: np.ndarray  # (N,) 0 standing .. 1 seated

    def at(self, t: float) -> tuple[np.ndarray, float, float, float, float]:
        x = (t - self.t0) * STATE_RATE
        n = len(self.heading)
        x = min(max(x, 0.0), n - 1.0)
        i = min(int(np.floor(x)), n - 2)
        f = x - i

        def lerp(a):
            return a[i] * (1 - f) + a[i + 1] * f

        return lerp(self.pos), lerp(self.heading), lerp(self.phase), lerp(self.amp), lerp(self.sit)


@dataclass
class Chair:
    """A seat an actor can sit on: seat centre on the floor plane, facing direction (radians)."""

    seat: np.ndarray
    facing: float
    seat_height: float = 0.46

    @property
    def stand_point(self) -> np.ndarray:
        return self.seat + 0.32 * np.array([np.cos(self.facing), np.sin(self.facing)])


@dataclass
class Script:
    """A behaviour script: a list of (kind, duration, params) segments, executed in order."""

    segments: list = field(default_factory=list)
    start: np.ndarray = field(default_factory=lambda: np.zeros(2))
    heading: float = 0.0

    def describe(self) -> list[str]:
        return [f"{kind} {duration:.1f}s" for kind, duration, _ in self.segments]


def tabulate(script: Script, t_begin: float, t_end: float, speed: float) -> StateTable:
    """Run ``script`` from ``t_begin`` and tabulate the state until ``t_end`` (holds at the end)."""
    n = int(np.ceil((t_end - t_begin) * STATE_RATE)) + 2
    times = t_begin + np.arange(n) / STATE_RATE
    pos = np.zeros((n, 2))
    heading = np.zeros(n)
    phase = np.zeros(n)
    amp = np.zeros(n)
    sit = np.zeros(n)
    cur_pos, cur_head, cur_phase, cur_sit = script.start.astype(float), script.heading, 0.0, 0.0
    seg_start = t_begin
    filled = 0
    for kind, duration, params in script.segments:
        if filled >= n:
            break
        seg_end = seg_start + duration
        idx = np.arange(filled, n)
        idx = idx[times[idx] < seg_end]
        tau = (times[idx] - seg_start) / max(duration, 1e-9)
        s = _smoothstep(tau)
        if kind == "walk":
            target = np.asarray(params["to"], float)
            delta = target - cur_pos
            length = float(np.linalg.norm(delta))
            pos[idx] = cur_pos + np.outer(s, delta)
            heading[idx] = cur_head
            phase[idx] = cur_phase + 2 * np.pi * length * s / STRIDE_M
            velocity = length * 6 * tau * (1 - tau) / max(duration, 1e-9)
            amp[idx] = np.clip(velocity / speed, 0.0, 1.0)
            sit[idx] = cur_sit
            cur_pos, cur_phase = target, cur_phase + 2 * np.pi * length / STRIDE_M
        elif kind == "turn":
            target_head = float(params["to"])
            diff = (target_head - cur_head + np.pi) % (2 * np.pi) - np.pi
            pos[idx] = cur_pos
            heading[idx] = cur_head + diff * s
            phase[idx] = cur_phase
            sit[idx] = cur_sit
            cur_head = cur_head + diff
        elif kind in ("sit_down", "stand_up"):
            target = np.asarray(params["to"], float)
            pos[idx] = cur_pos + np.outer(s, target - cur_pos)
            heading[idx] = cur_head
            phase[idx] = cur_phase
            sit[idx] = s if kind == "sit_down" else 1.0 - s
            cur_pos, cur_sit = target, 1.0 if kind == "sit_down" else 0.0
        else:  # stop / seated: hold still
            pos[idx] = cur_pos
            heading[idx] = cur_head
            phase[idx] = cur_phase
            sit[idx] = cur_sit
        filled = int(idx[-1]) + 1 if len(idx) else filled
        seg_start = seg_end
    if filled < n:
        pos[filled:] = cur_pos
        heading[filled:] = cur_head
        phase[filled:] = cur_phase
        sit[filled:] = cur_sit
    return StateTable(t_begin, pos, heading, phase, amp, sit)


def _limb(a: np.ndarray, b: np.ndarray, radius: float, lateral: np.ndarray, texture: Texture):
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / max(length, 1e-9)
    x = np.cross(lateral, z)
    if np.linalg.norm(x) < 1e-6:
        x = np.cross([1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rot = np.stack([x, y, z], axis=1)
    radii = (radius, radius, 0.5 * length + 0.3 * radius)
    return Ellipsoid((a + b) / 2, radii, texture, rot)


class Actor:
    """Base class of moving things; ``coco_class`` is the COCO id or -1 (no detector class)."""

    kind = "actor"
    coco_class = -1

    def primitives(self, t: float) -> list[Primitive]:
        raise NotImplementedError

    def describe(self) -> dict:
        return {"kind": self.kind, "coco_class": self.coco_class}


class Person(Actor):
    """An articulated person of 14 ellipsoids driven by a ``StateTable``."""

    kind = "person"
    coco_class = 0

    def __init__(self, rng: np.random.Generator, table: StateTable, height: float = 1.75,
                 carrying: bool = False, script: Optional[Script] = None):
        self.table = table
        self.scale = height / 1.75
        self.height = height
        self.carrying = carrying
        self.script = script
        skin = [(224, 172, 140), (198, 134, 96), (141, 85, 54), (240, 200, 170)][
            int(rng.integers(4))
        ]
        self.shirt = tex.clothing(rng)
        self.pants = tex.clothing(rng, colour=tex.random_colour(rng, 20, 140), trousers=True)
        self.skin = tex.plain(skin, rng, strength=0.08)
        self.shoes = tex.plain((25, 22, 20), rng, strength=0.3)
        self.head = self._head_texture(rng, skin, self.scale)

    @staticmethod
    def _head_texture(rng, skin, scale: float) -> Texture:
        """Skin with hair on the crown, back and sides, and a face looking along +x."""
        radius_xy, radius_z = 0.1 * scale, 0.12 * scale
        width = int(np.ceil(2 * np.pi * radius_xy / tex.TEXEL_M))
        height = int(np.ceil(np.pi * radius_z / tex.TEXEL_M))
        img = tex.plain(skin, rng, size_m=0.7, strength=0.06).image[:height, :width].copy()
        hair = tex.random_colour(rng, 10, 90)
        img[: int(height * 0.32)] = hair  # the crown (small r = near the top of the head)
        face = width // 2  # lon = 0 -> s = pi * radius_xy
        half = width // 6
        img[int(height * 0.3) : int(height * 0.6), : face - half] = hair
        img[int(height * 0.3) : int(height * 0.6), face + half :] = hair
        for dx in (-half // 3, half // 3):
            cv2.circle(img, (face + dx, int(height * 0.45)), 2, (30, 30, 30), -1)
        cv2.line(img, (face - 5, int(height * 0.64)), (face + 5, int(height * 0.64)),
                 (120, 40, 40), 2)
        return Texture(img, tex.TEXEL_M)

    def describe(self) -> dict:
        out = super().describe()
        out.update(height=round(self.height, 3), carrying=self.carrying)
        if self.script is not None:
            out["script"] = self.script.describe()
        return out

    def body_frame(self, t: float) -> tuple[np.ndarray, np.ndarray, float, float, float]:
        pos, heading, phase, amp, sit = self.table.at(t)
        rot = _rot_z(heading)
        origin = np.array([pos[0], pos[1], 0.0])
        return origin, rot, phase, amp, sit

    def primitives(self, t: float) -> list[Primitive]:
        origin, rot, phase, amp, sit = self.body_frame(t)
        k = self.scale

        def world(p):
            return origin + rot @ np.asarray(p)

        lateral = rot[:, 1]
        pelvis_h = (0.93 - 0.025 * amp * abs(np.cos(phase))) * (1 - sit) + 0.56 * sit
        pelvis = np.array([0.0, 0.0, pelvis_h * k])
        lean = 0.04 + 0.12 * sit + 0.05 * amp
        up = np.array([np.sin(lean), 0.0, np.cos(lean)])

        def torso(h):
            return pelvis + up * h * k

        parts: list[Primitive] = []
        upright = rot @ np.array([[np.cos(lean), 0, np.sin(lean)], [0, 1, 0],
                                  [-np.sin(lean), 0, np.cos(lean)]])
        parts.append(Ellipsoid(world(torso(0.12)), np.array([0.12, 0.17, 0.16]) * k,
                               self.pants, upright))
        parts.append(Ellipsoid(world(torso(0.38)), np.array([0.13, 0.2, 0.21]) * k,
                               self.shirt, upright))
        parts.append(Ellipsoid(world(torso(0.6)), np.array([0.05, 0.05, 0.07]) * k,
                               self.skin, upright))
        parts.append(Ellipsoid(world(torso(0.73)), np.array([0.1, 0.085, 0.12]) * k,
                               self.head, upright))
        for side in (1.0, -1.0):
            swing = np.sin(phase + (0.0 if side > 0 else np.pi))
            # Arms (opposite to the leg on the same side).
            if self.carrying:
                shoulder_flex, elbow = 0.9, 0.8
            else:
                shoulder_flex = -0.35 * amp * swing + 0.7 * sit
                elbow = 0.25 + 0.35 * amp + 0.6 * sit
            shoulder = torso(0.55) + np.array([0.0, side * 0.2 * k, 0.0])
            inward = -side * 0.12 if self.carrying else 0.0
            elbow_p = shoulder + 0.3 * k * np.array(
                [np.sin(shoulder_flex), inward, -np.cos(shoulder_flex)])
            hand = elbow_p + 0.28 * k * np.array(
                [np.sin(shoulder_flex + elbow), inward, -np.cos(shoulder_flex + elbow)])
            parts.append(_limb(world(shoulder), world(elbow_p), 0.05 * k, lateral, self.shirt))
            parts.append(_limb(world(elbow_p), world(hand), 0.04 * k, lateral, self.skin))
            # Legs.
            hip_flex = 0.42 * amp * -swing + sit * (np.pi / 2)
            knee = amp * 0.6 * max(0.0, np.sin(phase + (0.0 if side > 0 else np.pi) + 1.3)) \
                + sit * (np.pi / 2) + 0.03
            hip = pelvis + np.array([0.0, side * 0.09 * k, 0.0])
            knee_p = hip + 0.44 * k * np.array([np.sin(hip_flex), 0.0, -np.cos(hip_flex)])
            ankle = knee_p + 0.43 * k * np.array(
                [np.sin(hip_flex - knee), 0.0, -np.cos(hip_flex - knee)])
            parts.append(_limb(world(hip), world(knee_p), 0.075 * k, lateral, self.pants))
            parts.append(_limb(world(knee_p), world(ankle), 0.055 * k, lateral, self.pants))
            parts.append(Ellipsoid(world(ankle + np.array([0.05, 0.0, -0.03]) * k),
                                   np.array([0.12, 0.05, 0.04]) * k, self.shoes, rot))
        return parts


class CarriedBox(Actor):
    """A cardboard box held in front of a (carrying) ``Person``."""

    kind = "carried_box"

    def __init__(self, rng: np.random.Generator, carrier: Person):
        self.carrier = carrier
        self.texture = tex.cardboard(rng)
        self.half = np.array([0.2, 0.17, 0.15]) * carrier.scale

    def primitives(self, t):
        origin, rot, *_ = self.carrier.body_frame(t)
        k = self.carrier.scale
        centre = origin + rot @ np.array([0.4 * k, 0.0, 1.05 * k])
        return [Box(centre, self.half, self.texture, rot)]


class Balloon(Actor):
    """A balloon drifting on a smooth random path and spinning slowly."""

    kind = "balloon"

    def __init__(self, rng: np.random.Generator, centre: np.ndarray, extent: np.ndarray):
        self.base = np.asarray(centre, float)
        self.extent = np.asarray(extent, float)
        self.freqs = rng.uniform(0.15, 0.45, size=(3, 2)) * 2 * np.pi
        self.phases = rng.uniform(0, 2 * np.pi, size=(3, 2))
        self.spin = rng.uniform(0.4, 0.9)
        colour = tex.random_colour(rng, 150, 255)
        self.texture = tex.fabric(rng, colour=colour, pattern="logo", size_m=1.0)

    def centre(self, t):
        w = np.sin(self.freqs * t + self.phases) @ np.array([0.7, 0.3])
        return self.base + self.extent * w

    def primitives(self, t):
        return [Ellipsoid(self.centre(t), (0.22, 0.22, 0.27), self.texture,
                          _rot_z(self.spin * t))]


class CutoutPerson(Actor):
    """A real person photo (RGBA, alpha = mask) on a vertical card facing ``look_at``."""

    kind = "cutout_person"
    coco_class = 0

    def __init__(self, rgba: np.ndarray, name: str, height: float, table: StateTable,
                 look_at: np.ndarray, bottom: float = 0.0, bob: float = 0.02,
                 script: Optional[Script] = None):
        self.rgba = rgba
        self.name = name
        self.height = height
        self.width = height * rgba.shape[1] / rgba.shape[0]
        self.table = table
        self.look_at = np.asarray(look_at, float)
        self.bottom = bottom
        self.bob = bob
        self.script = script

    def describe(self):
        out = super().describe()
        out.update(photo=self.name, height=round(self.height, 3), width=round(self.width, 3))
        if self.script is not None:
            out["script"] = self.script.describe()
        return out

    def primitives(self, t):
        pos, _, phase, amp, _ = self.table.at(t)
        to_cam = self.look_at[:2] - pos
        to_cam /= max(np.linalg.norm(to_cam), 1e-9)
        # The viewer's right (looking from look_at towards the card), so the photo is not mirrored.
        right = np.array([-to_cam[1], to_cam[0], 0.0])
        up = np.array([0.0, 0.0, 1.0])
        lift = self.bob * amp * abs(np.sin(phase))
        centre = np.array([pos[0], pos[1], self.bottom + self.height / 2 + lift])
        return [Card(centre, right, up, (self.width, self.height), self.rgba)]


@dataclass
class ActorSet:
    """The actors of a sequence, in instance-id order (instance id = index + 1)."""

    actors: list[Actor] = field(default_factory=list)
    camera_position: Optional[Callable[[float], np.ndarray]] = None

    def primitives(self, t: float) -> tuple[list[Primitive], np.ndarray]:
        prims: list[Primitive] = []
        owner = []
        for index, actor in enumerate(self.actors):
            parts = actor.primitives(t)
            prims.extend(parts)
            owner.extend([index + 1] * len(parts))
        return prims, np.asarray(owner, dtype=np.int32)
