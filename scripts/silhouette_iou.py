"""The water style's silhouette against its surface mesh's (issue 29's reference): for each
3D scene and frame, `iisph run` writes the water-style PNG without the container and the
frame's surface mesh (OBJ); PyVista renders the mesh from the same camera (the scene's
eye, target, up and vertical field of view, scaled as the renderer scales them) as a flat
white shape; the two masks' intersection over union is printed, with the pixels each
has that the other lacks.

    python scripts/silhouette_iou.py [SCENE:FRAME ...] [--out DIR] [--size WxH]

Default: the README's 3D frames. Needs PyVista (pip install pyvista) and the CLI built
(target/release/iisph, or IISPH_BIN). DIR keeps each scene's masks side by side
(SCENE_masks.png: ours red, the mesh's green, both yellow).
"""

import argparse
import os
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BIN = os.environ.get("IISPH_BIN", str(ROOT / "target" / "release" / "iisph"))
README_FRAMES = ["breaking_dam:120", "simple:220", "two_blocks:150", "gallery:200", "hydrostatic:100", "dam_break_mm:30"]
BACKGROUND = np.array([26, 28, 33])


def masks(scene, frame, size, tmp):
    import pyvista as pv
    from PIL import Image

    out = Path(tmp) / scene
    subprocess.run([BIN, "run", scene, "--backend", "rayon", "--frames", str(frame), "--png-every", str(frame),
                    "--mesh-every", str(frame), "--style", "water", "--hide-container", "--image-size", f"{size[0]}x{size[1]}",
                    "--out", str(out)], check=True, capture_output=True)
    toml = tomllib.loads(subprocess.run([BIN, "run", scene, "--print-scene"], check=True, capture_output=True, text=True).stdout)
    cam, scale = toml["camera"], toml["simulation"].get("scale", 1.0)
    ours = np.asarray(Image.open(out / f"frame_{frame:05d}.png").convert("RGB")).astype(int)
    water = np.abs(ours - BACKGROUND).sum(axis=2) > 6
    mesh = pv.read(str(out / f"frame_{frame:05d}.obj"))
    plotter = pv.Plotter(off_screen=True, window_size=size)
    plotter.set_background("black")
    plotter.add_mesh(mesh, color="white", lighting=False)
    plotter.camera.position = [scale * c for c in cam["eye"]]
    plotter.camera.focal_point = [scale * c for c in cam["target"]]
    plotter.camera.up = cam.get("up", [0.0, 1.0, 0.0])
    plotter.camera.view_angle = cam.get("fov_deg", 45.0)
    plotter.camera.clipping_range = (1e-3, 1e3)
    shot = plotter.screenshot(return_img=True)
    plotter.close()
    reference = shot[..., :3].astype(int).sum(axis=2) > 3 * 128
    return water, reference


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("pairs", nargs="*", default=README_FRAMES)
    p.add_argument("--out")
    p.add_argument("--size", default="640x360")
    args = p.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    print("scene,frame,iou,water_px,mesh_px,water_only_px,mesh_only_px")
    with tempfile.TemporaryDirectory() as tmp:
        for pair in args.pairs:
            scene, frame = pair.split(":")
            water, mesh = masks(scene, int(frame), size, tmp)
            inter, union = (water & mesh).sum(), (water | mesh).sum()
            print(f"{scene},{frame},{inter / max(union, 1):.4f},{water.sum()},{mesh.sum()},{(water & ~mesh).sum()},{(mesh & ~water).sum()}")
            if args.out:
                from PIL import Image

                Path(args.out).mkdir(parents=True, exist_ok=True)
                img = np.zeros(water.shape + (3,), np.uint8)
                img[..., 0] = water * 255
                img[..., 1] = mesh * 255
                Image.fromarray(img).save(Path(args.out) / f"{scene}_masks.png")


if __name__ == "__main__":
    sys.exit(main())
