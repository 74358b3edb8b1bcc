#!/usr/bin/python3
"""The web handheld in a real browser: Debian's chromium, headless, driven through chromedriver
and selenium (CDP touch events), against real metawall-stated and metawall-webd processes on
127.0.0.1, paired with tokens from metawall-ctl pair.

  web_handheld_test.py --bin-dir DIR --source-dir DIR --artifacts DIR CASE [--json FILE]

CASE:
  drag         the page loads from webd and pairs; a touch drag on the miniature (#wall) moves
               stated's gaze to the dragged position, the page's page-to-snapshot p50 under 100 ms
  handles      dragging the X, Y and Z handles turns the model: stated's axes change
  wrong-token  a page with a wrong token is refused, says so, and stated never hears of it
  phones       8 phones at once (8 pages side by side, each dragged in turn, a move per phone
               per tick): every phone's updates reach stated, none lost
  latency      the figure: 1,000 touch moves, page-to-snapshot p50 and p95 (with --json FILE)
  live         metawall-launch --live --overlay under an Xvfb of its own: the page it prints pairs,
               and a drag on it moves the overlay's gaze marker in the wall's window (its pixels
               read back from the X server) and stated's gaze; Ctrl-C ends the run with 130
  live-viewers the same on a wall of max_viewers 2 with a second phone paired by metawall-ctl:
               each phone's drag moves a gaze marker of its own, a fovea for each viewer

Screenshots of the pages go to --artifacts.
"""
import argparse
import json
import math
import os
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By

WEB_FIRST_DEVICE = 100
WEB_PHONES = 8


def fail(message):
    print(f"FAIL: {message}", file=sys.stderr)
    sys.exit(1)


