"""The installed package's metadata: the licence, and the `gym` extra that brings Gymnasium
(`pip install "./crates/py[gym]"`)."""

import re
from importlib import metadata


def test_the_gym_extra_brings_gymnasium_and_the_licence_is_named():
    md = metadata.metadata("aeroscrew")
    assert "gym" in (md.get_all("Provides-Extra") or [])
    requires = md.get_all("Requires-Dist") or []
    gym = [r for r in requires if re.match(r"gymnasium\b", r)]
    assert gym and all(re.search(r"""extra\s*==\s*["']gym["']""", r) for r in gym), requires
    licence = md.get("License-Expression") or md.get("License")
    assert licence == "MIT OR Apache-2.0", dict(md)
