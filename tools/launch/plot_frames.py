#!/usr/bin/env python3
"""Pictures of metawall-launch runs: one PNG from one or more stats.json files.

  plot_frames.py --out FILE.png STATS.json [STATS2.json ...] [--label NAME ...] [--target-ms T]

Rows, over the frame number: (1) frame time (frame_ms), with a line at --target-ms and the
governor's quality step on a second axis where the frames carry one; (2) the busiest renderer's
CPU time (renderer_cpu_ms_max); (3) triangles drawn per level (per level, the most any one of its
renderers drew); (4) where the time goes: per frame, the stages of its gaze from the device's
packet send to the photons (stages_ms: to_stated, at_stated, to_render, render, readback, encode,
transfer, composite, release, scanout) stacked in that order, so that the stack's height is the
send-to-photon time (a stage a little below 0, two hosts' clocks disagreeing, counts as 0; the p50
of the sum is in the panel's title). One column per input, side by side, each row on one y scale
so that runs (the bench's modes) compare at a glance. Frames without a value are skipped (a gap
in row 4); a field no frame has leaves its panel empty. metawall-launch writes DIR/frames.png
with it after DIR/stats.json.

Exit status: 0 written, 1 an input that is not a stats.json (or the PNG cannot be written),
2 bad arguments, 3 no matplotlib.
"""

import argparse
import json
import math
import os
import sys

PROG = "plot_frames.py"
# Debian's interpreter, where python3-matplotlib (deploy/install-deps.sh) installs: the python3 on
# PATH may be another one (a virtual environment, pyenv) without it.
SYSTEM_PYTHON = "/usr/bin/python3"
REEXEC_ENV = "METAWALL_PLOT_FRAMES_REEXEC"


def fail(code, message):
    print(f"{PROG}: {message}", file=sys.stderr)
    sys.exit(code)


def import_pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")  # no display: runs write files only
        import matplotlib.pyplot as plt
        from matplotlib.ticker import EngFormatter, MaxNLocator

        return plt, MaxNLocator, EngFormatter
    except ImportError:
        pass
    here = os.path.realpath(sys.executable or "")
    if (
        os.environ.get(REEXEC_ENV) is None
        and os.access(SYSTEM_PYTHON, os.X_OK)
        and here != os.path.realpath(SYSTEM_PYTHON)
    ):
        os.environ[REEXEC_ENV] = "1"
        os.execv(SYSTEM_PYTHON, [SYSTEM_PYTHON, os.path.abspath(__file__)] + sys.argv[1:])
    fail(
        3,
        "matplotlib is missing (Debian: apt-get install python3-matplotlib, or run "
        "deploy/install-deps.sh)",
    )


def number(v):
    """v as a float, or None for null, a missing field or anything not a finite number."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v) if math.isfinite(v) else None


def load(path):
    try:
        with open(path, encoding="utf-8") as f:
            stats = json.load(f)
    except OSError as e:
        fail(1, f"{path}: {e.strerror}")
    except ValueError as e:
        fail(1, f"{path}: not JSON ({e})")
    if not isinstance(stats, dict) or not isinstance(stats.get("frames"), list):
        fail(1, f"{path}: not a stats.json of metawall-launch (no \"frames\" list)")
    return stats


def series(frames, key):
    """(numbers, values) of the frames whose `key` is a number."""
    xs, ys = [], []
    for i, f in enumerate(frames):
        if not isinstance(f, dict):
            continue
        y = number(f.get(key))
        if y is not None:
            xs.append(number(f.get("number")) or i + 1)
            ys.append(y)
    return xs, ys


def level_triangles(frames):
    """level -> (numbers, the most triangles any renderer of the level drew that frame)."""
    out = {}
    for i, f in enumerate(frames):
        if not isinstance(f, dict) or not isinstance(f.get("renderers"), list):
            continue
        most = {}
        for r in f["renderers"]:
            if not isinstance(r, dict):
                continue
            level, tris = number(r.get("level")), number(r.get("triangles_drawn"))
            if level is None or tris is None:
                continue
            most[int(level)] = max(most.get(int(level), 0.0), tris)
        x = number(f.get("number")) or i + 1
        for level, tris in most.items():
            xs, ys = out.setdefault(level, ([], []))
            xs.append(x)
            ys.append(tris)
    return dict(sorted(out.items()))


# The stages of a frame's gaze from the device's packet send to the photons, in their order: they
# add up to the send-to-photon time. Colours: one per stage, the same in every column.
STAGES = ("to_stated", "at_stated", "to_render", "render", "readback", "encode", "transfer",
          "composite", "release", "scanout")


def stage_names(runs):
    """The stages any frame of any run has, in STAGES' order."""
    seen = set()
    for _, stats in runs:
        for f in stats["frames"]:
            if isinstance(f, dict) and isinstance(f.get("stages_ms"), dict):
                seen.update(k for k, v in f["stages_ms"].items() if number(v) is not None)
    return [k for k in STAGES if k in seen]


