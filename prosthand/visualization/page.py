"""One self-contained HTML page: meshcat's viewer script inlined and the scene's commands replayed.

This is what meshcat's own static export (``Visualizer.static_html()``) produces, without the
server it needs: the page inlines the installed meshcat package's ``main.min.js`` and feeds
each msgpack command to ``viewer.handle_command_bytearray``, decoded from base64 in place
(no ``fetch``, not even of ``data:`` URLs). A Content-Security-Policy forbids the page any
network access, so it works opened from ``file://``, offline, and cannot phone home.

The page reads its URL fragment: ``#t=SECONDS`` (or ``#t=end``) shows the animation paused at
that time (seconds from the trajectory's start, clamped to its span); without it the
animation plays once on opening. The controls (top right, "Open Controls", then
Animations > default) play, pause and scrub it. ``window.viewer`` is the meshcat viewer.
"""

from __future__ import annotations

import base64
import html
import json
import re
from pathlib import Path

import meshcat

from ..errors import OutputError

__all__ = ["viewer_script_path", "static_page"]

# No network of any kind; inline scripts and styles only (meshcat's GUI styles itself inline;
# three.js builds textures from canvases and data, hence data: and blob: images).
_CSP = ("default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; "
        "img-src data: blob:; worker-src blob:")

_REPLAY = """
(function () {
  "use strict";
  var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  window.viewer = viewer;
  var commands = %(commands)s;
  var cameraTarget = %(target)s;
  commands.forEach(function (encoded) {
    var text = atob(encoded), bytes = new Uint8Array(text.length);
    for (var i = 0; i < text.length; i++) { bytes[i] = text.charCodeAt(i); }
    viewer.handle_command_bytearray(bytes);
  });
  viewer.controls.target.set(cameraTarget[0], cameraTarget[1], cameraTarget[2]);
  viewer.controls.update();
  // #t=SECONDS or #t=end: show the animation paused at that time.
  function seekFromFragment() {
    var match = /(?:^#|&)t=([^&]*)/.exec(window.location.hash);
    var animator = viewer.animator;
    if (!match || animator.actions.length === 0) { return; }
    var time = match[1] === "end" ? animator.duration : parseFloat(match[1]);
    if (!isFinite(time)) { return; }
    time = Math.max(0, Math.min(animator.duration, time));
    animator.pause();
    animator.seek(time);
    animator.display_progress(time);
  }
  seekFromFragment();
  window.addEventListener("hashchange", seekFromFragment);
})();
"""

_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="%(csp)s">
<title>%(title)s</title>
<style>body { margin: 0; } #meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>
%(viewer)s
</script>
<script>%(replay)s</script>
</body>
</html>
"""


def viewer_script_path() -> Path:
    """meshcat's bundled viewer script (``viewer/dist/main.min.js`` of the installed package)."""
    return Path(meshcat.viewer_assets_path()) / "dist" / "main.min.js"


def static_page(title: str, messages: list[bytes], camera_target: list[float]) -> str:
    """The HTML page that shows the scene.

    Args:
        title: The page title (plain text).
        messages: meshcat msgpack command messages, in order.
        camera_target: (3,) point the camera orbits about, in three.js world coordinates.

    Raises:
        OutputError: meshcat's viewer script is missing from the installation.
    """
    path = viewer_script_path()
    try:
        viewer = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"cannot build the scene: meshcat's viewer script {path} cannot be read "
                          f"({exc.strerror or exc}); reinstall meshcat") from None
    viewer = re.sub(r"</(script)", r"<\\/\1", viewer, flags=re.IGNORECASE)  # would end the inline script
    encoded = json.dumps([base64.b64encode(m).decode("ascii") for m in messages], separators=(",", ":"))
    return _PAGE % {"csp": _CSP, "title": html.escape(title), "viewer": viewer,
                    "replay": _REPLAY % {"commands": encoded, "target": json.dumps([float(c) for c in camera_target])}}
