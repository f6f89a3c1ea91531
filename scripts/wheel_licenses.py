"""Adds the licence texts of the shared libraries `auditwheel repair` grafted into a wheel.

SuiteSparse's KLU is LGPL-2.1+ (AMD, COLAMD, BTF: BSD-3-clause; the Debian copyright file
lists each part): shipping the dynamic libraries is allowed with their licence texts. Which
libraries travel is whatever auditwheel found linked (`unicycle.libs/`), not a list kept here.
For each one this finds the system file it was copied from, the distribution package that
owns it (dpkg, or rpm in a manylinux container) and that package's copyright/licence files,
writes them to `unicycle/_vendor_licenses/` with an index (`README.txt`: library -> package
-> file), and repacks the wheel (`python -m wheel pack` rewrites RECORD).

    python scripts/wheel_licenses.py wheelhouse/unicycle-*.whl
"""

from __future__ import annotations

import glob
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile

LIBDIR = "unicycle.libs"
OUT = "unicycle/_vendor_licenses"


def _run(*cmd):
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    return res.stdout if res.returncode == 0 else ""


def original_name(grafted: str) -> str:
    """libklu-1a2b3c4d.so.1.3.3 (auditwheel's hashed copy) -> libklu.so.1.3.3."""
    m = re.match(r"^(.*)-[0-9a-f]{8}(\.so(?:\.\d+)*)$", grafted)
    if not m:
        raise SystemExit(f"{grafted}: not an auditwheel-grafted library name")
    return m.group(1) + m.group(2)


def system_path(name: str) -> str:
    """The system library `name` (libklu.so.1.3.3 or its soname libklu.so.1) resolved."""
    stem = name.split(".so")[0] + ".so"
    ldpaths = [p for p in os.environ.get("LD_LIBRARY_PATH", "").split(":") if p]
    for line in _run("ldconfig", "-p").splitlines():
        m = re.match(r"\s*(\S+) \(.*\) => (\S+)", line)
        if m and name.startswith(m.group(1)) and m.group(1).startswith(stem):
            ldpaths.append(os.path.dirname(m.group(2)))
    ldpaths += ["/usr/lib64", "/usr/lib", "/usr/local/lib", "/lib64", "/lib"]
    for d in ldpaths:
        for cand in sorted(glob.glob(os.path.join(d, stem + "*")), key=len, reverse=True):
            if name.startswith(os.path.basename(cand)) or os.path.basename(cand) == name:
                return os.path.realpath(cand)
    raise SystemExit(f"{name}: the system library it was copied from was not found")


def package_licences(path: str) -> tuple[str, list[str]]:
    """(package, licence files) of the distribution package owning `path`."""
    out = _run("dpkg", "-S", path)
    if out:
        pkg = out.split(":")[0].strip()
        files = glob.glob(f"/usr/share/doc/{pkg}/copyright")
        return pkg, files
    out = _run("rpm", "-qf", "--qf", "%{NAME}", path)
    if out:
        pkg = out.strip()
        files = sorted(_run("rpm", "-qL", pkg).split()) or glob.glob(
            f"/usr/share/licenses/{pkg}/*")
        return pkg, [f for f in files if os.path.isfile(f)]
    raise SystemExit(f"{path}: no dpkg or rpm package owns it; its licence cannot be found")


def add_licences(wheel: str) -> list[str]:
    with tempfile.TemporaryDirectory() as tmp:
        with zipfile.ZipFile(wheel) as z:
            z.extractall(tmp)
        libs = sorted(os.listdir(os.path.join(tmp, LIBDIR))) \
            if os.path.isdir(os.path.join(tmp, LIBDIR)) else []
        if not libs:
            raise SystemExit(f"{wheel}: no {LIBDIR}/ (run auditwheel repair first)")
        out = os.path.join(tmp, OUT)
        os.makedirs(out, exist_ok=True)
        index, written = [], {}
        for lib in libs:
            src = system_path(original_name(lib))
            pkg, files = package_licences(src)
            if not files:
                raise SystemExit(f"{lib}: package {pkg} ships no licence file")
            names = []
            for f in files:
                text = open(f, "rb").read()
                digest = hashlib.sha256(text).hexdigest()
                if digest not in written:  # SuiteSparse's parts share one copyright file
                    m = re.search(rb"^Upstream-Name:\s*(\S+)", text, re.M)  # Debian's format
                    upstream = m.group(1).decode() if m else pkg
                    written[digest] = f"{upstream}-{os.path.basename(f)}.txt"
                    shutil.copyfile(f, os.path.join(out, written[digest]))
                names.append(written[digest])
            index.append(f"{LIBDIR}/{lib}  <- {src} (package {pkg}): {', '.join(names)}")
        with open(os.path.join(out, "README.txt"), "w") as f:
            f.write("Shared libraries bundled in this wheel by auditwheel, where they came "
                    "from, and their licence texts (in this folder).\nSuiteSparse: KLU is "
                    "LGPL-2.1+; AMD, COLAMD, BTF are BSD-3-clause (see the copyright file). "
                    "They are unmodified dynamic libraries: any compatible build may replace "
                    "them.\n\n" + "\n".join(index) + "\n")
        dist = [d for d in os.listdir(tmp) if d.endswith(".dist-info")][0]
        unpacked = os.path.join(tmp, "unpacked", dist[: -len(".dist-info")])
        os.makedirs(unpacked)
        for entry in os.listdir(tmp):
            if entry != "unpacked":
                shutil.move(os.path.join(tmp, entry), unpacked)
        packed = os.path.join(tmp, "packed")
        os.makedirs(packed)
        subprocess.run([sys.executable, "-m", "wheel", "pack", "--dest-dir", packed, unpacked],
                       check=True, capture_output=True)
        (new,) = os.listdir(packed)
        os.replace(os.path.join(packed, new), os.path.join(os.path.dirname(wheel), new))
        if os.path.basename(wheel) != new:
            os.remove(wheel)
        return index


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    for whl in sys.argv[1:]:
        for line in add_licences(whl):
            print(line)
