#!/usr/bin/python3
"""Drives the live view in a real browser (Debian's chromium + chromedriver, python3-selenium).

usage: browser.py URL OUT_DIR [link]

Opens the page headless, waits for #phase to show a task phase, samples #xi-v with the stamp of
the robot command it shows, takes screenshots until the robot's pixels (the base's fill colour,
inside the #world canvas) have moved, opens a second window on the same page and checks both
update, and prints what it saw as one JSON object on stdout. It judges nothing by the wall
clock: the caller compares with the recording.

With `link` (the stations apart): waits for #link to show the link's round trip, then takes
screenshots until the outline of the predicted robot (PREDICTED_STROKE in app.js) shows beside
the one last seen, and prints what it saw.
"""
import json
import os
import shutil
import struct
import sys
import tempfile
import time
import zlib

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait

PHASES = ["to the work table", "grasp", "to the place", "release", "done"]
ROBOT = (0x15, 0x65, 0xC0)  # the base's fill, ROBOT_FILL in app.js
PREDICTED = (0x8E, 0x24, 0xAA)  # the predicted base's outline, PREDICTED_STROKE in app.js


def png_pixels(data):
    """(width, height, rows of RGB tuples) of an 8-bit RGB/RGBA non-interlaced PNG."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, w = 8, b"", None
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            w, h, depth, ctype, _, _, interlace = struct.unpack(">IIBBBBB", body)
            assert depth == 8 and ctype in (2, 6) and interlace == 0, (depth, ctype, interlace)
            bpp = 3 if ctype == 2 else 4
        elif kind == b"IDAT":
            idat += body
    raw = zlib.decompress(idat)
    stride = w * bpp
    rows, prev, i = [], bytearray(stride), 0
    for _ in range(h):
        f, line = raw[i], bytearray(raw[i + 1:i + 1 + stride])
        i += 1 + stride
        for x in range(stride):
            a = line[x - bpp] if x >= bpp else 0
            b = prev[x]
            c = prev[x - bpp] if x >= bpp else 0
            if f == 1:
                line[x] = (line[x] + a) & 0xFF
            elif f == 2:
                line[x] = (line[x] + b) & 0xFF
            elif f == 3:
                line[x] = (line[x] + (a + b) // 2) & 0xFF
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[x] = (line[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 0xFF
        rows.append(line)
        prev = line
    return w, h, rows, bpp


def analyse(png, rect):
    """Within rect (x, y, w, h): the share of non-white pixels, the number of colours, and the
    centroid of the robot's pixels (None if there are none)."""
    w, h, rows, bpp = png_pixels(png)
    x0, y0 = max(0, int(rect["x"])), max(0, int(rect["y"]))
    x1, y1 = min(w, int(rect["x"] + rect["width"])), min(h, int(rect["y"] + rect["height"]))
    n = inked = 0
    colours = set()
    sx = sy = k = ahead = 0
    for y in range(y0, y1, 2):
        row = rows[y]
        for x in range(x0, x1, 2):
            r, g, b = row[x * bpp], row[x * bpp + 1], row[x * bpp + 2]
            n += 1
            if (r, g, b) != (255, 255, 255):
                inked += 1
            if len(colours) < 1000:
                colours.add((r, g, b))
            if abs(r - ROBOT[0]) <= 6 and abs(g - ROBOT[1]) <= 6 and abs(b - ROBOT[2]) <= 6:
                sx, sy, k = sx + x, sy + y, k + 1
            if abs(r - PREDICTED[0]) <= 6 and abs(g - PREDICTED[1]) <= 6 and abs(b - PREDICTED[2]) <= 6:
                ahead += 1
    return {
        "predicted_px": ahead,
        "inked": inked / max(1, n),
        "colours": len(colours),
        "robot_px": k,
        "robot": [sx / k, sy / k] if k else None,
    }


def link_view(driver, out, result):
    """The link's part of the page: #link and the predicted robot's outline."""
    wait = WebDriverWait(driver, 60)
    wait.until(lambda d: d.find_element(By.ID, "link").text.startswith("RTT"))
    el = driver.find_element(By.ID, "link")
    result["link"] = el.text
    result["link_rtt_ms"] = float(el.get_attribute("data-rtt-ms") or "nan")
    result["link_loss"] = float(el.get_attribute("data-loss") or "nan")
    result["link_picture_ms"] = float(el.get_attribute("data-picture-ms") or "nan")
    rect = driver.execute_script("const r = document.getElementById('world').getBoundingClientRect();"
                                 "return {x: r.x, y: r.y, width: r.width, height: r.height};")
    shots = []
    for _ in range(60):
        png = driver.get_screenshot_as_png()
        a = analyse(png, rect)
        shots.append({"predicted_px": a["predicted_px"], "robot_px": a["robot_px"], "status": driver.find_element(By.ID, "status").text})
        if a["predicted_px"] > 20:
            with open(os.path.join(out, "view-link.png"), "wb") as f:
                f.write(png)
            break
        time.sleep(1.0)
    result["shots"] = shots
    result["predicted_px"] = max(s["predicted_px"] for s in shots)


