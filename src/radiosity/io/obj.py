"""Wavefront OBJ + MTL reader.

Written by hand rather than through trimesh because trimesh rounds ``Kd`` to
8-bit colours and drops ``Ke``, and radiosity needs both at full precision.

What is read
------------
- ``v x y z [w | r g b]``: positions; the optional weight or vertex colour is
  ignored.
- ``f`` / ``fo`` with corners ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn``,
  1-based or negative (relative to the vertices read so far). Polygons are kept
  as polygons, in file order, so the front is the side from which the corners
  run counter-clockwise. Position and texture indices are range-checked;
  normal indices are syntax-checked and otherwise ignored, as is their data.
  A corner that repeats the one before it (``f 1 2 2 3``, or a last corner
  equal to the first) is dropped: zero-length edges would give zero-area
  patches; a polygon left with fewer than three corners is dropped with the
  other zero-area faces.
- ``o name`` and ``g name``: the last of the two seen names the surface that
  the following faces belong to (``g a b``, several groups, is the one name
  ``a b``). All faces under one name form one surface,
  even when the name comes back later in the file. A name whose faces use
  several materials is split into one surface per material, named
  ``name.material``. Faces before any ``o``/``g`` belong to a surface named
  after the file stem.
- ``usemtl`` and ``mtllib`` (several files on one line allowed, each resolved
  relative to the OBJ file's folder). A library outside that folder (``..``,
  an absolute path, a symlink pointing out, after percent-decoding) is refused
  unless ``allow_outside_files``; only regular files are opened.
- ``vt u [v [w]]``: texture coordinates (``v`` defaults to 0, ``w`` is
  ignored). A surface whose every corner names one (``v/vt``, ``v/vt/vn``)
  gets them per corner (``Surface.uv``); one where only some do gets none,
  with a warning.
- MTL ``newmtl``, ``Kd``, ``Ke``, ``Ks``, ``Ns``, ``illum`` and ``map_Kd``
  (a PNG or JPEG, sRGB, relative to the MTL file's folder and, like every
  file here, inside the OBJ file's folder; its options, ``-o`` and ``-s``
  included, are skipped). ``Kd`` multiplies the map (the MTL specification;
  1 when a map has no ``Kd``). A map that is missing or cannot be decoded
  warns and the material keeps its ``Kd``; one over 8192 x 8192 pixels is
  refused. ``map_Ke`` likewise: an emission map (sRGB), times ``Ke`` (1
  without one). Glass: ``Tf``, ``d``, ``Tr`` and ``Ni`` (:func:`_glass`).
  Other MTL statements are ignored.
  A material without ``Kd`` or a map gets Material's default reflectance.

Other OBJ statements (``vn``, ``s``, ``l``, ``p``, free-form geometry, ...)
are ignored; statements with unknown keywords are reported in one warning.

Faces without ``usemtl`` and materials named but not defined get a grey
material (reflectance 0.5) with a warning; so does everything when an
``mtllib`` file is missing.

Every problem the file itself causes raises :class:`~radiosity.errors.SceneError`
with one line naming the file and line number. :func:`parse_obj` reads OBJ
text without touching the disk (``mtllib`` needs ``base_dir``), for tests and
fuzzing.
"""

from __future__ import annotations

import os
import re
import stat
import warnings
from pathlib import Path

import numpy as np

from ..errors import SceneError
from ..scene import Material, Scene, Surface
from ..scene.texture import TextureTooLarge
from .confine import MAX_SCENE_FILE_BYTES, read_whole, resolve_reference
from .images import decode_texture

__all__ = ["load_obj", "parse_obj", "parse_mtl", "DEFAULT_MATERIAL"]

DEFAULT_MATERIAL = "default"
_DEFAULT_DIFFUSE = 0.5
_MAX_MTL_BYTES = 1 << 26      # 64 MiB: far above any real material library

# Python's float() and int() also accept '1_0', non-ASCII digits, 'infinity'
# and surrounding whitespace; OBJ numbers are plain ASCII, so match them first.
_FLOAT_RE = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_NONFINITE_RE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.ASCII | re.IGNORECASE)
# 18 digits keep int() clear of Python's limit on long digit strings; anything
# longer is out of range for any real file anyway.
_INT_RE = re.compile(r"[+-]?\d{1,18}", re.ASCII)
# C0 controls other than whitespace, and DEL: such bytes mean a binary file.
_BINARY_RE = re.compile(r"[\x00-\x08\x0e-\x1f\x7f]")

# OBJ statements that carry nothing a radiosity scene uses.
_IGNORED_OBJ = frozenset({
    "vp", "s", "l", "p", "mg", "cstype", "deg", "bmat", "step", "curv",
    "curv2", "surf", "parm", "trim", "hole", "scrv", "sp", "end", "con", "lod",
    "usemap", "maplib", "shadow_obj", "trace_obj", "ctech", "stech", "c_interp",
    "d_interp", "bevel", "call", "csh",
})


class _Context:
    """Where we are in a file, for one-line error messages."""

    def __init__(self, source: str):
        self.source = source
        self.line = 0

    def error(self, message: str) -> SceneError:
        return SceneError(f"{self.source}:{self.line}: {message}")


def _show(token: str, limit: int = 40) -> str:
    """A token quoted for an error message, kept on one line and short."""
    text = repr(token)
    return text if len(text) <= limit else text[:limit - 4] + "...'"


def _decode(data: bytes, source: str) -> str:
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise SceneError(f"{source}:{line}: not UTF-8 text (is this a binary file?)") from None


