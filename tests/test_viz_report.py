import io
import re

import numpy as np
import pytest

from approxlab.viz.report import Report

from .browser import ARTIFACTS, console_errors, headless_chromium, network_requests


def _png(color):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(2, 2))
    ax.imshow(np.full((8, 8, 3), color, dtype=float))
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def _report(tmp_path):
    import plotly.graph_objects as go

    r = Report("test report", "subtitle")
    r.heading("images").image(_png([0.2, 0.4, 0.6]), "a plot")
    r.section().heading("flip")
    r.flipper({"reference": _png([1, 0, 0]), "approx": _png([0, 1, 0])}, "flip me")
    r.section().heading("table").table([{"method": "a", "flip": 0.1234567}])
    r.plotly(go.Figure(go.Scatter(x=[0, 1], y=[1, 0])))
    return r.write(tmp_path / "report.html")


def test_report_is_self_contained(tmp_path):
    path = _report(tmp_path)
    text = path.read_text()
    # plotly.js mentions URLs in its strings; what matters is that no element loads one (the
    # browser test checks the requests themselves).
    markup = re.sub(r"<script>.*?</script>", "", text, flags=re.S)
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", markup)
    assert markup.count("data:image/png;base64,") == 3
    assert "0.1235" in text


@pytest.mark.slow
def test_report_in_headless_chromium(tmp_path):
    path = _report(tmp_path)
    with headless_chromium() as driver:
        driver.get(path.as_uri())
        flip = driver.find_element("css selector", ".flipper")
        visible = [i for i in flip.find_elements("tag name", "img") if i.is_displayed()]
        assert [i.get_attribute("alt") for i in visible] == ["reference"]
        visible[0].click()
        visible = [i for i in flip.find_elements("tag name", "img") if i.is_displayed()]
        assert [i.get_attribute("alt") for i in visible] == ["approx"]
        plots = driver.find_elements("css selector", ".js-plotly-plot .main-svg")
        assert plots, "the plotly figure did not render"
        ARTIFACTS.mkdir(exist_ok=True)
        driver.save_screenshot(str(ARTIFACTS / "report-unit.png"))
        assert console_errors(driver) == []
        assert network_requests(driver) == []