def stages(frames, names):
    """(numbers, {stage: ms clipped at 0}, how many frames have stages) over the frames: a stage a
    frame lacks counts 0 there, a frame without any is NaN in every stage (a gap)."""
    xs, ms, have = [], {k: [] for k in names}, 0
    for i, f in enumerate(frames):
        if not isinstance(f, dict):
            continue
        got = f.get("stages_ms") if isinstance(f.get("stages_ms"), dict) else {}
        got = {k: number(v) for k, v in got.items()}
        some = any(v is not None for v in got.values())
        have += some
        xs.append(number(f.get("number")) or i + 1)
        for k in names:
            ms[k].append(max(0.0, got.get(k) or 0.0) if some else math.nan)
    return xs, ms, have


def title(stats, label):
    """The label (default: the run's mode), and the levels of detail its frames were drawn at."""
    name = label or (stats.get("mode") if isinstance(stats.get("mode"), str) else "run")
    lods = sorted({f["lod"] for f in stats["frames"] if isinstance(f, dict)
                   and isinstance(f.get("lod"), str)})
    return f"{name}, lod {'/'.join(lods)}" if lods else name


def subtitle(stats):
    s = stats.get("summary") if isinstance(stats.get("summary"), dict) else {}
    parts = [f"{len(stats['frames'])} frames"]
    med = number(s.get("frame_ms_median"))
    if med:
        parts.append(f"median {med:.1f} ms")
    changes = number(s.get("quality_changes"))
    if changes is not None:
        parts.append(f"{int(changes)} quality change{'' if int(changes) == 1 else 's'}")
    return ", ".join(parts)


def line(ax, xs, ys, dots, **kw):
    # Dots as well for a short run: a lone frame between nulls has no line to draw.
    if dots:
        kw.update(marker="o", ms=3)
    return ax.plot(xs, ys, lw=1.2, **kw)


def empty(ax, text="no data"):
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.5")


