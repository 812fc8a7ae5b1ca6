"""Package the add-on as a Blender extension zip (Blender 4.2+), standard library only.

    python3 blender/build_extension.py [-o dist/radiosity_bake-0.1.0.zip]

With ``--official`` it runs Blender's own builder (``blender --command extension
build``, i.e. ``bl_pkg/cli/blender_ext.py build``, which validates the manifest), found
in a ``blender`` on PATH or the bpy wheel of .bpy-venv; else it zips by hand what that
builder packs: blender_manifest.toml at the top with the package's modules beside it.
The same zip also installs in older Blender through Install Add-on (``bl_info``).
"""
import argparse
import glob
import os
import re
import shutil
import subprocess
import sys
import zipfile

HERE = os.path.dirname(os.path.abspath(__file__))
PACKAGE = os.path.join(HERE, "radiosity_bake")


def manifest_field(name: str) -> str:
    text = open(os.path.join(PACKAGE, "blender_manifest.toml"), encoding="utf-8").read()
    m = re.search(rf'^{name}\s*=\s*"([^"]*)"', text, re.M)
    if not m:
        raise SystemExit(f"blender_manifest.toml has no {name}")
    return m.group(1)


def build(out: str | None = None) -> str:
    ident, version = manifest_field("id"), manifest_field("version")
    out = out or os.path.join(HERE, "..", "dist", f"{ident}-{version}.zip")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    files = sorted(f for f in os.listdir(PACKAGE)
                   if f.endswith((".py", ".toml")) and not f.startswith("."))
    tmp = out + ".part"
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for f in files:
            info = zipfile.ZipInfo(f, date_time=(2024, 1, 1, 0, 0, 0))   # reproducible
            info.compress_type = zipfile.ZIP_DEFLATED
            with open(os.path.join(PACKAGE, f), "rb") as src:
                z.writestr(info, src.read())
    os.replace(tmp, out)
    return out


def official_builder() -> list | None:
    """argv prefix of Blender's own extension command, or None."""
    exe = shutil.which("blender")
    if exe:
        return [exe, "--command", "extension"]
    found = glob.glob(os.path.join(HERE, "..", ".bpy-venv", "lib", "python3*", "site-packages",
                                   "bpy", "*", "scripts", "addons_core", "bl_pkg", "cli",
                                   "blender_ext.py"))
    return [sys.executable, found[0]] if found else None


def build_official(out: str | None = None) -> str:
    ident, version = manifest_field("id"), manifest_field("version")
    out = os.path.abspath(out or os.path.join(HERE, "..", "dist", f"{ident}-{version}.zip"))
    cmd = official_builder()
    if cmd is None:
        raise SystemExit("no Blender extension builder (blender on PATH, or .bpy-venv)")
    shutil.rmtree(os.path.join(PACKAGE, "__pycache__"), ignore_errors=True)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    subprocess.run([*cmd, "build", "--source-dir", PACKAGE, "--output-filepath", out],
                   check=True)
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default=None)
    ap.add_argument("--official", action="store_true",
                    help="build with Blender's own extension builder (validates the manifest)")
    a = ap.parse_args()
    print(build_official(a.output) if a.official else build(a.output))
    sys.exit(0)
