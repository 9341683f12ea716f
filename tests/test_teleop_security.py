"""`hsc teleop` against a hostile local client: token, Host and Origin checks, the ghost takeover,
and parameter files that may not replace what the session did not write (docs/teleop.md, "Security")."""

from __future__ import annotations

import http.client
import os
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest

from hsc.errors import HscError, InvalidParameter
from hsc.teleop.access import AccessGuard, new_token
from hsc.teleop.config import TeleopConfig
from hsc.teleop.param_files import ParamFolder
from hsc.teleop.session import TeleopSession
from hsc.teleop.session_input import GHOST


# ---------------------------------------------------------------- the checks alone
def test_guard_rules() -> None:
    token = new_token()
    g = AccessGuard("127.0.0.1", token, port=8080)
    ok = {"Host": "127.0.0.1:8080"}
    assert g.check(f"/{token}/", ok) is None
    assert g.check(f"/{token}", {"Host": "localhost:8080"}) is None
    assert g.check(f"/{token}/", {"Host": "[::1]:8080"}) is None
    assert "Host" in g.check(f"/{token}/", {"Host": "evil.example:8080"})  # DNS rebinding
    assert "Host" in g.check(f"/{token}/", {"Host": "127.0.0.1:9999"})
    assert "Host" in g.check(f"/{token}/", {})
    assert "token" in g.check("/", ok)
    assert "token" in g.check(f"/{token[:-1]}x/", ok)
    assert "token" in g.check(f"/{token}/other.html", ok)
    ws = {"Host": "127.0.0.1:8080", "Upgrade": "websocket"}
    assert g.check(f"/{token}", {**ws, "Origin": "http://127.0.0.1:8080"}) is None
    assert "Origin" in g.check(f"/{token}", {**ws, "Origin": "http://evil.example"})
    assert "Origin" in g.check(f"/{token}", {**ws, "Origin": "http://localhost:8080"})  # another origin
    assert "Origin" in g.check(f"/{token}", {**ws, "Origin": "null"})
    wild = AccessGuard("0.0.0.0", token, port=8080)  # all interfaces: addresses, never DNS names
    assert wild.check(f"/{token}/", {"Host": "192.168.1.5:8080"}) is None
    assert wild.check(f"/{token}/", {"Host": "attacker.example:8080"}) is not None
    named = AccessGuard("192.168.1.5", token, port=8080)
    assert named.check(f"/{token}/", {"Host": "192.168.1.5:8080"}) is None
    assert named.check(f"/{token}/", {"Host": "127.0.0.1:8080"}) is not None
    assert AccessGuard("127.0.0.1", token).check(f"/{token}/", ok) is not None  # not bound yet: refuse
    open_guard = AccessGuard("127.0.0.1", None, port=8080)  # --no-token: Host and Origin still checked
    assert open_guard.check("/", ok) is None and open_guard.check("/", {"Host": "evil.example:8080"}) is not None
    with pytest.raises(HscError, match="needs the access token"):
        AccessGuard("0.0.0.0", None)
    with pytest.raises(HscError, match="16 URL-safe"):
        AccessGuard("127.0.0.1", "short")


# ---------------------------------------------------------------- a running server
@pytest.fixture(scope="module")
def app(system, tmp_path_factory) -> Iterator[object]:
    pytest.importorskip("viser")
    from hsc.teleop.app import TeleopApp

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    session = TeleopSession(TeleopConfig(condition="THR"), system=system)
    teleop = TeleopApp(session, port=port, camera_image=False, params_dir=tmp_path_factory.mktemp("p") / "params")
    teleop.start()
    yield teleop
    teleop.stop()


