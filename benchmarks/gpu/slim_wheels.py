"""Slim the GPU machine's wheels (``.whl/``) so that more run state fits beside them in one carry.

A call to the GPU machine carries at most 64 MiB: the wheels that its image lacks (about 38 MB, 27 of
them MuJoCo's) and the packed state of the runs it resumes (``gpu_paper.sh``). The package needs none of
MuJoCo's viewers, studio, renderers, headers, test files or test models, nor the wheels that only those
and Brax's web viewer import, so this rewrites each wheel in place without them (its RECORD without their
lines) and deletes the wheels nothing imports. `../shared/device/wheels.sh` fetches the full set again.

    python3 benchmarks/gpu/slim_wheels.py [.whl]
"""

import fnmatch
import sys
import zipfile
from pathlib import Path

# wheels that nothing the package runs imports (`reproduce --quick` ran whole with them unimportable)
UNUSED = (
    "pyopengl",
    "flask",
    "flask_cors",
    "itsdangerous",
    "blinker",
    "websockets",
    "tensorboardx",
    "ml_collections",
)
# members of the wheels that stay, by fnmatch pattern on the path inside the wheel
DROP = (
    "mujoco/experimental/*",  # studio, dear_imgui, implot: the interactive tools
    "mujoco/_render_filament*",
    "mujoco/_simulate*",
    "mujoco/viewer.py",
    "mujoco/include/*",  # C headers, for building plugins
    "mujoco/testdata/*",
    "mujoco/mjx/test_data/*",
    "mujoco/*_test.py",
    "mujoco/*/*_test.py",
    "mujoco/*/*/*_test.py",
)


def dropped(name: str) -> bool:
    return any(fnmatch.fnmatch(name, p) for p in DROP)


def slim(wheel: Path) -> tuple[int, int]:
    """Rewrite ``wheel`` without its DROP members; returns its sizes before and after, in bytes."""
    before = wheel.stat().st_size
    tmp = wheel.with_suffix(".tmp")
    with zipfile.ZipFile(wheel) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            if dropped(info.filename):
                continue
            data = src.read(info)
            if info.filename.endswith(".dist-info/RECORD"):
                lines = data.decode().splitlines(keepends=True)
                data = "".join(line for line in lines if not dropped(line.split(",", 1)[0])).encode()
            dst.writestr(info, data, compress_type=zipfile.ZIP_DEFLATED, compresslevel=9)
    tmp.replace(wheel)
    return before, wheel.stat().st_size


def main(folder: str = ".whl") -> None:
    wheels = sorted(Path(folder).glob("*.whl"))
    if not wheels:
        sys.exit(f"no wheels in {folder}/: run ../shared/device/wheels.sh first")
    total_before = total_after = 0
    for wheel in wheels:
        project = wheel.name.split("-", 1)[0].lower()
        size = wheel.stat().st_size
        total_before += size
        if project in UNUSED:
            wheel.unlink()
            print(f"{wheel.name}: removed ({size / 1e6:.1f} MB)")
            continue
        with zipfile.ZipFile(wheel) as z:
            if not any(dropped(n) for n in z.namelist()):
                total_after += size
                continue
        before, after = slim(wheel)
        total_after += after
        print(f"{wheel.name}: {before / 1e6:.1f} -> {after / 1e6:.1f} MB")
    print(f"{folder}/: {total_before / 1e6:.1f} -> {total_after / 1e6:.1f} MB")


if __name__ == "__main__":
    main(*sys.argv[1:])
