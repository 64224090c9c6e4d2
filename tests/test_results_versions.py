"""results.versions(): every package named, and this package's version when it is not pip-installed."""

import importlib.metadata

from lapsrl_mjx import __version__, results


def test_versions_name_every_package():
    v = results.versions()
    assert set(results.PACKAGES) <= set(v) and v["python"]
    assert v["lapsrl_mjx"].startswith(__version__)


def test_versions_from_a_source_tree(monkeypatch):
    real = importlib.metadata.version

    def version(name):
        if name == "lapsrl_mjx":
            raise importlib.metadata.PackageNotFoundError(name)
        return real(name)

    monkeypatch.setattr(importlib.metadata, "version", version)
    v = results.versions()
    assert v["lapsrl_mjx"] == f"{__version__} (source tree)"
    assert v["jax"] == real("jax")