def _statements(text: str, ctx: _Context):
    """Yield (keyword, argument tokens, argument text) per statement.

    Handles comments and backslash line continuation; ``ctx.line`` is set to
    the statement's first line before each yield.
    """
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    i = 0
    while i < len(lines):
        start = i
        line = lines[i]
        i += 1
        while line.endswith("\\") and i < len(lines):
            line = line[:-1] + " " + lines[i]
            i += 1
        ctx.line = start + 1
        bad = _BINARY_RE.search(line)
        if bad:
            raise ctx.error(f"control character {bad.group()!r}: not OBJ/MTL text "
                            "(is this a binary file?)")
        tokens = line.split("#", 1)[0].split()
        if not tokens:
            continue
        keyword = tokens[0]
        rest = line.split("#", 1)[0].strip()[len(keyword):].strip()
        yield keyword, tokens[1:], rest


def _float(token: str, ctx: _Context, what: str) -> float:
    if _FLOAT_RE.fullmatch(token):
        value = float(token)
        if np.isfinite(value):
            return value
        raise ctx.error(f"{what} {_show(token)} overflows to infinity")
    if _NONFINITE_RE.fullmatch(token):
        raise ctx.error(f"{what} is NaN or infinite ({_show(token)})")
    raise ctx.error(f"cannot parse {what} {_show(token)} as a number")


def _floats(tokens: list[str], ctx: _Context, what: str) -> list[float]:
    return [_float(t, ctx, what) for t in tokens]


def _index(token: str, ctx: _Context, what: str) -> int:
    if not _INT_RE.fullmatch(token):
        if re.fullmatch(r"[+-]?\d+", token, re.ASCII):
            raise ctx.error(f"{what} index {_show(token)} is out of range")
        raise ctx.error(f"cannot parse {what} index {_show(token)} as an integer")
    value = int(token)
    if value == 0:
        raise ctx.error(f"{what} index 0 is invalid (OBJ indices start at 1)")
    return value


def _rgb(tokens: list[str], ctx: _Context, keyword: str) -> list[float]:
    if tokens and tokens[0] in ("spectral", "xyz"):
        raise ctx.error(f"'{keyword} {tokens[0]}' colours are not supported; give RGB values")
    if len(tokens) not in (1, 3):
        raise ctx.error(f"'{keyword}' needs one or three numbers, got {len(tokens)}")
    values = _floats(tokens, ctx, f"'{keyword}' value")
    return values * 3 if len(values) == 1 else values


#: MTL illumination models whose transparency is "glass" or "refraction" (the
#: MTL specification: 4 glass + ray-traced reflection, 6 refraction + ray
#: trace, 7 refraction + Fresnel + ray trace, 9 glass without ray trace).
GLASS_ILLUM = frozenset({4, 6, 7, 9})


def _glass(current: dict) -> None:
    """Turn a material's ``Tf``, ``d``, ``Tr`` and ``Ni`` into ``transmission`` and ``ior``.

    The MTL specification: ``Tf r g b`` is the transmission filter (the
    fraction of each colour that passes through), used by the transparent
    illumination models (:data:`GLASS_ILLUM`); ``d`` is the dissolve, 1 opaque
    (the default) to 0 fully transparent; ``Tr`` (not in the specification,
    written by many exporters) is ``1 - d``, read only without ``d``; ``Ni``
    is the optical density (index of refraction). So:

    - ``illum`` 4, 6, 7 or 9 with ``Tf``: transmission ``Tf``;
    - otherwise, with ``d < 1`` (or ``Tr > 0``): ``(1 - d)`` times ``Tf`` if
      given; a ``Tf`` without either is ignored (3ds Max writes ``Tf 1 1 1``
      on every opaque material);
    - ``Ni`` is the ``ior`` of a transmitting material only (exporters write
      ``Ni 0`` or ``Ni 1`` on opaque ones).
    """
    tf, ni = current.pop("_Tf", None), current.pop("_Ni", None)
    d, tr = current.pop("_d", None), current.pop("_Tr", None)
    dissolve = d if d is not None else (1.0 - tr if tr is not None else 1.0)
    trans = None
    if current.get("illum") in GLASS_ILLUM and tf is not None:
        trans = np.asarray(tf, dtype=np.float64)
    elif dissolve < 1.0:
        trans = (1.0 - dissolve) * np.asarray(tf if tf is not None else [1.0] * 3)
    if trans is not None and np.any(trans > 0):
        current["transmission"] = trans
        if ni is not None:
            current["ior"] = ni


# map_Kd options and how many arguments each takes (-o, -s, -t: one to three numbers)
_MAP_OPTIONS = {"-blendu": 1, "-blendv": 1, "-bm": 1, "-boost": 1, "-cc": 1, "-clamp": 1,
                "-imfchan": 1, "-mm": 2, "-texres": 1, "-o": 3, "-s": 3, "-t": 3}
_MAX_TEXTURE_BYTES = 1 << 28      # 256 MiB of compressed image


def _map_file(tokens: list[str], ctx: _Context, keyword: str = "map_Kd") -> str:
    """A ``map_Kd`` (or ``map_Ke``) statement's file name, its options skipped."""
    k = 0
    while k < len(tokens) - 1 and tokens[k] in _MAP_OPTIONS:
        opt = tokens[k]
        k += 1
        if _MAP_OPTIONS[opt] == 3:
            taken = 0
            while k < len(tokens) - 1 and taken < 3 and _FLOAT_RE.fullmatch(tokens[k]):
                k, taken = k + 1, taken + 1
        else:
            k += _MAP_OPTIONS[opt]
    name = " ".join(tokens[k:])
    if not name:
        raise ctx.error(f"'{keyword}' without a file name")
    return name


