"""Every public callable is documented the numpydoc way, and the project stands alone."""
import dataclasses
import enum
import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import pytest

import stictiontools

ROOT = Path(__file__).resolve().parent.parent
MODULES = [m.name for m in pkgutil.walk_packages(stictiontools.__path__, "stictiontools.")
           if not m.name.endswith("__main__")]


def public():
    for name in MODULES:
        mod = importlib.import_module(name)
        for attr in getattr(mod, "__all__", []):
            obj = getattr(mod, attr, None)
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__ == name:
                yield f"{name}.{attr}", obj


def _commented_fields(cls):
    """Dataclass fields documented by a ``#:`` comment on their line."""
    try:
        src = inspect.getsource(cls)
    except (OSError, TypeError):
        return set()
    return set(re.findall(r"^\s+(\w+)\s*:[^\n]*#:", src, re.M))


def undocumented(obj):
    doc = inspect.getdoc(obj) or ""
    if not doc:
        return "no docstring"
    if inspect.isclass(obj) and (issubclass(obj, enum.Enum)
                                 or getattr(obj, "_is_protocol", False)):
        return ""                      # not constructed by users: members are the doc
    if dataclasses.is_dataclass(obj):
        fields = {f.name for f in dataclasses.fields(obj)}
        listed = set(re.findall(r"^(\w+)(?:, \w+)* :", doc, re.M))
        listed |= {w for line in re.findall(r"^([\w, ]+) :", doc, re.M)
                   for w in line.replace(" ", "").split(",")}
        missing = fields - listed - _commented_fields(obj)
        return f"fields without a description: {sorted(missing)}" if missing else ""
    try:
        params = [p for p in inspect.signature(obj).parameters if p != "self"]
    except (TypeError, ValueError):
        params = []
    if params and "Parameters\n" not in doc:
        return f"takes {params} but has no Parameters section"
    return ""


CALLABLES = sorted(public())


@pytest.mark.parametrize("name, obj", CALLABLES, ids=[n for n, _ in CALLABLES])
def test_public_callable_is_documented(name, obj):
    problem = undocumented(obj)
    assert not problem, f"{name}: {problem}"


def test_nothing_points_outside_the_project():
    files = [p for p in ROOT.rglob("*") if p.is_file() and ".venv" not in p.parts
             and ".git" not in p.parts and "results" not in p.parts
             and p.suffix in {".py", ".md", ".ipynb", ".cfg", ".toml", ".txt"}
             and p.name != Path(__file__).name]
    bad = [str(p.relative_to(ROOT)) for p in files
           if re.search(r"NOTES\.md|DESIGN\.md|\.\./shared", p.read_text(errors="ignore"))]
    assert not bad, f"files that refer to what users do not have: {bad}"
