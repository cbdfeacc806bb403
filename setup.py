"""Build hook: puts the shipped resources and the build's git version into the wheel and the sdist.

The resources are listed once, in ``src/akhcfs_sumo/resources.py`` (loaded here by its path, without importing the
package). ``build_py`` copies each one's files into the package of the build tree (the checkout's top-level folders
to ``akhcfs_sumo/_resources/<folder>``) and writes ``akhcfs_sumo/_build_info.json`` (git commit and ``git describe``
of the source checkout), which ``akhcfs_sumo.paths`` and ``akhcfs_sumo.provenance`` read through
``importlib.resources`` once installed; an editable install builds no copies (the package then reads the repository
folders and asks git). ``sdist`` adds the same files at their checkout paths, and writes the version to
``akhcfs_build_info.json`` at the top of the tarball, so that a wheel built from the sdist still records the commit.

It also builds the batch driver's C++ fast step, ``akhcfs_sumo.sim._fast_step`` (``csrc/fast_step.cpp`` with
nanobind's own library compiled in), against the headers of the installed eclipse-sumo wheel and linked to the
libsumo Python module's ``_libsumo.so`` (the library that runs the simulation; the run path looks beside the
installed package first, then in the build's libsumo folder). The extension is optional: where nanobind, the
SUMO headers or libsumo are missing from the building environment (pip's isolated build, for one), or the
compiler fails, the package is built without it and batches run on the pure-Python path
(``akhcfs_sumo.sim.fast_step`` says so on stderr). ``make setup`` builds it in place with the virtual environment.
Everything else is declared in ``pyproject.toml``.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py
from setuptools.command.sdist import sdist

HERE = Path(__file__).resolve().parent
PACKAGE = "akhcfs_sumo"
BUILD_INFO = "_build_info.json"
"""file inside the package that records the build's version"""
SDIST_BUILD_INFO = "akhcfs_build_info.json"
"""file at the top of an sdist that hands the version on to the wheel built from it"""


