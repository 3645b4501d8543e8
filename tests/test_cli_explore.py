"""`ctubes explore`: the explorer behind the main command."""

import subprocess
import sys
import time
import urllib.request

from ctubes.cli import main


def test_explore_snapshot_writes_a_standalone_page(tmp_path):
    out = tmp_path / "trefoil.html"
    assert main(["explore", "trefoil-lamp", "--snapshot", str(out)]) == 0
    html = out.read_text()
    assert html.lstrip().lower().startswith("<!doctype html>")
    assert "http://" not in html and "https://" not in html  # viewable offline


def test_explore_bad_design_exits_2(tmp_path, capsys):
    assert main(["explore", str(tmp_path / "missing.toml"), "--snapshot", str(tmp_path / "x.html")]) == 2
    assert "missing.toml" in capsys.readouterr().err


def test_explore_serves_on_loopback_and_prints_the_url():
    proc = subprocess.Popen([sys.executable, "-m", "ctubes", "explore", "--port", "0"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.time() + 120
        line = ""
        while time.time() < deadline and "http://" not in line:
            line = proc.stdout.readline()
        assert "http://127.0.0.1:" in line
        url = line[line.index("http://"):].split()[0]
        with urllib.request.urlopen(url, timeout=30) as page:
            assert page.status == 200
    finally:
        proc.terminate()
        proc.wait(timeout=30)
