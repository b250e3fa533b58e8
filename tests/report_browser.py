"""The workflow's HTML report as a user sees it: Debian's headless Chromium driven by Selenium
through Debian's matching ChromeDriver.

``ensure_browser()`` installs chromium and chromium-driver (apt-get) and selenium (pip) when
missing (tests/installs.py) and raises BrowserUnavailable with the reason where it cannot, which
the test turns into a skip.  ``headless_chromium()`` starts a browser on a fresh profile that
opens no network connection of its own.
"""
from __future__ import annotations

import contextlib
import shutil
import tempfile

from installs import apt_install, pip_install

# as root Chromium runs only without its sandbox; the rest keep it off the network (this machine's
# is closed) and out of first-run and update work
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--window-size=1400,1000")


class BrowserUnavailable(RuntimeError):
    """This machine cannot run the headless browser; the message says why."""


def ensure_browser(install_timeout: float = 900.0) -> None:
    why = (apt_install(("chromium", "chromium-driver"), ("chromium", "chromedriver"), install_timeout)
           or pip_install("selenium", "selenium", install_timeout))
    if why:
        raise BrowserUnavailable(why)


@contextlib.contextmanager
def headless_chromium():
    """A Selenium driver of headless Chromium that keeps the page's console messages."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    with tempfile.TemporaryDirectory(prefix="chromium-profile-") as profile:
        options = webdriver.ChromeOptions()
        options.binary_location = shutil.which("chromium")
        for flag in (*CHROMIUM_FLAGS, f"--user-data-dir={profile}"):
            options.add_argument(flag)
        options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
        # the given driver: Selenium looks for none (Selenium Manager would download one)
        driver = webdriver.Chrome(options=options, service=Service(shutil.which("chromedriver")))
        try:
            yield driver
        finally:
            driver.quit()