def main(url, out, mode=None):
    if not url.startswith(("http://127.0.0.1:", "http://localhost:")):
        sys.exit("only pages on this machine")
    profile = tempfile.mkdtemp(prefix="chromium-profile-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = "/usr/bin/chromium"
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--no-first-run", "--no-default-browser-check", "--window-size=1024,768",
                 "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
                 "--disable-backgrounding-occluded-windows", f"--user-data-dir={profile}"):
        opts.add_argument(flag)
    driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)
    result = {}
    try:
        driver.set_page_load_timeout(30)
        driver.execute_cdp_cmd("Emulation.setDeviceMetricsOverride",
                               {"width": 1024, "height": 768, "deviceScaleFactor": 1, "mobile": False})
        driver.get(url)
        wait = WebDriverWait(driver, 60)
        wait.until(lambda d: d.find_element(By.ID, "phase").text.split(" (")[0] in PHASES)
        result["phase"] = driver.find_element(By.ID, "phase").text
        if mode == "link":
            link_view(driver, out, result)
            result["console"] = [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]
            return result
        # the passivity meter fills once the haptic driver's stats arrive (10 Hz)
        wait.until(lambda d: d.find_element(By.ID, "pc-energy").text.endswith(")"))
        for key in ("clock", "status", "hand", "xi-h", "force", "mode", "guard", "pc-damping", "pc-gain", "pc-energy"):
            result[key] = driver.find_element(By.ID, key).text
        # #xi-v and the stamp of the robot command it shows, every 100 ms for 3 s: read in one
        # script turn, since two WebDriver calls may straddle a frame and pair a text with the
        # next command's stamp
        xi = []
        for _ in range(30):
            xi.append(driver.execute_script("const e = document.getElementById('xi-v');"
                                            "return [e.textContent, e.dataset.stampNs];"))
            time.sleep(0.1)
        result["xi_v"] = xi
        # screenshots until the robot has moved (the demo starts by driving to the table)
        rect = driver.execute_script("const r = document.getElementById('world').getBoundingClientRect();"
                                     "return {x: r.x, y: r.y, width: r.width, height: r.height};")
        result["world_rect"] = rect
        shots = []
        first = analyse(driver.get_screenshot_as_png(), rect)
        driver.save_screenshot(os.path.join(out, "view-1.png"))
        shots.append(first)
        moved = 0.0
        for i in range(10):
            time.sleep(2.0)
            png = driver.get_screenshot_as_png()
            a = analyse(png, rect)
            shots.append(a)
            if a["robot"] and first["robot"]:
                moved = ((a["robot"][0] - first["robot"][0]) ** 2 + (a["robot"][1] - first["robot"][1]) ** 2) ** 0.5
            if moved > 3.0:
                with open(os.path.join(out, "view-2.png"), "wb") as f:
                    f.write(png)
                break
        result["shots"] = shots
        result["robot_moved_px"] = moved
        # a second window on the same page: both go on updating
        frames = lambda: int(driver.execute_script("return Number(document.body.dataset.frames || 0)"))
        first_handle = driver.current_window_handle
        driver.switch_to.new_window("window")
        driver.get(url)
        wait.until(lambda d: d.find_element(By.ID, "phase").text.split(" (")[0] in PHASES)
        second_handle = driver.current_window_handle
        counts = {}
        for h in (first_handle, second_handle):
            driver.switch_to.window(h)
            counts[h] = [frames()]
        time.sleep(2.0)
        for h in (first_handle, second_handle):
            driver.switch_to.window(h)
            counts[h].append(frames())
        result["two_pages_frames"] = [counts[first_handle], counts[second_handle]]
        driver.switch_to.window(first_handle)
        lat = driver.find_element(By.ID, "latency")
        result["latency_text"] = lat.text
        result["latency_median_ms"] = float(lat.get_attribute("data-median-ms") or "nan")
        result["fps"] = int(driver.find_element(By.ID, "fps").get_attribute("data-fps") or 0)
        result["console"] = [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)
    return result


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1], sys.argv[2], sys.argv[3] if len(sys.argv) > 3 else None)))