def _read_map(name: str, texture_dir, ctx: _Context, material: str) -> np.ndarray | None:
    """The linear texture a ``map_Kd`` names, or None (with a warning) when it is
    missing or cannot be decoded; a reference leaving the scene's folder is refused."""
    if texture_dir is None:
        warnings.warn(f"{ctx.source}:{ctx.line}: no folder to find texture '{name}' in; "
                      f"material '{material}' keeps its colour", stacklevel=5)
        return None
    scene_dir, mtl_dir, allow_outside = texture_dir
    ref = os.path.join(os.path.relpath(mtl_dir, scene_dir), name.replace("\\", "/"))
    what = f"texture {_show(name, 200)}"
    try:
        path = resolve_reference(scene_dir, ref, allow_outside=allow_outside, what=what)
        found = _stat_regular(path, what)
    except SceneError as exc:
        raise ctx.error(str(exc)) from None
    try:
        if not found:
            raise SceneError(f"{what} not found (looked in {mtl_dir})")
        data = read_whole(path, max_bytes=_MAX_TEXTURE_BYTES, what=what)
        return decode_texture(data, what)
    except TextureTooLarge as exc:
        raise ctx.error(str(exc)) from None
    except SceneError as exc:
        warnings.warn(f"{ctx.source}:{ctx.line}: {exc}; material '{material}' keeps its "
                      "colour", stacklevel=5)
        return None


def parse_mtl(text: str, source: str = "<mtl>", texture_dir=None) -> dict[str, Material]:
    """Parse MTL text into materials keyed by name.

    Parameters
    ----------
    text : str
        The MTL file's contents.
    source : str
        Name used in error messages.
    texture_dir : (Path, Path, bool), optional
        The scene's folder, the MTL file's folder and whether files outside
        the scene's folder may be read: where ``map_Kd`` files are looked for.
        None: textures are skipped with a warning (parsing text reads no file).

    Returns
    -------
    dict of str to Material
        In file order. A name defined twice keeps its first definition, with a
        warning.

    Raises
    ------
    SceneError
        On an unparsable statement or a material the scene model rejects
        (negative reflectance or emission, ...); a reflectance of 1 or more is
        capped, with a warning (:class:`~radiosity.scene.Material`).
    """
    ctx = _Context(source)
    materials: dict[str, Material] = {}
    current: dict | None = None
    defined_at = 0

    def finish():
        if current is None:
            return
        name = current.pop("name")
        _glass(current)
        if "texture" in current and "diffuse" not in current:
            current["diffuse"] = 1.0        # no Kd: the map alone
        if "emission_texture" in current and "emission" not in current:
            current["emission"] = 1.0       # no Ke: the map alone, as map_Kd
        if name in materials:
            warnings.warn(f"{source}:{defined_at}: material '{name}' is defined again; "
                          "keeping the first definition", stacklevel=4)
            return
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                materials[name] = Material(name, **current)
        except SceneError as exc:
            raise SceneError(f"{source}:{defined_at}: {exc}") from None
        for w in caught:            # a capped reflectance: said once, naming the file
            warnings.warn(f"{source}:{defined_at}: {w.message}", stacklevel=4)

    for keyword, tokens, rest in _statements(text, ctx):
        if keyword == "newmtl":
            finish()
            if not rest:
                raise ctx.error("'newmtl' without a material name")
            current, defined_at = {"name": rest}, ctx.line
        elif current is None:
            continue  # statements before the first newmtl describe nothing
        elif keyword == "Kd":
            current["diffuse"] = _rgb(tokens, ctx, "Kd")
        elif keyword == "Ke":
            current["emission"] = _rgb(tokens, ctx, "Ke")
        elif keyword == "Ks":
            current["specular"] = _rgb(tokens, ctx, "Ks")
        elif keyword == "Ns":
            if len(tokens) != 1:
                raise ctx.error(f"'Ns' needs one number, got {len(tokens)}")
            current["shininess"] = _float(tokens[0], ctx, "'Ns' value")
        elif keyword == "illum":
            if len(tokens) != 1:
                raise ctx.error(f"'illum' needs one integer, got {len(tokens)}")
            if not _INT_RE.fullmatch(tokens[0]):
                raise ctx.error(f"cannot parse 'illum' value {_show(tokens[0])} as an integer")
            current["illum"] = int(tokens[0])
        elif keyword in ("Tf", "Ni", "d", "Tr"):
            if keyword == "Tf":
                current["_Tf"] = _rgb(tokens, ctx, "Tf")
                continue
            if keyword == "d" and tokens[:1] == ["-halo"]:
                tokens = tokens[1:]         # the halo's orientation is not modelled
            if len(tokens) != 1:
                raise ctx.error(f"'{keyword}' needs one number, got {len(tokens)}")
            value = _float(tokens[0], ctx, f"'{keyword}' value")
            if keyword in ("d", "Tr") and not 0.0 <= value <= 1.0:
                raise ctx.error(f"'{keyword}' must lie in [0, 1], got {_show(tokens[0])}")
            current["_" + keyword] = value
        elif keyword == "map_Kd":
            texture = _read_map(_map_file(tokens, ctx), texture_dir, ctx, current["name"])
            if texture is not None:
                current["texture"] = texture
        elif keyword == "map_Ke":
            # sRGB like map_Kd (decode_texture): emission maps are colour images
            texture = _read_map(_map_file(tokens, ctx, keyword), texture_dir, ctx,
                                current["name"])
            if texture is not None:
                current["emission_texture"] = texture
    finish()
    return materials


