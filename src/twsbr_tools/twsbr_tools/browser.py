"""Open a page in headless Chromium and report what a person would see (for tests and docs).

::

    python -m twsbr_tools.browser runs/demo/report/report.html \\
        --screenshot docs/figures/report_first_screen.png

Drives Debian's ``chromium`` over the Chrome DevTools Protocol on a WebSocket
(``websocket-client``): a fresh profile directory, ``--remote-debugging-port=0`` (Chromium
picks a free port and writes it into the profile's ``DevToolsActivePort``), one page target
attached with a flat session. While the page loads it records console errors and warnings,
uncaught exceptions, failed resource loads and every request that leaves the machine (a
self-contained page makes none); then it waits until a JavaScript condition holds, evaluates
expressions and takes a screenshot of the first screen.

:class:`BrowserError` (one line) when Chromium cannot be started or the page does not get
ready in time.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: Where Chromium is looked for, in order (Debian: the ``chromium`` package).
CANDIDATES = ('/usr/bin/chromium', 'chromium', 'chromium-browser', 'google-chrome')
#: Flags that work headless as root in a container, with no network chatter of its own.
FLAGS = (
    '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync',
    '--no-default-browser-check', '--disable-dev-shm-usage', '--hide-scrollbars',
    '--mute-audio', '--disable-extensions', '--remote-debugging-port=0',
)
#: Seconds to wait for Chromium to write its DevTools port.
START_TIMEOUT_S = 30.0


class BrowserError(Exception):
    """Chromium could not be driven; ``str()`` is one line."""


def find_chromium() -> str | None:
    """Path of a Chromium executable, or None."""
    for name in CANDIDATES:
        path = name if os.path.isabs(name) else shutil.which(name)
        if path and os.access(path, os.X_OK):
            return path
    return None


@dataclass
class PageResult:
    """What the page did.

    Attributes:
        errors: console errors, uncaught exceptions and failed loads, one line each.
        warnings: console warnings.
        external_requests: URLs of requests that are not file:, data:, blob: or about:.
        values: name -> value of each expression given to :func:`inspect_page`.
        screenshot: PNG bytes of the viewport (None unless asked for).
        load_seconds: from navigation to the ready condition [s].
    """

    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    external_requests: list[str] = field(default_factory=list)
    values: dict[str, Any] = field(default_factory=dict)
    screenshot: bytes | None = None
    load_seconds: float = 0.0


class _Session:
    """CDP over one WebSocket: commands to a flat-attached target, events collected."""

    def __init__(self, url: str, timeout: float) -> None:
        import websocket  # websocket-client

        # No Origin header: Chromium refuses DevTools connections from unknown origins.
        self.ws = websocket.create_connection(url, timeout=timeout, suppress_origin=True)
        self.next_id = 0
        self.session_id: str | None = None
        self.events: list[dict[str, Any]] = []

    def call(self, method: str, params: Mapping[str, Any] | None = None,
             timeout: float = 30.0, *, browser: bool = False) -> dict[str, Any]:
        self.next_id += 1
        message: dict[str, Any] = {'id': self.next_id, 'method': method,
                                   'params': dict(params or {})}
        if self.session_id and not browser:
            message['sessionId'] = self.session_id
        self.ws.send(json.dumps(message))
        deadline = time.monotonic() + timeout
        while True:
            reply = self._receive(deadline, method)
            if reply.get('id') == self.next_id:
                if 'error' in reply:
                    raise BrowserError(f'{method}: {reply["error"].get("message")}')
                return reply.get('result', {})
            self.events.append(reply)

    def _receive(self, deadline: float, what: str) -> dict[str, Any]:
        import websocket

        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise BrowserError(f'no answer from Chromium to {what} in time')
        self.ws.settimeout(remaining)
        try:
            return json.loads(self.ws.recv())
        except websocket.WebSocketTimeoutException:
            raise BrowserError(f'no answer from Chromium to {what} in time') from None

    def pump(self, seconds: float) -> None:
        """Collect events for up to ``seconds``."""
        import websocket

        self.ws.settimeout(max(seconds, 0.001))
        with contextlib.suppress(websocket.WebSocketTimeoutException):
            self.events.append(json.loads(self.ws.recv()))

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.ws.close()


@contextlib.contextmanager
def _chromium(executable: str) -> Iterator[str]:
    """Start Chromium with a fresh profile; yields the browser's DevTools WebSocket URL."""
    profile = Path(tempfile.mkdtemp(prefix='twsbr-chromium-'))
    log = (profile.parent / f'{profile.name}.log').open('w+b')
    proc = subprocess.Popen(
        [executable, *FLAGS, f'--user-data-dir={profile}', 'about:blank'],
        stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
    )
    try:
        port_file = profile / 'DevToolsActivePort'
        deadline = time.monotonic() + START_TIMEOUT_S
        lines: list[str] = []
        while len(lines) < 2:
            if proc.poll() is not None:
                log.seek(0)
                tail = ' '.join(log.read().decode(errors='replace').split())[-300:]
                raise BrowserError(f'{executable} exited with status {proc.returncode}: {tail}')
            if time.monotonic() > deadline:
                raise BrowserError(f'{executable} did not open its DevTools port in '
                                   f'{START_TIMEOUT_S:g} s')
            if port_file.is_file():
                lines = port_file.read_text().split()
            time.sleep(0.05)
        yield f'ws://127.0.0.1:{lines[0]}{lines[1]}'
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        log.close()
        (profile.parent / f'{profile.name}.log').unlink(missing_ok=True)
        shutil.rmtree(profile, ignore_errors=True)


