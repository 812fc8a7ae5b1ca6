"""One bake, in three steps: export the scene (in Blender, quick), solve (the
``radiosity`` command, in its own process, polled), apply (in Blender).

:class:`Bake` holds the state between a modal operator's timer ticks; headless code
(tests, scripts) calls :func:`bake_now`, which runs the same steps and waits.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time

import bpy

from . import apply, glb, solver, translate


def work_folder(scene) -> str:
    props = scene.radiosity
    folder = bpy.path.abspath(props.work_folder) if props.work_folder else ""
    if not folder:
        base = bpy.path.abspath("//") if bpy.data.filepath else tempfile.gettempdir()
        folder = os.path.join(base, "radiosity_bake")
    os.makedirs(folder, exist_ok=True)
    return folder


def _digest(path, argv) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        h.update(f.read())
    h.update(json.dumps(argv[2:]).encode())       # the options, not the executable
    return h.hexdigest()


class Bake:
    """A bake in progress. :meth:`step` advances it without blocking (but for the
    export and the apply, which are Blender's own work)."""

    def __init__(self, context, executable: str):
        self.context = context
        self.exe = os.path.abspath(executable) if os.sep in executable else executable
        self.scene = context.scene
        self.props = self.scene.radiosity
        self.folder = work_folder(self.scene)
        self.state = "export"
        self.job = None
        self.error = None
        self.timings = {}
        self.t0 = time.monotonic()
        self.reused = False
        self.message = "exporting the scene"

    @property
    def fraction(self) -> float:
        if self.state == "export":
            return 0.0
        if self.state == "solve":
            return 0.05 + 0.8 * (self.job.progress.fraction if self.job else 0.0)
        if self.state == "groups":
            return 0.85
        if self.state == "apply":
            return 0.9
        return 1.0

    @property
    def seconds_left(self):
        return self.job.progress.seconds_left if self.job and self.state == "solve" else None

    def step(self) -> bool:
        """Advance; True when done (``state`` is 'done', 'failed' or 'cancelled')."""
        try:
            if self.state == "export":
                self._export()
            elif self.state in ("solve", "groups"):
                if self.job is None or self.job.poll():
                    self._solved()
                else:
                    self.message = f"solving: {self.job.progress.stage}"
            elif self.state == "apply":
                self._apply()
        except Exception as exc:                       # one line for the user, never a hang
            self.error = f"{type(exc).__name__}: {exc}"
            self.state = "failed"
            if self.job:
                self.job.cancel()
        return self.state in ("done", "failed", "cancelled")

    def cancel(self):
        if self.job:
            self.job.cancel()
        self.state = "cancelled"
        self.message = "cancelled"

    def _export(self):
        t = time.monotonic()
        self.scene_path = os.path.join(self.folder, "scene.glb")
        self.out_path = os.path.join(self.folder, "lit.glb")
        self.record = translate.export_scene(self.context, self.folder, self.scene_path)
        with open(os.path.join(self.folder, "record.json"), "w") as f:
            json.dump(self.record, f)
        sky = self.record["sky"]
        method = "hemicube" if sky is not None and self.record["n_triangles"] > 10000 else None
        extra = [a for a in self.props.extra_options.split() if a]
        self.groups_path = os.path.join(self.folder, "groups.glb")
        self.basis_path = os.path.join(self.folder, "basis.npz") if self.props.light_groups \
            else None
        self.argv = solver.render_command(
            self.exe, self.scene_path, self.out_path, os.path.join(self.folder, "preview.png"),
            quality=self.props.quality, sky=sky, method=method, extra=extra,
            save_result=self.basis_path,
            json_progress=solver.supports_json_progress(self.exe))
        self.timings["export"] = time.monotonic() - t
        digest = _digest(self.scene_path, self.argv)
        stamp = os.path.join(self.folder, "lit.digest")
        if (self.props.reuse_solution and os.path.isfile(self.out_path)
                and os.path.isfile(stamp) and open(stamp).read() == digest
                and (self.basis_path is None or os.path.isfile(self.groups_path))):
            self.reused = True               # nothing the solve sees has changed
            self.state = "apply"
            self.message = "the scene is unchanged: re-applying the last solution"
            return
        if os.path.exists(stamp):
            os.remove(stamp)
        self.digest, self.stamp = digest, stamp
        self._t_solve = time.monotonic()
        self.job = solver.Job(self.argv, cwd=self.folder)
        self.state = "solve"
        self.message = "solving"

    def _solved(self):
        self.timings[self.state] = time.monotonic() - self._t_solve
        if self.job.cancelled:
            self.state = "cancelled"
            return
        if self.job.returncode != 0:
            self.error = f"radiosity: {self.job.error_text()}"
            self.state = "failed"
            return
        if self.basis_path is not None and self.state == "solve":
            # each light group's radiance from the saved basis: no second solve
            self._t_solve = time.monotonic()
            self.job = solver.Job(solver.relight_command(
                self.exe, self.basis_path, self.groups_path,
                os.path.join(self.folder, "groups.png")), cwd=self.folder)
            self.state = "groups"
            self.message = "light groups"
            return
        with open(self.stamp, "w") as f:
            f.write(self.digest)
        self.state = "apply"
        self.message = "writing the light onto the objects"

    def _apply(self):
        t = time.monotonic()
        nodes, _extras = glb.read_glb(self.out_path)
        surfaces = apply.apply_attributes(nodes, self.record)
        self.baked_objects = sorted(surfaces)
        names = []
        if self.basis_path is not None:
            g_nodes, g_extras = glb.read_glb(self.groups_path)
            names = apply.apply_groups(g_nodes, g_extras, self.record)
        apply.light_group_tree(names)
        groups = self.props.groups
        strengths = {g.name: g.strength for g in groups}
        groups.clear()
        for name in names:
            g = groups.add()
            g.name = name
            g.strength = strengths.get(name, 1.0)
        self.group_names = names
        images = {}
        if self.props.lightmaps:
            for name, surf in surfaces.items():
                obj = bpy.data.objects[name]
                if name not in bpy.context.view_layer.objects:
                    continue       # shown through an instance only: Cycles cannot bake it
                # a lightmap is the object's own: a material other objects share is
                # copied, so each shows its own (colour attributes need no copy)
                for slot in obj.material_slots:
                    if slot.material is not None and slot.material.users > 1:
                        slot.material = slot.material.copy()
                size = obj.radiosity.lightmap_size if obj.radiosity.lightmap_size else \
                    self.props.lightmap_size
                uv_name = self.props.lightmap_uv or "Lightmap"
                images[name] = apply.bake_lightmap(obj, surf, uv_name, size)
        for name in surfaces:
            obj = bpy.data.objects[name]
            for slot in obj.material_slots:
                apply.wire_material(slot.material, images.get(name),
                                    self.props.lightmap_uv or "Lightmap")
        self.images = images
        self.timings["apply"] = time.monotonic() - t
        self.timings["total"] = time.monotonic() - self.t0
        self.state = "done"
        self.message = (f"baked {len(surfaces)} objects in {self.timings['total']:.1f} s"
                        + (" (solution reused)" if self.reused else ""))


def bake_now(context, executable: str, interval: float = 0.1) -> Bake:
    """Run a whole bake and wait (for scripts and tests; the operator polls instead)."""
    b = Bake(context, executable)
    while not b.step():
        if b.state in ("solve", "groups"):
            time.sleep(interval)
    return b
