"""docs/tutorials/demo.md, run: the demo prints the table the page shows, the viewer block serves
on loopback, writes the replay and the plots it names, and stops."""

from __future__ import annotations

import io
import re
import socket

import numpy as np
import pytest
from mdpage import PLACEHOLDER, Page, run_commands
from PIL import Image

PAGE = Page("docs/tutorials/demo.md")
MINIMAL, VIEWER = "worn = load_robot(bundled_urdf(", "LiveViewer("


@pytest.mark.slow
def test_the_demo_without_viewer_prints_what_the_page_shows(checkout, capsys, monkeypatch):
    monkeypatch.setattr("sys.stdin", io.StringIO())  # not a terminal: must not wait for Enter
    outputs = run_commands(PAGE, capsys, not_run={"./scripts/demo": "sets up .venv (tests/test_demo.py)"})
    command = PAGE.command("ilc-pin demo")
    shown = PAGE.output_after(command)
    assert outputs[command].replace(str(checkout), PLACEHOLDER).splitlines() == shown.splitlines()
    for png in ("errors.png", "paths.png", "joints.png"):
        assert (checkout / "out" / "demo" / "plots" / png).read_bytes().startswith(b"\x89PNG")
    # the page's picture is the demo's own paths.png, pixel for pixel
    ours = np.asarray(Image.open(checkout / "out" / "demo" / "plots" / "paths.png").convert("RGBA"))
    picture = np.asarray(Image.open(PAGE.path.parents[1] / "images" / "demo_paths.png").convert("RGBA"))
    assert picture.shape == ours.shape
    assert np.array_equal(picture, ours), f"{np.count_nonzero((picture != ours).any(axis=2))} pixels differ"
    assert "48 of the 61 x 4 from trial 2 on" in PAGE.flat() and re.search(r"\b48\b +0 +ok 61", shown)


def test_the_python_blocks_are_the_minimal_example_and_the_viewer():
    names = [[m for m in (MINIMAL, VIEWER) if m in code] for _, code in PAGE.blocks("python")]
    assert names == [[MINIMAL], [VIEWER]]


@pytest.mark.slow
def test_viewer_block_serves_on_loopback_writes_the_replay_and_plots_and_stops(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the block writes replay.html and plots/ where it runs
    ns, printed = PAGE.run_python(MINIMAL, VIEWER)
    (url,) = printed  # print(viewer.url): "a URL such as http://127.0.0.1:7000/static/"
    m = re.fullmatch(r"http://127\.0\.0\.1:(\d+)/static/", url)
    assert m, url
    assert ns["result"].converged
    # "it embeds the viewer and every mesh, needs no network ... (about 1.7 MB for the planar arm)"
    html = (tmp_path / "replay.html").read_text()
    assert "<script" in html and not re.search(r"""(?:src|href)=["']?(?:https?:)?//""", html)
    assert len(html.encode()) == pytest.approx(1.7e6, rel=0.1)
    for png in ("errors.png", "paths.png", "joints.png"):  # the plots the page names
        assert (tmp_path / "plots" / png).read_bytes().startswith(b"\x89PNG")
    # "It is stopped by close()": leaving the with block closed it, nothing listens any more
    with pytest.raises(OSError), socket.create_connection(("127.0.0.1", int(m.group(1))), timeout=2):
        pass
