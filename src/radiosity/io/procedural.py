"""Built-in scenes made of axis-aligned quads: two rooms sharing a wall, an office floor.

Every face is a quad, counter-clockwise seen from its front (the side with the
air it bounds): room walls face into their room, furniture faces out of its
solid. Faces that lie flush on a floor or a wall are left out, so no two faces
overlap in one plane; a hole in a wall or a ceiling (a doorway, a light) is cut
out of it as quads whose edges meet the hole's own faces, so each room's air is
closed. Lengths in metres, y up.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import SceneError
from ..scene import Camera, Material, Scene, Surface

__all__ = ["two_rooms", "office", "OFFICE_DEFAULT_ROOMS", "OFFICE_MAX_ROOMS"]


# ---------------------------------------------------------------- quads
def _rect(axis: int, c: float, u: tuple[float, float], v: tuple[float, float],
          sign: int) -> np.ndarray:
    """An axis-aligned rectangle in the plane ``x[axis] = c``, front normal ``sign * e_axis``.

    ``u`` spans axis ``(axis + 1) % 3`` and ``v`` axis ``(axis + 2) % 3``; with
    ``e_u x e_v = e_axis`` the corner order below runs counter-clockwise seen
    from ``+e_axis``, and is reversed for ``sign < 0``.
    """
    iu, iv = (axis + 1) % 3, (axis + 2) % 3
    q = np.zeros((4, 3))
    q[:, axis] = c
    q[:, iu] = (u[0], u[1], u[1], u[0])
    q[:, iv] = (v[0], v[0], v[1], v[1])
    return q if sign > 0 else q[::-1].copy()


def _holed(u: tuple[float, float], v: tuple[float, float], holes) -> list:
    """Cover the rectangle ``u x v`` minus axis-aligned ``holes`` with rectangles.

    ``holes`` are ``((u0, u1), (v0, v1))`` inside the rectangle, pairwise
    disjoint. The rectangle is cut into bands at every hole's v bounds, and each
    band into the longest runs not covered by a hole; the pieces' edges meet the
    holes' edges exactly (T-vertices where bands meet, no gaps, no overlaps).
    """
    cuts = sorted({v[0], v[1], *(b for _, hv in holes for b in hv)})
    out = []
    for b0, b1 in zip(cuts[:-1], cuts[1:]):
        inside = sorted(hu for hu, hv in holes if hv[0] <= b0 and b1 <= hv[1])
        a = u[0]
        for h0, h1 in inside:
            if h0 > a:
                out.append(((a, h0), (b0, b1)))
            a = h1
        if a < u[1]:
            out.append(((a, u[1]), (b0, b1)))
    return out


def _box(lo, hi, omit=()) -> list[np.ndarray]:
    """The faces of an axis-aligned box, facing out; ``omit`` names faces to leave out.

    Face names are ``"-x" "+x" "-y" "+y" "-z" "+z"``; leave out the faces that
    lie flush on a floor or a wall (they would overlap it).
    """
    faces = []
    for axis, name in enumerate("xyz"):
        iu, iv = (axis + 1) % 3, (axis + 2) % 3
        u, v = (lo[iu], hi[iu]), (lo[iv], hi[iv])
        if "-" + name not in omit:
            faces.append(_rect(axis, lo[axis], u, v, -1))
        if "+" + name not in omit:
            faces.append(_rect(axis, hi[axis], u, v, +1))
    return faces


def _room_shell(lo, hi, *, doors=None, lights=(), ceiling_lights=None) -> dict[str, list]:
    """The inward faces of a room's box: floor, ceiling (with light holes), four walls.

    Parameters
    ----------
    lo, hi : (3,) float
        The room's air, ``lo[1]`` the floor and ``hi[1]`` the ceiling height.
    doors : dict of str to list of ((a0, a1), (y0, y1)), optional
        Openings per wall (``"-x" "+x" "-z" "+z"``): ``a`` along the wall's
        horizontal axis (z for the x walls, x for the z walls), ``y`` up.
    lights : list of ((x0, x1), (z0, z1))
        Holes in the ceiling, filled by the light quads returned under ``"lights"``.
    """
    doors = doors or {}
    x, y, z = (lo[0], hi[0]), (lo[1], hi[1]), (lo[2], hi[2])
    out = {"floor": [_rect(1, y[0], z, x, +1)], "ceiling": [], "walls": [], "lights": []}
    # ceiling: u is z, v is x for axis 1
    for hu, hv in _holed(z, x, [(hz, hx) for hx, hz in lights]):
        out["ceiling"].append(_rect(1, y[1], hu, hv, -1))
    for hx, hz in lights:
        out["lights"].append(_rect(1, y[1], hz, hx, -1))
    # x walls: axis 0, u is y, v is z; door holes given as (z range, y range)
    for name, c, sign in (("-x", x[0], +1), ("+x", x[1], -1)):
        holes = [(hy, hz) for hz, hy in doors.get(name, [])]
        for hu, hv in _holed(y, z, holes):
            out["walls"].append(_rect(0, c, hu, hv, sign))
    # z walls: axis 2, u is x, v is y; door holes given as (x range, y range)
    for name, c, sign in (("-z", z[0], +1), ("+z", z[1], -1)):
        for hu, hv in _holed(x, y, doors.get(name, [])):
            out["walls"].append(_rect(2, c, hu, hv, sign))
    return out


def _surface(name: str, material: str, quads) -> Surface:
    q = np.asarray(quads, dtype=np.float64).reshape(-1, 4, 3)
    n = len(q)
    return Surface(name, material, q.reshape(-1, 3), np.arange(4 * n),
                   np.arange(0, 4 * n + 1, 4))


# ---------------------------------------------------------------- two rooms
_TWO_ROOMS_MATERIALS = {
    "wall": Material("wall", diffuse=(0.75, 0.74, 0.72)),
    "floor": Material("floor", diffuse=(0.55, 0.5, 0.45)),
    "wood": Material("wood", diffuse=(0.62, 0.45, 0.3)),
    "box": Material("box", diffuse=(0.7, 0.7, 0.7)),
    "light": Material("light", diffuse=(0.78, 0.78, 0.78), emission=(17.0, 15.0, 12.0)),
}


def two_rooms() -> Scene:
    """Two rooms back to back sharing a thin wall; only one is lit (a light-leak test).

    Each room is 4 m (x) by 3 m (z) by 2.5 m high, in metres with y up. The lit
    room spans x in [0, 4], the dark room x in [4.1, 8.1]: the shared wall is
    0.1 m thick, modelled as one face per room (x = 4 facing the lit room,
    x = 4.1 facing the dark room) and four faces closing the gap between them
    at the floor, the ceiling and both ends, so each room's air is sealed. The
    lit room has a 0.8 m by 0.8 m ceiling light (radiance (17, 15, 12),
    W sr^-1 m^-2; the light fills a hole in the ceiling, nothing overlaps), a
    table 0.75 m high whose top touches the back wall (z = 3) standing on four
    legs, and a 0.5 m box turned 25 degrees on the floor. The dark room is
    empty and has no emitter: every path from it ends on its own walls, so its
    radiance must come out zero. The camera stands in the lit room and looks
    at the table.

    Returns
    -------
    Scene
        Surfaces ``lit_room``, ``lit_floor``, ``light``, ``dark_room``,
        ``dark_floor``, ``wall_gap``, ``table``, ``box``.
    """
    H, D, T = 2.5, 3.0, 0.1
    lit = _room_shell((0.0, 0.0, 0.0), (4.0, H, D), lights=[((1.6, 2.4), (1.1, 1.9))])
    dark = _room_shell((4.0 + T, 0.0, 0.0), (8.0 + T, H, D))
    # the slab between the two wall faces, closed at its four edges (faces out of the slab)
    gap = _box((4.0, 0.0, 0.0), (4.0 + T, H, D), omit=("-x", "+x"))
    # table: top 1.4 x 0.8 x 0.04 at 0.71..0.75 m, its back against the wall z = D
    tx, tz, top = (0.8, 2.2), (D - 0.8, D), (0.71, 0.75)
    table = _box((tx[0], top[0], tz[0]), (tx[1], top[1], tz[1]), omit=("+z",))
    leg = 0.05
    for lx in (tx[0] + 0.03, tx[1] - 0.03 - leg):
        for lz in (tz[0] + 0.03, tz[1] - 0.03 - leg):
            # the legs stand on the floor and meet the underside of the top: no end faces
            table += _box((lx, 0.0, lz), (lx + leg, top[0], lz + leg), omit=("-y", "+y"))
    # a 0.5 m box on the floor, turned about y around its centre
    c, h, ang = np.array([3.05, 0.0, 2.1]), 0.25, math.radians(25.0)
    rot = np.array([[math.cos(ang), 0, math.sin(ang)], [0, 1, 0], [-math.sin(ang), 0, math.cos(ang)]])
    box = [(f - np.array([c[0], 0, c[2]])) @ rot.T + c
           for f in _box((c[0] - h, 0.0, c[2] - h), (c[0] + h, 2 * h, c[2] + h), omit=("-y",))]
    surfaces = [
        _surface("lit_room", "wall", lit["walls"] + lit["ceiling"]),
        _surface("lit_floor", "floor", lit["floor"]),
        _surface("light", "light", lit["lights"]),
        _surface("dark_room", "wall", dark["walls"] + dark["ceiling"]),
        _surface("dark_floor", "floor", dark["floor"]),
        _surface("wall_gap", "wall", gap),
        _surface("table", "wood", table),
        _surface("box", "box", box),
    ]
    camera = Camera(position=(3.6, 1.55, 0.35), look_at=(1.5, 0.55, 2.5), fov=62.0,
                    width=320, height=240)
    return Scene(surfaces, dict(_TWO_ROOMS_MATERIALS), camera, name="two-rooms", exposure=0.0, units="m")


# ---------------------------------------------------------------- office
OFFICE_DEFAULT_ROOMS = 4
OFFICE_MAX_ROOMS = 10000

_OFFICE_MATERIALS = {
    "wall": Material("wall", diffuse=(0.72, 0.72, 0.68)),
    "ceiling": Material("ceiling", diffuse=(0.8, 0.8, 0.8)),
    "carpet": Material("carpet", diffuse=(0.35, 0.38, 0.45)),
    "desk": Material("desk", diffuse=(0.66, 0.52, 0.36)),
    "computer": Material("computer", diffuse=(0.25, 0.25, 0.27)),
    "chair": Material("chair", diffuse=(0.5, 0.2, 0.15)),
    "cabinet": Material("cabinet", diffuse=(0.6, 0.62, 0.65)),
    "light": Material("light", diffuse=(0.8, 0.8, 0.8), emission=(9.0, 9.0, 8.0)),
}

# one room, local coordinates: air x in [0, W], z in [0, D], y in [0, H]
_W, _D, _H, _T = 6.0, 5.0, 3.0, 0.1         # room width, depth, height; partition thickness
_DOOR_A, _DOOR_H = (0.6, 1.5), 2.1          # doorway: along the wall from the low corner; height
_LIGHT = 0.6                                # square ceiling panels


def _chair(x: tuple[float, float], z: tuple[float, float], back_low_z: bool) -> list[np.ndarray]:
    """A chair as one L-shaped solid (seat block and backrest, no overlapping faces), on the floor.

    Nine quads facing out: front, seat top, backrest front and top, rear, and
    each L-shaped side as two quads. The backrest is at the low-z end, or at the
    high-z end (mirrored, corner order reversed to keep the fronts outside).
    """
    seat, top, back = 0.45, 0.9, 0.1
    z0, z1 = 0.0, z[1] - z[0]
    zb = z0 + back
    faces = [_rect(2, z1, x, (0.0, seat), +1), _rect(1, seat, (zb, z1), x, +1),
             _rect(2, zb, x, (seat, top), +1), _rect(1, top, (z0, zb), x, +1),
             _rect(2, z0, x, (0.0, top), -1)]
    for c, sign in ((x[0], -1), (x[1], +1)):
        faces += [_rect(0, c, (0.0, top), (z0, zb), sign), _rect(0, c, (0.0, seat), (zb, z1), sign)]
    out = []
    for f in faces:
        f = f.copy()
        if back_low_z:
            f[:, 2] += z[0]
        else:
            f[:, 2] = z[1] - f[:, 2]            # a mirror turns the faces inside out:
            f = f[::-1].copy()                   # reverse the corners
        out.append(f)
    return out


def _office_room_template() -> dict[str, np.ndarray]:
    """The parts every office room shares (floor, ceiling, lights, furniture), local coordinates."""
    lights = [((cx - _LIGHT / 2, cx + _LIGHT / 2), (cz - _LIGHT / 2, cz + _LIGHT / 2))
              for cz in (_D / 4, 3 * _D / 4) for cx in (_W / 6, _W / 2, 5 * _W / 6)]
    shell = _room_shell((0.0, 0.0, 0.0), (_W, _H, _D), lights=lights)
    desks, computers, chairs, cabinets = [], [], [], []
    height = 0.75
    for dz, cz, back_low in (((1.6, 2.3), (1.0, 1.5), True), ((3.2, 3.9), (4.0, 4.5), False)):
        for x0 in (1.7, 3.1, 4.5):
            # a desk block, a computer on its far half, a chair clear of the desk
            desks += _box((x0, 0.0, dz[0]), (x0 + 1.2, height, dz[1]), omit=("-y",))
            pz = (dz[1] - 0.4, dz[1] - 0.05) if back_low else (dz[0] + 0.05, dz[0] + 0.4)
            computers += _box((x0 + 0.75, height, pz[0]), (x0 + 1.1, height + 0.4, pz[1]),
                              omit=("-y",))
            chairs += _chair((x0 + 0.375, x0 + 0.825), cz, back_low)
    # a cabinet against the west wall (x = 0), clear of the west doorway
    cabinets += _box((0.0, 0.0, 2.6), (0.5, 1.2, 4.4), omit=("-y", "-x"))
    return {"floor": np.array(shell["floor"]), "ceiling": np.array(shell["ceiling"]),
            "lights": np.array(shell["lights"]), "desks": np.array(desks),
            "computers": np.array(computers), "chairs": np.array(chairs),
            "cabinets": np.array(cabinets)}


def office(rooms: int = OFFICE_DEFAULT_ROOMS) -> Scene:
    """A deterministic office floor of ``rooms`` rooms joined by doorways (``office:N``).

    The rooms lie on a grid of ``ceil(sqrt(rooms))`` columns (x), filled row by
    row (z), so the last row may be short. Each room's air is 6 m (x) by 5 m (z)
    by 3 m high, in metres with y up; neighbouring rooms are 0.1 m apart (the
    partition's thickness: one face per room, and a 0.9 m by 2.1 m doorway
    through every partition between two rooms, lined by its threshold, lintel
    and jambs, so the rooms' air joins into one closed space). The outer walls
    have no openings. Each room has six 0.6 m square ceiling lights (radiance
    (9, 9, 8), W sr^-1 m^-2, filling holes in the ceiling), six desks (blocks)
    with a computer (a block) on each, six chairs (L-shaped solids: seat and
    backrest) and a cabinet against its west wall.
    All faces are quads facing the air; furniture leaves out the faces flush
    with the floor or the wall, so no faces overlap. No randomness: the same
    ``rooms`` gives the same scene, face for face.

    Input polygons (all quads): 142 for one room, 292 for two, then about 157
    a room (1,524 for 10, 15,640 for 100, 157,488 for 1,000). The thinnest
    faces are 0.1 m across (the doorway linings, the backrests' tops): the
    uniform mesher keeps patches near square, so a thinner sliver would cost
    dozens of patches.

    Parameters
    ----------
    rooms : int
        Number of rooms, 1 to :data:`OFFICE_MAX_ROOMS` (10,000); default 4.

    Returns
    -------
    Scene
        Surfaces ``walls``, ``doorways`` (none for one room), ``floor``,
        ``ceiling``, ``lights``, ``desks``, ``computers``, ``chairs``,
        ``cabinets``; the camera (320 by 240, 70 degrees) stands in the first
        room (the grid's low corner) and looks towards its east wall, where
        the doorway to the next room is when there is one.

    Raises
    ------
    SceneError
        ``rooms`` is not a whole number from 1 to 10,000.
    """
    if isinstance(rooms, bool) or not isinstance(rooms, (int, np.integer)) \
            or not 1 <= rooms <= OFFICE_MAX_ROOMS:
        raise SceneError(f"office: the number of rooms must be a whole number from 1 to "
                         f"{OFFICE_MAX_ROOMS}, got {rooms!r}")
    rooms = int(rooms)
    cols = math.ceil(math.sqrt(rooms))
    cells = [(k % cols, k // cols) for k in range(rooms)]
    present = set(cells)
    origin = np.array([[i * (_W + _T), 0.0, j * (_D + _T)] for i, j in cells])
    template = _office_room_template()
    parts = {name: (q[None] + origin[:, None, None, :]).reshape(-1, 4, 3)
             for name, q in template.items()}

    walls, doorways = [], []
    door_y = (0.0, _DOOR_H)
    for (i, j), (x0, _, z0) in zip(cells, origin):
        doors = {}
        if (i - 1, j) in present:
            doors["-x"] = [(_DOOR_A, door_y)]
        if (i + 1, j) in present:
            doors["+x"] = [(_DOOR_A, door_y)]
        if (i, j - 1) in present:
            doors["-z"] = [(_DOOR_A, door_y)]
        if (i, j + 1) in present:
            doors["+z"] = [(_DOOR_A, door_y)]
        shell = _room_shell((0.0, 0.0, 0.0), (_W, _H, _D), doors=doors)
        walls += [q + (x0, 0.0, z0) for q in shell["walls"]]
        # the doorway to the east and to the north neighbour, lined once (faces into the opening)
        a0, a1 = _DOOR_A
        if "+x" in doors:
            xs = (x0 + _W, x0 + _W + _T)
            zs = (z0 + a0, z0 + a1)
            doorways += [_rect(1, 0.0, zs, xs, +1), _rect(1, _DOOR_H, zs, xs, -1),
                         _rect(2, zs[0], xs, door_y, +1), _rect(2, zs[1], xs, door_y, -1)]
        if "+z" in doors:
            xs = (x0 + a0, x0 + a1)
            zs = (z0 + _D, z0 + _D + _T)
            doorways += [_rect(1, 0.0, zs, xs, +1), _rect(1, _DOOR_H, zs, xs, -1),
                         _rect(0, xs[0], door_y, zs, +1), _rect(0, xs[1], door_y, zs, -1)]
    surfaces = [
        _surface("walls", "wall", walls),
        _surface("floor", "carpet", parts["floor"]),
        _surface("ceiling", "ceiling", parts["ceiling"]),
        _surface("lights", "light", parts["lights"]),
        _surface("desks", "desk", parts["desks"]),
        _surface("computers", "computer", parts["computers"]),
        _surface("chairs", "chair", parts["chairs"]),
        _surface("cabinets", "cabinet", parts["cabinets"]),
    ]
    if doorways:
        surfaces.insert(1, _surface("doorways", "wall", doorways))
    camera = Camera(position=(0.4, 1.7, _D - 0.4), look_at=(_W, 1.0, 1.05), fov=70.0,
                    width=320, height=240)
    name = "office" if rooms == OFFICE_DEFAULT_ROOMS else f"office:{rooms}"
    return Scene(surfaces, dict(_OFFICE_MATERIALS), camera, name=name, exposure=0.0, units="m")