def wait_for(what, predicate, timeout_s=10.0, period_s=0.02):
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            fail(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(period_s)


def read_port_file(path, timeout_s=10.0):
    """key=value lines a daemon writes once bound."""
    def parse():
        try:
            with open(path) as f:
                lines = [l.strip() for l in f if "=" in l]
        except FileNotFoundError:
            return None
        return dict(l.split("=", 1) for l in lines) or None
    return wait_for(f"{path}", parse, timeout_s)


class Stack:
    """metawall-stated and metawall-webd on 127.0.0.1 ports the kernel picks, in a temp dir."""

    def __init__(self, bin_dir, work):
        self.bin_dir, self.work = bin_dir, work
        self.procs = []

    def up(self, source_dir):
        self.key = os.path.join(self.work, "stream.key")
        self.run_tool(["stream-key", self.key], wall=False)
        with open(os.path.join(source_dir, "deploy/walls/demo-3x3.textproto")) as f:
            wall = f.read()
        wall += (f'\nweb {{ listen: "127.0.0.1:0" first_device: {WEB_FIRST_DEVICE} '
                 f'max_phones: {WEB_PHONES} }}\n')
        self.wall = os.path.join(self.work, "wall.textproto")
        with open(self.wall, "w") as f:
            f.write(wall)
        self.thumbnail = os.path.join(self.work, "thumbnail.png")
        shutil.copy(os.path.join(source_dir, "tests/golden/skeleton_shaded.png"), self.thumbnail)

        stated_ports = os.path.join(self.work, "stated.ports")
        self.start("stated", ["metawall-stated", "--wall", self.wall, "--udp", "127.0.0.1:0",
                              "--query", "tcp:127.0.0.1:0", "--metrics", "127.0.0.1:0",
                              "--stream-key", self.key, "--port-file", stated_ports])
        ports = read_port_file(stated_ports)
        self.udp, self.query = ports["udp"], ports["query"]

        webd_ports = os.path.join(self.work, "webd.ports")
        self.start("webd", ["metawall-webd", "--wall", self.wall, "--udp", self.udp,
                            "--query", self.query, "--stream-key", self.key,
                            "--listen", "127.0.0.1:0", "--metrics", "127.0.0.1:0",
                            "--thumbnail", self.thumbnail, "--port-file", webd_ports])
        ports = read_port_file(webd_ports)
        self.base = f"http://{ports['listen']}"
        self.webd_metrics = ports.get("metrics")
        wait_for("webd's page", self.page_served)

    def start(self, name, argv):
        log = open(os.path.join(self.work, f"{name}.log"), "w")
        argv = [os.path.join(self.bin_dir, argv[0])] + argv[1:]
        self.procs.append((name, subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT)))

    def page_served(self):
        try:
            with urllib.request.urlopen(self.base + "/", timeout=1) as r:
                return r.status == 200
        except OSError:
            return False

    def run_tool(self, args, wall=True):
        argv = [os.path.join(self.bin_dir, "metawall-ctl")]
        if wall:
            argv += ["--wall", self.wall, "--stated", self.query, "--stream-key", self.key]
        r = subprocess.run(argv + args, capture_output=True, text=True, timeout=20)
        if r.returncode != 0:
            fail(f"metawall-ctl {' '.join(args)} exited {r.returncode}: {r.stderr}")
        return r.stdout

    def pair(self, device):
        out = self.run_tool(["pair", "--device", str(device), "--url", self.base])
        m = re.search(r"^handheld page: (\S+)$", out, re.M)
        if not m:
            fail(f"metawall-ctl pair printed no 'handheld page:' line:\n{out}")
        return m.group(1)

    def state(self):
        return json.loads(self.run_tool(["state"]))

    def stats(self):
        return json.loads(self.run_tool(["stats"]))

    def device(self, device_id):
        for d in self.state()["devices"]:
            if d["device_id"] == device_id:
                return d
        return None

    def wait_for_gaze(self, device_id, want, what, timeout_s=5):
        """The device's state once stated holds its gaze at `want` (within 0.01)."""
        def there():
            d = self.device(device_id)
            ok = d and all(abs(d["packet"][k] - w) < 0.01 for k, w in zip(("gaze_x", "gaze_y"), want))
            return d if ok else None
        return wait_for(what, there, timeout_s)

    def metrics(self):
        with urllib.request.urlopen(f"http://{self.webd_metrics}/metrics", timeout=2) as r:
            return r.read().decode()

    def metric(self, name, labels=""):
        """A counter's value in webd's /metrics (0 when it has no sample yet)."""
        m = re.search(rf"^{re.escape(name + labels)} (\S+)$", self.metrics(), re.M)
        return float(m.group(1)) if m else 0.0

    def check_alive(self):
        for name, p in self.procs:
            if p.poll() is not None:
                fail(f"{name} exited {p.returncode} (log: {self.work}/{name}.log)")

    def stop(self):
        for _, p in reversed(self.procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for name, p in self.procs:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                fail(f"{name} did not stop within 5 s of SIGTERM")


def browser(width=390, height=844):
    """Headless chromium emulating a phone with touch."""
    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    for arg in ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--no-first-run", "--disable-background-timer-throttling",
                "--disable-renderer-backgrounding",
                # The 8-phone case frames the pages (127.0.0.1) in a data: page, which Chrome's
                # local network access checks would block.
                "--disable-features=LocalNetworkAccessChecks", f"--window-size={width},{height}"]:
        options.add_argument(arg)
    options.add_experimental_option("mobileEmulation", {
        "deviceMetrics": {"width": width, "height": height, "pixelRatio": 2.0, "touch": True},
        "userAgent": "Mozilla/5.0 (Linux; Android 14) AppleWebKit/537.36 (KHTML, like Gecko) "
                     "Chrome/120.0 Mobile Safari/537.36"})
    return webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)


def page_state(driver):
    return driver.execute_script("return window.metawallPage || null;")


def box(driver, element_id):
    """The element's box in CSS pixels of the viewport: x, y, width, height."""
    return driver.execute_script(
        "const r = document.getElementById(arguments[0]).getBoundingClientRect();"
        "return [r.left, r.top, r.width, r.height];", element_id)