def plot(runs, out, target_ms):
    plt, MaxNLocator, EngFormatter = import_pyplot()
    cols = len(runs)
    fig, axes = plt.subplots(
        4, cols, figsize=(6.0 * cols, 12.0), sharex="col", sharey="row", squeeze=False,
        layout="constrained",
    )

    # Each row's largest value over every run: the rows share their y axis, and the legends sit in
    # headroom above the data rather than on it.
    def largest(key, floor=0.0):
        return max([floor] + [y for _, st in runs for y in series(st["frames"], key)[1]])

    row_max = [largest("frame_ms", target_ms or 0.0), largest("renderer_cpu_ms_max")]
    headroom = 1.35
    any_quality = any(series(stats["frames"], "quality")[1] for _, stats in runs)
    quality_max = largest("quality")
    all_tris = [y for _, stats in runs for _, ys in level_triangles(stats["frames"]).values()
                for y in ys if y > 0]
    # Levels differ by orders of magnitude (a fine level against the whole coarse model): a linear
    # axis would flatten all but the largest.
    log_tris = bool(all_tris) and max(all_tris) / min(all_tris) > 20
    names = stage_names(runs)
    colour = dict(zip(STAGES, plt.get_cmap("tab10").colors))
    stage_max = 0.0

    for c, (label, stats) in enumerate(runs):
        frames = stats["frames"]
        dots = len(frames) <= 40
        top, mid, tris, bottom = axes[0][c], axes[1][c], axes[2][c], axes[3][c]
        top.set_title(f"{title(stats, label)}\n{subtitle(stats)}", fontsize=11)

        xs, ys = series(frames, "frame_ms")
        handles = []
        if xs:
            handles += line(top, xs, ys, dots, color="tab:blue", label="frame time")
        else:
            empty(top)
        if target_ms is not None:
            handles.append(top.axhline(target_ms, color="tab:red", ls="--", lw=1,
                                       label=f"target {target_ms:g} ms"))
        if any_quality:
            twin = top.twinx()
            qx, qy = series(frames, "quality")
            if qx:
                handles += twin.step(qx, qy, where="post", color="tab:orange", lw=1.2,
                                     alpha=0.8, label="quality step")
            twin.set_ylim(-0.3, (max(1.0, quality_max) + 0.3) * headroom)
            twin.yaxis.set_major_locator(MaxNLocator(integer=True))
            if c == cols - 1:
                twin.set_ylabel("quality step (0 = full)")
            else:
                twin.tick_params(labelright=False)
        if handles:
            top.legend(handles=handles, loc="upper right", fontsize=8, ncol=len(handles))
        if c == 0:
            top.set_ylabel("frame time (ms)")

        xs, ys = series(frames, "renderer_cpu_ms_max")
        if xs:
            line(mid, xs, ys, dots, color="tab:green", label="busiest renderer")
            mid.legend(loc="upper right", fontsize=8)
        else:
            empty(mid)
        if c == 0:
            mid.set_ylabel("busiest renderer CPU (ms)")

        levels = level_triangles(frames)
        for level, (lx, ly) in levels.items():
            line(tris, lx, ly, dots, label=f"level {level}")
        if levels:
            tris.legend(loc="upper right", fontsize=8, ncol=len(levels))
        else:
            empty(tris)
        if c == 0:
            tris.set_ylabel("triangles drawn\n(busiest renderer of the level)")

        sx, ms, have = stages(frames, names)
        if have:
            layers = [ms[k] for k in names]
            sums = [sum(col) for col in zip(*layers) if not math.isnan(col[0])]
            stage_max = max([stage_max] + sums)
            if dots:
                keep = [j for j, v in enumerate(layers[0]) if not math.isnan(v)]
                bx, below = [sx[j] for j in keep], [0.0] * len(keep)
                for k, ys in zip(names, layers):
                    ys = [ys[j] for j in keep]
                    bottom.bar(bx, ys, bottom=below, width=0.8, color=colour[k], label=k)
                    below = [b + y for b, y in zip(below, ys)]
            else:
                # NaN, a frame without stages: a gap in every layer.
                bottom.stackplot(sx, layers, colors=[colour[k] for k in names], labels=names,
                                 lw=0)
            ordered = sorted(sums)
            half = len(ordered) // 2
            p50 = ordered[half] if len(ordered) % 2 else (ordered[half - 1] + ordered[half]) / 2
            bottom.set_title(f"where the time goes: send to photon p50 {p50:.1f} ms, "
                             f"{have} of {len(frames)} frames", fontsize=9)
            bottom.legend(loc="upper right", fontsize=7, ncol=5)
        else:
            bottom.set_title("where the time goes", fontsize=9)
            empty(bottom, "no stages (older stats.json)")
        if c == 0:
            bottom.set_ylabel("send to photon (ms)")
        bottom.set_xlabel("frame")
        for ax in (top, mid, tris, bottom):
            ax.grid(True, alpha=0.3)
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        numbers = [n for n in (number(f.get("number")) for f in frames if isinstance(f, dict))
                   if n is not None]
        if numbers:
            # The run's frames, those without a value too (and whole frames around a short run,
            # not fractions of one).
            pad = max(1.0, 0.02 * (max(numbers) - min(numbers)))
            bottom.set_xlim(min(numbers) - pad, max(numbers) + pad)

    # Limits once every column is drawn: an axis shared by a row takes them for the whole row.
    for r in (0, 1):
        if row_max[r] > 0:
            axes[r][0].set_ylim(0, row_max[r] * headroom)
    if all_tris:
        lo, hi = min(all_tris), max(all_tris)
        if log_tris:
            axes[2][0].set_yscale("log")
            axes[2][0].set_ylim(lo / 1.5, hi * (hi / lo) ** 0.3)
        else:
            axes[2][0].set_ylim(0, hi * headroom)
            axes[2][0].yaxis.set_major_formatter(EngFormatter(sep=" "))
    if stage_max > 0:
        # Two rows of legend above the stacks.
        axes[3][0].set_ylim(0, stage_max * 1.5)

    tmp = f"{out}.tmp-{os.getpid()}"
    try:
        fig.savefig(tmp, format="png", dpi=100)
        os.replace(tmp, out)
    except OSError as e:
        if os.path.exists(tmp):
            os.remove(tmp)
        fail(1, f"{out}: {e.strerror}")
    plt.close(fig)


def main():
    p = argparse.ArgumentParser(
        prog=PROG, description="frames.png of metawall-launch runs: frame time, the busiest "
        "renderer's CPU time, triangles per level and the stages of send to photon over the "
        "frames, one column per stats.json")
    p.add_argument("--out", required=True, help="the PNG to write")
    p.add_argument("stats", nargs="+", help="stats.json of a run; several: side by side")
    p.add_argument("--label", action="append", default=[],
                   help="a column's name, in the order of the inputs (default: the run's mode); "
                   "the lod of its frames follows it")
    p.add_argument("--target-ms", type=float, help="draw a frame-time target at T ms")
    args = p.parse_intermixed_args()
    if len(args.label) > len(args.stats):
        p.error(f"{len(args.label)} --label for {len(args.stats)} inputs")
    labels = args.label + [None] * (len(args.stats) - len(args.label))
    runs = [(label, load(path)) for label, path in zip(labels, args.stats)]
    plot(runs, args.out, args.target_ms)


if __name__ == "__main__":
    main()