def _stat_regular(path: Path, what: str) -> bool:
    """Whether ``path`` exists; raise a SceneError unless it is a regular file."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return False
    except OSError as exc:
        raise SceneError(f"{what}: cannot read: {exc.strerror or exc}") from None
    if not stat.S_ISREG(mode):
        raise SceneError(f"{what}: cannot read: not a regular file")
    return True


def _read_mtllib(rest: str, base_dir: Path, ctx: _Context,
                 allow_outside: bool = False) -> dict[str, Material]:
    """Materials from one ``mtllib`` line; missing files only warn."""
    whole = base_dir / rest
    # A single file name may contain spaces; several names are space-separated.
    names = [rest] if whole.is_file() else rest.split()
    materials: dict[str, Material] = {}
    for name in names:
        try:
            path = resolve_reference(base_dir, name, allow_outside=allow_outside,
                                     what=f"material library {_show(name, 200)}")
            found = _stat_regular(path, f"material library {_show(name, 200)}")
        except SceneError as exc:
            raise ctx.error(str(exc)) from None
        if not found:
            warnings.warn(f"{ctx.source}:{ctx.line}: material library '{name}' not found "
                          f"(looked in {base_dir}); its materials become grey", stacklevel=4)
            continue
        try:
            data = read_whole(path, max_bytes=_MAX_MTL_BYTES, what=f"material library '{name}'")
        except SceneError as exc:
            raise ctx.error(str(exc)) from None
        for mat_name, mat in parse_mtl(_decode(data, str(path)), str(path),
                                       (base_dir, path.parent, allow_outside)).items():
            materials.setdefault(mat_name, mat)
    return materials


def _unique(name: str, taken: set[str]) -> str:
    """``name``, or ``name_2``, ``name_3``, ... if already taken; marks it taken."""
    candidate, k = name, 1
    while candidate in taken:
        k += 1
        candidate = f"{name}_{k}"
    taken.add(candidate)
    return candidate


# The bulk reader (_parse_bulk) takes files whose every line is a statement it
# knows, and whose v and f lines are plain: spaces or tabs between tokens, no
# comments after data, positive indices without leading zeros, numbers numpy
# reads to the end. Anything else (line continuation, negative indices, a
# malformed number) goes to the statement-by-statement reader, which gives the
# same scene and the one-line messages with their line numbers.
_BULK_SKIP = ("s ", "s\t", "#")
_BULK_CONTROL = frozenset({"o", "g", "usemtl", "mtllib"})
_V_CHARS = np.zeros(256, bool)
_V_CHARS[np.frombuffer(b"0123456789.eE+- \tv\n", np.uint8)] = True
_VT_CHARS = _V_CHARS.copy()
_VT_CHARS[ord("t")] = True
_VN_CHARS = _V_CHARS.copy()
_VN_CHARS[ord("n")] = True
_F_CHARS = np.zeros(256, bool)
_F_CHARS[np.frombuffer(b"0123456789/ \tf\n", np.uint8)] = True


def _bulk_bytes(lines: list[str], allowed: np.ndarray):
    """The lines as one ASCII byte array, where each token starts and each line's
    token count; None when a byte is not allowed."""
    block = ("\n".join(lines) + "\n").encode("ascii", "replace")
    b = np.frombuffer(block, np.uint8)
    if not allowed[b].all():
        return None
    gap = (b == 32) | (b == 10) | (b == 9)
    start = ~gap
    start[1:] &= gap[:-1]
    starts = np.flatnonzero(start)
    ends = np.searchsorted(starts, np.flatnonzero(b == 10))
    return block, b, starts, np.diff(ends, prepend=0)


def _bulk_numbers(text: bytes, dtype) -> np.ndarray | None:
    """Every number of ``text`` by numpy's reader; None unless it reads to the end."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            return np.fromstring(text, dtype=dtype, sep=" ")
        except (ValueError, DeprecationWarning):
            return None


def _bulk_rows(lines: list[str], allowed: np.ndarray, keyword: bytes, widths):
    """The numbers of plain ``keyword`` lines, (N, width), all lines with the same
    count, one of ``widths``; None otherwise (or where one is not finite)."""
    got = _bulk_bytes(lines, allowed)
    if got is None:
        return None
    block, _, _, counts = got
    width = int(counts[0]) - 1
    if width not in widths or np.any(counts != width + 1):
        return None
    values = _bulk_numbers(block.replace(keyword, b" " * len(keyword)), np.float64)
    if values is None or len(values) != width * len(lines) or not np.all(np.isfinite(values)):
        return None
    return values.reshape(-1, width)


def _bulk_vertices(lines: list[str]) -> np.ndarray | None:
    """(V, 3) positions of plain ``v`` lines, all with three values, or all with four
    (a weight) or six (a colour), ignored; None otherwise."""
    if not lines:
        return np.zeros((0, 3))
    rows = _bulk_rows(lines, _V_CHARS, b"v", (3, 4, 6))
    return None if rows is None else np.ascontiguousarray(rows[:, :3])


def _bulk_texcoords(lines: list[str]) -> np.ndarray | None:
    """(T, 2) texture coordinates of plain ``vt`` lines, all with one, two or three
    values (``v`` 0 where missing, ``w`` ignored); None otherwise."""
    if not lines:
        return np.zeros((0, 2))
    rows = _bulk_rows(lines, _VT_CHARS, b"vt", (1, 2, 3))
    if rows is None:
        return None
    out = np.zeros((len(lines), 2))
    out[:, :min(rows.shape[1], 2)] = rows[:, :2]
    return out