def touch(driver, kind, points):
    driver.execute_cdp_cmd("Input.dispatchTouchEvent", {
        "type": kind, "touchPoints": [{"x": x, "y": y, "id": i} for i, (x, y) in enumerate(points)]})


def drag(driver, path, period_s=1 / 60):
    """A one-finger touch drag through `path` (viewport CSS pixels), one move per period."""
    touch(driver, "touchStart", [path[0]])
    for p in path[1:]:
        time.sleep(period_s)
        touch(driver, "touchMove", [p])
    touch(driver, "touchEnd", [])


def open_paired(stack, driver, device):
    driver.get(stack.pair(device))
    wait_for(f"the page to pair as device {device}",
             lambda: (page_state(driver) or {}).get("device") == device and
             page_state(driver).get("connected"))


def percentile(values, q):
    values = sorted(values)
    return values[min(len(values) - 1, int(round(q / 100 * (len(values) - 1))))]


def wall_point(wall_box, u, v):
    x, y, w, h = wall_box
    return (x + u * w, y + v * h)


def case_drag(stack, artifacts, _args):
    driver = browser()
    try:
        open_paired(stack, driver, WEB_FIRST_DEVICE)
        status = driver.find_element(By.ID, "status").text
        if str(WEB_FIRST_DEVICE) not in status:
            fail(f"#status says {status!r}, not the paired device {WEB_FIRST_DEVICE}")
        wall = box(driver, "wall")
        if wall[2] < 100 or wall[3] < 50:
            fail(f"the miniature #wall is {wall[2]}x{wall[3]} CSS pixels on a phone")
        # The miniature covers exactly the wall: its box has the wall's aspect (3 x 320 by 3 x 240
        # pixels and no bezels on the demo wall).
        if abs(wall[2] / wall[3] - 960 / 720) > 0.02:
            fail(f"#wall is {wall[2]}x{wall[3]}, not the wall's 4:3")
        # Wait for the thumbnail to arrive before the screenshot.
        time.sleep(0.5)
        path = [wall_point(wall, 0.2 + 0.6 * i / 40, 0.3 + 0.4 * i / 40) for i in range(41)]
        drag(driver, path)
        d = stack.wait_for_gaze(WEB_FIRST_DEVICE, (0.8, 0.7), "stated's gaze at the dragged position")
        state = stack.state()
        if state["drivers"]["gaze"] != WEB_FIRST_DEVICE:
            fail(f"the phone does not drive the gaze: drivers {state['drivers']}")
        latencies = page_state(driver)["latencies_ms"]
        if len(latencies) < 10:
            fail(f"the page measured {len(latencies)} page-to-snapshot latencies of 40 moves")
        p50 = statistics.median(latencies)
        print(f"drag: stated's gaze ({d['packet']['gaze_x']:.3f}, {d['packet']['gaze_y']:.3f}), "
              f"page-to-snapshot p50 {p50:.1f} ms over {len(latencies)} moves")
        if p50 >= 100:
            fail(f"page-to-snapshot p50 {p50:.1f} ms, not within 100 ms")
        driver.save_screenshot(os.path.join(artifacts, "web_handheld_drag.png"))
    finally:
        driver.quit()


def case_handles(stack, artifacts, _args):
    driver = browser()
    try:
        open_paired(stack, driver, WEB_FIRST_DEVICE)
        # A first touch so that stated holds the phone's axes.
        drag(driver, [wall_point(box(driver, "wall"), 0.5, 0.5)] * 2)
        before = wait_for("the phone's first state", lambda: stack.device(WEB_FIRST_DEVICE))
        axes = [tuple(round(a[k], 4) for k in ("x", "y")) for a in before["packet"]["axes"]]
        for handle in ("handle-x", "handle-y", "handle-z"):
            x, y, w, h = box(driver, handle)
            if w <= 0 or h <= 0:
                fail(f"#{handle} is not shown")
            cx, cy = x + w / 2, y + h / 2
            drag(driver, [(cx + 3 * i, cy - 2 * i) for i in range(15)])

            def turned():
                d = stack.device(WEB_FIRST_DEVICE)
                now = [tuple(round(a[k], 4) for k in ("x", "y")) for a in d["packet"]["axes"]]
                return now if now != axes else None
            now = wait_for(f"stated's axes to turn after dragging #{handle}", turned, timeout_s=5)
            print(f"{handle}: axes {axes} -> {now}")
            axes = now
        driver.save_screenshot(os.path.join(artifacts, "web_handheld_handles.png"))
    finally:
        driver.quit()


