"""modelica/SIPCosim follows the Modelica Association's library layout, and the generated files
are what modelica/generate.py writes from the current data (so the .mo cannot drift)."""

from __future__ import annotations

import functools
import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PKG = ROOT / "modelica" / "SIPCosim"
CLASS_RE = re.compile(r"^(?:partial\s+|final\s+)*(package|model|block|record|connector|function|type)\s+(\w+)", re.M)


def _generator():
    spec = importlib.util.spec_from_file_location("sipcosim_generate", ROOT / "modelica" / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_generated_files_are_up_to_date():
    stale = [str(p.relative_to(ROOT)) for p, text in _generator().generated_files().items()
             if not p.is_file() or p.read_text(encoding="utf-8") != text]
    assert not stale, f"run `python modelica/generate.py`: {stale}"


@pytest.mark.parametrize("folder", sorted(p for p in PKG.rglob("*") if p.is_dir()) + [PKG], ids=lambda p: p.name)
def test_folder_is_a_package_with_order_and_one_class_per_file(folder):
    within = ".".join(folder.relative_to(PKG.parent).parts)
    pkg = (folder / "package.mo").read_text(encoding="utf-8")
    assert CLASS_RE.search(pkg).groups() == ("package", folder.name)
    files = sorted(p for p in folder.glob("*.mo") if p.name != "package.mo")
    subdirs = sorted(p.name for p in folder.iterdir() if p.is_dir())
    order = (folder / "package.order").read_text(encoding="utf-8").split()
    assert sorted(order) == sorted([f.stem for f in files] + subdirs)
    for f in files:
        text = f.read_text(encoding="utf-8")
        assert re.search(rf"^within {re.escape(within)};", text, re.M), f"{f.name}: within {within}"
        classes = CLASS_RE.findall(text)
        assert len(classes) == 1 and classes[0][1] == f.stem, f"{f.name}: one class named {f.stem}"
        assert f"end {f.stem};" in text
        assert "Documentation(info=" in text or classes[0][0] == "record" and "extends LinkData" in text


def test_no_library_is_needed_and_units_are_written_out():
    for f in PKG.rglob("*.mo"):
        text = f.read_text(encoding="utf-8")
        assert "Modelica." not in text.replace("Modelica.Units.SI", ""), f"{f.name} uses the MSL"
        for decl in re.findall(r"^\s*(?:final |parameter |input |output |discrete )*Real [^;]*;", text, re.M):
            assert "unit=" in decl.replace(" ", ""), f"{f.name}: {decl.strip()[:80]} has no unit"


# Every model and block is either translated and checked (sip_plants.from_modelica.MODELS, see
# and tests/modelica/conftest.py CONTINUOUS, see test_translation.py) or listed here with the reason pymoca cannot translate it; the reason is
# verified, and the class must still parse and flatten.
NOT_TRANSLATED = {  # class -> pymoca's first error (sample() is the one behind all of them)
    "SIPCosim.Blocks.Sensors": "'MX' object has no attribute '__div__'",  # '/' in bindings, then sample()
    "SIPCosim.Blocks.Disturbance": "Unknown function sample",
    "SIPCosim.Examples.JointPD": "Unknown function sample",
    "SIPCosim.Examples.RobotWithSensorsAndDisturbance": None,  # holds Blocks.Sensors: flattened only
}


def _classes():
    out = {}
    for f in PKG.rglob("*.mo"):
        if f.name == "package.mo":
            continue
        kind, name = CLASS_RE.search(f.read_text(encoding="utf-8")).groups()
        out[".".join(f.relative_to(PKG.parent).with_suffix("").parts)] = kind
    return out


def test_every_model_is_translated_or_listed_with_its_reason():
    from .conftest import CONTINUOUS

    models = {n for n, kind in _classes().items() if kind in ("model", "block")}
    assert models == set(CONTINUOUS.values()) | set(NOT_TRANSLATED)


@pytest.mark.parametrize("name", sorted(NOT_TRANSLATED))
def test_sampled_classes_flatten_and_fail_translation_for_the_listed_reason(name):
    from pymoca import ast
    from pymoca.tree import flatten

    from sip_plants.from_modelica import ModelicaError, translate

    flat = flatten(_parsed_tree(), ast.ComponentRef.from_string(name)).classes[name]
    assert flat.equations  # the when-clauses survive flattening
    if NOT_TRANSLATED[name]:
        with pytest.raises(ModelicaError, match=NOT_TRANSLATED[name]):
            translate(name)


@functools.lru_cache(maxsize=1)
def _parsed_tree():
    """The whole package parsed by pymoca (flatten() does not modify it)."""
    from pymoca import parser

    tree = None
    for f in sorted(PKG.rglob("*.mo")):
        parsed = parser.parse(f.read_text(encoding="utf-8"))
        tree = parsed if tree is None else (tree.extend(parsed) or tree)
    return tree
