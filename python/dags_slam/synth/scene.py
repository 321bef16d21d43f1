"""The synthetic indoor scene: room layout around a trajectory, actors, and per-frame rendering.

``build_layout`` lays a textured room out around the camera trajectory (scene frame: z up, x the
mean viewing direction): the front wall ~3 m ahead of the front-most camera position, side walls
at least 1.6 m to the side, a desk ~2.15 m ahead (as in TUM fr3's office sequences, with room
to walk between camera and desk) with a monitor and two chairs, shelves with books, a cabinet,
cardboard boxes, a plant; posters on every wall. ``build_actors`` gives each preset its movers with
behaviour scripts on the free floor in front of the camera, mostly 0.9–2.8 m from it (TUM fr3
walking_*: the people walk 1–2 m in front of the hand-held camera, between it and the desk).

``SyntheticScene.render`` ray-casts the static scene once, then the actors into the same z-buffer,
so the actor-free (``static``) render is exactly the normal render outside the instance masks.
Shading is Lambertian (ambient + one point light under the ceiling) and view-independent; actors
cast no shadows (which is what keeps ``static`` exact).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import cv2
import numpy as np

from dags_slam.errors import DatasetError
from dags_slam.synth import textures as tex
from dags_slam.synth.actors import (
    STRIDE_M,
    Actor,
    ActorSet,
    Balloon,
    CarriedBox,
    Chair,
    CutoutPerson,
    Person,
    Script,
    StateTable,
    tabulate,
)
from dags_slam.synth.config import SynthConfig
from dags_slam.synth.raycast import (
    Box,
    Camera,
    Card,
    Ellipsoid,
    Primitive,
    RoomBox,
    group_pixels,
    world_dirs,
    zbuffer,
)


@dataclass
class Layout:
    room: RoomBox
    furniture: list[tuple[str, Primitive]]
    chairs: list[Chair]
    footprints: list[tuple[np.ndarray, np.ndarray]]  # (lo xy, hi xy) of furniture on the floor
    camera_xy: np.ndarray  # (M, 2) horizontal camera positions (sub-sampled)
    front: float  # x of the front-most camera position
    light: np.ndarray

    @property
    def primitives(self) -> list[Primitive]:
        return [self.room] + [p for _, p in self.furniture]

    def describe(self) -> dict:
        return {
            "room_lo": self.room.lo.round(4).tolist(),
            "room_hi": self.room.hi.round(4).tolist(),
            "walls": {
                "back (x = lo)": float(self.room.lo[0]),
                "front (x = hi)": float(self.room.hi[0]),
                "right (y = lo)": float(self.room.lo[1]),
                "left (y = hi)": float(self.room.hi[1]),
                "floor (z = lo)": float(self.room.lo[2]),
                "ceiling (z = hi)": float(self.room.hi[2]),
            },
            "furniture": [
                {"name": name, **_prim_summary(p)} for name, p in self.furniture
            ],
            "light": self.light.round(4).tolist(),
        }

    def is_free(self, xy: np.ndarray, margin: float = 0.25, camera_clearance: float = 0.7) -> bool:
        lo, hi = self.room.lo, self.room.hi
        if not (lo[0] + 0.35 <= xy[0] <= hi[0] - 0.35 and lo[1] + 0.35 <= xy[1] <= hi[1] - 0.35):
            return False
        for f_lo, f_hi in self.footprints:
            if (f_lo[0] - margin <= xy[0] <= f_hi[0] + margin
                    and f_lo[1] - margin <= xy[1] <= f_hi[1] + margin):
                return False
        return bool(np.min(np.linalg.norm(self.camera_xy - xy, axis=1)) >= camera_clearance)


def _prim_summary(p: Primitive) -> dict:
    if isinstance(p, Card):
        return {"type": "card", "centre": p.centre.round(4).tolist(),
                "right": p.right.round(6).tolist(), "up": p.up.round(6).tolist(),
                "size": [round(p.size[0], 4), round(p.size[1], 4)]}
    if isinstance(p, Box):
        return {"type": "box", "centre": p.centre.round(4).tolist(),
                "half": p.half.round(4).tolist(), "rotation": p.rotation.round(6).tolist()}
    if isinstance(p, Ellipsoid):
        return {"type": "ellipsoid", "centre": p.centre.round(4).tolist(),
                "radii": p.radii.round(4).tolist()}
    return {"type": type(p).__name__}


# Person photos hung on the front wall (``posters``): a full-body photo this tall, an upper-body
# one this tall (m), tops at POSTER_TOP_M; the first hangs left of the front shelf.
POSTER_FULL_HEIGHT_M = 1.5
POSTER_UPPER_HEIGHT_M = 0.9
POSTER_TOP_M = 2.25
POSTER_GAP_M = 0.2


def hang_posters(layout: Layout, photos: list[tuple[str, np.ndarray]]) -> list[str]:
    """Hang ``photos`` flat on the front wall (x = hi), facing the camera, from the front
    shelf's left end (-y) outwards, as many as fit; they are static scene primitives named
    ``person_poster:<photo>``. Returns the names hung."""
    lo, hi = layout.room.lo, layout.room.hi
    shelf = [p for name, p in layout.furniture if name == "shelf_front_side"]
    right_edge = min((float(p.centre[1]) for p in shelf), default=0.5) - POSTER_GAP_M
    # A viewer facing +x has -y on the right; the card's normal (right x up) faces -x.
    right_vec, up = np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    hung = []
    edge = right_edge
    for name, rgba in photos:
        aspect = rgba.shape[1] / rgba.shape[0]
        height = POSTER_FULL_HEIGHT_M if aspect < 1 / 1.8 else POSTER_UPPER_HEIGHT_M
        width = height * aspect
        if edge - width < lo[1] + 0.3:
            break
        centre = np.array([hi[0] - 0.01, edge - width / 2, POSTER_TOP_M - height / 2])
        layout.furniture.append((f"person_poster:{name}",
                                 Card(centre, right_vec, up, (width, height), rgba)))
        hung.append(name)
        edge -= width + POSTER_GAP_M
    return hung


def lateral_script(layout: Layout, rng, duration: float, speed: float,
                   ahead: Optional[tuple[float, float]] = None) -> Script:
    """Pace side to side across the mean view direction (along y), ``ahead`` metres ahead of
    the mean camera: under the camera's sideways motion the walker's image motion runs along
    the epipolar lines, which only a depth-aware check tells apart from a static surface
    (default band: ``LATERAL_PERSON_AHEAD``)."""
    ahead = LATERAL_PERSON_AHEAD if ahead is None else ahead
    eye = layout.camera_xy.mean(axis=0)
    for _ in range(200):
        x = eye[0] + rng.uniform(*ahead)
        a, b = np.array([x, eye[1] + 0.9]), np.array([x, eye[1] - 0.9])
        if _path_free(layout, a, b):
            break
    else:
        raise DatasetError("synth: no free lateral path for the lateral walker in this room")
    script = Script(start=a, heading=-np.pi / 2)
    t = 0.0
    leg = 1.5 * float(np.linalg.norm(b - a)) / speed
    targets = (b, a)
    k = 0
    while t < duration:
        target = targets[k % 2]
        script.segments.append(("walk", leg, {"to": target}))
        script.segments.append(("turn", 1.3, {"to": np.pi / 2 if k % 2 == 0 else -np.pi / 2}))
        t += leg + 1.3
        k += 1
    return script


def _box(centre, half, texture, yaw=0.0) -> Box:
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Box(centre, half, texture, rot)


def build_layout(cam_positions: np.ndarray, rng: np.random.Generator) -> Layout:
    """Room and furniture around scene-frame camera positions (M, 3)."""
    cmin, cmax = cam_positions.min(axis=0), cam_positions.max(axis=0)
    front = float(cmax[0])
    lo = np.array([cmin[0] - 1.6, min(cmin[1] - 1.6, -2.4), 0.0])
    hi = np.array([front + 3.0, max(cmax[1] + 1.6, 2.4), max(2.7, cmax[2] + 0.7)])
    width = hi - lo
    walls = [
        tex.wall(rng, width[1], width[2]),  # -x (back)
        tex.wall(rng, width[1], width[2], posters=6),  # +x (front)
        tex.wall(rng, width[0], width[2], posters=5),  # -y
        tex.wall(rng, width[0], width[2], posters=5),  # +y
        tex.floor(rng, max(width[0], width[1])),
        tex.ceiling(rng, max(width[0], width[1])),
    ]
    room = RoomBox(lo, hi, walls)
    furniture: list[tuple[str, Primitive]] = []
    footprints = []

    def add(name, prim: Box, footprint=True):
        furniture.append((name, prim))
        if footprint:
            corners = np.array([[sx, sy, 0] for sx in (-1, 1) for sy in (-1, 1)]) * prim.half
            xy = (corners @ prim.rotation.T)[:, :2] + prim.centre[:2]
            footprints.append((xy.min(axis=0), xy.max(axis=0)))

    # Desk with monitor, keyboard and a pile of books, ~2.15 m ahead of the front-most camera:
    # the 0.8 m of free floor before it is where the people walk (TUM fr3 walking_*).
    wood = tex.wood(rng)
    desk_x = front + 2.15 + rng.uniform(-0.1, 0.1)
    desk_y = rng.uniform(-0.2, 0.2)
    add("desk_top", _box((desk_x, desk_y, 0.73), (0.35, 0.8, 0.02), wood))
    for sx in (-1, 1):
        for sy in (-1, 1):
            add("desk_leg", _box((desk_x + sx * 0.31, desk_y + sy * 0.76, 0.355),
                                 (0.025, 0.025, 0.355), wood), footprint=False)
    screen = tex.screen(rng)
    add("monitor", _box((desk_x + 0.12, desk_y + 0.25, 0.98), (0.025, 0.28, 0.18), screen,
                        yaw=np.pi), footprint=False)
    dark = tex.plain((45, 45, 50), rng)
    add("monitor_stand", _box((desk_x + 0.15, desk_y + 0.25, 0.8), (0.06, 0.1, 0.05), dark),
        footprint=False)
    add("keyboard", _box((desk_x - 0.12, desk_y + 0.2, 0.76), (0.07, 0.22, 0.012),
                         tex.fabric(rng, colour=(70, 70, 75), pattern="checks")),
        footprint=False)
    book_pile = tex.books(rng, 0.6, 0.3)
    add("books_on_desk", _box((desk_x - 0.05, desk_y - 0.5, 0.8), (0.12, 0.16, 0.05),
                              book_pile, yaw=0.3), footprint=False)
    # Two chairs at the desk's ends, facing the camera (-x).
    chairs = []
    for side in (-1, 1):
        cx, cy = desk_x + 0.05, desk_y + side * 1.3
        cloth = tex.fabric(rng)
        add("chair_seat", _box((cx, cy, 0.44), (0.22, 0.22, 0.025), cloth))
        add("chair_back", _box((cx + 0.2, cy, 0.72), (0.02, 0.22, 0.26), cloth),
            footprint=False)
        for sx in (-1, 1):
            for sy in (-1, 1):
                add("chair_leg", _box((cx + sx * 0.19, cy + sy * 0.19, 0.21),
                                      (0.015, 0.015, 0.21), dark), footprint=False)
        chairs.append(Chair(np.array([cx, cy]), np.pi))
    # Shelves with books against the front wall and a side wall.
    for name, centre_xy, yaw, length in (
        ("shelf_front", (hi[0] - 0.18, rng.uniform(0.6, 1.2)), 0.0, 1.0),
        ("shelf_side", (front + rng.uniform(0.5, 1.5), lo[1] + 0.18), np.pi / 2, 1.2),
    ):
        shelf_wood = tex.wood(rng)
        c, s = np.cos(yaw), np.sin(yaw)
        along = np.array([-s, c, 0.0])
        base = np.array([centre_xy[0], centre_xy[1], 0.0])
        for end in (-1, 1):
            add(name + "_side", _box(base + along * end * (length / 2) + [0, 0, 0.9],
                                     (0.17, 0.015, 0.9), shelf_wood, yaw), footprint=False)
        for level in range(5):
            add(name + "_board", _box(base + [0, 0, 0.05 + 0.43 * level],
                                      (0.17, length / 2, 0.015), shelf_wood, yaw),
                footprint=(level == 0))
            if level < 4:
                add(name + "_books", _box(base + [0, 0, 0.2 + 0.43 * level]
                                          - np.array([c, s, 0]) * 0.02,
                                          (0.13, length / 2 - 0.03, 0.14),
                                          tex.books(rng, length, 0.3), yaw), footprint=False)
    # A metal cabinet on the +y wall and cardboard boxes on the floor.
    add("cabinet", _box((front + rng.uniform(0.6, 1.4), hi[1] - 0.26, 0.5), (0.4, 0.25, 0.5),
                        tex.fabric(rng, colour=(110, 115, 125), pattern="stripes")))
    for k in range(3):
        half = rng.uniform(0.15, 0.3, size=3)
        corner = [(hi[0] - 0.6, lo[1] + 1.0), (lo[0] + 0.5, hi[1] - 0.6),
                  (lo[0] + 0.6, lo[1] + 0.6)][k]
        add("carton", _box((corner[0], corner[1], half[2]), half, tex.cardboard(rng),
                           yaw=rng.uniform(0, np.pi)))
    furniture.append(("plant", Ellipsoid((hi[0] - 0.4, hi[1] - 0.4, 0.55), (0.3, 0.3, 0.55),
                                         tex.fabric(rng, colour=(40, 120, 40), pattern="checks"))))
    footprints.append((np.array([hi[0] - 0.7, hi[1] - 0.7]), np.array([hi[0], hi[1]])))
    light = np.array([(lo[0] + hi[0]) / 2 + 0.5, (lo[1] + hi[1]) / 2, hi[2] - 0.3])
    step = max(1, len(cam_positions) // 200)
    return Layout(room, furniture, chairs, footprints, cam_positions[::step, :2], front, light)


# ---------------------------------------------------------------------------------------------
# Actors and their scripts


# Distance band (m from the mean camera position) of in-view waypoints. Walkers: TUM fr3
# walking_*, where the people walk 1-2 m ahead of the camera, between it and the desk, now and
# then past its ends or behind it. Photo cards (``people_photo``) keep the wider, farther band the
# generator used first: that preset tests detectors on clearly visible real photos, and cards
# walking 1 m from the camera hid the others behind them.
WALKER_VIEW_DISTANCE = (0.9, 2.8)
CARD_VIEW_DISTANCE = (1.1, 3.4)
# How far ahead of the mean camera the lateral walker paces (``lateral_walker``): a person
# walker, or a photo card (taller in the image at the same distance, so farther).
LATERAL_PERSON_AHEAD = (1.3, 1.7)
LATERAL_CARD_AHEAD = (1.6, 2.0)


def _random_free_point(layout: Layout, rng, near: Optional[np.ndarray] = None,
                       in_view: float = 0.9,
                       view_distance: tuple[float, float] = WALKER_VIEW_DISTANCE) -> np.ndarray:
    """A free floor point; with probability ``in_view`` inside the mean camera's field of view,
    ``view_distance`` metres from it."""
    lo, hi = layout.room.lo, layout.room.hi
    eye = layout.camera_xy.mean(axis=0)
    for _ in range(400):
        if rng.random() < in_view:
            angle = rng.uniform(-0.45, 0.45)  # ~ the fr3 camera's horizontal half-FOV (0.53 rad)
            dist = rng.uniform(*view_distance)
            p = eye + dist * np.array([np.cos(angle), np.sin(angle)])
        else:
            p = np.array([rng.uniform(layout.front + 0.5, hi[0] - 0.4),
                          rng.uniform(lo[1], hi[1])])
        if near is not None and not 0.8 <= np.linalg.norm(p - near) <= 3.2:
            continue
        if layout.is_free(p):
            return p
    raise DatasetError("synth: no free floor for actors in this room layout")


def _path_free(layout: Layout, a: np.ndarray, b: np.ndarray, skip_end: float = 0.0) -> bool:
    length = float(np.linalg.norm(b - a))
    for s in np.arange(0.0, max(length - skip_end, 0.0), 0.1):
        if not layout.is_free(a + (b - a) * s / max(length, 1e-9), margin=0.2):
            return False
    return True


def _route(layout: Layout, rng, a: np.ndarray, b: np.ndarray,
           skip_end: float = 0.0) -> Optional[list[np.ndarray]]:
    """Waypoints from a to b: straight when free, else via one free intermediate point."""
    if _path_free(layout, a, b, skip_end):
        return [b]
    for _ in range(60):
        via = _random_free_point(layout, rng, in_view=0.5)
        if _path_free(layout, a, via) and _path_free(layout, via, b, skip_end):
            return [via, b]
    return None


def walker_script(layout: Layout, rng, duration: float, speed: float,
                  chair: Optional[Chair],
                  view_distance: tuple[float, float] = WALKER_VIEW_DISTANCE) -> Script:
    """Walk between free points, turn, stop and start again; sit on ``chair`` now and then."""
    start = _random_free_point(layout, rng, in_view=1.0, view_distance=view_distance)
    heading = float(rng.uniform(-np.pi, np.pi))
    script = Script(start=start, heading=heading)
    pos, t = start, 0.0
    seated_once = False

    def turn_to(target_heading):
        nonlocal heading, t
        diff = (target_heading - heading + np.pi) % (2 * np.pi) - np.pi
        dur = abs(diff) / 3.0 + 0.3  # ~170 deg/s, as people turn on the spot
        script.segments.append(("turn", dur, {"to": heading + diff}))
        heading += diff
        t += dur

    def walk_to(target):
        nonlocal pos, t
        delta = target - pos
        turn_to(float(np.arctan2(delta[1], delta[0])))
        dur = 1.5 * float(np.linalg.norm(delta)) / speed
        script.segments.append(("walk", dur, {"to": target}))
        pos = target
        t += dur

    while t < duration:
        roll = rng.random()
        if (chair is not None and roll < (0.45 if not seated_once else 0.2) and t > 1.0
                and np.linalg.norm(pos - chair.stand_point) > 0.5):
            stand = chair.stand_point
            route = _route(layout, rng, pos, stand, skip_end=0.45)
            if route is not None:
                for waypoint in route:
                    walk_to(waypoint)
                turn_to(chair.facing)
                script.segments.append(("stop", 0.4, {}))
                script.segments.append(("sit_down", 1.3, {"to": chair.seat}))
                seated = float(rng.uniform(2.5, 6.0))
                script.segments.append(("seated", seated, {}))
                script.segments.append(("stand_up", 1.3, {"to": stand}))
                t += 0.4 + 2.6 + seated
                pos = stand
                seated_once = True
                continue
        if roll < 0.7:
            for _ in range(30):
                target = _random_free_point(layout, rng, near=pos, view_distance=view_distance)
                if _path_free(layout, pos, target):
                    walk_to(target)
                    break
            else:
                script.segments.append(("stop", 1.0, {}))
                t += 1.0
        else:
            dur = float(rng.uniform(1.0, 3.0))
            script.segments.append(("stop", dur, {}))
            t += dur
    return script


def follower_table(camera_position: Callable[[np.ndarray], np.ndarray],
                   camera_forward: Callable[[np.ndarray], np.ndarray], t_begin: float,
                   t_end: float, distance: float, speed: float) -> StateTable:
    """A person kept ``distance`` ahead of the (smoothed) camera, facing away from it."""
    from dags_slam.synth.actors import STATE_RATE

    n = int(np.ceil((t_end - t_begin) * STATE_RATE)) + 2
    times = t_begin + np.arange(n) / STATE_RATE
    pos = camera_position(times)[:, :2]
    fwd = camera_forward(times)[:, :2]
    kernel = np.ones(int(STATE_RATE)) / STATE_RATE  # 1 s moving average
    fwd = np.stack([np.convolve(np.pad(fwd[:, i], len(kernel) // 2, mode="edge"), kernel,
                                "valid")[:n] for i in range(2)], axis=1)
    fwd /= np.maximum(np.linalg.norm(fwd, axis=1, keepdims=True), 1e-9)
    pos = np.stack([np.convolve(np.pad(pos[:, i], len(kernel) // 2, mode="edge"), kernel,
                                "valid")[:n] for i in range(2)], axis=1)
    target = pos + distance * fwd
    heading = np.unwrap(np.arctan2(fwd[:, 1], fwd[:, 0]))
    step = np.linalg.norm(np.diff(target, axis=0), axis=1)
    dist = np.concatenate([[0.0], np.cumsum(step)])
    velocity = np.concatenate([[0.0], step * STATE_RATE])
    amp = np.clip(velocity / speed, 0.0, 1.0)
    phase = 2 * np.pi * dist / STRIDE_M
    return StateTable(t_begin, target, heading, phase, amp, np.zeros(n))


def load_cutouts(people_dir: Optional[Path],
                 option: str = "cutouts") -> list[tuple[str, np.ndarray]]:
    """RGBA person cut-outs (float, alpha = mask) from ``people_dir`` (*.png, sorted by name);
    ``option`` names the synth option that needs them in the error."""
    if people_dir is None or not Path(people_dir).is_dir():
        raise DatasetError(
            f"synth option {option} needs the RGBA person photos: folder {people_dir} not found "
            "(pass --people-dir DIR with *.png cut-outs whose alpha is the person mask)"
        )
    out = []
    for path in sorted(Path(people_dir).glob("*.png")):
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None or img.ndim != 3 or img.shape[2] != 4:
            raise DatasetError(f"{path}: not an RGBA PNG (the alpha channel is the person mask)")
        rgba = img[..., [2, 1, 0, 3]].astype(np.float32) / 255.0
        out.append((path.name, rgba))
    if not out:
        raise DatasetError(f"{people_dir}: no *.png person cut-outs")
    return out


def build_actors(cfg: SynthConfig, layout: Layout, rng: np.random.Generator, t_begin: float,
                 t_end: float, camera_position, camera_forward,
                 people_dir: Optional[Path] = None) -> ActorSet:
    duration = t_end - t_begin + 1.0
    actors: list[Actor] = []
    chairs = list(layout.chairs) if cfg.sitting else []

    def add_walker(carrying=False):
        chair = chairs.pop(0) if (chairs and not carrying) else None
        script = walker_script(layout, rng, duration, cfg.walk_speed * rng.uniform(0.85, 1.1),
                               chair)
        table = tabulate(script, t_begin, t_end + 1.0, cfg.walk_speed)
        person = Person(rng, table, height=float(rng.uniform(1.6, 1.88)), carrying=carrying,
                        script=script)
        actors.append(person)
        return person

    if cfg.person_tracking:
        table = follower_table(camera_position, camera_forward, t_begin, t_end + 1.0, 1.15,
                               cfg.walk_speed)
        actors.append(Person(rng, table, height=1.78))
    for k in range(cfg.people):
        if k == 0 and cfg.lateral_walker:
            speed = cfg.walk_speed * rng.uniform(0.85, 1.1)
            script = lateral_script(layout, rng, duration, speed)
            table = tabulate(script, t_begin, t_end + 1.0, cfg.walk_speed)
            actors.append(Person(rng, table, height=float(rng.uniform(1.6, 1.88)),
                                 script=script))
        else:
            add_walker()
    if cfg.carried_box:
        carrier = add_walker(carrying=True)
        actors.append(CarriedBox(rng, carrier))
    if cfg.balloon:
        centre = np.array([layout.front + 1.2, 0.0, 1.4])
        actors.append(Balloon(rng, centre, np.array([0.5, 1.0, 0.35])))
    if cfg.cutouts:
        photos = load_cutouts(people_dir, "cutouts")
        look_at = np.mean(layout.camera_xy, axis=0)
        full = [p for p in photos if p[1].shape[0] > 1.8 * p[1].shape[1]]
        upper = [p for p in photos if p not in full]
        for k, (name, rgba) in enumerate(full):
            if k == 0 and cfg.lateral_walker and cfg.people == 0:
                script = lateral_script(layout, rng, duration, 0.8 * cfg.walk_speed,
                                        ahead=LATERAL_CARD_AHEAD)
            else:
                script = walker_script(layout, rng, duration, 0.8 * cfg.walk_speed, None,
                                       view_distance=CARD_VIEW_DISTANCE)
            table = tabulate(script, t_begin, t_end + 1.0, cfg.walk_speed)
            actors.append(CutoutPerson(rgba, name, float(rng.uniform(1.65, 1.8)), table,
                                       look_at, script=script))
        for k, (name, rgba) in enumerate(upper):
            # Upper-body photos stand behind the desk (which hides where the photo ends) and
            # sway from side to side.
            desk = dict(layout.furniture)["desk_top"]
            x = desk.centre[0] + 0.55
            y0 = desk.centre[1] + (k - (len(upper) - 1) / 2) * 0.9
            script = Script(start=np.array([x, y0]), heading=np.pi)
            for _ in range(int(duration / 2.0) + 2):
                script.segments.append(("walk", 1.6, {"to": np.array([x, y0 + 0.25])}))
                script.segments.append(("stop", 0.6, {}))
                script.segments.append(("walk", 1.6, {"to": np.array([x, y0 - 0.1])}))
            table = tabulate(script, t_begin, t_end + 1.0, cfg.walk_speed)
            height = 0.95 if rgba.shape[1] < rgba.shape[0] else 0.8
            actors.append(CutoutPerson(rgba, name, height, table, look_at, bottom=0.62,
                                       bob=0.0, script=None))
    return ActorSet(actors)


# ---------------------------------------------------------------------------------------------
# Rendering


@dataclass
class FrameRender:
    """Noise-free render of one frame, with and without actors."""

    depth: np.ndarray  # (H, W) z-depth (m), inf where nothing
    rgb: np.ndarray  # (H, W, 3) float [0, 1]
    instance: np.ndarray  # (H, W) uint16, 0 = static
    speed: np.ndarray  # (H, W) surface speed (m/s), 0 on static surfaces
    velocity: np.ndarray  # (H, W, 3) surface velocity (m/s)
    cos_incidence: np.ndarray  # (H, W)
    albedo_lum: np.ndarray  # (H, W)
    static_depth: np.ndarray
    static_rgb: np.ndarray
    static_cos: np.ndarray
    static_albedo_lum: np.ndarray
    points: np.ndarray = field(repr=False, default=None)  # (H, W, 3) world points


class SyntheticScene:
    """Static primitives + actors + light; ``render`` gives a ``FrameRender``."""

    def __init__(self, camera: Camera, static: list[Primitive], actors: ActorSet,
                 light: np.ndarray, ambient: float = 0.45, diffuse: float = 0.55,
                 velocity_dt: float = 0.005):
        self.camera = camera
        self.static = static
        self.actors = actors
        self.light = np.asarray(light, float)
        self.ambient = ambient
        self.diffuse = diffuse
        self.velocity_dt = velocity_dt

    def shade(self, points, normals, albedo, dirs):
        facing = np.where(np.einsum("ij,ij->i", normals, dirs) > 0, -1.0, 1.0)
        normals = normals * facing[:, None]
        to_light = self.light - points
        to_light /= np.maximum(np.linalg.norm(to_light, axis=1, keepdims=True), 1e-9)
        lambert = np.maximum(np.einsum("ij,ij->i", normals, to_light), 0.0)
        rgb = albedo * (self.ambient + self.diffuse * lambert)[:, None]
        dn = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
        cos = -np.einsum("ij,ij->i", normals, dn)
        return np.clip(rgb, 0.0, 1.0), cos

    def render(self, world_from_camera: np.ndarray, t: float,
               with_actors: bool = True, camera: Optional[Camera] = None) -> FrameRender:
        cam = self.camera if camera is None else camera
        shape = (cam.height, cam.width)
        n_static = len(self.static)
        dirs_soa = world_dirs(cam, world_from_camera)
        depth_s2, prim_s2 = zbuffer(cam, world_from_camera, self.static, dirs=dirs_soa)
        origin = world_from_camera[:3, 3]
        dirs = np.stack([c.ravel() for c in dirs_soa], axis=1)
        depth_s, prim_s = depth_s2.ravel(), prim_s2.ravel()
        n = depth_s.shape[0]
        normal = np.zeros((n, 3))
        albedo = np.zeros((n, 3))
        for k, idx in group_pixels(prim_s, n_static):
            nrm, alb, _ = self.static[k].surface(origin, dirs[idx], depth_s[idx])
            normal[idx], albedo[idx] = nrm, alb
        points_s = origin + dirs * np.where(np.isfinite(depth_s), depth_s, 0.0)[:, None]
        rgb_s, cos_s = self.shade(points_s, normal, albedo, dirs)
        lum_s = _luma(albedo)

        depth, prim = depth_s2.copy(), prim_s2.copy()
        instance = np.zeros(n, np.uint16)
        velocity = np.zeros((n, 3))
        rgb, cos, lum, points = rgb_s.copy(), cos_s.copy(), lum_s.copy(), points_s.copy()
        if with_actors and self.actors.actors:
            prims, owner = self.actors.primitives(t)
            zbuffer(cam, world_from_camera, prims, depth, prim, id_offset=n_static,
                    dirs=dirs_soa)
            depth, prim = depth.ravel(), prim.ravel()
            groups = list(group_pixels(prim, len(prims), offset=n_static))
            if groups:
                dt = self.velocity_dt
                before, _ = self.actors.primitives(t - dt)
                after, _ = self.actors.primitives(t + dt)
                for k, idx in groups:
                    nrm, alb, loc = prims[k].surface(origin, dirs[idx], depth[idx])
                    pts = origin + dirs[idx] * depth[idx, None]
                    rgb[idx], cos[idx] = self.shade(pts, nrm, alb, dirs[idx])
                    points[idx] = pts
                    lum[idx] = _luma(alb)
                    instance[idx] = owner[k]
                    velocity[idx] = (after[k].world_from_local(loc)
                                     - before[k].world_from_local(loc)) / (2 * dt)
        else:
            depth = depth.ravel()
        speed = np.zeros(n)
        moving = np.nonzero(instance)[0]
        speed[moving] = np.sqrt((velocity[moving] ** 2).sum(axis=1))
        return FrameRender(
            depth=depth.reshape(shape), rgb=rgb.reshape(shape + (3,)),
            instance=instance.reshape(shape), speed=speed.reshape(shape),
            velocity=velocity.reshape(shape + (3,)), cos_incidence=cos.reshape(shape),
            albedo_lum=lum.reshape(shape), static_depth=depth_s2,
            static_rgb=rgb_s.reshape(shape + (3,)), static_cos=cos_s.reshape(shape),
            static_albedo_lum=lum_s.reshape(shape), points=points.reshape(shape + (3,)),
        )


def _luma(rgb: np.ndarray) -> np.ndarray:
    return 0.299 * rgb[:, 0] + 0.587 * rgb[:, 1] + 0.114 * rgb[:, 2]
