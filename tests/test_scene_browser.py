"""The exported scene in a real browser: headless Chromium opens it from file:// and takes screenshots.

Pixels are classified by colour: the default hand is skin-coloured (red above blue), the rod
green, meshcat's background a sky-to-navy gradient (blue above red everywhere). Chromium draws
WebGL with its software renderer (SwiftShader), so no GPU is needed.

Skips, saying why, only where Chromium is not installed; with PROSTHAND_REQUIRE_BROWSER=1
(set by ``.ci/run`` once it has installed Chromium) a missing browser fails instead.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from prosthand.visualization import export_scene

from test_scene import closing_motion

pytestmark = pytest.mark.browser

CHROMIUM = Path("/usr/bin/chromium")  # Debian's package
WIDTH, HEIGHT = 800, 600
GUI_ROWS = 24  # meshcat's "Open Controls" bar along the top edge


def chromium() -> str:
    found = str(CHROMIUM) if CHROMIUM.is_file() else shutil.which("chromium")
    if found is None:
        reason = f"Chromium is not installed ({CHROMIUM}; Debian: apt-get install chromium, as .ci/run does)"
        if os.environ.get("PROSTHAND_REQUIRE_BROWSER"):
            pytest.fail(reason + ", and PROSTHAND_REQUIRE_BROWSER is set")
        pytest.skip(reason)
    return found


def screenshot(page: Path, folder: Path, fragment: str = "") -> tuple[np.ndarray, str]:
    """(HEIGHT, WIDTH, 3) RGB in [0, 1] of `page` opened from file:// (with `fragment`), and the browser's log."""
    png = folder / f"{page.stem}{fragment.replace('#', '_').replace('=', '')}.png"
    profile = folder / f"profile-{png.stem}"
    command = [chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
               "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run", "--disable-background-networking",
               "--disable-component-update", "--disable-sync", f"--user-data-dir={profile}",
               f"--window-size={WIDTH},{HEIGHT}", "--virtual-time-budget=4000", "--enable-logging=stderr", "--v=0",
               f"--screenshot={png}", page.resolve().as_uri() + fragment]
    done = subprocess.run(command, capture_output=True, text=True, timeout=180)
    assert png.is_file(), f"Chromium wrote no screenshot (exit {done.returncode}):\n{done.stderr[-3000:]}"
    image = matplotlib.image.imread(png)[..., :3]
    assert image.shape == (HEIGHT, WIDTH, 3)
    return image, done.stderr


def skin(image: np.ndarray) -> np.ndarray:
    """Boolean mask of the default hand's pixels (URDF colours 0.80 0.72 0.62 and 0.93 0.80 0.69, shaded)."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    mask = (r - b > 0.08) & (r > 0.3)
    mask[:GUI_ROWS] = False
    return mask


def green(image: np.ndarray) -> np.ndarray:
    """Boolean mask of the rod's pixels (rgba 0.30 0.55 0.35, shaded)."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return (g - r > 0.08) & (g - b > 0.05)


def centroid(mask: np.ndarray) -> np.ndarray:
    rows, cols = np.nonzero(mask)
    return np.array([cols.mean(), rows.mean()])  # x to the right, y down, pixels


def page_problems(log: str) -> list[str]:
    """Console lines of a blocked request or a script error."""
    signs = ("Content Security Policy", "Uncaught", "Failed to load", "net::ERR_")
    return [line for line in log.splitlines() if "CONSOLE" in line and any(s in line for s in signs)]


@pytest.fixture(scope="module")
def static_shot(tmp_path_factory, hand):
    folder = tmp_path_factory.mktemp("browser")
    page = export_scene(hand, folder / "static.html")
    return page, *screenshot(page, folder)


def test_static_hand_and_rod_fill_the_frame(static_shot):
    _, image, _ = static_shot
    hand, rod = skin(image), green(image)
    assert 0.05 < hand.mean() < 0.6, f"hand covers {hand.mean():.1%} of the frame"
    assert rod.mean() > 0.003, f"rod covers {rod.mean():.2%} of the frame"
    x, y = centroid(hand | rod)
    assert abs(x - WIDTH / 2) < WIDTH / 6 and abs(y - HEIGHT / 2) < HEIGHT / 6, f"scene centred at {x:.0f}, {y:.0f}"
    middle = hand[HEIGHT // 3:2 * HEIGHT // 3, WIDTH // 3:2 * WIDTH // 3]
    assert middle.mean() > 0.1, "the hand should be in the middle of the frame"
    # at q = 0 the straight fingers run along X, across the screen
    rows, cols = np.nonzero(hand)
    assert np.ptp(cols) > 1.5 * np.ptp(rows)
    assert len(np.unique((image * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 500  # shaded, not flat


def test_page_makes_no_request(static_shot, tmp_path):
    """No request blocked by the page's Content-Security-Policy and no script error: the page
    asked for nothing. The same log catches an injected request (the check can fail)."""
    page, _, log = static_shot
    assert page_problems(log) == []
    tampered = tmp_path / "tampered.html"
    tampered.write_text(page.read_text(encoding="utf-8").replace(
        "window.viewer = viewer;", 'window.viewer = viewer; fetch("https://example.invalid/x").catch(function () {});', 1),
        encoding="utf-8")
    _, tampered_log = screenshot(tampered, tmp_path)
    assert any("example.invalid" in line for line in page_problems(tampered_log))


def test_animation_start_and_end_differ(tmp_path, hand):
    """The same page opened at #t=0 and #t=end: the fingers have curled up (toward +Z)."""
    t, q = closing_motion(hand)
    page = export_scene(hand, tmp_path / "motion.html", trajectory=(t, q))
    start, log = screenshot(page, tmp_path, "#t=0")
    end, _ = screenshot(page, tmp_path, "#t=end")
    assert page_problems(log) == []
    before, after = skin(start), skin(end)
    assert before.mean() > 0.03 and after.mean() > 0.03
    assert (before ^ after).mean() > 0.03, "start and end frames should differ"
    rise = centroid(before)[1] - centroid(after)[1]
    assert rise > 10, f"the hand's pixels should move up as the fingers curl, moved {rise:.0f} px"
    rows, cols = np.nonzero(before)
    rows_end, cols_end = np.nonzero(after)
    assert np.ptp(rows_end) / np.ptp(cols_end) > 1.3 * np.ptp(rows) / np.ptp(cols)  # taller once curled


def test_allegro_meshes_render(tmp_path, allegro):
    image, log = screenshot(export_scene(allegro, tmp_path / "allegro.html"), tmp_path)
    assert page_problems(log) == []
    r, b = image[..., 0], image[..., 2]
    robot = b - r < 0.1  # greys (its STL meshes), where the background is clearly blue
    robot[:GUI_ROWS] = False
    assert 0.03 < robot.mean() < 0.6, f"the Allegro hand covers {robot.mean():.1%} of the frame"
    x, y = centroid(robot)
    assert abs(x - WIDTH / 2) < WIDTH / 6 and abs(y - HEIGHT / 2) < HEIGHT / 6
