"""What the package index and a user's pip see: the licence, the metadata, the pins."""

import re
import tomllib
from importlib.metadata import version
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def test_the_declared_mit_licence_is_shipped_as_a_file():
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "Copyright (c) 2026 can-mass developers" in text
    assert PROJECT["license"] == {"text": "MIT"}
    assert "License :: OSI Approved :: MIT License" in PROJECT["classifiers"]


def test_classifiers_name_the_python_versions_and_urls_are_absolute():
    classifiers = PROJECT["classifiers"]
    assert "Programming Language :: Python :: 3.11" in classifiers
    assert "Typing :: Typed" in classifiers
    assert {"Source", "Documentation"} <= PROJECT["urls"].keys()
    assert all(url.startswith("https://") for url in PROJECT["urls"].values())


def test_the_long_description_is_short_and_has_no_repository_relative_link():
    readme = PROJECT["readme"]
    assert readme["content-type"] == "text/markdown" and readme["file"] != "README.md"
    text = (ROOT / readme["file"]).read_text()
    assert len(text) < (ROOT / "README.md").read_text().__len__() / 4
    links = re.findall(r"\]\(([^)]+)\)", text) + re.findall(r"\b(?:https?://|www\.)\S+", text)
    assert links, "it points to the source and the ICD"
    assert all(link.startswith("https://") for link in links), links


def _requirement(extra: str, name: str) -> str:
    return next(r for r in PROJECT["optional-dependencies"][extra] if r.startswith(name))


def test_python_can_remote_is_pinned_to_the_minor_version_installed():
    # bus_server.py uses its private internals: a new minor version may change them.
    pin = _requirement("remote", "python-can-remote")
    lower, upper = re.fullmatch(r"python-can-remote>=(\d+\.\d+),<(\d+\.\d+)", pin).groups()
    major, minor = (int(p) for p in version("python-can-remote").split(".")[:2])
    assert lower == f"{major}.{minor}" and upper == f"{major}.{minor + 1}"


def test_ci_installs_the_lowest_direct_versions_of_the_core_dependencies():
    # .ci/run's second venv: each core dependency at the lowest version pyproject allows.
    ci = (ROOT / ".ci" / "run").read_text()
    for requirement in PROJECT["dependencies"]:
        bound = requirement.split("#")[0].strip()
        name, lowest = re.fullmatch(r"([\w-]+)>=([\d.]+)", bound).groups()
        assert f"'{name}=={lowest}.*'" in ci, (name, lowest)