def _bulk_normals(lines: list[str]) -> np.ndarray | None:
    """(N, 3) vectors of plain ``vn`` lines, three values each; None otherwise."""
    if not lines:
        return np.zeros((0, 3))
    return _bulk_rows(lines, _VN_CHARS, b"vn", (3,))


def _bulk_corners(lines: list[str]):
    """Position indices (0-based), corner counts, texture coordinate and normal
    indices (0-based, or None when no corner has one) of plain ``f`` lines; None
    when one is not plain or only some corners name texture coordinates or normals."""
    got = _bulk_bytes(lines, _F_CHARS)
    if got is None:
        return None
    block, b, starts, counts = got
    counts = counts - 1
    slash = np.flatnonzero(b == 47)
    first = b[starts]
    # every token but the keyword starts with a digit 1-9 (no empty position, no
    # leading zero, no 0), the keyword is the line's first token only
    is_f = first == 102
    if is_f.sum() != len(lines) or np.any(counts < 3) or np.any((first < 49)[~is_f]):
        return None
    tcs = ns = None
    if len(slash):
        # at most v/vt/vn, each index part non-zero without leading zeros
        per_token = np.bincount(np.searchsorted(starts, slash, side="right"))
        if per_token.max() > 2:
            return None
        # a normal index (a second slash) on every corner, or on none
        with_n = int((per_token == 2).sum())
        if with_n:
            if with_n != counts.sum():
                return None
            ns = _bulk_numbers(re.sub(rb"\d+/\d*/(\d*)", rb"\1", block).replace(b"f", b" "),
                               np.int64)
            if ns is None or len(ns) != counts.sum() or np.any(ns > 1 << 62):
                return None
            ns = ns - 1
        after = b[slash + 1]
        if np.any(after == 48):
            return None
        # a texture index after every corner's first slash, or after none
        token = np.searchsorted(starts, slash, side="right")
        lead = slash[np.r_[True, np.diff(token) > 0]]       # each token's first slash
        with_tc = int((b[lead + 1] != 47).sum())
        if with_tc:
            if with_tc != counts.sum() or len(lead) != counts.sum():
                return None
            pairs = _bulk_numbers(re.sub(rb"(\d+)/(\d+)(?:/\d*)?", rb"\1 \2",
                                         block).replace(b"f", b" "), np.int64)
            if pairs is None or len(pairs) != 2 * counts.sum():
                return None
            tcs = pairs[1::2] - 1
        block = re.sub(rb"/[0-9/]*", b"", block)
    corners = _bulk_numbers(block.replace(b"f", b" "), np.int64)
    if corners is None or len(corners) != counts.sum() or np.any(corners > 1 << 62):
        return None
    if tcs is not None and np.any(tcs > 1 << 62):
        return None
    return corners - 1, counts, tcs, ns


def _bulk_drop_repeats(corners: np.ndarray, counts: np.ndarray):
    """:func:`_drop_repeats` on every face at once: the kept corners, their counts
    per face, and their positions in ``corners``."""
    off = np.r_[0, np.cumsum(counts)]
    prev = np.arange(-1, len(corners) - 1)
    prev[off[:-1]] = off[1:] - 1
    keep = corners != corners[prev]
    if keep.all():
        return corners, counts, np.arange(len(corners))
    kept = np.add.reduceat(keep.astype(np.int64), off[:-1])
    keep[off[:-1][kept == 0]] = True            # all one corner: that corner
    kept = np.maximum(kept, 1)
    where = np.flatnonzero(keep)
    short = corners[where]
    if np.all(kept >= 3):
        return short, kept, where
    # pad a face left with one or two corners back to three with its last
    out_counts = np.maximum(kept, 3)
    koff = np.r_[0, np.cumsum(kept)]
    start = np.repeat(np.r_[0, np.cumsum(out_counts)][:-1], out_counts)
    pos = np.arange(out_counts.sum()) - start
    src = np.repeat(koff[:-1], out_counts) + np.minimum(pos, np.repeat(kept - 1, out_counts))
    return short[src], out_counts, where[src]


