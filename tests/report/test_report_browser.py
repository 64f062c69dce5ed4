"""The post-flight page in a real browser: Debian's headless chromium over the DevTools protocol
(127.0.0.1 only). No console errors, every plot drawn (non-empty SVG), the verdict names the
damaged rotor; a screenshot of each page is kept in build/test-artifacts/report/."""

from __future__ import annotations

import shutil
from html.parser import HTMLParser
from pathlib import Path

import pytest

pytest.importorskip("plotly", reason="the report needs the fleet extra: pip install '.[fleet]'")
pytest.importorskip("websockets", reason="the browser test needs the fleet extra")

from report_cdp import Browser, chromium_path  # noqa: E402

from monitor.report.page import write_page  # noqa: E402
from monitor.report.record import replay_log  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "tests" / "fixtures" / "daemon"
ARTIFACTS = ROOT / "build" / "test-artifacts" / "report"
PLOTS = ("severity", "states", "rotors", "attitude", "frame", "path")

# per plot: its SVG drawn (the number of SVG elements inside its plot area)
DRAWN_JS = """
(() => {
  const out = {};
  for (const d of document.querySelectorAll('.js-plotly-plot')) {
    const svg = d.querySelector('svg.main-svg');
    const box = svg ? svg.getBoundingClientRect() : {width: 0, height: 0};
    out[d.id] = {
      marks: d.querySelectorAll('.plot path, .plot .point, .barlayer path, .scatterlayer path')
        .length,
      width: box.width, height: box.height,
    };
  }
  return out;
})()
"""


@pytest.fixture(scope="module")
def chromium() -> str:
    exe = chromium_path()
    if exe is None:
        pytest.skip("no chromium on this machine (apt-get install -y chromium; .ci/run does)")
    return exe


@pytest.fixture(scope="module")
def pages(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("pages")
    return {
        name: write_page(replay_log(FIXTURES / f"{name}.bin"), out, name)
        for name in ("hover_r4_tip15_at15s", "hover_healthy")
    }


def _load(chromium: str, page: Path) -> tuple[dict[str, dict[str, float]], str, str, list[str]]:
    """Per plot what is drawn, the verdict, the rotors it names, and the errors seen (console,
    exceptions, and any request for something not in the file itself)."""
    with Browser(chromium, width=1280, height=1000) as b:
        b.open(page.resolve().as_uri())
        b.evaluate("new Promise(r => setTimeout(r, 500))")  # plotly draws after load
        drawn = b.evaluate(DRAWN_JS)
        verdict = b.evaluate("document.getElementById('verdict').textContent")
        rotors = b.evaluate("document.getElementById('verdict').dataset.rotors")
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        b.screenshot(ARTIFACTS / f"{page.stem}.png")
        outside = [u for u in b.requests if not u.startswith(("file://", "data:", "blob:"))]
        return drawn, verdict, rotors, list(b.errors) + [f"request: {u}" for u in outside]


def test_damaged_rotor_page_renders_and_names_rotor_4(
    chromium: str, pages: dict[str, Path]
) -> None:
    drawn, verdict, rotors, errors = _load(chromium, pages["hover_r4_tip15_at15s"])
    assert errors == []
    assert sorted(drawn) == sorted(f"plot-{p}" for p in PLOTS)
    for name, d in drawn.items():
        assert d["width"] > 100 and d["height"] > 100, name
        assert d["marks"] > 0, f"{name}: nothing drawn"
    assert rotors == "4"
    assert verdict.startswith("Rotor 4 FAULT")
    assert "First alert at t = " in verdict
    shot = ARTIFACTS / "hover_r4_tip15_at15s.png"
    assert shot.stat().st_size > 50_000  # a page, not a blank


def test_healthy_page_names_no_rotor(chromium: str, pages: dict[str, Path]) -> None:
    drawn, verdict, rotors, errors = _load(chromium, pages["hover_healthy"])
    assert errors == []
    assert all(d["marks"] > 0 for d in drawn.values())
    assert rotors == ""
    assert verdict.startswith("All 6 rotors HEALTHY")


class _Refs(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.refs: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag in ("script", "img", "iframe") and a.get("src"):
            self.refs.append(f"{tag} {a['src']}")
        if tag == "link" and a.get("href"):
            self.refs.append(f"link {a['href']}")


def test_page_is_self_contained(pages: dict[str, Path]) -> None:
    """No script, style or image by reference: everything is inline, so it opens offline."""
    refs = _Refs()
    refs.feed(pages["hover_r4_tip15_at15s"].read_text())
    assert refs.refs == []


def test_a_broken_page_is_caught(chromium: str, tmp_path: Path) -> None:
    """The test's own check: a page that throws is seen as an error."""
    page = tmp_path / "bad.html"
    page.write_text("<html><body><script>console.error('boom'); undefined_fn();</script></body>")
    with Browser(chromium) as b:
        b.open(page.as_uri())
        b.evaluate("1")
        assert any("boom" in e for e in b.errors)
        assert any("undefined_fn" in e for e in b.errors)


def test_chromium_flags_keep_it_off_the_network() -> None:
    from report_cdp import FLAGS

    for flag in (
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--disable-quic",
    ):
        assert flag in FLAGS
    assert "--remote-debugging-address=127.0.0.1" in FLAGS
    assert shutil.which("chromium") is None or chromium_path() is not None


def test_a_browser_that_fails_to_start_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError, match="exited"):
        Browser("/bin/false")