def _remote(value: Mapping[str, Any]) -> str:
    """A console argument (Runtime.RemoteObject) as text."""
    if 'value' in value:
        return str(value['value'])
    return str(value.get('description') or value.get('type'))


def _collect(events: Sequence[Mapping[str, Any]], result: PageResult) -> None:
    for event in events:
        method, params = event.get('method'), event.get('params', {})
        if method == 'Runtime.consoleAPICalled':
            text = ' '.join(_remote(a) for a in params.get('args', []))
            if params.get('type') in ('error', 'assert'):
                result.errors.append(f'console.{params["type"]}: {text}')
            elif params.get('type') == 'warning':
                result.warnings.append(text)
        elif method == 'Runtime.exceptionThrown':
            details = params.get('exceptionDetails', {})
            exc = details.get('exception', {})
            result.errors.append('uncaught: ' + str(exc.get('description') or details.get('text')))
        elif method == 'Log.entryAdded':
            entry = params.get('entry', {})
            if entry.get('level') == 'error':
                result.errors.append(f'{entry.get("source")}: {entry.get("text")} '
                                     f'{entry.get("url", "")}'.strip())
        elif method == 'Network.requestWillBeSent':
            url = params.get('request', {}).get('url', '')
            if not url.startswith(('file:', 'data:', 'blob:', 'about:')):
                result.external_requests.append(url)
        elif method == 'Network.loadingFailed':
            result.errors.append(f'load failed: {params.get("errorText")}')


def _drag(session: _Session, selector: str, start: float, end: float, *, timeout: float
          ) -> None:
    """Press, move in steps and release the left button across ``selector``'s element."""
    found = session.call('Runtime.evaluate', {
        'expression': f'(function () {{ var e = document.querySelector({json.dumps(selector)});'
                      ' if (!e) return null; var r = e.getBoundingClientRect();'
                      ' return [r.left, r.top, r.width, r.height]; })()',
        'returnByValue': True}, timeout)
    box = found.get('result', {}).get('value')
    if not box:
        raise BrowserError(f'drag: no element matches {selector}')
    left, top, box_width, box_height = box
    y = top + box_height / 2
    x0, x1 = left + start * box_width, left + end * box_width

    def mouse(kind: str, x: float, **extra: Any) -> None:
        session.call('Input.dispatchMouseEvent', {'type': kind, 'x': x, 'y': y, **extra},
                     timeout)

    mouse('mouseMoved', x0)
    mouse('mousePressed', x0, button='left', buttons=1, clickCount=1)
    steps = 10
    for k in range(1, steps + 1):
        mouse('mouseMoved', x0 + (x1 - x0) * k / steps, button='left', buttons=1)
        session.pump(0.02)
    mouse('mouseReleased', x1, button='left', buttons=0, clickCount=1)
    session.pump(0.3)  # the page redraws


