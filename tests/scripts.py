"""Loading the repository's scripts (examples/, bench/) as modules, by path, for the tests to run."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
BENCH = ROOT / "bench"


def load_script(path: Path, name: str | None = None):
    """A fresh module executed from ``path`` (named ``name``, default its file's stem)."""
    spec = importlib.util.spec_from_file_location(name or Path(path).stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
