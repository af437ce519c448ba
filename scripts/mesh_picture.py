"""Renders a surface mesh (an OBJ of `iisph run --mesh-every`) to a PNG with PyVista, the
VTK that ParaView is built on, off screen (no display needed):

    python3 scripts/mesh_picture.py MESH.obj OUT.png [WIDTHxHEIGHT]

Needs `pip install pyvista` (its VTK wheel renders headless). The camera looks at the
mesh's centre from the front, a little from above and from the left, as the scene
cameras of the bundled 3D scenes do."""

import sys

try:
    import pyvista as pv
except ImportError:
    sys.exit("mesh_picture.py: needs PyVista (pip install pyvista)")


def main():
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    mesh_path, out = sys.argv[1], sys.argv[2]
    width, height = map(int, (sys.argv[3] if len(sys.argv) == 4 else "640x360").split("x"))
    mesh = pv.read(mesh_path)
    if mesh.n_cells == 0:
        sys.exit(f"mesh_picture.py: {mesh_path} has no triangles")
    plotter = pv.Plotter(off_screen=True, window_size=(width, height))
    plotter.set_background("#1a1c21")
    plotter.add_mesh(mesh, color="#7fb2d9", smooth_shading=True, specular=0.4, specular_power=30)
    plotter.camera_position = "xy"
    plotter.camera.azimuth = -25
    plotter.camera.elevation = 25
    plotter.reset_camera()
    plotter.camera.zoom(1.2)
    plotter.screenshot(out)
    print(f"{out}: {mesh.n_points} vertices, {mesh.n_cells} triangles")


if __name__ == "__main__":
    main()
