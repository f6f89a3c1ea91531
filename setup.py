"""Build of the unicycle C core as the extension unicycle._core.

SuiteSparse (KLU, for the batch engine's sparse KKT path) is found through
pkg-config, then in the Debian/Ubuntu header folder; when neither has it the
build stops and names the package to install.
"""

import glob
import os
import shutil
import subprocess
import sysconfig
from concurrent.futures import ThreadPoolExecutor

import numpy
from setuptools import Extension, setup
from setuptools.command.build_clib import build_clib

SUITESPARSE_HINT = (
    "SuiteSparse (KLU) was not found. Install it first:\n"
    "  Debian/Ubuntu: apt-get install libsuitesparse-dev\n"
    "  Fedora: dnf install suitesparse-devel    macOS: brew install suite-sparse\n"
    "or point SUITESPARSE_INCLUDE_DIR / SUITESPARSE_LIBRARY_DIR at it."
)


def pkg_config(*names):
    if not shutil.which("pkg-config"):
        return None
    try:
        out = subprocess.run(["pkg-config", "--cflags", "--libs", *names], check=True,
                             capture_output=True, text=True).stdout.split()
    except subprocess.CalledProcessError:
        return None
    return ([f[2:] for f in out if f.startswith("-I")], [f[2:] for f in out if f.startswith("-L")],
            [f[2:] for f in out if f.startswith("-l")])


def suitesparse():
    # the one list of SuiteSparse libraries: KLU for the batch KKT, LDL for the planner's
    libs = ["klu", "ldl", "amd", "colamd", "btf", "suitesparseconfig"]
    inc = os.environ.get("SUITESPARSE_INCLUDE_DIR")
    lib = os.environ.get("SUITESPARSE_LIBRARY_DIR")
    if inc:
        return [inc], [lib] if lib else [], libs
    found = pkg_config("KLU", "LDL")
    if found:
        return found
    for folder in ("/usr/include/suitesparse", "/usr/local/include/suitesparse",
                   "/opt/homebrew/include/suitesparse", "/usr/include"):
        if os.path.exists(os.path.join(folder, "klu.h")):
            return [folder], [], libs
    raise SystemExit(SUITESPARSE_HINT)


inc, libdirs, libs = suitesparse()
# The core is ISO C11 and pedantic-clean; the binding is not compiled with
# -pedantic because NumPy's API macros cast data to function pointers.
warnings = ["-Wall", "-Wextra", "-Wmissing-prototypes", "-Wno-unused-parameter"]
if os.environ.get("UNICYCLE_STRICT"):
    warnings.append("-Werror")
common = ["-std=c11", "-O3", "-fno-math-errno", "-ffp-contract=off", "-fPIC", *warnings]
link = []
if os.environ.get("UNICYCLE_NATIVE"):
    common.append("-march=native")
# the lane sources' extra flags (source -> list): under the sanitizers, UBSan's alignment
# check on the generated kernels' every array access takes half of each lane file's compile
# (118 s -> 64 s for lanes_scalar.c here): those are stack arrays and lane vectors of their
# own types, which a misaligned vector access would fault on anyway; the rest of the core
# keeps it. (-O1 for them, ASan's usual level, cut lanes_avx2.c's compile from 197 s to 58 s
# on a loaded machine, but CI's whole sanitized build gained only 40 s, and its pytest, which
# runs the kernels, took 543 s against 178 s before, new JAX tests included.) -O2: the same
# sanitizer checks at half -O3's compile (lanes_avx2.c: 113 s -> 52 s of CPU on a loaded
# machine, -O1 35 s), the kernels still inlined (-O2's small-function inlining)
lane_cflags = []
if os.environ.get("UNICYCLE_SANITIZE"):
    common += ["-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-g"]
    link += ["-fsanitize=address,undefined"]
    lane_cflags = ["-fno-sanitize=alignment", "-O2"]

