"""Open a comparison report in headless Chromium: screenshot it and check what it loads.

    python benchmarks/report_screenshot.py [REPORT_HTML] [--out DIR] [--width PX]

Without REPORT_HTML it writes a report of synthetic observed data (a queue's space-time
grid sampled at stations, with a clock and a station left out) against a model first. Then it

- takes a screenshot of the page at ``--width`` (default 1280 px) to ``DIR/report.png``;
- lists every resource the page asked for (the browser's resource timing) and routes
  every request of the browser through a local recording proxy; apart from Chromium's
  own calls home (``BROWSER_SERVICES``), any request is a resource from outside the file
  (the report must load none);
- measures the laid-out page with a probe script in a copy of the page: its width against
  the window's (tables must scroll inside their box, not widen the page), and each
  figure's shown and natural width.

It prints those figures and exits 1 if the page loads anything, overflows the window, or a
figure is narrower than the page's text column. Needs ``chromium`` (Debian package).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

PROBE = """
<script>
window.addEventListener("load", () => {
  const body = document.body;
  const figures = [...document.querySelectorAll("figure img")].map(img => ({
    name: img.closest("figure").dataset.name,
    shown_px: img.getBoundingClientRect().width,
    natural_px: img.naturalWidth,
  }));
  const boxes = [...document.querySelectorAll(".scroll")].map(box => ({
    box_px: box.getBoundingClientRect().width,
    table_px: box.firstElementChild.getBoundingClientRect().width,
  }));
  const out = document.createElement("pre");
  out.id = "probe";
  out.textContent = JSON.stringify({
    page_px: document.documentElement.scrollWidth,
    window_px: window.innerWidth,
    text_px: body.getBoundingClientRect().width,
    height_px: document.documentElement.scrollHeight,
    figures, boxes,
    resources: performance.getEntriesByType("resource").map(e => e.name),
  });
  body.appendChild(out);
});
</script>
"""

_QUIET = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--hide-scrollbars",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-default-apps",
    "--disable-domain-reliability",
    "--disable-sync",
    "--metrics-recording-only",
    "--no-default-browser-check",
    "--disable-client-side-phishing-detection",
    "--disable-features=NetworkTimeServiceQuerying,OptimizationHints,Translate,MediaRouter",
    "--no-pings",
    "--safebrowsing-disable-auto-update",
)
"""Flags that keep Chromium's own background traffic away, so any request is the page's."""


BROWSER_SERVICES = ("update.googleapis.com", "accounts.google.com", "clients2.google.com")
"""Hosts Chromium itself calls (updates, sign-in, time) whatever the page: not the page's."""


class RecordingProxy:
    """A local proxy that answers every request with 403 and records what was asked for."""

    def __init__(self) -> None:
        self.requests: list[str] = []
        self._server = socket.socket()
        self._server.bind(("127.0.0.1", 0))
        self._server.listen()
        self.port = self._server.getsockname()[1]
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while True:
            try:
                connection, _ = self._server.accept()
            except OSError:
                return
            with connection:
                first = connection.recv(4096).split(b"\r\n", 1)[0].decode("latin-1")
                if first:
                    self.requests.append(first)
                connection.sendall(b"HTTP/1.1 403 Forbidden\r\nContent-Length: 0\r\n\r\n")

    def close(self) -> None:
        """Stop listening."""
        self._server.close()


def chromium() -> str | None:
    """The Chromium executable, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


def _run(browser: str, proxy: RecordingProxy, args: list[str]) -> str:
    command = [
        browser,
        *_QUIET,
        f"--proxy-server=http://127.0.0.1:{proxy.port}",
        "--proxy-bypass-list=<-loopback>",
        *args,
    ]
    done = subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)  # noqa: S603 - our own command line
    if done.returncode != 0:
        msg = f"chromium failed ({done.returncode}): {done.stderr.strip()[-500:]}"
        raise RuntimeError(msg)
    return done.stdout


def check_report(report: Path, out_dir: Path, width_px: int = 1280) -> dict[str, object]:
    """Screenshot ``report`` and measure it; return the figures (see the module doc)."""
    browser = chromium()
    if browser is None:
        msg = "chromium is not installed (apt-get install chromium)"
        raise RuntimeError(msg)
    out_dir.mkdir(parents=True, exist_ok=True)
    proxy = RecordingProxy()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            probe_page = Path(tmp) / "probe.html"
            text = report.read_text("utf-8")
            probe_page.write_text(text.replace("</body>", PROBE + "</body>"), "utf-8")
            dom = _run(
                browser, proxy, [f"--window-size={width_px},900", "--dump-dom", probe_page.as_uri()]
            )
            found = re.search(r'<pre id="probe">(.*?)</pre>', dom, re.DOTALL)
            if found is None:
                msg = "the probe script did not run"
                raise RuntimeError(msg)
            layout = json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))
            height = int(layout["height_px"]) + 20
            shot = out_dir / "report.png"
            _run(
                browser,
                proxy,
                [f"--window-size={width_px},{height}", f"--screenshot={shot}", report.as_uri()],
            )
    finally:
        proxy.close()
    figures = layout["figures"]
    narrow = [f["name"] for f in figures if f["shown_px"] < 0.95 * layout["text_px"]]
    page_requests = [r for r in proxy.requests if not any(h in r for h in BROWSER_SERVICES)]
    return {
        "screenshot": str(shot),
        "screenshot_bytes": shot.stat().st_size,
        "screenshot_px": [width_px, height],
        "external_requests": sorted({*page_requests, *layout["resources"]}),
        "browser_own_requests": len(proxy.requests) - len(page_requests),
        "page_px": layout["page_px"],
        "window_px": layout["window_px"],
        "text_column_px": layout["text_px"],
        "figures": figures,
        "narrow_figures": narrow,
        "tables_scrolling": sum(b["table_px"] > b["box_px"] + 1 for b in layout["boxes"]),
        "tables": len(layout["boxes"]),
    }


def _synthetic_report(directory: Path) -> Path:
    """A report of observed-like data (a model grid sampled at stations) against a model."""
    from synthetic_queue import model_source, observed_source  # noqa: PLC0415

    from comparison import analyse, write_report  # noqa: PLC0415 - only without a report given

    out = directory / "report"
    out.mkdir(parents=True)
    analysis = analyse([observed_source(), model_source("ca")])
    return write_report(analysis, out, title="Synthetic observed data against a model")


def main(argv: list[str] | None = None) -> int:
    """Command line: see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("report", nargs="?", type=Path, default=None)
    parser.add_argument("--out", type=Path, default=Path("results/report-screenshot"))
    parser.add_argument("--width", type=int, default=1280)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        report = args.report or _synthetic_report(Path(tmp))
        result = check_report(report, args.out, args.width)
    for key, value in result.items():
        sys.stdout.write(f"{key}: {value}\n")
    bad = (
        result["external_requests"]
        or int(str(result["page_px"])) > args.width
        or result["narrow_figures"]
    )
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
