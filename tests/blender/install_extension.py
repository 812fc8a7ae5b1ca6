"""Install the packaged extension zip in a fresh Blender and enable it (Blender's
Python; BLENDER_USER_RESOURCES should point at an empty folder: a fresh profile).

    install_extension.py -- ZIP OUT.json
"""
import json
import os
import sys

import bpy

zip_path, out_path = sys.argv[sys.argv.index("--") + 1:][:2]
result = {"blender": bpy.app.version_string}
try:
    if bpy.app.version >= (4, 2, 0):
        bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                                 enable_on_install=True)
        module = "bl_ext.user_default.radiosity_bake"
    else:
        bpy.ops.preferences.addon_install(filepath=zip_path)
        module = "radiosity_bake"
        bpy.ops.preferences.addon_enable(module=module)
    result["module"] = module
    result["enabled"] = module in bpy.context.preferences.addons
    result["operator"] = hasattr(bpy.types, "RADIOSITY_OT_bake") or "bake" in dir(bpy.ops.radiosity)
    result["scene_props"] = hasattr(bpy.context.scene, "radiosity")
    result["quality"] = bpy.context.scene.radiosity.quality if result["scene_props"] else None
except Exception as exc:
    result["error"] = f"{type(exc).__name__}: {exc}"
with open(out_path, "w") as f:
    json.dump(result, f)
print(json.dumps(result))
sys.stdout.flush()
os._exit(0)