def _get(port: int, path: str, host: str) -> tuple[int, bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        conn.putrequest("GET", path, skip_host=True)
        conn.putheader("Host", host)
        conn.endheaders()
        response = conn.getresponse()
        return response.status, response.read()
    finally:
        conn.close()


def test_http_needs_the_token_and_this_host(app) -> None:
    port, token = app.port, app.token
    assert app.url == f"http://127.0.0.1:{port}/{token}/"
    status, body = _get(port, f"/{token}/", f"127.0.0.1:{port}")
    assert status == 200 and body.startswith(b"<!doctype html>")
    assert _get(port, "/", f"127.0.0.1:{port}")[0] == 403  # no token
    assert _get(port, "/index.html", f"127.0.0.1:{port}")[0] == 403
    assert _get(port, f"/{new_token()}/", f"127.0.0.1:{port}")[0] == 403  # wrong token
    assert _get(port, f"/{token}/", f"evil.example:{port}")[0] == 403  # DNS rebinding


def _ws(app, path: str, origin: str | None) -> bool:
    """Whether a websocket handshake (viser's subprotocol) is accepted."""
    import viser
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    try:
        ws = connect(f"ws://127.0.0.1:{app.port}{path}", origin=origin,  # type: ignore[arg-type]
                     subprotocols=[f"viser-v{viser.__version__}"], open_timeout=10)  # type: ignore[list-item]
    except InvalidStatus as exc:
        assert exc.response.status_code == 403
        return False
    ws.close()
    return True


def test_websocket_needs_the_token_and_this_origin(app) -> None:
    own = f"http://127.0.0.1:{app.port}"
    assert _ws(app, f"/{app.token}", own)
    assert not _ws(app, f"/{app.token}", "http://evil.example")  # a page of another site
    assert not _ws(app, "/", own)  # a local process without the printed URL
    assert not _ws(app, f"/{new_token()}", own)
    assert not _ws(app, "/", None)
    assert any("Origin 'http://evil.example'" in r for r in app.guard.refused)


def test_cli_refuses_no_token_off_loopback(capsys) -> None:
    from hsc.cli import main

    assert main(["teleop", "--host", "0.0.0.0", "--no-token", "--duration", "0.1"]) == 2
    assert "--no-token only on loopback" in capsys.readouterr().err


# ---------------------------------------------------------------- the ghost cannot take the handle
def test_a_tab_cannot_take_the_handle_through_the_ghost(system) -> None:
    s = TeleopSession(TeleopConfig(condition="THR"), system=system)
    assert s.grab("client-1", 0.0)
    assert not s.set_ghost(True, "client-2")  # tick ghost while another tab holds: refused
    assert s.holder == "client-1" and not s.ghost
    assert not s.grab("client-2", 0.0)
    assert s.set_ghost(True, "client-1")  # the holder itself may hand over to the ghost
    assert s.holder == GHOST
    assert s.set_ghost(False, "client-2") and s.holder is None
    assert s.set_ghost(True, "client-2")  # a free handle: any tab may start the ghost


# ---------------------------------------------------------------- parameter files
def test_param_folder_writes_only_new_files_or_its_own(tmp_path: Path) -> None:
    root = tmp_path / "params"
    folder = ParamFolder(root)
    root.mkdir()
    (root / "pyproject.toml").write_text("[project]\nname = 'x'\n")
    (tmp_path / "outside.toml").write_text("keep\n")
    os.symlink(tmp_path / "outside.toml", root / "link.toml")
    (root / "sub").mkdir()
    (root / "sub" / "other.toml").write_text("keep\n")
    with pytest.raises(InvalidParameter, match="not written by this session"):
        folder.write("pyproject.toml", "x = 1\n")
    with pytest.raises(InvalidParameter, match="not written by this session"):
        folder.write("link.toml", "x = 1\n")
    for bad in ("sub/other.toml", "../outside.toml", str(tmp_path / "outside.toml"), ".hidden.toml", "x.txt", "",
                "a..toml"):
        with pytest.raises(InvalidParameter):
            folder.write(bad, "x = 1\n")
    assert (root / "pyproject.toml").read_text() == "[project]\nname = 'x'\n"
    assert (tmp_path / "outside.toml").read_text() == "keep\n"
    assert (root / "sub" / "other.toml").read_text() == "keep\n"
    path = folder.write("tuned.toml", "x = 1\n")  # new: written
    assert path == root / "tuned.toml" and path.read_text() == "x = 1\n"
    folder.write("tuned.toml", "x = 2\n")  # its own: rewritten
    assert path.read_text() == "x = 2\n"
    path.unlink()
    path.write_text("someone else's\n")  # replaced behind the session's back
    with pytest.raises(InvalidParameter, match="not written by this session"):
        folder.write("tuned.toml", "x = 3\n")
    assert path.read_text() == "someone else's\n"
    assert ParamFolder(root).write("fresh.toml", "y = 1\n").read_text() == "y = 1\n"
    assert not [p for p in root.iterdir() if p.name.endswith(".tmp")]  # no temporary file left


def test_page_saves_into_its_folder_only(app) -> None:
    """The page's save path: a name is written into the session's folder, never over a file there
    that the session did not write (the start folder's pyproject.toml, say)."""
    folder = app.params_folder
    folder.root.mkdir(parents=True, exist_ok=True)
    (folder.root / "pyproject.toml").write_text("keep\n")
    with pytest.raises(InvalidParameter):
        app.session.save_params_into(folder, "pyproject.toml")
    with pytest.raises(InvalidParameter):
        app.session.save_params_into(folder, "../pyproject.toml")
    assert (folder.root / "pyproject.toml").read_text() == "keep\n"
    saved = app.session.save_params_into(folder, "mine.toml")
    assert saved.parent == folder.root and "[control]" in saved.read_text()