# The lane sources of an instruction set (csrc/*_avx2.c, *_avx512.c on x86-64, *_neon.c on
# aarch64) are compiled only for a target that has it; lanes.c dispatches among those of its
# target. The target, not this machine: sysconfig follows _PYTHON_HOST_PLATFORM in cross builds.
# Another target (universal2, riscv64...) gets every file: each compiles to nothing elsewhere.
ISA_MACHINES = {"avx2": {"x86_64", "amd64"}, "avx512": {"x86_64", "amd64"},
                "neon": {"aarch64", "arm64"}}
TARGET = sysconfig.get_platform().rsplit("-", 1)[-1].lower()


def for_target(path):
    machines = ISA_MACHINES.get(os.path.basename(path)[:-2].rsplit("_", 1)[-1])
    return (not machines or TARGET in machines
            or TARGET not in set().union(*ISA_MACHINES.values()))


core = ("unicycle_core", {
    "sources": [f for f in sorted(glob.glob("csrc/*.c")) + sorted(glob.glob("csrc/gen/*.c"))
                if for_target(f)],
    "include_dirs": ["csrc", *inc],
    "cflags": [*common, "-pedantic"],
    "source_cflags": {f: lane_cflags for f in glob.glob("csrc/lanes_*.c")},
})

ext = Extension(
    "unicycle._core",
    sources=sorted(glob.glob("csrc/python/*.c")),
    include_dirs=[numpy.get_include(), "csrc", *inc],
    library_dirs=libdirs,
    libraries=["unicycle_core", *libs, "m", "pthread"],
    extra_compile_args=common,
    extra_link_args=link,
    # build_ext does not look at the static core library: without these an edited
    # csrc/*.c leaves the old core linked into an up-to-date-looking extension
    depends=[*core[1]["sources"], *glob.glob("csrc/*.h"), *glob.glob("csrc/lanes/*.inl"),
             *glob.glob("csrc/gen/*.h"), *glob.glob("csrc/python/*.h")],
    define_macros=[("NPY_TARGET_VERSION", "NPY_1_22_API_VERSION")],
)



class build_clib_always(build_clib):
    """setuptools' build_clib compiles a library's sources only when one is newer than its
    object (it ignores `force` and headers), so an edited header left stale objects in an
    up-to-date-looking library: every source is compiled, each build, on every core (the
    lane files' generated code takes most of it: 27 s on one core here, minutes under
    ASan and UBSan). UNICYCLE_BUILD_JOBS sets the number of compilers at once."""

    def build_libraries(self, libraries):
        for name, info in libraries:
            # the largest first, so that the two cores end together; a lane file is a few
            # lines that include lanes/*.inl (and their generated headers) and is the longest
            # compile of all: those first, or the last core compiles them alone at the end
            sources = sorted(info["sources"], reverse=True,
                             key=lambda f: (f in info["source_cflags"], os.path.getsize(f)))
            objects = self.compiler.object_filenames(sources, output_dir=self.build_temp)
            for d in {os.path.dirname(o) for o in objects}:
                os.makedirs(d, exist_ok=True)

            def compile_one(src, info=info):
                return self.compiler.compile([src], output_dir=self.build_temp,
                                             macros=info.get("macros"),
                                             include_dirs=info.get("include_dirs"),
                                             extra_postargs=[*info.get("cflags", []),
                                                             *info["source_cflags"].get(src, [])],
                                             debug=self.debug)

            jobs = int(os.environ.get("UNICYCLE_BUILD_JOBS") or 0) or os.cpu_count() or 1
            with ThreadPoolExecutor(max_workers=jobs) as pool:
                list(pool.map(compile_one, sources))  # re-raises a compiler's error
            self.compiler.create_static_lib(objects, name, output_dir=self.build_clib,
                                            debug=self.debug)


setup(libraries=[core], ext_modules=[ext], cmdclass={"build_clib": build_clib_always})