def _parse_bulk(text: str, base: Path | None, name: str, ctx: _Context,
                allow_outside_files: bool):
    """The OBJ's vertices and faces by group and material, read in bulk (numpy
    parses the numbers), or None where the file needs the general reader."""
    if "\\" in text or _BINARY_RE.search(text):
        return None
    vlines: list[str] = []
    tlines: list[str] = []
    nlines: list[str] = []
    blocks: dict[str, dict[str | None, list[str]]] = {}
    materials: dict[str, Material] = {}
    group, material, cur = name, None, None
    for number, line in enumerate(text.split("\n"), 1):
        head = line[:2]
        if head == "v " or head == "v\t":
            vlines.append(line)
        elif head == "vt" and line[2:3] in (" ", "\t"):
            tlines.append(line)
        elif head == "vn" and line[2:3] in (" ", "\t"):
            nlines.append(line)
        elif head == "f " or head == "f\t":
            if cur is None:
                cur = blocks.setdefault(group, {}).setdefault(material, [])
            cur.append(line)
        elif not line or line.isspace() or line.startswith(_BULK_SKIP):
            continue
        else:
            tokens = line.split("#", 1)[0].split()
            keyword = tokens[0] if tokens else ""
            if keyword in _IGNORED_OBJ or not tokens:
                continue
            if keyword not in _BULK_CONTROL or not line.startswith(keyword):
                return None
            ctx.line = number
            rest = line.split("#", 1)[0].strip()[len(keyword):].strip()
            if keyword in ("o", "g"):
                group, cur = rest or name, None
            elif keyword == "usemtl":
                material, cur = rest or None, None
            else:
                if not rest:
                    raise ctx.error("'mtllib' without a file name")
                if base is None:
                    warnings.warn(f"{ctx.source}:{ctx.line}: no folder to resolve 'mtllib "
                                  f"{rest}' against; its materials become grey", stacklevel=3)
                    continue
                for mat_name, mat in _read_mtllib(rest, base, ctx,
                                                  allow_outside_files).items():
                    materials.setdefault(mat_name, mat)
    vertices = _bulk_vertices(vlines)
    texcoords = _bulk_texcoords(tlines)
    normals = _bulk_normals(nlines)
    if vertices is None or texcoords is None or normals is None:
        return None
    groups = {}
    for group_name, by_material in blocks.items():
        for mat, lines in by_material.items():
            parsed = _bulk_corners(lines)
            if parsed is None:
                return None
            corners, counts, where = _bulk_drop_repeats(*parsed[:2])
            if len(corners) and corners.max() >= len(vertices):
                return None
            tcs = () if parsed[2] is None else parsed[2][where]
            if len(tcs) and tcs.max() >= len(texcoords):
                return None
            ns = () if parsed[3] is None else parsed[3][where]
            if len(ns) and ns.max() >= len(normals):
                return None
            groups.setdefault(group_name, {})[mat] = (corners, counts, tcs, ns)
    return vertices, groups, materials, {}, texcoords, normals


def parse_obj(text: str, base_dir: str | Path | None = None, name: str = "scene",
              source: str | None = None, *, allow_outside_files: bool = False) -> Scene:
    """Parse OBJ text into a Scene.

    Parameters
    ----------
    text : str
        The OBJ file's contents.
    base_dir : str or Path, optional
        Folder that ``mtllib`` names are relative to. Without it ``mtllib`` is
        skipped with a warning (so parsing text never touches the disk).
    name : str
        Scene name, and the name of the surface holding faces that come before
        any ``o``/``g``.
    source : str, optional
        Name used in error messages; defaults to ``name``.
    allow_outside_files : bool
        Read ``mtllib`` files outside ``base_dir`` too (trusted files only).

    Returns
    -------
    Scene
        Without a camera: OBJ has none.

    Raises
    ------
    SceneError
        With one line naming ``source`` and the line number.
    """
    ctx = _Context(source or name)
    base = Path(base_dir) if base_dir is not None else None
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        bulk = _parse_bulk(text, base, name, ctx, allow_outside_files)
    if bulk is None:
        # the general reader reads the libraries again and says what it says itself
        vertices, groups, materials, unknown, texcoords, normals = _parse_statements(
            text, base, name, ctx, allow_outside_files)
    else:
        for w in caught:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        vertices, groups, materials, unknown, texcoords, normals = bulk
    if unknown:
        listed = ", ".join(f"{_show(k)} (line {n})" for k, n in list(unknown.items())[:5])
        more = f" and {len(unknown) - 5} more" if len(unknown) > 5 else ""
        warnings.warn(f"{ctx.source}: ignored unknown statements {listed}{more}", stacklevel=2)
    if not groups:
        raise SceneError(f"{ctx.source}: empty scene: the file has no faces")
    return _scene(vertices, groups, materials, name, ctx, texcoords, normals)


def _parse_statements(text, base, name, ctx, allow_outside_files):
    """The general reader: statement by statement, every check with its line."""
    coords: list[list[float]] = []
    texcoords: list[list[float]] = []
    normals: list[list[float]] = []
    materials: dict[str, Material] = {}
    unknown: dict[str, int] = {}
    # group name -> material name (None: no usemtl) -> (corner indices, corner counts,
    # texture coordinate indices, -1 where a corner has none)
    groups: dict[str, dict[str | None, tuple[list[int], list[int], list[int]]]] = {}
    # Positive indices may point at vertices defined further down (other readers
    # accept that), so the largest one is checked once the whole file is read.
    max_index, max_index_line = -1, 0
    max_tc, max_tc_line = -1, 0
    max_n, max_n_line = -1, 0
    group, material = name, None

    for keyword, tokens, rest in _statements(text, ctx):
        if keyword == "v":
            if len(tokens) < 3:
                raise ctx.error(f"vertex needs three coordinates, got {len(tokens)}")
            coords.append(_floats(tokens[:3], ctx, "vertex coordinate"))
        elif keyword == "vt":
            if not tokens:
                raise ctx.error("texture coordinate needs at least one value")
            uv = _floats(tokens[:2], ctx, "texture coordinate")
            texcoords.append(uv if len(uv) == 2 else uv + [0.0])
        elif keyword == "vn":
            if len(tokens) != 3:
                raise ctx.error(f"normal needs three values, got {len(tokens)}")
            normals.append(_floats(tokens, ctx, "normal"))
        elif keyword in ("f", "fo"):
            corners, tcs, ns = _face(tokens, len(coords), len(texcoords), len(normals), ctx)
            keep = _drop_repeats(corners)
            corners, tcs = [corners[k] for k in keep], [tcs[k] for k in keep]
            ns = [ns[k] for k in keep]
            if max(corners) > max_index:
                max_index, max_index_line = max(corners), ctx.line
            if max(tcs) > max_tc:
                max_tc, max_tc_line = max(tcs), ctx.line
            if max(ns) > max_n:
                max_n, max_n_line = max(ns), ctx.line
            flat, counts, uvflat, nflat = groups.setdefault(group, {}).setdefault(
                material, ([], [], [], []))
            flat.extend(corners)
            counts.append(len(corners))
            uvflat.extend(tcs)
            nflat.extend(ns)
        elif keyword in ("o", "g"):
            group = rest or name
        elif keyword == "usemtl":
            material = rest or None
        elif keyword == "mtllib":
            if not rest:
                raise ctx.error("'mtllib' without a file name")
            if base is None:
                warnings.warn(f"{ctx.source}:{ctx.line}: no folder to resolve 'mtllib {rest}' "
                              "against; its materials become grey", stacklevel=2)
                continue
            for mat_name, mat in _read_mtllib(rest, base, ctx, allow_outside_files).items():
                materials.setdefault(mat_name, mat)
        elif keyword not in _IGNORED_OBJ:
            unknown.setdefault(keyword, ctx.line)

    if max_index >= len(coords):
        ctx.line = max_index_line
        raise ctx.error(f"vertex index {max_index + 1} is out of range "
                        f"(the file has {len(coords)} vertices)")
    if max_tc >= len(texcoords):
        ctx.line = max_tc_line
        raise ctx.error(f"texture coordinate index {max_tc + 1} is out of range "
                        f"(the file has {len(texcoords)} texture coordinates)")
    if max_n >= len(normals):
        ctx.line = max_n_line
        raise ctx.error(f"normal index {max_n + 1} is out of range "
                        f"(the file has {len(normals)} normals)")
    return (np.asarray(coords, dtype=np.float64).reshape(-1, 3), groups, materials, unknown,
            np.asarray(texcoords, dtype=np.float64).reshape(-1, 2),
            np.asarray(normals, dtype=np.float64).reshape(-1, 3))


