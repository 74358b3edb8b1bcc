#!/usr/bin/env python3
"""The governor's answer to a step in load, for tests/bench/launch.sh.

    governor_step.py script OUT.csv FRAMES_PER_PHASE
        writes a frame-locked gaze script: the gaze at the wall's centre, the model upright, at
        zoom 2 (the model fills every level: heavy), then 0.5 (light), then 2 again, one phase
        of FRAMES_PER_PHASE frames each.
    governor_step.py target UNGOVERNED_STATS FRAMES_PER_PHASE
        prints the target for the governed run: halfway between the light and the heavy
        phase's median frame times of the run without the governor.
    governor_step.py analyse GOVERNED_STATS FRAMES_PER_PHASE TARGET_MS
        prints, for each step, how many frames the frame time took to come back within 10% of
        the target, or under it at full quality (step 0) when even that is cheaper than the
        target, or over it at the quality floor (the last step) when even that is dearer, and
        stay there for 4 frames; the p95 over the steady frames of each phase; and
        how often the quality changed in steady state.
"""
import json
import math
import statistics
import sys


def frames_ms(stats):
    return [(f["number"], f.get("frame_ms"), f.get("quality")) for f in stats["frames"]]


def main():
    mode = sys.argv[1]
    n = int(sys.argv[3])
    if mode == "script":
        with open(sys.argv[2], "w") as out:
            out.write("t_s,gaze_x,gaze_y,x_axis_x,x_axis_y,y_axis_x,y_axis_y,z_axis_x,z_axis_y,zoom\n")
            for i in range(3 * n):
                zoom = 0.5 if n <= i < 2 * n else 2.0
                out.write(f"{0.05 * i:.3f},0.5,0.5,1,0,0,1,0.3,0.3,{zoom}\n")
        return
    stats = json.load(open(sys.argv[2]))
    rows = frames_ms(stats)
    if mode == "target":
        heavy = [ms for num, ms, _ in rows if ms and 5 < num <= n]
        light = [ms for num, ms, _ in rows if ms and n + 5 < num <= 2 * n]
        print(round((statistics.median(heavy) + statistics.median(light)) / 2, 1))
        return
    target = float(sys.argv[4])
    # The last step: every level's tau at 1/quality_floor (wall file default 0.25: 8 steps of
    # 2^(1/4) each), one round per level.
    floor = float(sys.argv[5]) if len(sys.argv) > 5 else 0.25
    levels = max((len(f.get("tau_px") or []) for f in stats["frames"]), default=1)
    last_step = levels * math.ceil(math.log(1 / floor) / math.log(2 ** 0.25) - 1e-9)
    by_frame = {num: (ms, q) for num, ms, q in rows}
    print(f"(LOD d) governor, load steps (zoom 2 -> 0.5 at frame {n + 1}, 0.5 -> 2 at frame "
          f"{2 * n + 1}), target {target:.1f} ms:")
    for start, name in ((n + 1, "zoom 2 -> 0.5 (lighter)"), (2 * n + 1, "zoom 0.5 -> 2 (heavier)")):
        settle = None
        for k in range(start, start + n - 4):
            window = [by_frame.get(j, (None, None)) for j in range(k, k + 4)]
            if all(ms is not None and (abs(ms - target) <= 0.1 * target or
                                       (q == 0 and ms <= 1.1 * target) or
                                       (q == last_step and ms >= 0.9 * target))
                   for ms, q in window):
                settle = k - start
                break
        print(f"    {name}: back within 10% of the target (or past it at full quality or at the "
              f"floor, step {last_step}) after "
              f"{settle if settle is not None else 'more than ' + str(n - 4)} frames (goal <= 16)")
    for first, last, name in ((17, n, "zoom 2"), (n + 17, 2 * n, "zoom 0.5"),
                              (2 * n + 17, 3 * n, "zoom 2 again")):
        ms = sorted(by_frame[j][0] for j in range(first, last + 1) if by_frame.get(j, (None,))[0])
        qs = [by_frame[j][1] for j in range(first, last + 1) if j in by_frame]
        changes = sum(1 for a, b in zip(qs, qs[1:]) if a != b)
        if ms:
            p95 = ms[min(len(ms) - 1, int(0.95 * len(ms)))]
            print(f"    steady {name} (frames {first}-{last}): p95 {p95:.1f} ms = "
                  f"{p95 / target:.2f}x the target (goal <= 1.1), median {statistics.median(ms):.1f}"
                  f" ms, {changes} quality changes in {len(qs)} frames (goal <= 1 per 8)")


if __name__ == "__main__":
    main()
