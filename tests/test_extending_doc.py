"""docs/extending.md says what is: its python blocks run in order, and its kind example is the shipped
kind's code."""

import re

from scripts import ROOT

DOC = ROOT / "docs" / "extending.md"


def test_the_python_blocks_run():
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)
    assert len(blocks) >= 6
    namespace = {"__name__": "extending_doc"}
    try:
        for block in blocks:
            exec(compile(block, str(DOC), "exec"), namespace)
    finally:
        from theograph.model import distortion

        distortion.MODELS.pop("division", None)  # the example's lens model is not part of the package


def test_the_kind_example_is_the_shipped_module():
    text = DOC.read_text()
    example = re.search(r"## 1\..*?```\n(.*?)```", text, re.S).group(1)
    module = (ROOT / "theograph" / "kinds" / "scale_bar.py").read_text()
    for line in example.splitlines()[1:]:
        assert line in module.splitlines(), line
