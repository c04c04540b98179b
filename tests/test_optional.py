"""Optional dependencies: one import helper, one message naming the extra (rsis_gym.optional)."""

import pytest

from rsis_gym import optional


def test_require_returns_the_module():
    assert optional.require("scipy.optimize", "a test").__name__ == "scipy.optimize"


def test_a_missing_extra_names_what_to_install(monkeypatch):
    monkeypatch.setitem(optional.EXTRAS, "no_such_module_xyz", "rl")
    with pytest.raises(ImportError, match=r"the bench needs no_such_module_xyz, from the optional extra 'rl': "
                                          r"pip install 'rsis-gym\[rl\]'"):
        optional.require("no_such_module_xyz.sub", "the bench")


def test_only_declared_extras_are_optional():
    with pytest.raises(KeyError, match="not an optional dependency"):
        optional.require("numpy", "a test")


def test_every_extra_named_is_declared_in_the_distribution():
    import re
    from importlib.metadata import requires

    declared = set()  # (module name, extra) from Requires-Dist lines such as 'ray>=2.9; extra == "ray"'
    for line in requires("rsis-gym") or []:
        m = re.match(r"([A-Za-z0-9_.-]+).*extra == \"(\w+)\"", line)
        if m:
            declared.add((m[1].lower().replace("-", "_"), m[2]))
    for module, extra in optional.EXTRAS.items():
        assert (module, extra) in declared, (module, extra)
