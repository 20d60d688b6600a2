"""``chekhov serve``: argument errors are one line (exit 2), exposure is warned about, and a served page
answers HTTP on the chosen port until stopped."""

from __future__ import annotations

import threading
import time
import urllib.request

import pytest

from chekhov_app.cli import main as chekhov_main
from chekhov_app.ui.app import host_warning
from chekhov_app.ui.cli import serve


def test_bad_port_is_one_line_exit_2(capsys, ui_scene_path):
    assert chekhov_main(["serve", str(ui_scene_path), "--port", "70000"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["chekhov: --port: 70000 is not a port number (0..65535; 0 = any free port)"]


def test_missing_scene_is_one_line_exit_2(capsys, tmp_path):
    assert chekhov_main(["serve", str(tmp_path / "nope.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope.toml" in err[0]


@pytest.mark.parametrize("host, warned", [("127.0.0.1", False), ("localhost", False), ("0.0.0.0", True),
                                          ("192.168.1.5", True)])
def test_exposing_hosts_are_warned_about(host, warned):
    w = host_warning(host)
    assert (w is not None) == warned
    if warned:
        assert host in w and "no authentication" in w


def test_serve_answers_http_until_stopped(ui_scene_path, capsys):
    stop = threading.Event()
    errors = []

    def run():
        try:
            serve(ui_scene_path, host="127.0.0.1", port=0, stop=stop, progress=False)
        except Exception as err:  # surfaced below
            errors.append(err)

    t = threading.Thread(target=run)
    t.start()
    try:
        url = None
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline and not errors:
            for line in capsys.readouterr().out.splitlines():
                if "open http://" in line:
                    url = line.split("open ", 1)[1].split()[0]
            time.sleep(0.1)
        assert not errors and url is not None and url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url, timeout=10) as r:
            assert r.status == 200 and b"<html" in r.read(4096).lower()
    finally:
        stop.set()
        t.join(10)
    assert not t.is_alive()

