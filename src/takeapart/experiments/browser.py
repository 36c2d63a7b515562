"""Headless Chromium for looking at our HTML replays: the browser test and the screenshot script.

Debian's `chromium` and `chromium-driver` packages (`/usr/bin/chromium`, `/usr/bin/chromedriver`).
The driver is given by path, so that Selenium Manager never goes to the network, and the browser
is kept off it too (no background networking, component updates, sync). There is no GPU: WebGL
comes from SwiftShader, Chromium's CPU implementation. Chromium 150 still falls back to it under
`--disable-gpu` but warns that the automatic fallback is deprecated;
`--enable-unsafe-swiftshader` asks for it explicitly (and silences the warning).
"""

from __future__ import annotations

import os
from pathlib import Path

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
WINDOW = (1280, 800)

CHROMIUM_FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-default-apps",
    "--disable-dev-shm-usage",
)


def browser_missing() -> str | None:
    """Why headless Chromium cannot run here, or None when it can."""
    missing = [str(p) for p in (CHROMIUM, CHROMEDRIVER) if not os.access(p, os.X_OK)]
    if missing:
        return f"{' and '.join(missing)} missing (apt-get install -y chromium chromium-driver)"
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install selenium)"
    return None


def headless_chromium(
    user_data_dir: str | os.PathLike[str], window=WINDOW, extra_args: tuple[str, ...] = ()
):
    """A Selenium Chrome driver on Debian's headless Chromium, with browser console logs on.

    `user_data_dir` should be a fresh, empty folder (a profile of its own per driver);
    `extra_args` are further Chromium flags (e.g. `--disable-3d-apis` to test without WebGL).
    Read the console with `driver.get_log("browser")`; quit the driver when done.
    """
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={Path(user_data_dir).resolve()}")
    options.add_argument(f"--window-size={window[0]},{window[1]}")
    for flag in extra_args:
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    service = Service(executable_path=str(CHROMEDRIVER))
    driver = webdriver.Chrome(service=service, options=options)
    try:
        # --window-size is the window's outer size; make the page's viewport exactly `window`
        driver.execute_cdp_cmd(
            "Emulation.setDeviceMetricsOverride",
            {"width": window[0], "height": window[1], "deviceScaleFactor": 1, "mobile": False},
        )
    except BaseException:
        driver.quit()
        raise
    return driver
