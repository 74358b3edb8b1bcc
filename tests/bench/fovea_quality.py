#!/usr/bin/env python3
"""The fovea of a foveated run against the same frames of a full-resolution run.

    fovea_quality.py FOVEATED_DIR FULLRES_DIR [--band PX]

Both directories are metawall-launch outputs of the same frame-locked views (the same gaze path
and orbit stride), with stitched frames in wall/frame_NNNNN.png and stats.json. For every frame
both have, the fovea (level 0's viewport from the foveated run's stats, shrunk by the seam band
on every side that is not on the wall's edge, where the screen door blends in the coarser level)
is cut out of both images and compared: identical pixels, PSNR over RGB, and SSIM (Wang et al.
2004: Gaussian window of sigma 1.5, constants K1 0.01, K2 0.03, on luma). Prints one line per
frame and a summary line with the worst frame. Uses numpy and matplotlib's PNG reader.
"""
import argparse
import json
import math
import os
import sys

try:
    import numpy as np
    import matplotlib.image as mpimg
except ImportError as e:  # Debian's python3-matplotlib brings numpy
    if os.path.exists("/usr/bin/python3") and os.path.realpath(sys.executable) != os.path.realpath("/usr/bin/python3"):
        os.execv("/usr/bin/python3", ["/usr/bin/python3"] + sys.argv)
    sys.exit(f"fovea_quality.py: {e}")


def gaussian_blur(img, sigma=1.5):
    radius = int(math.ceil(3 * sigma))
    x = np.arange(-radius, radius + 1)
    k = np.exp(-(x * x) / (2 * sigma * sigma))
    k /= k.sum()
    out = np.apply_along_axis(lambda r: np.convolve(r, k, mode="valid"), 1, img)
    return np.apply_along_axis(lambda c: np.convolve(c, k, mode="valid"), 0, out)


def ssim(a, b):
    c1, c2 = (0.01 * 255) ** 2, (0.03 * 255) ** 2
    mu_a, mu_b = gaussian_blur(a), gaussian_blur(b)
    saa = gaussian_blur(a * a) - mu_a * mu_a
    sbb = gaussian_blur(b * b) - mu_b * mu_b
    sab = gaussian_blur(a * b) - mu_a * mu_b
    s = ((2 * mu_a * mu_b + c1) * (2 * sab + c2)) / ((mu_a ** 2 + mu_b ** 2 + c1) * (saa + sbb + c2))
    return float(s.mean())


def luma(rgb):
    return 0.299 * rgb[..., 0] + 0.587 * rgb[..., 1] + 0.114 * rgb[..., 2]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("foveated")
    p.add_argument("fullres")
    p.add_argument("--band", type=int, default=4, help="seam band, level-0 pixels (border_band_px)")
    a = p.parse_args()
    stats = json.load(open(os.path.join(a.foveated, "stats.json")))
    rows = []
    for f in stats["frames"]:
        n = f["number"]
        name = f"frame_{n:05d}.png"
        fa, fb = os.path.join(a.foveated, "wall", name), os.path.join(a.fullres, "wall", name)
        if not (os.path.exists(fa) and os.path.exists(fb)):
            continue
        ia = (mpimg.imread(fa)[..., :3] * 255).round().astype(np.float64)
        ib = (mpimg.imread(fb)[..., :3] * 255).round().astype(np.float64)
        if ia.shape != ib.shape:
            sys.exit(f"fovea_quality.py: frame {n}: sizes differ {ia.shape} {ib.shape}")
        h, w = ia.shape[:2]
        v = next(x for x in f["viewports"] if x["level"] == 0)
        x0, y0, x1, y1 = v["x"], v["y"], v["x"] + v["width"], v["y"] + v["height"]
        x0, y0 = (x0 + a.band if x0 > 0 else 0), (y0 + a.band if y0 > 0 else 0)
        x1, y1 = (x1 - a.band if x1 < w else w), (y1 - a.band if y1 < h else h)
        ca, cb = ia[y0:y1, x0:x1], ib[y0:y1, x0:x1]
        identical = float(np.all(ca == cb, axis=2).mean())
        mse = float(((ca - cb) ** 2).mean())
        psnr = math.inf if mse == 0 else 10 * math.log10(255 ** 2 / mse)
        s = ssim(luma(ca), luma(cb))
        rows.append((n, psnr, s, identical))
        print(f"frame {n}: fovea {x1 - x0}x{y1 - y0} at ({x0}, {y0}): PSNR {psnr:.1f} dB, "
              f"SSIM {s:.4f}, identical pixels {100 * identical:.2f}%")
    if not rows:
        sys.exit("fovea_quality.py: no frame is in both runs")
    worst_p = min(r[1] for r in rows)
    worst_s = min(r[2] for r in rows)
    worst_i = min(r[3] for r in rows)
    print(f"(LOD c) fovea against the exact full-resolution frame, {len(rows)} frames: worst PSNR "
          f"{worst_p:.1f} dB (goal >= 40), worst SSIM {worst_s:.4f} (goal >= 0.98), identical "
          f"pixels at least {100 * worst_i:.2f}%")


if __name__ == "__main__":
    main()
