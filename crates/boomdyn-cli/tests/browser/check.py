"""Open boomdyn's report.html files in headless Chromium and check what a user would see.

For each report and each of two URL fragments (#t=0&paused, #t=2.5&scale=500&paused): no
console error or page error, no network request other than the file itself, the time readout
showing the fragment's time, and the arm drawn (pixels of the booms' colour in the drawing
area). Between the two frames the drawing must differ where the arm is. Screenshots are saved
for people to look at. Exits non-zero with every failure listed.
"""

import argparse
import pathlib
import sys
import tempfile

from playwright.sync_api import sync_playwright

CHROMIUM = "/usr/bin/chromium"
# Without the background-networking flags Chromium tries to reach Google's hosts at start.
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
]
FRAGMENTS = [("t0", "#t=0&paused", "t = 0.000 s"), ("t2.5", "#t=2.5&scale=500&paused", "t = 2.500 s")]
# The booms' colour in report.js (ARM = '#1565c0').
ARM = (0x15, 0x65, 0xC0)
CELL = 8  # pixels per cell of the arm mask

# Counts the arm-coloured pixels of the first drawing area and a coarse mask of where they are.
MEASURE = """([r, g, b, cell]) => {
  const canvas = document.querySelector('canvas.arm');
  if (!canvas) return null;
  const ctx = canvas.getContext('2d');
  const { width, height } = canvas;
  const pixels = ctx.getImageData(0, 0, width, height).data;
  const columns = Math.ceil(width / cell);
  const mask = new Uint8Array(columns * Math.ceil(height / cell));
  let count = 0;
  for (let y = 0; y < height; y++) {
    for (let x = 0; x < width; x++) {
      const i = 4 * (y * width + x);
      if (Math.abs(pixels[i] - r) + Math.abs(pixels[i + 1] - g) + Math.abs(pixels[i + 2] - b) < 60) {
        count++;
        mask[Math.floor(y / cell) * columns + Math.floor(x / cell)] = 1;
      }
    }
  }
  return { width, height, count, mask: Array.from(mask).join(''),
           resources: performance.getEntriesByType('resource').map((e) => e.name),
           readout: document.getElementById('time-readout').textContent };
}"""


def open_report(playwright, report, fragment, screenshot):
    """Load report#fragment in a fresh profile; returns (measurement, problems)."""
    problems = []
    requests = []
    with tempfile.TemporaryDirectory(prefix="boomdyn-chromium-") as profile:
        context = playwright.chromium.launch_persistent_context(
            profile,
            executable_path=CHROMIUM,
            headless=True,
            args=FLAGS,
            viewport={"width": 1280, "height": 900},
        )
        try:
            page = context.new_page()
            page.on("console", lambda m: m.type == "error" and problems.append(f"console error: {m.text}"))
            page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
            page.on("request", lambda r: requests.append(r.url))
            url = report.as_uri() + fragment
            page.goto(url, wait_until="load")
            page.wait_for_function("Number(document.documentElement.dataset.frames || 0) > 0", timeout=15000)
            measured = page.evaluate(MEASURE, [*ARM, CELL])
            page.screenshot(path=str(screenshot))
        finally:
            context.close()
    own = report.as_uri()
    for r in requests:
        if r.split("#")[0] != own:
            problems.append(f"network request: {r}")
    if measured is None:
        problems.append("no canvas.arm drawing area")
    else:
        for r in measured["resources"]:
            problems.append(f"resource loaded: {r}")
    return measured, problems


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--screenshots", type=pathlib.Path, required=True)
    parser.add_argument("reports", nargs="+", type=pathlib.Path)
    args = parser.parse_args()
    failures = []
    with sync_playwright() as playwright:
        for report in args.reports:
            report = report.resolve()
            if not report.is_file():
                failures.append(f"{report}: missing")
                continue
            name = report.parent.name
            frames = []
            for label, fragment, readout in FRAGMENTS:
                shot = args.screenshots / f"{name}-{label}.png"
                measured, problems = open_report(playwright, report, fragment, shot)
                failures += [f"{name}{fragment}: {p}" for p in problems]
                if measured is None:
                    continue
                if not measured["readout"].startswith(readout):
                    failures.append(f"{name}{fragment}: time readout {measured['readout']!r}, expected {readout!r}")
                area = measured["width"] * measured["height"]
                # The booms are 5 px wide lines some 16 m long at a few tens of px per metre.
                if measured["count"] < 2000:
                    failures.append(f"{name}{fragment}: only {measured['count']} arm-coloured pixels of {area}")
                print(f"{name}{fragment}: {measured['count']} arm-coloured pixels of {area}; screenshot {shot}")
                frames.append(measured["mask"])
            if len(frames) == 2:
                a, b = frames
                arm = sum(1 for x, y in zip(a, b) if x == "1" or y == "1")
                changed = sum(1 for x, y in zip(a, b) if x != y)
                print(f"{name}: {changed} of {arm} arm cells ({CELL}x{CELL} px) differ between the frames")
                if changed < max(10, 0.05 * arm):
                    failures.append(f"{name}: the two frames differ in only {changed} of {arm} arm cells")
    for f in failures:
        print(f"FAIL {f}", file=sys.stderr)
    if failures:
        sys.exit(1)
    print("browser test: all checks passed")


if __name__ == "__main__":
    main()
