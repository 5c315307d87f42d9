"""Headless Chromium for the report tests: load a page offline, return its DOM after scripts ran
and every error the page raised (console.error/warn, uncaught exceptions, rejected promises,
failed resource loads).

A copy of the page gets a small hook script as the first child of <head>; the hook records the
problems and writes them as JSON into ``<html data-nms-problems>`` after the load event, and
``--dump-dom`` returns the DOM. Chromium's own console log on stderr (``--enable-logging``)
is collected as well, so a message the hook misses still counts.
"""
from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

CANDIDATES = ("/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--host-resolver-rules=MAP * ~NOTFOUND"]  # no network, whatever the page asks for

HOOK = """<script>(function(){var P=[];window.__nmsProblems=P;
function rec(kind,msg){P.push({kind:kind,message:String(msg)});}
window.addEventListener('error',function(e){var t=e.target;
 if(t&&t!==window&&(t.src||t.href)){rec('resource','failed to load '+(t.src||t.href));}
 else{rec('exception',e.message+' at line '+e.lineno);}},true);
window.addEventListener('unhandledrejection',function(e){rec('rejection',e.reason);});
['error','warn'].forEach(function(level){var orig=console[level];console[level]=function(){
 rec('console.'+level,Array.prototype.join.call(arguments,' '));return orig.apply(console,arguments);};});
window.addEventListener('load',function(){setTimeout(function(){
 document.documentElement.setAttribute('data-nms-problems',JSON.stringify(P));},50);});})();</script>"""


def chromium() -> str:
    """Path of a Chromium binary, or skip the test with the reason."""
    for c in CANDIDATES:
        if Path(c).is_file():
            return c
    found = shutil.which("chromium")
    if found:
        return found
    pytest.skip("headless Chromium not installed (Debian package 'chromium'; .ci/install-system-packages.sh "
                "installs it)")


def load(page: Path, tmp: Path, timeout: float = 600.0):
    """Open ``page`` in headless Chromium; return (dom text, list of problems)."""
    exe = chromium()
    tmp.mkdir(parents=True, exist_ok=True)
    text = Path(page).read_text(encoding="utf-8")
    m = re.search(r"<head[^>]*>", text, flags=re.I)
    hooked = text[:m.end()] + HOOK + text[m.end():] if m else HOOK + text
    copy = tmp / Path(page).name
    copy.write_text(hooked, encoding="utf-8")
    cmd = [exe, *FLAGS, f"--user-data-dir={tmp / 'profile'}", "--enable-logging=stderr", "--v=0",
           "--virtual-time-budget=5000", "--dump-dom", copy.as_uri()]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if p.returncode != 0 or "<html" not in p.stdout:
        raise RuntimeError(f"chromium failed ({p.returncode}): {p.stderr[-2000:]}")
    m = re.search(r'data-nms-problems="([^"]*)"', p.stdout)
    if m is None:
        problems = [{"kind": "hook", "message": "the page never reached its load event"}]
    else:
        problems = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&").replace("&lt;", "<")
                              .replace("&gt;", ">"))
    for line in p.stderr.splitlines():
        if ":CONSOLE" in line:
            problems.append({"kind": "console", "message": line.split("] ", 1)[-1]})
    return p.stdout, problems


def screenshot(page: Path, png: Path, tmp: Path, size=(1280, 2200), timeout: float = 600.0) -> None:
    exe = chromium()
    cmd = [exe, *FLAGS, f"--user-data-dir={tmp / 'profile-shot'}", "--hide-scrollbars",
           f"--window-size={size[0]},{size[1]}", "--virtual-time-budget=5000", f"--screenshot={png}",
           Path(page).resolve().as_uri()]
    subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=True)
