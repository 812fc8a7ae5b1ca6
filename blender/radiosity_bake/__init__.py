"""Radiosity Bake: noise-free radiosity light baked onto your own objects.

The solver runs out of Blender's process (the ``radiosity`` command); this add-on
uses only bpy, mathutils and the standard library. Panel: Properties > Render >
Radiosity Bake.
"""

bl_info = {
    "name": "Radiosity Bake",
    "author": "radiosity contributors",
    "version": (0, 1, 0),
    "blender": (4, 0, 0),
    "location": "Properties > Render > Radiosity Bake",
    "description": "Bake noise-free radiosity light into colour attributes and lightmaps",
    "category": "Render",
}

import os
import threading

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty,
                       IntProperty, PointerProperty, StringProperty)

from . import bake, solver

ADDON_ID = __package__ or __name__


def prefs(context=None):
    context = context or bpy.context
    addon = context.preferences.addons.get(ADDON_ID)
    return addon.preferences if addon else None


def executable(context) -> str | None:
    p = prefs(context)
    return solver.find_executable(p.executable if p else "")


class RADIOSITY_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_ID

    executable: StringProperty(
        name="Radiosity command", subtype="FILE_PATH",
        description="The radiosity executable, or the folder of a venv that has it "
                    "(empty: the one on PATH)")
    venv_folder: StringProperty(
        name="Environment folder", subtype="DIR_PATH",
        default=os.path.join(os.path.expanduser("~"), ".radiosity-venv"),
        description="Where 'Install' makes a venv for the solver")
    package: StringProperty(
        name="Package", default="radiosity",
        description="What pip installs: a requirement (radiosity==X) or a local path")
    install_log: StringProperty(name="Install status", default="")

    def draw(self, context):
        col = self.layout.column()
        col.prop(self, "executable")
        found = solver.find_executable(self.executable)
        col.label(text=f"Using: {found}" if found else "radiosity command not found",
                  icon="CHECKMARK" if found else "ERROR")
        box = col.box()
        box.prop(self, "venv_folder")
        box.prop(self, "package")
        box.operator("radiosity.install", icon="IMPORT")
        if self.install_log:
            box.label(text=self.install_log)


def _group_strength(self, context):
    from .apply import set_group_strength
    set_group_strength(self.name, self.strength)


class RadiosityGroup(bpy.types.PropertyGroup):
    name: StringProperty()
    strength: FloatProperty(name="Strength", default=1.0, min=0.0, soft_max=10.0,
                            update=_group_strength,
                            description="This light group's strength (1: as baked); "
                                        "relights the baked colours, no new solve")


class RadiositySceneProps(bpy.types.PropertyGroup):
    quality: EnumProperty(name="Quality", items=[
        ("DRAFT", "Draft", "About 1,500 patches: quick, for arranging the light"),
        ("FINAL", "Final", "About 8,000 patches: the bake you ship")], default="DRAFT")
    lightmaps: BoolProperty(name="Lightmaps", default=False,
                            description="Also bake a lightmap image per object")
    lightmap_uv: StringProperty(name="Lightmap UV", default="Lightmap",
                                description="UV map the lightmaps use (made by Smart UV Project "
                                            "where an object has none of that name)")
    lightmap_size: IntProperty(name="Lightmap size", default=512, min=16, max=8192)
    reuse_solution: BoolProperty(
        name="Re-bake only what changed", default=True,
        description="Skip the solve when nothing it sees changed (geometry, materials, "
                    "lamps, options): only the attributes and lightmaps are written again")
    light_groups: BoolProperty(
        name="Light groups", default=False,
        description="Bake every lamp and emissive material as a group of its own "
                    "(attributes 'Radiosity <group>'), with strength sliders that "
                    "relight without a new solve")
    groups: CollectionProperty(type=RadiosityGroup)
    extra_options: StringProperty(name="Solver options", default="",
                                  description="More `radiosity render` options, as typed")
    work_folder: StringProperty(name="Work folder", subtype="DIR_PATH", default="",
                                description="Where the exchanged files go (empty: beside "
                                            "the .blend, or the temporary folder)")
    show_baked: BoolProperty(name="Show baked light", default=True,
                             update=lambda self, ctx: _show_baked(self.show_baked))
    running: BoolProperty(default=False)
    progress: FloatProperty(default=0.0, min=0.0, max=1.0, subtype="FACTOR")
    status: StringProperty(default="")


class RadiosityObjectProps(bpy.types.PropertyGroup):
    lightmap_size: IntProperty(name="Lightmap size", default=0, min=0, max=8192,
                               description="This object's lightmap size (0: the scene's)")


def _show_baked(on: bool):
    from .apply import set_show_baked
    for mat in bpy.data.materials:
        set_show_baked(mat, on)


_running = {}


