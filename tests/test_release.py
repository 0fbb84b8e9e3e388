"""A release a user can cite: one version everywhere, the license, the changelog per id."""

import re
import tomllib

import gymnasium as gym
import yaml
from codeblocks import ROOT

import cranegym


def workspace_version() -> str:
    return tomllib.loads((ROOT / "Cargo.toml").read_text())["workspace"]["package"]["version"]


def test_one_version_for_the_crates_the_package_and_the_citation():
    version = workspace_version()
    python = tomllib.loads((ROOT / "bindings" / "python" / "pyproject.toml").read_text())["project"]
    # The package's version is read from Cargo at build time, not written twice.
    assert "version" not in python and python["dynamic"] == ["version"]
    assert cranegym.__version__ == version
    for crate in ("env", "bindings/python", "bindings/shm"):
        assert tomllib.loads((ROOT / crate / "Cargo.toml").read_text())["package"]["version"] == {"workspace": True}, crate
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert citation["version"] == version and citation["cff-version"] == "1.2.0" and citation["authors"]
    released = re.findall(r"^## \[(\d+\.\d+\.\d+)\] - (\d{4}-\d{2}-\d{2})$", (ROOT / "CHANGELOG.md").read_text(), flags=re.MULTILINE)
    assert released and released[0] == (version, str(citation["date-released"])), "the changelog's latest release is the citation's"


def test_the_license_is_apache_2_everywhere():
    assert "Apache License\n                           Version 2.0, January 2004" in (ROOT / "LICENSE").read_text()
    assert tomllib.loads((ROOT / "Cargo.toml").read_text())["workspace"]["package"]["license"] == "Apache-2.0"
    assert tomllib.loads((ROOT / "bindings" / "python" / "pyproject.toml").read_text())["project"]["license"] == "Apache-2.0"
    # Each package carries the text (cargo package and maturin's sdist take files inside the package).
    for package in ("env", "bindings/python", "bindings/shm"):
        assert (ROOT / package / "LICENSE").read_text() == (ROOT / "LICENSE").read_text(), package


def test_the_changelog_has_an_entry_for_every_registered_id():
    text = (ROOT / "CHANGELOG.md").read_text()
    assert text.startswith("# Changelog\n") and "\n## [Unreleased]\n" in text
    for env_id in (i for i in gym.registry if i.startswith("cranegym/")):
        assert f"\n### `{env_id}`\n" in text, f"CHANGELOG.md has no section for {env_id}"
