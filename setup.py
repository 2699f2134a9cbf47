"""setuptools hooks: every build generates the MAVLink dialect (autopilot/mavlink/dialect/build.py)
and, where a C compiler is found, compiles the drag-aware MPC's kernels
(autopilot/core/control/drag_aware/_kernels.c).

Everything else about the package is in pyproject.toml. A wheel, and so any ``pip install .``,
carries the generated module and its XML; an editable install imports the package from the
checkout, so there they are written into the checkout instead.

The kernels are optional: without a compiler (or with ``CC=false``) the build says so in one
line and the package flies the same floats in Python (autopilot/core/control/drag_aware/kernels.py).
They are built on the stable ABI (Python 3.11 and later), so one wheel serves every Python.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py

DIALECT_PACKAGE = Path("autopilot", "mavlink", "dialect")
LIMITED_API = "0x030B0000"
"""Python 3.11's stable ABI: the buffer protocol the kernels read arrays with joined it there."""


def dialect_builder() -> ModuleType:
    """build.py loaded by path: importing the package would need its dependencies."""
    path = Path(__file__).resolve().parent / DIALECT_PACKAGE / "build.py"
    spec = importlib.util.spec_from_file_location("_delphin_dialect_build", path)
    if spec is None or spec.loader is None:
        raise RuntimeError(f"cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


class BuildPyWithDialect(build_py):
    def run(self) -> None:
        super().run()
        root = Path(__file__).resolve().parent if self.editable_mode else Path(self.build_lib)
        dialect_builder().generate(root / DIALECT_PACKAGE, byte_compile=self.editable_mode)


class OptionalKernels(build_ext):
    """build_ext that leaves the kernels out, with one line that says so, when they cannot be
    compiled (no compiler, no Python headers): the package then runs them in Python."""

    def run(self) -> None:
        try:
            super().run()
        except Exception as exc:  # any failure to find or run a compiler
            self._skipped(exc)

    def build_extension(self, ext: Extension) -> None:
        try:
            super().build_extension(ext)
        except Exception as exc:  # the compiler failed on this machine
            self._skipped(exc)

    @staticmethod
    def _skipped(exc: Exception) -> None:
        reason = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        print(
            "delphin-autopilot: compiled kernels not built "
            f"({reason}); the drag-aware MPC runs them in Python",
            file=sys.stderr,
        )


# The drag-aware MPC's float recursions. No product and sum may be fused into one rounding
# (-ffp-contract=off): the kernels must give the floats of their Python twins on every machine,
# aarch64 included (where GCC fuses by default).
KERNELS = Extension(
    "autopilot.core.control.drag_aware._kernels",
    sources=["autopilot/core/control/drag_aware/_kernels.c"],
    extra_compile_args=["-O2", "-ffp-contract=off"],
    define_macros=[("Py_LIMITED_API", LIMITED_API)],
    py_limited_api=True,
)

setup(
    cmdclass={"build_py": BuildPyWithDialect, "build_ext": OptionalKernels},
    ext_modules=[KERNELS],
    options={"bdist_wheel": {"py_limited_api": "cp311"}},
)
