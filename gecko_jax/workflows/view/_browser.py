"""The live view rendered by a real headless browser: a PNG of the page exactly as a user sees it.

Needs Playwright's Python package and a Chromium executable (Debian's ``chromium``; Playwright's
own browser download is never used). Nothing here is needed to serve the view.
"""

from __future__ import annotations

import io
import os
import shutil
import time

import numpy as np

from ._cases import ViewError

#: Chromium as root on a machine with a closed network: no sandbox, no GPU (software WebGL), no
#: background connections (each would be refused), a fresh profile.
CHROMIUM_ARGS = (
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
)


def chromium_path() -> str | None:
    """``$GECKO_CHROMIUM``, else ``chromium`` on the PATH, else ``None``."""
    path = os.environ.get("GECKO_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    return path if path and os.path.exists(path) else None


def canvas_variance(png: bytes) -> float:
    """Pixel variance (0-255 gray levels) of a PNG: 0 for a blank canvas."""
    from PIL import Image

    return float(np.asarray(Image.open(io.BytesIO(png)).convert("L"), float).var())


def screenshot(url: str, path: str, *, size=(1280, 800), timeout_s: float = 60.0) -> str:
    """Load the view at ``url`` in headless Chromium, wait until its 3D canvas is drawn, write a PNG.

    Raises:
        ViewError: without Playwright or Chromium, or when the canvas stays blank for ``timeout_s``.
    """
    exe = chromium_path()
    if exe is None:
        raise ViewError("no chromium found: apt-get install chromium, or set GECKO_CHROMIUM to its path")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise ViewError("a browser screenshot needs Playwright: pip install playwright") from None
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, args=list(CHROMIUM_ARGS))
        try:
            page = browser.new_page(viewport={"width": size[0], "height": size[1]})
            page.goto(url)
            page.wait_for_selector("canvas", timeout=timeout_s * 1000)
            page.get_by_text("margin:").first.wait_for(timeout=timeout_s * 1000)
            deadline = time.time() + timeout_s
            while canvas_variance(page.locator("canvas").first.screenshot()) <= 10.0:
                if time.time() > deadline:
                    raise ViewError(f"the 3D canvas at {url} stayed blank for {timeout_s:.0f} s")
                time.sleep(0.5)
            time.sleep(1.0)  # the last meshes of the scene
            # The notice that WebGL runs in software (no GPU) covers part of the scene.
            for close in page.locator(".mantine-Notification-root button").all():
                close.click()
            time.sleep(0.5)
            page.screenshot(path=path)
        finally:
            browser.close()
    return path