def _surface_uv(texcoords: np.ndarray, uvflat, surf_name: str, ctx) -> np.ndarray | None:
    """Per-corner texture coordinates of one surface: all its corners have one, or
    it gets none (with a warning when only some have)."""
    idx = np.asarray(uvflat, dtype=np.int64)
    if len(idx) == 0 or np.all(idx < 0):
        return None
    if np.any(idx < 0):
        warnings.warn(f"{ctx.source}: surface '{surf_name}': {int((idx < 0).sum())} of its "
                      f"{len(idx)} face corners have no texture coordinates; it shows its "
                      "material's colour, without texture", stacklevel=4)
        return None
    return texcoords[idx]


def _surface_normals(normals: np.ndarray, nflat, surf_name: str, ctx) -> np.ndarray | None:
    """Per-corner shading normals of one surface: all its corners name one (none of
    zero length), or it gets none and is smoothed (with a warning when only some do)."""
    idx = np.asarray(nflat, dtype=np.int64)
    if len(idx) == 0 or np.all(idx < 0):
        return None
    if np.any(idx < 0) or not np.all(np.linalg.norm(normals[np.maximum(idx, 0)], axis=1) > 0):
        warnings.warn(f"{ctx.source}: surface '{surf_name}': some face corners have no normal "
                      "(or a zero one); its reflections use smoothed normals", stacklevel=4)
        return None
    return normals[idx]


def _untwisted(vertices, flat, counts) -> tuple[np.ndarray | None, int]:
    """The corner order with every self-crossing quad's last two corners swapped, and
    how many there were.

    Some exporters write a quad in triangle-strip order (corners 1, 2, 3, 4 of the
    quad 1, 2, 4, 3): its edges 2-3 and 4-1 cross, its area vector nearly cancels and
    it would be dropped or lit as a sliver. A quad is taken as crossed when the
    triangles on either side of each diagonal turn opposite ways; a simple quad,
    convex or not, always has one diagonal whose two triangles agree.
    """
    counts = np.asarray(counts, dtype=np.int64)
    quads = np.flatnonzero(counts == 4)
    if not len(quads):
        return None, 0
    start = np.r_[0, np.cumsum(counts)][quads]
    p = vertices[np.asarray(flat, dtype=np.int64)[start[:, None] + np.arange(4)]]
    def turn(a, b, c):
        return np.cross(p[:, b] - p[:, a], p[:, c] - p[:, a])

    def opposite(u, v):
        return (u * v).sum(axis=1) < 0

    crossed = opposite(turn(0, 1, 2), turn(0, 2, 3)) & opposite(turn(1, 2, 3), turn(1, 3, 0))
    if not crossed.any():
        return None, 0
    order = np.arange(int(counts.sum()))
    s = start[crossed]
    order[s + 2], order[s + 3] = s + 3, s + 2
    return order, int(crossed.sum())


def _scene(vertices, groups, materials, name, ctx, texcoords, normals) -> Scene:
    """One surface per group and material, each keeping only the vertices it uses."""
    used = _resolve_materials(groups, materials, ctx.source)
    taken = set(groups)
    surfaces = []
    for group_name, by_material in groups.items():
        split = len(by_material) > 1
        if split:
            taken.discard(group_name)
        for mat, (flat, counts, uvflat, nflat) in by_material.items():
            mat_name = used[mat].name
            surf_name = _unique(f"{group_name}.{mat_name}", taken) if split else group_name
            order, twisted = _untwisted(vertices, flat, counts)
            if twisted:
                flat = np.asarray(flat, dtype=np.int64)[order]
                uvflat = np.asarray(uvflat, dtype=np.int64)[order] if len(uvflat) else uvflat
                nflat = np.asarray(nflat, dtype=np.int64)[order] if len(nflat) else nflat
                warnings.warn(f"{ctx.source}: surface '{surf_name}': "
                              + (f"{twisted} quads list their" if twisted > 1 else
                                 "a quad lists its")
                              + " corners in strip order (their edges cross): read as corners "
                              "1, 2, 4, 3", stacklevel=3)
            # each surface keeps only the vertices its faces use
            keep, local = np.unique(np.asarray(flat, dtype=np.int64), return_inverse=True)
            offsets = np.concatenate([[0], np.cumsum(counts)])
            try:
                surfaces.append(Surface(surf_name, mat_name, vertices[keep], local, offsets,
                                        uv=_surface_uv(texcoords, uvflat, surf_name, ctx),
                                        normals=_surface_normals(normals, nflat, surf_name,
                                                                 ctx)))
            except SceneError as exc:
                raise SceneError(f"{ctx.source}: {exc}") from None
    try:
        return Scene(surfaces, {m.name: m for m in used.values()}, camera=None, name=name)
    except SceneError as exc:
        raise SceneError(f"{ctx.source}: {exc}") from None


