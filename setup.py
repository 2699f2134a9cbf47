"""setuptools hooks: every build generates the MAVLink dialect (autopilot/mavlink/dialect/build.py)
and compiles the drag-aware MPC's kernels (autopilot/core/drag_aware/_kernels.c).

Everything else about the package is in pyproject.toml. A wheel, and so any ``pip install .``,
carries the generated module and its XML; an editable install imports the package from the
checkout, so there they are written into the checkout instead.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

from setuptools import Extension, setup
from setuptools.command.build_py import build_py

DIALECT_PACKAGE = Path("autopilot", "mavlink", "dialect")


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


# The drag-aware MPC's float recursions (autopilot/core/drag_aware/_kernels.c). No product and sum
# may be fused into one rounding (-ffp-contract=off): the kernels must give the floats the Python
# code they replace gave, on every machine, aarch64 included (where GCC fuses by default).
KERNELS = Extension(
    "autopilot.core.drag_aware._kernels",
    sources=["autopilot/core/drag_aware/_kernels.c"],
    extra_compile_args=["-O2", "-ffp-contract=off"],
)

setup(cmdclass={"build_py": BuildPyWithDialect}, ext_modules=[KERNELS])