class RADIOSITY_OT_bake(bpy.types.Operator):
    """Bake radiosity light onto the scene's objects (the solver runs in the
    background; Esc cancels)"""
    bl_idname = "radiosity.bake"
    bl_label = "Bake Radiosity"
    bl_options = {"REGISTER"}

    def _start(self, context):
        exe = executable(context)
        if exe is None:
            self.report({"ERROR"}, "radiosity command not found: set it in the add-on's "
                        "preferences, or press Install there")
            return None
        return bake.Bake(context, exe)

    def execute(self, context):           # blocking: scripts, headless runs
        b = self._start(context)
        if b is None:
            return {"CANCELLED"}
        import time
        while not b.step():
            time.sleep(0.1)
        return self._finish(context, b)

    def invoke(self, context, event):      # the UI: never blocks
        b = self._start(context)
        if b is None:
            return {"CANCELLED"}
        self.b = b
        context.scene.radiosity.running = True
        _running["bake"] = b
        self.timer = context.window_manager.event_timer_add(0.2, window=context.window)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        props = context.scene.radiosity
        if event.type == "ESC" or not props.running:
            self.b.cancel()
        if event.type == "TIMER" or self.b.state == "cancelled":
            done = self.b.step()
            props.progress = self.b.fraction
            left = self.b.seconds_left
            props.status = self.b.message + (f", about {left:.0f} s left" if left else "")
            for area in context.screen.areas if context.screen else ():
                area.tag_redraw()
            if done:
                context.window_manager.event_timer_remove(self.timer)
                props.running = False
                _running.pop("bake", None)
                return self._finish(context, self.b)
        return {"PASS_THROUGH"}

    def _finish(self, context, b):
        props = context.scene.radiosity
        props.progress = 1.0 if b.state == "done" else 0.0
        props.status = b.error or b.message
        if b.state == "done":
            self.report({"INFO"}, b.message)
            return {"FINISHED"}
        if b.state == "failed":
            self.report({"ERROR"}, b.error or "bake failed")
        return {"CANCELLED"}


class RADIOSITY_OT_cancel(bpy.types.Operator):
    """Stop the running bake"""
    bl_idname = "radiosity.cancel"
    bl_label = "Cancel"

    def execute(self, context):
        context.scene.radiosity.running = False
        return {"FINISHED"}


class RADIOSITY_OT_install(bpy.types.Operator):
    """Make a venv and pip-install the radiosity package into it (in the background)"""
    bl_idname = "radiosity.install"
    bl_label = "Install the solver into a venv"

    def execute(self, context):
        p = prefs(context)
        folder = bpy.path.abspath(p.venv_folder)
        commands, exe = solver.venv_commands(folder, p.package)

        def run():
            import subprocess
            for argv in commands:
                r = subprocess.run(argv, capture_output=True, text=True)
                if r.returncode != 0:
                    last = (r.stderr or r.stdout).strip().splitlines()[-1:] or ["failed"]
                    _post(p, f"failed: {last[0]}")
                    return
            _post(p, "installed", exe)

        p.install_log = "installing..."
        threading.Thread(target=run, daemon=True).start()
        return {"FINISHED"}


def _post(p, text, exe=None):
    """Back on Blender's main thread (a timer), where bpy may be touched."""
    def apply():
        p.install_log = text
        if exe:
            p.executable = exe
        return None
    bpy.app.timers.register(apply, first_interval=0.0)


class RADIOSITY_PT_panel(bpy.types.Panel):
    bl_label = "Radiosity Bake"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"

    def draw(self, context):
        props = context.scene.radiosity
        layout = self.layout
        layout.use_property_split = True
        col = layout.column()
        col.prop(props, "quality")
        col.prop(props, "lightmaps")
        sub = col.column()
        sub.enabled = props.lightmaps
        sub.prop(props, "lightmap_uv")
        sub.prop(props, "lightmap_size")
        if context.object is not None and hasattr(context.object, "radiosity"):
            sub.prop(context.object.radiosity, "lightmap_size",
                     text=f"{context.object.name} size")
        col.prop(props, "light_groups")
        for g in props.groups:
            col.prop(g, "strength", text=g.name)
        col.prop(props, "reuse_solution")
        col.prop(props, "show_baked")
        col.prop(props, "extra_options")
        col.prop(props, "work_folder")
        if props.running:
            row = layout.row()
            if hasattr(row, "progress"):
                row.progress(factor=props.progress, type="BAR", text=props.status)
            else:
                row.label(text=f"{props.progress:.0%} {props.status}")
            layout.operator("radiosity.cancel", icon="CANCEL")
        else:
            layout.operator("radiosity.bake", icon="RENDER_STILL")
            if props.status:
                layout.label(text=props.status)


classes = (RADIOSITY_AP_preferences, RadiosityGroup, RadiositySceneProps, RadiosityObjectProps,
           RADIOSITY_OT_bake, RADIOSITY_OT_cancel, RADIOSITY_OT_install, RADIOSITY_PT_panel)


def register():
    for c in classes:
        bpy.utils.register_class(c)
    bpy.types.Scene.radiosity = PointerProperty(type=RadiositySceneProps)
    bpy.types.Object.radiosity = PointerProperty(type=RadiosityObjectProps)


def unregister():
    del bpy.types.Object.radiosity
    del bpy.types.Scene.radiosity
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