def _attribute(parts: list[str], k: int, n_so_far: int, what: str, plural: str,
               ctx: _Context) -> int:
    """Zero-based index of a face corner's k-th part (texture coordinate or normal), a
    negative one counted back from the ``n_so_far`` read so far; -1 where it has none."""
    if len(parts) <= k or not parts[k]:
        return -1
    idx = _index(parts[k], ctx, what)
    if idx > 0:
        return idx - 1
    if -idx > n_so_far:
        label = "texture coordinate" if what == "texture" else what
        raise ctx.error(f"{label} index {idx} is out of range (only {n_so_far} {plural} so far)")
    return n_so_far + idx


def _face(tokens: list[str], n_vertices: int, n_texcoords: int, n_normals: int,
          ctx: _Context) -> tuple[list[int], list[int], list[int]]:
    """Zero-based position indices of one ``f`` statement's corners, and texture
    coordinate and normal indices (-1 for a corner without one)."""
    if len(tokens) < 3:
        raise ctx.error(f"face needs at least three vertices, got {len(tokens)}")
    corners, tcs, ns = [], [], []
    for token in tokens:
        parts = token.split("/")
        if len(parts) > 3 or not parts[0]:
            raise ctx.error(f"cannot parse face vertex {_show(token)} "
                            "(expected v, v/vt, v//vn or v/vt/vn)")
        ns.append(_attribute(parts, 2, n_normals, "normal", "normals", ctx))
        tcs.append(_attribute(parts, 1, n_texcoords, "texture", "texture coordinates", ctx))
        idx = _index(parts[0], ctx, "vertex")
        if idx < 0:
            if -idx > n_vertices:
                raise ctx.error(f"vertex index {idx} is out of range "
                                f"(only {n_vertices} vertices so far)")
            corners.append(n_vertices + idx)
        else:
            corners.append(idx - 1)
    return corners, tcs, ns


def _drop_repeats(corners: list[int]) -> list[int]:
    """Which corners to keep (their positions in ``corners``) so that there is no
    zero-length edge: consecutive repeats (and a last corner equal to the first)
    are dropped, so every command sees the same polygon.

    A polygon left with fewer than three corners is padded back to three with
    its last corner: it has zero area, so Scene drops it with the one warning
    that counts zero-area faces.
    """
    kept = [k for k, c in enumerate(corners) if c != corners[k - 1]] or [0]
    while len(kept) < 3:
        kept.append(kept[-1])
    return kept


def _resolve_materials(groups, materials: dict[str, Material],
                       source: str) -> dict[str | None, Material]:
    """The material for each ``usemtl`` name in use (None: faces without one).

    Undefined names and faces without ``usemtl`` get grey materials, with one
    warning each.
    """
    # a dict, not a set: materials stay in the order the file first uses them
    wanted = {mat: None for by_material in groups.values() for mat in by_material}
    used: dict[str | None, Material] = {}
    for mat in (m for m in wanted if m is not None):
        if mat in materials:
            used[mat] = materials[mat]
        else:
            warnings.warn(f"{source}: material '{mat}' is not defined; it becomes grey "
                          f"(reflectance {_DEFAULT_DIFFUSE})", stacklevel=3)
            used[mat] = Material(mat, diffuse=_DEFAULT_DIFFUSE)
    if None in wanted:
        default = _unique(DEFAULT_MATERIAL, set(used))
        warnings.warn(f"{source}: faces without 'usemtl' get the grey material '{default}' "
                      f"(reflectance {_DEFAULT_DIFFUSE})", stacklevel=3)
        used[None] = Material(default, diffuse=_DEFAULT_DIFFUSE)
    return used


def load_obj(path: str | Path, *, allow_outside_files: bool = False) -> Scene:
    """Load a Wavefront OBJ file (and its MTL libraries) as a Scene.

    Parameters
    ----------
    path : str or Path
    allow_outside_files : bool
        Read ``mtllib`` files outside the OBJ file's folder too; by default
        they are refused (a scene file reads only files in its own folder).

    Returns
    -------
    Scene
        Named after the file stem, without a camera.

    Raises
    ------
    SceneError
        If the file cannot be read or is not a valid OBJ scene; the message is
        one line naming the file and, where there is one, the line number.
    """
    path = Path(path)
    try:
        data = read_whole(path, max_bytes=MAX_SCENE_FILE_BYTES, what="cannot read")
    except SceneError as exc:
        raise SceneError(f"{path}: {exc}") from None
    return parse_obj(_decode(data, str(path)), base_dir=path.parent, name=path.stem,
                     source=str(path), allow_outside_files=allow_outside_files)