def case_wrong_token(stack, artifacts, _args):
    driver = browser()
    try:
        url = stack.pair(WEB_FIRST_DEVICE)
        base, token = url.split("#t=", 1)
        wrong = token[:-2] + ("AA" if not token.endswith("AA") else "BB")
        driver.get(f"{base}#t={wrong}")
        status = wait_for("the page to say it was refused", lambda: (
            lambda t: t if "refused" in t.lower() else None)(
                driver.find_element(By.ID, "status").text))
        print(f"wrong token: #status {status!r}")
        if (page_state(driver) or {}).get("connected"):
            fail("a page with a wrong token is connected")
        wall = box(driver, "wall")
        drag(driver, [wall_point(wall, 0.1, 0.1), wall_point(wall, 0.9, 0.9)])
        time.sleep(0.5)
        if stack.device(WEB_FIRST_DEVICE) is not None:
            fail("stated has the device of a refused page")
        if stack.stats()["packets_received"] != 0:
            fail("stated received packets from a refused page")
        refused = wait_for("webd to count the refusal", lambda: stack.metric(
            "metawall_webd_pairings_refused_total", '{reason="bad_signature"}'), timeout_s=2)
        print(f"wrong token: webd counted {refused:.0f} refused pairing(s)")
        driver.save_screenshot(os.path.join(artifacts, "web_handheld_refused.png"))
    finally:
        driver.quit()