def inspect_page(
    page: Path | str,
    *,
    ready: str = 'document.readyState === "complete"',
    values: Mapping[str, str] | None = None,
    screenshot: bool = False,
    drag: tuple[str, float, float] | None = None,
    width: int = 1280,
    height: int = 800,
    timeout: float = 60.0,
    settle_s: float = 0.5,
    executable: str | None = None,
) -> PageResult:
    """Load ``page`` (a file) at ``width`` x ``height`` CSS px and inspect it.

    Args:
        ready: JavaScript expression; the page counts as rendered once it is true.
        values: name -> JavaScript expression (JSON-serializable result; a Promise is
            awaited), evaluated in order once the page is ready.
        screenshot: also capture the viewport as PNG (before ``drag``).
        drag: ``(selector, start, end)``: then drag the left mouse button across the first
            element ``selector`` matches, at half its height, from ``start`` to ``end``
            (fractions of its width), as a person zooms a plot; ``values`` are read after.
        timeout: seconds for the whole visit (start-up not included).
        settle_s: events are still collected this long after ``ready`` (late errors).
        executable: Chromium (default: :func:`find_chromium`).

    Raises:
        BrowserError: no Chromium, it failed to start, or ``ready`` never held.
    """
    executable = executable or find_chromium()
    if executable is None:
        raise BrowserError('chromium not found (Debian: apt-get install -y chromium)')
    if not Path(page).is_file():
        raise BrowserError(f'{page}: no such file')
    url = Path(page).resolve().as_uri()
    result = PageResult()
    with _chromium(executable) as ws_url:
        session = _Session(ws_url, timeout)
        try:
            target = session.call('Target.createTarget', {'url': 'about:blank'}, browser=True)
            attached = session.call('Target.attachToTarget',
                                    {'targetId': target['targetId'], 'flatten': True},
                                    browser=True)
            session.session_id = attached['sessionId']
            for domain in ('Runtime', 'Log', 'Network', 'Page'):
                session.call(f'{domain}.enable')
            session.call('Emulation.setDeviceMetricsOverride',
                         {'width': width, 'height': height, 'deviceScaleFactor': 1,
                          'mobile': False})
            start = time.monotonic()
            session.call('Page.navigate', {'url': url}, timeout)
            deadline = start + timeout
            while True:
                probe = session.call('Runtime.evaluate',
                                     {'expression': f'Boolean({ready})', 'returnByValue': True},
                                     timeout)
                if probe.get('result', {}).get('value') is True:
                    break
                if time.monotonic() > deadline:
                    _collect(session.events, result)
                    raise BrowserError(f'page not ready after {timeout:g} s ({ready}); '
                                       f'errors: {result.errors[:3]}')
                session.pump(0.1)
            result.load_seconds = time.monotonic() - start
            end = time.monotonic() + settle_s
            while time.monotonic() < end:
                session.pump(end - time.monotonic())
            if screenshot:
                shot = session.call('Page.captureScreenshot', {'format': 'png'}, timeout)
                result.screenshot = base64.b64decode(shot['data'])
            if drag is not None:
                _drag(session, *drag, timeout=timeout)
            for name, expression in (values or {}).items():
                reply = session.call('Runtime.evaluate',
                                     {'expression': expression, 'returnByValue': True,
                                      'awaitPromise': True}, timeout)
                if 'exceptionDetails' in reply:
                    raise BrowserError(f'{name}: {expression} threw '
                                       f'{reply["exceptionDetails"].get("text")}')
                result.values[name] = reply.get('result', {}).get('value')
            _collect(session.events, result)
            with contextlib.suppress(BrowserError):
                session.call('Browser.close', browser=True, timeout=5.0)
        finally:
            session.close()
    return result


#: Ready condition of a twsbr report: loaded, the verdict is there, and plotly has finished
#: drawing (the page sets ``data-plotted`` on <body>; a report without plots has none).
REPORT_READY = ('document.readyState === "complete" && '
                'document.getElementById("verdict") !== null && '
                '(document.body.getAttribute("data-plotted") === "yes" || '
                'typeof Plotly === "undefined")')


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m twsbr_tools.browser PAGE [--screenshot PNG]``: check a page, save its
    first screen. Exit 1 on console errors or external requests, 2 if it cannot be shown."""
    parser = argparse.ArgumentParser(prog='python -m twsbr_tools.browser',
                                     description=main.__doc__)
    parser.add_argument('page', type=Path)
    parser.add_argument('--screenshot', type=Path, help='write the first screen here (PNG)')
    parser.add_argument('--width', type=int, default=1280)
    parser.add_argument('--height', type=int, default=800)
    args = parser.parse_args(argv)
    if not args.page.is_file():
        print(f'{parser.prog}: error: {args.page}: no such file', file=sys.stderr)
        return 2
    try:
        result = inspect_page(args.page, ready=REPORT_READY, screenshot=bool(args.screenshot),
                              width=args.width, height=args.height)
    except BrowserError as exc:
        print(f'{parser.prog}: error: {exc}', file=sys.stderr)
        return 2
    if args.screenshot and result.screenshot:
        args.screenshot.parent.mkdir(parents=True, exist_ok=True)
        args.screenshot.write_bytes(result.screenshot)
    for line in result.errors:
        print(f'error: {line}', file=sys.stderr)
    for url in result.external_requests:
        print(f'external request: {url}', file=sys.stderr)
    print(f'{args.page}: rendered in {result.load_seconds:.2f} s, {len(result.errors)} '
          f'error(s), {len(result.external_requests)} external request(s)'
          + (f'; screenshot {args.screenshot}' if args.screenshot else ''), file=sys.stderr)
    return 1 if result.errors or result.external_requests else 0


if __name__ == '__main__':
    raise SystemExit(main())
