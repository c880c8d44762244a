"""The viewer's server answers hostile or broken requests with a 4xx, never a 500 or a traceback
on the terminal (the smallest reproducers of what `tests/fuzz.py`'s viewer requests found)."""

from __future__ import annotations

import logging

import pytest

from botlab.behaviors.viewer.live import LiveSource, RunControl
from botlab.behaviors.viewer.server import SERVER_LOG, ViewerServer
from tests.fuzz import _send_request


@pytest.fixture
def server():
    with ViewerServer(port=0).start(LiveSource({"mode": "live", "mission": "m"}, RunControl())) as s:
        yield s


def ask(server, head: str) -> int | None:
    outcome, status = _send_request(server.port, head.format(port=server.port).encode(), 5.0)
    assert outcome != "hang"
    return status


def test_a_host_that_does_not_parse_is_refused_not_a_server_error(server):
    # urlparse("//[::1") raises ValueError: the host check itself answered 500
    assert ask(server, "GET /api/info HTTP/1.1\r\nHost: [::1\r\nConnection: close\r\n\r\n") == 421
    assert ask(server, "POST /api/control/pause HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nOrigin: http://[::1\r\n"
                       "Content-Length: 0\r\nConnection: close\r\n\r\n") == 403


def test_what_a_client_sent_that_is_not_utf8_is_echoed_escaped_not_a_server_error(server):
    # found by the long fuzz run: the 421's text echoed a Host with a non-UTF-8 byte: encoding it
    # raised UnicodeEncodeError, a 500
    head = b"GET / HTTP/1.1\r\nHost: localhost\xde44741\r\nConnection: close\r\n\r\n"
    assert _send_request(server.port, head, 5.0) == ("answered", 421)
    for path in (b"/static/%ff%fe", b"/api/map?file=%ff", b"/static/\xff"):
        head = b"GET " + path + b" HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n"
        assert _send_request(server.port, head, 5.0)[1] in (400, 404), path


def test_a_websocket_key_that_is_not_ascii_is_a_bad_request(server):
    # found by the fuzzed requests: aiohttp's handshake raised ValueError in b64decode, a 500
    head = (b"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:%d\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            b"Sec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25\x83ZQ==\r\n\r\n" % server.port)
    assert _send_request(server.port, head, 5.0) == ("answered", 400)


def test_a_static_name_too_long_for_the_file_system_is_not_found(server):
    # aiohttp's static route stat()ed it: ENAMETOOLONG, a 500
    long_name = "GET /static/" + "x" * 5000 + " HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"
    assert ask(server, long_name) == 404
    assert ask(server, "GET /static/viewer.js HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n") == 200
    assert ask(server, "GET /static/../server.py HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n") == 404


def test_a_request_that_is_not_http_leaves_no_traceback_on_the_terminal(server, caplog):
    with caplog.at_level(logging.DEBUG, logger=SERVER_LOG.name):
        assert ask(server, "GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Length: abc\r\n\r\n") == 400
        assert ask(server, "GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Length: 1\r\nContent-Length: 2"
                           "\r\n\r\n") == 400
    assert [r for r in caplog.records if r.exc_info] == []


def test_closing_with_a_request_half_sent_leaves_no_pending_task_message():
    # a request still being read (a Content-Length past its body, a head never ended) kept its
    # handler task pending: destroyed with the loop, "Task was destroyed but it is pending!"
    import subprocess
    import sys
    from pathlib import Path
    code = ("from botlab.behaviors.viewer.live import LiveSource, RunControl\n"
            "from botlab.behaviors.viewer.server import ViewerServer\n"
            "from tests.fuzz import _send_request\n"
            "s = ViewerServer(port=0).start(LiveSource({'mode': 'live'}, RunControl()))\n"
            "p = s.port\n"
            "_send_request(p, b'GET / HTTP/1.1\\r\\nHost: 127.0.0.1:%d\\r\\n\\r\\n' % p, 5)\n"
            "_send_request(p, b'GET /api/info HTTP/1.1\\r\\nHost: 127.0.0.1:%d\\r\\n'\n"
            "                 b'Content-Length: 10\\r\\n\\r\\n' % p, 5)\n"
            "_send_request(s.port, b'GET /api/info HTTP/1.1\\r\\nHost: [::1\\r\\n\\r\\n', 5)\n"
            "_send_request(s.port, b'GET /api/info HTTP/1.1\\r\\nHost: 127.0.0.1\\r\\n', 5)\n"
            "s.close(0)\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).parents[2], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "Task was destroyed" not in done.stderr