def case_phones(stack, artifacts, args):
    """8 pages side by side in one window, as iframes, all paired and sending at once."""
    n, moves = WEB_PHONES, args.moves or 30
    cols, cell_w, cell_h = 4, 390, 420
    driver = browser(cols * cell_w, (n // cols) * cell_h)
    try:
        frames = "".join(
            f'<iframe id="p{i}" src="{stack.pair(WEB_FIRST_DEVICE + i)}" '
            f'style="position:absolute;left:{(i % cols) * cell_w}px;top:{(i // cols) * cell_h}px;'
            f'width:{cell_w}px;height:{cell_h}px;border:0"></iframe>' for i in range(n))
        driver.get("data:text/html," + urllib.request.quote(
            f"<html><body style='margin:0'>{frames}</body></html>"))
        walls = []
        for i in range(n):
            frame = driver.find_element(By.ID, f"p{i}")
            fx, fy = frame.rect["x"], frame.rect["y"]
            driver.switch_to.frame(frame)
            wait_for(f"phone {i} to pair", lambda: (page_state(driver) or {}).get("connected"))
            x, y, w, h = box(driver, "wall")
            walls.append((fx + x, fy + y, w, h))
            driver.switch_to.default_content()
        # Phone i's finger ends at (0.1 + 0.1 i, 0.9 - 0.1 i). A touch sequence belongs to the
        # frame where it starts, so each tick gives each phone a short drag of its own, in turn.
        def point(i, k):
            t = k / (moves - 1)
            return wall_point(walls[i], 0.5 + t * (0.1 * i - 0.4), 0.5 + t * (0.4 - 0.1 * i))
        started = time.monotonic()
        for k in range(1, moves):
            for i in range(n):
                touch(driver, "touchStart", [point(i, k - 1)])
                touch(driver, "touchMove", [point(i, k)])
                touch(driver, "touchEnd", [])
        seconds = time.monotonic() - started
        for i in range(n):
            stack.wait_for_gaze(WEB_FIRST_DEVICE + i, (0.1 + 0.1 * i, 0.9 - 0.1 * i),
                                f"phone {i}'s last update in stated")
        sent = []
        for i in range(n):
            driver.switch_to.frame(driver.find_element(By.ID, f"p{i}"))
            sent.append(page_state(driver)["sent"])
            driver.switch_to.default_content()
        stats = stack.stats()
        print(f"phones: {n} phones, {moves - 1} drags each in {seconds:.1f} s, gaze messages sent "
              f"per phone {sent}; stated received "
              f"{stats['packets_received']} packets, accepted {stats['packets_accepted']}, "
              f"dropped {stats['dropped']}")
        if stats["dropped"] or stats["packets_accepted"] != stats["packets_received"]:
            fail(f"stated dropped updates: {stats}")
        dropped = stack.metric("metawall_webd_messages_dropped_total", '{reason="rate"}')
        if dropped:
            fail(f"webd dropped {dropped:.0f} of the phones' messages over its rate limit")
        if min(sent) < moves / 4:
            fail(f"a phone sent only {min(sent)} updates of {moves} moves")
        driver.save_screenshot(os.path.join(artifacts, "web_handheld_phones.png"))
        if args.json:
            with open(args.json, "w") as f:
                json.dump({"phones": n, "moves": moves, "seconds": seconds, "sent_per_phone": sent,
                           "stated": stats}, f, indent=2)
    finally:
        driver.quit()


def case_latency(stack, artifacts, args):
    moves = args.moves or 1000
    driver = browser()
    try:
        open_paired(stack, driver, WEB_FIRST_DEVICE)
        wall = box(driver, "wall")
        # A slow figure of eight over the miniature, one move per 60 Hz frame.
        path = [wall_point(wall, 0.5 + 0.4 * math.sin(k / 50),
                           0.5 + 0.3 * math.sin(k / 25)) for k in range(moves)]
        drag(driver, path)
        time.sleep(0.5)
        page = page_state(driver)
        lat = page["latencies_ms"]
        result = {"moves": moves, "sent": page["sent"], "measured": len(lat),
                  "p50_ms": statistics.median(lat), "p95_ms": percentile(lat, 95),
                  "max_ms": max(lat)}
        print(f"latency: {json.dumps(result)}")
        if args.json:
            with open(args.json, "w") as f:
                json.dump(result, f, indent=2)
        if len(lat) < moves / 4:
            fail(f"only {len(lat)} latencies measured over {moves} moves")
    finally:
        driver.quit()


def grab_window(display, title):
    """The pixels of the top-level window named `title` as rows of (r, g, b), or None."""
    from Xlib import X
    root = display.screen().root
    for w in root.query_tree().children:
        try:
            name = w.get_wm_name()
        except Exception:  # a window that went away meanwhile
            continue
        if name != title:
            continue
        g = w.get_geometry()
        raw = w.get_image(0, 0, g.width, g.height, X.ZPixmap, 0xFFFFFFFF).data
        # 24-bit depth, 32 bits a pixel: B, G, R, X in memory.
        return [[(raw[4 * (y * g.width + x) + 2], raw[4 * (y * g.width + x) + 1],
                  raw[4 * (y * g.width + x)]) for x in range(g.width)] for y in range(g.height)]
    return None


def marker_centres(image):
    """The centres of the overlay's gaze markers (magenta, 255, 0, 255) in window pixels: the
    magenta pixels grouped by nearness (a marker's arms are 19 pixels across), each group of at
    least 20 pixels one marker, left to right."""
    groups = []
    for y, row in enumerate(image):
        for x, p in enumerate(row):
            if p != (255, 0, 255):
                continue
            for g in groups:
                if abs(g[0][0] / len(g[1]) - x) <= 20 and abs(g[0][1] / len(g[1]) - y) <= 20:
                    g[0][0] += x
                    g[0][1] += y
                    g[1].append((x, y))
                    break
            else:
                groups.append([[x, y], [(x, y)]])
    return sorted((g[0][0] / len(g[1]), g[0][1] / len(g[1])) for g in groups if len(g[1]) >= 20)


def marker_centre(image):
    """The centre of the overlay's one gaze marker in window pixels, or None."""
    centres = marker_centres(image)
    return centres[0] if len(centres) == 1 else None


def case_live(bin_dir, source_dir, work, artifacts, viewers=1):
    """The live wall steered by the page it prints; with viewers=2, a wall of max_viewers 2 and a
    second phone paired with metawall-ctl, each phone's drag a fovea of its own in the window."""
    from Xlib import display as xdisplay
    wall_file = os.path.join(source_dir, "deploy/walls/demo-3x3.textproto")
    if viewers > 1:
        with open(wall_file) as f:
            text = f.read()
        wall_file = os.path.join(work, "demo-viewers.textproto")
        with open(wall_file, "w") as f:
            f.write(text + f"max_viewers: {viewers}\n")
    dataset = os.path.join(work, "dataset")
    subprocess.run([os.path.join(bin_dir, "metawall-prep"), "--wall", wall_file, "--out", dataset,
                    "--synthetic", "skeleton", "--triangles", "20000", "--quiet"], check=True,
                   timeout=120)
    procs = []
    try:
        read_fd, write_fd = os.pipe()
        procs.append(subprocess.Popen(["/usr/bin/Xvfb", "-displayfd", str(write_fd), "-nolisten",
                                       "tcp", "-screen", "0", "1280x800x24"], pass_fds=[write_fd],
                                      stderr=subprocess.DEVNULL))
        os.close(write_fd)
        with os.fdopen(read_fd) as f:
            display_name = ":" + f.readline().strip()
        env = dict(os.environ, DISPLAY=display_name, SDL_VIDEODRIVER="x11")
        out = os.path.join(work, "out")
        launch = subprocess.Popen(
            [os.path.join(bin_dir, "metawall-launch"), "--live", "--overlay", "--wall", wall_file,
             "--dataset", dataset, "--out", out, "--web-listen", "127.0.0.1:0", "--no-progress"],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        procs.append(launch)
        page_url, lines = None, []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = launch.stdout.readline()
            if not line:
                fail("metawall-launch --live ended before it was ready:\n" + "".join(lines))
            lines.append(line)
            m = re.match(r"^handheld page: (\S+)$", line.strip())
            if m:
                page_url = m.group(1)
            if line.startswith("state: "):
                break
        if not page_url:
            fail("metawall-launch --live printed no 'handheld page:' line:\n" + "".join(lines))
        print(f"live: {page_url}")
        x = xdisplay.Display(display_name)
        title = "metawall compositor 0"
        image = wait_for("the wall's window with the gaze marker at the centre", lambda: (
            lambda im: im if im and marker_centre(im) else None)(grab_window(x, title)),
            timeout_s=20, period_s=0.1)
        print(f"live: window {len(image[0])}x{len(image)}, marker at {marker_centre(image)}")
        if viewers > 1:
            live_viewers(bin_dir, out, page_url, x, title, artifacts)
        else:
            live_phone(page_url, x, title, image, artifacts)
        launch.send_signal(signal.SIGINT)
        try:
            code = launch.wait(timeout=10)
        except subprocess.TimeoutExpired:
            fail("metawall-launch --live did not end within 10 s of SIGINT")
        if code != 130:
            fail(f"metawall-launch --live exited {code} after SIGINT, not 130")
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.kill()
                p.wait()


def live_phone(page_url, x, title, image, artifacts):
    """The page the live wall printed: a drag moves the window's gaze marker to its end."""
    driver = browser()
    try:
        driver.get(page_url)
        wait_for("the page to pair", lambda: (page_state(driver) or {}).get("connected"))
        wall = box(driver, "wall")
        drag(driver, [wall_point(wall, 0.5 + 0.25 * i / 20, 0.5 + 0.2 * i / 20)
                      for i in range(21)])
        want = (0.75 * len(image[0]), 0.7 * len(image))

        def moved():
            im = grab_window(x, title)
            c = im and marker_centre(im)
            return im if c and abs(c[0] - want[0]) <= 3 and abs(c[1] - want[1]) <= 3 else None
        image = wait_for(f"the window's gaze marker at {want}", moved, timeout_s=10,
                         period_s=0.1)
        print(f"live: after the drag the marker is at {marker_centre(image)}")
        time.sleep(1.0)  # the page's thumbnail catches up
        driver.save_screenshot(os.path.join(artifacts, "web_handheld_live_page.png"))
    finally:
        driver.quit()
    import numpy
    import matplotlib.image
    matplotlib.image.imsave(os.path.join(artifacts, "web_handheld_live_window.png"),
                            numpy.array(image, dtype=numpy.uint8))


def live_viewers(bin_dir, out, page_url, x, title, artifacts):
    """Two phones on a live wall of max_viewers 2: the page it printed and one paired with
    metawall-ctl; each drags to its own point, and the window shows a marker at each."""
    base = page_url.split("#")[0].rstrip("/")
    r = subprocess.run([os.path.join(bin_dir, "metawall-ctl"), "--wall",
                        os.path.join(out, "wall.textproto"), "--stream-key",
                        os.path.join(out, "stream.key"), "pair", "--device", "101", "--url", base],
                       capture_output=True, text=True, timeout=20)
    m = re.search(r"^handheld page: (\S+)$", r.stdout, re.M)
    if r.returncode != 0 or not m:
        fail(f"metawall-ctl pair for the second phone: {r.returncode} {r.stdout} {r.stderr}")
    phones = [browser(), browser()]
    try:
        targets = [(0.4, 0.4), (0.6, 0.58)]  # on the model, the foveae overlapping
        for driver, url, (u, v) in zip(phones, [page_url, m.group(1)], targets):
            driver.get(url)
            wait_for("a page to pair", lambda: (page_state(driver) or {}).get("connected"))
            wall = box(driver, "wall")
            drag(driver, [wall_point(wall, 0.5 + (u - 0.5) * i / 20, 0.5 + (v - 0.5) * i / 20)
                          for i in range(21)])
        image = grab_window(x, title)
        want = [(u * len(image[0]), v * len(image)) for u, v in targets]

        def both():
            im = grab_window(x, title)
            c = im and marker_centres(im)
            return im if c and len(c) == 2 and all(
                abs(a[0] - b[0]) <= 3 and abs(a[1] - b[1]) <= 3 for a, b in zip(c, want)) else None
        image = wait_for(f"a gaze marker at each of {want}", both, timeout_s=15, period_s=0.1)
        print(f"live, two viewers: markers at {marker_centres(image)}")
        import numpy
        import matplotlib.image
        matplotlib.image.imsave(os.path.join(artifacts, "web_handheld_live_two_viewers.png"),
                                numpy.array(image, dtype=numpy.uint8))
    finally:
        for driver in phones:
            driver.quit()


CASES = {"drag": case_drag, "handles": case_handles, "wrong-token": case_wrong_token,
         "phones": case_phones, "latency": case_latency}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bin-dir", required=True)
    parser.add_argument("--source-dir", required=True)
    parser.add_argument("--artifacts", required=True)
    parser.add_argument("--json")
    parser.add_argument("--moves", type=int)
    parser.add_argument("case", choices=sorted(list(CASES) + ["live", "live-viewers"]))
    args = parser.parse_args()
    os.makedirs(args.artifacts, exist_ok=True)
    work = tempfile.mkdtemp(prefix="metawall-web-")
    if args.case in ("live", "live-viewers"):
        case_live(args.bin_dir, args.source_dir, work, args.artifacts,
                  viewers=2 if args.case == "live-viewers" else 1)
        shutil.rmtree(work, ignore_errors=True)
        print(f"{args.case}: ok")
        return
    stack = Stack(args.bin_dir, work)
    try:
        stack.up(args.source_dir)
        CASES[args.case](stack, args.artifacts, args)
        stack.check_alive()
    finally:
        stack.stop()
    shutil.rmtree(work, ignore_errors=True)
    print(f"{args.case}: ok")


if __name__ == "__main__":
    main()
