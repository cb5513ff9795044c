"""The SVG plotting helper: valid XML, every series drawn where its data say, ticks at nice values."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from theograph.errors import InputError
from theograph.report.plotting import Axes, Series, figure_svg, line_plot, log_ticks, nice_ticks, save_svg

NS = {"s": "http://www.w3.org/2000/svg"}


def parse(svg):
    return ET.fromstring(svg.encode("utf-8"))


def test_nice_and_log_ticks():
    assert np.allclose(nice_ticks(0, 20), [0, 5, 10, 15, 20])
    assert np.allclose(nice_ticks(0, 1), [0, 0.2, 0.4, 0.6, 0.8, 1.0])
    assert np.allclose(nice_ticks(-3, 7, n=5), [-2, 0, 2, 4, 6])
    t = nice_ticks(0, 4000)
    assert t[0] == 0 and t[-1] == 4000 and np.allclose(np.diff(t), 1000)
    assert np.allclose(log_ticks(1e-2, 1e3), [1e-2, 1e-1, 1, 10, 100, 1000])
    assert np.allclose(log_ticks(2, 30), [2, 5, 10, 20])
    with pytest.raises(InputError):
        log_ticks(0, 1)


def test_line_plot_is_xml_with_every_series_at_its_data():
    x = np.arange(0, 21.0)
    y1 = 2 * x + 1
    y2 = np.sqrt(x)
    y2[5] = np.nan  # a gap
    svg = line_plot([Series(x, y1, "doc RMS"), Series(x, y2, "rig <RMS> & sigma", dash="4,2")],
                    title="alpha", xlabel="noise [mm]", ylabel="RMS [\"]")
    root = parse(svg)
    assert root.tag == "{http://www.w3.org/2000/svg}svg"
    groups = root.findall(".//s:g[@class='series']", NS)
    assert [g.get("data-label") for g in groups] == ["doc RMS", "rig <RMS> & sigma"]
    lines1 = groups[0].findall("s:polyline", NS)
    lines2 = groups[1].findall("s:polyline", NS)
    assert len(lines1) == 1 and len(lines2) == 2  # the NaN breaks the second line
    assert lines2[0].get("stroke-dasharray") == "4,2"
    pts = np.array([[float(v) for v in p.split(",")] for p in lines1[0].get("points").split()])
    assert pts.shape == (21, 2)
    # Linear in x and y: pixel coordinates are an affine map of the data (y grows downwards).
    assert np.allclose(np.diff(pts[:, 0], 2), 0, atol=0.021) and np.allclose(np.diff(pts[:, 1], 2), 0, atol=0.021)  # 0.01 px rounding
    assert pts[-1, 1] < pts[0, 1]
    texts = [t.text for t in root.iter("{http://www.w3.org/2000/svg}text")]
    assert "alpha" in texts and "noise [mm]" in texts and "rig <RMS> & sigma" in texts
    assert "20" in texts and "0" in texts  # x ticks


def test_log_axis_and_figure_grid(tmp_path):
    x = np.linspace(0, 1, 11)
    panels = [Axes([Series(x, 10 ** (3 * x), "a"), Series(x, np.r_[0.0, 10 ** (3 * x[1:])] / 2, "b")],
                   title=f"p{i}", log_y=True) for i in range(5)]
    svg = figure_svg(panels, ncols=3, title="five panels")
    root = parse(svg)
    assert len(root.findall(".//s:g[@class='axes']", NS)) == 5
    # The shared legend lists the first panel's series once; no legend inside the panels.
    legends = root.findall(".//s:g[@class='legend']", NS)
    assert len(legends) == 1
    assert [t.text for t in legends[0].iter("{http://www.w3.org/2000/svg}text")] == ["a", "b"]
    # On a log axis y = 10^(3x) is a straight line; the zero of series b is left out.
    first = root.findall(".//s:g[@class='series']", NS)[0].find("s:polyline", NS)
    pts = np.array([[float(v) for v in p.split(",")] for p in first.get("points").split()])
    assert np.allclose(np.diff(pts[:, 1], 2), 0, atol=0.021)
    second = root.findall(".//s:g[@class='series']", NS)[1].find("s:polyline", NS)
    assert len(second.get("points").split()) == 10
    texts = [t.text for t in root.iter("{http://www.w3.org/2000/svg}text")]
    assert "1000" in texts and "1" in texts
    p = save_svg(svg, tmp_path / "sub" / "fig.svg")
    assert parse(p.read_text()).tag.endswith("svg")
    with pytest.raises(InputError, match="at least one panel"):
        figure_svg([])
    with pytest.raises(InputError, match="values"):
        Series([1, 2], [1])
