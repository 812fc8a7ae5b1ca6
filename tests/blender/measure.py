"""Measures shared by the reference script and the bake test (Blender's Python)."""
import bpy


def lum(c):
    return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]


def covered_texels(obj, uv_name, size):
    """Indices (row-major, Blender's row 0 at the bottom) of the texels whose centre
    lies in a triangle of ``obj``'s evaluated mesh on UV map ``uv_name``."""
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    mesh = ev.to_mesh()
    mesh.calc_loop_triangles()
    uv = mesh.uv_layers[uv_name].data
    out = set()
    for tri in mesh.loop_triangles:
        (ax, ay), (bx, by), (cx, cy) = [tuple(uv[li].uv * size) for li in tri.loops]
        det = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
        if abs(det) < 1e-12:
            continue
        for j in range(max(int(min(ay, by, cy)), 0), min(int(max(ay, by, cy)) + 1, size)):
            for i in range(max(int(min(ax, bx, cx)), 0), min(int(max(ax, bx, cx)) + 1, size)):
                px, py = i + 0.5, j + 0.5
                w1 = ((px - ax) * (cy - ay) - (cx - ax) * (py - ay)) / det
                w2 = ((bx - ax) * (py - ay) - (px - ax) * (by - ay)) / det
                if w1 >= 0 and w2 >= 0 and w1 + w2 <= 1:
                    out.add(j * size + i)
    ev.to_mesh_clear()
    return sorted(out)


def image_rgb(img):
    px = list(img.pixels)
    return [px[i:i + 3] for i in range(0, len(px), 4)]
