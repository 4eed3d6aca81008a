"""The curated public API of the stage packages: every listed name exists, and importing a
package loads none of its modules."""

from __future__ import annotations

import importlib
import inspect
import subprocess
import sys

import pytest

PACKAGES = ("myomesh.solver", "myomesh.meshing", "myomesh.imaging")
HEAVY = ("numba", "scipy", "SimpleITK", "meshio", "pyvista", "skimage", "trimesh")


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_is_a_function_or_class(package):
    module = importlib.import_module(package)
    assert module.__all__, package
    for name in module.__all__:
        value = getattr(module, name)
        assert inspect.isfunction(value) or inspect.isclass(value), f"{package}.{name}"
        assert name in dir(module)


@pytest.mark.parametrize("package", PACKAGES)
def test_an_unknown_name_is_an_attribute_error(package):
    with pytest.raises(AttributeError, match="no_such_name"):
        importlib.import_module(package).no_such_name     # noqa: B018


def _run(code: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    return done.stdout.strip()


def test_importing_the_packages_loads_no_submodule_and_no_heavy_library():
    loaded = _run("import sys, myomesh.solver, myomesh.meshing, myomesh.imaging\n"
                  "print(' '.join(sorted(sys.modules)))").split()
    ours = {m for m in loaded if m.startswith("myomesh.")}
    # myomesh.numba_cache and myomesh.threads run on ``import myomesh``: they must precede any
    # import of numba or MKL
    assert ours == {"myomesh.lazy", "myomesh.numba_cache", "myomesh.threads", *PACKAGES}
    assert not [m for m in loaded if m.split(".")[0] in HEAVY]


def test_a_name_shared_with_its_module_stays_the_function():
    """``myomesh.solver.solve`` (module and function) and ``myomesh.imaging.segment``: the
    package attribute is the function even when the submodule was imported first."""
    out = _run("import myomesh.solver.solve, myomesh.imaging.segment\n"
               "from myomesh.solver import solve\n"
               "from myomesh.imaging import segment\n"
               "import myomesh.solver, myomesh.imaging\n"
               "print(solve.__module__, segment.__module__,\n"
               "      myomesh.solver.solve is solve, myomesh.imaging.segment is segment)")
    assert out == "myomesh.solver.solve myomesh.imaging.segment True True"


def test_star_import_gives_the_public_names():
    out = _run("from myomesh.solver import *\n"
               "print(load_deck.__name__, solve.__name__, Model.__name__, read_frames.__name__)")
    assert out == "load_deck solve Model read_frames"