def _load_resources() -> ModuleType:
    """The package's list of resources (``akhcfs_sumo/resources.py``, standard library only), by its path."""
    spec = importlib.util.spec_from_file_location("akhcfs_resources", HERE / "src" / PACKAGE / "resources.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


RESOURCES = _load_resources()


def _git(root: Path, *args: str) -> str | None:
    """Output of one git command in ``root`` (without taking optional locks), or None if it fails."""
    try:
        res = subprocess.run(["git", "--no-optional-locks", "-C", str(root), *args], capture_output=True, text=True,
                             timeout=30, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return res.stdout.strip() if res.returncode == 0 and res.stdout.strip() else None


def git_version(root: Path) -> dict[str, str] | None:
    """Commit and ``git describe --always --dirty --abbrev=12`` of ``root`` if it is the top of a git checkout."""
    top = _git(root, "rev-parse", "--show-toplevel")
    if top is None or Path(top).resolve() != root.resolve():
        return None  # not a checkout, or a folder inside some other repository
    commit, describe = _git(root, "rev-parse", "HEAD"), _git(root, "describe", "--always", "--dirty", "--abbrev=12")
    if commit is None or describe is None:
        return None
    return {"git_commit": commit, "git_describe": describe}


def build_info(root: Path, version: str) -> dict[str, Any]:
    """What ``_build_info.json`` records: the checkout's git version, else the one an sdist carries, else none."""
    info: dict[str, Any] = {"version": version, "git_commit": None, "git_describe": None}
    git = git_version(root)
    if git is None and (root / SDIST_BUILD_INFO).is_file():
        git = json.loads((root / SDIST_BUILD_INFO).read_text())
    if git:
        info.update({k: git.get(k) for k in ("git_commit", "git_describe")})
    return info


def _copy(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.unlink(missing_ok=True)  # may be a hard link to the source file (an sdist's tree)
    shutil.copy2(src, dst)


class BuildPyWithResources(build_py):
    """``build_py`` that also copies the resources and writes the build info (not in editable mode)."""

    def run(self) -> None:
        """Build the Python files, then add the resource copies and the build info to the build tree."""
        super().run()
        if not self.editable_mode:
            base = Path(self.build_lib) / PACKAGE
            shutil.rmtree(base / RESOURCES.COPIES_DIR, ignore_errors=True)  # no stale copies from an earlier build
            for src, dst in self._targets():
                _copy(src, dst)
            info = build_info(HERE, self.distribution.get_version())
            (base / BUILD_INFO).write_text(json.dumps(info, indent=2, sort_keys=True) + "\n")

    def _targets(self) -> list[tuple[Path, Path]]:
        base = Path(self.build_lib) / PACKAGE
        return [(f.path, base / f.installed) for f in RESOURCES.shipped_files(HERE)]

    def get_outputs(self, include_bytecode: bool = True) -> list[str]:
        """The built files, the resource copies and the build info included."""
        outs = list(super().get_outputs(include_bytecode))
        if not self.editable_mode:
            outs += [str(dst) for _, dst in self._targets()]
            outs.append(str(Path(self.build_lib) / PACKAGE / BUILD_INFO))
        return list(dict.fromkeys(outs))


class SdistWithResources(sdist):
    """``sdist`` that adds the resources and records the checkout's git version (:data:`SDIST_BUILD_INFO`)."""

    def make_release_tree(self, base_dir: str, files: list[str]) -> None:
        """Lay out the sdist tree, then add the resources and write the git version beside ``setup.py``."""
        super().make_release_tree(base_dir, files)
        for f in RESOURCES.shipped_files(HERE):
            _copy(f.path, Path(base_dir) / f.source)
        git = git_version(HERE)
        if git is None and (HERE / SDIST_BUILD_INFO).is_file():  # an sdist rebuilt from an sdist
            git = json.loads((HERE / SDIST_BUILD_INFO).read_text())
        if git:
            target = Path(base_dir) / SDIST_BUILD_INFO
            target.unlink(missing_ok=True)  # may be a hard link to the source file
            target.write_text(json.dumps(git, indent=2, sort_keys=True) + "\n")


FAST_STEP = "akhcfs_sumo.sim._fast_step"
"""the batch driver's C++ fast step (``akhcfs_sumo.sim.fast_step`` loads and checks it)"""
FAST_STEP_SOURCES = ("csrc/fast_step.cpp", "csrc/nanobind_core.cpp")
"""its sources, relative to the repository root (MANIFEST.in ships them in the sdist)"""


def _package_dir(name: str) -> Path | None:
    """Folder of an installed package without importing it (libsumo's import loads all of SUMO)."""
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


def fast_step_extension() -> tuple[Extension | None, str]:
    """The fast step's :class:`Extension` and a line saying what is built, or None and why it is not."""
    try:
        import nanobind  # type: ignore[import-not-found]  # the build's own dependency ([dev])
    except ImportError:
        return None, "nanobind is not installed"
    sumo, libsumo = _package_dir("sumo"), _package_dir("libsumo")
    if sumo is None or not (sumo / "include" / "libsumo" / "Vehicle.h").is_file():
        return None, "the eclipse-sumo wheel's C++ headers (sumo/include/libsumo) are not installed"
    libs = sorted(libsumo.glob("_libsumo*.so")) if libsumo else []
    if not libs:
        return None, "the libsumo wheel's _libsumo.so is not installed"
    versions = {d: importlib.metadata.version(d) for d in ("libsumo", "eclipse-sumo", "nanobind")}
    nb = Path(nanobind.include_dir()).parent
    ext = Extension(
        FAST_STEP, sources=list(FAST_STEP_SOURCES), language="c++", optional=True,
        include_dirs=[str(nb / "include"), str(nb / "ext" / "robin_map" / "include"), str(nb / "src"),
                      str(sumo / "include")],
        define_macros=[("AKHCFS_LIBSUMO_VERSION", f'"{versions["libsumo"]}"'),
                       ("AKHCFS_HEADERS_VERSION", f'"{versions["eclipse-sumo"]}"'), ("NB_COMPACT_ASSERTIONS", None)],
        extra_compile_args=["-std=c++17", "-O2", "-fvisibility=hidden", "-fno-strict-aliasing"],
        # the very _libsumo.so that `import libsumo` loads: DT_NEEDED by file name, found through the run path
        # (the installed libsumo beside the installed package, else the one built against); never libsumocpp.so
        library_dirs=[str(libs[0].parent)], libraries=[f":{libs[0].name}"],
        runtime_library_dirs=["$ORIGIN/../../libsumo", str(libs[0].parent)],
    )
    return ext, (f"building the C++ fast step {FAST_STEP} (nanobind {versions['nanobind']}, eclipse-sumo "
                 f"{versions['eclipse-sumo']} headers, libsumo {versions['libsumo']}'s {libs[0].name})")


class BuildExtOptional(build_ext):
    """``build_ext`` that says in one line what it builds; the fast step is optional (see the module's docstring)."""

    def run(self) -> None:
        """Print the line, then build (a failing optional extension is a warning, not an error)."""
        if self.extensions:
            print(f"akhcfs-sumo: {FAST_STEP_NOTE}", file=sys.stderr)
        else:
            print(f"akhcfs-sumo: not building the C++ fast step ({FAST_STEP_NOTE}): batches run on the Python path",
                  file=sys.stderr)
        super().run()


FAST_STEP_EXT, FAST_STEP_NOTE = fast_step_extension()

setup(cmdclass={"build_py": BuildPyWithResources, "sdist": SdistWithResources, "build_ext": BuildExtOptional},
      ext_modules=[FAST_STEP_EXT] if FAST_STEP_EXT is not None else [])
