"""Package the add-on as a Blender extension zip (Blender 4.2+), standard library only.

    python3 blender/build_extension.py [-o dist/radiosity_bake-0.1.0.zip]

The zip holds blender_manifest.toml at its top with the package's modules beside it,
as ``blender --command extension build`` lays it out (that command needs a Blender
executable; the bpy wheel has none). The same folder, zipped, also installs in older
Blender through Install Add-on (``bl_info``).
"""
import argparse
import os
import re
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


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default=None)
    print(build(ap.parse_args().output))
    sys.exit(0)
