"""The viewer's server answers hostile or broken requests with a 4xx, never a 500 or a traceback
on the terminal (the smallest reproducers of what `tests/fuzz.py`'s viewer requests found)."""

from __future__ import annotations

import logging

import pytest

from behaviors.viewer.live import LiveSource, RunControl
from behaviors.viewer.server import SERVER_LOG, ViewerServer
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
