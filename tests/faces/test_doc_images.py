"""The pictures in the README and docs/ are today's: each image's recipe (docs/make_images.py)
dry-runs again on the virtual clock and must record exactly what made the image
(docs/images/SOURCES.json: the protocol, the bench, the model, the water column and the
run's steps.csv). A change of behaviour that changes a run's record fails here until
`python docs/make_images.py` has drawn the images anew."""

from __future__ import annotations

import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.e2e, pytest.mark.slow]  # five dry runs

ROOT = Path(__file__).parents[2]


def load_script():
    spec = importlib.util.spec_from_file_location("make_images", ROOT / "docs" / "make_images.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_every_image_the_docs_show_is_made_by_a_recipe_and_recorded():
    script = load_script()
    shown = set()
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        shown |= set(re.findall(r"images/([\w.-]+\.png)", page.read_text(encoding="utf-8")))
    made = {name for recipe in script.RECIPES for name in recipe.images.values()}
    assert shown <= made, f"images no recipe makes: {sorted(shown - made)}"
    recorded = json.loads((ROOT / "docs" / "images" / "SOURCES.json").read_text(encoding="utf-8"))
    assert made == set(recorded)


def test_no_image_is_stale(tmp_path):
    script = load_script()
    problems = script.stale(script.RECIPES, tmp_path)
    assert not problems, "\n".join(problems + ["run: python docs/make_images.py"])
