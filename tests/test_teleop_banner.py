"""hsc teleop's start-up: one line with the address that works (the token in it), and not viser's
banner, whose address has no token (the server answers it with 403)."""

from __future__ import annotations

import re
import socket

import pytest

from hsc.cli import main


def test_the_only_address_printed_has_the_token(capfd) -> None:
    pytest.importorskip("viser")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert main(["teleop", "--port", str(port), "--duration", "0.5", "--no-camera"]) == 0
    out, err = capfd.readouterr()
    text = out + err
    urls = re.findall(r"(?:https?|wss?)://[^\s│]+", text)
    assert urls, text
    assert all(re.fullmatch(rf"http://127\.0\.0\.1:{port}/[A-Za-z0-9_-]{{16,}}/", url) for url in urls), urls
    assert "Websocket" not in text and "╭" not in text, text
    assert sum("open http://" in line for line in out.splitlines()) == 1
