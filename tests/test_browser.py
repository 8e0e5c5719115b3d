"""The offline page in a real browser (issue 6, check 3): headless Chromium.

Specification: the page of a mode-shape animation of the paper's L-beam draws a non-blank
scene in which both bodies' colours appear; screenshots at two animation times differ; the page
requests nothing outside itself (its scene commands are ``data:`` URLs inside the file).
Skipped, with the reason printed, where Chromium is absent (``.ci/run`` installs it).
"""

from __future__ import annotations

import colorsys
import io
from pathlib import Path

import numpy as np
import pytest

from maneuver.viewer.browser import Browser, find_chromium, screenshots
from maneuver.viewer.scene import write_html

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = find_chromium()
if CHROMIUM is None:
    print("\n[browser] SKIPPED: no Chromium on this machine (apt-get install chromium)")
pytestmark = pytest.mark.skipif(CHROMIUM is None,
                                reason="no Chromium on this machine (apt-get install chromium)")


def outside_requests(browser: Browser, page_url: str) -> list[str]:
    """Requests of the page other than the page itself and its inline data: URLs."""
    return [u for u in browser.requests if u != page_url and not u.startswith("data:")] \
        + browser.websockets


def rgb(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def hue_pixels(img: np.ndarray, color: int) -> int:
    """Pixels of the colour's hue (within 15 deg) and well saturated (> 0.35): shading changes
    lightness, not hue, and the grey background and the faint ghosts are unsaturated."""
    r, g, b = ((color >> 16) & 255) / 255, ((color >> 8) & 255) / 255, (color & 255) / 255
    h0 = colorsys.rgb_to_hsv(r, g, b)[0]
    x = img.reshape(-1, 3) / 255.0
    mx, mn = x.max(axis=1), x.min(axis=1)
    sat = np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-9), 0)
    import matplotlib.colors as mc

    hue = mc.rgb_to_hsv(x)[:, 0]
    dh = np.minimum(np.abs(hue - h0), 1 - np.abs(hue - h0))
    return int(np.sum((dh < 15 / 360) & (sat > 0.35)))


@pytest.fixture(scope="module")
def mode_page(tmp_path_factory):
    from maneuver.scenario import load_scenario
    from maneuver.viewer.frames import frames_from_modes
    from modal_db import assemble, build_structure, system_modes

    st = build_structure(load_scenario(ROOT / "scenarios/paper/l_beam_case2.toml"))
    q = st.scenario.q0
    asm = assemble(st, q)
    fr = frames_from_modes(st, q, system_modes(asm, 2), 0, asm=asm, period_s=2.0)
    path = tmp_path_factory.mktemp("browser") / "l_beam_mode1.html"
    write_html(path, fr)
    return path, fr


def test_offline_page_draws_the_structure_and_moves(mode_page, tmp_path):
    path, fr = mode_page
    # a quarter and three quarters of the 2 s display period: the two extreme deflections
    shots, browser = screenshots(path, [0.5, 1.5], binary=CHROMIUM)
    (tmp_path / "t0.5.png").write_bytes(shots[0])
    (tmp_path / "t1.5.png").write_bytes(shots[1])
    print(f"\n[browser] screenshots in {tmp_path}")
    a, b = rgb(shots[0]), rgb(shots[1])
    assert a.shape == (700, 1000, 3)
    # non-blank: many pixels far (40 levels) from grey; the background is a grey gradient
    grey = a.mean(axis=2, keepdims=True)
    drawn = np.abs(a - grey).max(axis=2) > 40
    assert drawn.sum() > 2000, drawn.sum()
    for name, body in fr.bodies.items():
        n = hue_pixels(a, body.color)
        print(f"[browser] {name} (#{body.color:06x}): {n} pixels of its colour")
        assert n > 500, (name, n)  # a 10 m tube across a 1000 px view covers thousands
    # control: a colour that is not in the scene (bluish green, the third body's) is not found
    assert hue_pixels(a, 0x009E73) < 50
    # the two times differ where B2 (mode 1: B2 bending) moves: thousands of pixels
    changed = np.abs(a - b).max(axis=2) > 30
    print(f"[browser] pixels that differ between t = 0.5 s and 1.5 s: {changed.sum()}")
    assert changed.sum() > 1000
    outside = outside_requests(browser, path.resolve().as_uri())
    print(f"[browser] requests: {len(browser.requests)}, outside the file: {outside}")
    assert len(browser.requests) > 10  # the page and its inline commands were seen
    assert outside == []
    assert not [c for c in browser.console if c.startswith("exception")], browser.console


def test_the_request_check_sees_an_outside_request(tmp_path):
    """Control for the check above: a page loading an image from a (closed) local port is
    caught."""
    page = tmp_path / "leaky.html"
    page.write_text('<html><body><img src="http://127.0.0.1:9/x.png"></body></html>')
    with Browser(CHROMIUM) as b:
        b.open(page.resolve().as_uri())
    assert outside_requests(b, page.resolve().as_uri()) == ["http://127.0.0.1:9/x.png"]
